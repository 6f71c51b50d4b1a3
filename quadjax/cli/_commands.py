"""The single-run commands of the command line (``simulate``, ``paper``, ``config``) and
the helpers every command shares: resolving a config from the arguments, the float dtype,
atomic output files.

Every name and value is checked (``ConfigError``) before anything is compiled or
written: the config, the options, ``--out`` (``check_out``) and that every number
survives the cast to the run's dtype.  The results are computed first and then written
into a staged directory that replaces ``--out`` only when complete (``staged_output``).
"""

from __future__ import annotations

import io
import json
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import jax
import numpy as np

from ..config._advice import advice_markdown, advice_of
from ..config._configfile import (
    config_to_dict,
    config_to_toml,
    load_config,
    load_paper_configs,
    load_precision,
    paper_table,
    resolved_preset,
)
from ..config._jsonio import dumps_strict
from ..config._provenance import provenance
from ..config._validate import validate
from ..core._errors import ConfigError
from ..core._metrics import index_fields
from ..core._models import has_rotor_speeds
from ..core._registry import label_of, lookup, name_of
from ..core._vehicle import c2
from ..studies._store import atomic_write
from ._outdir import check_out, staged_output
from ._rerun import write_command

__all__ = [
    "cmd_simulate",
    "cmd_paper",
    "cmd_config",
    "front_sets",
    "resolve",
    "enable_x64",
    "atomic_write",
    "atomic_npz",
    "npz_arrays",
    "check_name",
    "run_dtype",
    "set_precision",
]

_AXES = ("roll", "pitch", "yaw")


def check_name(family: str, name: str, option: str) -> str:
    """``name`` if it is registered in ``family``, else the one-line ``ConfigError``."""
    lookup(family, name, option)
    return name


def front_sets(args) -> list[str]:
    """The variant choices from the options, as ``--set`` items that go first (so that
    ``--mechanism mit_sm --set mechanism.beta_p=0.01`` sets the new mechanism's number)."""
    out = []
    for option, family, key in (
        ("mechanism", "mechanism", "mechanism"),
        ("model", "model", "model"),
        ("disturbance", "disturbance", "disturbance.kind"),
        ("noise", "noise", "noise.kind"),
    ):
        value = getattr(args, option, None)
        if value is not None:
            out.append(f"{key}={json.dumps(check_name(family, value, '--' + option))}")
    return out


def resolve(args):
    """The validated ``Config`` of a command's CONFIG, ``--preset``, options and ``--set``."""
    sets = front_sets(args) + list(getattr(args, "set", []) or [])
    return load_config(getattr(args, "config", None), sets, preset=getattr(args, "preset", None))


def run_dtype(args, *configs, recorded: str | None = None) -> str:
    """The run's float dtype, every config checked against it: float64 with ``--x64``,
    else what the config file's ``[run] precision`` (or ``--set run.precision=...``)
    records (``recorded``: what the command read elsewhere, e.g. a sweep spec's base
    file), else the default (float32 unless x64 is on already).  The command line
    restores the process's x64 setting when the command is over (``_cli``)."""
    want: str | None
    if getattr(args, "x64", False):
        want = "float64"
    elif recorded is not None:
        want = recorded
    else:
        want = load_precision(getattr(args, "config", None), list(getattr(args, "set", []) or []))
    dtype = set_precision(want)
    for cfg in configs:
        validate(cfg, np.dtype(dtype))
    return dtype


def set_precision(precision: str | None) -> str:
    """Switch JAX's x64 on for ``"float64"``, off for ``"float32"`` (``None``: leave it);
    the name of the float dtype the runs will use."""
    import jax

    from ..core._simulate import float_dtype

    if precision is not None:
        jax.config.update("jax_enable_x64", precision == "float64")
    return np.dtype(float_dtype()).name


def enable_x64(on: bool) -> str:
    """Turn on float64 if asked; the name of the float dtype the runs will use."""
    return set_precision("float64" if on else None)


def atomic_npz(path: Path, arrays: dict) -> None:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write(path, buf.getvalue())


def npz_arrays(log, model) -> dict:
    """A run's log as arrays; a model without rotor speeds (``has_rotor_speeds = False``,
    the reduced one) has none to keep."""
    arrays = {k: np.asarray(v) for k, v in log._asdict().items()}
    if not has_rotor_speeds(model):
        arrays.pop("rotor_speeds")
    return arrays


def _per_axis(v) -> dict:
    return {a: float(x) for a, x in zip(_AXES, np.asarray(v, dtype=np.float64))}


def _run_metrics(cfg, r, dtype: str, wall: float) -> dict:
    from ..studies._paper import metrics_dict

    C2 = np.asarray(c2(cfg.quad), dtype=np.float64)
    m = metrics_dict(r.metrics)
    m.update(
        mechanism=name_of(cfg.mechanism),
        model=name_of(cfg.model),
        dtype=dtype,
        wall_s=wall,
        gamma1_paper_units=_per_axis(np.asarray(cfg.adapt.gamma_p) / C2**2),
        gamma2_paper_units=_per_axis(np.asarray(cfg.adapt.gamma_d) / C2**2),
        units={f.column or f.name: f.unit for f in r.metrics.fields},  # the config's metrics
    )
    return m


