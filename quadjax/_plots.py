"""Figures of single runs and of the paper comparison (matplotlib, Agg).

Curves are keyed by mechanism name; labels and colours come from the mechanism classes
(``_figures.mechanism_styles``).  The study figures (sweeps, tuning, robustness) are in
``_plots_study`` and re-exported here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from ._figures import AXES, log_arrays, mechanism_styles, pyplot, save_figure
from ._plots_study import best_table, plot_robustness, plot_sweep, plot_tune

__all__ = ["plot_run", "plot_paper", "plot_sweep", "plot_tune", "plot_robustness", "best_table"]


def _run_tracking(plt, L, out, title):
    t = L["time"]
    fig, ax = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for i, name in enumerate("xy"):
        ax[i].plot(t, L["position_desired"][:, i], "k--", label=f"{name}_d")
        ax[i].plot(t, L["position"][:, i], label=name)
        ax[i].set_ylabel(f"{name} [m]")
        ax[i].legend(loc="upper right")
    ax[1].set_xlabel("t [s]")
    fig.suptitle(f"{title} position tracking")
    paths = [save_figure(fig, out / "tracking.png")]
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot(L["position_desired"][:, 0], L["position_desired"][:, 1], "k--", label="desired")
    ax.plot(L["position"][:, 0], L["position"][:, 1], label="flown")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend()
    ax.set_title(f"{title} top view")
    return paths + [save_figure(fig, out / "top_view.png")]


def _three_axes(plt, t, draw, ylabel, title, path):
    """One panel per axis (roll, pitch, yaw): ``draw(ax, i)`` plots axis ``i``."""
    fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for i, name in enumerate(AXES):
        draw(ax[i], i)
        ax[i].set_ylabel(ylabel.format(name))
    ax[2].set_xlabel("t [s]")
    fig.suptitle(title)
    return save_figure(fig, path)


def _run_attitude(plt, L, out, title):
    t = L["time"]

    def angles(a, i):
        a.plot(t, np.degrees(L["angles_command"][:, i]), "k--", lw=1, label="commanded Θc")
        a.plot(t, np.degrees(L["angles_reference"][:, i]), ":", lw=1.5, label="reference Θmc")
        a.plot(t, np.degrees(L["angles"][:, i]), lw=1, label="Θ")
        if i == 0:
            a.legend(loc="upper right", fontsize=8)

    return [
        _three_axes(plt, t, angles, "{} [deg]", f"{title} attitude", out / "angles.png"),
        _three_axes(plt, t, lambda a, i: a.plot(t, L["u"][:, i], lw=0.8), "u_{} [rad²/s²]", f"{title} control inputs", out / "control.png"),
    ]


def _run_gains(plt, L, out, title):
    t = L["time"]
    fig, ax = plt.subplots(3, 2, figsize=(10, 7), sharex=True)
    for i, name in enumerate(AXES):
        ax[i, 0].plot(t, L["kp"][:, i])
        ax[i, 0].set_ylabel(f"k̂p {name}")
        ax[i, 1].plot(t, L["kd"][:, i])
        ax[i, 1].set_ylabel(f"k̂d {name}")
    ax[2, 0].set_xlabel("t [s]")
    ax[2, 1].set_xlabel("t [s]")
    fig.suptitle(f"{title} adaptive gains")
    return [save_figure(fig, out / "gains.png")]


def plot_run(log, out: Path, title: str = "") -> list[Path]:
    """Figures of one run: tracking, top view, angles, control, gains."""
    plt, L, out = pyplot(), log_arrays(log), Path(out)
    return _run_tracking(plt, L, out, title) + _run_attitude(plt, L, out, title) + _run_gains(plt, L, out, title)


def _paper_positions(plt, Ls, styles, out):
    first = next(iter(Ls.values()))
    t, pd = first["time"], first["position_desired"]
    paths = []
    for fig_no, i, name in ((4, 0, "x"), (5, 1, "y")):
        fig, ax = plt.subplots(figsize=(8, 3.5))
        ax.plot(t, pd[:, i], "k--", label="reference")
        for m, L in Ls.items():
            ax.plot(t, L["position"][:, i], color=styles[m][1], label=styles[m][0], lw=1)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{name} [m]")
        ax.legend(fontsize=8)
        ax.set_title(f"Fig {fig_no}: trajectory following in axis-{name}")
        paths.append(save_figure(fig, out / f"fig{fig_no:02d}_{name}.png"))
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    ax.plot(pd[:, 0], pd[:, 1], "k--", label="reference")
    for m, L in Ls.items():
        ax.plot(L["position"][:, 0], L["position"][:, 1], color=styles[m][1], label=styles[m][0], lw=1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=8)
    ax.set_title("Fig 6: top view")
    paths.append(save_figure(fig, out / "fig06_top.png"))
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(pd[:, 0], pd[:, 1], pd[:, 2], "k--", label="reference")
    for m, L in Ls.items():
        p = L["position"]
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=styles[m][1], label=styles[m][0], lw=1)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize=8)
    ax.set_title("Fig 7: 3D flight")
    return paths + [save_figure(fig, out / "fig07_3d.png")]


def _paper_angles(plt, Ls, styles, out):
    first_name, first = next(iter(Ls.items()))
    t = first["time"]
    paths = []
    for fig_no, i, name in ((8, 1, "pitch"), (9, 0, "roll"), (10, 2, "yaw")):
        fig, ax = plt.subplots(figsize=(8, 3.5))
        ax.plot(t, np.degrees(first["angles_command"][:, i]), "k--", lw=1, label=f"command ({styles[first_name][0]} run)")
        for m, L in Ls.items():
            ax.plot(t, np.degrees(L["angles"][:, i]), color=styles[m][1], label=styles[m][0], lw=1)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{name} [deg]")
        ax.legend(fontsize=8)
        ax.set_title(f"Fig {fig_no}: {name} angle responses")
        paths.append(save_figure(fig, out / f"fig{fig_no:02d}_{name}.png"))
    return paths


_KINDS = {  # figure kind -> (log field, y label prefix, what the figure shows)
    "control": ("u", "u_", "controller response"),
    "cost": ("cost", "J_", "minimisation of J"),
    "kp": ("kp", "k̂p ", "convergence of k̂p"),
    "kd": ("kd", "k̂d ", "convergence of k̂d"),
}


def _paper_per_mechanism(plt, m, L, style, fig_no, out):
    label, colour = style
    paths = []
    for kind, (field, ylab, what) in _KINDS.items():
        fig, ax = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
        for i, name in enumerate(AXES):
            y = L[field][:, i]
            if kind == "cost":
                ax[i].plot(L["time"], np.maximum(y, 1e-14), color=colour, lw=0.8)
                ax[i].set_yscale("log")
            else:
                ax[i].plot(L["time"], y, color=colour, lw=0.8)
            ax[i].set_ylabel(f"{ylab}{name}")
        ax[2].set_xlabel("t [s]")
        fig.suptitle(f"Fig {fig_no}: {what} with {label}")
        paths.append(save_figure(fig, out / f"fig{fig_no:02d}_{m}_{kind}.png"))
        fig_no += 1
    return paths


def plot_paper(logs: Mapping[str, object], out: Path) -> list[Path]:
    """The comparison figures, numbered as the paper's Figs 4–26 (four figures per
    mechanism from Fig 11 on, in the order of ``logs``)."""
    plt, out = pyplot(), Path(out)
    Ls = {m: log_arrays(log) for m, log in logs.items()}
    styles = mechanism_styles(Ls)
    paths = _paper_positions(plt, Ls, styles, out) + _paper_angles(plt, Ls, styles, out)
    for k, (m, L) in enumerate(Ls.items()):
        paths += _paper_per_mechanism(plt, m, L, styles[m], 11 + 4 * k, out)
    return paths
