"""INDI under the geometric outer loop (``controller = "indi"``, ``quadjax/core/_indi.py``)
against references not written from its code:

* a NumPy transcription of the loop (the geometric errors from SciPy's rotations, the finite
  difference, the motor lag solved on paper, the shared first-order filter, the increment),
  step by step on a wandering measured state, with the motor lag on and off and on the
  reduced model (no motors);
* the closed form of a constant body torque in hover: the geometric controller settles with
  the attitude error ``e_R = τ_d / (J k_R)`` (its law ``J (−k_R e_R) + τ_d = 0`` at rest),
  and INDI, which measures the moment it lacks, removes it;
* every vehicle preset flies the paper's circle with the default numbers, both models.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.config import VEHICLES
from quadjax.core import ConfigError, Observation
from quadjax.core._dynamics import euler_rates
from quadjax.core._l1 import _deliverable
from quadjax.core._trajectory import TrajectoryPoint

jax.config.update("jax_enable_x64", True)


def _matrix(ang):
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("ZYX", [ang[2], ang[1], ang[0]]).as_matrix()


def _vee(S):
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


class NumpyINDI:
    """The INDI loop in plain NumPy, one call per control step."""

    def __init__(self, m, J, g, kp, kd, kR, kW, cutoff, tau_m, dt):
        self.m, self.J, self.g = m, np.asarray(J), g
        self.kp, self.kd, self.kR, self.kW = np.asarray(kp), np.asarray(kd), kR, kW
        self.a = np.exp(-cutoff * dt)  # y(t + dt) = a y + (1 − a) x for a held input x
        self.tau_m, self.dt = tau_m, dt
        self.k = 0
        self.tau = np.zeros(3)

    def step(self, pos, vel, ang, w, dpos, dvel, dacc, yaw):
        J, dt = self.J, self.dt
        F = self.m * (-self.kp * (pos - dpos) - self.kd * (vel - dvel) + dacc + np.array([0.0, 0.0, self.g]))
        R = _matrix(ang)
        f = F @ R[:, 2]
        b3 = F / np.linalg.norm(F)
        b2 = np.cross(b3, [np.cos(yaw), np.sin(yaw), 0.0])
        b2 /= np.linalg.norm(b2)
        Rd = np.column_stack([np.cross(b2, b3), b2, b3])
        eR = 0.5 * _vee(Rd.T @ R - R.T @ Rd)
        alpha = -self.kR * eR - self.kW * w
        if self.k == 0:
            self.w_prev, self.dw_f, self.tau_f, self.motor = w.copy(), np.zeros(3), np.zeros(3), np.zeros(3)
            delivered = np.zeros(3)
        else:
            # the rotors move from `motor` towards the last command `tau`: m(t) = tau + (m0 − tau) e^{−t/τm}
            if self.tau_m > 0:
                ts = np.linspace(0.0, dt, 2001)  # the mean over the step by the trapezoid rule
                path = self.tau[:, None] + (self.motor - self.tau)[:, None] * np.exp(-ts / self.tau_m)[None, :]
                delivered = np.array([np.trapezoid(p, ts) / dt for p in path])
                self.motor = path[:, -1]
            else:
                delivered = self.tau.copy()
                self.motor = self.tau.copy()
        dw = (w - self.w_prev) / dt
        self.dw_f = self.a * self.dw_f + (1 - self.a) * dw
        self.tau_f = self.a * self.tau_f + (1 - self.a) * delivered
        self.tau = self.tau_f + J * (alpha - self.dw_f)
        self.w_prev = w.copy()
        self.k += 1
        return f, self.tau.copy()


@pytest.mark.parametrize(
    ("name", "model", "tau_m"), [("bresciani2008", "full", 0.0), ("crazyflie2", "full", 0.072), ("os4", "reduced", 0.0)]
)
def test_indi_matches_a_numpy_loop(name, model, tau_m):
    cfg = qj.paper().with_vehicle(name).set("model", model).set("controller", "indi").set("quad.tau_m", tau_m)
    q, ctl = cfg.quad, cfg.controller
    J = np.array([float(q.ix), float(q.iy), float(q.iz)])
    dt = 1e-3
    lagged = model == "full" and tau_m > 0
    ref = NumpyINDI(
        float(q.mass),
        J,
        float(q.g),
        np.asarray(ctl.kp_pos),
        np.asarray(ctl.kd_pos),
        float(ctl.kp_att),
        float(ctl.kd_att),
        float(ctl.cutoff),
        tau_m if lagged else 0.0,
        dt,
    )
    update = jax.jit(lambda s, obs, tp, k: ctl.update(cfg, s, obs, tp, k, dt))
    state = ctl.init(cfg, jnp.zeros(3))
    rng = np.random.default_rng(11)
    # near hover, so that no rotor limit binds (the yaw moment is the first to)
    pos, vel, ang, rate = rng.normal(0, 0.05, 3), rng.normal(0, 0.05, 3), rng.uniform(-0.03, 0.03, 3), np.zeros(3)
    dpos, dvel, dacc, yaw = np.zeros(3), np.zeros(3), np.zeros(3), ang[2] + 0.01
    hover = float(q.mass) * float(q.g)
    tau_d = J * rng.normal(0, 5.0, 3)  # an unknown moment, so the increment has work to do
    tau = np.zeros(3)
    for k in range(150):
        # a crude rotational plant driven by the NumPy loop's command, so that the measured
        # rates answer the commands (open loop, the increment would wind up); the position wanders
        vel, rate = vel + rng.normal(0, 0.01, 3), rate + dt * (tau + tau_d) / J + rng.normal(0, 0.002, 3)
        pos, ang = pos + vel * dt, ang + rate * dt
        f, tau = ref.step(pos, vel, ang, rate, dpos, dvel, dacc, yaw)
        obs = Observation(
            *(jnp.asarray(x) for x in (pos, vel, ang, rate)), euler_rates(jnp.asarray(ang), jnp.asarray(rate))
        )
        tp = TrajectoryPoint(jnp.asarray(dpos), jnp.asarray(dvel), jnp.asarray(dacc), jnp.asarray(yaw))
        cmd, state, _ = update(state, obs, tp, jnp.asarray(k))
        np.testing.assert_allclose(float(cmd.thrust), f, rtol=1e-12, err_msg=f"step {k}")
        np.testing.assert_allclose(np.asarray(cmd.accel) * J, tau, rtol=0, atol=1e-9 * np.abs(tau).max(), err_msg=k)
        if model == "full":  # the NumPy loop has no rotor limits: none may bind here
            wrench = jnp.concatenate([cmd.thrust[None], cmd.accel * jnp.asarray(J)])
            np.testing.assert_allclose(np.asarray(_deliverable(cfg, wrench)), np.asarray(wrench), rtol=1e-9)
            assert 0.5 * hover < f < 1.5 * hover
    # the increment was not idle: the filtered acceleration and moment carry weight
    assert np.abs(ref.tau_f).max() > 0.1 * np.abs(ref.tau).max()
    assert np.abs(J * ref.dw_f).max() > 0.01 * np.abs(ref.tau).max()


def test_the_motor_mean_is_the_numpy_integral():
    """The JAX loop's mean lag factor against a quadrature of ``e^{−t/τ_m}``."""
    from quadjax.core._indi import mean_lag_factor

    q = qj.paper().with_vehicle("crazyflie2").quad
    dt = 1e-3
    ts = np.linspace(0.0, dt, 20001)
    want = np.trapezoid(np.exp(-ts / float(q.tau_m)), ts) / dt
    np.testing.assert_allclose(float(mean_lag_factor(q, dt)), want, rtol=1e-9)
    assert float(mean_lag_factor(qj.paper().quad, dt)) == 0.0  # no lag


