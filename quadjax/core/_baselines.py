"""Baseline controllers to compare the paper's adaptive laws against (``docs/model.md``,
"Baseline controllers").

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
"""

from __future__ import annotations

from typing import Any, ClassVar

import jax.numpy as jnp

from ._controllers import Command, Observation, info
from ._dynamics import rotation
from ._fields import Leaf, leaf, pytree_dataclass
from ._registry import register

__all__ = ["Geometric", "euler_of"]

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
        J = jnp.stack([q.ix, q.iy, q.iz])
        moment = J * (-self.kp_att * e_R - self.kd_att * e_w) + jnp.cross(w, J * w)
        return Command(moment / J, thrust), state, info(euler_of(R_d))
