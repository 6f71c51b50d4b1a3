"""Figures for single runs and for the paper comparison (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

AXES = ("roll", "pitch", "yaw")
LABELS = {"mit": "MIT", "mit_sm": "MIT-SM", "mit_twisting": "MIT-Twisting", "mit_hosm": "MIT-HOSM"}
COLORS = {"mit": "tab:blue", "mit_sm": "tab:orange", "mit_twisting": "tab:green", "mit_hosm": "tab:red"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path):
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp" + path.suffix)
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    tmp.replace(path)
    _plt().close(fig)
    return path


def _np(log) -> dict[str, np.ndarray]:
    return {k: np.asarray(v) for k, v in log._asdict().items()}


def plot_run(log, out: Path, title: str = "") -> list[Path]:
    """Figures of one run: tracking, top view, angles, control, gains."""
    plt = _plt()
    L = _np(log)
    t = L["time"]
    paths = []
    fig, ax = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for i, name in enumerate("xy"):
        ax[i].plot(t, L["position_desired"][:, i], "k--", label=f"{name}_d")
        ax[i].plot(t, L["position"][:, i], label=name)
        ax[i].set_ylabel(f"{name} [m]")
        ax[i].legend(loc="upper right")
    ax[1].set_xlabel("t [s]")
    fig.suptitle(f"{title} position tracking")
    paths.append(_save(fig, out / "tracking.png"))

    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot(L["position_desired"][:, 0], L["position_desired"][:, 1], "k--", label="desired")
    ax.plot(L["position"][:, 0], L["position"][:, 1], label="flown")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend()
    ax.set_title(f"{title} top view")
    paths.append(_save(fig, out / "top_view.png"))

    fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for i, name in enumerate(AXES):
        ax[i].plot(t, np.degrees(L["angles_command"][:, i]), "k--", lw=1, label="commanded Θc")
        ax[i].plot(t, np.degrees(L["angles_reference"][:, i]), ":", lw=1.5, label="reference Θmc")
        ax[i].plot(t, np.degrees(L["angles"][:, i]), lw=1, label="Θ")
        ax[i].set_ylabel(f"{name} [deg]")
    ax[0].legend(loc="upper right", fontsize=8)
    ax[2].set_xlabel("t [s]")
    fig.suptitle(f"{title} attitude")
    paths.append(_save(fig, out / "angles.png"))

    fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for i, name in enumerate(AXES):
        ax[i].plot(t, L["u"][:, i], lw=0.8)
        ax[i].set_ylabel(f"u_{name} [rad²/s²]")
    ax[2].set_xlabel("t [s]")
    fig.suptitle(f"{title} control inputs")
    paths.append(_save(fig, out / "control.png"))

    fig, ax = plt.subplots(3, 2, figsize=(10, 7), sharex=True)
    for i, name in enumerate(AXES):
        ax[i, 0].plot(t, L["kp"][:, i])
        ax[i, 0].set_ylabel(f"k̂p {name}")
        ax[i, 1].plot(t, L["kd"][:, i])
        ax[i, 1].set_ylabel(f"k̂d {name}")
    ax[2, 0].set_xlabel("t [s]")
    ax[2, 1].set_xlabel("t [s]")
    fig.suptitle(f"{title} adaptive gains")
    paths.append(_save(fig, out / "gains.png"))
    return paths


def plot_paper(logs: Mapping[str, object], out: Path) -> list[Path]:
    """The comparison figures, numbered as the paper's Figs 4–26."""
    plt = _plt()
    Ls = {m: _np(log) for m, log in logs.items()}
    first = next(iter(Ls.values()))
    t = first["time"]
    paths = []

    for fig_no, i, name in ((4, 0, "x"), (5, 1, "y")):
        fig, ax = plt.subplots(figsize=(8, 3.5))
        ax.plot(t, first["position_desired"][:, i], "k--", label="reference")
        for m, L in Ls.items():
            ax.plot(t, L["position"][:, i], color=COLORS.get(m), label=LABELS.get(m, m), lw=1)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{name} [m]")
        ax.legend(fontsize=8)
        ax.set_title(f"Fig {fig_no}: trajectory following in axis-{name}")
        paths.append(_save(fig, out / f"fig{fig_no:02d}_{name}.png"))

    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    ax.plot(first["position_desired"][:, 0], first["position_desired"][:, 1], "k--", label="reference")
    for m, L in Ls.items():
        ax.plot(L["position"][:, 0], L["position"][:, 1], color=COLORS.get(m), label=LABELS.get(m, m), lw=1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=8)
    ax.set_title("Fig 6: top view")
    paths.append(_save(fig, out / "fig06_top.png"))

    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    pd = first["position_desired"]
    ax.plot(pd[:, 0], pd[:, 1], pd[:, 2], "k--", label="reference")
    for m, L in Ls.items():
        p = L["position"]
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=COLORS.get(m), label=LABELS.get(m, m), lw=1)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize=8)
    ax.set_title("Fig 7: 3D flight")
    paths.append(_save(fig, out / "fig07_3d.png"))

    for fig_no, i, name in ((8, 1, "pitch"), (9, 0, "roll"), (10, 2, "yaw")):
        fig, ax = plt.subplots(figsize=(8, 3.5))
        ax.plot(t, np.degrees(first["angles_command"][:, i]), "k--", lw=1, label="command (MIT run)")
        for m, L in Ls.items():
            ax.plot(t, np.degrees(L["angles"][:, i]), color=COLORS.get(m), label=LABELS.get(m, m), lw=1)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{name} [deg]")
        ax.legend(fontsize=8)
        ax.set_title(f"Fig {fig_no}: {name} angle responses")
        paths.append(_save(fig, out / f"fig{fig_no:02d}_{name}.png"))

    fig_no = 11
    for m, L in Ls.items():
        lab = LABELS.get(m, m)
        for kind in ("control", "cost", "kp", "kd"):
            fig, ax = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
            for i, name in enumerate(AXES):
                y = {"control": L["u"], "cost": L["cost"], "kp": L["kp"], "kd": L["kd"]}[kind][:, i]
                ax[i].plot(t, y, color=COLORS.get(m), lw=0.8)
                ax[i].set_ylabel({"control": f"u_{name}", "cost": f"J_{name}", "kp": f"k̂p {name}", "kd": f"k̂d {name}"}[kind])
                if kind == "cost":
                    ax[i].plot(t, np.maximum(y, 1e-14), color=COLORS.get(m), lw=0.8)
                    ax[i].lines[0].remove()
                    ax[i].set_yscale("log")
            ax[2].set_xlabel("t [s]")
            what = {"control": "controller response", "cost": "minimisation of J", "kp": "convergence of k̂p", "kd": "convergence of k̂d"}[kind]
            fig.suptitle(f"Fig {fig_no}: {what} with {lab}")
            paths.append(_save(fig, out / f"fig{fig_no:02d}_{m}_{kind}.png"))
            fig_no += 1
    return paths


