"""Desired trajectories: pytrees whose ``__call__(t)`` gives ``TrajectoryPoint``.

Each shape stores only its defining numbers (leaves) and registers itself
(``@register("trajectory")``); an optional ``check(cfg, key)`` holds its cross-field
rules on concrete values (``quadjax.config.validate``, as ``Waypoints``' rows and times).
``Custom`` wraps any pure function of ``t`` returning ``(position (3,), yaw)``; its
velocity and acceleration come from forward-mode differentiation, so they are exact.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._errors import ConfigError
from ._fields import Leaf, leaf, pytree_dataclass, static
from ._registry import register

__all__ = [
    "TrajectoryPoint",
    "Circle",
    "Hover",
    "Lemniscate",
    "Helix",
    "Waypoints",
    "MinSnap",
    "Custom",
]


class TrajectoryPoint(NamedTuple):
    """Desired motion at one instant (world frame, z up)."""

    pos: jax.Array  # (3,) position [m]
    vel: jax.Array  # (3,) velocity [m/s]
    acc: jax.Array  # (3,) acceleration [m/s^2]
    yaw: jax.Array  # () desired yaw ψd [rad]


def _from_position(fn, t):
    """Position and its first two time derivatives by nested ``jvp``."""
    one = jnp.ones_like(t)

    def vel_fn(tt):
        return jax.jvp(fn, (tt,), (one,))

    (pos, vel), (_, acc) = jax.jvp(vel_fn, (t,), (one,))
    return pos, vel, acc


@register("trajectory")
@pytree_dataclass
class Circle:
    """The paper preset: ``x = R cos Ωt, y = R sin Ωt, z = z0``, constant yaw."""

    name = "circle"

    radius: Leaf = leaf(2.0, "circle radius R", "m", check="positive")
    omega: Leaf = leaf(0.5, "angular rate Ω", "rad/s", check="any")
    altitude: Leaf = leaf(1.0, "altitude z_d", "m")
    yaw: Leaf = leaf(math.radians(5.0), "desired yaw ψd", "rad")

    def __call__(self, t):
        c, s = jnp.cos(self.omega * t), jnp.sin(self.omega * t)
        r, w = self.radius, self.omega
        z = jnp.zeros_like(t)
        pos = jnp.stack([r * c, r * s, self.altitude + z])
        vel = jnp.stack([-r * w * s, r * w * c, z])
        acc = jnp.stack([-r * w * w * c, -r * w * w * s, z])
        return TrajectoryPoint(pos, vel, acc, self.yaw + z)


@register("trajectory")
@pytree_dataclass
class Hover:
    """Hold ``position``; at ``step_time`` jump by ``step`` (a step input)."""

    name = "hover"

    position: Leaf = leaf((0.0, 0.0, 1.0), "hover position", "m", shape=(3,))
    step: Leaf = leaf(0.0, "position step added at step_time", "m", shape=(3,))
    step_time: Leaf = leaf(1.0, "time of the step", "s", check="nonneg")
    yaw: Leaf = leaf(math.radians(5.0), "desired yaw ψd", "rad")

    def __call__(self, t):
        on = (t >= self.step_time).astype(jnp.result_type(t))
        z3 = jnp.zeros(3, dtype=jnp.result_type(t))
        return TrajectoryPoint(self.position + on * self.step, z3, z3, self.yaw + 0.0 * t)


@register("trajectory")
@pytree_dataclass
class Lemniscate:
    """Figure-eight (lemniscate of Gerono): ``x = a sin Ωt, y = a sin Ωt cos Ωt``."""

    name = "lemniscate"

    size: Leaf = leaf(2.0, "half-width a", "m", check="positive")
    omega: Leaf = leaf(0.5, "rate Ω", "rad/s")
    altitude: Leaf = leaf(1.0, "altitude z_d", "m")
    yaw: Leaf = leaf(math.radians(5.0), "desired yaw ψd", "rad")

    def __call__(self, t):
        def p(tt):
            s, c = jnp.sin(self.omega * tt), jnp.cos(self.omega * tt)
            return jnp.stack([self.size * s, self.size * s * c, self.altitude + 0.0 * tt])

        pos, vel, acc = _from_position(p, t)
        return TrajectoryPoint(pos, vel, acc, self.yaw + 0.0 * t)


@register("trajectory")
@pytree_dataclass
class Helix(Circle):
    """Circle in x-y with z rising at ``climb_rate`` from ``altitude``."""

    name = "helix"
    climb_rate: Leaf = leaf(0.1, "vertical speed", "m/s")

    def __call__(self, t):
        base = Circle.__call__(self, t)
        pos = base.pos.at[2].add(self.climb_rate * t)
        vel = base.vel.at[2].add(self.climb_rate)
        return TrajectoryPoint(pos, vel, base.acc, base.yaw)


@register("trajectory")
@pytree_dataclass
class Waypoints:
    """Minimum-jerk segments through ``points`` reached at ``times``.

    Each segment uses ``s(τ) = 10τ³ − 15τ⁴ + 6τ⁵`` (rest to rest), so velocity and
    acceleration are continuous and zero at every waypoint.  Before ``times[0]`` the
    first point is held; after ``times[-1]`` the last.
    """

    name = "waypoints"

    points: Leaf = leaf(
        ((0.0, 0.0, 1.0), (2.0, 0.0, 1.0), (2.0, 2.0, 1.0), (0.0, 2.0, 1.0), (0.0, 0.0, 1.0)),
        "waypoints, one row x, y, z each",
        "m",
        shape=(5, 3),
        variable_rows=True,
    )
    times: Leaf = leaf((0.0, 8.0, 16.0, 24.0, 32.0), "arrival times, increasing", "s", shape=(5,), variable_rows=True)
    yaw: Leaf = leaf(math.radians(5.0), "desired yaw ψd", "rad")

    def check(self, cfg, key: str) -> None:
        """Cross-field rules (``quadjax.config.validate``): at least 2 rows of x, y, z, one time per
        row, strictly increasing times (concrete values)."""
        _check_points_times(self.points, self.times, key)

    def __call__(self, t):
        times, pts = self.times, self.points
        n = times.shape[0]
        i = jnp.clip(jnp.searchsorted(times, t, side="right") - 1, 0, n - 2)
        t_a, t_b = times[i], times[i + 1]
        h = t_b - t_a
        tau = jnp.clip((t - t_a) / h, 0.0, 1.0)
        inside = ((t > t_a) & (t < t_b)).astype(jnp.result_type(t))
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = 30 * tau**2 * (1 - tau) ** 2 / h
        dds = 60 * tau * (1 - 3 * tau + 2 * tau**2) / h**2
        delta = pts[i + 1] - pts[i]
        pos = pts[i] + s * delta
        return TrajectoryPoint(pos, inside * ds * delta, inside * dds * delta, self.yaw + 0.0 * t)


def _check_points_times(points, times, key: str) -> None:
    """The rule ``Waypoints`` and ``MinSnap`` share: at least 2 rows of x, y, z, one time
    per row, strictly increasing times."""
    pts, times = np.asarray(points), np.asarray(times)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
        raise ConfigError(f"{key}.points", pts.tolist(), "must be at least 2 rows of x, y, z")
    if times.shape != (pts.shape[0],):
        raise ConfigError(f"{key}.times", times.tolist(), f"must have one time per point ({pts.shape[0]})")
    if not np.all(np.diff(times) > 0):
        raise ConfigError(f"{key}.times", times.tolist(), "must be strictly increasing")


_ORDER = 8  # MinSnap: 7th-order segments, 8 coefficients each
#: _FALL[j, k] = k!/(k-j)!, so d^j/dτ^j τ^k = _FALL[j, k] τ^(k-j) (0 for k < j)
_FALL = np.array([[math.perm(k, j) for k in range(_ORDER)] for j in range(_ORDER)], dtype=np.float64)


def _minsnap_system(n: int):
    """The constant part of ``MinSnap``'s continuity system for ``n`` waypoints (NumPy, from
    the shape only): the matrix, the rows, columns and derivative orders of the entries that
    depend on the segment durations, and the two position rows of each segment.

    Unknowns: coefficient ``k`` of segment ``i`` is column ``8 i + k``."""
    m = n - 1
    a = np.zeros((_ORDER * m, _ORDER * m))
    rows, cols, orders, pos_rows = [], [], [], []
    r = 0
    for j in (1, 2, 3):  # rest at the first point: p', p'', p''' = 0 at τ = 0 of segment 0
        a[r, j] = _FALL[j, j]
        r += 1
    for i in range(m):  # segment i runs from point i (τ = 0) to point i + 1 (τ = 1)
        a[r, _ORDER * i] = 1.0
        a[r + 1, _ORDER * i : _ORDER * (i + 1)] = 1.0
        pos_rows.append((r, r + 1))
        r += 2
    for i in range(m - 1):  # derivatives 1..6 continuous at the point between segments i, i + 1
        for j in range(1, 7):
            a[r, _ORDER * i : _ORDER * (i + 1)] = _FALL[j]  # p_i^(j)(τ = 1)
            rows.append(r)
            cols.append(_ORDER * (i + 1) + j)  # − (h_i/h_{i+1})^j p_{i+1}^(j)(τ = 0), set when solving
            orders.append(j)
            r += 1
    for j in (1, 2, 3):  # rest at the last point: τ = 1 of segment m − 1
        a[r, _ORDER * (m - 1) :] = _FALL[j]
        r += 1
    return a, np.array(rows, dtype=int), np.array(cols, dtype=int), np.array(orders, dtype=int), np.array(pos_rows)


def prepared(traj):
    """``traj.prepare()`` when the trajectory has that method (work done once per run, e.g.
    ``MinSnap``'s solve), else ``traj``."""
    prep = getattr(traj, "prepare", None)
    return prep() if callable(prep) else traj


def minsnap_coefficients(points, times):
    """``MinSnap``'s polynomial coefficients, shape ``(n − 1, 8, 3)``: segment ``i``, power
    ``k`` of the normalised time ``τ = (t − t_i)/h_i``, axis x, y, z.

    Solves the ``8 (n − 1)`` continuity system once for the three axes (one matrix, three
    right-hand sides) with ``jnp.linalg.solve``, so ``points`` and ``times`` may be traced."""
    points, times = jnp.asarray(points), jnp.asarray(times)
    dtype = jnp.result_type(points, times)
    n = points.shape[0]
    a0, rows, cols, orders, pos_rows = _minsnap_system(n)
    h = jnp.diff(times).astype(dtype)
    # p_i^(j)(1)/h_i^j = p_{i+1}^(j)(0)/h_{i+1}^j, multiplied by h_i^j: entries stay O(1)
    ratio = h[:-1] / h[1:]
    knot = cols // _ORDER - 1
    vals = -(ratio[knot] ** orders) * jnp.asarray(_FALL[orders, orders], dtype)
    a = jnp.asarray(a0, dtype=dtype).at[rows, cols].set(vals)
    b = jnp.zeros((a0.shape[0], 3), dtype=dtype)
    b = b.at[pos_rows[:, 0]].set(points[:-1].astype(dtype)).at[pos_rows[:, 1]].set(points[1:].astype(dtype))
    return jnp.linalg.solve(a, b).reshape(n - 1, _ORDER, 3)


@register("trajectory")
@pytree_dataclass
class MinSnap:
    """Minimum-snap piecewise 7th-order polynomials through ``points`` reached at ``times``,
    at rest at the first and last point (Mellinger & Kumar 2011).

    Per axis, the trajectory minimises the snap integral ``∫ ‖p⁗(t)‖² dt`` over
    ``[times[0], times[-1]]`` subject to passing every point at its time and to zero
    velocity, acceleration and jerk at both ends (D. Mellinger, V. Kumar, "Minimum snap
    trajectory generation and control for quadrotors", ICRA 2011).  The minimiser has
    ``p⁽⁸⁾ = 0`` on each segment and is C⁶ at the interior points (the optimality
    conditions there), so it is computed not from the quadratic program's KKT system but
    from the equivalent square *continuity system*: per segment the 8 coefficients of
    ``p(τ) = Σ c_k τ^k`` in the normalised time ``τ = (t − t_i)/h_i`` (for conditioning),
    2 position conditions per segment, 3 rest conditions at each end and continuity of
    derivatives 1..6 at each interior point: ``8 (n − 1)`` linear equations, one matrix for
    the three axes (``minsnap_coefficients``, solved in JAX, so ``points`` and ``times``
    may be traced; a run solves it once, before its scan: ``prepare``).  Before
    ``times[0]`` the first point is held, after ``times[-1]`` the last.  Default: a 1 m
    square at 1 m in 2.5 s legs from the default initial position (peak speed about
    0.9 m/s, acceleration 0.8 m/s²), gentle for a Crazyflie.
    """

    name = "minsnap"

    points: Leaf = leaf(
        ((0.0, 0.0, 1.0), (1.0, 0.0, 1.0), (1.0, 1.0, 1.0), (0.0, 1.0, 1.0), (0.0, 0.0, 1.0)),
        "waypoints, one row x, y, z each (default: a 1 m square at 1 m from the default start)",
        "m",
        shape=(5, 3),
        variable_rows=True,
    )
    times: Leaf = leaf(
        (0.0, 2.5, 5.0, 7.5, 10.0),
        "arrival times, increasing (default: 2.5 s legs, peak speed about 0.9 m/s)",
        "s",
        shape=(5,),
        variable_rows=True,
    )
    yaw: Leaf = leaf(math.radians(5.0), "desired yaw ψd", "rad")

    def check(self, cfg, key: str) -> None:
        """Cross-field rules (``quadjax.config.validate``), as ``Waypoints``': at least 2 rows
        of x, y, z, one time per row, strictly increasing times (concrete values)."""
        _check_points_times(self.points, self.times, key)

    def coefficients(self):
        """The coefficients ``(n − 1, 8, 3)`` (``minsnap_coefficients``)."""
        return minsnap_coefficients(self.points, self.times)

    def prepare(self) -> PiecewisePolynomial:
        """The same trajectory with its coefficients solved once: ``rollout`` calls it before
        the scan, so a run solves the system once instead of at every step."""
        coef = self.coefficients()
        return PiecewisePolynomial(jnp.asarray(self.times, dtype=coef.dtype), coef, self.yaw)

    def __call__(self, t):
        return self.prepare()(t)


@pytree_dataclass
class PiecewisePolynomial:
    """Polynomial segments ``p(τ) = Σ_k coef[i, k] τ^k`` in the normalised time ``τ = (t −
    times[i])/h_i`` (``MinSnap.prepare``): ``times`` (n,), ``coef`` (n − 1, 8, 3), ``yaw``;
    the first point is held before ``times[0]`` and the last after ``times[-1]``."""

    times: Any
    coef: Any
    yaw: Any

    def __call__(self, t):
        coef, times = self.coef, self.times
        n = times.shape[0]
        i = jnp.clip(jnp.searchsorted(times, t, side="right") - 1, 0, n - 2)
        t_a = times[i]
        h = times[i + 1] - t_a
        tau = jnp.clip((t - t_a) / h, 0.0, 1.0)
        c = coef[i]  # (8, 3)
        powers = jnp.stack([jnp.ones_like(tau)] + [tau**k for k in range(1, _ORDER)])  # τ^0 .. τ^7
        zero = jnp.zeros((2,), powers.dtype)
        d1 = jnp.asarray(_FALL[1], powers.dtype) * jnp.concatenate([zero[:1], powers[:-1]])  # d/dτ τ^k = k τ^(k−1)
        d2 = jnp.asarray(_FALL[2], powers.dtype) * jnp.concatenate([zero, powers[:-2]])  # k (k − 1) τ^(k−2)
        pos = powers @ c
        inside = ((t >= times[0]) & (t <= times[-1])).astype(pos.dtype)  # rest outside
        vel = inside * (d1 @ c) / h
        acc = inside * (d2 @ c) / h**2
        return TrajectoryPoint(pos, vel, acc, self.yaw + 0.0 * t)


@pytree_dataclass
class Custom:
    """Any pure JAX function ``fn(t) -> (position (3,), yaw)``; derivatives by ``jvp``.

    ``fn`` is static (part of the compiled program); close over constants, or make it a
    pytree of your own to sweep its numbers.
    """

    name = "custom"

    fn: Callable = static(None, "pure function t -> (position (3,), yaw)")

    def __call__(self, t):
        pos, vel, acc = _from_position(lambda tt: self.fn(tt)[0], t)
        return TrajectoryPoint(pos, vel, acc, jnp.asarray(self.fn(t)[1], dtype=pos.dtype))
