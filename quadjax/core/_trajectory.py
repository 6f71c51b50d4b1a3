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
from typing import NamedTuple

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
        pts, times = np.asarray(self.points), np.asarray(self.times)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
            raise ConfigError(f"{key}.points", pts.tolist(), "must be at least 2 rows of x, y, z")
        if times.shape != (pts.shape[0],):
            raise ConfigError(f"{key}.times", times.tolist(), f"must have one time per point ({pts.shape[0]})")
        if not np.all(np.diff(times) > 0):
            raise ConfigError(f"{key}.times", times.tolist(), "must be strictly increasing")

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
