"""Plotting and statistics helpers (public): what the CLI figures and the notebooks draw with.

Axes-level drawing (each takes a matplotlib ``Axes``): ``reference_line`` (dashed, drawn on top
of the coloured curves), ``error_line`` (|error| on a log scale), ``two_spans`` (a whole-run
panel and a panel after the start-up transient, each with its own y range), ``ecdf_line``,
``scatter_index`` (index against a parameter, diverged members marked at the top),
``heatmap`` (one colour scale given by ``shared_norm``), ``mark_diverged``, ``set_min_span``,
``param_axis`` (a swept key's axis: log or linear, never reaching impossible values).

Numbers: ``gain_ratios`` (k̂/k*, dimensionless, from the run's configuration), ``ecdf``,
``quantile_summary``, ``shared_norm`` (one vmin/vmax for several arrays), ``steady_start``,
``axis_log`` (whether a list of values wants a log axis).

Diverged runs: a study's reductions read each member's ``status``; a diverged member's
indices are never drawn or summarised as values beside a healthy member's (they cover
only the time before it failed).  ``ecdf(..., count_inf=True)`` and ``quantile_summary``
count a diverged run as +inf (worse than every stable run); ``result_grid`` keeps the
best stable member per cell; ``heatmap`` and ``scatter_index`` mark diverged members.

Nothing here changes matplotlib's backend (a notebook's ``plt.show()`` keeps working).

Labels with units: ``index_label`` (a metric column such as ``l2_e_pitch``) and ``key_label``
(a config key, its unit from the field metadata).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from ..core._metrics import field_of
from ..studies._table import quantile, quantile_summary

__all__ = [
    "index_label",
    "key_label",
    "gain_ratios",
    "ideal_gain_values",
    "reference_line",
    "error_line",
    "steady_start",
    "two_spans",
    "ecdf",
    "ecdf_line",
    "quantile",
    "quantile_summary",
    "shared_norm",
    "heatmap",
    "mark_diverged",
    "scatter_index",
    "cell_edges",
    "log_colorbar",
    "result_grid",
    "result_table",
    "join_labels",
    "distributions",
    "set_min_span",
    "focus_log_axis",
    "gain_label",
    "wants_log",
    "axis_log",
    "param_axis",
    "mark_cells",
    "ERROR_FLOOR",
    "INDEX_UNITS",
]

#: Unit of each built-in metric column by its prefix (0.2's table; ``index_label`` reads the
#: registered metrics' ``Field``s).
INDEX_UNITS = {
    "l2_e_": "deg",
    "l2_ec_": "deg",
    "l2_u_": "rad²/s²",
    "pos_rms_": "m",
    "max_angle_deg": "deg",
    "saturated_fraction": "-",
    "fail_time": "s",
}
#: Smallest error drawn on a log axis (an exact zero would vanish).
ERROR_FLOOR = 1e-9


def index_label(index: str, metrics=None) -> str:
    """``"pitch L2[e] [deg]"`` for ``"l2_e_pitch"``: any metric column with its axis, label
    and unit, from the metrics' fields (default: the registered metrics)."""
    if index == "fail_time":
        return "fail time [s]"
    f = field_of(index, metrics)
    if f is None:
        return index
    if f.axes:
        axis = f.axes[f.columns.index(index)]
        return f"{axis} {f.label} [{f.unit}]"
    return f"{f.label} [{f.unit}]"


def key_label(cfg, key: str, mechanisms: Sequence = ()) -> str:
    """``key [unit]`` with the unit from the field metadata (``quadjax.config._keys.field_meta``);
    a ``mechanism.*`` key is looked up on each of ``mechanisms`` in turn.  ``key`` alone when
    no configuration knows it."""
    from ..config._keys import field_meta

    if cfg is None:
        return key
    cands = [cfg] + [cfg.with_mechanism(m) for m in mechanisms]
    for c in cands:
        try:
            unit = field_meta(c, key).get("unit")
        except Exception:  # noqa: BLE001 - a key of another mechanism: try the next
            continue
        return f"{key} [{unit}]" if unit else key
    return key


