"""Figures and tables of the studies: sweeps (heatmaps on one colour scale per index,
index-vs-parameter scatter plots, ECDFs, best members), tuning (convergence, before/after)
and robustness (ECDFs, box plots, stable fraction).

Mechanisms are given by name (or as objects); labels and colours come from their classes.
Axes carry units: a metric column through ``plot.index_label``, a swept key through
``plot.key_label`` (its unit from the field metadata of ``cfg``).  Every plotting function
takes ``fmt`` (``"png"``, ``"pdf"``, ``"svg"``) and returns a ``Figures`` list.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..core._metrics import METRIC_COLUMNS
from ..core._registry import name_of
from ..studies._table import INDEX_DIRECTIONS, check_index, healthy, rank_members
from ._figures import Figures, log_arrays, mechanism_styles, pyplot, save_figure
from ._plot import (
    axis_log,
    ecdf_line,
    heatmap,
    index_label,
    key_label,
    log_colorbar,
    param_axis,
    result_grid,
    scatter_index,
    shared_norm,
    wants_log,
)

__all__ = ["plot_sweep", "best_table", "sweep_summary", "plot_tune", "plot_robustness", "ROBUST_INDICES"]

#: The built-in indices the robustness figures show; every other registered metric's
#: columns present in the result follow them (``_robust_indices``).
ROBUST_INDICES = ("l2_e_pitch", "l2_e_roll", "l2_e_yaw", "l2_ec_pitch", "pos_rms_total", "l2_u_pitch")


def _robust_indices(result) -> list[str]:
    builtin = set(METRIC_COLUMNS)
    extra = [c for c in result.columns if c in INDEX_DIRECTIONS and c not in builtin]
    return [c for c in ROBUST_INDICES if c in result.columns] + extra


def _grid(plt, n: int):
    rows = max(1, -(-n // 3))
    fig, axes = plt.subplots(rows, 3, figsize=(14, 3.75 * rows), layout="constrained", squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    return fig, axes


def _names(mechanisms) -> list[str]:
    return [m if isinstance(m, str) else name_of(m) for m in mechanisms]


def _row_mechanisms(result) -> np.ndarray:
    return np.asarray([r[0] for r in result.rows])


def _diverged(sel, ok) -> str:
    """``"3 of 16 diverged"`` for the members ``sel``."""
    return f"{int((sel & ~ok).sum())} of {int(sel.sum())} diverged"


def _param_log(result, spec, p) -> bool:
    """A log axis for swept key ``p``: declared (``scale = "log"``, a log-uniform design) or,
    for an explicit value list, chosen from the values (``plot.axis_log``)."""
    if p.scale == "log" or spec.design == "loguniform":
        return True
    return p.values is not None and axis_log(result.column(p.key).astype(float))


def _grids(result, k1, k2, index, mechs):
    """Per mechanism ``(xs, ys, Z, OK)`` of ``index``: the best healthy member per cell; for
    ``fail_time`` (larger is better) the latest failure per cell over every member (inf:
    a member of the cell never diverged)."""
    mech = _row_mechanisms(result)
    if INDEX_DIRECTIONS[index] == "max":
        return {m: result_grid(result, k1, k2, index, select=mech == m, best="max", stable_only=False) for m in mechs}
    return {m: result_grid(result, k1, k2, index, select=mech == m) for m in mechs}


def _heatmaps(plt, result, spec, mechs, styles, index, cfg, out, fmt):
    """One heatmap per mechanism over the first two swept keys, all on one colour scale
    (diverged cells grey with a red ×; for ``fail_time`` the cells that never diverged are
    the marked ones)."""
    k1, k2 = spec.params[0].key, spec.params[1].key
    mech, ok = _row_mechanisms(result), healthy(result)
    grids = _grids(result, k1, k2, index, mechs)
    masked = "never diverged" if INDEX_DIRECTIONS[index] == "max" else "diverged"
    norm = shared_norm([np.where(o, z, np.nan) for _, _, z, o in grids.values()])
    labels = [key_label(cfg, k, mechs) for k in (k1, k2)]
    logs = tuple(_param_log(result, spec, p) for p in spec.params[:2])
    extra = " (best over the other keys)" if len(spec.params) > 2 else ""
    figs = Figures()
    for m in mechs:
        xs, ys, grid, cell_ok = grids[m]
        cell_ok = cell_ok & np.isfinite(grid)
        fig, ax = plt.subplots(figsize=(6, 4.8), layout="constrained")
        log_colorbar(
            fig,
            heatmap(ax, xs, ys, grid, norm, ok=cell_ok, log=logs, masked=masked),
            ax,
            label=index_label(index) + extra,
        )
        if not cell_ok.all():
            ax.legend(loc="upper right", fontsize=8)
        ax.set(
            xlabel=labels[0],
            ylabel=labels[1],
            title=f"{styles[m][0]}: {index_label(index)} ({_diverged(mech == m, ok)})",
        )
        figs += save_figure(fig, out / f"heatmap_{m}_{index}.png", fmt)
    return figs


def _comparable(index, val, ok) -> np.ndarray:
    """What an ECDF or a box of ``index`` shows per member: a ``"min"`` index where healthy
    and +inf where diverged (beyond every healthy value); ``fail_time`` as it is (inf:
    never diverged)."""
    return val if INDEX_DIRECTIONS[index] == "max" else np.where(ok, val, np.inf)


def _ecdf(plt, result, mechs, styles, index, out, fmt):
    mech, val, ok = _row_mechanisms(result), result.column(index).astype(float), healthy(result)
    shown = _comparable(index, val, ok)
    fig, ax = plt.subplots(figsize=(6.5, 4.5), layout="constrained")
    for m in mechs:
        sel = mech == m
        ecdf_line(ax, shown[sel], count_inf=True, color=styles[m][1], label=f"{styles[m][0]} ({_diverged(sel, ok)})")
    fail = INDEX_DIRECTIONS[index] == "max"
    ylabel = "fraction of members diverged by t" if fail else "fraction of members ≤ x (a diverged one counts as +∞)"
    ax.set(xlabel=index_label(index), ylabel=ylabel, title=f"ECDF of {index_label(index)}", ylim=(0, 1.02))
    if wants_log(shown):
        ax.set_xscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return save_figure(fig, out / f"ecdf_{index}.png", fmt)


def _scatter(plt, result, spec, mechs, styles, index, cfg, out, fmt):
    """The index against each swept key (one panel per key), diverged members marked (for
    ``fail_time``: the members that never diverged)."""
    mech, val, ok = _row_mechanisms(result), result.column(index).astype(float), healthy(result)
    fail = INDEX_DIRECTIONS[index] == "max"
    top = "never diverged" if fail else "diverged"
    n = len(spec.params)
    cols = min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(
        rows, cols, figsize=(4.6 * cols, 3.8 * rows), squeeze=False, sharey=True, layout="constrained"
    )
    for ax, p in zip(axes.ravel(), spec.params):
        x = result.column(p.key).astype(float)
        for m in mechs:
            sel = mech == m
            scatter_index(
                ax,
                x[sel],
                val[sel],
                ~ok[sel] if fail else ok[sel],
                color=styles[m][1],
                label=f"{styles[m][0]} ({_diverged(sel, ok)})",
                top=top,
                top_label=f"{top} ({styles[m][0]})",
            )
        param_axis(ax, x, _param_log(result, spec, p))
        ax.set_xlabel(key_label(cfg, p.key, mechs))
        ax.grid(alpha=0.3, which="both")
    for ax in axes[:, 0]:
        ax.set_ylabel(index_label(index))
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    axes[0, 0].legend(fontsize=7)
    mark = "○ at the top: never diverged" if fail else "× at the top: diverged"
    fig.suptitle(
        f"{index_label(index)} against each swept key ({spec.design} design; "
        f"{int((~ok).sum())} of {ok.size} members diverged; {mark})"
    )
    return save_figure(fig, out / f"scatter_{index}.png", fmt)


def plot_sweep(result, spec, out: Path, index: str = "l2_e_pitch", cfg=None, fmt: str = "png") -> Figures:
    """Sweep figures: for a grid over two or more keys a heatmap of ``index`` per mechanism
    (one colour scale for all); otherwise the index against each swept key and its ECDF per
    mechanism.  ``cfg`` (the sweep's base configuration) gives the keys' units.  Diverged
    members are marked, never drawn as values (``quadjax.studies._table.INDEX_DIRECTIONS``)."""
    check_index(index, "index")
    plt, out = pyplot(), Path(out)
    mechs = _names(spec.mechanisms)
    styles = mechanism_styles(mechs)
    if spec.design == "grid" and len(spec.params) >= 2:
        return _heatmaps(plt, result, spec, mechs, styles, index, cfg, out, fmt)
    return _scatter(plt, result, spec, mechs, styles, index, cfg, out, fmt) + _ecdf(
        plt, result, mechs, styles, index, out, fmt
    )


def _num(x: float, digits: int = 4) -> str:
    return "never" if x == np.inf else ("—" if not np.isfinite(x) else f"{x:.{digits}g}")


def _ranking_rule(index: str) -> str:
    if INDEX_DIRECTIONS[index] == "max":
        return (
            "Larger `fail_time` is better: the members that never diverged (`never`) first, in member order, "
            "then the latest failures."
        )
    return (
        f"Smaller `{index}` is better. Only members that never diverged are ranked: a diverged member's indices "
        "cover only the time before it failed, so they are not comparable."
    )


def _diverged_line(result, sel, ok) -> list[str]:
    """One sentence on the diverged members of ``sel`` (the earliest failure)."""
    bad = np.nonzero(sel & ~ok)[0]
    if not bad.size:
        return []
    ft = result.column("fail_time").astype(float)
    first = bad[np.argmin(ft[bad])]
    members = ", ".join(str(result.rows[i][1]) for i in bad[:20]) + (", …" if bad.size > 20 else "")
    return [
        f"Diverged (not ranked): member{'s' if bad.size > 1 else ''} "
        f"{members}; earliest member {result.rows[first][1]} at "
        f"{ft[first]:.4g} s ({result.column('fail_reason')[first]}).",
        "",
    ]


def _best_rows(result, keys, index, rows, ok) -> list[str]:
    fail = INDEX_DIRECTIONS[index] == "max"
    head = ["fail_time [s]", "fail_reason"] if fail else [index]
    lines = [
        "| rank | member | " + " | ".join(keys + head) + " | pos_rms_total |",
        "|---" * (len(keys) + len(head) + 3) + "|",
    ]
    val, pos = result.column(index).astype(float), result.column("pos_rms_total").astype(float)
    for r, i in enumerate(rows, 1):
        cells = [f"{float(result.column(k)[i]):.4g}" for k in keys]
        cells += [_num(val[i]), str(result.column("fail_reason")[i])] if fail else [f"{val[i]:.5g}"]
        lines.append(
            f"| {r} | {result.rows[i][1]} | " + " | ".join(cells) + f" | {_num(pos[i]) if ok[i] else '— (diverged)'} |"
        )
    return lines


def best_table(result, spec, index: str = "l2_e_pitch", top: int = 10) -> str:
    """Markdown table of the best ``top`` members per mechanism by ``index`` (its direction:
    ``quadjax.studies._table.INDEX_DIRECTIONS``), with how many diverged; a diverged member is never
    ranked above a healthy one (under an L2-type index it is not ranked at all)."""
    check_index(index, "index")
    keys = [p.key for p in spec.params]
    mech, ok = _row_mechanisms(result), healthy(result)
    lines = [
        f"# Best members by {index}",
        "",
        _ranking_rule(index),
        "",
        f"Over all mechanisms: {int((~ok).sum())} of {ok.size} members diverged.",
        "",
    ]
    for m, (label, _) in mechanism_styles(_names(spec.mechanisms)).items():
        sel = mech == m
        rows = rank_members(result, index, select=sel)[:top]
        lines += [f"## {label} ({_diverged(sel, ok)})", ""]
        lines += (
            _best_rows(result, keys, index, rows, ok) + [""]
            if rows.size
            else ["No member stayed stable: nothing to rank.", ""]
        )
        lines += [] if INDEX_DIRECTIONS[index] == "max" else _diverged_line(result, sel, ok)
    return "\n".join(lines)


def sweep_summary(result, spec, index: str = "l2_e_pitch") -> list[str]:
    """Console lines: per mechanism how many members diverged and the best member by
    ``index`` (a healthy one under an L2-type index; for ``fail_time`` the earliest failure)."""
    check_index(index, "index")
    mech, ok = _row_mechanisms(result), healthy(result)
    val = result.column(index).astype(float)
    out = []
    for m, (label, _) in mechanism_styles(_names(spec.mechanisms)).items():
        sel = mech == m
        text = f"  {label:<14} {_diverged(sel, ok)}"
        if INDEX_DIRECTIONS[index] == "max":
            bad = np.nonzero(sel & ~ok)[0]
            if bad.size:
                i = bad[np.argmin(val[bad])]
                text += (
                    f"; earliest failure: member {result.rows[i][1]} at "
                    f"{val[i]:.4g} s ({result.column('fail_reason')[i]})"
                )
        else:
            rows = rank_members(result, index, select=sel)
            text += (
                f"; best healthy by {index}: member {result.rows[rows[0]][1]} ({val[rows[0]]:.5g})"
                if rows.size
                else "; no healthy member to rank"
            )
        out.append(text)
    return out


def _tune_convergence(plt, history, out, fmt):
    cost = np.asarray(history["smoothed_cost"])  # (steps, starts)
    steps = np.arange(1, cost.shape[0] + 1)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
    for j in range(cost.shape[1]):
        ax[0].plot(steps, cost[:, j], lw=1, label=f"start {j}" if cost.shape[1] <= 8 else None)
    ax[0].set(xlabel="optimiser step", ylabel="cost J (smoothed) [weighted sum of indices]", title="tuning cost")
    if wants_log(cost):
        ax[0].set_yscale("log")
    if cost.shape[1] <= 8:
        ax[0].legend(fontsize=8)
    eps = np.asarray(history["smoothing"], dtype=float)
    (ax[1].semilogy if np.any(eps > 0) else ax[1].plot)(steps, eps)  # exact-mode tuning: ε = 0 throughout
    ax[1].set(xlabel="optimiser step", ylabel="smoothing ε [-]", title="smoothing schedule")
    return save_figure(fig, out / "convergence.png", fmt)


def plot_tune(history: dict, before_log, after_log, out: Path, fmt: str = "png") -> Figures:
    """Convergence of the tuner and the tracking before and after."""
    from ._plot import error_line, reference_line

    plt, out = pyplot(), Path(out)
    paths = _tune_convergence(plt, history, out, fmt)
    B, A = log_arrays(before_log), log_arrays(after_log)
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.5), layout="constrained")
    ax[0].plot(B["position"][:, 0], B["position"][:, 1], label="before")
    ax[0].plot(A["position"][:, 0], A["position"][:, 1], label="after")
    reference_line(ax[0], B["position_desired"][:, 0], B["position_desired"][:, 1], label="desired")
    ax[0].set(aspect="equal", xlabel="x [m]", ylabel="y [m]", title="top view")
    ax[0].legend(fontsize=8)
    for k, (i, name) in enumerate(((1, "pitch"), (0, "roll"))):
        a = ax[k + 1]
        for L, label in ((B, "before"), (A, "after")):
            error_line(a, L["time"], np.degrees(L["angles_command"][:, i] - L["angles"][:, i]), label=label, lw=0.8)
        a.set(xlabel="t [s]", ylabel=f"|Θc − Θ| {name} [deg]", title=f"{name} command error")
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=8)
    return paths + save_figure(fig, out / "before_after.png", fmt)


def _robust_ecdf(plt, result, styles, out, fmt):
    mech, ok = _row_mechanisms(result), healthy(result)
    shown_indices = _robust_indices(result)
    fig, axes = _grid(plt, len(shown_indices))
    for ax, idx in zip(axes.ravel(), shown_indices):
        shown = _comparable(idx, result.column(idx).astype(float), ok)
        for m, (label, colour) in styles.items():
            sel = mech == m
            ecdf_line(ax, shown[sel], count_inf=True, color=colour, label=f"{label} ({_diverged(sel, ok)})")
        if wants_log(shown):
            ax.set_xscale("log")
        ax.set(xlabel=index_label(idx), ylabel="fraction of runs ≤ x", ylim=(0, 1.02))
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(
        f"ECDF over the Monte Carlo samples ({int((~ok).sum())} of {ok.size} runs diverged: "
        "counted as +∞, so a curve ends at its stable fraction)"
    )
    return save_figure(fig, out / "ecdf.png", fmt)


def _robust_boxes(plt, result, styles, out, fmt):
    mech, ok = _row_mechanisms(result), healthy(result)
    labels = [f"{label}\n({int(((mech == m) & ~ok).sum())} diverged)" for m, (label, _) in styles.items()]
    shown_indices = _robust_indices(result)
    fig, axes = _grid(plt, len(shown_indices))
    for ax, idx in zip(axes.ravel(), shown_indices):
        v_all = result.column(idx).astype(float)
        data = [v_all[(mech == m) & ok] for m in styles]
        ax.boxplot([d if d.size else np.array([np.nan]) for d in data], showfliers=True)
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=20, fontsize=8)
        if wants_log(v_all[ok]):
            ax.set_yscale("log")
        ax.set_ylabel(index_label(idx))
        ax.grid(alpha=0.3, which="both", axis="y")
    fig.suptitle(
        f"Distribution of each index per mechanism: stable runs only ({int((~ok).sum())} diverged runs not drawn)"
    )
    return save_figure(fig, out / "boxplots.png", fmt)


def plot_robustness(result, mechanisms: Sequence, out: Path, fmt: str = "png") -> Figures:
    """ECDFs of each index per mechanism over every run (a diverged run counts as +inf),
    box plots of the stable runs, and the stable fraction; legends, tick labels and titles
    say how many runs diverged."""
    plt, out = pyplot(), Path(out)
    styles = mechanism_styles(_names(mechanisms))
    paths = _robust_ecdf(plt, result, styles, out, fmt) + _robust_boxes(plt, result, styles, out, fmt)
    mech, ok = _row_mechanisms(result), healthy(result)
    fig, ax = plt.subplots(figsize=(6, 3.5), layout="constrained")
    frac = [float(ok[mech == m].mean()) for m in styles]
    ax.bar([s[0] for s in styles.values()], frac, color=[s[1] for s in styles.values()])
    ax.set(
        ylim=(0, 1.1),
        ylabel="stable fraction [-]",
        title=f"runs that stayed stable ({int((~ok).sum())} of {ok.size} diverged)",
    )
    for i, f in enumerate(frac):
        ax.text(i, f + 0.01, f"{100 * f:.1f}%", ha="center", fontsize=8)
    return paths + save_figure(fig, out / "stable_fraction.png", fmt)