def _e_R(ang, ang_c):
    R, Rd = _matrix(ang), _matrix(ang_c)
    return 0.5 * _vee(Rd.T @ R - R.T @ Rd)


@pytest.fixture(scope="module", params=["bresciani2008", "crazyflie2"])
def torqued(request):
    """Hover for 8 s (full model) with a constant body torque the controllers do not know,
    sized for an expected geometric offset of (0.02, −0.015, 0.01) rad."""
    cfg = qj.paper().with_vehicle(request.param).set("model", "full").set("trajectory", "hover")
    cfg = cfg.set("sim.duration", 8.0).set("trajectory.yaw", 0.0)
    cfg = cfg.set("trajectory.position", np.asarray(cfg.init.position))
    q = cfg.quad
    J = np.array([float(q.ix), float(q.iy), float(q.iz)])
    k_R = float(cfg.set("controller", "geometric").controller.kp_att)
    tau_d = np.array([0.02, -0.015, 0.01]) * J * k_R
    cfg = cfg.set("disturbance", "constant").set("disturbance.torque", tau_d)
    offsets = {}
    for c in ("geometric", "indi"):
        r = qj.simulate(cfg.set("controller", c))
        assert bool(r.metrics.ok), c
        offsets[c] = _e_R(np.asarray(r.log.angles[-1]), np.asarray(r.log.angles_command[-1]))
    return tau_d / (J * k_R), offsets


def test_geometric_settles_with_the_closed_form_attitude_error(torqued):
    expected, offsets = torqued
    np.testing.assert_allclose(offsets["geometric"], expected, rtol=1e-3)


def test_indi_removes_the_attitude_error(torqued):
    expected, offsets = torqued
    assert np.all(np.abs(offsets["indi"]) < 0.01 * np.abs(offsets["geometric"])), offsets


@pytest.fixture(scope="module")
def flights():
    out = {}
    for model in ("reduced", "full"):
        for name in VEHICLES:
            cfg = qj.paper().with_vehicle(name).set("model", model).set("controller", "indi")
            out[name, model] = qj.simulate(cfg.set("sim.duration", 6.0).set("sim.t0", 3.0), log=False).metrics
    return out


@pytest.mark.parametrize("model", ["reduced", "full"])
@pytest.mark.parametrize("name", sorted(VEHICLES))
def test_indi_flies_every_preset(flights, name, model):
    """As the geometric baseline's test: healthy, and the position RMS over [3, 6] s below
    5 cm (2.5 % of the circle's radius)."""
    m = flights[name, model]
    assert bool(m.ok), (name, model, int(m.fail_reason), float(m.fail_time))
    assert float(m.pos_rms_total) < 0.05, float(m.pos_rms_total)


@pytest.mark.parametrize("value", [0.0, -1.0])
def test_a_non_positive_cutoff_is_refused(value):
    cfg = qj.paper().set("controller", "indi")
    with pytest.raises(ConfigError, match="cutoff") as e:
        cfg.set("controller.cutoff", value)  # refused where it is set, before anything compiles
    assert "\n" not in str(e.value)
