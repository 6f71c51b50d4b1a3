"""Baseline controllers to compare the paper's adaptive laws against (``docs/model.md``,
"Baseline controllers"): ``Geometric`` and ``FirmwarePID``.

``Geometric`` (``controller = "geometric"``): the geometric tracking controller on SE(3)
of Lee, Leok and McClamroch (2010, "Geometric tracking control of a quadrotor UAV on
SE(3)", CDC), in the form and with the gains of rotorpy's ``SE3Control``
(spencerfolk/rotorpy, ``rotorpy/controllers/quadrotor_control.py``)::

    F_des = m (−Kp (x − x_d) − Kd (v − v_d) + a_d + g e3)        thrust  f = F_des · R e3
    b3_d = F_des/|F_des|, b2_d = b3_d × c1(ψ_d) normalised, b1_d = b2_d × b3_d, R_d = [b1_d b2_d b3_d]
    e_R = ½ vee(R_dᵀ R − Rᵀ R_d),  e_Ω = Ω − (0, 0, ψ̇_d)
    M = J (−k_R e_R − k_Ω e_Ω) + Ω × J Ω

It commands the collective thrust (``Command.thrust``) and the body angular acceleration
``M / J`` (``Command.accel``), both with the nominal vehicle ``cfg.quad``.  The gains are
accelerations per unit error, so they do not depend on the vehicle's size.  The position
gains are rotorpy's (``Kp = (6.5, 6.5, 15)``, ``Kd = (4, 4, 9)``).  Its attitude gains
(``kp_att = 310``, ``kd_att = 57``, its default and its Crazyflie's) saturate the rotors of
the PX4 SIH preset (50 ms motor lag, thrust-to-weight 2) on the paper circle's 2 m initial
error (the full-model run diverges at 0.65 s); the defaults here are ``k_R = 150``,
``k_Ω = 30`` (about 12 rad/s, damping ratio 1.2), with which every vehicle preset flies the
paper's circle with both models (``tests/test_baselines.py``).

``FirmwarePID`` (``controller = "pid"``): the cascaded PID of the Crazyflie firmware
(bitcraze/crazyflie-firmware, commit 2a18fc299d7b48cf094d26c38a79f33dec64b5d7, read from
``src/modules/src/controller/controller_pid.c``, ``position_controller_pid.c``,
``attitude_pid_controller.c``, ``src/utils/src/pid.c``, ``src/utils/interface/pid.h``,
``src/platform/interface/platform_defaults_cf2.h``, ``src/modules/src/power_distribution_quadrotor.c``)::

    position PID (x, y in the measured heading's frame, z)  -> velocity setpoint, |.| <= 1.1 m/s
    velocity PID x, y -> pitch, roll setpoints (|.| <= 20 deg);  velocity PID z -> thrust
    attitude PID (roll, pitch, yaw; yaw error wrapped)        -> body-rate setpoint
    body-rate PID                                             -> body angular acceleration

Every stage is pid.c's ``pidUpdate``: ``e = desired − measured``, ``out = kp e + kd
(−Δmeasured/dt) + ki ∫e`` with the integral clamped to ``±iLimit`` (the anti-windup) and the
output to ``±outputLimit`` (0: no clamp, as in the firmware); ``kff`` is 0 in every default
and is left out.  The state (``PIDState``) holds each loop's integral and previous
measurement; at the first step the position and attitude loops' previous measurement is the
measured one (``controllerPidReinitialize``), the velocity and rate loops' 0 (``pidReset``).

Units.  The position loop (m → m/s) and the attitude loop (angle → rate: 1/s, deg/deg) are
SI already; their gains are the firmware's, and the angle integral limits are converted
(20 deg s = 0.349 rad s).  The horizontal velocity loop outputs an angle: 25 deg per m/s =
0.436 rad s/m (``vel_kp``).  The vertical one outputs PWM through ``thrust = 1000 raw +
thrustBase``; with thrustBase = 36000 the hover throttle (the firmware's own assumption) and
the thrust linear in PWM through it, the collective thrust is ``m g (1 + raw 1000/36000)``:
``vz_kp = 25·1000/36000 = 0.694`` and ``vz_ki = 15·1000/36000 = 0.417`` hover thrusts per
m/s and per m, the output limit ``UINT16_MAX/2/1000 · 1000/36000 = 0.910``, the floor
``PID_VEL_THRUST_MIN/36000 = 0.556`` and the ceiling ``65535/36000 = 1.820`` hover thrusts.
The rate loop outputs int16 "control" units that ``powerDistributionLegacy`` adds to the
motors' PWM (roll/pitch ``±control/2`` on each motor, yaw ``±control``).  With the same
linear map, each motor's thrust per PWM is ``k_T = m g/(4·36000)``, and on the crazyflie2
preset (m 0.03 kg, arm 0.043 m, Ixx = Iyy 1.43e-5, Izz 2.89e-5 kg m², torque per thrust
d/b = 0.0339 m) one control unit is an angular acceleration of ``√2 l k_T/Ixx = 8.69e-3``
(roll, pitch) and ``4 k_T (d/b)/Izz = 9.59e-3`` rad/s² (yaw).  The SI rate gains are the
firmware's ``× (180/π) ×`` those: ``rate_kp = 250 → 124.5, 120 → 66.0`` 1/s, ``rate_ki =
500 → 249.0, 16.7 → 9.18`` 1/s², the int16 saturation 32767 → 284.8 and 314.3 rad/s²; the
rate integral limits 33.3/166.7 deg → 0.581/2.909 rad.  Every gain is thus an acceleration
(or angle, or hover-thrust fraction) per unit error, so the Crazyflie's numbers carry over to
the other presets unchanged (as ``Geometric``'s); the thrust uses each vehicle's nominal m g.
Signs follow quadjax's ZYX angles (+pitch accelerates along the heading, +roll towards −y);
the firmware's legacy pitch sign (``attitude->pitch = −PID``, the rate loop's ``−gyro.y``
and the mixer's nose-up ``+pitch``) cancels out.

What differs from the firmware: (1) every loop runs at the control step ``sim.dt`` (the
firmware: rate and attitude 500 Hz, position and velocity 100 Hz); (2) no int16/uint16
truncation of the outputs (one control unit ≈ 0.009 rad/s² on the Crazyflie), only their
saturation; (3) no D-term low-pass filters (their D gains are 0 in the position and velocity
loops, and the attitude filters are off by default); (4) ``vel_ff``: the trajectory's
velocity is added to the position loop's limited output (1 by default; the firmware's
absolute-position mode uses the PID output alone, 0 here, which cannot follow the 1 m/s
paper circle with its 1.1 m/s limit); (5) the rate D gain defaults to 0: the firmware's 2.5
is 1.245 here (``FIRMWARE_RATE_KD``), and a derivative on the measured rate of a lag-free
plant sampled every step, ``ω⁺ = (1 − kp dt − kd) ω + kd ω⁻``, has a root ``|z| ≥ √kd > 1``
(the reduced model and the lag-free presets chatter at the saturation); it is stable behind
a motor lag (the crazyflie2 preset's full model flies with it).  ``tests/test_pid.py``
checks it against a NumPy transcription of the firmware's cascade in its own units.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, NamedTuple

import jax
import jax.numpy as jnp

from ._controllers import Command, Observation, info
from ._dynamics import rotation
from ._fields import Leaf, leaf, pytree_dataclass
from ._registry import register

__all__ = ["Geometric", "FirmwarePID", "euler_of"]

_RP = "rotorpy SE3Control (spencerfolk/rotorpy, rotorpy/controllers/quadrotor_control.py)"


def _unit(v):
    return v / jnp.linalg.norm(v)


def _vee(S):
    return jnp.stack([-S[1, 2], S[0, 2], -S[0, 1]])


def euler_of(R):
    """ZYX Euler angles (roll, pitch, yaw) of ``R = Rz(ψ) Ry(θ) Rx(φ)`` (|θ| < 90°)."""
    return jnp.stack(
        [jnp.arctan2(R[2, 1], R[2, 2]), -jnp.arcsin(jnp.clip(R[2, 0], -1.0, 1.0)), jnp.arctan2(R[1, 0], R[0, 0])]
    )


@register("controller")
@pytree_dataclass
class Geometric:
    """Geometric tracking on SE(3) (Lee, Leok & McClamroch 2010; rotorpy's SE3Control)."""

    name = "geometric"
    label = "geometric SE(3) (Lee 2010)"
    sections: ClassVar[tuple[str, ...]] = ()  # its numbers are its own controller.* leaves
    kp_pos: Leaf = leaf((6.5, 6.5, 15.0), f"position gain Kp ({_RP})", "1/s^2", shape=(3,), check="nonneg")
    kd_pos: Leaf = leaf((4.0, 4.0, 9.0), f"velocity gain Kd ({_RP})", "1/s", shape=(3,), check="nonneg")
    kp_att: Leaf = leaf(150.0, f"attitude gain k_R (choice; {_RP} uses 310, see the module)", "1/s^2", check="nonneg")
    kd_att: Leaf = leaf(30.0, f"body-rate gain k_Omega (choice; {_RP} uses 57)", "1/s", check="nonneg")

    def init(self, cfg, zeros) -> Any:
        return ()

    def update(self, cfg, state, obs: Observation, tp, k, dt):
        q = cfg.quad
        thrust, R_d, e_R, e_w = self.errors(cfg, obs, tp)
        w = obs.rate
        J = jnp.stack([q.ix, q.iy, q.iz])
        moment = J * (-self.kp_att * e_R - self.kd_att * e_w) + jnp.cross(w, J * w)
        return Command(moment / J, thrust), state, info(euler_of(R_d))

    def errors(self, cfg, obs: Observation, tp):
        """The outer loop and the attitude errors: ``(f, R_d, e_R, e_Ω)`` (thrust [N], the
        desired attitude, ``½ vee(R_dᵀ R − Rᵀ R_d)``, ``Ω − Ω_d``), with the nominal vehicle."""
        q = cfg.quad
        m, g = q.mass, q.g
        e3 = jnp.array([0.0, 0.0, 1.0], dtype=obs.pos.dtype)
        f_des = m * (-self.kp_pos * (obs.pos - tp.pos) - self.kd_pos * (obs.vel - tp.vel) + tp.acc + g * e3)
        R = rotation(obs.ang)
        thrust = jnp.dot(f_des, R[:, 2])
        b3 = _unit(f_des)
        c1 = jnp.stack([jnp.cos(tp.yaw), jnp.sin(tp.yaw), jnp.zeros_like(tp.yaw)])
        b2 = _unit(jnp.cross(b3, c1))
        b1 = jnp.cross(b2, b3)
        R_d = jnp.stack([b1, b2, b3], axis=1)
        e_R = _vee(0.5 * (R_d.T @ R - R.T @ R_d))
        w = obs.rate  # body rates (the reduced model's Euler rates are its body rates)
        e_w = w  # desired rates 0, as rotorpy's with yaw_dot = 0 (the built-in trajectories hold their yaw)
        return thrust, R_d, e_R, e_w


# -- cascaded PID of the Crazyflie firmware ----------------------------------------------------------
_CF = "bitcraze/crazyflie-firmware @ 2a18fc29"
_CF_PWM_HOVER = 36000.0  # PID_VEL_THRUST_BASE (platform_defaults_cf2.h): the hover throttle [PWM]
_CF_THRUST_SCALE = 1000.0  # thrustScale (position_controller_pid.c) [PWM per velocity-PID unit]
_CF_THRUST_MIN = 20000.0  # PID_VEL_THRUST_MIN [PWM]
_CF_PWM_MAX = 65535.0  # UINT16_MAX, the thrust saturation [PWM]
_CF_CONTROL_MAX = 32767.0  # INT16_MAX, saturateSignedInt16 of the rate loop's outputs [control units]
# The crazyflie2 preset (quadjax/config/_vehicles.py) whose rotors turn the firmware's units into SI:
_CF_MASS, _CF_G, _CF_ARM, _CF_IXY, _CF_IZ, _CF_KAPPA = 0.03, 9.81, 0.043, 1.43e-5, 2.89e-5, 7.8e-10 / 2.3e-8
_CF_KT = _CF_MASS * _CF_G / (4.0 * _CF_PWM_HOVER)  # thrust per PWM of one motor, linear through hover [N]
# body angular acceleration per rate-loop control unit (powerDistributionLegacy, X frame):
_CF_C_RP = math.sqrt(2.0) * _CF_ARM * _CF_KT / _CF_IXY  # roll/pitch: r = control/2 on each motor, lever l/sqrt2
_CF_C_Y = 4.0 * _CF_KT * _CF_KAPPA / _CF_IZ  # yaw: +-control on each motor, torque kappa per thrust
_CF_C = (_CF_C_RP, _CF_C_RP, _CF_C_Y)
_DEG = math.pi / 180.0


def _rate_gain(fw):
    """A firmware rate-loop gain (control units per deg/s, per deg, per deg/s²) in SI (1/s, 1/s², -)."""
    return tuple(k / _DEG * c for k, c in zip(fw, _CF_C))


#: The firmware's body-rate D (PID_ROLL/PITCH/YAW_RATE_KD 2.5/2.5/0) in SI on the crazyflie2
#: preset, about (1.245, 1.245, 0); ``controller.rate_kd`` defaults to 0 (see the module).
FIRMWARE_RATE_KD = _rate_gain((2.5, 2.5, 0.0))


def _wrap(x):
    """Once into [-π, π] (pid.c's isYawAngle: ±360° once when beyond ±180°)."""
    two_pi = 2.0 * jnp.pi
    return jnp.where(x > jnp.pi, x - two_pi, jnp.where(x < -jnp.pi, x + two_pi, x))


def pid_step(kp, ki, kd, i_limit, out_limit, desired, measured, integ, prev, dt, wrap=False):
    """One ``pidUpdate`` of the firmware's ``src/utils/src/pid.c`` (kff = 0, no D filter), per axis:
    ``e = desired − measured``; ``out = kp e + kd (−(measured − prev)/dt) + ki integ`` with
    ``integ ← clip(integ + e dt, ±i_limit)`` (anti-windup; ``i_limit = 0``: no clamp) and the
    output clipped to ``±out_limit`` (``0``: none).  ``wrap``: a mask of the axes that are yaw
    angles.  Returns ``(out, integ)``; the caller keeps ``measured`` as the next ``prev``."""
    err = desired - measured
    delta = prev - measured
    err = jnp.where(wrap, _wrap(err), err)
    delta = jnp.where(wrap, _wrap(delta), delta)
    integ = integ + err * dt
    integ = jnp.where(i_limit != 0, jnp.clip(integ, -i_limit, i_limit), integ)
    out = kp * err + kd * (delta / dt) + ki * integ
    out = jnp.where(out_limit != 0, jnp.clip(out, -out_limit, out_limit), out)
    return out, integ


class PIDState(NamedTuple):
    """``FirmwarePID``'s state: per loop (position, velocity, attitude, rate; rows) and axis the
    integral and the previous measurement (pid.c's ``integ`` and ``prevMeasured``)."""

    integ: jax.Array  # (4, 3)
    prev: jax.Array  # (4, 3)


@register("controller")
@pytree_dataclass
class FirmwarePID:
    """Cascaded PID of the Crazyflie firmware (``controller_pid.c``), with its default gains in SI."""

    name = "pid"
    label = "cascaded PID (Crazyflie firmware)"
    sections: ClassVar[tuple[str, ...]] = ()  # its numbers are its own controller.* leaves
    pos_kp: Leaf = leaf((2.0, 2.0, 2.0), f"position P, PID_POS_*_KP ({_CF})", "1/s", shape=(3,), check="nonneg")
    pos_ki: Leaf = leaf((0.0, 0.0, 0.5), f"position I, PID_POS_*_KI ({_CF})", "1/s^2", shape=(3,), check="nonneg")
    pos_ilimit: Leaf = leaf(
        5000.0,
        f"position integral limit (DEFAULT_PID_INTEGRATION_LIMIT; 0: none; {_CF})",
        "m s",
        shape=(3,),
        check="nonneg",
    )
    vel_max: Leaf = leaf(
        1.1,
        f"velocity command limit, PID_POS_VEL_*_MAX 1 m/s x velMaxOverhead 1.1 (0: none; {_CF})",
        "m/s",
        shape=(3,),
        check="nonneg",
    )
    vel_ff: Leaf = leaf(
        1.0,
        "trajectory-velocity feedforward added to the position loop's (limited) output (not in the firmware: 0)",
        "-",
        check="nonneg",
    )
    vel_kp: Leaf = leaf(
        25.0 * _DEG,
        f"horizontal velocity P, PID_VEL_X/Y_KP 25 deg per m/s ({_CF})",
        "rad s/m",
        shape=(2,),
        check="nonneg",
    )
    vel_ki: Leaf = leaf(
        1.0 * _DEG, f"horizontal velocity I, PID_VEL_X/Y_KI 1 deg per m ({_CF})", "rad/m", shape=(2,), check="nonneg"
    )
    vel_ilimit: Leaf = leaf(
        5000.0, f"horizontal velocity integral limit (default; 0: none; {_CF})", "m", shape=(2,), check="nonneg"
    )
    tilt_max: Leaf = leaf(
        20.0 * _DEG, f"roll/pitch command limit, PID_VEL_ROLL/PITCH_MAX 20 deg ({_CF})", "rad", check="nonneg"
    )
    vz_kp: Leaf = leaf(
        25.0 * _CF_THRUST_SCALE / _CF_PWM_HOVER,
        f"vertical velocity P, PID_VEL_Z_KP 25 x thrustScale / thrustBase ({_CF})",
        "hover thrust per m/s",
        check="nonneg",
    )
    vz_ki: Leaf = leaf(
        15.0 * _CF_THRUST_SCALE / _CF_PWM_HOVER,
        f"vertical velocity I, PID_VEL_Z_KI 15 x thrustScale / thrustBase ({_CF})",
        "hover thrust per m",
        check="nonneg",
    )
    vz_ilimit: Leaf = leaf(5000.0, f"vertical velocity integral limit (default; 0: none; {_CF})", "m", check="nonneg")
    vz_limit: Leaf = leaf(
        _CF_CONTROL_MAX / _CF_PWM_HOVER,
        f"vertical velocity output limit, UINT16_MAX/2/thrustScale x thrustScale/thrustBase ({_CF})",
        "hover thrust",
        check="nonneg",
    )
    thrust_min: Leaf = leaf(
        _CF_THRUST_MIN / _CF_PWM_HOVER,
        f"thrust floor, PID_VEL_THRUST_MIN / thrustBase ({_CF})",
        "hover thrust",
        check="nonneg",
    )
    thrust_max: Leaf = leaf(
        _CF_PWM_MAX / _CF_PWM_HOVER, f"thrust ceiling, UINT16_MAX / thrustBase ({_CF})", "hover thrust", check="nonneg"
    )
    att_kp: Leaf = leaf(
        (6.0, 6.0, 6.0), f"attitude P, PID_ROLL/PITCH/YAW_KP ({_CF})", "1/s", shape=(3,), check="nonneg"
    )
    att_ki: Leaf = leaf(
        (3.0, 3.0, 1.0), f"attitude I, PID_ROLL/PITCH/YAW_KI ({_CF})", "1/s^2", shape=(3,), check="nonneg"
    )
    att_kd: Leaf = leaf((0.0, 0.0, 0.35), f"attitude D, PID_ROLL/PITCH/YAW_KD ({_CF})", "-", shape=(3,), check="nonneg")
    att_ilimit: Leaf = leaf(
        (20.0 * _DEG, 20.0 * _DEG, 360.0 * _DEG),
        f"attitude integral limit, PID_*_INTEGRATION_LIMIT 20/20/360 deg s ({_CF})",
        "rad s",
        shape=(3,),
        check="nonneg",
    )
    rate_kp: Leaf = leaf(
        _rate_gain((250.0, 250.0, 120.0)),
        f"body-rate P, PID_*_RATE_KP 250/250/120 x (control to accel, see the module) ({_CF})",
        "1/s",
        shape=(3,),
        check="nonneg",
    )
    rate_ki: Leaf = leaf(
        _rate_gain((500.0, 500.0, 16.7)),
        f"body-rate I, PID_*_RATE_KI 500/500/16.7 x (control to accel) ({_CF})",
        "1/s^2",
        shape=(3,),
        check="nonneg",
    )
    rate_kd: Leaf = leaf(
        0.0,
        "body-rate D (choice: 0; the firmware's PID_*_RATE_KD 2.5/2.5/0 is FIRMWARE_RATE_KD, "
        "above the lag-free sampled loop's bound 1, see the module)",
        "-",
        shape=(3,),
        check="nonneg",
    )
    rate_ilimit: Leaf = leaf(
        (33.3 * _DEG, 33.3 * _DEG, 166.7 * _DEG),
        f"body-rate integral limit, PID_*_RATE_INTEGRATION_LIMIT 33.3/33.3/166.7 deg ({_CF})",
        "rad",
        shape=(3,),
        check="nonneg",
    )
    rate_limit: Leaf = leaf(
        tuple(_CF_CONTROL_MAX * c for c in _CF_C),
        f"angular-acceleration limit, INT16_MAX x (control to accel; 0: none) ({_CF})",
        "rad/s^2",
        shape=(3,),
        check="nonneg",
    )

    def init(self, cfg, zeros) -> Any:
        z = jnp.zeros((4, 3), dtype=zeros.dtype)
        return PIDState(z, z)

    def update(self, cfg, state: PIDState, obs: Observation, tp, k, dt):
        q = cfg.quad
        integ, prev = state.integ, state.prev
        c, s = jnp.cos(obs.ang[2]), jnp.sin(obs.ang[2])

        def body(v):  # world x, y into the measured heading's frame; z unchanged
            return jnp.stack([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]])

        pos_b = body(obs.pos)
        # first step: controllerPidReinitialize resets prevMeasured to the measured position
        # and attitude (the velocity and rate PIDs to 0, as init)
        first = k == 0
        prev = prev.at[0].set(jnp.where(first, pos_b, prev[0])).at[2].set(jnp.where(first, obs.ang, prev[2]))
        no = jnp.zeros(3, dtype=bool)

        v_sp, i_pos = pid_step(
            self.pos_kp, self.pos_ki, 0.0, self.pos_ilimit, self.vel_max, body(tp.pos), pos_b, integ[0], prev[0], dt, no
        )
        v_sp = v_sp + self.vel_ff * body(tp.vel)
        vel_b = body(obs.vel)
        ilim_v = jnp.concatenate([jnp.broadcast_to(self.vel_ilimit, (2,)), jnp.asarray(self.vz_ilimit)[None]])
        olim_v = jnp.stack([self.tilt_max, self.tilt_max, self.vz_limit])
        kp_v = jnp.concatenate([self.vel_kp, jnp.asarray(self.vz_kp)[None]])
        ki_v = jnp.concatenate([self.vel_ki, jnp.asarray(self.vz_ki)[None]])
        out_v, i_vel = pid_step(
            kp_v, ki_v, jnp.zeros_like(vel_b), ilim_v, olim_v, v_sp, vel_b, integ[1], prev[1], dt, no
        )
        # quadjax's ZYX angles: +pitch accelerates along the heading, +roll to its right (-y);
        # the firmware's "attitude->pitch = -PID" is its legacy pitch sign (nose up positive)
        ang_sp = jnp.stack([-out_v[1], out_v[0], tp.yaw])
        ang_sp = ang_sp.at[:2].set(jnp.clip(ang_sp[:2], -self.tilt_max, self.tilt_max))
        frac = jnp.clip(jnp.maximum(out_v[2] + 1.0, self.thrust_min), 0.0, self.thrust_max)
        thrust = q.mass * q.g * frac
        yaw = jnp.array([False, False, True])
        rate_sp, i_att = pid_step(
            self.att_kp, self.att_ki, self.att_kd, self.att_ilimit, 0.0, ang_sp, obs.ang, integ[2], prev[2], dt, yaw
        )
        accel, i_rate = pid_step(
            self.rate_kp,
            self.rate_ki,
            self.rate_kd,
            self.rate_ilimit,
            0.0,
            rate_sp,
            obs.rate,
            integ[3],
            prev[3],
            dt,
            no,
        )
        accel = jnp.where(self.rate_limit != 0, jnp.clip(accel, -self.rate_limit, self.rate_limit), accel)  # int16
        new = PIDState(jnp.stack([i_pos, i_vel, i_att, i_rate]), jnp.stack([pos_b, vel_b, obs.ang, obs.rate]))
        return Command(accel, thrust), new, info(ang_sp)
