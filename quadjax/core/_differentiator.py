"""Levant's robust exact differentiators (paper Eqs 24 and 28), one Euler step each.

They estimate the derivatives of the sliding variable σ for the Twisting (first order) and
HOSM (second order) mechanisms.  ``smoothing`` is ``Exact()`` or ``Smooth(eps)``.

References:
  A. Levant, "Robust exact differentiation via sliding mode technique", Automatica 34(3),
  1998.  A. Levant, "Higher-order sliding modes, differentiation and output-feedback
  control", Int. J. Control 76(9–10), 2003.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax

from ._fields import Leaf, leaf, pytree_dataclass
from ._math import spow

__all__ = ["Levant1", "Levant2", "Levant1State", "Levant2State", "hosm_bracket"]

_L = 20.0


class Levant1State(NamedTuple):
    x0: jax.Array  # (3,) estimate of the signal
    x1: jax.Array  # (3,) estimate of its first derivative


class Levant2State(NamedTuple):
    x0: jax.Array  # (3,) estimate of the signal
    x1: jax.Array  # (3,) of its first derivative
    x2: jax.Array  # (3,) of its second derivative


@pytree_dataclass
class Levant1:
    """First-order Levant differentiator (Eq 24); defaults from the Lipschitz bound L = 20.

    .. math::
        \\dot x_0 = v_0 = -\\lambda_0 |x_0 - f|^{1/2} \\operatorname{sign}(x_0 - f) + x_1,
        \\qquad \\dot x_1 = -\\lambda_1 \\operatorname{sign}(x_1 - v_0)
    """

    lambda0: Leaf = leaf(1.5 * math.sqrt(_L), "λ0 (1.5 √L)", "-", shape=(3,), check="positive")
    lambda1: Leaf = leaf(1.1 * _L, "λ1 (1.1 L)", "-", shape=(3,), check="positive")

    def init(self, zeros) -> Levant1State:
        return Levant1State(zeros, zeros)

    def step(self, state: Levant1State, f, dt, smoothing) -> Levant1State:
        """``x0 → f``, ``x1 → ḟ``."""
        v0 = -self.lambda0 * smoothing.signed_pow(state.x0 - f, 0.5) + state.x1
        dx1 = -self.lambda1 * smoothing.sign(state.x1 - v0)
        return Levant1State(state.x0 + dt * v0, state.x1 + dt * dx1)


@pytree_dataclass
class Levant2:
    """Second-order Levant differentiator (Eq 28); defaults from L = 20.

    .. math::
        v_0 = -\\lambda_0 |x_0 - f|^{2/3}\\operatorname{sign}(x_0 - f) + x_1,\\;
        v_1 = -\\lambda_1 |x_1 - v_0|^{1/2}\\operatorname{sign}(x_1 - v_0) + x_2,\\;
        \\dot x_2 = -\\lambda_2 \\operatorname{sign}(x_2 - v_1)

    (the print's ``sign|x2 − v1|`` is read as ``sign(x2 − v1)``).
    """

    lambda0: Leaf = leaf(2.0 * _L ** (1 / 3), "λ0 (2 L^(1/3))", "-", shape=(3,), check="positive")
    lambda1: Leaf = leaf(1.5 * _L**0.5, "λ1 (1.5 L^(1/2))", "-", shape=(3,), check="positive")
    lambda2: Leaf = leaf(1.1 * _L, "λ2 (1.1 L)", "-", shape=(3,), check="positive")

    def init(self, zeros) -> Levant2State:
        return Levant2State(zeros, zeros, zeros)

    def step(self, state: Levant2State, f, dt, smoothing) -> Levant2State:
        x0, x1, x2 = state
        v0 = -self.lambda0 * smoothing.signed_pow(x0 - f, 2.0 / 3.0) + x1
        v1 = -self.lambda1 * smoothing.signed_pow(x1 - v0, 0.5) + x2
        dx2 = -self.lambda2 * smoothing.sign(x2 - v1)
        return Levant2State(x0 + dt * v0, x1 + dt * v1, x2 + dt * dx2)


def hosm_bracket(s0, s1, s2, smoothing):
    """Eq 29's bracket ``H = σ̈ + 2 (|σ̇|³ + |σ|²)^(1/6) sign(σ̇ + |σ|^(2/3) sign σ)``."""
    a0, a1 = smoothing.abs(s0), smoothing.abs(s1)
    radius = spow(a1**3 + a0**2, 1.0 / 6.0)
    return s2 + 2.0 * radius * smoothing.sign(s1 + smoothing.signed_pow(s0, 2.0 / 3.0))
