"""The cascaded PID baseline (``controller = "pid"``, ``FirmwarePID``; ``docs/model.md``,
"Baseline controllers") against the Crazyflie firmware it transcribes.

* a NumPy transcription of the firmware's cascade in the firmware's own units (degrees,
  deg/s, PWM, int16 control; bitcraze/crazyflie-firmware ``src/utils/src/pid.c``,
  ``position_controller_pid.c``, ``attitude_pid_controller.c``, ``controller_pid.c`` and
  ``powerDistributionLegacy``), written from the C code, turned into SI only at the end
  through the motors (the linear PWM-to-thrust map through hover and the Crazyflie's rotor
  positions and spin directions of ``powerDistributionForceTorque``): the same thrust and
  angular acceleration over a sequence of steps, integrators, clamps and yaw wrap included;
* closed forms: the anti-windup clamp (a constant error saturates the integral after exactly
  ``iLimit/(e dt)`` steps) and, over the circle, the outer loops' steady tracking error;
* every vehicle preset flies the paper's circle with it, both models;
* a negative gain or limit is a one-line ``ConfigError`` before anything compiles.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax import ConfigError, load_config
from quadjax.config import VEHICLES
from quadjax.core import Observation
from quadjax.core._baselines import pid_step
from quadjax.core._trajectory import TrajectoryPoint

jax.config.update("jax_enable_x64", True)

PRESETS = sorted(VEHICLES)


# -- the firmware, transcribed from its C sources (its units) -------------------------------------
class FwPid:
    """pid.c: PidObject with pidUpdate (kff = 0, no D filter) and pidReset."""

    def __init__(self, kp, ki, kd, dt, i_limit=5000.0, output_limit=0.0):  # DEFAULT_PID_INTEGRATION_LIMIT
        self.kp, self.ki, self.kd, self.dt = kp, ki, kd, dt
        self.iLimit, self.outputLimit = i_limit, output_limit
        self.integ, self.prevMeasured, self.desired = 0.0, 0.0, 0.0

    def reset(self, actual):
        self.integ, self.prevMeasured = 0.0, actual

    def update(self, measured, is_yaw=False):
        error = self.desired - measured
        if is_yaw:
            if error > 180.0:
                error -= 360.0
            elif error < -180.0:
                error += 360.0
        output = self.kp * error
        delta = -(measured - self.prevMeasured)
        if is_yaw:
            if delta > 180.0:
                delta -= 360.0
            elif delta < -180.0:
                delta += 360.0
        output += self.kd * (delta / self.dt)
        self.integ += error * self.dt
        if self.iLimit != 0:
            self.integ = min(max(self.integ, -self.iLimit), self.iLimit)
        output += self.ki * self.integ
        if self.outputLimit != 0:
            output = min(max(output, -self.outputLimit), self.outputLimit)
        self.prevMeasured = measured
        return output


def _clip(x, lo, hi):
    return min(max(x, lo), hi)


class Firmware:
    """controller_pid.c with platform_defaults_cf2.h's gains; every PID at one ``dt``."""

    def __init__(self, dt, rate_kd=2.5):
        P = lambda *a, **k: FwPid(*a, dt=dt, **k)  # noqa: E731
        self.pX, self.pY, self.pZ = P(2.0, 0.0, 0.0), P(2.0, 0.0, 0.0), P(2.0, 0.5, 0.0)
        self.pVX, self.pVY, self.pVZ = P(25.0, 1.0, 0.0), P(25.0, 1.0, 0.0), P(25.0, 15.0, 0.0)
        self.pRoll = P(6.0, 3.0, 0.0, i_limit=20.0)
        self.pPitch = P(6.0, 3.0, 0.0, i_limit=20.0)
        self.pYaw = P(6.0, 1.0, 0.35, i_limit=360.0)
        self.pRollRate = P(250.0, 500.0, rate_kd, i_limit=33.3)
        self.pPitchRate = P(250.0, 500.0, rate_kd, i_limit=33.3)
        self.pYawRate = P(120.0, 16.7, 0.0, i_limit=166.7)
        self.first = True

    def step(self, pos, vel, att, gyro, sp_pos, sp_vel, sp_yaw, vel_ff=1.0):
        """att: the firmware's (roll, pitch, yaw) [deg]; gyro [deg/s]; returns (thrust PWM,
        control roll, pitch, yaw) as control_t holds them (before the int16/uint16 casts)."""
        if self.first:  # controllerPidReinitialize at the first tick (mode change)
            for p, a in ((self.pX, pos[0]), (self.pY, pos[1]), (self.pZ, pos[2])):
                p.reset(a)
            for p, a in ((self.pRoll, att[0]), (self.pPitch, att[1]), (self.pYaw, att[2])):
                p.reset(a)
            self.first = False
        # positionController (setpoint modeAbs), then velocityController
        self.pX.outputLimit = self.pY.outputLimit = 1.0 * 1.10
        self.pZ.outputLimit = max(1.0, 0.5) * 1.10
        cy, sy = math.cos(math.radians(att[2])), math.sin(math.radians(att[2]))
        setp_bx = sp_pos[0] * cy + sp_pos[1] * sy
        setp_by = -sp_pos[0] * sy + sp_pos[1] * cy
        bx = pos[0] * cy + pos[1] * sy
        by = -pos[0] * sy + pos[1] * cy
        self.pX.desired, self.pY.desired, self.pZ.desired = setp_bx, setp_by, sp_pos[2]
        vx = self.pX.update(bx)
        vy = self.pY.update(by)
        vz = self.pZ.update(pos[2])
        # quadjax's addition (vel_ff): the trajectory's velocity, in the same heading frame
        vx += vel_ff * (sp_vel[0] * cy + sp_vel[1] * sy)
        vy += vel_ff * (-sp_vel[0] * sy + sp_vel[1] * cy)
        vz += vel_ff * sp_vel[2]
        rLimit = pLimit = 20.0
        self.pVX.outputLimit = pLimit * 1.10
        self.pVY.outputLimit = rLimit * 1.10
        self.pVZ.outputLimit = (65535 // 2) / 1000.0
        bvx = vel[0] * cy + vel[1] * sy
        bvy = -vel[0] * sy + vel[1] * cy
        self.pVX.desired, self.pVY.desired, self.pVZ.desired = vx, vy, vz
        pitch = _clip(-self.pVX.update(bvx), -pLimit, pLimit)
        roll = _clip(-self.pVY.update(bvy), -rLimit, rLimit)
        thrust = self.pVZ.update(vel[2]) * 1000.0 + 36000.0
        thrust = max(thrust, 20000.0)
        thrust = _clip(thrust, 0.0, 65535.0)
        # attitudeControllerCorrectAttitudePID, then the rate PID (with -gyro.y)
        self.pRoll.desired, self.pPitch.desired, self.pYaw.desired = roll, pitch, sp_yaw
        r_roll = self.pRoll.update(att[0])
        r_pitch = self.pPitch.update(att[1])
        r_yaw = self.pYaw.update(att[2], True)
        self.pRollRate.desired, self.pPitchRate.desired, self.pYawRate.desired = r_roll, r_pitch, r_yaw
        sat = lambda x: _clip(x, -32767.0, 32767.0)  # noqa: E731  saturateSignedInt16
        c_roll = sat(self.pRollRate.update(gyro[0]))
        c_pitch = sat(self.pPitchRate.update(-gyro[1]))
        c_yaw = -sat(self.pYawRate.update(gyro[2]))  # control->yaw = -control->yaw
        return thrust, c_roll, c_pitch, c_yaw


def motors_to_si(q, thrust, c_roll, c_pitch, c_yaw):
    """powerDistributionLegacy, each motor's thrust linear in PWM through hover
    (m g/4 at thrustBase 36000), and the forces' torques on the Crazyflie's geometry
    (powerDistributionForceTorque: M1 front right, M2 back right, M3 back left, M4 front
    left; M1, M3 react -z): (collective thrust [N], body angular acceleration [rad/s²])."""
    r, p = c_roll / 2.0, c_pitch / 2.0
    pwm = np.array([thrust - r + p + c_yaw, thrust - r - p - c_yaw, thrust + r - p + c_yaw, thrust + r + p - c_yaw])
    m, g, arm = float(q.mass), float(q.g), float(q.arm)
    f = pwm * m * g / (4.0 * 36000.0)
    a = arm / math.sqrt(2.0)
    x = np.array([a, -a, -a, a])
    y = np.array([-a, -a, a, a])
    spin = np.array([-1.0, 1.0, -1.0, 1.0])
    kappa = float(q.d) / float(q.b)
    torque = np.array([np.sum(y * f), -np.sum(x * f), kappa * np.sum(spin * f)])
    return float(np.sum(f)), torque / np.array([float(q.ix), float(q.iy), float(q.iz)])


def _cf_cfg(**sets):
    cfg = qj.paper().with_vehicle("crazyflie2").set("controller", "pid")
    for k, v in sets.items():
        cfg = cfg.set("controller." + k, v)
    return cfg


def test_matches_a_transcription_of_the_firmware():
    """200 steps of varying states around the setpoint (position errors up to the velocity
    limit and beyond, tilts past 20°, yaw across ±180°, rates past the int16 saturation):
    thrust and angular acceleration equal the firmware's, in float64, to 1e-9."""
    dt = 0.01
    # the firmware's rate D, in SI through the same motors (the control-to-acceleration factor)
    q0 = qj.paper().with_vehicle("crazyflie2").quad
    per_unit = np.array([motors_to_si(q0, 36000.0, *np.eye(3)[i])[1][i] for i in range(3)]) * np.array([1, -1, 1])
    rate_kd = np.array([2.5, 2.5, 0.0]) * 180.0 / math.pi * per_unit
    cfg = _cf_cfg(rate_kd=rate_kd)
    ctl, q = cfg.controller, cfg.quad
    fw = Firmware(dt)
    state = ctl.init(cfg, jnp.zeros(3))
    update = jax.jit(lambda s, o, t, k: ctl.update(cfg, s, o, t, k, dt))
    rng = np.random.default_rng(7)
    pos, vel = np.array([0.3, -0.2, 0.9]), np.zeros(3)
    ang, rate = np.array([0.05, -0.1, 3.0]), np.zeros(3)
    clipped, crossings, obs_yaw = set(), 0, 0.0
    for k in range(200):
        pos = pos + rng.normal(0, 0.15, 3)
        vel = 0.8 * vel + rng.normal(0, 0.4, 3)
        ang = ang + rng.normal(0, 0.08, 3) + np.array([0.0, 0.0, 0.05])  # yaw drifts across ±180°
        ang[:2] = np.clip(ang[:2], -0.8, 0.8)
        ang[2] = (ang[2] + math.pi) % (2 * math.pi) - math.pi
        crossings += bool(k) and abs(ang[2] - obs_yaw) > math.pi
        obs_yaw = ang[2]
        rate = 0.7 * rate + rng.normal(0, 1.5, 3)
        sp_pos, sp_vel, sp_yaw = np.array([1.0, 0.5, 1.0]), np.array([0.3, -0.2, 0.1]), -3.0
        obs = Observation(*(jnp.asarray(v) for v in (pos, vel, ang, rate)), jnp.asarray(rate))
        tp = TrajectoryPoint(jnp.asarray(sp_pos), jnp.asarray(sp_vel), jnp.zeros(3), jnp.asarray(sp_yaw))
        cmd, state, shown = update(state, obs, tp, k)
        att_fw = np.degrees([ang[0], -ang[1], ang[2]])  # the firmware's legacy pitch sign
        out = fw.step(pos, vel, att_fw, np.degrees(rate), sp_pos, sp_vel, math.degrees(sp_yaw))
        thrust, accel = motors_to_si(q, *out)
        np.testing.assert_allclose(float(cmd.thrust), thrust, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(np.asarray(cmd.accel), accel, rtol=1e-9, atol=1e-9)
        clipped |= {i for i in range(3) if abs(out[1 + i]) == 32767.0}
        if abs(fw.pVX.desired) > 1.1 + 0.3 or abs(fw.pRoll.integ) == 20.0:
            clipped.add("outer")
        if abs(fw.pRollRate.integ) == 33.3:
            clipped.add("rate integral")
    # the clamps did act (else the comparison would not cover them)
    assert {0, 1, "rate integral"} <= clipped, clipped
    assert crossings >= 1  # the measured yaw crossed ±180° (pid.c's isYawAngle wrap of the D term)


def test_the_integral_clamp_closed_form():
    """pid.c's anti-windup: with a constant error e the integral is k e dt until it reaches
    iLimit, after exactly iLimit/(e dt) steps, and stays there; the output is kp e + ki integ."""
    e, dt, n = 0.5, 2.0**-7, 40  # binary fractions: k e dt is exact
    i_limit, kp, ki = n * e * dt, 3.0, 7.0
    integ, prev = jnp.zeros(()), jnp.zeros(())
    for k in range(1, 2 * n):
        out, integ = pid_step(kp, ki, 0.0, i_limit, 0.0, jnp.asarray(e), jnp.zeros(()), integ, prev, dt)
        assert float(integ) == min(k * e * dt, i_limit), k
        assert float(out) == kp * e + ki * min(k * e * dt, i_limit)
        assert (float(integ) == i_limit) == (k >= n)


def test_the_rate_loop_winds_up_no_further_than_its_limit():
    """The whole controller at its setpoint but for a constant body rate ω about x: the
    roll acceleration is −kp ω − ki clip(k ω dt, iLimit) (the D term only at the first step,
    from prevMeasured 0), so it stops growing once the integral meets rate_ilimit."""
    cfg = _cf_cfg(rate_kd=np.array([0.2, 0.0, 0.0]))
    ctl = cfg.controller
    kp, ki, kd, ilim = (float(np.asarray(getattr(ctl, f))[0]) for f in ("rate_kp", "rate_ki", "rate_kd", "rate_ilimit"))
    dt, w = 1e-3, 2.0
    tp = TrajectoryPoint(jnp.array([0.0, 0.0, 1.0]), jnp.zeros(3), jnp.zeros(3), jnp.asarray(0.0))
    obs = Observation(jnp.array([0.0, 0.0, 1.0]), jnp.zeros(3), jnp.zeros(3), jnp.array([w, 0.0, 0.0]), jnp.zeros(3))
    state = ctl.init(cfg, jnp.zeros(3))
    update = jax.jit(lambda s, k: ctl.update(cfg, s, obs, tp, k, dt))
    n_sat = math.ceil(ilim / (w * dt))
    for k in range(n_sat + 20):
        cmd, state, _ = update(state, k)
        expect = -kp * w - ki * min((k + 1) * w * dt, ilim) - (kd * w / dt if k == 0 else 0.0)
        np.testing.assert_allclose(float(cmd.accel[0]), max(expect, -float(ctl.rate_limit[0])), rtol=1e-12)
    assert float(state.integ[3, 0]) == -ilim


def circle_error(ctl, radius, omega, g):
    """Closed form of the outer loops on the circle (ideal attitude, small angles, vel_ff 1):
    per horizontal axis ẍ = g (kv + ki/s)(ẋd + kp (xd − x) − ẋ), so the error is
    R ω² / |−ω² + C(jω)(jω + kp)| with C(s) = g (kv + ki/s)."""
    kp, kv, ki = float(ctl.pos_kp[0]), float(ctl.vel_kp[0]), float(ctl.vel_ki[0])
    s = 1j * omega
    C = g * (kv + ki / s)
    return radius * omega**2 / abs(s**2 + C * (s + kp))


@pytest.fixture(scope="module")
def flights():
    out = {}
    for model in ("reduced", "full"):
        for name in VEHICLES:
            cfg = qj.paper().with_vehicle(name).set("model", model).set("controller", "pid")
            out[name, model] = (cfg, qj.simulate(cfg.set("sim.duration", 6.0).set("sim.t0", 3.0), log=False).metrics)
    return out


@pytest.mark.parametrize("model", ["reduced", "full"])
@pytest.mark.parametrize("name", PRESETS)
def test_pid_flies_every_preset(flights, name, model):
    """Healthy (no divergence, no rotor held clipped), and once the 2 m initial error is gone
    ([3, 6] s) the position RMS is the outer loops' closed-form circle error (5.8 cm with the
    firmware's gains) within −20 %/+30 % (the inner loops' lag and the motors add a little)."""
    cfg, m = flights[name, model]
    assert bool(m.ok), (name, model, int(m.fail_reason), float(m.fail_time))
    traj = cfg.trajectory
    e_ss = circle_error(cfg.controller, float(traj.radius), float(traj.omega), float(cfg.quad.g))
    assert 0.8 * e_ss < float(m.pos_rms_total) < 1.3 * e_ss, (float(m.pos_rms_total), e_ss)


@pytest.mark.parametrize("key", ["controller.rate_kp", "controller.pos_ilimit", "controller.att_ki[2]"])
def test_a_negative_gain_or_limit_is_named(key):
    with pytest.raises(ConfigError) as info:
        load_config(sets=["controller=pid", f"{key}=-1"])
    msg = str(info.value)
    assert msg.startswith(key + " = "), msg
    assert ">= 0" in msg and "\n" not in msg, msg
