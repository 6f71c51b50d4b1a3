"""The study commands of the command line: ``sweep``, ``tune`` and ``robustness``.

Their options are checked here (one ``ConfigError`` each), with ``--out`` and the run's
dtype, before anything compiles; the studies themselves run in ``_sweep``, ``_tune`` and
``_robust``.  Sweeps and robustness studies write into ``--out`` as they go (resumable);
``tune`` computes first and then replaces ``--out`` as a whole (``staged_output``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from ..config._advice import advice, advice_markdown, default_index, index_advice, warn_inert
from ..config._configfile import config_to_dict, config_to_toml, spec_precision
from ..config._jsonio import dumps_strict
from ..config._provenance import provenance
from ..config._validate import check_representable
from ..core._errors import ConfigError
from ..core._registry import label_of, name_of, names
from ..studies._dask import dask_client
from ._commands import atomic_write, check_name, resolve, run_dtype
from ._outdir import check_out, staged_output
from ._rerun import write_command

__all__ = ["cmd_sweep", "cmd_tune", "cmd_robustness", "parse_float", "parse_smoothing", "parse_bounds", "parse_weights"]


def check_columns(keys, points, dtype, prefix: str = "") -> None:
    """Every drawn or swept value (a column per key) is finite and survives the cast to
    ``dtype``."""
    info = np.finfo(dtype)
    for j, key in enumerate(keys):
        col = np.asarray(points[:, j], dtype=np.float64)
        bad = np.nonzero(~np.isfinite(col) | (np.abs(col) > info.max) | ((col != 0) & (np.abs(col) < info.tiny)))[0]
        if bad.size and not np.isfinite(col[bad[0]]):
            raise ConfigError(prefix + key, float(col[bad[0]]), "must be a finite number")
        if bad.size:
            check_representable(prefix + key, float(col[bad[0]]), dtype)


def cmd_sweep(args) -> int:
    from ..studies._designs import design_points, mechanism_configs
    from ..studies._sweep import sweep
    from ..studies._sweepspec import load_sweep_spec
    from ..studies._table import check_index
    from ..viz._plots import best_table, plot_sweep
    from ..viz._plots_study import sweep_summary

    if args.index is not None:  # before the spec is even read
        check_index(args.index)
    cfg, spec = load_sweep_spec(args.spec, args.set)
    keys = [p.key for p in spec.params]
    index = check_index(args.index or default_index(keys))
    out = check_out(args.out, replace=False)
    mcfgs = mechanism_configs(cfg, spec).values()
    dtype = run_dtype(args, *mcfgs, recorded=spec_precision(args.spec))
    points = design_points(spec)
    check_columns(keys, points, dtype, "params.")
    print(
        f"quadjax sweep: {points.shape[0]} members x {len(spec.mechanisms)} mechanisms ({spec.design}), "
        f"{name_of(cfg.model)} model, {cfg.sim.duration:g} s, {dtype}; ranked by {index}",
        flush=True,
    )
    notes = warn_inert([], extra=index_advice(keys, index))  # sweep() says the settings' own advice
    notes = list(dict.fromkeys([m for c in mcfgs for m in advice(c, keys)] + notes))
    with dask_client(getattr(args, "dask", None)) as executor:  # connected and checked before anything runs
        res = sweep(cfg, spec, out, resume=args.resume, chunk=args.chunk, progress=not args.quiet, executor=executor)
    plot_sweep(res, spec, out, index, cfg=cfg, fmt=args.format)
    atomic_write(out / "best.md", best_table(res, spec, index) + advice_markdown(notes))
    write_command(out, args, "spec.toml", dtype)  # spec.toml and base.toml: written by sweep()
    status = res.column("status")
    print(
        f"{int((status != 'ok').sum())} of {len(status)} runs diverged "
        "(a diverged run is never ranked above a healthy one)"
    )
    print("\n".join(sweep_summary(res, spec, index)))
    print(f"wrote {out}/results.csv, manifest.json, spec.toml, base.toml, command.json, best.md and plots")
    return 0


def parse_float(key: str, text: str, shown: str | None = None) -> float:
    """A finite number from an option's text, or a ``ConfigError`` naming the option and
    ``shown`` (the whole option value; default ``text``)."""
    shown = text if shown is None else shown
    try:
        v = float(text)
    except ValueError:
        raise ConfigError(key, shown, f"{text.strip() or 'an empty field'} is not a number") from None
    if not np.isfinite(v):
        raise ConfigError(key, shown, f"{text.strip()} is not a finite number")
    return v


def parse_smoothing(text: str) -> tuple[float, float]:
    """``--smoothing FROM:TO``: both >= 0, and both > 0 or both 0."""
    allowed = "must be FROM:TO with both >= 0: both > 0 (ε annealed, e.g. 1e-2:1e-5) or both 0 (exact mode)"
    parts = text.split(":")
    if len(parts) != 2:
        raise ConfigError("--smoothing", text, allowed)
    sm = (parse_float("--smoothing", parts[0], text), parse_float("--smoothing", parts[1], text))
    if min(sm) < 0 or (sm[0] > 0) != (sm[1] > 0):
        raise ConfigError("--smoothing", text, allowed)
    from ..studies._tune import check_smoothing

    return check_smoothing(sm, "--smoothing", text)  # annealed from large to small


def parse_bounds(items) -> dict[str, tuple[float, float]]:
    """``--bounds KEY=LOW:HIGH`` (repeatable)."""
    bounds = {}
    for b in items:
        k, _, r = b.partition("=")
        if not k.strip() or r.count(":") != 1:
            raise ConfigError("--bounds", b, "must look like KEY=LOW:HIGH, e.g. mechanism.alpha_p=1e-4:1e-1")
        lo, hi = r.split(":")
        if k.strip() in bounds:
            raise ConfigError("--bounds", b, f"{k.strip()} is bounded twice")
        bounds[k.strip()] = (parse_float("--bounds", lo, b), parse_float("--bounds", hi, b))
    return bounds


def parse_weights(text: str) -> dict[str, float]:
    """``--weights e=1,ec=1,pos=1,u=0``: each >= 0 (the defaults for names not given),
    not all zero."""
    from ..studies._tune import CostWeights

    w = {}
    for item in filter(None, (i.strip() for i in text.split(","))):
        k, eq, v = (x.strip() for x in item.partition("="))
        if not eq or k not in ("e", "ec", "pos", "u"):
            raise ConfigError("--weights", item, "must look like NAME=VALUE with NAME one of e, ec, pos, u")
        w[k] = parse_float("--weights", v, item)
        if w[k] < 0:
            raise ConfigError("--weights", item, "must be >= 0")
    full = dataclasses.asdict(CostWeights(**w))
    if not any(full[k] > 0 for k in ("e", "ec", "pos", "u")):
        raise ConfigError("--weights", text, "at least one of e, ec, pos, u must be > 0 (the cost would be 0)")
    return w


def _tune_request(args, cfg):
    """Every tuning option checked, before anything compiles (the parser checked the
    ranges of the numbers)."""
    from ..studies._tune import CostWeights, Robust, expand_params

    names_ = [n for n in args.params.split(",") if n.strip()]
    expand_params(names_, name_of(cfg.mechanism))
    smoothing, bounds = parse_smoothing(args.smoothing), parse_bounds(args.bounds)
    weights = CostWeights(**parse_weights(args.weights))
    robust = Robust(samples=args.robust, risk=args.risk, seed=args.seed) if args.robust else None
    return names_, dict(
        steps=args.steps,
        learning_rate=args.lr,
        weights=weights,
        smoothing=smoothing,
        starts=args.starts,
        seed=args.seed,
        bounds=bounds,
        robust=robust,
    )


def _tune_dtype(args, cfg, options) -> str:
    """The run's dtype, with the config and the option numbers checked against it."""
    dtype = run_dtype(args, cfg)
    check_representable("--lr", options["learning_rate"], dtype)
    check_representable("--smoothing", list(options["smoothing"]), dtype)
    for name in ("e", "ec", "pos", "u"):
        check_representable(f"--weights {name}", getattr(options["weights"], name), dtype)
    return dtype


