"""Baseline controllers against independent references (``docs/model.md``, "Baseline
controllers").

``geometric`` against rotorpy's ``SE3Control`` (spencerfolk/rotorpy, written independently;
the ``test`` extra installs it): the same thrust and moment at random states, for every
vehicle preset; and every preset flies the paper's circle with it, with both models.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _rotorpy import rotorpy_params  # tests/_rotorpy.py: the mapping

import quadjax as qj
from quadjax.config import VEHICLES
from quadjax.core import Command, Observation
from quadjax.core._dynamics import euler_rates, rotation
from quadjax.core._trajectory import TrajectoryPoint

jax.config.update("jax_enable_x64", True)

PRESETS = sorted(VEHICLES)


def _quat(ang):
    """[i, j, k, w] of Rz(ψ) Ry(θ) Rx(φ), from SciPy (independent of quadjax's rotation)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("ZYX", [ang[2], ang[1], ang[0]]).as_quat()


@pytest.mark.parametrize("name", PRESETS)
def test_geometric_matches_rotorpy_se3control(name):
    qc = pytest.importorskip("rotorpy.controllers.quadrotor_control", reason="rotorpy is in the test extra")
    cfg = qj.paper().with_vehicle(name).set("controller", "geometric")
    q, ctl = cfg.quad, cfg.controller
    params = rotorpy_params(q, tau_m=0.05, kp_att=float(ctl.kp_att), kd_att=float(ctl.kd_att))
    theirs = qc.SE3Control(params)
    assert np.allclose(theirs.kp_pos, np.asarray(ctl.kp_pos)) and np.allclose(theirs.kd_pos, np.asarray(ctl.kd_pos))
    rng = np.random.default_rng(3)
    J = np.array([float(q.ix), float(q.iy), float(q.iz)])
    for _ in range(10):
        pos, vel = rng.normal(0, 1, 3), rng.normal(0, 1, 3)
        ang, rate = rng.uniform(-0.7, 0.7, 3), rng.normal(0, 1.5, 3)
        dpos, dvel, dacc, yaw = rng.normal(0, 1, 3), rng.normal(0, 1, 3), rng.normal(0, 2, 3), rng.uniform(-3, 3)
        obs = Observation(
            *(jnp.asarray(x) for x in (pos, vel, ang, rate)), euler_rates(jnp.asarray(ang), jnp.asarray(rate))
        )
        tp = TrajectoryPoint(jnp.asarray(dpos), jnp.asarray(dvel), jnp.asarray(dacc), jnp.asarray(yaw))
        cmd, _, shown = ctl.update(cfg, ctl.init(cfg, jnp.zeros(3)), obs, tp, 0, 1e-3)
        assert isinstance(cmd, Command)
        ref = theirs.update(
            0.0,
            {"x": pos, "v": vel, "q": _quat(ang), "w": rate},
            {"x": dpos, "x_dot": dvel, "x_ddot": dacc, "yaw": yaw, "yaw_dot": 0.0},
        )
        np.testing.assert_allclose(float(cmd.thrust), ref["cmd_thrust"], rtol=1e-12)
        np.testing.assert_allclose(np.asarray(cmd.accel) * J, ref["cmd_moment"], rtol=1e-10, atol=1e-14)
        # the logged command attitude is rotorpy's commanded attitude
        from scipy.spatial.transform import Rotation

        np.testing.assert_allclose(
            np.asarray(rotation(shown.angles_command)), Rotation.from_quat(ref["cmd_q"]).as_matrix(), atol=1e-12
        )


@pytest.fixture(scope="module")
def flights():
    out = {}
    for model in ("reduced", "full"):
        for name in VEHICLES:
            cfg = qj.paper().with_vehicle(name).set("model", model).set("controller", "geometric")
            out[name, model] = qj.simulate(cfg.set("sim.duration", 6.0).set("sim.t0", 3.0), log=False).metrics
    return out


@pytest.mark.parametrize("model", ["reduced", "full"])
@pytest.mark.parametrize("name", PRESETS)
def test_geometric_flies_every_preset(flights, name, model):
    """Healthy (no divergence, no rotor held clipped) and on the circle once the 2 m initial
    error is gone: the position RMS over [3, 6] s below 5 cm (2.5 % of the radius)."""
    m = flights[name, model]
    assert bool(m.ok), (name, model, int(m.fail_reason), float(m.fail_time))
    assert float(m.pos_rms_total) < 0.05, float(m.pos_rms_total)


def test_a_thrust_command_reaches_the_mixer():
    """Command.thrust replaces the full model's altitude loop: hovering at the start point
    with the geometric controller, the rotors spin at the hover speed (T = m g)."""
    cfg = (
        qj.paper()
        .set("model", "full")
        .set("controller", "geometric")
        .set("trajectory", "hover")
        .set("sim.duration", 0.05)
    )
    cfg = cfg.set("trajectory.position", np.asarray(cfg.init.position)).set("trajectory.yaw", 0.0)
    r = qj.simulate(cfg, dtype=jnp.float64)
    w = np.asarray(r.log.rotor_speeds)
    np.testing.assert_allclose(w, float(qj.core.hover_speed(cfg.quad)), rtol=1e-9)
