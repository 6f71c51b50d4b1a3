"""Control latency: the controller sees the measurement ``latency.delay`` seconds old.

The delay is a leaf (sweepable, differentiable, tunable); fractional steps are
interpolated linearly between the two stored measurements around it.  The measurements
live in a shift register (the *delay line*) carried in the loop's ``State``; its capacity
``latency.buffer`` (steps) is static.  ``buffer = 0`` means no delay line: the step is
then the program without latency (nothing stored, nothing computed).  The checked entry
points size it from a concrete ``delay`` (``sized``); sweeps and tuning size it from the
largest delay they will run.  See ``docs/model.md`` (Control latency).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from ._fields import Leaf, leaf, pytree_dataclass, static

__all__ = ["Latency", "init_line", "push_and_read", "line_size", "sized", "concrete_delay", "HEADROOM"]

#: Steps added to ``ceil(delay / dt)`` when the delay line is sized automatically (the
#: interpolation reads one step past the delay; one more absorbs rounding).
HEADROOM = 2


@pytree_dataclass
class Latency:
    """The end-to-end loop delay (sensing, computing, actuating) and its delay line."""

    delay: Leaf = leaf(
        0.0,
        "end-to-end loop delay: the controller sees the measurement this long ago "
        "(fractions of sim.dt interpolated linearly); 0: none",
        "s",
        check="nonneg",
    )
    buffer: int = static(
        0,
        "capacity of the delay line in steps (the largest delay it holds is buffer * sim.dt); "
        "0: sized from a concrete latency.delay by simulate, sweeps and tuning "
        "(ceil(delay / dt) + 2), no delay line when the delay is 0",
        check="ge0",
        unit="steps",
    )


def concrete_delay(lat) -> float | None:
    """The delay as a float (the largest, for a batched one), or ``None`` when traced."""
    try:
        return float(np.max(np.asarray(lat.delay, dtype=np.float64)))
    except (TypeError, jax.errors.ConcretizationTypeError, jax.errors.TracerArrayConversionError):
        return None


def line_size(delay: float, dt: float, steps: int) -> int:
    """The automatic capacity for delays up to ``delay`` seconds: ``ceil(delay / dt) +
    HEADROOM`` steps, at most ``steps`` (the run's number of steps); 0 for no delay."""
    if not delay > 0:
        return 0
    return int(min(math.ceil(delay / dt - 1e-9) + HEADROOM, max(steps, 1)))


def sized(cfg, delay: float | None = None):
    """``cfg`` with a delay line for delays up to ``delay`` (default: the config's own
    concrete delay) when ``latency.buffer`` is 0; unchanged otherwise (a set buffer, no
    delay, or a traced one)."""
    lat = cfg.latency
    if lat.buffer:
        return cfg
    d = concrete_delay(lat) if delay is None else delay
    if d is None or not d > 0:
        return cfg
    from ._simulate import num_steps

    n = line_size(d, cfg.sim.dt, num_steps(cfg.sim))
    return dataclasses.replace(cfg, latency=dataclasses.replace(lat, buffer=n)) if n else cfg


def _row(m):
    return jnp.concatenate([jnp.ravel(x) for x in m])


def init_line(buffer: int, first):
    """The delay line at ``t = 0``: ``buffer + 1`` slots all holding ``first`` (a tuple of
    arrays: the measurement of the initial state), so the first steps see the initial state."""
    row = _row(first)
    return jnp.broadcast_to(row, (buffer + 1,) + row.shape)


@jax.custom_jvp
def _lerp(a, b, f):
    """``a + f (b - a)``, and exactly ``a`` (``b``) where ``f == 0`` (``f == 1``): an
    integer delay reads the stored bits; its derivative in ``f`` is ``b - a`` everywhere,
    ``f = 0`` and ``f = 1`` included."""
    return jnp.where(f == 0, a, jnp.where(f == 1, b, a + f * (b - a)))


@_lerp.defjvp
def _lerp_jvp(primals, tangents):
    a, b, f = primals
    da, db, df = tangents
    return _lerp(a, b, f), da + f * (db - da) + df * (b - a)


def push_and_read(line, k, meas, delay, dt):
    """Push this step's measurement ``meas`` (a tuple of arrays) into the front of the
    delay line ``line`` (slot ``j`` holds the measurement ``j`` steps old; the oldest drops
    out) and read the one ``delay`` seconds old: ``(new line, delayed meas)``.  A shift, not
    a ring index: the read position depends on the delay alone, so an unbatched delay reads
    with a plain slice even when the loop is vmapped (``k`` is unused; kept for the caller).

    With ``D = delay / dt`` (an integer to within rounding counts as that integer),
    ``n = floor(D)``, ``f = D - n``: ``(1 - f) m[k - n] + f m[k - n - 1]``.  ``D`` is
    clamped to ``[0, buffer]``: a delay beyond the capacity reads the oldest slot (the
    checked entry points refuse such a concrete delay); at the capacity itself ``n =
    buffer - 1, f = 1``, so the derivative there is the one from below."""
    slots = line.shape[0]
    cap = slots - 1
    row = _row(meas).astype(line.dtype)
    line = jnp.concatenate([row[None], line[:-1]], axis=0)
    d = jnp.asarray(delay, line.dtype) / dt
    r = jnp.round(d)
    eps = jnp.finfo(line.dtype).eps
    snap = jnp.where(jnp.abs(d - r) <= 8 * eps * jnp.maximum(1.0, d), r, d)
    d = d + jax.lax.stop_gradient(snap - d)  # value: snap; derivative: 1/dt
    # clamped to [0, cap] with where, not clip: at a bound the derivative is the inside one
    # (clip's maximum would halve it at delay 0)
    d = jnp.where(d < 0, 0.0, jnp.where(d > cap, float(cap), d))
    n = jnp.minimum(jnp.floor(jax.lax.stop_gradient(d)), cap - 1)  # at the capacity: f = 1 of the last pair
    f = d - n
    n = n.astype(jnp.int32)
    n1 = n + 1
    a = jax.lax.dynamic_index_in_dim(line, n, 0, keepdims=False)
    b = jax.lax.dynamic_index_in_dim(line, n1, 0, keepdims=False)
    out = _lerp(a, b, f)
    parts, i = [], 0
    for m in meas:
        size = int(np.prod(jnp.shape(m)))
        parts.append(out[i : i + size].reshape(jnp.shape(m)).astype(jnp.result_type(m)))
        i += size
    return line, tuple(parts)
