"""``compare``: arms (named controller overrides of one base config) × scenarios × seeds
in one batched study, and the statistics of paired samples (``paired_difference``).

Every arm runs the same seeds: seed ``i`` is stream index ``i`` of every random
disturbance and noise (``_robust.seeded_streams``, ``_robust.sample_perturbations``) and,
with ``perturbs``, the ``i``-th seeded draw of the perturbed plant, the same for every
arm.  So the two arms of a pair see the same gusts, the same sensor noise and the same
plant, and their metrics are *paired* by seed.

The statistics (``paired_difference``, pure NumPy; see ``docs/compare.md``):

* the difference is ``d_i = b_i - a_i`` (arm B minus arm A, per seed);
* its mean, with a percentile bootstrap confidence interval (resampling the ``n``
  paired differences with replacement, ``resamples`` times, seeded);
* a two-sided paired sign-flip permutation test of "the differences are symmetric about
  zero" (statistic: the mean difference); exact (all ``2**n`` sign patterns) for
  ``n <= EXACT_MAX``, else Monte Carlo with ``resamples`` random sign patterns and
  ``p = (1 + #{|T*| >= |T|}) / (1 + resamples)``;
* the verdict: ``"A better"`` or ``"B better"`` only when the interval excludes zero
  *and* ``p <= 1 - confidence``; else ``"no difference"``.  Which arm is better follows
  the metric's direction (``better="lower"``: smaller is better).

Diverged runs are never averaged: ``paired_difference`` refuses non-finite values, and
``compare`` compares the metrics of a pair only when no run of either arm diverged in
that scenario; otherwise the metric rows read "not compared" with the count of diverged
runs per arm, and the pair's ``stable`` row (the per-seed indicator "did not diverge",
higher is better) carries the verdict.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from ..core._errors import ConfigError

__all__ = [
    "EXACT_MAX",
    "VERDICTS",
    "PairedDifference",
    "paired_difference",
    "sign_flip_pvalue",
    "bootstrap_interval",
    "Scenario",
    "SCENARIOS",
    "Comparison",
    "CompareResult",
    "compare",
]

#: Up to this many pairs the sign-flip test enumerates every sign pattern.
EXACT_MAX = 16
VERDICTS = ("A better", "B better", "no difference")
_BETTER = {"lower": "lower", "min": "lower", "higher": "higher", "max": "higher"}


class PairedDifference(NamedTuple):
    """The comparison of two paired samples ``a`` and ``b`` (same seeds).

    ``mean``: the mean of ``d = b - a`` (B minus A); ``low``, ``high``: its percentile
    bootstrap interval at ``confidence``; ``p``: the two-sided sign-flip permutation
    p-value (``exact`` says whether all sign patterns were enumerated); ``n``: the number of
    pairs; ``better``: the metric's direction; ``verdict``: one of ``VERDICTS``."""

    mean: float
    low: float
    high: float
    p: float
    n: int
    confidence: float
    better: str
    exact: bool
    verdict: str


def _check_samples(a, b) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.ndim != 1 or b.ndim != 1 or a.shape != b.shape:
        raise ConfigError(
            "paired samples", f"shapes {a.shape} and {b.shape}", "must be two 1-D arrays of the same length (one per seed)"
        )
    if a.size < 2:
        raise ConfigError("seeds", int(a.size), "an interval needs at least two paired samples (seeds)")
    for name, x in (("a", a), ("b", b)):
        bad = int((~np.isfinite(x)).sum())
        if bad:
            raise ConfigError(
                f"paired samples {name}",
                f"{bad} non-finite of {x.size}",
                "must all be finite: a diverged run (inf/NaN metric) is never averaged; "
                "compare the stable fraction instead (see quadjax.studies.compare)",
            )
    return a, b


def _tie_tol(t: float) -> float:
    """Tolerance for ``|T*| >= |T|`` under floating-point round-off (as SciPy's)."""
    eps = 1e-14
    return max(eps, abs(t) * eps)


