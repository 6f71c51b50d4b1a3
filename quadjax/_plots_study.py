"""Figures and tables of the studies: sweeps (heatmaps on one colour scale per index,
index-vs-parameter scatter plots, ECDFs, best members), tuning (convergence, before/after)
and robustness (ECDFs, box plots, stable fraction).

Mechanisms are given by name (or as objects); labels and colours come from their classes.
Axes carry units: a metric column through ``plot.index_label``, a swept key through
``plot.key_label`` (its unit from the field metadata of ``cfg``).  Every plotting function
takes ``fmt`` (``"png"``, ``"pdf"``, ``"svg"``) and returns a ``Figures`` list.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ._figures import Figures, log_arrays, mechanism_styles, pyplot, save_figure
from ._registry import name_of
from .plot import (ecdf_line, heatmap, index_label, key_label, log_colorbar, result_grid, scatter_index, shared_norm,
                   wants_log)

__all__ = ["plot_sweep", "best_table", "plot_tune", "plot_robustness", "ROBUST_INDICES"]

ROBUST_INDICES = ("l2_e_pitch", "l2_e_roll", "l2_e_yaw", "l2_ec_pitch", "pos_rms_total", "l2_u_pitch")


def _names(mechanisms) -> list[str]:
    return [m if isinstance(m, str) else name_of(m) for m in mechanisms]


def _row_mechanisms(result) -> np.ndarray:
    return np.asarray([r[0] for r in result.rows])


def _heatmaps(plt, result, spec, mechs, styles, index, cfg, out, fmt):
    """One heatmap per mechanism over the first two swept keys, all on one colour scale
    (diverged cells grey with a red ×)."""
    k1, k2 = spec.params[0].key, spec.params[1].key
    mech = _row_mechanisms(result)
    grids = {m: result_grid(result, k1, k2, index, select=mech == m) for m in mechs}
    norm = shared_norm([np.where(ok, z, np.nan) for _, _, z, ok in grids.values()])
    labels = [key_label(cfg, k, mechs) for k in (k1, k2)]
    logs = tuple(p.scale == "log" or spec.design == "loguniform" for p in spec.params[:2])
    extra = " (min over the other keys)" if len(spec.params) > 2 else ""
    figs = Figures()
    for m in mechs:
        xs, ys, grid, ok = grids[m]
        fig, ax = plt.subplots(figsize=(6, 4.8), layout="constrained")
        log_colorbar(fig, heatmap(ax, xs, ys, grid, norm, ok=ok, log=logs), ax, label=index_label(index) + extra)
        if not ok.all():
            ax.legend(loc="upper right", fontsize=8)
        ax.set(xlabel=labels[0], ylabel=labels[1], title=f"{styles[m][0]}: {index_label(index)}")
        figs += save_figure(fig, out / f"heatmap_{m}_{index}.png", fmt)
    return figs


def _ecdf(plt, result, mechs, styles, index, out, fmt):
    mech, val = _row_mechanisms(result), result.column(index).astype(float)
    ok = result.column("status") == "ok"
    fig, ax = plt.subplots(figsize=(6.5, 4.5), layout="constrained")
    for m in mechs:
        n_ok, n = int(((mech == m) & ok).sum()), int((mech == m).sum())
        ecdf_line(ax, val[(mech == m) & ok], color=styles[m][1], label=f"{styles[m][0]} ({n_ok} of {n} stable)")
    ax.set(xlabel=index_label(index), ylabel="fraction of stable members ≤ x", title=f"ECDF of {index_label(index)}")
    if wants_log(val[ok]):
        ax.set_xscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return save_figure(fig, out / f"ecdf_{index}.png", fmt)


def _scatter(plt, result, spec, mechs, styles, index, cfg, out, fmt):
    """The index against each swept key (one panel per key), diverged members marked."""
    mech, val = _row_mechanisms(result), result.column(index).astype(float)
    ok = result.column("status") == "ok"
    n = len(spec.params)
    cols = min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.8 * rows), squeeze=False, sharey=True, layout="constrained")
    for ax, p in zip(axes.ravel(), spec.params):
        x = result.column(p.key).astype(float)
        for m in mechs:
            sel = mech == m
            scatter_index(ax, x[sel], val[sel], ok[sel], color=styles[m][1], label=styles[m][0])
        if p.scale == "log" or spec.design == "loguniform":
            ax.set_xscale("log")
        ax.set_xlabel(key_label(cfg, p.key, mechs))
        ax.grid(alpha=0.3, which="both")
    for ax in axes[:, 0]:
        ax.set_ylabel(index_label(index))
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"{index_label(index)} against each swept key ({spec.design} design; ×: diverged)")
    return save_figure(fig, out / f"scatter_{index}.png", fmt)


def plot_sweep(result, spec, out: Path, index: str = "l2_e_pitch", cfg=None, fmt: str = "png") -> Figures:
    """Sweep figures: for a grid over two or more keys a heatmap of ``index`` per mechanism
    (one colour scale for all); otherwise the index against each swept key and its ECDF per
    mechanism.  ``cfg`` (the sweep's base configuration) gives the keys' units."""
    plt, out = pyplot(), Path(out)
    mechs = _names(spec.mechanisms)
    styles = mechanism_styles(mechs)
    if spec.design == "grid" and len(spec.params) >= 2:
        return _heatmaps(plt, result, spec, mechs, styles, index, cfg, out, fmt)
    return (_scatter(plt, result, spec, mechs, styles, index, cfg, out, fmt)
            + _ecdf(plt, result, mechs, styles, index, out, fmt))


def best_table(result, spec, index: str = "l2_e_pitch", top: int = 10) -> str:
    """Markdown table of the best ``top`` members per mechanism by ``index``."""
    keys = [p.key for p in spec.params]
    mech, val = _row_mechanisms(result), result.column(index).astype(float)
    ok = result.column("status") == "ok"
    lines = [f"# Best members by {index}", ""]
    styles = mechanism_styles(_names(spec.mechanisms))
    for m, (label, _) in styles.items():
        idx = np.nonzero((mech == m) & ok)[0]
        n_bad = int(np.sum((mech == m) & ~ok))
        idx = idx[np.argsort(val[idx])][:top]
        lines += [f"## {label} ({n_bad} diverged)", "", "| member | " + " | ".join(keys) + f" | {index} | pos_rms_total |", "|---" * (len(keys) + 3) + "|"]
        for i in idx:
            vals = " | ".join(f"{float(result.column(k)[i]):.4g}" for k in keys)
            lines.append(f"| {result.rows[i][1]} | {vals} | {val[i]:.5g} | {float(result.column('pos_rms_total')[i]):.4g} |")
        lines.append("")
    return "\n".join(lines)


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
    from .plot import error_line, reference_line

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
    mech, ok = _row_mechanisms(result), result.column("status") == "ok"
    fig, axes = plt.subplots(2, 3, figsize=(14, 7.5), layout="constrained")
    for ax, idx in zip(axes.ravel(), ROBUST_INDICES):
        v_all = result.column(idx).astype(float)
        for m, (label, colour) in styles.items():
            ecdf_line(ax, v_all[(mech == m) & ok], color=colour, label=label)
        if wants_log(v_all[ok]):
            ax.set_xscale("log")
        ax.set(xlabel=index_label(idx), ylabel="fraction of stable runs ≤ x")
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("ECDF over the Monte Carlo samples (stable runs)")
    return save_figure(fig, out / "ecdf.png", fmt)


def _robust_boxes(plt, result, styles, out, fmt):
    mech, ok = _row_mechanisms(result), result.column("status") == "ok"
    labels = [label for label, _ in styles.values()]
    fig, axes = plt.subplots(2, 3, figsize=(14, 7.5), layout="constrained")
    for ax, idx in zip(axes.ravel(), ROBUST_INDICES):
        v_all = result.column(idx).astype(float)
        data = [v_all[(mech == m) & ok] for m in styles]
        ax.boxplot([d if d.size else np.array([np.nan]) for d in data], showfliers=True)
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=20, fontsize=8)
        if wants_log(v_all[ok]):
            ax.set_yscale("log")
        ax.set_ylabel(index_label(idx))
        ax.grid(alpha=0.3, which="both", axis="y")
    fig.suptitle("Distribution of each index per mechanism (stable runs)")
    return save_figure(fig, out / "boxplots.png", fmt)


def plot_robustness(result, mechanisms: Sequence, out: Path, fmt: str = "png") -> Figures:
    """ECDFs and box plots of each index per mechanism (stable runs), and the stable
    fraction."""
    plt, out = pyplot(), Path(out)
    styles = mechanism_styles(_names(mechanisms))
    paths = _robust_ecdf(plt, result, styles, out, fmt) + _robust_boxes(plt, result, styles, out, fmt)
    mech, ok = _row_mechanisms(result), result.column("status") == "ok"
    fig, ax = plt.subplots(figsize=(6, 3.5), layout="constrained")
    frac = [float(ok[mech == m].mean()) for m in styles]
    ax.bar([s[0] for s in styles.values()], frac, color=[s[1] for s in styles.values()])
    ax.set(ylim=(0, 1.1), ylabel="stable fraction [-]", title="runs that stayed stable")
    for i, f in enumerate(frac):
        ax.text(i, f + 0.01, f"{100 * f:.1f}%", ha="center", fontsize=8)
    return paths + save_figure(fig, out / "stable_fraction.png", fmt)
