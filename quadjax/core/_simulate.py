"""Whole horizons: ``simulate`` (one ``jit``-compiled ``lax.scan``), ``rollout`` and the
public stepping API ``init_state`` / ``step_state``.

Metrics are accumulated in the scan carry, so a run with ``log=False`` (what sweeps and
tuning use) never stores a trajectory.  The choices in a config (its variant types and
sizes) are static: each combination compiles once.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from . import _loop
from ._latency import sized
from ._loop import Record, State
from ._metrics import Metrics, finalize
from ._resources import release_if_near_limit
from ._trajectory import prepared

__all__ = ["run", "rollout", "initial_state", "step_state", "num_steps", "Result", "Log", "Checkpoint", "float_dtype"]

#: The decimated time series of a run: a ``Record`` whose fields have a leading time axis.
Log = Record


class Result(NamedTuple):
    metrics: Metrics  # the indices (see Metrics)
    log: Log | None  # one row every sim.log_every steps (None with log=False)
    final: State  # the state after the last step
    config: Any = None  # the config it ran (as given to simulate; None where a Result is built otherwise)


@dataclasses.dataclass(frozen=True)
class Checkpoint:
    """Reverse-mode memory for ``log=False`` runs: the time scan as segments of
    ``segment`` steps (default: 40 in float32, 20 in float64), each ``jax.checkpoint``-ed,
    and with ``per_step`` each step inside a segment too.  Reverse mode then stores one
    carry per segment plus one step's residuals, for about one extra forward pass.
    When that would be more than ``max_stored`` segment carries (long horizons), the
    segments are grouped ``isqrt(#segments)`` at a time into checkpointed super-segments,
    so the stored carries grow as the square root of the horizon (one more forward pass
    over those horizons); ``max_stored=None`` never groups.  The forward values are the
    same bits whatever the scheme (tested).  ``checkpoint=None`` in ``simulate`` is a
    plain scan (O(N) residuals)."""

    segment: int | None = None
    per_step: bool = True
    max_stored: int | None = 512

    def __post_init__(self):
        for name in ("segment", "max_stored"):
            v = getattr(self, name)
            if v is not None and (not isinstance(v, int) or isinstance(v, bool) or v < 1):
                raise ValueError(f"Checkpoint.{name} = {v!r}: must be a positive integer or None")


def float_dtype():
    """The default float dtype (float64 if ``jax_enable_x64`` is on, else float32)."""
    import numpy as np

    return jnp.dtype(jax.dtypes.canonicalize_dtype(np.float64))


def num_steps(sim) -> int:
    """Number of control steps ``N = round(T / dt)`` (static)."""
    return int(round(sim.duration / sim.dt))


def initial_state(cfg, dtype) -> State:
    """The state at ``t = 0`` (no checks: ``quadjax.config.init_state`` checks the config first).

    A concrete ``latency.delay > 0`` with ``latency.buffer = 0`` gets a delay line sized
    for it (``core._latency.sized``); ``step_state`` reads its capacity from the state."""
    dtype = jnp.dtype(dtype)
    return _loop.init(_loop.cast(sized(cfg), dtype), dtype)


def step_state(cfg, state: State):
    """One control step: ``(next state, Record)`` (pure; jit it for speed)."""
    return _loop.step(_loop.cast(cfg, state.plant.pos.dtype), state)


def _scan(f, carry, n: int):
    return jax.lax.scan(lambda c, _: (f(c), None), carry, None, length=n)[0] if n else carry


def _segments(f, carry, n: int, ck: Checkpoint, dtype):
    seg = ck.segment or (40 if jnp.dtype(dtype).itemsize <= 4 else 20)
    seg = max(1, min(seg, n))
    n_seg, rest = divmod(n, seg)
    inner = jax.checkpoint(f, prevent_cse=False) if ck.per_step else f
    segment = jax.checkpoint(lambda c: _scan(inner, c, seg), prevent_cse=False)
    if ck.max_stored is not None and n_seg > ck.max_stored:
        group = math.isqrt(n_seg)  # super-segments of ~sqrt(#segments) segments: O(sqrt N) carries stored
        n_sup, n_seg = divmod(n_seg, group)
        carry = _scan(jax.checkpoint(lambda c: _scan(segment, c, group), prevent_cse=False), carry, n_sup)
    carry = _scan(segment, carry, n_seg)
    return _scan(f, carry, rest)


def rollout(cfg, state: State, steps: int, *, log_every: int | None = None, checkpoint=Checkpoint()):
    """``steps`` control steps from ``state`` (``cfg`` already cast, e.g. by ``init_state``'s
    dtype): ``(final state, Log or None)``.  ``log_every=None`` keeps no series.  A
    trajectory with a ``prepare()`` (``MinSnap``) is prepared once, before the scan."""
    cfg = cfg.replace(trajectory=prepared(cfg.trajectory))
    step = functools.partial(_loop.step, cfg)
    if log_every is None:
        if checkpoint is None:
            return jax.lax.scan(lambda c, _: (step(c)[0], None), state, None, length=steps)[0], None
        return _segments(lambda c: step(c)[0], state, steps, checkpoint, state.plant.pos.dtype), None
    n_blocks, rest = divmod(steps, log_every)

    def block(c, _):
        c, rec = step(c)
        if log_every > 1:
            c = jax.lax.scan(lambda cc, _: (step(cc)[0], None), c, None, length=log_every - 1)[0]
        return c, rec

    state, log = jax.lax.scan(block, state, None, length=n_blocks)
    if rest:
        state = jax.lax.scan(lambda c, _: (step(c)[0], None), state, None, length=rest)[0]
    return state, log


def pruned(cfg):
    """``cfg`` with a disturbance that skips what its concrete numbers make zero
    (``pruned()``: ``Turbulence``'s channels of zero standard deviation), the same numbers."""
    p = getattr(cfg.disturbance, "pruned", None)
    return cfg if p is None else dataclasses.replace(cfg, disturbance=p())


def _run(cfg, log: bool, dtype, checkpoint) -> Result:
    cfg = _loop.cast(cfg, dtype)
    final, series = rollout(
        cfg,
        _loop.init(cfg, dtype),
        num_steps(cfg.sim),
        log_every=cfg.sim.log_every if log else None,
        checkpoint=checkpoint,
    )
    return Result(finalize(final.acc), series, final)


_run_jit = jax.jit(_run, static_argnames=("log", "dtype", "checkpoint"))


def run(cfg, *, log: bool = True, dtype=None, jit: bool = True, checkpoint=Checkpoint()) -> Result:
    """``quadjax.simulate`` without its checks (the config is assumed valid): one compiled
    ``lax.scan`` over the horizon; ``Result.config`` is ``cfg``.  A concrete
    ``latency.delay > 0`` with ``latency.buffer = 0`` runs with a delay line sized for it
    (``core._latency.sized``; ``Result.config`` keeps ``buffer = 0``)."""
    dtype = jnp.dtype(dtype or float_dtype())
    c = pruned(sized(cfg))
    release_if_near_limit()
    r = _run_jit(c, log=log, dtype=dtype, checkpoint=checkpoint) if jit else _run(c, log, dtype, checkpoint)
    return r._replace(config=cfg)  # outside the compiled program: the numbers are untouched