def _l2_line(m: dict, fields) -> str:
    """The paper's L2[e] and the position RMS; a config whose metrics have neither shows its
    first scalar indices instead (``fields``: the run's ``Metrics.fields``)."""
    if "l2_e" in m and "pos_rms_total" in m:
        return (
            "L2[e] deg  roll {roll:.4f}  pitch {pitch:.4f}  yaw {yaw:.4f}".format(**m["l2_e"])
            + f"   position RMS {m['pos_rms_total']:.4f} m"
        )
    units = m.get("units", {})
    shown = []
    for k in dict.fromkeys(f.column or f.name for f in fields):
        v = m.get(k)
        if v is None:
            continue
        vals = v.values() if isinstance(v, dict) else [v]
        if all(isinstance(x, (int, float)) for x in vals):
            text = "  ".join(f"{a} {x:.4g}" for a, x in v.items()) if isinstance(v, dict) else f"{v:.4g}"
            shown.append(f"{k} {text} {units.get(k, '')}".rstrip())
    return "   ".join(shown[:3])


def _simulate_summary(m: dict, fields) -> None:
    """The console summary: the indices, or for a diverged run the failure first and its
    partial indices labelled as such."""
    if m["status"] != "diverged":
        print(f"status ok   {_l2_line(m, fields)}   ({m['wall_s']:.2f} s)")
        return
    print(
        f"status DIVERGED ({m['fail_reason']}) at {m['fail_time']:.4g} s: the run did not finish; its indices are "
        "not results "
        '(null in metrics.json; the partial ones under "partial")'
    )
    partial = _l2_line(m["partial"], fields)
    print(f"  partial, over [t0, {m['fail_time']:.4g} s) only: {partial}   ({m['wall_s']:.2f} s)")


def cmd_simulate(args) -> int:
    cfg = resolve(args)
    out = check_out(args.out)
    dtype = run_dtype(args, cfg)
    from ..config._run import simulate

    mech, model = name_of(cfg.mechanism), name_of(cfg.model)
    print(
        f"quadjax simulate: {mech}, {model} model, {cfg.sim.duration:g} s at dt={cfg.sim.dt:g} s, {dtype}", flush=True
    )
    t0 = time.perf_counter()
    r = simulate(cfg, log=True)
    jax.block_until_ready(r.metrics)
    m = _run_metrics(cfg, r, dtype, time.perf_counter() - t0)
    m["advice"] = advice_of([cfg])  # what simulate() warned about
    m["provenance"] = prov = provenance(dtype)
    with staged_output(out, "simulate", prov) as tmp:
        atomic_write(tmp / "config.toml", config_to_toml(cfg, precision=dtype, provenance=prov))
        write_command(tmp, args, "config.toml", dtype)
        atomic_npz(tmp / "run.npz", npz_arrays(r.log, cfg.model))
        atomic_write(tmp / "metrics.json", dumps_strict(m, indent=2))
        if not args.no_plots:
            from ..viz._plots import plot_run

            plot_run(r.log, tmp, title=label_of(cfg.mechanism), cfg=cfg, fmt=args.format, metrics=r.metrics)
    _simulate_summary(m, r.metrics.fields)
    print(f"wrote {out}/run.npz, metrics.json, config.toml, command.json" + ("" if args.no_plots else ", figures"))
    return 0


def _paper_main(args, sets, configs) -> str:
    """The mechanism the file or preset names: whose config is written as config.toml."""
    try:
        with warnings.catch_warnings():  # the same keys were loaded (and warned about) already
            warnings.simplefilter("ignore")
            own = name_of(load_config(args.config, sets, preset=args.preset).mechanism)
    except ConfigError:  # only picks which of the resolved configs is shown as config.toml
        own = None
    return own if own is not None and own in configs else next(iter(configs))


def _paper_json(configs, main: str, results, claims, dtype: str, notes=(), prov: dict | None = None) -> str:
    from ..studies._paper import PAPER_TABLES, failure_text

    paper = {a: {m: dict(l2_e=v[0], l2_u=v[1]) for m, v in t.items()} for a, t in PAPER_TABLES.items()}
    cfg = configs[main]
    gone = {
        m: dict(fail_time=r["fail_time"], fail_reason=r["fail_reason"], text=failure_text(r))
        for m, r in results.items()
        if failure_text(r)
    }
    return dumps_strict(
        dict(
            model=name_of(cfg.model),
            dtype=dtype,
            diverged=gone,
            ours=results,
            paper=paper,
            claims=claims,
            advice=list(notes),
            config=config_to_dict(cfg),
            configs={m: config_to_dict(c) for m, c in configs.items()},
            provenance=prov,
        ),
        indent=2,
    )


