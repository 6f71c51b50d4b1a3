"""The study commands of the command line: ``sweep``, ``tune`` and ``robustness``.

Their options are checked here (one ``ConfigError`` each) and the studies themselves run
in ``_sweep``, ``_tune`` and ``_robust``.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from ._commands import atomic_write, check_name, enable_x64, resolve
from ._configfile import config_to_dict, config_to_toml
from ._errors import ConfigError
from ._registry import label_of, name_of, names

__all__ = ["cmd_sweep", "cmd_tune", "cmd_robustness", "parse_float", "parse_smoothing", "parse_bounds",
           "parse_weights"]


def _check_chunk(chunk) -> None:
    if chunk is not None and chunk < 1:
        raise ConfigError("--chunk", chunk, "must be an integer >= 1")


def cmd_sweep(args) -> int:
    from ._plots import best_table, plot_sweep
    from ._designs import design_points
    from ._sweep import METRIC_COLUMNS, sweep
    from ._sweepspec import load_sweep_spec

    cfg, spec = load_sweep_spec(args.spec, args.set)
    if args.index not in METRIC_COLUMNS:
        raise ConfigError("--index", args.index, "must be one of " + ", ".join(METRIC_COLUMNS))
    _check_chunk(args.chunk)
    dtype = enable_x64(args.x64)
    n = design_points(spec).shape[0]
    print(f"quadjax sweep: {n} members x {len(spec.mechanisms)} mechanisms ({spec.design}), {name_of(cfg.model)} model, "
          f"{cfg.sim.duration:g} s, {dtype}", flush=True)
    res = sweep(cfg, spec, args.out, resume=args.resume, chunk=args.chunk, progress=not args.quiet)
    out = Path(args.out)
    plot_sweep(res, spec, out, args.index)
    atomic_write(out / "best.md", best_table(res, spec, args.index))
    status = res.column("status")
    print(f"{int((status == 'diverged').sum())} of {len(status)} runs diverged")
    print(f"wrote {out}/results.csv, manifest.json, best.md and plots")
    return 0


def parse_float(key: str, text: str) -> float:
    """A finite number from an option's text, or a ``ConfigError`` naming the option."""
    try:
        v = float(text)
    except ValueError:
        raise ConfigError(key, text, "must be a number") from None
    if not np.isfinite(v):
        raise ConfigError(key, text, "must be finite")
    return v


def parse_smoothing(text: str) -> tuple[float, float]:
    """``--smoothing FROM:TO``: both >= 0, and both > 0 or both 0."""
    parts = text.split(":")
    if len(parts) != 2:
        raise ConfigError("--smoothing", text, "must look like FROM:TO, e.g. 1e-2:1e-5")
    sm = (parse_float("--smoothing", parts[0]), parse_float("--smoothing", parts[1]))
    if min(sm) < 0 or (sm[0] > 0) != (sm[1] > 0):
        raise ConfigError("--smoothing", text, "both >= 0, and both > 0 or both 0")
    return sm


def parse_bounds(items) -> dict[str, tuple[float, float]]:
    """``--bounds KEY=LOW:HIGH`` (repeatable)."""
    bounds = {}
    for b in items:
        if "=" not in b or ":" not in b.split("=", 1)[1]:
            raise ConfigError("--bounds", b, "must look like KEY=LOW:HIGH")
        k, r = b.split("=", 1)
        lo, hi = r.split(":", 1)
        bounds[k.strip()] = (parse_float("--bounds", lo), parse_float("--bounds", hi))
    return bounds


def parse_weights(text: str) -> dict[str, float]:
    """``--weights e=1,ec=1,pos=1,u=0``."""
    w = {}
    for item in filter(None, text.split(",")):
        if "=" not in item:
            raise ConfigError("--weights", item, "must look like name=value with name in e, ec, pos, u")
        k, v = (x.strip() for x in item.split("=", 1))
        if k not in ("e", "ec", "pos", "u"):
            raise ConfigError("--weights", k, "must be one of e, ec, pos, u")
        w[k] = parse_float("--weights", v)
        if w[k] < 0:
            raise ConfigError("--weights", item, "must be >= 0")
    return w


def _tune_request(args, cfg):
    """Every tuning option checked, before anything compiles."""
    from ._tune import CostWeights, Robust, expand_params

    names_ = [n for n in args.params.split(",") if n.strip()]
    expand_params(names_, name_of(cfg.mechanism))
    if args.steps <= 0:
        raise ConfigError("--steps", args.steps, "must be an integer > 0")
    if args.starts < 1:
        raise ConfigError("--starts", args.starts, "must be an integer >= 1")
    if args.lr <= 0:
        raise ConfigError("--lr", args.lr, "must be > 0")
    smoothing, bounds = parse_smoothing(args.smoothing), parse_bounds(args.bounds)
    weights = CostWeights(**parse_weights(args.weights))
    if args.robust < 0:
        raise ConfigError("--robust", args.robust, "must be an integer >= 0")
    robust = Robust(samples=args.robust, risk=args.risk, seed=args.seed) if args.robust else None
    return names_, dict(steps=args.steps, learning_rate=args.lr, weights=weights, smoothing=smoothing,
                        starts=args.starts, seed=args.seed, bounds=bounds, robust=robust)


