"""``quadjax sensitivity``: local elasticities and global Sobol' indices of the L2 indices
for each mechanism, as ``sensitivity.md``, ``sensitivity.json`` (strict JSON) and one
figure per mechanism.  The study itself is ``_sensitivity.sensitivity``; the ranked
table (``sensitivity_markdown``) and the figures (``plot_sensitivity``) are here.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from ..config._advice import advice_markdown
from ..core._errors import ConfigError
from ..core._registry import label_of, name_of, names
from ._commands import atomic_write, resolve, run_dtype
from ._outdir import check_out, staged_output

__all__ = ["cmd_sensitivity", "sensitivity_markdown", "plot_sensitivity", "ranking", "parse_range"]

#: The indices the figure shows elasticities of (all are in the table and the JSON).
FIGURE_INDICES = ("l2_e_roll", "l2_e_pitch", "l2_e_yaw", "pos_rms_total")


def _mean_over_indices(matrix) -> np.ndarray:
    """Mean over the defined (non-NaN) indices of an (indices × params) matrix."""
    m = np.asarray(matrix, dtype=np.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a column with no defined index is NaN
        return np.nanmean(m, axis=0)


def ranking(entry: dict) -> list[dict]:
    """The parameters of one mechanism's entry, most influential first: ranked by the
    mean total Sobol' index over the L2 indices; where those are undefined (runs diverged,
    or one parameter) by the total index of the divergence indicator, then by the largest
    |elasticity| (undefined too when the nominal run diverged)."""
    el, so = entry["elasticities"], entry["sobol"]
    E = np.asarray(el["elasticity"], dtype=np.float64)
    st, s1 = _mean_over_indices(so["total_order"]), _mean_over_indices(so["first_order"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        emax = np.nanmax(np.abs(E), axis=0)
    div = np.asarray(so.get("divergence", {}).get("total_order", [np.nan] * len(so["params"])), dtype=np.float64)
    rows = []
    for j, p in enumerate(so["params"]):
        col = np.where(np.isnan(E[:, j]), -np.inf, np.abs(E[:, j]))
        where = el["indices"][int(np.argmax(col))] if np.isfinite(col).any() else None
        rows.append(
            dict(
                p,
                mean_st=float(st[j]),
                mean_s1=float(s1[j]),
                max_abs_elasticity=float(emax[j]),
                at=where,
                divergence_st=float(div[j]),
            )
        )
    key = lambda r: tuple(-np.nan_to_num(r[k], nan=-1.0) for k in ("mean_st", "divergence_st", "max_abs_elasticity"))  # noqa: E731
    return sorted(rows, key=key)


def _fmt(x) -> str:
    return "—" if x is None or not np.isfinite(x) else f"{x:.3g}"


def _matrix_md(title: str, keys, indices, matrix) -> list[str]:
    m = np.asarray(matrix, dtype=np.float64)
    lines = [
        f"<details><summary>{title}</summary>\n",
        "| parameter | " + " | ".join(indices) + " |",
        "|---|" + "---:|" * len(indices),
    ]
    lines += [f"| `{k}` | " + " | ".join(_fmt(v) for v in m[:, j]) + " |" for j, k in enumerate(keys)]
    return lines + ["\n</details>\n"]


def nominal_text(el: dict) -> str:
    """How the nominal run of the elasticities ended, for a report line."""
    if el["ok"]:
        return ""
    return (
        f" (the nominal run DIVERGED at {el.get('fail_time', float('nan')):.4g} s: its indices cover only the time "
        "before it failed, so it has no elasticities)"
    )


def sobol_text(so: dict) -> str:
    """How many runs the Sobol' indices come from, and how many diverged."""
    if not so["runs"]:
        return "Sobol' indices not estimated"
    return (
        f"Sobol' indices from {so['runs']} runs ({so['samples']} samples, seed {so['seed']}; "
        f"{so['diverged']} of {so['runs']} diverged)"
    )


