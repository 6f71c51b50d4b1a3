"""The tuner: it lowers the exact-mode cost, its update step compiles once, its tuned
config reproduces its metrics through the CLI, and bad requests fail before compiling."""

import json

import numpy as np
import pytest

import quadjax as qj
from quadjax import ConfigError
from quadjax.cli._cli import main

SHORT = {"sim.duration": 1.0}


def _cfg(mech):
    return qj.apply_overrides(qj.paper(), {**SHORT, "mechanism": mech})


def test_tune_lowers_cost_and_compiles_once():
    cfg = _cfg("mit_hosm")
    res = qj.tune(cfg, ["alpha", "omega_n"], steps=8, learning_rate=0.1, progress=False)
    assert res.tuned_cost < res.initial_cost
    assert res.history["compiles"] == 1  # one trace of the update step for 8 steps with 8 values of ε
    # the returned config's exact cost is what the tuner reports
    m = qj.simulate(res.config, log=False).metrics
    assert float(qj.studies.tuning_cost(m, res.config, qj.studies.CostWeights())) == pytest.approx(
        res.tuned_cost, rel=1e-4
    )
    assert isinstance(res.config.smoothing, qj.Exact)
    assert res.keys == ["mechanism.alpha_p", "mechanism.alpha_v", "reference.omega_n"]
    assert res.tuned_values["mechanism.alpha_p"] != res.initial_values["mechanism.alpha_p"]
    np.testing.assert_array_equal(
        res.config.get("mechanism.alpha_p"), np.full(3, res.tuned_values["mechanism.alpha_p"])
    )


def test_multistart_robust_and_bounds():
    cfg = _cfg("mit_sm")
    res = qj.tune(
        cfg,
        ["beta"],
        steps=3,
        starts=3,
        robust=qj.studies.Robust(samples=3, risk="cvar", alpha=0.5),
        bounds={"mechanism.beta_p": (1e-3, 2e-2)},
        progress=False,
    )
    cost = np.asarray(res.history["smoothed_cost"])
    assert cost.shape == (3, 3) and np.all(np.isfinite(cost))
    vals = np.asarray(res.history["values"])[:, :, 0]
    assert np.all((vals >= 1e-3 * (1 - 1e-6)) & (vals <= 2e-2 * (1 + 1e-6)))
    assert res.tuned_cost <= res.initial_cost


def test_smoothed_tuning_anneals_and_returns_exact_mode():
    cfg = _cfg("mit_twisting")
    res = qj.tune(cfg, ["lambda"], steps=3, smoothing=(1e-2, 1e-4), progress=False)
    assert res.keys == ["mechanism.diff.lambda0", "mechanism.diff.lambda1"]
    np.testing.assert_allclose(res.history["smoothing"], [1e-2, 1e-3, 1e-4], rtol=1e-12)
    assert res.history["compiles"] == 1  # ε is traced: annealing never recompiles
    # the first smoothed cost is the start's cost with Smooth(ε = 1e-2), computed here independently
    m = qj.simulate(cfg.set("smoothing", "smooth").set("smoothing.eps", 1e-2), log=False).metrics
    assert res.history["smoothed_cost"][0][0] == pytest.approx(
        float(qj.studies.tuning_cost(m, cfg, qj.studies.CostWeights())), rel=1e-9
    )
    assert isinstance(res.config.smoothing, qj.Exact) and isinstance(cfg.smoothing, qj.Exact)
    m = qj.simulate(res.config, log=False).metrics
    assert float(qj.studies.tuning_cost(m, res.config, qj.studies.CostWeights())) == pytest.approx(
        res.tuned_cost, rel=1e-4
    )
    assert res.tuned_cost <= res.initial_cost


@pytest.mark.parametrize(
    "kwargs,words",
    [
        (dict(params=["beta"], mech="mit"), "does not apply to mechanism 'mit'"),
        (dict(params=["lambda"], mech="mit_sm"), "does not apply"),
        (dict(params=["gama"], mech="mit"), "unknown parameter"),
        (dict(params=["model"], mech="mit"), "unknown parameter"),
        (dict(params=["integrator.substeps"], mech="mit"), "not a numeric leaf"),
        (dict(params=["mechanism.alpha_p"], mech="mit_sm"), "valid keys: mechanism.beta_p, mechanism.beta_v"),
        (dict(params=["hosm.alpha_p"], mech="mit_sm"), "mechanism.alpha_p of mechanism 'mit_hosm' only"),
        (dict(params=["init.angles"], mech="mit"), "only positive parameters"),
        (dict(params=["gamma"], mech="mit", steps=0), "--steps"),
        (dict(params=["gamma"], mech="mit", steps=-3), "--steps"),
        (dict(params=["gamma"], mech="mit", bounds={"adapt.gamma_p": (1e5, 1e6)}), "excludes the start"),
        (dict(params=["gamma"], mech="mit", bounds={"mechanism.alpha_p": (1e-5, 1e-1)}), "not a tuned parameter"),
    ],
)
def test_bad_requests(kwargs, words):
    mech = kwargs.pop("mech")
    params = kwargs.pop("params")
    kwargs.setdefault("steps", 2)
    with pytest.raises(ConfigError) as info:
        qj.tune(_cfg(mech), params, progress=False, **kwargs)
    assert words in str(info.value)


@pytest.mark.parametrize(
    "argv,words",
    [
        (["--mechanism", "mit", "--params", "beta", "--steps", "3"], "does not apply"),
        (["--mechanism", "mit_hosm", "--params", "alpha", "--steps", "0"], "--steps"),
        (
            ["--mechanism", "mit_hosm", "--params", "alpha", "--steps", "3", "--bounds", "mechanism.alpha_p=0.1:1"],
            "excludes the start",
        ),
        (["--mechanism", "mit_hosm", "--params", "alpha", "--bounds", "mechanism.alpha_p"], "KEY=LOW:HIGH"),
        (["--mechanism", "mit_hosm", "--params", "alpha", "--weights", "x=1"], "--weights"),
        (["--mechanism", "mit_hosm", "--params", "wobble"], "unknown parameter"),
    ],
)
def test_cli_bad_requests_write_nothing(tmp_path, capsys, argv, words):
    out = tmp_path / "t"
    assert main(["tune", *argv, "--out", str(out)]) == 2
    assert words in capsys.readouterr().err
    assert not out.exists()


def test_cli_tune_then_simulate_reproduces(tmp_path, capsys):
    out = tmp_path / "t"
    assert (
        main(
            [
                "tune",
                "--mechanism",
                "mit_sm",
                "--params",
                "gamma,beta",
                "--steps",
                "4",
                "--set",
                "sim.duration=0.8",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    for name in (
        "config.toml",
        "config_initial.toml",
        "history.json",
        "metrics.json",
        "convergence.png",
        "before_after.png",
    ):
        assert (out / name).is_file(), name
    m = json.loads((out / "metrics.json").read_text())
    assert m["after"]["cost"] <= m["before"]["cost"]
    assert main(["simulate", str(out / "config.toml"), "--out", str(tmp_path / "re"), "--no-plots"]) == 0
    again = json.loads((tmp_path / "re" / "metrics.json").read_text())
    for key in ("l2_e", "l2_ec", "l2_u", "pos_rms"):
        assert again[key] == m["after"][key]
