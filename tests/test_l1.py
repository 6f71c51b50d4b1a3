"""The L1 adaptive augmentation of geometric control (``controller = "l1_geometric"``,
``quadjax/core/_l1.py``) against references not written from its code:

* a NumPy L1 loop in the matrix form of the L1Quad paper (Wu et al. 2023: ``B̄ = [g g⊥]``
  solved with ``np.linalg.solve``, ``Φ = A⁻¹(e^{AT} − I)`` from SciPy's ``expm``), on the
  baseline thrust and moment of rotorpy's ``SE3Control`` (independent code);
* the closed form of a payload in hover: the geometric controller, which uses the nominal
  mass, settles ``Δm g / (m kp_z)`` low, and the L1 loop estimates the missing thrust
  ``σ_m = −Δm g`` and removes the offset;
* every vehicle preset flies the paper's circle with the default numbers, both models.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _rotorpy import rotorpy_params  # tests/_rotorpy.py: the mapping

import quadjax as qj
from quadjax.config import VEHICLES
from quadjax.core import ConfigError, Observation
from quadjax.core._dynamics import euler_rates
from quadjax.core._l1 import _deliverable
from quadjax.core._trajectory import TrajectoryPoint

jax.config.update("jax_enable_x64", True)


def _quat(ang):
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("ZYX", [ang[2], ang[1], ang[0]]).as_quat()


def _matrix(ang):
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("ZYX", [ang[2], ang[1], ang[0]]).as_matrix()


class NumpyL1:
    """The L1 loop, matrix form (one step per control step, sampling time ``T = dt``)."""

    def __init__(self, m, J, g, a_v, a_w, cut, tau_m, dt):
        self.m, self.J, self.g, self.dt, self.tau_m = m, np.diag(J), g, dt, tau_m
        self.A = np.diag([-a_v] * 3 + [-a_w] * 3)
        self.cut = np.asarray(cut)  # (thrust, moment 1, moment 2)
        self.k = 0

    def B(self, R):
        B = np.zeros((6, 6))
        B[:3, 0] = R[:, 2] / self.m
        B[3:, 1:4] = np.linalg.inv(self.J)
        B[:3, 4] = R[:, 0] / self.m
        B[:3, 5] = R[:, 1] / self.m
        return B

    def step(self, R, v, w, u_b):
        from scipy.linalg import expm

        z = np.concatenate([v, w])
        if self.k == 0:
            self.z_hat, self.z, self.R, self.sigma = z.copy(), z.copy(), R, np.zeros(6)
            self.f1, self.f2, self.u_ad = np.zeros(4), np.zeros(4), np.zeros(4)
            self.u_lag = u_b.copy()
        else:
            Jm, wp = self.J, self.z[3:]
            f = np.concatenate([-self.g * np.array([0.0, 0.0, 1.0]), -np.linalg.solve(Jm, np.cross(wp, Jm @ wp))])
            inp = np.concatenate([self.u_lag + self.sigma[:4], self.sigma[4:]])
            self.z_hat = self.z_hat + (f + self.B(self.R) @ inp + self.A @ (self.z_hat - self.z)) * self.dt
            eAT = expm(self.A * self.dt)
            Phi = np.linalg.solve(self.A, eAT - np.eye(6))
            mu = eAT @ (self.z_hat - z)
            self.sigma = -np.linalg.solve(self.B(R), np.linalg.solve(Phi, mu))
            e1 = np.exp(-self.cut[[0, 1, 1, 1]] * self.dt)
            self.f1 = e1 * self.f1 + (1 - e1) * self.sigma[:4]
            e2 = np.exp(-self.cut[2] * self.dt)
            self.f2[1:] = e2 * self.f2[1:] + (1 - e2) * self.f1[1:]
            self.u_ad = -np.concatenate([self.f1[:1], self.f2[1:]])
            total = u_b + self.u_ad
            lag = np.exp(-self.dt / self.tau_m) if self.tau_m > 0 else 0.0
            self.u_lag = total + lag * (self.u_lag - total)
            self.z, self.R = z, R
        self.k += 1
        return u_b + self.u_ad


@pytest.mark.parametrize(("name", "tau_m"), [("bresciani2008", 0.0), ("crazyflie2", 0.072)])
def test_l1_matches_the_matrix_form_on_rotorpys_baseline(name, tau_m):
    qc = pytest.importorskip("rotorpy.controllers.quadrotor_control", reason="rotorpy is in the test extra")
    cfg = qj.paper().with_vehicle(name).set("controller", "l1_geometric").set("quad.tau_m", tau_m)
    q, ctl = cfg.quad, cfg.controller
    base = qc.SE3Control(rotorpy_params(q, tau_m=0.05, kp_att=float(ctl.kp_att), kd_att=float(ctl.kd_att)))
    J = np.array([float(q.ix), float(q.iy), float(q.iz)])
    dt = 1e-3
    ref = NumpyL1(
        float(q.mass),
        J,
        float(q.g),
        float(ctl.predictor_rate_v),
        float(ctl.predictor_rate_w),
        [float(ctl.cutoff_thrust), float(ctl.cutoff_moment), float(ctl.cutoff_moment2)],
        tau_m,
        dt,
    )
    update = jax.jit(lambda s, obs, tp, k: ctl.update(cfg, s, obs, tp, k, dt))
    state = ctl.init(cfg, jnp.zeros(3))
    rng = np.random.default_rng(7)
    pos, vel, ang, rate = rng.normal(0, 0.3, 3), rng.normal(0, 0.3, 3), rng.uniform(-0.2, 0.2, 3), rng.normal(0, 0.3, 3)
    dpos, dvel, yaw = np.zeros(3), np.zeros(3), 0.3
    for k in range(60):  # a slowly wandering measured state (the controller is open loop here)
        vel, rate = vel + rng.normal(0, 0.02, 3), rate + rng.normal(0, 0.05, 3)
        pos, ang = pos + vel * dt, ang + rate * dt
        out = base.update(
            0.0,
            {"x": pos, "v": vel, "q": _quat(ang), "w": rate},
            {"x": dpos, "x_dot": dvel, "x_ddot": np.zeros(3), "yaw": yaw, "yaw_dot": 0.0},
        )
        u_b = np.concatenate([[out["cmd_thrust"]], out["cmd_moment"]])
        want = ref.step(_matrix(ang), vel, rate, u_b)
        obs = Observation(
            *(jnp.asarray(x) for x in (pos, vel, ang, rate)), euler_rates(jnp.asarray(ang), jnp.asarray(rate))
        )
        tp = TrajectoryPoint(jnp.asarray(dpos), jnp.asarray(dvel), jnp.zeros(3), jnp.asarray(yaw))
        cmd, state, _ = update(state, obs, tp, jnp.asarray(k))
        got = np.concatenate([[float(cmd.thrust)], np.asarray(cmd.accel) * J])
        np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-10 * np.abs(want).max(), err_msg=f"step {k}")
    assert np.abs(ref.u_ad).max() > 1e-6 * np.abs(u_b).max()  # the augmentation was not idle


def test_the_deliverable_wrench_is_the_wrench_when_no_rotor_saturates():
    cfg = qj.paper().with_vehicle("crazyflie2").set("model", "full").set("controller", "l1_geometric")
    q = cfg.quad
    hover = float(q.mass) * float(q.g)
    wrench = jnp.array([hover, 1e-5, -2e-5, 1e-6])
    np.testing.assert_allclose(np.asarray(_deliverable(cfg, wrench)), np.asarray(wrench), rtol=1e-12, atol=1e-18)
    # far above the rotors' limit the deliverable thrust is the thrust of every rotor at it
    w_max_sq = float(qj.core._vehicle.max_rotor_speed_sq(q))
    big = _deliverable(cfg, jnp.array([100 * hover, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(float(big[0]), 4 * float(q.b) * w_max_sq, rtol=1e-12)


@pytest.fixture(scope="module")
def payload():
    """Hover at 1 m for 8 s on the paper vehicle (full model, no motor lag) with the plant
    30 % heavier than the controllers' nominal mass."""
    cfg = qj.paper().set("model", "full").set("trajectory", "hover").set("sim.duration", 8.0).set("trajectory.yaw", 0.0)
    cfg = cfg.set("trajectory.position", np.asarray(cfg.init.position)).set("plant.mass", 1.3 * float(cfg.quad.mass))
    return cfg, {c: qj.simulate(cfg.set("controller", c), log=False) for c in ("geometric", "l1_geometric")}


