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

import jax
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


@jax.custom_jvp
def _cbrt64(a):
    """Cube root of a float64 ``a > 0`` in vectorised arithmetic: a bit-level first guess
    (~5 %) and three Halley steps ``y <- y · (y³ + 2a) / (2y³ + a)`` (cubic convergence: to
    within 2 ulp; ``tests/test_control.py``, thirds and sixths)."""
    i = jax.lax.bitcast_convert_type(a, jnp.int64)
    y = jax.lax.bitcast_convert_type(jax.lax.div(i, jnp.int64(3)) + jnp.int64(0x2A9F7893782DA1CE), jnp.float64)  # i > 0
    for _ in range(3):
        y3 = y * y * y
        y = y * ((y3 + 2.0 * a) / (2.0 * y3 + a))  # the ratio first: no overflow or underflow
    return y


@_cbrt64.defjvp
def _cbrt64_jvp(primals, tangents):
    (a,), (t,) = primals, tangents
    y = _cbrt64(a)
    return y, t * y / (3.0 * a)


def _pow(a, p: float):
    # a > 0 here.  XLA's CPU ``pow`` and ``cbrt`` are scalar library calls (~10–20 ns
    # per element); in float32 ``exp(p log a)`` is vectorised (~1.6 ns) and accurate to a
    # few ulp.  In float64 ``exp`` and ``log`` cost ~9.6 ns per element together, so the
    # thirds and sixths (Levant's 2/3, HOSM's 1/6) come from a vectorised cube root
    # (``_cbrt64``, ~3 ns): a^(2/3) = cbrt(a)², a^(1/6) = sqrt(cbrt(a)), a^(1/3) = cbrt(a).
    if p == 0.5:
        return jnp.sqrt(a)
    if jnp.result_type(a) == jnp.float64 and p in _THIRDS:
        c = _cbrt64(a)
        return {1.0 / 3.0: lambda: c, 2.0 / 3.0: lambda: c * c, 1.0 / 6.0: lambda: jnp.sqrt(c)}[p]()
    return jnp.exp(p * jnp.log(a))


_THIRDS = (1.0 / 3.0, 2.0 / 3.0, 1.0 / 6.0)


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
