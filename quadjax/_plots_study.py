"""Figures and tables of the studies: sweeps (heatmaps, ECDFs, best members), tuning
(convergence, before/after) and robustness (ECDFs, box plots, stable fraction).

Mechanisms are given by name (or as objects); labels and colours come from their classes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ._figures import log_arrays, mechanism_styles, pyplot, save_figure
from ._registry import name_of

__all__ = ["plot_sweep", "best_table", "plot_tune", "plot_robustness", "ROBUST_INDICES"]

ROBUST_INDICES = ("l2_e_pitch", "l2_e_roll", "l2_e_yaw", "l2_ec_pitch", "pos_rms_total", "l2_u_pitch")


def _names(mechanisms) -> list[str]:
    return [m if isinstance(m, str) else name_of(m) for m in mechanisms]


def _row_mechanisms(result) -> np.ndarray:
    return np.asarray([r[0] for r in result.rows])


def _grid(x, y, v):
    """Values on the grid of the unique x, y (the minimum where other keys vary)."""
    xs, ys = np.unique(x), np.unique(y)
    grid = np.full((ys.size, xs.size), np.nan)
    for xi, yi, vi in zip(np.searchsorted(xs, x), np.searchsorted(ys, y), v):
        cur = grid[yi, xi]
        grid[yi, xi] = vi if np.isnan(cur) else np.nanmin([cur, vi])
    return xs, ys, grid


def _heatmap(plt, result, spec, m, label, index, out):
    keys = [p.key for p in spec.params]
    k1, k2 = keys[0], keys[1]
    sel = _row_mechanisms(result) == m
    ok = result.column("status") == "ok"
    v = np.where(ok[sel], result.column(index).astype(float)[sel], np.nan)
    xs, ys, grid = _grid(result.column(k1)[sel].astype(float), result.column(k2)[sel].astype(float), v)
    fig, ax = plt.subplots(figsize=(6, 4.8))
    mesh = ax.pcolormesh(xs, ys, grid, shading="nearest", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label=index + (" (min over other keys)" if len(keys) > 2 else ""))
    bad = np.isnan(grid)
    if bad.any():
        yy, xx = np.nonzero(bad)
        ax.plot(xs[xx], ys[yy], "rx", ms=5, label="diverged")
        ax.legend(loc="upper right", fontsize=8)
    for p_, setter in ((spec.params[0], ax.set_xscale), (spec.params[1], ax.set_yscale)):
        if p_.scale == "log" or spec.design == "loguniform":
            setter("log")
    ax.set_xlabel(k1)
    ax.set_ylabel(k2)
    ax.set_title(f"{label}: {index}")
    return save_figure(fig, out / f"heatmap_{m}_{index}.png")


def _ecdf(plt, result, mechs, styles, index, out):
    mech, val = _row_mechanisms(result), result.column(index).astype(float)
    ok = result.column("status") == "ok"
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for m in mechs:
        v = np.sort(val[(mech == m) & ok])
        if v.size:
            label, colour = styles[m]
            ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", color=colour, label=f"{label} ({v.size} ok)")
    ax.set_xlabel(index)
    ax.set_ylabel("fraction of members ≤ x")
    ax.set_xscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"ECDF of {index}")
    return save_figure(fig, out / f"ecdf_{index}.png")


def plot_sweep(result, spec, out: Path, index: str = "l2_e_pitch") -> list[Path]:
    """Sweep figures: a heatmap of ``index`` per mechanism over the first two swept keys
    of a grid; ECDFs of ``index`` per mechanism for random designs."""
    plt, out = pyplot(), Path(out)
    mechs = _names(spec.mechanisms)
    styles = mechanism_styles(mechs)
    if spec.design == "grid" and len(spec.params) >= 2:
        return [_heatmap(plt, result, spec, m, styles[m][0], index, out) for m in mechs]
    return [_ecdf(plt, result, mechs, styles, index, out)]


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


def _tune_convergence(plt, history, out):
    cost = np.asarray(history["smoothed_cost"])  # (steps, starts)
    steps = np.arange(1, cost.shape[0] + 1)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for j in range(cost.shape[1]):
        ax[0].plot(steps, cost[:, j], lw=1, label=f"start {j}" if cost.shape[1] <= 8 else None)
    ax[0].set_xlabel("step")
    ax[0].set_ylabel("cost (smoothed)")
    ax[0].set_title("tuning cost")
    if cost.shape[1] <= 8:
        ax[0].legend(fontsize=8)
    eps = np.asarray(history["smoothing"], dtype=float)
    (ax[1].semilogy if np.any(eps > 0) else ax[1].plot)(steps, eps)  # exact-mode tuning: ε = 0 throughout
    ax[1].set_xlabel("step")
    ax[1].set_ylabel("ε")
    ax[1].set_title("smoothing schedule")
    return save_figure(fig, out / "convergence.png")


def plot_tune(history: dict, before_log, after_log, out: Path) -> list[Path]:
    """Convergence of the tuner and the tracking before and after."""
    plt, out = pyplot(), Path(out)
    paths = [_tune_convergence(plt, history, out)]
    B, A = log_arrays(before_log), log_arrays(after_log)
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
    ax[0].plot(B["position_desired"][:, 0], B["position_desired"][:, 1], "k--", label="desired")
    ax[0].plot(B["position"][:, 0], B["position"][:, 1], label="before")
    ax[0].plot(A["position"][:, 0], A["position"][:, 1], label="after")
    ax[0].set_aspect("equal")
    ax[0].legend(fontsize=8)
    ax[0].set_title("top view")
    for k, (i, name) in enumerate(((1, "pitch"), (0, "roll"))):
        a = ax[k + 1]
        a.plot(B["time"], np.degrees(B["angles_command"][:, i] - B["angles"][:, i]), label="before", lw=0.8)
        a.plot(A["time"], np.degrees(A["angles_command"][:, i] - A["angles"][:, i]), label="after", lw=0.8)
        a.set_xlabel("t [s]")
        a.set_ylabel(f"{name} command error Θc − Θ [deg]")
        a.legend(fontsize=8)
    return paths + [save_figure(fig, out / "before_after.png")]


def _robust_ecdf(plt, result, styles, out):
    mech, ok = _row_mechanisms(result), result.column("status") == "ok"
    fig, axes = plt.subplots(2, 3, figsize=(14, 7.5))
    for ax, idx in zip(axes.ravel(), ROBUST_INDICES):
        v_all = result.column(idx).astype(float)
        for m, (label, colour) in styles.items():
            v = np.sort(v_all[(mech == m) & ok])
            if v.size:
                ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", color=colour, label=label)
        ax.set_xlabel(idx)
        ax.set_ylabel("fraction ≤ x")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("ECDF over the Monte Carlo samples (stable runs)")
    return save_figure(fig, out / "ecdf.png")


def _robust_boxes(plt, result, styles, out):
    mech, ok = _row_mechanisms(result), result.column("status") == "ok"
    labels = [label for label, _ in styles.values()]
    fig, axes = plt.subplots(2, 3, figsize=(14, 7.5))
    for ax, idx in zip(axes.ravel(), ROBUST_INDICES):
        v_all = result.column(idx).astype(float)
        data = [v_all[(mech == m) & ok] for m in styles]
        ax.boxplot([d if d.size else np.array([np.nan]) for d in data], showfliers=True)
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=20, fontsize=8)
        ax.set_ylabel(idx)
    fig.suptitle("Distribution of each index per mechanism (stable runs)")
    return save_figure(fig, out / "boxplots.png")


def plot_robustness(result, mechanisms: Sequence, out: Path) -> list[Path]:
    """ECDFs and box plots of each index per mechanism (stable runs), and the stable
    fraction."""
    plt, out = pyplot(), Path(out)
    styles = mechanism_styles(_names(mechanisms))
    paths = [_robust_ecdf(plt, result, styles, out), _robust_boxes(plt, result, styles, out)]
    mech, ok = _row_mechanisms(result), result.column("status") == "ok"
    fig, ax = plt.subplots(figsize=(6, 3.5))
    frac = [float(ok[mech == m].mean()) for m in styles]
    ax.bar([s[0] for s in styles.values()], frac, color=[s[1] for s in styles.values()])
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("stable fraction")
    for i, f in enumerate(frac):
        ax.text(i, f + 0.01, f"{100 * f:.1f}%", ha="center", fontsize=8)
    return paths + [save_figure(fig, out / "stable_fraction.png")]