def _tune_outputs(tmp: Path, cfg, res, before, after, mb, ma, weights, dtype: str, fmt: str = "png", prov=None) -> None:
    from ..viz._plots import plot_tune

    prov = prov or provenance(dtype)
    atomic_write(tmp / "config.toml", config_to_toml(res.config, precision=dtype, provenance=prov))
    atomic_write(tmp / "config_initial.toml", config_to_toml(cfg, precision=dtype, provenance=prov))
    history = dict(
        res.history,
        initial_values=res.initial_values,
        tuned_values=res.tuned_values,
        initial_cost=res.initial_cost,
        tuned_cost=res.tuned_cost,
        provenance=prov,
    )
    atomic_write(tmp / "history.json", dumps_strict(history, indent=2))
    atomic_write(
        tmp / "metrics.json",
        dumps_strict(
            dict(
                mechanism=name_of(cfg.mechanism),
                dtype=dtype,
                before=mb,
                after=ma,
                weights=dataclasses.asdict(weights),
                advice=res.advice,
                provenance=prov,
            ),
            indent=2,
        ),
    )
    plot_tune(res.history, before.log, after.log, tmp, fmt=fmt)


def _before_after(cfg, res, weights):
    from ..config._run import simulate
    from ..studies._paper import metrics_dict
    from ..studies._tune import tuning_cost

    before, after = simulate(cfg, log=True), simulate(res.config, log=True)
    mb, ma = metrics_dict(before.metrics), metrics_dict(after.metrics)
    mb["cost"] = float(tuning_cost(before.metrics, cfg, weights))
    ma["cost"] = float(tuning_cost(after.metrics, res.config, weights))
    return before, after, mb, ma


