"""The paper's eight claims through compare (``quadjax.studies.paper_claims``): on a
hand-built study whose per-seed values are chosen so that each claim's outcome is known by
construction, holds / fails / undecided come out as defined, and a claim is never "holds"
when a pair was not compared."""

from __future__ import annotations

import dataclasses
import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from quadjax.studies import paper_claims
from quadjax.studies._claims_compare import NO_CONVERGENCE, claim_metric, every_paper_claim, paper_claims_markdown
from quadjax.studies._compare import CompareResult, Comparison, load_compare_spec, paired_difference
from quadjax.studies._paper import CLAIMS, PAPER_MECHANISMS

ARMS = {m: {"mechanism": m} for m in PAPER_MECHANISMS}
N = 8
RESAMPLES = 500


def _values(order_largest_first, *, swap=None, tie=None):
    """Per-arm per-seed values: the arms of ``order_largest_first`` at levels 4, 3, 2, 1
    (plus the same per-seed noise for every arm, well below the gaps), ``swap``: a pair of
    arms whose levels are exchanged; ``tie``: a pair given the same values."""
    rng = np.random.default_rng(5)
    noise = rng.normal(0.0, 0.01, size=N)
    level = {m: float(4 - k) for k, m in enumerate(order_largest_first)}
    if swap:
        x, y = swap
        level[x], level[y] = level[y], level[x]
    out = {m: level[m] + noise + rng.normal(0.0, 0.001, size=N) for m in order_largest_first}
    if tie:
        out[tie[1]] = out[tie[0]].copy()
    return out


def _build(values_per_metric, not_compared=()):
    """A CompareResult of one scenario ``s``: every pair of ``ARMS`` on each metric, compared
    with ``paired_difference`` as ``compare`` does (``not_compared``: ``(metric, x, y)`` rows
    given no result, as after diverged runs)."""
    rows = []
    skip = {(m, frozenset((x, y))) for m, x, y in not_compared}
    for a, b in itertools.combinations(ARMS, 2):
        for metric, vals in values_per_metric.items():
            res = None
            failed = (0, 0)
            if (metric, frozenset((a, b))) in skip:
                failed = (1, 0)
            else:
                res = paired_difference(vals[a], vals[b], resamples=RESAMPLES, better="min")
            rows.append(Comparison("s", a, b, metric, res, *failed, N))
    return CompareResult(dict(ARMS), ("s",), tuple(range(N)), tuple(values_per_metric), {}, rows, "ab" * 32, 0.95)


ORDER = {c[0]: c[4] for c in CLAIMS}
METRIC = {c[0]: claim_metric(c[2], c[3]) for c in CLAIMS}


@pytest.fixture(scope="module")
def study():
    vals = {
        METRIC["pitch_error"]: _values(ORDER["pitch_error"]),  # as claimed: holds
        METRIC["pitch_effort"]: _values(ORDER["pitch_effort"], swap=("mit_sm", "mit_twisting")),  # fails
        METRIC["roll_error"]: _values(ORDER["roll_error"], tie=("mit", "mit_sm")),  # no difference: undecided
        METRIC["roll_effort"]: _values(ORDER["roll_effort"]),  # as claimed but one pair not compared
        METRIC["yaw_error"]: _values(ORDER["yaw_error"]),  # as claimed, its order is not the arms' order
        # yaw_effort's metric is left out of the study: undecided
    }
    nc = [(METRIC["roll_effort"], "mit_twisting", "mit_hosm")]
    return _build(vals, not_compared=nc)


