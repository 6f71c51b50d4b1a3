"""``quadjax.studies.compare`` and its statistics (``paired_difference``), checked against
independent references: SciPy's bootstrap and permutation test, an explicit enumeration of
every sign pattern, and the coverage of the interval on synthetic samples of known mean."""

from __future__ import annotations

import dataclasses
import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

import quadjax as qj
from quadjax.core._errors import ConfigError
from quadjax.studies import _sweep
from quadjax.studies._compare import SCENARIOS, bootstrap_interval, compare, paired_difference, sign_flip_pvalue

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


# ----------------------------------------------------------------------- the study


SHORT = qj.Config().set("sim.duration", 2.0)
#: fixed gains (no adaptation) started at a tenth of the ideal ones: a known handicap
DETUNED = {"adapt.gamma_p": 0.0, "adapt.gamma_d": 0.0, "adapt.kp0_scale": 0.1, "adapt.kd0_scale": 0.1}


def test_two_identical_arms_read_no_difference_for_every_metric():
    r = compare(SHORT, {"x": {}, "y": {}}, 8, scenarios=["noise"], resamples=500, progress=False)
    pos_x = r.runs[("noise", "x")].column("pos_rms_total")
    pos_y = r.runs[("noise", "y")].column("pos_rms_total")
    assert len(np.unique(pos_x)) == 8  # the seeds do vary the runs (each its own noise) ...
    np.testing.assert_array_equal(pos_x, pos_y)  # ... and both arms see the same noise per seed
    rows = [c for c in r.comparisons if (c.a, c.b) == ("x", "y")]
    assert {c.metric for c in rows} == {"stable", *r.metrics}
    assert all(c.verdict == "no difference" and c.result is not None for c in rows)
    assert all(c.result.mean == 0 and c.result.p == 1 for c in rows)
    md = r.table_markdown()
    assert r.config_hash in md and "| x | y | pos_rms_total |" in md


def test_a_controller_with_a_known_handicap_is_found_worse():
    r = compare(
        SHORT,
        {"adaptive": {}, "detuned": DETUNED},
        8,
        scenarios=["turbulence"],
        metrics=["pos_rms_total", "l2_ec_pitch", "l2_ec_roll"],
        resamples=1000,
        progress=False,
    )
    for m in r.metrics:
        c = r.get("turbulence", "adaptive", "detuned", m)
        assert c.result is not None and c.result.mean > 0 and c.result.low > 0, m  # detuned minus adaptive
        assert c.verdict == "adaptive better", m
    assert r.get("turbulence", "adaptive", "detuned", "stable").verdict == "no difference"


def test_diverged_runs_are_counted_not_averaged():
    # an arm whose tilt limit every run exceeds: it differs outside the controller, so asked for
    arms = {"base": {}, "fragile": {"sim.tilt_limit": 1e-4}}
    r = compare(
        SHORT,
        arms,
        8,
        scenarios=["noise"],
        metrics=["pos_rms_total"],
        resamples=500,
        allow_other_differences=True,
        progress=False,
    )
    assert np.all(r.runs[("noise", "fragile")].column("status") == "diverged")
    c = r.get("noise", "base", "fragile", "pos_rms_total")
    assert c.result is None and c.failed_a == 0 and c.failed_b == 8
    assert c.verdict.startswith("not compared (0 of 8 diverged in base, 8 in fragile")
    s = r.get("noise", "base", "fragile", "stable")
    assert s.result.mean == -1.0 and s.verdict == "base better"
    assert "not compared" in r.table_markdown()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(seeds=1), r"^seeds = 1: .*two seeds"),
        (dict(seeds=[3, 3]), r"^seeds = \[3, 3\]"),
        (dict(scenarios=["windy"]), r"^scenarios = 'windy': must name scenarios from 'nominal', 'turbulence'"),
        (
            dict(arms={"a": {}, "heavy": {"plant.mass": 2.0}}),
            r"^arms\.heavy\.plant\.mass = 2\.0: an arm may change only",
        ),
        (dict(arms={"a": {}, "late": {"latency.delay": 0.05}}), r"^arms\.late\.latency\.delay = 0\.05"),
        (dict(arms={"a": {}}), r"^arms = \['a'\]: a comparison needs at least two arms"),
        (dict(scenarios=["nominal"]), r"^scenarios = 'nominal': has nothing random"),
        (dict(metrics=["speed"]), r"^metrics = 'speed': must be metric columns"),
        (dict(arms={"a": {}, "b": {"adapt.gamma_p": -1.0}}), r"adapt\.gamma_p"),
    ],
)
def test_bad_inputs_get_one_line_before_anything_compiles(kwargs, match, monkeypatch):
    def no_sweep(*a, **k):
        raise AssertionError("compiled before the inputs were checked")

    monkeypatch.setattr(_sweep, "sweep", no_sweep)
    args = dict(arms={"a": {}, "b": {}}, seeds=8, scenarios=["noise"]) | kwargs
    with pytest.raises(ConfigError, match=match) as e:
        compare(SHORT, args.pop("arms"), args.pop("seeds"), progress=False, **args)
    assert "\n" not in str(e.value)


