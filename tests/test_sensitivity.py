"""Sensitivity analysis: local elasticities against central finite differences in log
space, the Sobol' machinery against the closed form of an additive function, and the
``quadjax sensitivity`` command (outputs, strict JSON, bad input)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import quadjax as qj
from quadjax.cli._cli import main
from quadjax.studies import elasticities, sobol, sobol_uniform
from quadjax.studies._sensitivity import default_params

SHORT = {"sim.duration": 1.0}


def _cfg(mech="mit_hosm"):
    return qj.apply_overrides(qj.paper(mech), SHORT)


NAMES = [c for c in qj.studies.METRIC_COLUMNS if c.startswith(("l2_", "pos_rms_"))]  # the L2 indices


def _indices(cfg) -> np.ndarray:
    flat = qj.simulate(cfg, log=False).metrics.to_dict()
    return np.asarray([flat[k] for k in NAMES], dtype=np.float64)


def _scaled(cfg, key, f):
    return qj.set_value(cfg, key, np.asarray(qj.get_value(cfg, key), dtype=np.float64) * f)


@pytest.mark.parametrize(
    "keys", [("reference.omega_n", "adapt.kp0_scale", "mechanism.alpha_v"), ("adapt.gamma_d", "mechanism.diff.lambda0")]
)
def test_elasticities_match_central_differences_in_log_space(keys):
    cfg = _cfg()
    res = elasticities(cfg, list(keys))
    assert [p["key"] for p in res["params"]] == list(keys) and res["indices"] == NAMES
    assert res["mode"] == "forward"  # 2-3 parameters, 13 indices
    E = np.asarray(res["elasticity"], dtype=float)
    y0 = _indices(cfg)
    np.testing.assert_allclose(res["values"], y0, rtol=1e-12)
    h = 1e-4
    for j, k in enumerate(keys):
        up, dn = _indices(_scaled(cfg, k, np.exp(h))), _indices(_scaled(cfg, k, np.exp(-h)))
        live = y0 > 1e-9
        fd = (np.log(up[live]) - np.log(dn[live])) / (2 * h)
        np.testing.assert_allclose(E[live, j], fd, rtol=2e-3, atol=2e-5, err_msg=k)
        # an index that is identically 0 (z position in the reduced model) has no log-sensitivity
        assert np.all(np.isnan(E[~live, j]))


def test_reverse_mode_agrees_with_forward_mode():
    cfg = _cfg("mit_twisting")
    # 7 adaptive-law/reference + 5 mechanism keys (the paper form reads no r1, r2) + 2 outer-loop
    # gains = 14 > 13 indices: reverse mode
    keys = [*default_params(cfg), "planner.kp_x", "planner.kd_x"]
    assert len(keys) == 14
    rev = elasticities(cfg, keys)
    fwd = elasticities(cfg, keys[:4])
    assert rev["mode"] == "reverse" and fwd["mode"] == "forward"
    np.testing.assert_allclose(
        np.asarray(rev["elasticity"])[:, :4], np.asarray(fwd["elasticity"]), rtol=1e-9, atol=1e-12
    )


def test_default_parameters_are_the_positive_tunable_leaves():
    cfg = _cfg()
    keys = [p["key"] for p in elasticities(cfg)["params"]]
    assert keys[:7] == [
        "adapt.gamma_p",
        "adapt.gamma_d",
        "adapt.k_theta",
        "adapt.kp0_scale",
        "adapt.kd0_scale",
        "reference.zeta",
        "reference.omega_n",
    ]
    assert set(keys[7:]) == {
        "mechanism.alpha_p",
        "mechanism.alpha_v",
        "mechanism.diff.lambda0",
        "mechanism.diff.lambda1",
        "mechanism.diff.lambda2",
    }


@pytest.mark.parametrize("n", [256, 1024])
def test_sobol_machinery_on_an_additive_function(n):
    a = np.array([1.0, 2.0, 3.0])
    exact = a**2 / np.sum(a**2)  # independent U(0, 1) inputs: S1_i = ST_i = a_i^2 / sum a_j^2

    def f(x):  # (3, n) -> (2, n); the second output is constant: no indices
        return np.stack([a @ x, np.full(x.shape[1], 5.0)])

    s1, st = sobol_uniform(f, [0, 0, 0], [1, 1, 1], n, seed=1)
    tol = 4.0 / np.sqrt(n)
    np.testing.assert_allclose(s1[0], exact, atol=tol)
    np.testing.assert_allclose(st[0], exact, atol=tol)
    assert abs(s1[0].sum() - 1) < tol and abs(st[0].sum() - 1) < tol
    assert np.all(np.isnan(s1[1])) and np.all(np.isnan(st[1]))


def test_sobol_of_a_simulation_finds_the_parameter_that_matters():
    # kp0_scale sets the initial gains (decisive over 1 s); alpha_p barely acts in 1 s
    res = sobol(_cfg(), ["adapt.kp0_scale", "mechanism.alpha_p"], samples=32, seed=0)
    st = np.asarray(res["total_order"], dtype=float)
    pitch = res["indices"].index("l2_e_pitch")
    assert res["runs"] == 32 * 4 and res["params"][0]["range"] == [0.5, 2.0]
    assert st[pitch, 0] > 0.8 and st[pitch, 1] < 0.1
    assert res["diverged"] == 0 and all(np.isnan(v) for v in res["divergence"]["total_order"])


def test_sobol_indices_of_divergence_name_the_parameter_that_destabilises():
    # a 5x larger reference bandwidth is past the discrete loop's stability bound at dt = 0.05
    cfg = qj.apply_overrides(_cfg("mit"), {"sim.dt": 0.05, "sim.log_every": 1})
    res = sobol(cfg, ["reference.omega_n", "adapt.gamma_p"], samples=32, ranges={"reference.omega_n": (0.5, 8.0)})
    assert 0 < res["diverged"] < res["runs"]
    div = np.asarray(res["divergence"]["total_order"], dtype=float)
    assert div[0] > 0.5 and div[1] < 0.1


def test_sensitivity_command_writes_its_files(tmp_path, capsys):
    out = tmp_path / "sens"
    rc = main(
        [
            "sensitivity",
            "--set",
            "sim.duration=1",
            "--samples",
            "64",
            "--mechanisms",
            "mit,mit_hosm",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert rc == 0
    for name in ("sensitivity.md", "sensitivity.json", "mit_sensitivity.png", "mit_hosm_sensitivity.png"):
        assert (out / name).stat().st_size > 0, name
    text = (out / "sensitivity.json").read_text()
    data = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-strict JSON token {c}"))
    assert set(data["mechanisms"]) == {"mit", "mit_hosm"}
    hosm = data["mechanisms"]["mit_hosm"]
    assert "mechanism.diff.lambda2" in [p["key"] for p in hosm["sobol"]["params"]]
    z = hosm["elasticities"]["indices"].index("pos_rms_z")  # identically 0 in the reduced model: null
    assert all(v is None for v in hosm["elasticities"]["elasticity"][z])
    md = (out / "sensitivity.md").read_text()
    assert "## MIT (`mit`)" in md and "## MIT-HOSM" in md and "`adapt.kp0_scale`" in md
    assert "most influential" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--params", "adapt.nonsense"], "adapt.nonsense"),
        (["--params", "mechanism.alpha_p"], "mechanism.alpha_p"),  # mit has no alpha_p
        (["--samples", "0"], "--samples"),
        (["--samples", "100"], "power of two"),
        (["--mechanisms", "pid"], "pid"),
        (["--range", "2:1"], "--range"),
    ],
)
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, argv, needle):
    out = tmp_path / "bad"
    rc = main(
        ["sensitivity", "--set", "sim.duration=1", "--mechanisms", "mit", "--out", str(out), *argv]
        if "--mechanisms" not in argv
        else ["sensitivity", "--out", str(out), *argv]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("quadjax: error:") and needle in err[0], err
    assert not out.exists()


@pytest.mark.parametrize("design", ["sobol", "lhs"])
def test_qmc_sweep_designs_are_stratified(design):
    # a scrambled Sobol' design of 2^k points and a Latin hypercube both put exactly one
    # point in each of the n equal strata of every key
    n = 64
    spec = qj.SweepSpec(
        (qj.SweepParam("quad.c1", 0.0, 1.0), qj.SweepParam("mechanism.alpha_p", 1e-3, 1e-1, "log")),
        design=design,
        samples=n,
        seed=7,
    )
    pts = qj.studies.design_points(spec)
    u = np.stack([pts[:, 0], (np.log(pts[:, 1]) - np.log(1e-3)) / (np.log(1e-1) - np.log(1e-3))], axis=1)
    for j in range(2):
        assert sorted(np.floor(u[:, j] * n).astype(int)) == list(range(n))
