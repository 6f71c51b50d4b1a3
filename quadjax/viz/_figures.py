"""Shared figure helpers: pyplot (the user's backend, never changed), atomic saving in PNG,
PDF or SVG, logs as arrays, the label and colour of each mechanism (from its class:
``label_of``, ``color_of``; a mechanism without a colour takes the next colour of
matplotlib's cycle that no other mechanism in the figure uses), the marking of a run that
diverged (its legend label says so, its curves end at the fail time, a dotted vertical line
marks it), and a description of each saved figure (axis labels, scales, line z-orders, axis
and colour limits) that the tests and callers can inspect."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from ..core._errors import ConfigError
from ..core._registry import color_of, label_of, name_of

__all__ = [
    "pyplot",
    "save_figure",
    "log_arrays",
    "mechanism_styles",
    "AXES",
    "FORMATS",
    "Figures",
    "describe_figure",
    "check_format",
    "use_agg_unless_chosen",
    "failure_of",
    "failure_label",
    "cut_after",
    "mark_failures",
]

AXES = ("roll", "pitch", "yaw")
FORMATS = ("png", "pdf", "svg")
DPI = 120  # raster resolution of PNGs (vector formats ignore it)


class Figures(list):
    """The saved files (a ``list`` of ``Path``) and, in ``info``, one ``describe_figure``
    dict per file (same order)."""

    def __init__(self, paths=(), info=()):
        super().__init__(paths)
        self.info = list(info)

    def __add__(self, other):
        return Figures(list(self) + list(other), self.info + list(getattr(other, "info", [{}] * len(other))))

    def __iadd__(self, other):
        return self + other


def check_format(fmt: str) -> str:
    """``fmt`` if it is one of ``FORMATS``, else the one-line ``ConfigError``."""
    if fmt not in FORMATS:
        raise ConfigError("--format", fmt, "must be one of " + ", ".join(FORMATS))
    return fmt


def pyplot():
    """``matplotlib.pyplot`` on whatever backend the user (or matplotlib) chose: the library
    never changes the backend, so a notebook's ``plt.show()`` keeps working after a quadjax
    figure.  Every figure is saved and closed.  The command line picks Agg for itself
    (``use_agg_unless_chosen``)."""
    import matplotlib.pyplot as plt

    return plt


def use_agg_unless_chosen() -> None:
    """For the command line, which only writes files: matplotlib's non-interactive Agg
    backend unless the user chose one (``MPLBACKEND``, a ``matplotlibrc``, or pyplot already
    in use).  Never called on import."""
    import os
    import sys

    if os.environ.get("MPLBACKEND") or "matplotlib.pyplot" in sys.modules:
        return
    import matplotlib

    chosen = getattr(matplotlib.rcParams, "_get_backend_or_none", lambda: "unknown")()
    if chosen is None:  # matplotlib would pick one itself (rcsetup's auto sentinel)
        matplotlib.use("Agg")


def _describe_axes(ax) -> dict:
    d = dict(
        xlabel=ax.get_xlabel(),
        ylabel=ax.get_ylabel(),
        title=ax.get_title(),
        xscale=ax.get_xscale(),
        yscale=ax.get_yscale(),
        xlim=tuple(map(float, ax.get_xlim())),
        ylim=tuple(map(float, ax.get_ylim())),
        lines=[(ln.get_label(), ln.get_zorder(), ln.get_linestyle()) for ln in ax.get_lines()],
    )
    if hasattr(ax, "get_zlabel"):
        d.update(zlabel=ax.get_zlabel(), zlim=tuple(ax.get_zlim()))
    d["clim"] = [
        tuple(float(c) for c in im.get_clim()) for im in ax.collections + ax.images if im.get_array() is not None
    ]
    return d


def describe_figure(fig) -> dict:
    """``{"suptitle", "axes": [per-axes dict]}`` of a matplotlib figure (colour bars excluded)."""
    axes = [a for a in fig.axes if a.get_label() != "<colorbar>"]
    return dict(suptitle=fig.get_suptitle(), axes=[_describe_axes(a) for a in axes])


def hash_metadata(title: str, what: str, name: str, digest: str, fmt: str) -> dict[str, str]:
    """A figure file's metadata naming the study it shows: ``"{what}, {name} {digest}"`` as
    the description (PNG text chunks, PDF Subject/Keywords, SVG Description), and the
    digest under ``name`` in a PNG."""
    text = f"{what}, {name.replace('_', ' ')} {digest}"
    if fmt == "png":
        return {"Title": title, "Description": text, name: digest}
    if fmt == "pdf":
        return {"Title": title, "Subject": text, "Keywords": digest}
    return {"Title": title, "Description": text}


def save_figure(fig, path: Path, fmt: str = "png", metadata: dict[str, str] | None = None) -> Figures:
    """Write ``fig`` to ``path`` with the extension of ``fmt`` atomically (a temporary file,
    then a rename) and close it; a one-element ``Figures``.  ``metadata``: the file's
    metadata (matplotlib's ``savefig(metadata=...)``; the keys the format allows)."""
    path = Path(path).with_suffix("." + check_format(fmt))
    path.parent.mkdir(parents=True, exist_ok=True)
    info = describe_figure(fig)
    tmp = path.with_name(path.stem + ".tmp" + path.suffix)
    fig.savefig(tmp, dpi=DPI, bbox_inches="tight", format=fmt, metadata=metadata)
    tmp.replace(path)
    pyplot().close(fig)
    return Figures([path], [info])


def log_arrays(log) -> dict[str, np.ndarray]:
    """A ``Log`` (or a mapping of arrays) as ``{field: NumPy array}``."""
    items = log.items() if isinstance(log, dict) else log._asdict().items()
    return {k: np.asarray(v) for k, v in items}


def mechanism_styles(mechanisms: Iterable) -> dict[str, tuple[str, str]]:
    """``{name: (label, colour)}`` for mechanism names or objects, in order."""
    from matplotlib import rcParams
    from matplotlib.colors import to_hex

    items = [(m if isinstance(m, str) else name_of(m), m) for m in mechanisms]
    own = {name: color_of(m) for name, m in items}
    used = {to_hex(c) for c in own.values() if c is not None}
    cycle = [c for c in rcParams["axes.prop_cycle"].by_key().get("color", ["k"]) if to_hex(c) not in used] or ["k"]
    out, k = {}, 0
    for name, m in items:
        colour = own[name]
        if colour is None:
            colour, k = cycle[k % len(cycle)], k + 1
        out[name] = (label_of(m), colour)
    return out


#: The log fields that do not depend on the flight (kept whole when a diverged run is cut).
_SCHEDULED = ("time", "position_desired")


def failure_of(run) -> tuple[float, str] | None:
    """``(fail_time, reason)`` of a run that diverged, else None.  ``run``: a ``Metrics``,
    a ``metrics_dict`` / ``run_paper`` results entry, or None (unknown: treated as healthy)."""
    if run is None:
        return None
    if isinstance(run, dict):
        bad = run.get("status") == "diverged" or not run.get("ok", True)
        return (float(run["fail_time"]), str(run["fail_reason"])) if bad else None
    from ..core._metrics import FAIL_REASONS

    t = float(np.asarray(run.fail_time).reshape(-1)[0])
    return None if t == np.inf else (t, FAIL_REASONS[int(np.asarray(run.fail_reason).reshape(-1)[0])])


def failure_label(label: str, failure: tuple[float, str] | None) -> str:
    """``"MIT (diverged 0.42 s)"`` for a diverged run, ``label`` otherwise."""
    return label if failure is None else f"{label} (diverged {failure[0]:.2f} s)"


def cut_after(L: dict, failure: tuple[float, str] | None) -> dict:
    """``L`` (``log_arrays``) with the flight's samples after the fail time as NaN (the
    curves of a diverged run end where it failed; the reference is kept)."""
    if failure is None:
        return L
    late = np.asarray(L["time"]) > failure[0]
    out = {}
    for k, v in L.items():
        if k in _SCHEDULED or v.dtype.kind != "f":
            out[k] = v
        else:
            out[k] = v.copy()
            out[k][late] = np.nan
    return out


def mark_failures(fig, marks) -> None:
    """A dotted vertical line at each ``(fail_time, colour)`` of ``marks`` on every time
    axes of ``fig`` (left out of the legends)."""
    for ax in fig.axes:
        if ax.get_label() == "<colorbar>":
            continue
        for t, colour in marks:
            ax.axvline(t, color=colour, ls=":", lw=1.2, zorder=9, label="_diverged")
