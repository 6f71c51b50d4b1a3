"""Figures of single runs and of the paper comparison (matplotlib, Agg).

Curves are keyed by mechanism name; labels and colours come from the mechanism classes
(``_figures.mechanism_styles``).  Every axis carries its unit; references are drawn dashed
on top of the coloured curves; each tracking plot has a log-scale error panel under it;
control inputs are shown over the whole run and after the start-up transient; gains are
normalised by the ideal gains k* of the run's configuration (dimensionless).  A run that
diverged is marked: "(diverged 0.42 s)" in its legend label or title, its curves end at
the fail time and a dotted vertical line in its colour marks it on every time axis.  Every
plotting function takes ``fmt`` (``"png"``, ``"pdf"`` or ``"svg"``) and returns a
``Figures`` list of the written paths (with a description of each figure in ``.info``).
The study figures (sweeps, tuning, robustness) are in ``_plots_study`` and re-exported here.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..core._registry import label_of
from ._figures import (
    AXES,
    Figures,
    cut_after,
    failure_label,
    failure_of,
    log_arrays,
    mark_failures,
    mechanism_styles,
    pyplot,
    save_figure,
)
from ._plot import error_line, gain_label, gain_ratios, reference_line, set_min_span, steady_start, two_spans
from ._plots_study import best_table, plot_robustness, plot_sweep, plot_tune

__all__ = ["plot_run", "plot_paper", "plot_sweep", "plot_tune", "plot_robustness", "best_table"]

Z_MIN_SPAN = 1.0  # [m] smallest z range of the 3-D view (a level flight would show rounding noise)


def _with_error(plt, pairs=1, width=8.0):
    """A figure of ``pairs`` value panels, each over a log-scale error panel (shared time axis):
    ``(fig, [(value axes, error axes), ...])``."""
    fig, ax = plt.subplots(
        2 * pairs,
        1,
        figsize=(width, 1 + 3.6 * pairs),
        sharex=True,
        layout="constrained",
        gridspec_kw=dict(height_ratios=(2, 1) * pairs),
    )
    for ae in ax[1::2]:
        ae.grid(alpha=0.3, which="both")
    ax[-1].set_xlabel("t [s]")
    return fig, list(zip(ax[0::2], ax[1::2]))


def _position_pair(ax, ae, t, ref, curves, i, name):
    """Axis ``i`` of the position: the curves (``{label: (position, colour)}``) and their errors."""
    for label, (p, colour) in curves.items():
        ax.plot(t, p[:, i], color=colour, lw=1, label=label)
        error_line(ae, t, ref[:, i] - p[:, i], color=colour, label=label)
    reference_line(ax, t, ref[:, i])
    ax.set_ylabel(f"{name} [m]")
    ae.set_ylabel(f"|{name}_d − {name}| [m]")
    ax.legend(fontsize=8, loc="upper right")


def _position_figure(plt, t, ref, curves, i, name, title):
    fig, [(ax, ae)] = _with_error(plt)
    _position_pair(ax, ae, t, ref, curves, i, name)
    ax.set_title(title)
    return fig


def _top_view(plt, ref, curves, title):
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    for label, (p, colour) in curves.items():
        ax.plot(p[:, 0], p[:, 1], color=colour, lw=1, label=label)
    reference_line(ax, ref[:, 0], ref[:, 1])
    p0 = next(iter(curves.values()))[0][0]
    ax.plot(p0[0], p0[1], "ko", ms=4, label="start", zorder=11)
    ax.set_aspect("equal")
    ax.set(xlabel="x [m]", ylabel="y [m]", title=title)
    ax.legend(fontsize=8, loc="upper right")
    return fig


def _three_d(plt, ref, curves, title):
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    for label, (p, colour) in curves.items():
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=colour, lw=1, label=label)
    reference_line(ax, ref[:, 0], ref[:, 1], ref[:, 2])
    zs = np.concatenate([ref[:, 2]] + [p[:, 2] for p, _ in curves.values()])
    set_min_span(ax, zs, Z_MIN_SPAN, "z")
    from matplotlib.ticker import MaxNLocator

    for a in (ax.xaxis, ax.yaxis, ax.zaxis):
        a.set_major_locator(MaxNLocator(5))
    ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", title=title)
    ax.legend(fontsize=8)
    return fig


def _angle_pair(ax, ae, t, command, curves, i, name, command_label="command Θc"):
    """Axis ``i`` of the attitude: the angles, the command on top, and ``|Θmc − Θ|`` per curve
    (``curves``: ``{label: (angles, own reference Θmc, colour)}``)."""
    for label, (ang, ref, colour) in curves.items():
        ax.plot(t, np.degrees(ang[:, i]), color=colour, lw=1, label=label)
        error_line(ae, t, np.degrees(ref[:, i] - ang[:, i]), color=colour, label=label)
    reference_line(ax, t, np.degrees(command[:, i]), lw=1, label=command_label)
    ax.set_ylabel(f"{name} [deg]")
    ae.set_ylabel("|Θmc − Θ| [deg]")
    ax.legend(fontsize=8, loc="upper right")


def _angle_figure(plt, t, command, curves, i, name, title, command_label):
    fig, [(ax, ae)] = _with_error(plt)
    _angle_pair(ax, ae, t, command, curves, i, name, command_label)
    ax.set_title(title)
    return fig


def _spans_figure(plt, t, field_curves, ylabel, title, t_s):
    """One row per axis, the whole run left and after ``t_s`` right (own y ranges);
    ``field_curves``: ``[(values (n, 3), plot kwargs)]``."""
    fig, ax = plt.subplots(3, 2, figsize=(11, 7), sharex="col", layout="constrained")
    for i, name in enumerate(AXES):
        two_spans(ax[i, 0], ax[i, 1], t, [(y[:, i], kw) for y, kw in field_curves], t_s)
        ax[i, 0].set_ylabel(ylabel.format(name))
        ax[i, 1].set_ylabel(ylabel.format(name))
    ax[0, 0].set_title("whole run")
    ax[0, 1].set_title(f"after the start-up (t ≥ {t_s:.3g} s)")
    for a in ax[2]:
        a.set_xlabel("t [s]")
    fig.suptitle(title)
    return fig


def _gains_figure(plt, t, L, cfg, colour, title):
    """k̂p, k̂d per axis; normalised by k* (dashed line at 1) when ``cfg`` is given."""
    kp, kd = gain_ratios(L, cfg) if cfg is not None else (L["kp"], L["kd"])
    fig, ax = plt.subplots(3, 2, figsize=(11, 7), sharex=True, layout="constrained")
    for i, name in enumerate(AXES):
        for col, (y, sym) in enumerate(((kp, "p"), (kd, "d"))):
            ax[i, col].plot(t, y[:, i], color=colour, lw=1)
            if cfg is not None:
                ax[i, col].axhline(1.0, color="k", ls="--", lw=0.8, zorder=10, label=f"k{sym}*")
            ax[i, col].set_ylabel(gain_label(sym, name, cfg is not None))
    for a in ax[2]:
        a.set_xlabel("t [s]")
    fig.suptitle(title)
    return fig


def _run_tracking(plt, L, title, flown="flown"):
    fig, pairs = _with_error(plt, 2)
    for i, ((ax, ae), name) in enumerate(zip(pairs, "xy")):
        _position_pair(ax, ae, L["time"], L["position_desired"], {flown: (L["position"], "C0")}, i, name)
    fig.suptitle(f"{title} position tracking")
    return fig


def _run_angles(plt, L, title, flown="Θ"):
    t = L["time"]
    fig, pairs = _with_error(plt, 3, width=9)
    for i, ((ax, ae), name) in enumerate(zip(pairs, AXES)):
        ax.plot(t, np.degrees(L["angles_reference"][:, i]), ":", color="0.3", lw=1.2, label="reference Θmc", zorder=9)
        _angle_pair(ax, ae, t, L["angles_command"], {flown: (L["angles"], L["angles_reference"], "C0")}, i, name)
    fig.suptitle(f"{title} attitude")
    return fig


def plot_run(log, out: Path, title: str = "", cfg=None, fmt: str = "png", metrics=None) -> Figures:
    """Figures of one run: tracking (with errors), top view, angles (with errors), control
    (whole run and after the start-up), gains (normalised by k* when ``cfg``, the run's
    configuration, is given).  ``metrics`` (the run's ``Metrics`` or ``metrics_dict``)
    marks a run that diverged (titles, a vertical line at the fail time)."""
    plt, out, failure = pyplot(), Path(out), failure_of(metrics)
    L = cut_after(log_arrays(log), failure)
    t, title = L["time"], failure_label(title, failure).strip()
    marks = [(failure[0], "C3")] if failure else []

    def save(fig, name, timed=True):
        mark_failures(fig, marks if timed else [])
        return save_figure(fig, out / name, fmt)

    flown = failure_label("flown", failure)
    figs = save(_run_tracking(plt, L, title, flown), "tracking.png")
    figs += save(
        _top_view(plt, L["position_desired"], {flown: (L["position"], "C0")}, f"{title} top view"),
        "top_view.png",
        timed=False,
    )
    figs += save(_run_angles(plt, L, title, failure_label("Θ", failure)), "angles.png")
    t_s = steady_start(t, t0=float(cfg.sim.t0) if cfg is not None else 0.0)
    figs += save(
        _spans_figure(plt, t, [(L["u"], dict(color="C0", lw=0.8))], "u_{} [rad²/s²]", f"{title} control inputs", t_s),
        "control.png",
    )
    return figs + save(_gains_figure(plt, t, L, cfg, "C0", f"{title} adaptive gains"), "gains.png")


def _paper_trajectory(plt, Ls, styles, out, fmt, marks=()):
    first = next(iter(Ls.values()))
    t, ref = first["time"], first["position_desired"]
    curves = {styles[m][0]: (L["position"], styles[m][1]) for m, L in Ls.items()}
    figs = Figures()
    for fig_no, i, name in ((4, 0, "x"), (5, 1, "y")):
        fig = _position_figure(plt, t, ref, curves, i, name, f"Fig {fig_no}: trajectory following in axis-{name}")
        mark_failures(fig, marks)
        figs += save_figure(fig, out / f"fig{fig_no:02d}_{name}.png", fmt)
    figs += save_figure(_top_view(plt, ref, curves, "Fig 6: top view"), out / "fig06_top.png", fmt)
    return figs + save_figure(_three_d(plt, ref, curves, "Fig 7: 3D flight"), out / "fig07_3d.png", fmt)


def _paper_angles(plt, Ls, styles, out, fmt, marks=(), healthy=()):
    first_name = next((m for m in Ls if m in healthy), next(iter(Ls)))  # whose command Θc is shown
    first = Ls[first_name]
    curves = {styles[m][0]: (L["angles"], L["angles_reference"], styles[m][1]) for m, L in Ls.items()}
    figs = Figures()
    for fig_no, i, name in ((8, 1, "pitch"), (9, 0, "roll"), (10, 2, "yaw")):
        fig = _angle_figure(
            plt,
            first["time"],
            first["angles_command"],
            curves,
            i,
            name,
            f"Fig {fig_no}: {name} angle responses",
            f"command Θc ({label_of(first_name)} run)",
        )
        mark_failures(fig, marks)
        figs += save_figure(fig, out / f"fig{fig_no:02d}_{name}.png", fmt)
    return figs


def _cost_figure(plt, t, J, colour, title):
    fig, ax = plt.subplots(3, 1, figsize=(8, 6), sharex=True, layout="constrained")
    for i, name in enumerate(AXES):
        error_line(ax[i], t, J[:, i], floor=1e-14, color=colour, lw=0.8)
        ax[i].set_ylabel(f"J_{name} = e²/2 [rad²]")
    ax[2].set_xlabel("t [s]")
    fig.suptitle(title)
    return fig


def _paper_per_mechanism(plt, m, L, style, cfg, fig_no, out, fmt, marks=()):
    label, colour = style

    def save(fig, name):
        mark_failures(fig, marks)
        return save_figure(fig, out / name, fmt)

    t = L["time"]
    t_s = steady_start(t, t0=float(cfg.sim.t0) if cfg is not None else 0.0)
    control = _spans_figure(
        plt,
        t,
        [(L["u"], dict(color=colour, lw=0.8))],
        "u_{} [rad²/s²]",
        f"Fig {fig_no}: controller response with {label}",
        t_s,
    )
    figs = save(control, f"fig{fig_no:02d}_{m}_control.png")
    figs += save(
        _cost_figure(plt, t, L["cost"], colour, f"Fig {fig_no + 1}: minimisation of J with {label}"),
        f"fig{fig_no + 1:02d}_{m}_cost.png",
    )
    gains = gain_ratios(L, cfg) if cfg is not None else (L["kp"], L["kd"])
    for k, (sym, y) in enumerate(zip("pd", gains)):
        fig, ax = plt.subplots(3, 1, figsize=(8, 6), sharex=True, layout="constrained")
        for i, name in enumerate(AXES):
            ax[i].plot(t, y[:, i], color=colour, lw=0.9)
            if cfg is not None:
                ax[i].axhline(1.0, color="k", ls="--", lw=0.8, zorder=10, label=f"ideal k{sym}*")
            ax[i].set_ylabel(gain_label(sym, name, cfg is not None))
        ax[2].set_xlabel("t [s]")
        fig.suptitle(
            f"Fig {fig_no + 2 + k}: convergence of $\\hat k_{sym}$ with {label}"
            + (" (normalised by the ideal gain)" if cfg is not None else "")
        )
        figs += save(fig, f"fig{fig_no + 2 + k:02d}_{m}_k{sym}.png")
    return figs


def plot_paper(logs: Mapping[str, object], out: Path, configs=None, fmt: str = "png", results=None) -> Figures:
    """The comparison figures, numbered as the paper's Figs 4–26 (four figures per
    mechanism from Fig 11 on, in the order of ``logs``).  ``configs`` (``{name: Config}`` or
    one ``Config``) gives the ideal gains k* that normalise the gain figures; ``results``
    (``run_paper``'s, or ``{name: Metrics}``) marks the mechanisms that diverged."""
    plt, out = pyplot(), Path(out)
    fails = {m: failure_of((results or {}).get(m)) for m in logs}
    Ls = {m: cut_after(log_arrays(log), fails[m]) for m, log in logs.items()}
    styles = {m: (failure_label(lab, fails[m]), c) for m, (lab, c) in mechanism_styles(Ls).items()}
    marks = {m: [(f[0], styles[m][1])] if (f := fails[m]) else [] for m in Ls}
    every = [mk for m in Ls for mk in marks[m]]
    cfgs = configs if isinstance(configs, Mapping) or configs is None else {m: configs for m in Ls}
    figs = _paper_trajectory(plt, Ls, styles, out, fmt, every)
    figs += _paper_angles(plt, Ls, styles, out, fmt, every, healthy=[m for m in Ls if not fails[m]])
    for k, (m, L) in enumerate(Ls.items()):
        cfg = (cfgs or {}).get(m)
        figs += _paper_per_mechanism(plt, m, L, styles[m], cfg, 11 + 4 * k, out, fmt, marks[m])
    return figs