def test_every_scenario_sets_keys_that_exist():
    for name, sc in SCENARIOS.items():
        cfg = qj.set_many(SHORT, sc.overrides(SHORT))
        assert isinstance(cfg, qj.Config) and sc.doc, name
    assert qj.set_many(SHORT, SCENARIOS["payload"].overrides(SHORT)).plant.mass == pytest.approx(1.3 * SHORT.plant.mass)


def test_a_seed_is_the_same_run_whatever_the_list_with_perturbed_plants():
    arms = {"mit": {"mechanism": "mit"}, "hosm": {"mechanism": "mit_hosm"}}
    kw = dict(scenarios=["nominal"], perturbs=["ix=±30%"], metrics=["pos_rms_total"], resamples=500, progress=False)
    six = compare(SHORT, arms, 6, **kw)
    two = compare(SHORT, arms, [1, 5], **kw)
    assert two.seeds == (1, 5)
    for arm in arms:
        full = six.runs[("nominal", arm)]
        part = two.runs[("nominal", arm)]
        np.testing.assert_array_equal(part.column("plant.ix"), full.column("plant.ix")[[1, 5]])
        np.testing.assert_array_equal(part.column("pos_rms_total"), full.column("pos_rms_total")[[1, 5]])
        assert len(np.unique(full.column("plant.ix"))) == 6  # a plant of its own per seed
    # the same plant for both arms on each seed
    np.testing.assert_array_equal(
        six.runs[("nominal", "mit")].column("plant.ix"), six.runs[("nominal", "hosm")].column("plant.ix")
    )
    assert six.config_hash != two.config_hash


# ------------------------------------------------------------------ command line

SPEC = """\
seeds = 8
scenarios = ["noise"]
metrics = ["pos_rms_total", "l2_ec_pitch"]
resamples = 1000
[set]
"sim.duration" = 2.0
[arms.adaptive]
[arms.detuned]
"adapt.gamma_p" = 0.0
"adapt.gamma_d" = 0.0
adapt.kp0_scale = 0.1
adapt.kd0_scale = 0.1
"""


def test_the_command_writes_the_table_csv_and_hash_and_reruns_identically(tmp_path):
    import csv
    import json

    from quadjax.cli import main

    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    out, again = tmp_path / "out", tmp_path / "again"
    assert main(["compare", str(spec), "--out", str(out), "--quiet"]) == 0
    rows = list(csv.DictReader((out / "compare.csv").open()))
    assert [(r["metric"], r["verdict"]) for r in rows] == [
        ("stable", "no difference"),
        ("pos_rms_total", "adaptive better"),
        ("l2_ec_pitch", "adaptive better"),
    ]
    digest = json.loads((out / "study.json").read_text())["config_hash"]
    assert len(digest) == 64 and digest in (out / "compare.md").read_text()
    assert main(["rerun", str(out), "--out", str(again)]) == 0
    assert (again / "compare.csv").read_bytes() == (out / "compare.csv").read_bytes()
    assert (again / "compare.md").read_bytes() == (out / "compare.md").read_bytes()