def _diverged_text(m: dict) -> str:
    """`` (run DIVERGED at 0.417 s: gain)`` for a run that diverged, else nothing."""
    if m["status"] == "ok":
        return ""
    t = m["fail_time"]
    at = f" at {t:.4g} s" if t is not None and np.isfinite(t) else ""
    return f" (run DIVERGED{at}: {m['fail_reason']})"


def cmd_tune(args) -> int:
    from ..studies._tune import tune

    cfg = resolve(args)
    names_, options = _tune_request(args, cfg)
    out = check_out(args.out)
    dtype = _tune_dtype(args, cfg, options)
    from ..config._memory import check_log_memory

    check_log_memory([cfg, cfg], dtype)  # the before and after runs are logged
    # Checks of the parameters against the config happen inside tune() before compiling.
    print(
        f"quadjax tune: {name_of(cfg.mechanism)}, {name_of(cfg.model)} model, {cfg.sim.duration:g} s, {dtype}; "
        f"params {args.params}; {args.steps} steps x {args.starts} start(s)",
        flush=True,
    )
    res = tune(cfg, names_, **options)
    before, after, mb, ma = _before_after(cfg, res, options["weights"])
    prov = provenance(dtype)
    with staged_output(out, "tune", prov) as tmp:
        _tune_outputs(tmp, cfg, res, before, after, mb, ma, options["weights"], dtype, args.format, prov)
        write_command(tmp, args, "config_initial.toml", dtype)
    print(f"cost (exact mode): {mb['cost']:.5g}{_diverged_text(mb)} -> {ma['cost']:.5g}{_diverged_text(ma)}")
    for k in res.keys:
        print(f"  {k:<22} {res.initial_values[k]:.6g} -> {res.tuned_values[k]:.6g}")
    print(
        f"wrote {out}/config.toml (run it with quadjax simulate), config_initial.toml, command.json (quadjax rerun), "
        "history.json, metrics.json, convergence.png, before_after.png"
    )
    return 0


def _mechanism_list(text: str | None) -> list[str]:
    if text is None:
        return list(names("mechanism"))
    mechs = [m.strip() for m in text.split(",") if m.strip()]
    if not mechs:
        raise ConfigError("--mechanisms", text, "must name at least one of " + ", ".join(map(repr, names("mechanism"))))
    for m in mechs:
        check_name("mechanism", m, "--mechanisms")
        if mechs.count(m) > 1:
            raise ConfigError("--mechanisms", text, f"names {m!r} twice")
    return mechs


