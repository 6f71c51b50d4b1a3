"""``quadjax.studies.compare`` and its statistics (``paired_difference``), checked against
independent references: SciPy's bootstrap and permutation test, an explicit enumeration of
every sign pattern, and the coverage of the interval on synthetic samples of known mean."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy import stats

from quadjax.core._errors import ConfigError
from quadjax.studies._compare import bootstrap_interval, paired_difference, sign_flip_pvalue

# ------------------------------------------------------------------ statistics


def _enumerated_p(d) -> float:
    """Two-sided sign-flip p-value by listing every sign pattern with itertools."""
    d = list(map(float, d))
    t = abs(sum(d) / len(d))
    hits = 0
    total = 0
    for signs in itertools.product((1.0, -1.0), repeat=len(d)):
        s = abs(sum(x * y for x, y in zip(signs, d, strict=True)) / len(d))
        hits += s >= t - 1e-12
        total += 1
    return hits / total


@pytest.mark.parametrize("shift", [0.0, 0.3, 1.0])
def test_exact_sign_flip_p_matches_enumeration_and_scipy(shift):
    rng = np.random.default_rng(7)
    a = rng.normal(size=8)
    b = a + shift + rng.normal(scale=0.5, size=8)
    p, exact = sign_flip_pvalue(b - a)
    assert exact
    assert p == pytest.approx(_enumerated_p(b - a), abs=1e-12)
    ref = stats.permutation_test(
        (b, a),
        lambda x, y: np.mean(x - y),
        permutation_type="samples",
        alternative="two-sided",
        n_resamples=np.inf,
    )
    assert p == pytest.approx(ref.pvalue, abs=1e-12)


def test_monte_carlo_sign_flip_p_is_close_to_exact_and_wilcoxon_agrees_in_a_clear_case():
    rng = np.random.default_rng(3)
    # 17 pairs (> EXACT_MAX): Monte Carlo here; SciPy enumerates all 2**17 sign patterns
    d17 = rng.normal(0.4, 1.0, size=17)
    p_mc, was_exact = sign_flip_pvalue(d17, resamples=20000, seed=1)
    assert not was_exact
    ref = stats.permutation_test(
        (d17,), np.mean, permutation_type="samples", alternative="two-sided", n_resamples=2**17, random_state=2
    )
    assert abs(p_mc - ref.pvalue) < 4 * np.sqrt(ref.pvalue * (1 - ref.pvalue) / 20000) + 2e-3
    # a clear shift: both the sign-flip test and Wilcoxon's signed-rank test reject
    clear = rng.normal(1.5, 0.5, size=12)
    assert sign_flip_pvalue(clear)[0] < 0.01
    assert stats.wilcoxon(clear).pvalue < 0.01


def test_bootstrap_interval_matches_scipy_percentile_bootstrap():
    rng = np.random.default_rng(11)
    d = rng.gamma(2.0, 1.0, size=12) - 1.5
    lo, hi = bootstrap_interval(d, confidence=0.9, resamples=40000, seed=5)
    ref = stats.bootstrap(
        (d,), np.mean, confidence_level=0.9, n_resamples=40000, method="percentile", random_state=9
    ).confidence_interval
    # Monte Carlo error of a 5 % quantile of 40000 bootstrap means is ~0.01 standard
    # errors of the mean each; allow 0.1
    se = d.std(ddof=1) / np.sqrt(d.size)
    assert abs(lo - ref.low) < 0.1 * se
    assert abs(hi - ref.high) < 0.1 * se
    assert lo < d.mean() < hi


def test_bootstrap_interval_covers_the_true_mean_about_95_percent():
    rng = np.random.default_rng(2024)
    trials, n, mu = 400, 40, 0.7
    hits = 0
    for k in range(trials):
        d = rng.normal(mu, 2.0, size=n)
        lo, hi = bootstrap_interval(d, confidence=0.95, resamples=2000, seed=k)
        hits += lo <= mu <= hi
    # percentile bootstrap of a mean at n = 40: nominal 95 % (slightly less); binomial
    # standard error over 400 trials ~ 1.1 %
    assert 0.91 <= hits / trials <= 0.985


def test_identical_samples_read_no_difference():
    a = np.linspace(1.0, 2.0, 8)
    r = paired_difference(a, a.copy(), resamples=500)
    assert r.verdict == "no difference"
    assert r.mean == 0 and r.low == 0 and r.high == 0 and r.p == 1.0


def test_verdict_follows_the_direction():
    rng = np.random.default_rng(0)
    a = rng.normal(1.0, 0.1, size=10)
    b = a + 0.5 + rng.normal(0, 0.05, size=10)  # B is larger
    assert paired_difference(a, b, better="lower", resamples=1000).verdict == "A better"
    assert paired_difference(a, b, better="min", resamples=1000).verdict == "A better"
    assert paired_difference(a, b, better="higher", resamples=1000).verdict == "B better"
    r = paired_difference(a, b, resamples=1000)
    assert r.mean == pytest.approx(np.mean(b - a)) and r.low > 0 and r.n == 10


def test_a_constant_nonzero_difference_is_a_difference():
    a = np.arange(8.0)
    r = paired_difference(a, a + 0.25, resamples=500)
    assert (r.low, r.high) == (0.25, 0.25)
    assert r.p == pytest.approx(2 / 2**8)
    assert r.verdict == "A better"


def test_too_few_pairs_for_the_test_never_give_a_verdict():
    # n = 4: the smallest two-sided sign-flip p is 2/16 = 0.125 > 0.05
    a = np.zeros(4)
    r = paired_difference(a, a + np.array([1.0, 1.1, 0.9, 1.05]), resamples=500)
    assert r.low > 0 and r.p == pytest.approx(0.125) and r.verdict == "no difference"


@pytest.mark.parametrize(
    "a, b, match",
    [
        ([1.0], [2.0], "seeds"),
        ([1.0, 2.0], [1.0, 2.0, 3.0], "same length"),
        ([1.0, np.inf, 2.0], [1.0, 2.0, 3.0], "diverged"),
        ([1.0, 2.0, 3.0], [1.0, np.nan, 3.0], "non-finite"),
    ],
)
def test_bad_samples_are_refused(a, b, match):
    with pytest.raises(ConfigError, match=match):
        paired_difference(a, b, resamples=500)


def test_bad_options_are_refused():
    with pytest.raises(ConfigError, match="better"):
        paired_difference([1.0, 2.0], [1.0, 2.0], better="smaller")
    with pytest.raises(ConfigError, match="confidence"):
        paired_difference([1.0, 2.0], [1.0, 2.0], confidence=95)
