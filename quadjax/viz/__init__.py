"""Figures: the only place matplotlib is imported.  Every function returns its figures
(``Figures``: the files written and the ``Figure`` objects) and never changes the backend."""

from ._plot import *  # noqa: F401,F403  (the plotting helpers: ECDFs, quantiles, heatmaps, labels)
from ._plot import __all__ as _helpers
from ._plots import plot_paper, plot_run
from ._plots_compare import compare_forest, compare_strips, plot_compare
from ._plots_study import best_table, plot_robustness, plot_sweep, plot_tune

__all__ = [
    "plot_run",
    "plot_paper",
    "plot_sweep",
    "plot_tune",
    "plot_robustness",
    "best_table",
    "plot_compare",
    "compare_strips",
    "compare_forest",
    *_helpers,
]
