"""Reference model (paper Eq 15): the response the adaptive loop is made to follow.

.. math::
    \\frac{\\Theta_{mc}}{\\Theta_c} = \\frac{\\omega_n^2}{s^2 + 2\\zeta\\omega_n s + \\omega_n^2}

per axis, advanced by forward Euler at the control step (``docs/model.md``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax

from ._fields import Leaf, leaf, pytree_dataclass

__all__ = ["Reference", "ReferenceState", "reference_init", "reference_step"]


@pytree_dataclass
class Reference:
    """Second-order reference model, Eq 15: ``wn^2 / (s^2 + 2 zeta wn s + wn^2)``."""

    zeta: Leaf = leaf(0.8, "damping ratio ζ", "-", shape=(3,), check="positive")
    omega_n: Leaf = leaf(5.0, "natural frequency ωn", "rad/s", shape=(3,), check="positive")


class ReferenceState(NamedTuple):
    theta_mc: jax.Array  # (3,) reference-model output Θmc [rad]
    dtheta_mc: jax.Array  # (3,) its rate Θ̇mc [rad/s]


def reference_init(angles, zeros) -> ReferenceState:
    """Start at the initial attitude, at rest."""
    return ReferenceState(angles + zeros, zeros)


def reference_step(ref: Reference, state: ReferenceState, theta_c, dt) -> ReferenceState:
    """One Euler step of ``Θ̈mc = ωn² (Θc − Θmc) − 2 ζ ωn Θ̇mc``."""
    zeta, wn = ref.zeta, ref.omega_n
    ddmc = wn**2 * (theta_c - state.theta_mc) - 2 * zeta * wn * state.dtheta_mc
    return ReferenceState(state.theta_mc + dt * state.dtheta_mc, state.dtheta_mc + dt * ddmc)