def test_geometric_settles_low_by_the_closed_form(payload):
    cfg, runs = payload
    q = cfg.quad
    dm = float(cfg.plant.mass) - float(q.mass)
    expected = -dm * float(q.g) / (float(q.mass) * float(cfg.set("controller", "geometric").controller.kp_pos[2]))
    ez = float(runs["geometric"].final.plant.pos[2]) - float(cfg.trajectory.position[2])
    np.testing.assert_allclose(ez, expected, rtol=1e-3)


def test_l1_estimates_the_missing_thrust_and_removes_the_offset(payload):
    cfg, runs = payload
    q = cfg.quad
    dm = float(cfg.plant.mass) - float(q.mass)
    r = runs["l1_geometric"]
    ez = float(r.final.plant.pos[2]) - float(cfg.trajectory.position[2])
    geo = float(dm * float(q.g) / (float(q.mass) * float(cfg.set("controller", "geometric").controller.kp_pos[2])))
    assert abs(ez) < 0.01 * geo, (ez, geo)
    np.testing.assert_allclose(float(r.final.controller.sigma_m[0]), -dm * float(q.g), rtol=0.01)
    np.testing.assert_allclose(float(r.final.controller.u_ad[0]), dm * float(q.g), rtol=0.01)


@pytest.fixture(scope="module")
def flights():
    out = {}
    for model in ("reduced", "full"):
        for name in VEHICLES:
            cfg = qj.paper().with_vehicle(name).set("model", model).set("controller", "l1_geometric")
            out[name, model] = qj.simulate(cfg.set("sim.duration", 6.0).set("sim.t0", 3.0), log=False).metrics
    return out


@pytest.mark.parametrize("model", ["reduced", "full"])
@pytest.mark.parametrize("name", sorted(VEHICLES))
def test_l1_flies_every_preset(flights, name, model):
    """As the geometric baseline's test: healthy, and the position RMS over [3, 6] s below
    5 cm (2.5 % of the circle's radius)."""
    m = flights[name, model]
    assert bool(m.ok), (name, model, int(m.fail_reason), float(m.fail_time))
    assert float(m.pos_rms_total) < 0.05, float(m.pos_rms_total)


@pytest.mark.parametrize("key", ["controller.cutoff_thrust", "controller.predictor_rate_v"])
def test_a_non_positive_l1_number_is_refused(key):
    cfg = qj.paper().set("controller", "l1_geometric")
    with pytest.raises(ConfigError, match=key.split(".")[1]) as e:
        cfg.set(key, -1.0)  # refused where it is set, before anything compiles
    assert "\n" not in str(e.value)
