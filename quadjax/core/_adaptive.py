"""The adaptive PD attitude law, its sensitivity filter and the gain update
(paper Eqs 13, 16–21; ``docs/model.md``).

The PD law (Eq 13) in normalised form, ``a = C2 u`` [rad/s²]:

.. math::
    a = \\kappa_p (\\Theta_c - \\Theta) + \\kappa_d (\\dot\\Theta_c - \\dot\\Theta), \\qquad
    \\kappa_p = C_2 \\hat k_p, \\; \\kappa_d = C_2 \\hat k_d .

The MIT sensitivity filter (Eqs 16–19) on the regressor ``r``:

.. math::
    \\ddot\\xi = -2\\zeta\\omega_n \\dot\\xi - \\omega_n^2 \\xi + r

and the gain update (Eqs 20–21) with the mechanism's signals ``s_p, s_d``:

.. math::
    \\dot\\kappa_p = -\\gamma_p\\, \\xi\\, s_p, \\qquad \\dot\\kappa_d = -\\gamma_d\\, \\dot\\xi\\, s_d

where ``γp = γ1 C2²``, ``γd = γ2 C2²`` are the normalised rates (the same value on every
axis; the paper's γ are ``γ / C2²``).  The sliding variable of the robust mechanisms is
``σ = Θ̇mc − ω + kΘ e`` with ``e = Θmc − Θ``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax

from ._fields import Leaf, choice, leaf, pytree_dataclass
from ._registry import register

__all__ = [
    "Adaptation",
    "PaperRegressor",
    "TextbookRegressor",
    "AdaptiveState",
    "adaptive_init",
    "pd_law",
    "sliding_variable",
    "update_gains",
    "ideal_gains",
]


@register("regressor")
@pytree_dataclass
class PaperRegressor:
    """The paper's sensitivity-filter input ``r = Θ − Θmc``."""

    name = "paper"

    def __call__(self, ang, theta_mc, theta_c):
        return ang - theta_mc


@register("regressor")
@pytree_dataclass
class TextbookRegressor:
    """The textbook MIT-rule input ``r = Θ − Θc``."""

    name = "textbook"

    def __call__(self, ang, theta_mc, theta_c):
        return ang - theta_c


@pytree_dataclass
class Adaptation:
    """Adaptive PD law (Eq 13) and the MIT gradient common to every mechanism.

    The adaptation rates are *normalised*: ``gamma_p = γ1 C2²`` and ``gamma_d = γ2 C2²``,
    the rates at which ``κp = C2 k̂p`` and ``κd = C2 k̂d`` move.  The paper's γ are
    ``gamma / C2²`` (reported in ``metrics.json``).
    """

    regressor: Any = choice(
        PaperRegressor, "sensitivity-filter input: 'paper' r = Θ - Θmc, 'textbook' r = Θ - Θc", "regressor"
    )
    gamma_p: Leaf = leaf(5e4, "normalised adaptation rate of k̂p, γ1·C2²", "1/(rad^2 s^5)", shape=(3,), check="nonneg")
    gamma_d: Leaf = leaf(5e4, "normalised adaptation rate of k̂d, γ2·C2²", "1/(rad^2 s^3)", shape=(3,), check="nonneg")
    k_theta: Leaf = leaf(2.0, "sliding-manifold slope kΘ in σ = Θ̇mc - w + kΘ e", "1/s", shape=(3,), check="positive")
    kp0_scale: Leaf = leaf(0.5, "initial k̂p as a fraction of the ideal kp* = ωn²/C2", "-", shape=(3,), check="nonneg")
    kd0_scale: Leaf = leaf(
        0.5, "initial k̂d as a fraction of the ideal kd* = (2ζωn - C1)/C2", "-", shape=(3,), check="nonneg"
    )


class AdaptiveState(NamedTuple):
    xi: jax.Array  # (3,) sensitivity-filter state ξ [rad s^2]
    dxi: jax.Array  # (3,) ξ̇ [rad s]
    kappa_p: jax.Array  # (3,) normalised gain κp = C2 k̂p [1/s^2]
    kappa_d: jax.Array  # (3,) normalised gain κd = C2 k̂d [1/s]


def ideal_gains(ref, c1):
    """The normalised ideal gains ``κp* = ωn²``, ``κd* = 2ζωn − C1`` (model matching)."""
    return ref.omega_n**2, 2 * ref.zeta * ref.omega_n - c1


def adaptive_init(ad: Adaptation, ref, c1, zeros) -> AdaptiveState:
    kp_star, kd_star = ideal_gains(ref, c1)
    return AdaptiveState(zeros, zeros, ad.kp0_scale * kp_star, ad.kd0_scale * kd_star)


def pd_law(state: AdaptiveState, theta_c, dtheta_c, ang, dang):
    """Eq 13, normalised: ``a = κp (Θc − Θ) + κd (Θ̇c − Θ̇)`` [rad/s²]."""
    return state.kappa_p * (theta_c - ang) + state.kappa_d * (dtheta_c - dang)


def sliding_variable(ad: Adaptation, theta_mc, dtheta_mc, ang, rate):
    """``(σ, e)``: ``e = Θmc − Θ`` and ``σ = Θ̇mc − ω + kΘ e`` [rad/s]."""
    e = theta_mc - ang
    return dtheta_mc - rate + ad.k_theta * e, e


def update_gains(ad: Adaptation, ref, state: AdaptiveState, r, s_p, s_d, dt) -> AdaptiveState:
    """One Euler step of the sensitivity filter and of the gains (Eqs 16–21)."""
    zeta, wn = ref.zeta, ref.omega_n
    ddxi = -2 * zeta * wn * state.dxi - wn**2 * state.xi + r
    kappa_p = state.kappa_p - dt * ad.gamma_p * state.xi * s_p
    kappa_d = state.kappa_d - dt * ad.gamma_d * state.dxi * s_d
    return AdaptiveState(state.xi + dt * state.dxi, state.dxi + dt * ddxi, kappa_p, kappa_d)