@pytest.mark.parametrize(
    "edit, line",
    [
        (("seeds = 8", "seeds = 1"), "seeds = 1: must be an integer >= 2"),
        (('["noise"]', '["windy"]'), "scenarios = 'windy': must name scenarios from"),
        (("[arms.detuned]", '[arms.detuned]\n"plant.mass" = 2.0'), "arms.detuned.plant.mass = 2.0: an arm may"),
        (("resamples = 1000", "resample = 1000"), "resample = 1000: unknown compare-spec key"),
        (("seeds = 8", 'seeds = 8\nvehicles = ["cf9"]'), "vehicles = 'cf9': must name vehicle presets, one of"),
    ],
)
def test_the_command_refuses_bad_specs_in_one_line(tmp_path, capsys, monkeypatch, edit, line):
    from quadjax.cli import main

    monkeypatch.setattr(_sweep, "sweep", lambda *a, **k: pytest.fail("compiled before the spec was checked"))
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.replace(*edit))
    assert main(["compare", str(spec), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("quadjax: error: ") and line in err[0], err
    assert not (tmp_path / "out").exists()


# -------------------------------------------------------------------- vehicles

EXAMPLE = __import__("pathlib").Path(__file__).resolve().parents[1] / "examples" / "compare_two_vehicles.toml"


def test_the_two_vehicle_example_runs_small_with_a_vehicle_column_and_intervals():
    import csv
    import io

    from quadjax.studies._compare import load_compare_spec

    cfg, kw = load_compare_spec(EXAMPLE, ["sim.duration=1.0", "sim.success_settle=0.5"])
    assert kw["vehicles"] == ["crazyflie2", "px4_sih_quadx"]
    assert set(kw["arms"]) >= {"mit", "mit_hosm", "geometric", "fixed_pd"}
    assert {"nominal", "turbulence", "latency"} <= set(kw["scenarios"])
    # a tiny version: two arms, both vehicles, two scenarios, four seeds, 1 s
    kw.update(arms={k: kw["arms"][k] for k in ("mit", "geometric")}, seeds=4, scenarios=["nominal", "latency"])
    kw.update(metrics=["pos_err_mean", "success", "effort"], resamples=500)
    r = compare(cfg, progress=False, **kw)
    assert r.vehicles == ("crazyflie2", "px4_sih_quadx")
    assert set(r.runs) == {(v, s, a) for v in r.vehicles for s in ("nominal", "latency") for a in ("mit", "geometric")}
    # each vehicle's runs fly that vehicle (inertia drawn within ±20 % of its own), the same
    # plant draw for both arms
    for v in r.vehicles:
        ix = r.runs[(v, "nominal", "mit")].column("plant.ix").astype(float)
        nominal = float(qj.Config().with_vehicle(v).plant.ix)
        assert np.all(np.abs(ix / nominal - 1.0) <= 0.2 + 1e-9) and len(np.unique(ix)) == 4
        np.testing.assert_array_equal(ix, r.runs[(v, "nominal", "geometric")].column("plant.ix").astype(float))
    assert not np.array_equal(
        r.runs[(r.vehicles[0], "latency", "mit")].column("effort"),
        r.runs[(r.vehicles[1], "latency", "mit")].column("effort"),
    )
    rows = list(csv.DictReader(io.StringIO(r.to_csv())))
    assert {row["vehicle"] for row in rows} == set(r.vehicles)
    for v in r.vehicles:
        for sc in ("nominal", "latency"):
            mine = [row for row in rows if (row["vehicle"], row["scenario"]) == (v, sc)]
            assert [row["metric"] for row in mine] == ["stable", "pos_err_mean", "success", "effort"]
            for row in mine:  # an interval wherever the pair was compared (no run diverged)
                c = r.get(sc, "mit", "geometric", row["metric"], vehicle=v)
                assert (row["low"] != "") == (c.result is not None)
                if c.result is not None:
                    assert float(row["low"]) <= float(row["mean_b_minus_a"]) <= float(row["high"])
            assert r.get(sc, "mit", "geometric", "stable", vehicle=v).result is not None
    md = r.table_markdown()
    assert "| vehicle | A | B | metric |" in md
    for v in r.vehicles:
        assert f"| {v} | mit | geometric | stable |" in md
    with pytest.raises(KeyError, match="vehicle="):
        r.get("nominal", "mit", "geometric", "stable")


def test_unknown_vehicles_get_one_line_listing_the_presets_before_anything_compiles(monkeypatch):
    from quadjax.config._vehicles import VEHICLES

    monkeypatch.setattr(_sweep, "sweep", lambda *a, **k: pytest.fail("compiled before the vehicles were checked"))
    for bad in (["crazyflie2", "crazyflie3"], ["crazyflie2", "crazyflie2"], []):
        with pytest.raises(ConfigError, match=r"^vehicles = .*must name vehicle presets, one of") as e:
            compare(SHORT, {"a": {}, "b": {}}, 4, scenarios=["noise"], vehicles=bad, progress=False)
        msg = str(e.value)
        assert "\n" not in msg and all(repr(v) in msg for v in VEHICLES)


def test_the_study_hash_covers_the_vehicles():
    from quadjax.studies._compare import _study_hash

    args = (SHORT, {"a": {}, "b": {}}, ("noise",), (0, 1), [], {"confidence": 0.95})
    one = _study_hash(*args, {"crazyflie2": SHORT.with_vehicle("crazyflie2")})
    two = _study_hash(*args, {v: SHORT.with_vehicle(v) for v in ("crazyflie2", "px4_sih_quadx")})
    other = _study_hash(*args, {"px4_sih_quadx": SHORT.with_vehicle("px4_sih_quadx")})
    assert len({_study_hash(*args), one, two, other}) == 4


def test_scenarios_sharing_one_program_give_the_numbers_of_one_program_each(monkeypatch):
    """share_compiles runs every scenario of an arm as points of one sweep (turbulence,
    noise and delay line on for all, zero where unused): the metrics equal those of one
    sweep per scenario and arm, and it compiles one program per arm instead of one per
    scenario and arm."""
    calls = []
    real = _sweep.sweep
    monkeypatch.setattr(_sweep, "sweep", lambda *a, **k: calls.append(1) or real(*a, **k))
    cfg = qj.Config().set("sim.duration", 0.3)
    arms = {"adaptive": {}, "detuned": DETUNED}
    kw = dict(scenarios=["turbulence", "noise", "latency", "payload"], resamples=200, progress=False)
    shared = compare(cfg, arms, 3, **kw)
    n_shared = len(calls)
    single = compare(cfg, arms, 3, share_compiles=False, **kw)
    assert (n_shared, len(calls) - n_shared) == (2, 8)
    for key, one in single.runs.items():
        both = shared.runs[key]
        np.testing.assert_array_equal(both.column("member"), one.column("member"))
        np.testing.assert_array_equal(both.column("status"), one.column("status"))
        for m in shared.metrics:
            np.testing.assert_allclose(both.column(m), one.column(m), rtol=1e-9, atol=1e-12, err_msg=f"{key} {m}")
    assert [(c.a, c.b, c.metric, c.verdict) for c in shared.comparisons] == [
        (c.a, c.b, c.metric, c.verdict) for c in single.comparisons
    ]


def test_scenarios_grouped_by_their_turbulence_channels_give_the_numbers_of_one_program_each(monkeypatch):
    """When splitting pays (forced here: SPLIT_MIN_COSINES = 0), an arm's scenarios run in
    one program per set of acting turbulence channels (turbulence + latency + payload: force
    x, y; torque: five channels; noise: none), with a number the same in every scenario of a
    group set, not swept (so the zero channels are pruned): the metrics and verdicts equal
    those of one program per scenario, and sweeps in two threads give the same bits as one."""
    from quadjax.studies import _compare

    calls = []
    real = _sweep.sweep
    monkeypatch.setattr(_sweep, "sweep", lambda *a, **k: calls.append(1) or real(*a, **k))
    monkeypatch.setattr(_compare, "SPLIT_MIN_COSINES", 0.0)
    cfg = qj.Config().set("sim.duration", 0.3)
    scen = ["turbulence", "torque", "noise", "latency", "payload"]
    layout = _compare._shared_layout(cfg, scen, {"a": {}, "b": {}}, [], 3)
    assert [idx for idx, *_ in layout] == [[0, 3, 4], [1], [2]]
    (_, u0, keys0, _), (_, u1, keys1, _), (_, u2, _, _) = layout
    assert keys0 == ["latency.delay", "plant.mass"] and keys1 == []  # force_std (torque_std) not swept
    assert u0.disturbance.pruned().live == (0, 1) and u1.disturbance.pruned().live == (0, 1, 3, 4, 5)
    assert qj.core._registry.name_of(u0.noise) == "none" and qj.core._registry.name_of(u2.disturbance) == "none"
    arms = {"adaptive": {}, "detuned": DETUNED}
    kw = dict(scenarios=scen, resamples=200, progress=False)
    grouped = compare(cfg, arms, 3, threads=1, **kw)
    n_grouped = len(calls)
    threaded = compare(cfg, arms, 3, threads=2, **kw)
    single = compare(cfg, arms, 3, share_compiles=False, **kw)
    assert (n_grouped, len(calls) - n_grouped) == (6, 6 + 10)
    for key, one in single.runs.items():
        both, two = grouped.runs[key], threaded.runs[key]
        np.testing.assert_array_equal(both.column("member"), one.column("member"))
        np.testing.assert_array_equal(both.column("status"), one.column("status"))
        for m in grouped.metrics:
            np.testing.assert_allclose(both.column(m), one.column(m), rtol=1e-9, atol=1e-12, err_msg=f"{key} {m}")
            np.testing.assert_array_equal(two.column(m), both.column(m), err_msg=f"{key} {m}")
    assert [(c.a, c.b, c.metric, c.verdict) for c in grouped.comparisons] == [
        (c.a, c.b, c.metric, c.verdict) for c in single.comparisons
    ]
    with pytest.raises(ConfigError, match="^threads"):
        compare(cfg, arms, 3, threads=0, **kw)


@pytest.mark.parametrize(
    ("force", "torque", "live"),
    [
        ([0.3, 0.3, 0.0], [0.0, 0.02, 0.0], (0, 1, 4)),
        ([0.3, 0.0, 0.0], [0.0, 0.0, 0.0], (0, 1)),  # one live channel: a zero one beside it
        ([0.0, 0.0, 0.0], [0.0, 0.02, 0.0], (0, 4)),
        ([0.3, 0.3, 0.0], [0.0, 0.0, 0.0], (0, 1)),
    ],
)
def test_pruned_turbulence_gives_the_bits_of_the_whole_one(force, torque, live):
    """Turbulence.pruned computes only the channels of nonzero standard deviation: a run's
    bits are those of the six-channel sum (a zero channel adds 0 · cos terms), for concrete
    numbers; traced ones (a swept force_std) keep their three channels."""
    from quadjax.core import _simulate

    cfg = qj.Config().set("sim.duration", 0.5).set("disturbance", "turbulence")
    cfg = cfg.set("disturbance.force_std", force).set("disturbance.torque_std", torque)
    assert cfg.disturbance.pruned().live == live
    pruned = qj.simulate(cfg)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(_simulate, "pruned", lambda c: c)
        whole = qj.simulate(cfg)
    a = jax.tree_util.tree_leaves((pruned.metrics, pruned.log))
    b = jax.tree_util.tree_leaves((whole.metrics, whole.log))
    assert len(a) == len(b) > 10
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    still = qj.simulate(cfg.set("disturbance", "none"))
    assert not np.array_equal(np.asarray(pruned.log.angles), np.asarray(still.log.angles))
    from quadjax.core._disturbance import Turbulence

    live = []
    calm = Turbulence(torque_std=np.zeros(3))  # made outside the trace (its key leaf is drawn at construction)

    def traced(std):
        live.append(getattr(dataclasses.replace(calm, force_std=std).pruned(), "live", None))
        return std

    jax.jit(traced)(jnp.zeros(3))
    assert live == [(0, 1, 2)]


def test_an_arm_that_sets_a_scenario_key_keeps_its_own_value():
    """An arm setting latency.delay (asked for) runs one program per scenario: its delay,
    not the scenario's, is what runs (as without sharing)."""
    cfg = qj.Config().set("sim.duration", 0.3)
    arms = {"a": {}, "slow": {"latency.delay": 0.05}}
    kw = dict(scenarios=["latency"], resamples=200, progress=False, allow_other_differences=True)
    shared = compare(cfg, arms, 2, **kw)
    single = compare(cfg, arms, 2, share_compiles=False, **kw)
    np.testing.assert_array_equal(
        shared.runs[("latency", "slow")].column("pos_rms_total"),
        single.runs[("latency", "slow")].column("pos_rms_total"),
    )
    assert not np.array_equal(
        shared.runs[("latency", "slow")].column("pos_rms_total"), shared.runs[("latency", "a")].column("pos_rms_total")
    )


def test_threaded_sweeps_report_a_line_each_and_give_the_numbers_of_one_thread(capsys):
    """With progress and two threads, each finished sweep is one line (no interleaved bars),
    and the runs are those of one thread with the sweeps' own bars."""
    cfg = qj.Config().set("sim.duration", 0.2)
    arms = {"adaptive": {}, "detuned": DETUNED}
    two = compare(cfg, arms, 2, threads=2, resamples=200, progress=True)
    out = capsys.readouterr().out
    assert "compare: [1/2] arm " in out and "compare: [2/2] arm " in out and ": turbulence (" in out
    one = compare(cfg, arms, 2, threads=1, resamples=200, progress=False)
    for key, r in one.runs.items():
        for m in one.metrics:
            np.testing.assert_array_equal(two.runs[key].column(m), r.column(m), err_msg=f"{key} {m}")


def test_a_failing_threaded_sweep_cancels_the_queued_ones(monkeypatch):
    """One sweep raising (as Ctrl-C would) stops the study: the sweeps still queued do not start."""
    import time

    calls = []

    def fake(*a, **k):
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError("boom")
        time.sleep(0.5)
        raise AssertionError("a queued sweep ran")

    monkeypatch.setattr(_sweep, "sweep", fake)
    cfg = qj.Config().set("sim.duration", 0.2)
    arms = {m: {"mechanism": m} for m in ("mit", "mit_sm", "mit_twisting", "mit_hosm")}
    with pytest.raises(RuntimeError, match="boom"):
        compare(cfg, arms, 2, scenarios=["turbulence", "noise"], share_compiles=False, threads=2, progress=False)
    assert len(calls) <= 3  # the failing one, the one beside it, at most one picked up meanwhile (of 8)