def ideal_gain_values(cfg) -> tuple[np.ndarray, np.ndarray]:
    """``(kp*, kd*)`` per axis in the logged (paper) units: ``κp*/C2 = ωn²/C2`` and
    ``κd*/C2 = (2ζωn − C1)/C2``."""
    from ..core._adaptive import ideal_gains
    from ..core._vehicle import c2

    kp, kd = ideal_gains(cfg.reference, cfg.quad.c1)
    C2 = np.asarray(c2(cfg.quad), dtype=float)
    return np.broadcast_to(np.asarray(kp, float) / C2, (3,)), np.broadcast_to(np.asarray(kd, float) / C2, (3,))


def gain_ratios(log, cfg) -> tuple[np.ndarray, np.ndarray]:
    """``(k̂p/kp*, k̂d/kd*)``, each ``(n, 3)`` and dimensionless (1 = the reference model
    matched exactly); ``log`` a ``Log`` or a mapping with ``kp``, ``kd``."""
    kp_star, kd_star = ideal_gain_values(cfg)
    get = log.get if isinstance(log, dict) else lambda k: getattr(log, k)
    return np.asarray(get("kp"), float) / kp_star, np.asarray(get("kd"), float) / kd_star


def gain_label(which: str, axis: str = "", normalised: bool = True) -> str:
    """Axis label of a gain: ``k̂p/kp* roll [-]`` (mathtext) or ``k̂p roll [paper units]``."""
    sym = rf"\hat k_{which}/k_{which}^*" if normalised else rf"\hat k_{which}"
    return f"${sym}$ {axis} " + ("[-]" if normalised else "[paper units]")


def reference_line(ax, x, y, *more, label: str = "reference", **kw):
    """The reference as a black dashed line drawn above the coloured curves (``zorder=10``)."""
    style = dict(color="k", ls="--", lw=1.2, zorder=10, label=label)
    return ax.plot(x, y, *more, **{**style, **kw})


def error_line(ax, t, err, floor: float = ERROR_FLOOR, **kw):
    """``|err|`` on a log y axis (values below ``floor`` drawn at ``floor``)."""
    ax.set_yscale("log")
    lines = ax.plot(t, np.maximum(np.abs(np.asarray(err, float)), floor), **{"lw": 0.9, **kw})
    focus_log_axis(ax)
    return lines


def focus_log_axis(ax, decades: float = 5.0, q: float = 0.01):
    """Bottom of a log y axis at the ``q`` quantile of its lines' data, at most ``decades``
    below the top, so an isolated near-zero sample (e.g. the start) does not flatten the rest."""
    ys = [np.asarray(ln.get_ydata(), float) for ln in ax.get_lines()]
    y = np.concatenate(ys) if ys else np.array([])
    y = y[np.isfinite(y) & (y > 0)]
    if y.size:
        top = float(y.max())
        ax.set_ylim(max(float(np.quantile(y, q)), top * 10.0**-decades), top * 2.0)


def steady_start(t, fraction: float = 0.1, t0: float = 0.0, settle: float = 3.0) -> float:
    """Start of the "after the start-up" panel: ``t0`` or ``fraction`` of the horizon, or
    ``settle`` seconds (at most half the horizon), whichever is latest."""
    t = np.asarray(t, float)
    horizon = t[-1] - t[0]
    return float(max(t0, t[0] + max(fraction * horizon, min(settle, 0.5 * horizon))))


def _padded(lo, hi, pad=0.05):
    span = hi - lo if hi > lo else max(abs(hi), 1e-12)
    return lo - pad * span, hi + pad * span


