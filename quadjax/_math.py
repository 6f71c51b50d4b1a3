"""Gradient-safe math helpers used by every switching law.

All sliding-mode laws are built from ``sign(x)`` and ``|x|**p`` with ``p < 1``.  Their
exact versions have zero or infinite derivatives at 0, which poison reverse-mode
gradients with NaN.  The helpers here keep the forward value exact when the smoothing
``eps`` is 0 and give finite gradients everywhere; with ``eps > 0`` they switch to the
smooth surrogates of SPEC §12::

    sign(x) -> tanh(x / eps)
    |x|     -> sqrt(x**2 + eps**2)

``eps`` is an array leaf, so it can be annealed without recompiling.
"""

from __future__ import annotations

import jax.numpy as jnp


def _safe_eps(eps):
    return jnp.where(eps > 0, eps, 1.0)


def ssign(x, eps=0.0):
    """Sign of ``x``; ``tanh(x/eps)`` when ``eps > 0``.

    The exact branch has a zero derivative (as ``jnp.sign``); the smooth branch has the
    slope ``1/eps`` at 0.  No branch produces NaN in forward or reverse mode.
    """
    eps = jnp.asarray(eps, dtype=jnp.result_type(x))
    smooth = jnp.tanh(x / _safe_eps(eps))
    return jnp.where(eps > 0, smooth, jnp.sign(x))


def sabs(x, eps=0.0):
    """``|x|``; ``sqrt(x**2 + eps**2)`` when ``eps > 0``.

    In exact mode the derivative at 0 is that of ``jnp.abs`` (1); the unused smooth
    branch is built with a safe ε so it never injects NaN.
    """
    eps = jnp.asarray(eps, dtype=jnp.result_type(x))
    # The smooth branch uses the safe eps: with eps = 0 it would be sqrt(x²), whose
    # derivative at x = 0 is 0·inf = NaN even though ``where`` discards that branch.
    e = _safe_eps(eps)
    return jnp.where(eps > 0, jnp.sqrt(x * x + e * e), jnp.abs(x))


def spow(a, p):
    """``a**p`` for ``a >= 0`` and ``0 < p``, with a finite derivative at ``a = 0``.

    For ``p < 1`` the true derivative at 0 is infinite; here it is 0 (the subgradient
    choice that keeps sliding-mode gradients finite in exact mode).
    """
    pos = a > 0
    safe = jnp.where(pos, a, 1.0)
    return jnp.where(pos, safe**p, 0.0)


def signed_pow(x, p, eps=0.0):
    """``|x|**p * sign(x)`` (Levant's ``⌈x⌋^p``), smoothed when ``eps > 0``."""
    return spow(sabs(x, eps), p) * ssign(x, eps)
