"""Advice in every command and in ``qj.simulate``: settings that cannot act are said once
each (simulate, paper, sensitivity, tune), recorded in the run's report, and true: each
"inert" setting, ignored key and declared product is checked to do what the advice says.
"""

import dataclasses
import json
import warnings
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.cli._cli import main
from quadjax.config._advice import advice, ignored_keys
from quadjax.studies._sensitivity import check_request, default_params
from quadjax.studies._tune import expand_params

Warn = qj.QuadjaxInertSettingWarning
SHORT = {"sim.duration": 0.2, "sim.log_every": 20}

GUST = "disturbance: gust starts at 10 s, at or after the end of the 0.2 s run: it never acts"
MASS = "plant.mass: the reduced model uses mass only to turn a disturbance force into an acceleration"
TAU = "quad.tau_m: the reduced model does not read tau_m (read by the full model): setting it changes nothing"
NOISE = "noise: gaussian noise has every deviation zero"


def _inert_cfg(mechanism="mit"):
    """The reduced model with four settings that cannot act: a gust after the end,
    plant.mass, quad.tau_m and zero-deviation gaussian noise."""
    return qj.set_many(
        qj.paper(mechanism),
        {**SHORT, "disturbance": "gust", "quad.tau_m": 0.02, "plant.mass": 2.0, "noise": "gaussian"},
    )


def _inert_messages(texts):
    return [sum(t.startswith(p) for t in texts) for p in (GUST, MASS, TAU, NOISE)]


def _recorded(action="default"):
    rec = warnings.catch_warnings(record=True)
    caught = rec.__enter__()
    warnings.simplefilter(action)
    return rec, caught


# ------------------------------------------------------------------ qj.simulate


def test_simulate_says_each_inert_setting_once_in_a_loop_and_the_advice_is_true():
    cfg = _inert_cfg()
    rec, caught = _recorded("default")  # Python's default filter: once per message and line
    try:
        runs = [qj.simulate(cfg.set("adapt.gamma_p", g), log=False) for g in (4e4, 5e4, 6e4)]
    finally:
        rec.__exit__(None, None, None)
    texts = [str(w.message) for w in caught if issubclass(w.category, Warn)]
    assert _inert_messages(texts) == [1, 1, 1, 1], texts  # one each, not one per call
    assert all(w.filename == __file__ for w in caught if issubclass(w.category, Warn))  # the user's line
    assert texts == advice(cfg)
    # the advice is true: without the four settings, the same numbers
    plain = qj.set_many(qj.paper("mit"), {**SHORT, "adapt.gamma_p": 6e4})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # and a clean config says nothing
        ref = qj.simulate(plain, log=False).metrics
    flat = lambda m: jax.tree_util.tree_leaves_with_path(m)  # noqa: E731
    for (path, a), (_, b) in zip(flat(ref), flat(runs[-1].metrics)):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-12, err_msg=jax.tree_util.keystr(path))


def test_simulate_looks_only_at_concrete_leaves():
    cfg = qj.set_many(qj.paper("mit"), {**SHORT, "disturbance": "gust"})
    rec, caught = _recorded("always")
    try:
        f = jax.jit(jax.vmap(lambda m: qj.simulate(cfg.set("plant.mass", m), log=False).metrics.l2_e))
        f(jnp.asarray([1.5, 2.0]))
    finally:
        rec.__exit__(None, None, None)
    texts = [str(w.message) for w in caught if issubclass(w.category, Warn)]
    assert len(texts) == 1 and texts[0].startswith(GUST), texts  # the traced mass is not inspected


def test_a_study_says_its_advice_once():
    """Inside a sweep the per-run check is off: the sweep has said it, with its keys."""
    cfg = qj.set_many(qj.paper("mit"), {**SHORT, "disturbance": "gust"})
    spec = qj.SweepSpec((qj.SweepParam("adapt.gamma_p", values=(4e4, 6e4)),), mechanisms=("mit",))
    rec, caught = _recorded("always")
    try:
        qj.sweep(cfg, spec, progress=False)
        qj.simulate(cfg, log=False)  # and outside it, simulate says it again
    finally:
        rec.__exit__(None, None, None)
    texts = [str(w.message) for w in caught if issubclass(w.category, Warn)]
    assert [t.startswith(GUST) for t in texts] == [True, True], texts


# ------------------------------------------------------------------ the CLI


