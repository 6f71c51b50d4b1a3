"""The figure of a ``studies.boundaries`` study, drawn from its measured bisections only:
per vehicle a panel, per arm a row with the bracket ``[last success, first failure]`` as a
bar and the boundary as a dot; a row whose range has no boundary is an arrow past the end
it ran off (``> high``: no failure in the range; ``< low``: failed at the low end), never a
dot.  The study hash is in the footer, the file name (first 16 hex digits) and the file's
metadata."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._figures import Figures, check_format, hash_metadata, pyplot, save_figure

__all__ = ["boundaries_figure", "plot_boundaries"]


def boundaries_figure(study):
    """The figure of ``study`` (a ``BoundaryStudy``)."""
    plt = pyplot()
    vehicles = list(study.vehicles) or [None]
    arms = list(study.arms)
    found = [r.boundary.bracket for r in study.rows if r.boundary.found]
    ends = [x for br in found for x in br if x > 0]
    log = bool(ends) and study.low >= 0 and max(ends) / min(ends) > 10
    left = min(ends) / 4 if log else study.low  # on a log axis, 0 (the low end) is drawn at its left edge

    def at(x: float) -> float:
        return max(x, left)

    fig, axes = plt.subplots(
        1, len(vehicles), figsize=(3.6 * len(vehicles) + 1.2, 0.42 * len(arms) + 1.4), sharey=True, squeeze=False
    )
    for ax, veh in zip(axes[0], vehicles):
        for j, arm in enumerate(arms):
            row = next(r for r in study.rows if r.arm == arm and r.vehicle == veh)
            b = row.boundary
            if b.found:
                lo, hi = b.bracket
                ax.plot([at(lo), at(hi)], [j, j], color="0.3", lw=4, solid_capstyle="butt")
                ax.plot([at(b.value)], [j], "o", color="tab:blue" if b.consistent else "tab:red", ms=5)
                ax.annotate(
                    f"{b.value:.3g}", (hi, j), xytext=(4, 0), textcoords="offset points", va="center", fontsize=7
                )
            elif row.outcome() == "fails at low":
                ax.plot([at(study.low)], [j], "<", color="tab:red", ms=7)
                ax.annotate(
                    f"< {study.low:g}",
                    (at(study.low), j),
                    xytext=(6, 0),
                    textcoords="offset points",
                    va="center",
                    fontsize=7,
                )
            else:
                ax.plot([study.high], [j], ">", color="tab:green", ms=7)
                ax.annotate(
                    f"> {study.high:g}",
                    (study.high, j),
                    xytext=(-6, 6),
                    textcoords="offset points",
                    ha="right",
                    fontsize=7,
                )
        if log:
            ax.set_xscale("log")
            ax.set_xlim(left, study.high * 1.5)
        else:
            ax.set_xlim(study.low, study.high + 0.05 * (study.high - study.low))
        ax.set_title(veh or "", fontsize=9)
        ax.set_xlabel(study.key)
        ax.grid(axis="x", alpha=0.3)
    axes[0][0].set_yticks(np.arange(len(arms)), arms)
    axes[0][0].invert_yaxis()
    fig.suptitle(f"Failure boundary in {study.key} (bar: bracket; red dot: not monotone around it)", fontsize=9)
    fig.text(0.5, -0.01, f"study hash {study.study_hash}", ha="center", va="top", fontsize=7, family="monospace")
    fig.tight_layout()
    return fig


def _metadata(study, title: str, fmt: str) -> dict[str, str]:
    return hash_metadata(title, "quadjax boundaries", "study_hash", study.study_hash, fmt)


def plot_boundaries(study, out: Path, fmt: str = "png") -> Figures:
    """Write ``boundaries_HASH16`` into ``out``."""
    check_format(fmt)
    name = f"boundaries_{study.study_hash[:16]}"
    return save_figure(boundaries_figure(study), Path(out) / name, fmt, metadata=_metadata(study, name, fmt))