def test_holds_fails_and_undecided_as_defined(study):
    claims = {c["id"]: c for c in paper_claims(study)}
    assert list(claims) == [c[0] for c in CLAIMS] + ["hosm_fastest_x", "hosm_fastest_y"]
    assert claims["pitch_error"]["status"] == "holds" and claims["pitch_error"]["holds"] is True
    assert claims["yaw_error"]["status"] == "holds"
    fails = claims["pitch_effort"]
    assert fails["status"] == "fails" and fails["holds"] is False
    assert [p["outcome"] for p in fails["pairs"]] == ["as claimed", "opposite", "as claimed"]
    tie = claims["roll_error"]
    assert tie["status"] == "undecided" and tie["holds"] is None
    assert [p["outcome"] for p in tie["pairs"]] == ["no difference", "as claimed", "as claimed"]
    assert "MIT > MIT-SM: no difference" in tie["why"]
    gone = claims["roll_effort"]
    assert gone["status"] == "undecided"
    assert [p["outcome"] for p in gone["pairs"]] == ["as claimed", "as claimed", "not compared"]
    assert "not compared (1 of 8 diverged in mit_twisting, 0 in mit_hosm)" in gone["why"]
    absent = claims["yaw_effort"]
    assert absent["status"] == "undecided" and "metric l2_u_yaw not compared" in absent["why"]
    for axis in "xy":
        c = claims[f"hosm_fastest_{axis}"]
        assert c["status"] == "undecided" and c["why"] == NO_CONVERGENCE


def test_the_pairs_read_the_compare_rows(study):
    for c in paper_claims(study):
        for p in c["pairs"]:
            if "verdict" not in p:
                continue
            row = study.get("s", p["a"], p["b"], c["metric"])
            assert p["verdict"] == row.verdict and {p["a"], p["b"]} == {p["larger"], p["smaller"]}
            if row.result is not None:
                assert (p["mean_b_minus_a"], p["low"], p["high"]) == (row.result.mean, row.result.low, row.result.high)
                # as claimed: the claimed-larger arm's values are larger by the row's interval
                sign = 1.0 if row.b == p["larger"] else -1.0
                if p["outcome"] == "as claimed":
                    assert sign * row.result.low > 0 or sign * row.result.high < 0
                    assert sign * row.result.mean > 0


def test_a_claim_never_holds_with_a_pair_not_compared():
    # every claim's values as claimed; then each single pair of each claim's order in turn not compared
    vals = {METRIC[cid]: _values(ORDER[cid]) for cid in ORDER}
    base = {c["id"]: c["status"] for c in paper_claims(_build(vals))}
    assert all(base[cid] == "holds" for cid in ORDER)
    for cid, order in ORDER.items():
        for x, y in zip(order, order[1:]):
            claims = {c["id"]: c for c in paper_claims(_build(vals, not_compared=[(METRIC[cid], x, y)]))}
            assert claims[cid]["status"] == "undecided", (cid, x, y)
            assert "not compared" in claims[cid]["why"]


def test_an_unknown_or_missing_scenario_is_refused(study):
    with pytest.raises(KeyError, match="scenario"):
        paper_claims(study, scenario="windy")
    two = dataclasses.replace(study, scenarios=("s", "t"))
    with pytest.raises(KeyError, match="give scenario="):
        paper_claims(two)


def test_the_markdown_lists_every_claim_with_its_status(study):
    md = paper_claims_markdown(study)
    assert study.config_hash in md and "2 hold, 1 fail, 5 undecided (of 8)" in md
    assert md.count("\n| ") == 1 + 8  # the header and a row per claim
    assert len(every_paper_claim(study)) == 8


EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "compare_paper_claims.toml"


def test_the_example_spec_has_the_four_mechanisms_and_every_claim_metric():
    cfg, kw = load_compare_spec(EXAMPLE)
    assert kw["arms"] == {m: {"mechanism": m} for m in PAPER_MECHANISMS}
    assert set(METRIC.values()) <= set(kw["metrics"])
    assert kw["seeds"] >= 16 and kw["scenarios"] and "nominal" not in kw["scenarios"]
    assert type(cfg.model).__name__ == "Reduced"


