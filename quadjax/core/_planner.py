"""Trajectory planner (paper Eqs 8–12): a desired x-y path to roll and pitch commands.

The outer PD loop asks for the world accelerations

.. math::
    \\ddot x_c = k_{p1} (x_d - x) + k_{d1} (\\dot x_d - \\dot x) + \\ddot x_d, \\qquad
    \\ddot y_c = k_{p2} (y_d - y) + k_{d2} (\\dot y_d - \\dot y) + \\ddot y_d

and the small-angle inversion of Eqs 6–7 turns them into

.. math::
    \\phi_c = (\\ddot x_c \\sin\\psi_d - \\ddot y_c \\cos\\psi_d)/g, \\qquad
    \\theta_c = (\\ddot x_c \\cos\\psi_d + \\ddot y_c \\sin\\psi_d)/g, \\qquad \\psi_c = \\psi_d .

The command rate ``Θ̇c`` is the backward difference over one control step (0 at k = 0).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ._fields import Leaf, leaf, pytree_dataclass

__all__ = ["Planner", "PlannerState", "planner_init", "plan"]


@pytree_dataclass
class Planner:
    """Outer PD position loop (Eqs 8–9)."""

    kp_x: Leaf = leaf(1.0, "kp1", "1/s^2", check="positive")
    kd_x: Leaf = leaf(1.5, "kd1", "1/s", check="positive")
    kp_y: Leaf = leaf(1.0, "kp2", "1/s^2", check="positive")
    kd_y: Leaf = leaf(1.5, "kd2", "1/s", check="positive")


class PlannerState(NamedTuple):
    prev_theta_c: jax.Array  # (3,) Θc at the previous control step [rad]


def planner_init(zeros) -> PlannerState:
    return PlannerState(zeros)


def plan(pl: Planner, state: PlannerState, tp, m_pos, m_vel, g, k, dt):
    """Angle command ``Θc`` and its rate from the desired point ``tp`` (Eqs 8–12).

    Returns ``((theta_c (3,) [rad], dtheta_c (3,) [rad/s]), new_state)``.
    """
    ax_c = pl.kp_x * (tp.pos[0] - m_pos[0]) + pl.kd_x * (tp.vel[0] - m_vel[0]) + tp.acc[0]
    ay_c = pl.kp_y * (tp.pos[1] - m_pos[1]) + pl.kd_y * (tp.vel[1] - m_vel[1]) + tp.acc[1]
    cy, sy = jnp.cos(tp.yaw), jnp.sin(tp.yaw)
    theta_c = jnp.stack([(ax_c * sy - ay_c * cy) / g, (ax_c * cy + ay_c * sy) / g, tp.yaw])
    dtheta_c = jnp.where(k > 0, (theta_c - state.prev_theta_c) / dt, 0.0)
    return (theta_c, dtheta_c), PlannerState(theta_c)