def _mechanism_md(name: str, entry: dict) -> list[str]:
    el, so = entry["elasticities"], entry["sobol"]
    keys = [p["key"] for p in so["params"]]
    lines = [
        f"## {label_of(name)} (`{name}`)\n",
        f"Elasticities in {el['mode']} mode{nominal_text(el)}; {sobol_text(so)}.\n",
        "| rank | parameter | value | unit | range (×) | mean S1 | mean ST | max \\|∂log L/∂log p\\| | at index "
        "| ST of divergence |",
        "|---:|---|---:|---|---|---:|---:|---:|---|---:|",
    ]
    for i, r in enumerate(ranking(entry), 1):
        v = r["value"] if isinstance(r["value"], list) else _fmt(r["value"])
        lo, hi = r["range"]
        lines.append(
            f"| {i} | `{r['key']}` | {v} | {r['unit']} | {lo:g}–{hi:g} | {_fmt(r['mean_s1'])} | "
            f"{_fmt(r['mean_st'])} | {_fmt(r['max_abs_elasticity'])} | {r['at'] or '—'} | {_fmt(r['divergence_st'])} |"
        )
    lines.append("")
    if so.get("note"):
        lines.append(f"**No Sobol' indices of the L2 indices**: {so['note']}.\n")
    if so["diverged"]:
        lines.append(
            "*ST of divergence*: the total index of the divergence indicator, i.e. which parameters decide "
            "whether the loop diverges.\n"
        )
    lines += _matrix_md("Elasticities ∂ log L / ∂ log p (rows: parameters)", keys, el["indices"], el["elasticity"])
    lines += _matrix_md("Total Sobol' indices ST", keys, so["indices"], so["total_order"])
    lines += _matrix_md("First-order Sobol' indices S1", keys, so["indices"], so["first_order"])
    return lines


def sensitivity_markdown(report: dict, header: str = "") -> str:
    """The ranked tables of a ``sensitivity`` report (one section per mechanism; "—"
    where an index is not defined, e.g. an index that is identically 0)."""
    lines = ["# Sensitivity of the L2 indices\n", header] if header else ["# Sensitivity of the L2 indices\n"]
    lines.append(
        "Mean S1 / ST: first-order and total Sobol' indices averaged over the L2 indices that vary "
        "(each parameter log-uniform over its range); elasticity: the local ∂ log L / ∂ log p at the "
        "config's values (+1: a 1 % increase of p raises L by 1 %).\n"
    )
    for name, entry in report.items():
        lines += _mechanism_md(name, entry)
    notes = list(dict.fromkeys(m for entry in report.values() for m in entry.get("advice", ())))
    return "\n".join(lines) + "\n" + advice_markdown(notes)


def _bars(ax, labels, series: dict, colours, xlabel: str, invert: bool = True):
    y, h = np.arange(len(labels)), 0.8 / max(1, len(series))
    for i, ((name, vals), c) in enumerate(zip(series.items(), colours)):
        ax.barh(
            y + (i - (len(series) - 1) / 2) * h, np.nan_to_num(np.asarray(vals, dtype=float)), h, label=name, color=c
        )
    ax.set_yticks(y, labels, fontsize=8)
    if invert:  # the first (most influential) at the top; a shared y axis is inverted once
        ax.invert_yaxis()
    ax.axvline(0.0, color="k", lw=0.6)
    ax.set_xlabel(xlabel)
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(axis="x", alpha=0.3)


def _label(row: dict) -> str:
    v = row["value"]
    shown = f"{v:g}" if not isinstance(v, list) else "[" + ", ".join(f"{x:g}" for x in v) + "]"
    unit = row.get("unit", "")
    return f"{row['key']} = {shown}" + (f" {unit}" if unit and unit != "-" else "")


def plot_sensitivity(report: dict, out) -> list[Path]:
    """One figure per mechanism, ``<out>/<mechanism>_sensitivity.png``: ranked bars of
    the mean S1 and ST (left) and of the elasticities of L2[e] per axis and of the
    position RMS (right)."""
    from ..viz._figures import pyplot, save_figure

    plt, out, paths = pyplot(), Path(out), []
    for name, entry in report.items():
        rows, el = ranking(entry), entry["elasticities"]
        keys = [r["key"] for r in rows]
        col = {p["key"]: j for j, p in enumerate(el["params"])}
        E = np.asarray(el["elasticity"], dtype=np.float64)
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 0.45 * len(keys) + 2.2), sharey=True)
        left = {"S1 (first order)": [r["mean_s1"] for r in rows], "ST (total)": [r["mean_st"] for r in rows]}
        if entry["sobol"]["diverged"]:
            left[f"ST of divergence ({entry['sobol']['diverged']}/{entry['sobol']['runs']} runs)"] = [
                r["divergence_st"] for r in rows
            ]
        _bars(
            a1,
            [_label(r) for r in rows],
            left,
            ("tab:blue", "tab:orange", "tab:brown"),
            "Sobol' index, mean over the L2 indices",
        )
        series = {ix: [E[el["indices"].index(ix), col[k]] for k in keys] for ix in FIGURE_INDICES}
        _bars(
            a2,
            [_label(r) for r in rows],
            series,
            ("tab:red", "tab:green", "tab:purple", "tab:gray"),
            "elasticity ∂ log L / ∂ log p",
            False,
        )
        so = entry["sobol"]
        state = (
            [f"{so['diverged']} of {so['runs']} Sobol' runs diverged"]
            if so["runs"]
            else ["no Sobol' runs (one parameter)"]
        )
        state += [] if el["ok"] else [f"nominal run DIVERGED at {el.get('fail_time', float('nan')):.3g} s"]
        fig.suptitle(f"{label_of(name)}: sensitivity of the L2 indices (ranked by mean ST; {'; '.join(state)})")
        fig.tight_layout()
        path = out / f"{name}_sensitivity.png"
        save_figure(fig, path)
        paths.append(path)
    return paths