def sign_flip_pvalue(d, *, resamples: int = 10000, seed: int = 0) -> tuple[float, bool]:
    """Two-sided p-value of the paired sign-flip permutation test on the differences
    ``d`` (statistic: their mean) and whether it is exact (``len(d) <= EXACT_MAX``: every
    one of the ``2**n`` sign patterns, the observed one included) or Monte Carlo
    (``resamples`` random patterns, ``p = (1 + hits) / (1 + resamples)``)."""
    d = np.asarray(d, dtype=np.float64)
    n = d.size
    t = abs(d.mean())
    tol = _tie_tol(t)
    if n <= EXACT_MAX:
        signs = 1.0 - 2.0 * ((np.arange(2**n)[:, None] >> np.arange(n)[None, :]) & 1)
        stats = np.abs(signs @ d) / n
        return float(np.mean(stats >= t - tol)), True
    rng = np.random.default_rng(seed)
    hits = 0
    for lo in range(0, resamples, 4096):
        k = min(4096, resamples - lo)
        signs = rng.choice(np.array([-1.0, 1.0]), size=(k, n))
        hits += int(np.sum(np.abs(signs @ d) / n >= t - tol))
    return (1 + hits) / (1 + resamples), False


def bootstrap_interval(d, *, confidence: float = 0.95, resamples: int = 10000, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``d``: the ``(1 - confidence)/2`` and
    ``(1 + confidence)/2`` quantiles of the means of ``resamples`` resamples of ``d``
    with replacement (seeded by ``seed``).  Differences all equal give ``(d0, d0)``."""
    d = np.asarray(d, dtype=np.float64)
    if np.all(d == d[0]):
        return float(d[0]), float(d[0])
    rng = np.random.default_rng(seed)
    means = np.empty(resamples)
    for lo in range(0, resamples, 4096):
        k = min(4096, resamples - lo)
        means[lo : lo + k] = d[rng.integers(0, d.size, size=(k, d.size))].mean(axis=1)
    alpha = 1.0 - confidence
    low, high = np.quantile(means, [alpha / 2, 1 - alpha / 2])
    return float(low), float(high)


def paired_difference(
    a, b, *, confidence: float = 0.95, resamples: int = 10000, seed: int = 0, better: str = "lower"
) -> PairedDifference:
    """Compare paired samples ``a`` (arm A) and ``b`` (arm B), one value per seed.

    The difference is ``b - a``.  The interval is the percentile bootstrap interval of its
    mean (``bootstrap_interval``), the p-value the two-sided sign-flip permutation test
    (``sign_flip_pvalue``).  ``better``: ``"lower"`` (or ``"min"``: smaller is better, the
    default, as every L2 index) or ``"higher"`` (``"max"``).  The verdict names the better
    arm only when the interval excludes zero and ``p <= 1 - confidence``; identical
    samples (every difference zero) read ``"no difference"``.

    Raises ``ConfigError`` for fewer than two pairs, arrays of different lengths, or any
    non-finite value (a diverged run is never averaged)."""
    if better not in _BETTER:
        raise ConfigError("better", better, "must be 'lower' (or 'min') or 'higher' (or 'max')")
    if not (isinstance(confidence, float | int) and 0 < confidence < 1):
        raise ConfigError("confidence", confidence, "must be a number strictly between 0 and 1")
    if not isinstance(resamples, int) or isinstance(resamples, bool) or resamples < 100:
        raise ConfigError("resamples", resamples, "must be an integer >= 100")
    a, b = _check_samples(a, b)
    d = b - a
    low, high = bootstrap_interval(d, confidence=confidence, resamples=resamples, seed=seed)
    p, exact = sign_flip_pvalue(d, resamples=resamples, seed=seed)
    verdict = "no difference"
    if (low > 0 or high < 0) and p <= 1 - confidence:
        b_lower = high < 0
        verdict = "B better" if b_lower == (_BETTER[better] == "lower") else "A better"
    return PairedDifference(float(d.mean()), low, high, p, int(d.size), float(confidence), _BETTER[better], exact, verdict)
