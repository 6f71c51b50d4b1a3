"""Adaptive PD attitude control: reference model, MIT sensitivity filter, the four
adjustment mechanisms and Levant's robust differentiators (SPEC §5–§7).

Every variant follows one tiny protocol::

    init(dtype) -> state
    update(params, state, sigma, e, dt, eps) -> ((s_p, s_d), new_state)

where ``(s_p, s_d)`` is the mechanism's signal that multiplies the MIT regressors:

.. math::

    \\dot{\\hat k}_p = -\\gamma_1 F_p s_p, \\qquad \\dot{\\hat k}_d = -\\gamma_2 F_d s_d .

States advance by forward Euler at the control step (SPEC §8).  Internally gains are
normalised, ``κp = C2 k̂p`` [1/s²] and ``κd = C2 k̂d`` [1/s] (SPEC §12).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ._math import sabs, signed_pow, spow, ssign

__all__ = [
    "levant1_step",
    "levant2_step",
    "hosm_H",
    "MIT",
    "MITSM",
    "MITTwisting",
    "MITHOSM",
    "MECHANISM_TYPES",
]


# ------------------------------------------------------------------ differentiators


def levant1_step(lam0, lam1, x0, x1, f, dt, eps=None):
    """One Euler step of the first-order Levant differentiator (Eq 24).

    .. math::
        \\dot x_0 = v_0 = -\\lambda_0 |x_0 - f|^{1/2} \\operatorname{sign}(x_0 - f) + x_1,
        \\qquad \\dot x_1 = -\\lambda_1 \\operatorname{sign}(x_1 - v_0)

    Returns the new ``(x0, x1)``; ``x0 → f``, ``x1 → ḟ``.

    References:
      A. Levant, "Robust exact differentiation via sliding mode technique",
      Automatica 34(3), 1998.
    """
    v0 = -lam0 * signed_pow(x0 - f, 0.5, eps) + x1
    dx1 = -lam1 * ssign(x1 - v0, eps)
    return x0 + dt * v0, x1 + dt * dx1


def levant2_step(lam0, lam1, lam2, x0, x1, x2, f, dt, eps=None):
    """One Euler step of the second-order Levant differentiator (Eq 28).

    .. math::
        v_0 = -\\lambda_0 |x_0 - f|^{2/3}\\operatorname{sign}(x_0 - f) + x_1,\\;
        v_1 = -\\lambda_1 |x_1 - v_0|^{1/2}\\operatorname{sign}(x_1 - v_0) + x_2,\\;
        \\dot x_2 = -\\lambda_2 \\operatorname{sign}(x_2 - v_1)

    (the print's ``sign|x2 − v1|`` is read as ``sign(x2 − v1)``).

    References:
      A. Levant, "Higher-order sliding modes, differentiation and output-feedback
      control", Int. J. Control 76(9–10), 2003.
    """
    v0 = -lam0 * signed_pow(x0 - f, 2.0 / 3.0, eps) + x1
    v1 = -lam1 * signed_pow(x1 - v0, 0.5, eps) + x2
    dx2 = -lam2 * ssign(x2 - v1, eps)
    return x0 + dt * v0, x1 + dt * v1, x2 + dt * dx2


def hosm_H(s0, s1, s2, eps=None):
    """Eq 29's bracket: ``σ̈ + 2 (|σ̇|³ + |σ|²)^(1/6) sign(σ̇ + |σ|^(2/3) sign σ)``."""
    a0, a1 = sabs(s0, eps), sabs(s1, eps)
    radius = spow(a1**3 + a0**2, 1.0 / 6.0)
    return s2 + 2.0 * radius * ssign(s1 + signed_pow(s0, 2.0 / 3.0, eps), eps)


# ----------------------------------------------------------------------- mechanisms


class MIT:
    """a1, Eqs 20–21: ``s_p = s_d = e`` (the plain MIT rule)."""

    name = "mit"

    @staticmethod
    def init(zeros):
        return ()

    @staticmethod
    def update(cfg, state, sigma, e, dt, eps):
        return (e, e), state


class MITSM:
    """a2, Eqs 22–23: ``s_p = βp sign σ``, ``s_d = βv sign σ``."""

    name = "mit_sm"

    @staticmethod
    def init(zeros):
        return ()

    @staticmethod
    def update(cfg, state, sigma, e, dt, eps):
        sg = ssign(sigma, eps)
        return (cfg.sm.beta_p * sg, cfg.sm.beta_v * sg), state


class TwistingState(NamedTuple):
    x0: jax.Array  # (3,) differentiator estimate of σ
    x1: jax.Array  # (3,) differentiator estimate of σ̇
    delta_x: jax.Array  # (3,) the bounded integrator δx of Eq 27


class MITTwisting:
    """a3, Eqs 24–27: ``s_p = s_d = δ``.

    ``paper`` form (Eq 27, on the differentiator's estimates):
    ``δ = βx sign x0 + δx``, ``δ̇x = −δ`` if ``|x0| > Sx`` else ``αx sign x0``.
    ``classic`` form: ``δ = r1 sign x0 + r2 sign x1``.
    """

    name = "mit_twisting"

    @staticmethod
    def init(zeros):
        return TwistingState(zeros, zeros, zeros)

    @staticmethod
    def update(cfg, state, sigma, e, dt, eps):
        tw, df = cfg.twisting, cfg.diff1
        x0, x1 = state.x0, state.x1
        sg = ssign(x0, eps)
        if tw.form == "paper":
            delta = tw.beta_x * sg + state.delta_x
            outside = sabs(x0, eps) > tw.s_x
            ddx = jnp.where(outside, -delta, tw.alpha_x * sg)
            delta_x = state.delta_x + dt * ddx
        else:
            delta = tw.r1 * sg + tw.r2 * ssign(x1, eps)
            delta_x = state.delta_x
        nx0, nx1 = levant1_step(df.lambda0, df.lambda1, x0, x1, sigma, dt, eps)
        return (delta, delta), TwistingState(nx0, nx1, delta_x)


class HOSMState(NamedTuple):
    x0: jax.Array  # (3,) estimate of σ
    x1: jax.Array  # (3,) estimate of σ̇
    x2: jax.Array  # (3,) estimate of σ̈


class MITHOSM:
    """a4, Eqs 28–29: ``s_p = αp H``, ``s_d = αv H`` (``paper``), or with ``sign(H)``
    (``nested``, Levant's nested 3-sliding controller)."""

    name = "mit_hosm"

    @staticmethod
    def init(zeros):
        return HOSMState(zeros, zeros, zeros)

    @staticmethod
    def update(cfg, state, sigma, e, dt, eps):
        ho, df = cfg.hosm, cfg.diff2
        h = hosm_H(state.x0, state.x1, state.x2, eps)
        if ho.form == "nested":
            h = ssign(h, eps)
        n = levant2_step(df.lambda0, df.lambda1, df.lambda2, state.x0, state.x1, state.x2, sigma, dt, eps)
        return (ho.alpha_p * h, ho.alpha_v * h), HOSMState(*n)


#: Registry used at build time only (edge of the API).
MECHANISM_TYPES = {m.name: m for m in (MIT, MITSM, MITTwisting, MITHOSM)}
