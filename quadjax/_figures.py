"""Shared figure helpers: the Agg pyplot, atomic saving, logs as arrays, and the label and
colour of each mechanism (from its class: ``label_of``, ``color_of``; a mechanism without
a colour takes the next colour of matplotlib's cycle that no other mechanism in the figure
uses)."""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

import numpy as np

from ._registry import color_of, label_of, name_of

__all__ = ["pyplot", "save_figure", "log_arrays", "mechanism_styles", "AXES"]

AXES = ("roll", "pitch", "yaw")


def pyplot():
    """``matplotlib.pyplot`` on the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: Path) -> Path:
    """Write ``fig`` to ``path`` atomically (a temporary file, then a rename) and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp" + path.suffix)
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    tmp.replace(path)
    pyplot().close(fig)
    return path


def log_arrays(log) -> dict[str, np.ndarray]:
    """A ``Log`` as ``{field: NumPy array}``."""
    return {k: np.asarray(v) for k, v in log._asdict().items()}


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