def test_the_command_writes_the_claims_when_the_arms_are_the_four_mechanisms(tmp_path, monkeypatch, study):
    from quadjax.cli import main
    from quadjax.studies import _compare

    spec = tmp_path / "spec.toml"
    spec.write_text(EXAMPLE.read_text())
    # the study above instead of a simulation: the command's writing is what is checked here
    monkeypatch.setattr(_compare, "compare", lambda cfg, progress=True, **kw: study)
    out = tmp_path / "out"
    assert main(["compare", str(spec), "--out", str(out), "--quiet", "--no-plots"]) == 0
    md = (out / "claims.md").read_text()
    assert md == paper_claims_markdown(study)
    rec = json.loads((out / "study.json").read_text())["paper_claims"]
    assert [(c["id"], c["status"]) for c in rec] == [(c["id"], c["status"]) for c in paper_claims(study)]


def test_an_arm_named_after_a_mechanism_that_runs_another_is_not_that_mechanism(study):
    arms = dict(study.arms, mit_sm={"mechanism": "mit"})
    claims = {c["id"]: c for c in paper_claims(dataclasses.replace(study, arms=arms))}
    pitch = claims["pitch_error"]
    assert pitch["status"] == "undecided" and "arm mit_sm sets mechanism mit" in pitch["why"]
    assert [p["outcome"] for p in pitch["pairs"]] == ["not compared", "not compared", "as claimed"]


class _Runs:
    """The two columns the convergence claims read from a stored run table."""

    def __init__(self, converged):
        self._cols = {"status": np.array(["ok"] * N), "converged_x": np.asarray(converged, dtype=float)}

    def column(self, name):
        return self._cols[name]


def _fastest_study(order, censored=()):
    """A study on ``t_conv_x`` only: per-seed times at the levels of ``order`` (the largest
    first), every seed converged but seed 0 of each arm in ``censored``."""
    vals = {"t_conv_x": _values(order)}
    res = _build(vals)
    runs = {("s", m): _Runs([0.0 if (m in censored and i == 0) else 1.0 for i in range(N)]) for m in ARMS}
    return dataclasses.replace(res, runs=runs)


def test_the_convergence_claim_reads_t_conv_and_refuses_a_censored_faster_arm():
    hosm_last = ("mit", "mit_sm", "mit_twisting", "mit_hosm")  # MIT-HOSM has the smallest times
    c = {x["id"]: x for x in paper_claims(_fastest_study(hosm_last))}["hosm_fastest_x"]
    assert c["status"] == "holds" and c["metric"] == "t_conv_x"
    assert [p["outcome"] for p in c["pairs"]] == ["as claimed"] * 3
    # a rival that did not converge on a seed is slower still: the verdict stands
    c = {x["id"]: x for x in paper_claims(_fastest_study(hosm_last, censored=("mit",)))}["hosm_fastest_x"]
    assert c["status"] == "holds"
    # MIT-HOSM censored on a seed: its time there is a lower bound, "faster" cannot be read
    c = {x["id"]: x for x in paper_claims(_fastest_study(hosm_last, censored=("mit_hosm",)))}["hosm_fastest_x"]
    assert c["status"] == "undecided" and [p["outcome"] for p in c["pairs"]] == ["not compared"] * 3
    assert "MIT-HOSM: 1 of 8 seeds did not converge in x within the horizon (censored)" in c["why"]
    # MIT-HOSM the slowest and censored: "slower" stands (the censoring can only shrink it)
    hosm_first = ("mit_hosm", "mit", "mit_sm", "mit_twisting")
    c = {x["id"]: x for x in paper_claims(_fastest_study(hosm_first, censored=("mit_hosm",)))}["hosm_fastest_x"]
    assert c["status"] == "fails" and [p["outcome"] for p in c["pairs"]] == ["opposite"] * 3
    # ... but a rival censored where it is faster than MIT-HOSM is not read as faster
    c = {x["id"]: x for x in paper_claims(_fastest_study(hosm_first, censored=("mit_sm",)))}["hosm_fastest_x"]
    assert [p["outcome"] for p in c["pairs"]] == ["opposite", "not compared", "opposite"]
    assert c["status"] == "fails"
    # the y claim: no t_conv_y in this study
    c = {x["id"]: x for x in paper_claims(_fastest_study(hosm_last))}["hosm_fastest_y"]
    assert c["status"] == "undecided" and c["why"] == NO_CONVERGENCE