def _paper_summary(results, claims, out: Path, last_fig: int) -> None:
    from ..studies._paper import TABLE_ORDER, claim_counts, failure_text, is_diverged

    print()
    print(
        f"{'L2[e] deg':<14}"
        + "".join(f"{a:>10}" for a in TABLE_ORDER)
        + f"{'  L2[u] pitch':>14}{'roll':>10}{'yaw':>10}"
    )
    for m, r in results.items():
        if is_diverged(r):
            print(f"{label_of(m):<14}{failure_text(r)}: its indices are not results (partial ones in tables.md)")
            continue
        print(
            f"{label_of(m):<14}"
            + "".join(f"{r['l2_e'][a]:>10.4f}" for a in TABLE_ORDER)
            + f"{r['l2_u']['pitch']:>14.4g}{r['l2_u']['roll']:>10.4g}{r['l2_u']['yaw']:>10.4g}"
        )
    print()
    print(f"paper's ordering claims here: {claim_counts(claims)}")
    for c in claims:
        why = f"{c['why']}; " if c["why"] else ""
        print(f"  [{c['status']}] {c['claim']}   ({why}ours: {c['ours']})")
    print(
        f"\nwrote {out}/tables.md, tables.json, config.toml, config_*.toml, run_*.npz and figures "
        f"fig04-fig{last_fig:02d}"
    )


def _paper_header(cfg, dtype: str) -> str:
    return (
        "# quadjax reproduction of Espinoza-Fraire et al. (2021), Tables 1–3\n\n"
        f"Model: {name_of(cfg.model)}; dtype: {dtype}; horizon {cfg.sim.duration:g} s; dt {cfg.sim.dt:g} s; "
        f"integrator {name_of(cfg.integrator)}. Resolved configuration in `config.toml`, each mechanism's in "
        "`config_<mechanism>.toml`.\n"
    )


def _paper_configs(tmp: Path, configs, main: str, preset: str, dtype: str, prov: dict) -> None:
    """config.toml (the whole comparison: ``quadjax paper config.toml`` replays it) and
    config_<mechanism>.toml (one run each: ``quadjax simulate config_<m>.toml``)."""
    run: dict[str, Any] = dict(preset=preset, precision=dtype, provenance=prov)
    atomic_write(tmp / "config.toml", config_to_toml(configs[main], paper=paper_table(configs, main), **run))
    for m, c in configs.items():
        atomic_write(tmp / f"config_{m}.toml", config_to_toml(c, **run))


def _paper_files(
    tmp: Path,
    configs,
    main: str,
    results,
    logs,
    claims,
    dtype: str,
    fmt: str = "png",
    preset: str = "paper",
    prov: dict | None = None,
    notes=(),
) -> None:
    from ..studies._paper import tables_markdown
    from ..viz._plots import plot_paper

    cfg, prov = configs[main], prov or provenance(dtype)
    _paper_configs(tmp, configs, main, preset, dtype, prov)
    atomic_write(
        tmp / "tables.md",
        tables_markdown(results, claims, _paper_header(cfg, dtype), fields=index_fields(cfg.metrics))
        + advice_markdown(notes),
    )
    atomic_write(tmp / "tables.json", _paper_json(configs, main, results, claims, dtype, notes, prov))
    for m, log in logs.items():
        atomic_npz(tmp / f"run_{m}.npz", npz_arrays(log, configs[m].model))
    print("writing figures ...", flush=True)
    plot_paper(logs, tmp, configs=configs, fmt=fmt, results=results)


def cmd_paper(args) -> int:
    sets = front_sets(args) + list(args.set)
    configs = load_paper_configs(args.config, sets, preset=args.preset)
    main = _paper_main(args, sets, configs)
    cfg, out = configs[main], check_out(args.out)
    dtype = run_dtype(args, *configs.values())
    from ..config._memory import check_log_memory
    from ..studies._paper import ordering_claims, run_paper

    check_log_memory(list(configs.values()), dtype)  # every mechanism's log is kept

    print(
        f"quadjax paper: {len(configs)} mechanisms, {name_of(cfg.model)} model, {cfg.sim.duration:g} s at "
        f"dt={cfg.sim.dt:g} s, {dtype}",
        flush=True,
    )
    results, logs = run_paper(configs, progress=lambda s: print(s, flush=True))
    claims = ordering_claims(results)
    prov = provenance(dtype)
    with staged_output(out, "paper", prov) as tmp:
        _paper_files(
            tmp,
            configs,
            main,
            results,
            logs,
            claims,
            dtype,
            args.format,
            resolved_preset(args.config, args.preset),
            prov,
            advice_of(configs.values()),
        )
        write_command(tmp, args, "config.toml", dtype)
    _paper_summary(results, claims, out, 10 + 4 * len(logs))
    return 0


def cmd_config(args) -> int:
    cfg = resolve(args)
    dtype = run_dtype(args, cfg)  # the printed config runs as it is (float32 unless --x64)
    sys.stdout.write(config_to_toml(cfg, precision=dtype))
    return 0