def two_spans(ax_all, ax_steady, t, curves: Iterable, t_s: float):
    """Draw ``curves`` (``(y, plot kwargs)``) on the whole run (``ax_all``) and after ``t_s``
    (``ax_steady``, its y range from the data after ``t_s`` only), so a start-up transient
    does not hide the steady state."""
    t = np.asarray(t, float)
    late = t >= t_s
    lo, hi = np.inf, -np.inf
    for y, kw in curves:
        y = np.asarray(y, float)
        ax_all.plot(t, y, **kw)
        ax_steady.plot(t[late], y[late], **kw)
        fin = y[late][np.isfinite(y[late])]
        if fin.size:
            lo, hi = min(lo, fin.min()), max(hi, fin.max())
    if late.any():
        ax_steady.set_xlim(t[late][0], t[-1])
    if np.isfinite(lo):
        ax_steady.set_ylim(*_padded(lo, hi))


def ecdf(values, count_inf: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """``(x, F)``: the sorted finite values and the fraction of values ≤ each.  With
    ``count_inf`` a +inf value (e.g. a diverged run's index) counts in the denominator,
    so ``F`` ends below 1 by the fraction of +inf values; NaN never counts."""
    v = np.asarray(values, float)
    total = int(np.sum(np.isfinite(v) | (v == np.inf))) if count_inf else int(np.isfinite(v).sum())
    v = np.sort(v[np.isfinite(v)])
    return v, np.arange(1, v.size + 1) / max(total, 1)


def ecdf_line(ax, values, count_inf: bool = False, **kw):
    """The empirical CDF of ``values`` as a step line (nothing when no value is finite);
    ``count_inf``: see ``ecdf``."""
    x, f = ecdf(values, count_inf)
    return ax.step(x, f, where="post", **kw) if x.size else []


def shared_norm(arrays: Iterable, log: bool | None = None):
    """One colour scale (``Normalize`` or ``LogNorm``) spanning the finite values of all
    ``arrays``; ``log=None`` picks a log scale when every value is > 0 and they span more
    than a factor of 20."""
    from matplotlib.colors import LogNorm, Normalize

    vals = np.concatenate([np.ravel(np.asarray(a, float)) for a in arrays] or [np.array([np.nan])])
    vals = vals[np.isfinite(vals)]
    if not vals.size:
        return Normalize(0.0, 1.0)
    lo, hi = float(vals.min()), float(vals.max())
    if log is None:
        log = wants_log(vals)
    if log and lo > 0:
        return LogNorm(lo, hi if hi > lo else lo * 10)
    return Normalize(lo, hi if hi > lo else lo + 1.0)


def cell_edges(v, log: bool = True) -> np.ndarray:
    """Edges of the cells centred on the sorted values ``v`` (midpoints in log space when
    ``log``).  On a linear axis the values ``v >= 0`` are not given a cell reaching below 0."""
    v = np.asarray(v, float)
    f, g = (np.log, np.exp) if log else (lambda x: x, lambda x: x)
    lv = f(v)
    if lv.size == 1:
        edges = g(lv + np.array([-0.5, 0.5]))
    else:
        mid = 0.5 * (lv[1:] + lv[:-1])
        edges = g(np.concatenate([[2 * lv[0] - mid[0]], mid, [2 * lv[-1] - mid[-1]]]))
    if not log and v.size and v.min() >= 0:
        edges[0] = max(edges[0], 0.0)
    return edges


def axis_log(values, decades: float = 2.0) -> bool:
    """Whether a swept key's values want a log axis: all > 0 and spanning at least
    ``decades`` decades, or so spread at the bottom that linear cells centred on them would
    reach 0 (the second value at least 3× the first), e.g. ``[5e4, 1e9]`` or ``[1e3, 1e4]``."""
    v = np.unique(np.asarray(values, float)[np.isfinite(np.asarray(values, float))])
    if v.size < 2 or v[0] <= 0:
        return False
    return bool(v[-1] / v[0] >= 10.0**decades or v[1] >= 3 * v[0])


def param_axis(ax, values, log: bool, axis: str = "x"):
    """Scale of a swept key's axis: log, or linear not extended below 0 when every value is >= 0."""
    getattr(ax, f"set_{axis}scale")("log" if log else "linear")
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if not log and v.size and v.min() >= 0:
        lo, hi = getattr(ax, f"get_{axis}lim")()
        if lo < 0:
            getattr(ax, f"set_{axis}lim")(0.0, hi)


def heatmap(
    ax,
    xs,
    ys,
    grid,
    norm,
    ok=None,
    cmap: str = "viridis",
    star=None,
    log=(False, False),
    ticks: bool = False,
    masked: str = "diverged",
):
    """``grid`` (``(len(ys), len(xs))``) on the cells centred at ``xs``, ``ys`` with ``norm``;
    cells where ``ok`` is False (or the value is not finite) are grey and marked
    (``mark_cells`` with the label ``masked``: ``"diverged"``, a red ×, by default);
    ``star=(x, y)`` marks a point (e.g. the preset); ``log`` = (x log, y log) scales and
    cell edges; ``ticks``: label the grid values themselves."""
    grid = np.asarray(grid, float)
    ok = np.isfinite(grid) if ok is None else np.asarray(ok, bool) & np.isfinite(grid)
    ax.set_facecolor("0.8")
    mesh = ax.pcolormesh(
        cell_edges(xs, log[0]),
        cell_edges(ys, log[1]),
        np.ma.masked_where(~ok, grid),
        norm=norm,
        cmap=cmap,
        shading="flat",
    )
    yy, xx = np.nonzero(~ok)
    mark_cells(ax, np.asarray(xs)[xx], np.asarray(ys)[yy], masked)
    if star is not None:
        ax.plot(*star, marker="*", color="gold", mec="black", ms=13, ls="", label="preset", zorder=12)
    ax.set_xscale("log" if log[0] else "linear")
    ax.set_yscale("log" if log[1] else "linear")
    if ticks:
        ax.set_xticks(xs, [f"{v:.2g}" for v in xs], fontsize=7, rotation=45)
        ax.set_yticks(ys, [f"{v:.2g}" for v in ys], fontsize=7)
        ax.minorticks_off()
    return mesh


def log_colorbar(fig, mesh, ax, label: str | None = None, ticks: int = 5, **kw):
    """A colour bar with ``ticks`` plainly labelled ticks (log-spaced for a ``LogNorm``)."""
    from matplotlib.colors import LogNorm
    from matplotlib.ticker import NullLocator

    cb = fig.colorbar(mesh, ax=ax, label=label, **kw)
    n = mesh.norm
    lo, hi = n.vmin, n.vmax  # set: the mappable has data, so its norm is scaled
    assert lo is not None and hi is not None
    cb.set_ticks(np.geomspace(lo, hi, ticks) if isinstance(n, LogNorm) else np.linspace(lo, hi, ticks))
    cb.ax.yaxis.set_minor_locator(NullLocator())
    cb.ax.set_yticklabels([f"{t:.4g}" for t in cb.get_ticks()])
    return cb


def result_grid(
    result,
    kx: str,
    ky: str,
    value,
    select=None,
    sx: float = 1.0,
    sy: float = 1.0,
    best: str = "min",
    stable_only: bool = True,
):
    """``(xs, ys, Z, OK)``: column ``value`` (a name or an array over the rows) of a sweep
    result on the grid of the unique ``kx`` (columns) and ``ky`` (rows) values, divided by
    ``sx``, ``sy``; where several members share a cell (other keys vary) the ``best``
    (``"min"`` or ``"max"``) value of its stable members.  ``OK``: some member of the cell
    is stable; ``select``: a boolean row mask.  ``stable_only=False`` counts every member
    (e.g. ``fail_time`` with ``best="max"``: the latest failure, inf if one never diverged)."""
    sel = np.ones(len(result.rows), bool) if select is None else np.asarray(select, bool)
    x = result.column(kx)[sel].astype(float) / sx
    y = result.column(ky)[sel].astype(float) / sy
    v = np.asarray(value, float)[sel] if not isinstance(value, str) else result.column(value)[sel].astype(float)
    ok = (result.column("status")[sel] == "ok") | (not stable_only)
    pick = {"min": min, "max": max}[best]
    xs, ys = np.unique(x), np.unique(y)
    Z, OK = np.full((ys.size, xs.size), np.nan), np.zeros((ys.size, xs.size), bool)
    for xi, yi, vi, oi in zip(np.searchsorted(xs, x), np.searchsorted(ys, y), v, ok):
        if oi:
            Z[yi, xi] = vi if not OK[yi, xi] else pick(Z[yi, xi], vi)
            OK[yi, xi] = True
    return xs, ys, Z, OK


def _as_column(v, text: bool) -> np.ndarray:
    if not text:
        try:
            return np.asarray(v, dtype=float)
        except (TypeError, ValueError):  # a text column (e.g. fail_reason)
            pass
    return np.asarray(v).astype(str)


def result_table(result, select=None) -> dict:
    """A sweep or robustness result as ``{column: array}`` (``mechanism``, ``status`` and other
    text columns as text, the rest as floats) plus ``ok`` (status ``"ok"``); ``select``: a mask over the members."""
    cols = {c: result.column(c) for c in result.columns}
    member = np.asarray(cols["member"]).astype(int)
    keep = np.ones(len(member), bool) if select is None else np.asarray(select, bool)[member]
    out = {c: _as_column(v, c in ("mechanism", "status"))[keep] for c, v in cols.items()}
    out["ok"] = out["status"] == "ok"
    return out


def join_labels(mechanisms) -> str:
    """``"MIT, MIT-SM and MIT-HOSM"``: the mechanisms' labels joined for a sentence."""
    from ..core._registry import label_of

    ms = [label_of(m) for m in mechanisms]
    return ms[0] if len(ms) == 1 else ", ".join(ms[:-1]) + " and " + ms[-1]


#: Marker and colour of ``mark_cells`` per label (another label: a black dot).
MARKS = {"diverged": ("x", "red"), "never diverged": ("o", "tab:green")}


def mark_cells(ax, x, y, kind: str = "diverged", **kw):
    """Markers at ``(x, y)`` with one legend entry (``label=``, default ``kind``): red × for
    ``kind="diverged"``, green ○ for ``"never diverged"`` (``MARKS``); ``kw`` go to ``plot``."""
    marker, colour = MARKS.get(kind, (".", "k"))
    if len(x):
        style = dict(color=colour, ms=6, mew=1.5, ls="none", label=kind, zorder=11, mfc="none")
        ax.plot(x, y, marker, **{**style, **kw})


def mark_diverged(ax, x, y, label: str = "diverged"):
    """Red crosses at the diverged members ``(x, y)`` (with one legend entry)."""
    mark_cells(ax, x, y, "diverged", label=label)


def wants_log(values, ratio: float = 20.0) -> bool:
    """True when the finite values are all > 0 and span more than ``ratio`` (a log axis helps)."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    return bool(v.size) and bool(v.min() > 0) and float(v.max() / v.min()) > ratio


def scatter_index(
    ax,
    x,
    y,
    ok,
    color=None,
    label: str | None = None,
    logy: bool | None = None,
    top: str = "diverged",
    top_label: str | None = None,
):
    """Index ``y`` against a parameter ``x``: the members where ``ok`` as dots (legend
    ``label``), the others marked along the top of the axes (``mark_cells`` of kind ``top``:
    red crosses for diverged members; for ``fail_time`` pass ``ok`` = diverged and
    ``top="never diverged"``; legend ``top_label``, default ``"top (label)"``);
    ``logy=None``: a log y axis when ``wants_log``."""
    from matplotlib.transforms import blended_transform_factory

    x, y, ok = np.asarray(x, float), np.asarray(y, float), np.asarray(ok, bool)
    good = ok & np.isfinite(y)
    ax.plot(x[good], y[good], ".", ms=3.5, alpha=0.7, color=color, label=label, ls="none")
    if wants_log(y[good]) if logy is None else logy:
        ax.set_yscale("log")
    if (~ok).any():
        tr = blended_transform_factory(ax.transData, ax.transAxes)
        mark_cells(
            ax,
            x[~ok],
            np.full((~ok).sum(), 0.97),
            top,
            transform=tr,
            ms=4,
            label=top_label or (f"{top} ({label})" if label else top),
        )


def set_min_span(ax, values, span: float, axis: str = "z"):
    """Limits of ``axis`` covering ``values`` and at least ``span`` wide (centred)."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    lo, hi = (float(v.min()), float(v.max())) if v.size else (-span / 2, span / 2)
    if hi - lo < span:
        mid = 0.5 * (lo + hi)
        lo, hi = mid - span / 2, mid + span / 2
    getattr(ax, f"set_{axis}lim")(lo, hi)


def distributions(tab, indices, mechanisms, nominal=None, bound=None, title: str = ""):
    """ECDFs over all samples (top; a diverged run counts as +inf, so a curve ending below 1
    shows the diverged fraction; each legend entry says the stable share) and box plots of
    the stable runs (bottom; each tick says how many diverged), one column per
    ``(column, label)`` of ``indices``; ``tab`` from ``result_table``; ``nominal``:
    ``{mechanism: {column: value}}`` drawn dotted / as ×; ``bound``: a dashed limit on
    ``pos_rms_total``.  Returns the figure."""
    import matplotlib.pyplot as plt

    from ._figures import mechanism_styles

    styles = mechanism_styles(mechanisms)
    fig, axs = plt.subplots(2, len(indices), figsize=(3.2 * len(indices), 6.2), squeeze=False, layout="constrained")
    for j, (c, label) in enumerate(indices):
        data = []
        for m, (lab, colour) in styles.items():
            sel = tab["mechanism"] == m
            v = np.sort(tab[c][sel & tab["ok"]])
            data.append(v)
            if v.size:
                share = f"{100 * v.size / max(sel.sum(), 1):.0f}% stable"
                axs[0, j].step(
                    v,
                    np.arange(1, v.size + 1) / sel.sum(),
                    where="post",
                    color=colour,
                    lw=1.2,
                    label=f"{lab} ({share})",
                )
            if nominal is not None:
                axs[0, j].axvline(nominal[m][c], color=colour, ls=":", lw=0.8)
        if wants_log(np.concatenate(data + [np.array([np.nan])])):
            axs[0, j].set_xscale("log")
            axs[1, j].set_yscale("log")
        if bound is not None and c == "pos_rms_total":
            axs[0, j].axvline(bound, color="k", ls="--", lw=1, label=f"bound {bound:g} m")
        axs[0, j].set(xlabel=label, ylim=(0, 1.02))
        axs[1, j].boxplot([d if d.size else [np.nan] for d in data], showfliers=True, flierprops={"markersize": 2})
        bad = [int(np.sum((tab["mechanism"] == m) & ~tab["ok"])) for m in styles]
        axs[1, j].set_xticks(
            range(1, len(styles) + 1),
            [f"{s[0]}\n({b} diverged)" if b else s[0] for s, b in zip(styles.values(), bad)],
            rotation=30,
            fontsize=8,
        )
        if nominal is not None:
            axs[1, j].plot(range(1, len(styles) + 1), [nominal[m][c] for m in styles], "kx", ms=6, label="nominal")
        axs[1, j].set_ylabel(label)
    axs[0, 0].set_ylabel("fraction of samples ≤ x")
    axs[0, 0].legend(loc="lower right", fontsize=7)
    if nominal is not None:
        axs[1, 0].legend(loc="upper left", fontsize=7)
    fig.suptitle(title)
    return fig
