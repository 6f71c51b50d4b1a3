"""Plant integrators (``docs/model.md``): forward Euler and classical RK4 with sub-steps.

An integrator is called as ``integrator(rhs, state, h) -> state`` and advances ``state``
by ``h`` in ``substeps`` equal steps of its ``one_step``; ``rhs(state)`` returns a pytree
like ``state``.
"""

from __future__ import annotations

import jax

from ._fields import pytree_dataclass, static
from ._registry import register

__all__ = ["Euler", "RK4"]


def _axpy(a, x, y):
    return jax.tree_util.tree_map(lambda xi, yi: yi + a * xi, x, y)


@pytree_dataclass
class _SubSteps:
    substeps: int = static(1, "plant sub-steps per control step", check="ge1")

    def __call__(self, rhs, state, h):
        hs = h / self.substeps
        if self.substeps == 1:
            return self.one_step(rhs, state, hs)
        return jax.lax.fori_loop(0, self.substeps, lambda _, y: self.one_step(rhs, y, hs), state)


@register("integrator")
@pytree_dataclass
class Euler(_SubSteps):
    """Forward Euler: ``y ← y + h f(y)`` (first order)."""

    name = "euler"

    def one_step(self, rhs, y, hs):
        return _axpy(hs, rhs(y), y)


@register("integrator")
@pytree_dataclass
class RK4(_SubSteps):
    """Classical fourth-order Runge–Kutta."""

    name = "rk4"

    def one_step(self, rhs, y, hs):
        k1 = rhs(y)
        k2 = rhs(_axpy(hs / 2, k1, y))
        k3 = rhs(_axpy(hs / 2, k2, y))
        k4 = rhs(_axpy(hs, k3, y))
        incr = jax.tree_util.tree_map(lambda a, b, c, d: (a + 2 * b + 2 * c + d) / 6, k1, k2, k3, k4)
        return _axpy(hs, incr, y)
