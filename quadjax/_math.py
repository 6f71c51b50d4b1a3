"""Gradient-safe math helpers used by every switching law.

All sliding-mode laws are built from ``sign(x)`` and ``|x|**p`` with ``p < 1``.  Their
exact versions have zero or infinite derivatives at 0, which poison reverse-mode
gradients with NaN.  The helpers here give finite gradients everywhere.

``eps=None`` is the exact mode: only the exact branch is built (the cheap path every
sweep uses).  With an array ``eps`` (a traced leaf, so it can be annealed without
recompiling) the smooth surrogates of ``docs/model.md`` (smoothing) are used where ``eps > 0``::

    sign(x) -> tanh(x / eps)
    |x|     -> sqrt(x**2 + eps**2)
"""

from __future__ import annotations

import jax.numpy as jnp


def _safe_eps(eps):
    return jnp.where(eps > 0, eps, 1.0)


def ssign(x, eps=None):
    """Sign of ``x``; ``tanh(x/eps)`` where ``eps > 0`` (smooth mode).

    The exact branch has a zero derivative (as ``jnp.sign``); the smooth branch has the
    slope ``1/eps`` at 0.  No branch produces NaN in forward or reverse mode.
    """
    if eps is None:
        return jnp.sign(x)
    eps = jnp.asarray(eps, dtype=jnp.result_type(x))
    smooth = jnp.tanh(x / _safe_eps(eps))
    return jnp.where(eps > 0, smooth, jnp.sign(x))


def sabs(x, eps=None):
    """``|x|``; ``sqrt(x**2 + eps**2)`` where ``eps > 0`` (smooth mode).

    In exact mode the derivative at 0 is that of ``jnp.abs`` (1); the unused smooth
    branch is built with a safe ε so it never injects NaN.
    """
    if eps is None:
        return jnp.abs(x)
    eps = jnp.asarray(eps, dtype=jnp.result_type(x))
    e = _safe_eps(eps)
    return jnp.where(eps > 0, jnp.sqrt(x * x + e * e), jnp.abs(x))


def _pow(a, p: float):
    # a > 0 here.  XLA's CPU ``pow`` and ``cbrt`` are scalar library calls (~10–20 ns
    # per element); ``exp(p log a)`` is vectorised (~2 ns) and accurate to a few ulp.
    if p == 0.5:
        return jnp.sqrt(a)
    return jnp.exp(p * jnp.log(a))


def spow(a, p: float):
    """``a**p`` for ``a >= 0`` and static ``p > 0``, with a finite derivative at ``a = 0``.

    For ``p < 1`` the true derivative at 0 is infinite; here it is 0 (the subgradient
    choice that keeps sliding-mode gradients finite in exact mode).
    """
    pos = a > 0
    safe = jnp.where(pos, a, 1.0)
    return jnp.where(pos, _pow(safe, p), 0.0)


def signed_pow(x, p: float, eps=None):
    """``|x|**p * sign(x)`` (Levant's ``⌈x⌋^p``), smoothed when ``eps > 0``."""
    return spow(sabs(x, eps), p) * ssign(x, eps)