def _robust_request(args):
    """The config, perturbations and mechanisms, every option checked (the draws too)."""
    from ..studies._robust import default_perturbations, parse_perturbations, sample_perturbations, stream_keys

    cfg = resolve(args)  # --disturbance and --noise go first, so --set disturbance.* applies to the new kind
    perturbs = parse_perturbations(cfg, args.perturb)
    if not perturbs and not stream_keys(cfg):  # nothing random given: what the model reads of the vehicle
        perturbs = default_perturbations(cfg)
    mechs = _mechanism_list(args.mechanisms)
    _, points = sample_perturbations(cfg, perturbs, args.samples, args.seed)  # all checks, before compiling
    out = check_out(args.out, replace=False)
    dtype = run_dtype(args, cfg)
    check_columns([p.key for p in perturbs], points[:, : len(perturbs)], dtype, "--perturb ")
    return cfg, perturbs, mechs, out, dtype


def _robust_report(args, cfg, perturbs, rep, out: Path, dtype: str) -> None:
    from ..studies._robust import report_markdown

    header = (
        "# Robustness report\n\n"
        f"{args.samples} seeded samples (seed {args.seed}) per mechanism; perturbations: "
        + (", ".join(p.text() for p in perturbs) or "none")
        + f"; disturbance: {type(cfg.disturbance).__name__}; noise: {type(cfg.noise).__name__}; "
        f"{name_of(cfg.model)} model, {cfg.sim.duration:g} s. Per-sample table: `results.csv`.\n"
    )
    atomic_write(out / "report.md", report_markdown(rep, perturbs, header))
    prov = provenance(dtype)
    atomic_write(
        out / "report.json",
        dumps_strict(
            dict(
                summary=rep.summary,
                perturbations=[p.text() for p in perturbs],
                samples=args.samples,
                seed=args.seed,
                config=config_to_dict(cfg),
                disturbance=rep.disturbance,
                advice=rep.advice,
                provenance=prov,
            ),
            indent=2,
        ),
    )
    atomic_write(out / "config.toml", config_to_toml(cfg, precision=dtype, provenance=prov))
    write_command(out, args, "config.toml", dtype, mechanisms=",".join(rep.summary))


def _cell(d: dict, what: str) -> str:
    v = d.get(what, float("nan"))
    return "inf" if v == float("inf") else ("-" if not np.isfinite(v) else f"{v:.4f}")


def cmd_robustness(args) -> int:
    from ..studies._robust import robustness
    from ..viz._plots import plot_robustness

    cfg, perturbs, mechs, out, dtype = _robust_request(args)
    print(
        f"quadjax robustness: {args.samples} samples x {len(mechs)} mechanisms, "
        f"{name_of(cfg.model)} model, {cfg.sim.duration:g} s, {dtype}; " + ", ".join(p.text() for p in perturbs),
        flush=True,
    )
    with dask_client(getattr(args, "dask", None)) as executor:
        rep = robustness(
            cfg,
            perturbs,
            args.samples,
            mechanisms=mechs,
            seed=args.seed,
            bound=args.bound,
            out=out,
            resume=args.resume,
            chunk=args.chunk,
            progress=not args.quiet,
            executor=executor,
        )
    _robust_report(args, cfg, perturbs, rep, out, dtype)
    plot_robustness(rep.result, mechs, out, fmt=args.format)
    print(
        f"{'mechanism':<14}{'stable':>9}{'diverged':>10}{'within':>9}"
        f"{'med pitch L2[e]':>17}{'p90':>9}{'med pos RMS':>13}"
    )
    for m, s in rep.summary.items():
        ix = s["indices"]
        pitch, pos = ix.get("l2_e_pitch", {}), ix.get("pos_rms_total", {})
        print(
            f"{label_of(m):<14}{100 * s['stable']:>8.1f}%{s['diverged']:>10d}{100 * s['within_bound']:>8.1f}%"
            f"{_cell(pitch, 'median'):>17}{_cell(pitch, 'p90'):>9}{_cell(pos, 'median'):>13}"
        )
    if any(s["diverged"] for s in rep.summary.values()):
        print(
            "quantiles count a diverged run as +inf (inf: at least "
            "that share diverged); stable-only ones in report.json"
        )
    print(f"wrote {out}/report.md, report.json, results.csv, manifest.json, config.toml, command.json and plots")
    return 0
