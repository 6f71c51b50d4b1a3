"""Figures of a ``quadjax.compare`` study, drawn from its measured per-seed metric values
and its comparison rows only (``CompareResult.runs`` and ``CompareResult.comparisons``):

* ``compare_strips``: per scenario (and vehicle), for each headline metric, every arm's
  per-seed values as points over a box of the runs that did not diverge; a diverged run is
  never drawn as a number: it is a red × above the plot area with the count ("k
  diverged").  The ``stable`` panel shows the per-seed indicator (1: did not diverge).
* ``compare_forest``: per scenario (and vehicle), for each headline metric, every pair's
  mean difference B − A with its bootstrap interval as an error bar and the verdict; a
  row that was not compared (runs diverged) is text only.

Each figure carries the study's full config hash in its footer, and ``plot_compare``
writes it into the file's metadata and the first 16 hex digits into the file name.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ._figures import Figures, check_format, hash_metadata, mechanism_styles, pyplot, save_figure
from ._plot import index_label

__all__ = ["plot_compare", "compare_strips", "compare_forest", "headline_metrics", "HEADLINE_METRICS", "hash_tag"]

#: The metrics the compare figures show first (those the study has), then ``stable``.
HEADLINE_METRICS = ("pos_rms_total", "pos_err_mean", "effort")
#: Colours of the verdicts in the forest plot.
_VERDICT_COLOURS = {"A better": "tab:blue", "B better": "tab:orange", "no difference": "0.35"}
_DIVERGED_COLOUR = "tab:red"


def headline_metrics(result, metrics: Sequence[str] | None = None) -> list[str]:
    """``metrics`` (each a compared metric of ``result``, or ``stable``) or the
    ``HEADLINE_METRICS`` the study compared (else its first metric), then ``stable``."""
    if metrics is not None:
        out = list(metrics)
        bad = [m for m in out if m != "stable" and m not in result.metrics]
        if bad:
            from ..core._errors import ConfigError

            raise ConfigError("metrics", bad[0], "must be metrics of the study: " + ", ".join(result.metrics))
        return out
    out = [m for m in HEADLINE_METRICS if m in result.metrics] or list(result.metrics[:1])
    return [*out, "stable"]


def hash_tag(result) -> str:
    """The first 16 hex digits of the study's config hash (the figures' file names)."""
    return result.config_hash[:16]


def _key(result, scenario: str, arm: str, vehicle: str | None) -> tuple:
    if result.vehicles and vehicle is None:
        raise KeyError(f"this study compares vehicles {list(result.vehicles)}: give vehicle=")
    return (scenario, arm) if vehicle is None else (vehicle, scenario, arm)


def arm_values(result, scenario: str, arm: str, metric: str, vehicle: str | None = None):
    """``(values, ok)`` of one arm's seeds (``seeds`` order): the metric per seed (the
    indicator "did not diverge" for ``stable``) and which runs did not diverge."""
    run = result.runs[_key(result, scenario, arm, vehicle)]
    ok = np.asarray(run.column("status")) == "ok"
    if metric == "stable":
        return ok.astype(np.float64), ok
    return np.asarray(run.column(metric), dtype=np.float64), ok


def _where(scenario: str, vehicle: str | None) -> str:
    return scenario if vehicle is None else f"{vehicle}, {scenario}"


def _footer(fig, result) -> None:
    fig.text(0.5, -0.01, f"config hash {result.config_hash}", ha="center", va="top", fontsize=7, family="monospace")


def compare_strips(result, scenario: str, vehicle: str | None = None, metrics: Sequence[str] | None = None):
    """The strip figure of ``scenario`` (on ``vehicle``): one panel per headline metric,
    each arm's per-seed values (points, ``gid`` ``"values:ARM"``, over a box of the same
    values) of the runs that did not diverge; each diverged run a red × above the plot area
    (``gid`` ``"diverged:ARM"``, in axes coordinates: not a value) and the count.  Returns
    the (unsaved) ``Figure``."""
    plt = pyplot()
    shown = headline_metrics(result, metrics)
    arms = list(result.arms)
    styles = mechanism_styles(arms)
    fig, axes = plt.subplots(1, len(shown), figsize=(3.2 + 2.6 * len(shown), 4.2), layout="constrained", squeeze=False)
    n = len(result.seeds)
    for ax, metric in zip(axes[0], shown):
        # the same jitter for every arm: seed i sits at the same offset in each column
        jitter = (np.arange(n) - (n - 1) / 2) / max(n - 1, 1) * 0.3
        boxes, where = [], []
        for i, arm in enumerate(arms):
            vals, ok = arm_values(result, scenario, arm, metric, vehicle)
            keep = ok if metric != "stable" else np.ones_like(ok)
            v = vals[keep]
            colour = styles[arm][1]
            ax.scatter(i + jitter[keep], v, s=14, color=colour, alpha=0.8, zorder=3, gid=f"values:{arm}")
            if metric != "stable" and v.size:
                boxes.append(v)
                where.append(i)
            bad = int((~ok).sum())
            if bad and metric != "stable":
                ax.plot(
                    i + jitter[~ok],
                    np.full(bad, 1.03),
                    "x",
                    color=_DIVERGED_COLOUR,
                    transform=ax.get_xaxis_transform(),
                    clip_on=False,
                    gid=f"diverged:{arm}",
                    label="_diverged",
                )
                ax.text(
                    i,
                    1.07,
                    f"{bad} diverged",
                    ha="center",
                    va="bottom",
                    fontsize=7,
                    color=_DIVERGED_COLOUR,
                    transform=ax.get_xaxis_transform(),
                )
        if boxes:
            ax.boxplot(boxes, positions=where, widths=0.5, showfliers=False, zorder=2, manage_ticks=False)
        ax.set_xticks(range(len(arms)), [styles[a][0] for a in arms], rotation=25, fontsize=8)
        ax.set_xlim(-0.6, len(arms) - 0.4)
        if metric == "stable":
            ax.set_yticks([0, 1], ["diverged", "stable"])
            ax.set_ylim(-0.25, 1.25)
            ax.set_ylabel("stable (per seed)")
        else:
            ax.set_ylabel(index_label(metric))
        ax.set_title(metric, fontsize=9, pad=22)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(f"compare: {_where(scenario, vehicle)}, {n} seeds per arm (diverged runs: red ×, not values)")
    _footer(fig, result)
    return fig


def _rows(result, scenario: str, metric: str, vehicle: str | None) -> list:
    return [c for c in result.comparisons if (c.vehicle, c.scenario, c.metric) == (vehicle, scenario, metric)]


def compare_forest(result, scenario: str, vehicle: str | None = None, metrics: Sequence[str] | None = None):
    """The forest figure of ``scenario`` (on ``vehicle``): one panel per headline metric,
    one row per pair (top: the first pair), its mean difference B − A with its bootstrap
    interval as an error bar (``gid`` ``"pair:A:B"``) and the verdict as text; a row not
    compared (runs diverged) has only the text.  Returns the (unsaved) ``Figure``."""
    plt = pyplot()
    shown = headline_metrics(result, metrics)
    pairs = [(c.a, c.b) for c in _rows(result, scenario, shown[0], vehicle)]
    height = 1.6 + 0.5 * len(pairs)
    cols = min(2, len(shown))
    rows_n = -(-len(shown) // cols)
    fig, axes = plt.subplots(rows_n, cols, figsize=(6.4 * cols, height * rows_n), layout="constrained", squeeze=False)
    for ax in axes.ravel()[len(shown) :]:
        ax.set_visible(False)
    pct = f"{100 * result.confidence:g} %"
    for ax, metric in zip(axes.ravel(), shown):
        rows = _rows(result, scenario, metric, vehicle)
        for k, c in enumerate(rows):
            y = len(rows) - 1 - k
            r = c.result
            if r is None:
                ax.text(
                    0.5,
                    y,
                    c.verdict.replace(" (", "\n(", 1),
                    ha="center",
                    va="center",
                    fontsize=7,
                    color=_DIVERGED_COLOUR,
                    transform=ax.get_yaxis_transform(),
                )
                continue
            colour = _VERDICT_COLOURS.get(r.verdict, "0.35")
            ax.errorbar(
                [r.mean],
                [y],
                xerr=[[r.mean - r.low], [r.high - r.mean]],
                fmt="o",
                color=colour,
                capsize=3,
                ms=4,
                gid=f"pair:{c.a}:{c.b}",
            )
            ax.text(
                1.02, y, c.verdict, ha="left", va="center", fontsize=7, color=colour, transform=ax.get_yaxis_transform()
            )
        ax.axvline(0.0, color="k", lw=0.8, zorder=1, label="_zero")
        ax.set_yticks(range(len(rows)), [f"{c.b} − {c.a}" for c in reversed(rows)], fontsize=8)
        ax.set_ylim(-0.6, len(rows) - 0.4)
        unit = "stable (per seed)" if metric == "stable" else index_label(metric)
        ax.set_xlabel(f"mean B − A, {pct} bootstrap interval: {unit}", fontsize=8)
        ax.set_title(metric, fontsize=9)
        ax.grid(alpha=0.3, axis="x")
    fig.suptitle(f"compare: {_where(scenario, vehicle)}, paired differences over {len(result.seeds)} seeds")
    _footer(fig, result)
    return fig


def _metadata(result, title: str, fmt: str) -> dict[str, str]:
    """The file's metadata: the full config hash (PNG text chunks, PDF Subject/Keywords,
    SVG Description)."""
    return hash_metadata(title, "quadjax compare", "config_hash", result.config_hash, fmt)


def plot_compare(result, out: Path, metrics: Sequence[str] | None = None, fmt: str = "png") -> Figures:
    """Write, per scenario (and vehicle), the strip figure and the forest figure of
    ``result`` (``compare_strips``, ``compare_forest``) into ``out`` as
    ``strip_SCENARIO[_VEHICLE]_HASH16`` and ``forest_...`` (``HASH16``: ``hash_tag``), the
    full config hash in each figure's footer and file metadata."""
    check_format(fmt)
    out = Path(out)
    tag = hash_tag(result)
    figs = Figures()
    for vehicle in result.vehicles or (None,):
        for sc in result.scenarios:
            stem = sc if vehicle is None else f"{sc}_{vehicle}"
            for kind, draw in (("strip", compare_strips), ("forest", compare_forest)):
                fig = draw(result, sc, vehicle, metrics)
                name = f"{kind}_{stem}_{tag}"
                figs += save_figure(fig, out / name, fmt, metadata=_metadata(result, name, fmt))
    return figs