def plot_sweep(result, spec, out: Path, index: str = "l2_e_pitch") -> list[Path]:
    """Sweep figures: a heatmap of ``index`` per mechanism over the first two swept keys
    of a grid; ECDFs of ``index`` per mechanism for random designs."""
    plt = _plt()
    mech = np.asarray([r[0] for r in result.rows])
    val = result.column(index).astype(float)
    ok = result.column("status") == "ok"
    keys = [p.key for p in spec.params]
    paths = []
    if spec.design == "grid" and len(keys) >= 2:
        k1, k2 = keys[0], keys[1]
        for m in spec.mechanisms:
            sel = mech == m
            x, y = result.column(k1)[sel].astype(float), result.column(k2)[sel].astype(float)
            v = np.where(ok[sel], val[sel], np.nan)
            xs, ys = np.unique(x), np.unique(y)
            grid = np.full((ys.size, xs.size), np.nan)
            for xi, yi, vi in zip(np.searchsorted(xs, x), np.searchsorted(ys, y), v):
                cur = grid[yi, xi]
                grid[yi, xi] = vi if np.isnan(cur) else np.nanmin([cur, vi])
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
            ax.set_title(f"{LABELS.get(m, m)}: {index}")
            paths.append(_save(fig, out / f"heatmap_{m}_{index}.png"))
    else:
        fig, ax = plt.subplots(figsize=(6.5, 4.5))
        for m in spec.mechanisms:
            v = np.sort(val[(mech == m) & ok])
            if v.size:
                ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", color=COLORS.get(m), label=f"{LABELS.get(m, m)} ({v.size} ok)")
        ax.set_xlabel(index)
        ax.set_ylabel("fraction of members ≤ x")
        ax.set_xscale("log")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title(f"ECDF of {index}")
        paths.append(_save(fig, out / f"ecdf_{index}.png"))
    return paths


