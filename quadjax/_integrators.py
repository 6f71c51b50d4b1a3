"""Plant integrators (``docs/model.md``): forward Euler and classical RK4 with sub-steps.

An integrator is called as ``integrator(rhs, state, h) -> state`` and advances ``state``
by ``h`` in ``substeps`` equal steps; ``rhs(state)`` returns a pytree like ``state``.
"""

from __future__ import annotations

import jax

from ._fields import pytree_dataclass, static

__all__ = ["Euler", "RK4"]


def _axpy(a, x, y):
    return jax.tree_util.tree_map(lambda xi, yi: yi + a * xi, x, y)


def _substeps(one, state, substeps: int):
    if substeps == 1:
        return one(state)
    return jax.lax.fori_loop(0, substeps, lambda _, y: one(y), state)


@pytree_dataclass
class Euler:
    """Forward Euler: ``y ← y + h f(y)`` (first order)."""

    name = "euler"
    substeps: int = static(1, "plant sub-steps per control step", check="ge1")

    def __call__(self, rhs, state, h):
        hs = h / self.substeps
        return _substeps(lambda y: _axpy(hs, rhs(y), y), state, self.substeps)


@pytree_dataclass
class RK4:
    """Classical fourth-order Runge–Kutta."""

    name = "rk4"
    substeps: int = static(1, "plant sub-steps per control step", check="ge1")

    def __call__(self, rhs, state, h):
        hs = h / self.substeps

        def one(y):
            k1 = rhs(y)
            k2 = rhs(_axpy(hs / 2, k1, y))
            k3 = rhs(_axpy(hs / 2, k2, y))
            k4 = rhs(_axpy(hs, k3, y))
            incr = jax.tree_util.tree_map(lambda a, b, c, d: (a + 2 * b + 2 * c + d) / 6, k1, k2, k3, k4)
            return _axpy(hs, incr, y)

        return _substeps(one, state, self.substeps)
