"""Command line: ``quadjax simulate``, ``quadjax paper``, ``quadjax config``."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from ._io import ConfigError, config_to_dict, config_to_toml, load_config
from ._params import MECHANISMS, MODELS

__all__ = ["main"]


def _atomic_write(path: Path, data: bytes | str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    if isinstance(data, str):
        data = data.encode()
    tmp.write_bytes(data)
    tmp.replace(path)


def _atomic_npz(path: Path, arrays: dict) -> None:
    import io

    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    _atomic_write(path, buf.getvalue())


def _common(p: argparse.ArgumentParser, config: bool = True) -> None:
    if config:
        p.add_argument("config", nargs="?", help="TOML experiment file (default: the paper preset)")
        p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override one key, e.g. --set sim.dt=0.002 (repeatable)")
    p.add_argument("--model", choices=MODELS, help="plant model (overrides sim.model)")
    p.add_argument("--x64", action="store_true", help="compute in float64 (default float32)")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="quadjax", description="Adaptive robust quadrotor control, simulated in JAX.")
    sub = ap.add_subparsers(dest="cmd", required=True)

    s = sub.add_parser("simulate", help="run one closed-loop simulation and write run.npz, metrics.json, config.toml and figures")
    _common(s)
    s.add_argument("--mechanism", choices=MECHANISMS, help="adjustment mechanism (overrides adapt.mechanism)")
    s.add_argument("--out", required=True, help="output directory")
    s.add_argument("--no-plots", action="store_true", help="skip the figures")

    p = sub.add_parser("paper", help="the main job: all four mechanisms on the paper preset, Tables 1-3 and Figs 4-26")
    p.add_argument("--out", default="quadjax-paper", help="output directory (default: ./quadjax-paper)")
    p.add_argument("--preset", default=None, help="base preset (default: paper)")
    _common(p)

    w = sub.add_parser("sweep", help="sweep thousands of settings (vmapped, chunked, resumable); writes results.csv, manifest.json and plots")
    w.add_argument("spec", help="sweep spec TOML (base config, mechanisms, swept keys with ranges)")
    w.add_argument("--out", required=True, help="output directory")
    w.add_argument("--resume", action="store_true", help="continue an interrupted sweep in --out")
    w.add_argument("--chunk", type=int, default=None, help="members per compiled call (default: from a memory budget)")
    w.add_argument("--index", default="l2_e_pitch", help="index for the plots and the best-members table (default l2_e_pitch)")
    w.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a base-config key")
    w.add_argument("--x64", action="store_true", help="compute in float64")
    w.add_argument("--quiet", action="store_true", help="no progress bar")

    t = sub.add_parser("tune", help="gradient-based tuning of mechanism / reference-model parameters (optax); writes the tuned config.toml")
    _common(t)
    t.add_argument("--mechanism", choices=MECHANISMS, help="adjustment mechanism to tune (overrides adapt.mechanism)")
    t.add_argument("--params", required=True, help="comma-separated: gamma, beta, alpha, lambda, zeta, omega_n, k_theta, kp0, kd0, or dotted keys")
    t.add_argument("--steps", type=int, default=50, help="optimizer steps (default 50)")
    t.add_argument("--out", required=True, help="output directory")
    t.add_argument("--lr", type=float, default=0.2, help="Adam learning rate in log-parameter units (default 0.2)")
    t.add_argument("--starts", type=int, default=1, help="multi-start: number of vmapped initial guesses (default 1)")
    t.add_argument("--smoothing", default="0:0", help="ε annealed FROM:TO, e.g. 1e-2:1e-4 (default 0:0, exact-mode gradients)")
    t.add_argument("--bounds", action="append", default=[], metavar="KEY=LO:HI", help="bounds on a tuned key (repeatable)")
    t.add_argument("--weights", default="", help="cost weights, e.g. e=1,ec=1,pos=1,u=0 (the defaults)")
    t.add_argument("--robust", type=int, default=0, metavar="N", help="optimise over N perturbed plants (mass ±20%%, inertias ±30%%, C1 in [0, 1])")
    t.add_argument("--risk", choices=("mean", "cvar"), default="mean", help="robust aggregate (default mean)")
    t.add_argument("--seed", type=int, default=0, help="seed of the multi-start guesses and the robust plants")

    r = sub.add_parser("robustness", help="Monte Carlo over perturbed plants, disturbances and noise for every mechanism")
    _common(r)
    r.add_argument("--samples", type=int, default=1000, help="Monte Carlo samples per mechanism (default 1000)")
    r.add_argument("--perturb", action="append", default=[], metavar="KEY=SPEC", help="e.g. mass=±20%%, ix=+-30%%, c1=uniform:0:1, disturbance.force[0]=uniform:0:2 (repeatable)")
    r.add_argument("--disturbance", choices=("none", "constant", "step", "sinusoid", "gust", "turbulence"), help="disturbance kind (its numbers via --set disturbance.*)")
    r.add_argument("--noise", choices=("none", "gaussian"), help="sensor noise kind (its numbers via --set noise.*)")
    r.add_argument("--mechanisms", default=",".join(MECHANISMS), help="comma-separated (default: all four)")
    r.add_argument("--bound", type=float, default=1.0, help="RMS position error [m] a stable run must stay within (default 1.0; the paper preset starts 2 m off the circle)")
    r.add_argument("--seed", type=int, default=0, help="seed of the samples (default 0)")
    r.add_argument("--out", required=True, help="output directory")
    r.add_argument("--resume", action="store_true", help="continue an interrupted study in --out")
    r.add_argument("--chunk", type=int, default=None, help="members per compiled call")
    r.add_argument("--quiet", action="store_true", help="no progress bar")

    c = sub.add_parser("config", help="print the fully resolved configuration as TOML")
    c.add_argument("--preset", default=None, help="base preset (default: paper)")
    _common(c)
    return ap


def _resolve(args, extra: list[str]):
    sets = list(getattr(args, "set", []) or [])
    if getattr(args, "model", None):
        sets.append(f"sim.model={args.model}")
    if getattr(args, "mechanism", None):
        sets.append(f"adapt.mechanism={args.mechanism}")
    return load_config(getattr(args, "config", None), sets + extra, preset=getattr(args, "preset", None))


def _enable_x64(on: bool) -> str:
    import jax

    if on:
        jax.config.update("jax_enable_x64", True)
    return "float64" if on else "float32"


def _log_arrays(log, model: str) -> dict:
    arrays = {k: np.asarray(v) for k, v in log._asdict().items()}
    if model != "full":
        arrays.pop("rotor_speeds")
    return arrays


def _cmd_simulate(args) -> int:
    cfg = _resolve(args, [])
    out = Path(args.out)
    dtype = _enable_x64(args.x64)
    from ._params import c2
    from ._paper import _metrics_dict
    from ._simulate import simulate

    print(f"quadjax simulate: {cfg.adapt.mechanism}, {cfg.sim.model} model, {cfg.sim.duration:g} s at dt={cfg.sim.dt:g} s, {dtype}", flush=True)
    t0 = time.perf_counter()
    r = simulate(cfg, log=True)
    r.metrics.l2_e.block_until_ready()
    wall = time.perf_counter() - t0
    m = _metrics_dict(r.metrics)
    C2 = np.asarray(c2(cfg.quad), dtype=np.float64)
    axes = ("roll", "pitch", "yaw")
    m.update(
        mechanism=cfg.adapt.mechanism,
        model=cfg.sim.model,
        dtype=dtype,
        wall_s=wall,
        gamma1_paper_units={a: float(g) for a, g in zip(axes, np.asarray(cfg.adapt.gamma_p) / C2**2)},
        gamma2_paper_units={a: float(g) for a, g in zip(axes, np.asarray(cfg.adapt.gamma_d) / C2**2)},
        units=dict(l2_e="deg", l2_ec="deg", l2_u="rad^2/s^2", pos_rms="m", max_angle_deg="deg"),
    )
    _atomic_write(out / "config.toml", config_to_toml(cfg))
    _atomic_npz(out / "run.npz", _log_arrays(r.log, cfg.sim.model))
    _atomic_write(out / "metrics.json", json.dumps(m, indent=2))
    if not args.no_plots:
        from ._plots import plot_run

        plot_run(r.log, out, title=cfg.adapt.mechanism)
    print(
        "L2[e] deg  roll {roll:.4f}  pitch {pitch:.4f}  yaw {yaw:.4f}".format(**m["l2_e"])
        + f"   position RMS {m['pos_rms_total']:.4f} m   ({wall:.2f} s)"
    )
    print(f"wrote {out}/run.npz, metrics.json, config.toml" + ("" if args.no_plots else ", figures"))
    return 0


def _cmd_paper(args) -> int:
    cfg = _resolve(args, [])
    out = Path(args.out)
    dtype = _enable_x64(args.x64)
    from ._paper import LABELS, TABLE_ORDER, ordering_claims, run_paper, tables_markdown
    from ._plots import plot_paper

    print(f"quadjax paper: 4 mechanisms, {cfg.sim.model} model, {cfg.sim.duration:g} s at dt={cfg.sim.dt:g} s, {dtype}", flush=True)
    results, logs = run_paper(cfg, progress=lambda s: print(s, flush=True))
    claims = ordering_claims(results)
    header = (
        f"# quadjax reproduction of Espinoza-Fraire et al. (2021), Tables 1–3\n\n"
        f"Model: {cfg.sim.model}; dtype: {dtype}; horizon {cfg.sim.duration:g} s; dt {cfg.sim.dt:g} s; "
        f"integrator {cfg.sim.integrator}. Resolved configuration in `config.toml`.\n"
    )
    _atomic_write(out / "config.toml", config_to_toml(cfg))
    _atomic_write(out / "tables.md", tables_markdown(results, claims, header))
    from ._paper import PAPER_TABLES

    _atomic_write(
        out / "tables.json",
        json.dumps(dict(model=cfg.sim.model, dtype=dtype, ours=results, paper={a: {m: dict(l2_e=v[0], l2_u=v[1]) for m, v in t.items()} for a, t in PAPER_TABLES.items()}, claims=claims, config=config_to_dict(cfg)), indent=2),
    )
    for m, log in logs.items():
        _atomic_npz(out / f"run_{m}.npz", _log_arrays(log, cfg.sim.model))
    print("writing figures ...", flush=True)
    plot_paper(logs, out)
    print()
    print(f"{'L2[e] deg':<14}" + "".join(f"{a:>10}" for a in TABLE_ORDER) + f"{'  L2[u] pitch':>14}{'roll':>10}{'yaw':>10}")
    for m, r in results.items():
        print(f"{LABELS[m]:<14}" + "".join(f"{r['l2_e'][a]:>10.4f}" for a in TABLE_ORDER) + f"{r['l2_u']['pitch']:>14.4g}{r['l2_u']['roll']:>10.4g}{r['l2_u']['yaw']:>10.4g}")
    print()
    held = sum(c["holds"] for c in claims)
    print(f"paper's ordering claims holding here: {held}/{len(claims)}")
    for c in claims:
        print(f"  [{'holds' if c['holds'] else 'fails'}] {c['claim']}   (ours: {c['ours']})")
    print(f"\nwrote {out}/tables.md, tables.json, config.toml, run_*.npz and figures fig04-fig26")
    return 0


def _cmd_sweep(args) -> int:
    from ._sweep import METRIC_COLUMNS, load_sweep_spec, sweep

    cfg, spec = load_sweep_spec(args.spec, args.set)
    if args.index not in METRIC_COLUMNS:
        raise ConfigError("--index", args.index, "must be one of " + ", ".join(METRIC_COLUMNS))
    if args.chunk is not None and args.chunk < 1:
        raise ConfigError("--chunk", args.chunk, "must be an integer >= 1")
    dtype = _enable_x64(args.x64)
    from ._sweep import design_points

    n = design_points(spec).shape[0]
    print(f"quadjax sweep: {n} members x {len(spec.mechanisms)} mechanisms ({spec.design}), {cfg.sim.model} model, {cfg.sim.duration:g} s, {dtype}", flush=True)
    res = sweep(cfg, spec, args.out, resume=args.resume, chunk=args.chunk, progress=not args.quiet)
    out = Path(args.out)
    from ._plots import best_table, plot_sweep

    plot_sweep(res, spec, out, args.index)
    _atomic_write(out / "best.md", best_table(res, spec, args.index))
    status = res.column("status")
    print(f"{int((status == 'diverged').sum())} of {len(status)} runs diverged")
    print(f"wrote {out}/results.csv, manifest.json, best.md and plots")
    return 0


def _parse_float(key: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ConfigError(key, text, "must be a number") from None
    if not np.isfinite(v):
        raise ConfigError(key, text, "must be finite")
    return v


def _cmd_tune(args) -> int:
    from ._tune import CostWeights, Robust, expand_params

    cfg = _resolve(args, [])
    mech = cfg.adapt.mechanism
    names = [n for n in args.params.split(",") if n.strip()]
    expand_params(names, mech)
    if args.steps <= 0:
        raise ConfigError("--steps", args.steps, "must be an integer > 0")
    if args.starts < 1:
        raise ConfigError("--starts", args.starts, "must be an integer >= 1")
    if args.lr <= 0:
        raise ConfigError("--lr", args.lr, "must be > 0")
    sm = args.smoothing.split(":")
    if len(sm) != 2:
        raise ConfigError("--smoothing", args.smoothing, "must look like FROM:TO, e.g. 1e-2:1e-5")
    smoothing = (_parse_float("--smoothing", sm[0]), _parse_float("--smoothing", sm[1]))
    if min(smoothing) < 0 or (smoothing[0] > 0) != (smoothing[1] > 0):
        raise ConfigError("--smoothing", args.smoothing, "both >= 0, and both > 0 or both 0")
    bounds = {}
    for b in args.bounds:
        if "=" not in b or ":" not in b.split("=", 1)[1]:
            raise ConfigError("--bounds", b, "must look like KEY=LOW:HIGH")
        k, r = b.split("=", 1)
        lo, hi = r.split(":", 1)
        bounds[k.strip()] = (_parse_float("--bounds", lo), _parse_float("--bounds", hi))
    w = {}
    for item in filter(None, args.weights.split(",")):
        if "=" not in item:
            raise ConfigError("--weights", item, "must look like name=value with name in e, ec, pos, u")
        k, v = item.split("=", 1)
        if k.strip() not in ("e", "ec", "pos", "u"):
            raise ConfigError("--weights", k, "must be one of e, ec, pos, u")
        w[k.strip()] = _parse_float("--weights", v)
        if w[k.strip()] < 0:
            raise ConfigError("--weights", item, "must be >= 0")
    weights = CostWeights(**w)
    if args.robust < 0:
        raise ConfigError("--robust", args.robust, "must be an integer >= 0")
    robust = Robust(samples=args.robust, risk=args.risk, seed=args.seed) if args.robust else None
    out = Path(args.out)
    dtype = _enable_x64(args.x64)
    from ._paper import _metrics_dict
    from ._plots import plot_tune
    from ._simulate import simulate
    from ._tune import tune, tuning_cost

    # Checks of the parameters against the config happen inside tune() before compiling.
    print(f"quadjax tune: {mech}, {cfg.sim.model} model, {cfg.sim.duration:g} s, {dtype}; params {args.params}; {args.steps} steps x {args.starts} start(s)", flush=True)
    res = tune(cfg, names, steps=args.steps, learning_rate=args.lr, weights=weights, smoothing=smoothing, starts=args.starts, seed=args.seed, bounds=bounds, robust=robust)
    before = simulate(cfg, log=True)
    after = simulate(res.config, log=True)
    mb, ma = _metrics_dict(before.metrics), _metrics_dict(after.metrics)
    mb["cost"] = float(tuning_cost(before.metrics, cfg, weights))
    ma["cost"] = float(tuning_cost(after.metrics, res.config, weights))
    _atomic_write(out / "config.toml", config_to_toml(res.config))
    _atomic_write(out / "config_initial.toml", config_to_toml(cfg))
    _atomic_write(out / "history.json", json.dumps(dict(res.history, initial_values=res.initial_values, tuned_values=res.tuned_values, initial_cost=res.initial_cost, tuned_cost=res.tuned_cost), indent=2))
    _atomic_write(out / "metrics.json", json.dumps(dict(mechanism=mech, dtype=dtype, before=mb, after=ma, weights=dataclasses.asdict(weights)), indent=2))
    plot_tune(res.history, before.log, after.log, out)
    print(f"cost (exact mode): {mb['cost']:.5g} -> {ma['cost']:.5g}")
    for k in res.keys:
        print(f"  {k:<22} {res.initial_values[k]:.6g} -> {res.tuned_values[k]:.6g}")
    print(f"wrote {out}/config.toml (run it with quadjax simulate), history.json, metrics.json, convergence.png, before_after.png")
    return 0


def _cmd_robustness(args) -> int:
    from ._robust import parse_perturbation, report_markdown, robustness, sample_perturbations

    extra = []
    if args.disturbance:
        extra.append(f"disturbance.kind={args.disturbance}")
    if args.noise:
        extra.append(f"noise.kind={args.noise}")
    sets = list(args.set)
    args.set = extra + sets  # kinds first, so --set disturbance.* applies to the new kind
    cfg = _resolve(args, [])
    perturbs = [parse_perturbation(p) for p in args.perturb]
    mechs = [m.strip() for m in args.mechanisms.split(",") if m.strip()]
    for m in mechs:
        if m not in MECHANISMS:
            raise ConfigError("--mechanisms", m, "must be among " + ", ".join(map(repr, MECHANISMS)))
    if not (args.bound > 0 and np.isfinite(args.bound)):
        raise ConfigError("--bound", args.bound, "must be a finite number > 0")
    if args.chunk is not None and args.chunk < 1:
        raise ConfigError("--chunk", args.chunk, "must be an integer >= 1")
    sample_perturbations(cfg, perturbs, args.samples, args.seed)  # all checks, before compiling
    dtype = _enable_x64(args.x64)
    print(f"quadjax robustness: {args.samples} samples x {len(mechs)} mechanisms, {cfg.sim.model} model, {cfg.sim.duration:g} s, {dtype}; " + ", ".join(p.text() for p in perturbs), flush=True)
    rep = robustness(cfg, perturbs, args.samples, mechanisms=mechs, seed=args.seed, bound=args.bound, out=args.out, resume=args.resume, chunk=args.chunk, progress=not args.quiet)
    out = Path(args.out)
    header = (
        "# Robustness report\n\n"
        f"{args.samples} seeded samples (seed {args.seed}) per mechanism; perturbations: "
        + (", ".join(p.text() for p in perturbs) or "none")
        + f"; disturbance: {type(cfg.disturbance).__name__}; noise: {type(cfg.noise).__name__}; "
        f"{cfg.sim.model} model, {cfg.sim.duration:g} s. Per-sample table: `results.csv`.\n"
    )
    _atomic_write(out / "report.md", report_markdown(rep, perturbs, header))
    _atomic_write(out / "report.json", json.dumps(dict(summary=rep.summary, perturbations=[p.text() for p in perturbs], samples=args.samples, seed=args.seed, config=config_to_dict(cfg)), indent=2))
    from ._plots import plot_robustness

    plot_robustness(rep.result, mechs, out)
    from ._paper import LABELS

    print(f"{'mechanism':<14}{'stable':>9}{'within':>9}{'med pitch L2[e]':>17}{'p90':>9}{'med pos RMS':>13}")
    for m, s in rep.summary.items():
        ix = s["indices"]
        print(f"{LABELS[m]:<14}{100 * s['stable']:>8.1f}%{100 * s['within_bound']:>8.1f}%{ix.get('l2_e_pitch', {}).get('median', float('nan')):>17.4f}{ix.get('l2_e_pitch', {}).get('p90', float('nan')):>9.4f}{ix.get('pos_rms_total', {}).get('median', float('nan')):>13.4f}")
    print(f"wrote {out}/report.md, report.json, results.csv, manifest.json and plots")
    return 0


def _cmd_config(args) -> int:
    cfg = _resolve(args, [])
    sys.stdout.write(config_to_toml(cfg))
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return {"simulate": _cmd_simulate, "paper": _cmd_paper, "sweep": _cmd_sweep, "tune": _cmd_tune, "robustness": _cmd_robustness, "config": _cmd_config}[args.cmd](args)
    except ConfigError as exc:
        print(f"quadjax: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("quadjax: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