def best_table(result, spec, index: str = "l2_e_pitch", top: int = 10) -> str:
    """Markdown table of the best ``top`` members per mechanism by ``index``."""
    keys = [p.key for p in spec.params]
    mech = np.asarray([r[0] for r in result.rows])
    val = result.column(index).astype(float)
    ok = result.column("status") == "ok"
    lines = [f"# Best members by {index}", ""]
    for m in spec.mechanisms:
        idx = np.nonzero((mech == m) & ok)[0]
        n_bad = int(np.sum((mech == m) & ~ok))
        idx = idx[np.argsort(val[idx])][:top]
        lines += [f"## {LABELS.get(m, m)} ({n_bad} diverged)", "", "| member | " + " | ".join(keys) + f" | {index} | pos_rms_total |", "|---" * (len(keys) + 3) + "|"]
        for i in idx:
            row = result.rows[i]
            vals = " | ".join(f"{float(result.column(k)[i]):.4g}" for k in keys)
            lines.append(f"| {row[1]} | {vals} | {val[i]:.5g} | {float(result.column('pos_rms_total')[i]):.4g} |")
        lines.append("")
    return "\n".join(lines)


def plot_tune(history: dict, before_log, after_log, out: Path) -> list[Path]:
    """Convergence of the tuner and the tracking before and after."""
    plt = _plt()
    paths = []
    cost = np.asarray(history["smoothed_cost"])  # (steps, starts)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for j in range(cost.shape[1]):
        ax[0].plot(np.arange(1, cost.shape[0] + 1), cost[:, j], lw=1, label=f"start {j}" if cost.shape[1] <= 8 else None)
    ax[0].set_xlabel("step")
    ax[0].set_ylabel("cost (smoothed)")
    ax[0].set_title("tuning cost")
    if cost.shape[1] <= 8:
        ax[0].legend(fontsize=8)
    ax[1].semilogy(np.arange(1, cost.shape[0] + 1), history["smoothing"])
    ax[1].set_xlabel("step")
    ax[1].set_ylabel("ε")
    ax[1].set_title("smoothing schedule")
    paths.append(_save(fig, out / "convergence.png"))

    B, A = _np(before_log), _np(after_log)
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
    paths.append(_save(fig, out / "before_after.png"))
    return paths


ROBUST_INDICES = ("l2_e_pitch", "l2_e_roll", "l2_e_yaw", "l2_ec_pitch", "pos_rms_total", "l2_u_pitch")


def plot_robustness(result, mechanisms, out: Path) -> list[Path]:
    """ECDFs and box plots of each index per mechanism (stable runs), and the stable
    fraction."""
    plt = _plt()
    mech = np.asarray([r[0] for r in result.rows])
    ok = result.column("status") == "ok"
    paths = []
    fig, axes = plt.subplots(2, 3, figsize=(14, 7.5))
    for ax, idx in zip(axes.ravel(), ROBUST_INDICES):
        v_all = result.column(idx).astype(float)
        for m in mechanisms:
            v = np.sort(v_all[(mech == m) & ok])
            if v.size:
                ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", color=COLORS.get(m), label=LABELS.get(m, m))
        ax.set_xlabel(idx)
        ax.set_ylabel("fraction ≤ x")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("ECDF over the Monte Carlo samples (stable runs)")
    paths.append(_save(fig, out / "ecdf.png"))

    fig, axes = plt.subplots(2, 3, figsize=(14, 7.5))
    for ax, idx in zip(axes.ravel(), ROBUST_INDICES):
        v_all = result.column(idx).astype(float)
        data = [v_all[(mech == m) & ok] for m in mechanisms]
        ax.boxplot([d if d.size else np.array([np.nan]) for d in data], showfliers=True)
        ax.set_xticks(range(1, len(mechanisms) + 1), [LABELS.get(m, m) for m in mechanisms], rotation=20, fontsize=8)
        ax.set_ylabel(idx)
    fig.suptitle("Distribution of each index per mechanism (stable runs)")
    paths.append(_save(fig, out / "boxplots.png"))

    fig, ax = plt.subplots(figsize=(6, 3.5))
    frac = [float(ok[mech == m].mean()) for m in mechanisms]
    ax.bar([LABELS.get(m, m) for m in mechanisms], frac, color=[COLORS.get(m) for m in mechanisms])
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("stable fraction")
    for i, f in enumerate(frac):
        ax.text(i, f + 0.01, f"{100 * f:.1f}%", ha="center", fontsize=8)
    paths.append(_save(fig, out / "stable_fraction.png"))
    return paths
