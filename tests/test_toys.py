"""A toy controller, a toy metric and a toy plant model, each defined only here, run
through ``simulate``, a sweep, ``tune``, robustness and the paper tables with no library
file touched (issue: a controller you can swap, metrics as objects, a plant with its own
state).

- ``FixedPD``: fixed-gain PD on the planner's commands (the paper's Eq 13 with constant
  gains).  Independent check: the paper's adaptive controller with its adaptation rates
  at zero keeps its initial gains, so it is the same law; the two runs must agree.
- ``ITAE``: the integral of t·|e| over the L2 window, per axis.  Independent check: the
  same sum computed here from a run's log kept at every step.
- ``LaggedReduced``: the reduced model behind a first-order actuator lag, the lagged
  input being the model's own state.  Independent check: with a lag much shorter than
  the step it is the reduced model.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.core._controllers import Command, info
from quadjax.core._dynamics import PlantState
from quadjax.core._fields import leaf, pytree_dataclass
from quadjax.core._metrics import Field
from quadjax.core._planner import plan, planner_init
from quadjax.core._vehicle import c2

T = 0.6  # s: every run here is short


# ---------------------------------------------------------------------------- the toys


@pytree_dataclass
class FixedPD:
    """Fixed-gain PD on the planner's angle commands, normalised as the paper's Eq 13."""

    name = "toy_fixed_pd"
    sections = ("planner",)  # the config sections it reads besides its own controller.* numbers
    kp: Any = leaf((12.5, 12.5, 12.5), "normalised proportional gain κp", "1/s^2", shape=(3,), check="positive")
    kd: Any = leaf((1.5, 1.5, 1.5), "normalised derivative gain κd", "1/s", shape=(3,), check="positive")

    def init(self, cfg, zeros):
        return planner_init(zeros)

    def update(self, cfg, state, obs, tp, k, dt):
        (theta_c, dtheta_c), nxt = plan(cfg.planner, state, tp, obs.pos, obs.vel, cfg.quad.g, k, dt)
        a = self.kp * (theta_c - obs.ang) + self.kd * (dtheta_c - obs.angle_rates)
        C2 = c2(cfg.quad)
        return Command(a), nxt, info(theta_c, kp=self.kp / C2, kd=self.kd / C2, gains=(self.kp, self.kd))


@dataclasses.dataclass(frozen=True)
class ITAE:
    """Integral of time-weighted absolute error ``∫ t |e| dt`` over the L2 window, per axis."""

    name = "toy_itae"
    fields = (Field("itae_e", "deg s²", "ITAE[e]", ("roll", "pitch", "yaw")),)

    def init(self, zeros):
        return zeros

    def update(self, c, s):
        return c + s.w * s.t * jnp.abs(s.e) * s.dt

    def finalize(self, c, n):
        return {"itae_e": c * (180.0 / math.pi)}


class LagState(NamedTuple):
    pos: jax.Array
    vel: jax.Array
    ang: jax.Array
    rate: jax.Array
    rotor: jax.Array
    lagged: jax.Array  # (3,) the lagged normalised input [rad/s²]: this model's own state


@pytree_dataclass
class LaggedReduced:
    """The reduced model behind a first-order lag ``ȧ_l = (a − a_l) / τ`` on its input."""

    name = "toy_lagged_reduced"
    reads = qj.Reduced.reads
    force_reads = qj.Reduced.force_reads
    tau: Any = leaf(0.02, "actuator lag time constant", "s", check="positive")

    def init(self, plant, ini, zeros):
        return LagState(*qj.Reduced().init(plant, ini, zeros), lagged=zeros)

    def observe(self, state, tp):
        return state.pos.at[2].set(tp.pos[2]), state.vel.at[2].set(tp.vel[2])

    def angle_rates(self, ang, rate):
        return rate

    def advance(self, cfg, state, a, u, tp, meas, dist, dt):
        lagged = a + (state.lagged - a) * jnp.exp(-dt / self.tau)
        base = PlantState(state.pos, state.vel, state.ang, state.rate, state.rotor)
        nxt, rotor, sat = qj.Reduced().advance(cfg, base, lagged, lagged / c2(cfg.quad), tp, meas, dist, dt)
        return LagState(*nxt, lagged=lagged), rotor, sat


@pytest.fixture(scope="module")
def toys():
    added = [("controller", FixedPD), ("metric", ITAE), ("model", LaggedReduced)]
    for family, cls in added:
        qj.register(family, cls)
    yield
    for family, cls in added:
        qj.unregister(family, cls.name)


def _base(**sets):
    return qj.set_many(qj.paper("mit"), {"sim.duration": T, **sets})


def _all_toys():
    cfg = _base(model="toy_lagged_reduced", controller="toy_fixed_pd")
    assert any(m.name == "toy_itae" for m in cfg.metrics)  # registered: every new config computes it
    return cfg


# ------------------------------------------------------------------ simulate, each alone


def test_toy_controller_is_the_paper_law_with_adaptation_off(toys):
    paper = _base(**{"adapt.gamma_p": 0.0, "adapt.gamma_d": 0.0})
    kp0 = np.asarray(paper.adapt.kp0_scale) * np.asarray(paper.reference.omega_n) ** 2
    kd0 = np.asarray(paper.adapt.kd0_scale) * (
        2 * np.asarray(paper.reference.zeta) * np.asarray(paper.reference.omega_n) - np.asarray(paper.quad.c1)
    )
    toy = qj.set_many(_base(controller="toy_fixed_pd"), {"controller.kp": kp0, "controller.kd": kd0})
    assert isinstance(toy.controller, FixedPD)
    a, b = qj.simulate(paper), qj.simulate(toy)
    np.testing.assert_allclose(np.asarray(b.log.angles), np.asarray(a.log.angles), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.asarray(b.log.u), np.asarray(a.log.u), rtol=1e-9, atol=1e-9)
    assert float(np.max(np.abs(np.asarray(a.log.angles)))) > 1e-3  # the comparison is not 0 = 0
    # and a different gain flies differently (the controller's numbers act)
    c = qj.simulate(toy.set("controller.kp", kp0 * 2))
    assert not np.allclose(np.asarray(c.log.angles), np.asarray(b.log.angles))


def test_toy_metric_matches_its_sum_over_the_log(toys):
    cfg = _base(**{"sim.log_every": 1, "sim.t0": 0.2})
    r = qj.simulate(cfg)
    t = np.asarray(r.log.time)
    e = np.asarray(r.log.angles_reference) - np.asarray(r.log.angles)
    w = t >= 0.2 - 0.25 * float(cfg.sim.dt)
    expected = np.sum((w * t)[:, None] * np.abs(e) * float(cfg.sim.dt), axis=0) * 180.0 / np.pi
    np.testing.assert_allclose(np.asarray(r.metrics.itae_e), expected, rtol=1e-9)
    assert np.all(expected > 0)
    row = r.metrics.to_dict()
    assert [k for k in row if k.startswith("itae_e_")] == ["itae_e_roll", "itae_e_pitch", "itae_e_yaw"]
    # the built-ins are untouched by a new metric
    r0 = qj.simulate(cfg.set("metrics", [m.name for m in cfg.metrics if m.name != "toy_itae"]))
    assert "itae_e" not in r0.metrics.indices.keys()
    for k in ("l2_e", "l2_u", "pos_rms"):
        assert np.array_equal(np.asarray(getattr(r0.metrics, k)), np.asarray(getattr(r.metrics, k)))


def test_toy_model_has_its_own_state_and_is_the_reduced_model_when_fast(toys):
    fast = _base(model="toy_lagged_reduced", **{"model.tau": 1e-9})
    ref = qj.simulate(_base())
    r = qj.simulate(fast)
    assert isinstance(r.final.plant, LagState)
    np.testing.assert_allclose(np.asarray(r.log.angles), np.asarray(ref.log.angles), rtol=1e-7, atol=1e-10)
    slow = qj.simulate(fast.set("model.tau", 0.05))
    assert np.asarray(slow.final.plant.lagged).shape == (3,) and np.any(np.asarray(slow.final.plant.lagged) != 0)
    assert not np.allclose(np.asarray(slow.log.angles), np.asarray(ref.log.angles), atol=1e-6)


def test_a_diverged_toy_run_is_marked(toys):
    cfg = qj.set_many(_all_toys(), {"controller.kd": 1e4})  # 4 − 2 dt (C1 + κd) + dt² κp < 0: runaway
    m = qj.simulate(cfg, log=False).metrics
    assert not bool(m.ok) and math.isinf(float(m.itae_e[0]))
    assert qj.core._metrics.FAIL_REASONS[int(m.fail_reason)] == "gain"


# ------------------------------------------------------------- the studies, all three toys


def test_toys_in_a_sweep(toys, tmp_path):
    spec = qj.SweepSpec((qj.SweepParam("controller.kp", values=(8.0, 12.5, 20.0)),), mechanisms=("mit",))
    res = qj.sweep(_all_toys(), spec, tmp_path / "s", progress=False)
    assert "itae_e_pitch" in res.columns and "controller.kp" in res.columns
    col = res.column("itae_e_pitch").astype(float)
    assert np.all(np.isfinite(col)) and len(set(col)) == 3
    one = qj.simulate(_all_toys().set("controller.kp", 20.0), log=False).metrics
    assert col[2] == float(one.itae_e[1])  # the sweep's member is the run, bit for bit


def test_toys_in_tune(toys):
    res = qj.tune(_all_toys(), ["controller.kp"], steps=2, eval_every=1, progress=False)
    assert np.isfinite(res.initial_cost) and np.isfinite(res.tuned_cost)
    tuned = res.config
    assert isinstance(tuned.controller, FixedPD) and isinstance(tuned.model, LaggedReduced)
    assert not np.array_equal(np.asarray(tuned.controller.kp), np.asarray(_all_toys().controller.kp))


def test_toys_in_robustness(toys):
    rep = qj.robustness(
        _all_toys(), [qj.studies.parse_perturbation("plant.c1=uniform:0.5:1.5")], 4, mechanisms=("mit",), progress=False
    )
    ind = rep.summary["mit"]["indices"]
    assert "itae_e_pitch" in ind and ind["itae_e_pitch"]["stable"]["n"] == 4


def test_toys_in_the_paper_tables(toys):
    with pytest.warns(qj.QuadjaxInertSettingWarning, match="does not read the mechanism"):
        results, _ = qj.run_paper(_all_toys(), mechanisms=["mit", "mit_sm"])
    # the toy controller reads no mechanism: the two rows are the same run
    assert results["mit"]["itae_e"] == results["mit_sm"]["itae_e"]
    assert results["mit"]["itae_e"]["pitch"] > 0
    md = qj.studies.tables_markdown(results, qj.studies.ordering_claims(results))
    assert "ITAE[e] pitch [deg s²]" in md


def test_toys_in_sensitivity(toys):
    out = qj.studies.elasticities(_all_toys(), ["controller.kp", "controller.kd"])
    names = out["indices"]
    assert "itae_e_pitch" in names  # the toy metric is analysed like the built-ins
    E = np.asarray(out["elasticity"], dtype=float)
    i = names.index("itae_e_pitch")
    # a central finite difference in log kp of the toy metric, from two plain runs
    h, cfg = 1e-4, _all_toys()
    kp = np.asarray(cfg.controller.kp)
    up = float(qj.simulate(cfg.set("controller.kp", kp * math.exp(h)), log=False).metrics.itae_e[1])
    dn = float(qj.simulate(cfg.set("controller.kp", kp * math.exp(-h)), log=False).metrics.itae_e[1])
    mid = float(qj.simulate(cfg, log=False).metrics.itae_e[1])
    fd = (math.log(up) - math.log(dn)) / (2 * h)
    assert abs(E[i, 0] - fd) <= 1e-4 * max(1.0, abs(fd)), (E[i, 0], fd, mid)


def test_keys_the_toy_controller_does_not_read_are_named(toys):
    notes = qj.config.advice(_all_toys(), tuned_keys=["adapt.gamma_p", "controller.kp", "planner.kp_x"])
    assert any(n.startswith("adapt.gamma_p: the controller") and "does not read adapt.*" in n for n in notes)
    assert not any(n.startswith(("controller.kp", "planner.")) for n in notes)  # what it reads is not flagged
    # the paper's controller reads adapt.*: no such note
    assert not any("does not read" in n for n in qj.config.advice(_base(), tuned_keys=["adapt.gamma_p"]))


def test_the_paper_comparison_refuses_configs_without_its_indices(toys):
    cfg = _base(metrics=["toy_itae", "max_angle"])
    with pytest.raises(qj.ConfigError, match="l2_e, l2_ec, l2_u, pos_rms, pos_rms_total missing"):
        qj.run_paper(cfg, mechanisms=["mit"])