def _tune_outputs(out: Path, cfg, res, weights, dtype: str) -> tuple[dict, dict]:
    from ._paper import metrics_dict
    from ._plots import plot_tune
    from ._simulate import simulate
    from ._tune import tuning_cost

    before, after = simulate(cfg, log=True), simulate(res.config, log=True)
    mb, ma = metrics_dict(before.metrics), metrics_dict(after.metrics)
    mb["cost"] = float(tuning_cost(before.metrics, cfg, weights))
    ma["cost"] = float(tuning_cost(after.metrics, res.config, weights))
    atomic_write(out / "config.toml", config_to_toml(res.config))
    atomic_write(out / "config_initial.toml", config_to_toml(cfg))
    history = dict(res.history, initial_values=res.initial_values, tuned_values=res.tuned_values,
                   initial_cost=res.initial_cost, tuned_cost=res.tuned_cost)
    atomic_write(out / "history.json", json.dumps(history, indent=2))
    atomic_write(out / "metrics.json", json.dumps(dict(mechanism=name_of(cfg.mechanism), dtype=dtype, before=mb, after=ma,
                                                       weights=dataclasses.asdict(weights)), indent=2))
    plot_tune(res.history, before.log, after.log, out)
    return mb, ma


def cmd_tune(args) -> int:
    from ._tune import tune

    cfg = resolve(args)
    names_, options = _tune_request(args, cfg)
    out = Path(args.out)
    dtype = enable_x64(args.x64)
    # Checks of the parameters against the config happen inside tune() before compiling.
    print(f"quadjax tune: {name_of(cfg.mechanism)}, {name_of(cfg.model)} model, {cfg.sim.duration:g} s, {dtype}; "
          f"params {args.params}; {args.steps} steps x {args.starts} start(s)", flush=True)
    res = tune(cfg, names_, **options)
    mb, ma = _tune_outputs(out, cfg, res, options["weights"], dtype)
    print(f"cost (exact mode): {mb['cost']:.5g} -> {ma['cost']:.5g}")
    for k in res.keys:
        print(f"  {k:<22} {res.initial_values[k]:.6g} -> {res.tuned_values[k]:.6g}")
    print(f"wrote {out}/config.toml (run it with quadjax simulate), history.json, metrics.json, convergence.png, before_after.png")
    return 0


def _robust_request(args):
    from ._robust import parse_perturbation, sample_perturbations

    cfg = resolve(args)  # --disturbance and --noise go first, so --set disturbance.* applies to the new kind
    perturbs = [parse_perturbation(p) for p in args.perturb]
    mechs = list(names("mechanism")) if args.mechanisms is None else [m.strip() for m in args.mechanisms.split(",") if m.strip()]
    for m in mechs:
        check_name("mechanism", m, "--mechanisms")
    if not mechs:
        raise ConfigError("--mechanisms", args.mechanisms, "must name at least one of " + ", ".join(map(repr, names("mechanism"))))
    if not (args.bound > 0 and np.isfinite(args.bound)):
        raise ConfigError("--bound", args.bound, "must be a finite number > 0")
    _check_chunk(args.chunk)
    sample_perturbations(cfg, perturbs, args.samples, args.seed)  # all checks, before compiling
    return cfg, perturbs, mechs


def _robust_report(args, cfg, perturbs, rep, out: Path) -> None:
    from ._robust import report_markdown

    header = (
        "# Robustness report\n\n"
        f"{args.samples} seeded samples (seed {args.seed}) per mechanism; perturbations: "
        + (", ".join(p.text() for p in perturbs) or "none")
        + f"; disturbance: {type(cfg.disturbance).__name__}; noise: {type(cfg.noise).__name__}; "
        f"{name_of(cfg.model)} model, {cfg.sim.duration:g} s. Per-sample table: `results.csv`.\n"
    )
    atomic_write(out / "report.md", report_markdown(rep, perturbs, header))
    atomic_write(out / "report.json", json.dumps(dict(summary=rep.summary, perturbations=[p.text() for p in perturbs], samples=args.samples,
                                                      seed=args.seed, config=config_to_dict(cfg)), indent=2))


def cmd_robustness(args) -> int:
    from ._plots import plot_robustness
    from ._robust import robustness

    cfg, perturbs, mechs = _robust_request(args)
    dtype = enable_x64(args.x64)
    print(f"quadjax robustness: {args.samples} samples x {len(mechs)} mechanisms, {name_of(cfg.model)} model, {cfg.sim.duration:g} s, {dtype}; "
          + ", ".join(p.text() for p in perturbs), flush=True)
    rep = robustness(cfg, perturbs, args.samples, mechanisms=mechs, seed=args.seed, bound=args.bound, out=args.out,
                     resume=args.resume, chunk=args.chunk, progress=not args.quiet)
    out = Path(args.out)
    _robust_report(args, cfg, perturbs, rep, out)
    plot_robustness(rep.result, mechs, out)
    nan = float("nan")
    print(f"{'mechanism':<14}{'stable':>9}{'within':>9}{'med pitch L2[e]':>17}{'p90':>9}{'med pos RMS':>13}")
    for m, s in rep.summary.items():
        ix = s["indices"]
        pitch, pos = ix.get("l2_e_pitch", {}), ix.get("pos_rms_total", {})
        print(f"{label_of(m):<14}{100 * s['stable']:>8.1f}%{100 * s['within_bound']:>8.1f}%{pitch.get('median', nan):>17.4f}"
              f"{pitch.get('p90', nan):>9.4f}{pos.get('median', nan):>13.4f}")
    print(f"wrote {out}/report.md, report.json, results.csv, manifest.json and plots")
    return 0