def parse_range(text: str | None) -> tuple[float, float] | None:
    """``--range LO:HI``: the factor range of every parameter (``None``: ``× [1/2, 2]``)."""
    if text is None:
        return None
    parts = text.split(":")
    try:
        lo, hi = (float(p) for p in parts)
    except ValueError:
        raise ConfigError("--range", text, "must look like LO:HI factors, e.g. 0.5:2") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
        raise ConfigError("--range", text, "factors must be finite with 0 < LO < HI")
    return lo, hi


def _console_line(name: str, entry: dict) -> str:
    """One mechanism's console summary: the top parameters and what diverged."""
    el, so = entry["elasticities"], entry["sobol"]
    rows = ranking(entry)[:3]
    if so["runs"] and not so["diverged"]:
        top = "most influential (mean ST): " + ", ".join(f"{r['key']} ({_fmt(r['mean_st'])})" for r in rows)
    elif so["diverged"]:
        top = "no Sobol' indices of the L2 indices; decides divergence (ST): " + ", ".join(
            f"{r['key']} ({_fmt(r['divergence_st'])})" for r in rows
        )
    else:
        top = "Sobol' skipped (one parameter); elasticity max |∂log L/∂log p|: " + ", ".join(
            f"{r['key']} ({_fmt(r['max_abs_elasticity'])})" for r in rows
        )
    tail = f"; {so['diverged']} of {so['runs']} Sobol' runs diverged" if so["runs"] else ""
    tail += "" if el["ok"] else f"; nominal run DIVERGED at {el.get('fail_time', float('nan')):.4g} s (no elasticities)"
    return f"  {label_of(name):<14} {top}{tail}"


def cmd_sensitivity(args) -> int:
    from ..config._configfile import config_to_dict, config_to_toml
    from ..config._jsonio import dumps_strict
    from ..config._provenance import provenance
    from ..studies._dask import dask_client
    from ..studies._sensitivity import check_request, sensitivity
    from ._rerun import write_command

    cfg = resolve(args)
    out = check_out(args.out)
    mechs = (
        list(names("mechanism"))
        if args.mechanisms is None
        else [m.strip() for m in args.mechanisms.split(",") if m.strip()]
    )
    if not mechs:
        raise ConfigError(
            "--mechanisms", args.mechanisms, "must name at least one of " + ", ".join(map(repr, names("mechanism")))
        )
    params = None if args.params is None else [p for p in args.params.split(",") if p.strip()]
    if params is not None and not params:
        raise ConfigError("--params", args.params, "name at least one parameter")
    span = parse_range(args.range)
    check_request(cfg, mechs, params, args.samples, span)
    dtype = run_dtype(args, cfg)
    print(
        f"quadjax sensitivity: {', '.join(mechs)}; {name_of(cfg.model)} model, {cfg.sim.duration:g} s, {dtype}; "
        f"{args.samples} Sobol' samples",
        flush=True,
    )
    with dask_client(getattr(args, "dask", None)) as executor:  # connected and checked before anything runs
        report = sensitivity(
            cfg, mechs, params, args.samples, span, args.seed, progress=not args.quiet, executor=executor
        )
    header = f"{name_of(cfg.model)} model, {cfg.sim.duration:g} s horizon, {dtype}.\n"
    prov = provenance(dtype)
    with staged_output(out, "sensitivity", prov) as tmp:
        atomic_write(tmp / "sensitivity.md", sensitivity_markdown(report, header))
        atomic_write(
            tmp / "sensitivity.json",
            dumps_strict(dict(config=config_to_dict(cfg), dtype=dtype, mechanisms=report, provenance=prov)),
        )
        atomic_write(tmp / "config.toml", config_to_toml(cfg, precision=dtype, provenance=prov))
        write_command(tmp, args, "config.toml", dtype, mechanisms=",".join(mechs))
        plot_sensitivity(report, tmp)
    for m, entry in report.items():
        print(_console_line(m, entry))
    print(
        f"wrote {out}/sensitivity.md, sensitivity.json, config.toml, command.json and "
        + ", ".join(f"{m}_sensitivity.png" for m in report)
    )
    return 0