def test_cli_simulate_and_paper_record_their_advice(tmp_path, capsys, monkeypatch):
    import quadjax.viz._plots

    monkeypatch.setattr(quadjax.viz._plots, "plot_paper", lambda *a, **k: None)  # the figures are not the point here
    sets = [
        "--set",
        "sim.duration=0.2",
        "--set",
        "sim.log_every=20",
        "--set",
        'disturbance.kind="gust"',
        "--set",
        "quad.tau_m=0.02",
        "--set",
        "plant.mass=2",
        "--set",
        'noise.kind="gaussian"',
    ]
    assert main(["simulate", *sets, "--mechanism", "mit", "--out", str(tmp_path / "s"), "--no-plots"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert _inert_messages([e.removeprefix("quadjax: warning: ") for e in err]) == [1, 1, 1, 1], err
    m = json.loads((tmp_path / "s" / "metrics.json").read_text())
    assert _inert_messages(m["advice"]) == [1, 1, 1, 1], m["advice"]
    assert main(["paper", *sets, "--out", str(tmp_path / "p")]) == 0
    err = capsys.readouterr().err.splitlines()
    assert _inert_messages([e.removeprefix("quadjax: warning: ") for e in err]) == [1, 1, 1, 1], err  # not 4x
    tables = json.loads((tmp_path / "p" / "tables.json").read_text())
    assert _inert_messages(tables["advice"]) == [1, 1, 1, 1], tables["advice"]
    md = (tmp_path / "p" / "tables.md").read_text()
    assert "## Advice" in md and "quad.tau_m" in md


def test_run_paper_says_each_once_at_the_callers_line():
    configs = {m: _inert_cfg(m) for m in ("mit", "mit_sm")}  # the programs of the CLI test above
    rec, caught = _recorded("always")
    try:
        qj.run_paper(configs)
    finally:
        rec.__exit__(None, None, None)
    warned = [w for w in caught if issubclass(w.category, Warn)]
    assert _inert_messages([str(w.message) for w in warned]) == [1, 1, 1, 1], [str(w.message) for w in warned]
    assert len(warned) == 4 and all(w.filename == __file__ for w in warned)


# ------------------------------------------------------------------ sensitivity


def test_sensitivity_default_list_follows_what_each_form_reads():
    tw = default_params(qj.paper("mit_twisting"))
    assert {"mechanism.beta_x", "mechanism.alpha_x", "mechanism.s_x"} <= set(tw)
    assert not {"mechanism.r1", "mechanism.r2"} & set(tw)
    classic = default_params(qj.paper("mit_twisting").set("mechanism.form", "classic"))
    assert {"mechanism.r1", "mechanism.r2"} <= set(classic) and not {"mechanism.beta_x", "mechanism.s_x"} & set(classic)
    assert "adapt.k_theta" not in default_params(qj.paper("mit"))
    assert "adapt.k_theta" in default_params(qj.paper("mit_sm"))  # MIT-SM reads σ
    # analysing a product pair is said (names both, suggests fixing one), without a compile
    from quadjax.studies._sensitivity import warn_analysed

    with pytest.warns(
        Warn, match=r"adapt.gamma_p, mechanism.beta_p: MIT-SM uses them only through their product.*fix one"
    ):
        notes = warn_analysed(
            check_request(qj.paper(), ["mit_sm"], ["adapt.gamma_p", "mechanism.beta_p"], 2, None),
            ["adapt.gamma_p", "mechanism.beta_p"],
        )
    assert len(notes["mit_sm"]) == 1


def test_cli_sensitivity_says_mit_ignores_k_theta(tmp_path, capsys):
    out = tmp_path / "sens"
    argv = [
        "sensitivity",
        "--mechanisms",
        "mit",
        "--params",
        "adapt.k_theta,adapt.gamma_p",
        "--samples",
        "2",
        "--set",
        "sim.duration=0.2",
        "--out",
        str(out),
        "--quiet",
    ]
    assert main(argv) == 0
    err = [e for e in capsys.readouterr().err.splitlines() if e.startswith("quadjax: warning:")]
    assert err == [
        "quadjax: warning: adapt.k_theta: MIT ignores it (it never uses the sliding variable σ, s = e): "
        "analysing it costs compute for nothing (its sensitivities are zero)"
    ], err
    rep = json.loads((out / "sensitivity.json").read_text())["mechanisms"]["mit"]
    assert rep["advice"] == [err[0].removeprefix("quadjax: warning: ")]
    el = np.asarray(rep["elasticities"]["elasticity"], dtype=float)  # the advice is true: zero elasticity
    assert np.all(el[:, 0][np.isfinite(el[:, 0])] == 0) and np.nanmax(np.abs(el[:, 1])) > 0
    assert "## Advice" in (out / "sensitivity.md").read_text()


# ------------------------------------------------------------------ products


@pytest.mark.parametrize("mech", ["mit_sm", "mit_twisting", "mit_hosm"])
def test_declared_products_are_true(mech):
    """Scaling one group of a declared product by c and the other by 1/c changes no L2
    index: the elasticities of the two groups agree (in all 13 indices), and the keys the
    mechanism ignores have elasticity exactly 0."""
    from quadjax.config._advice import product_groups

    cfg = qj.set_many(qj.paper(mech), {"sim.duration": 0.5, "adapt.gamma_p": 1e6, "adapt.gamma_d": 1e6})
    groups = product_groups(cfg.mechanism)
    assert groups, f"{mech} declares no product"
    ignored = [k for k in ignored_keys(cfg.mechanism) if k.startswith("mechanism.")]
    keys = list(dict.fromkeys([k for a, b in groups for k in (*a, *b)] + ignored))
    el = qj.studies.elasticities(cfg, keys)
    E = np.asarray(el["elasticity"], dtype=np.float64)
    E = E[np.isfinite(E).all(axis=1)]  # an index that is 0 here (pos_rms_z, reduced model) has none
    assert el["ok"] and E.shape[0] >= 12
    for a, b in groups:
        ea = sum(E[:, keys.index(k)] for k in a)
        eb = sum(E[:, keys.index(k)] for k in b)
        assert np.max(np.abs(ea)) > 1e-3  # the product does act: the check can fail
        np.testing.assert_allclose(ea, eb, rtol=1e-6, atol=1e-9 * np.max(np.abs(ea)))
    for k in ignored:
        assert np.all(E[:, keys.index(k)] == 0), k
    # a pair that is not a product: its elasticities differ
    assert not np.allclose(E[:, keys.index("adapt.gamma_p")], E[:, keys.index("adapt.gamma_d")], rtol=1e-3)


def test_the_readme_gamma_beta_tuning_is_a_ridge():
    for mech, other in (("mit_sm", "beta"), ("mit_hosm", "alpha")):
        keys = expand_params(["gamma", other, "lambda" if mech == "mit_hosm" else "zeta"], mech)
        msgs = [m for m in advice(qj.paper(mech), tuned_keys=keys) if "product" in m]
        pairs = [m.split(":")[0] for m in msgs]
        p, v = ("beta_p", "beta_v") if mech == "mit_sm" else ("alpha_p", "alpha_v")
        assert pairs == [f"adapt.gamma_p, mechanism.{p}", f"adapt.gamma_d, mechanism.{v}"], msgs
        assert all("tuning both moves along a ridge of equal cost; fix one of them" in m for m in msgs)
    # one factor only, or different axes: no ridge
    assert not [
        m for m in advice(qj.paper("mit_sm"), tuned_keys=["adapt.gamma_p", "mechanism.beta_v"]) if "product" in m
    ]
    assert not [
        m for m in advice(qj.paper("mit_sm"), swept_keys=["adapt.gamma_p[0]", "mechanism.beta_p[1]"]) if "product" in m
    ]
    assert [
        m.split(":")[0] for m in advice(qj.paper("mit_sm"), swept_keys=["adapt.gamma_p[1]", "mechanism.beta_p[1]"])
    ] == ["adapt.gamma_p[1], mechanism.beta_p[1]"]


# ------------------------------------------------------------------ tune


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class DeadZone:
    """The README's dead-zone MIT rule: the width's gradient is exactly zero."""

    name = "advice_deadzone"
    width: Any = dataclasses.field(
        default_factory=lambda: np.full(3, 1e-3),
        metadata=dict(kind="leaf", doc="dead-zone half-width", unit="rad", shape=(3,), check="positive"),
    )

    def init(self, zeros):
        return ()

    def update(self, state, sigma, e, dt, smoothing):
        s = jnp.where(smoothing.abs(e) > self.width, e, 0.0)
        return (s, s), state


@pytest.fixture
def deadzone():
    qj.register("mechanism", DeadZone)
    try:
        yield DeadZone
    finally:
        qj.unregister("mechanism", DeadZone.name)


def test_tune_says_a_zero_gradient_at_the_start(deadzone):
    cfg = qj.set_many(qj.paper(DeadZone.name), {"sim.duration": 0.1})
    with pytest.warns(
        Warn,
        match=r"mechanism.width: the gradient of the tuning cost with respect to it is exactly zero "
        r"at the start point",
    ) as rec:
        res = qj.tune(cfg, ["mechanism.width", "gamma"], steps=2, progress=False)
    texts = [str(w.message) for w in rec if issubclass(w.category, Warn)]
    assert len(texts) == 1 and res.advice == texts  # gamma's gradient is not zero: not named
    width, gamma_p, _ = res.history["values"][-1][0]  # after the last step, first start
    assert width == pytest.approx(1e-3, rel=1e-12) and gamma_p != pytest.approx(
        5e4, rel=1e-3
    )  # true: only width stayed


def test_tune_console_marks_a_diverged_run(tmp_path, capsys, monkeypatch):
    import quadjax.viz._plots

    monkeypatch.setattr(quadjax.viz._plots, "plot_tune", lambda *a, **k: None)  # the figures are not the point here
    argv = [
        "tune",
        "--mechanism",
        "mit",
        "--params",
        "kp0",
        "--steps",
        "1",
        "--set",
        "adapt.gamma_p=3e7",
        "--set",
        "adapt.gamma_d=3e7",
        "--set",
        "sim.duration=0.45",
        "--set",
        "sim.log_every=20",
        "--out",
        str(tmp_path / "t"),
    ]
    assert main(argv) == 0
    out = capsys.readouterr().out
    m = json.loads((tmp_path / "t" / "metrics.json").read_text())
    assert m["after"]["status"] == "diverged"  # the case: the best run diverged
    line = next(x for x in out.splitlines() if x.startswith("cost (exact mode)"))
    t = m["after"]["fail_time"]
    assert f"run DIVERGED at {t:.4g} s: {m['after']['fail_reason']}" in line, line
