"""The pre-flight memory estimate: a run whose logs would not fit the memory budget is
refused before anything is compiled, with the estimate and what to change.

A logged run keeps ``N // sim.log_every`` samples of the per-step ``Record``; its size
per sample is read from the ``Record`` structure itself (``jax.eval_shape`` of one
control step, nothing counted by hand), so a model or mechanism that logs more is
estimated right.  The budget is, first found: the ``memory_budget`` argument, the
command line's ``--memory-budget``, the ``QUADJAX_MEMORY_BUDGET`` environment variable
(bytes, or with a unit: ``16G``, ``512MiB``), else ``min(8 GiB, half the physical
memory)``.  A ``log=False`` run keeps no series and is never refused.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import math
import os
import re

import jax
import jax.numpy as jnp
import numpy as np

from ..core._errors import ConfigError

__all__ = [
    "ENV_VAR",
    "memory_budget",
    "parse_bytes",
    "log_bytes",
    "check_log_memory",
    "check_batch_memory",
    "budget_override",
    "format_bytes",
]

ENV_VAR = "QUADJAX_MEMORY_BUDGET"
GIB = 2**30
_UNITS = {
    "": 1,
    "b": 1,
    "k": 1e3,
    "kb": 1e3,
    "kib": 2**10,
    "m": 1e6,
    "mb": 1e6,
    "mib": 2**20,
    "g": 1e9,
    "gb": 1e9,
    "gib": 2**30,
    "t": 1e12,
    "tb": 1e12,
    "tib": 2**40,
}
_SIZE = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([a-zA-Z]*)\s*$")
#: An upper bound of one logged sample (the paper's Record is 35 numbers, 140 B in
#: float32): runs whose samples fit the budget at this size are not traced to be measured.
COARSE_RECORD = 64 * 2**10
_OVERRIDE: contextvars.ContextVar[float | None] = contextvars.ContextVar("quadjax_memory_budget", default=None)


def parse_bytes(text, key: str = ENV_VAR) -> float:
    """``"16G"``, ``"512MiB"``, ``"2e9"`` or a number, in bytes (> 0); else a ``ConfigError``."""
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        value = float(text)
    else:
        m = _SIZE.match(text) if isinstance(text, str) else None
        unit = m.group(2).lower() if m else None
        if m is None or unit not in _UNITS:
            raise ConfigError(key, text, "must be a size in bytes, e.g. 8e9, 16G, 512MiB")
        value = float(m.group(1)) * _UNITS[unit]
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(key, text, "must be a size in bytes > 0, e.g. 8e9, 16G, 512MiB")
    return value


def physical_memory() -> float | None:
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return None


def default_budget() -> float:
    """``min(8 GiB, half the physical memory)``."""
    ram = physical_memory()
    return min(8.0 * GIB, ram / 2) if ram else 8.0 * GIB


def memory_budget(budget=None) -> float:
    """The budget in bytes: ``budget``, else ``--memory-budget``, else ``$QUADJAX_MEMORY_BUDGET``,
    else ``default_budget()``."""
    if budget is not None:
        return parse_bytes(budget, "memory_budget")
    override = _OVERRIDE.get()
    if override is not None:
        return override
    env = os.environ.get(ENV_VAR)
    return parse_bytes(env) if env not in (None, "") else default_budget()


@contextlib.contextmanager
def budget_override(budget):
    """Within the block, ``memory_budget()`` is ``budget`` (bytes; ``None``: no change)."""
    token = _OVERRIDE.set(None if budget is None else parse_bytes(budget, "--memory-budget"))
    try:
        yield
    finally:
        _OVERRIDE.reset(token)


def format_bytes(n: float) -> str:
    for unit, size in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} B"


def _spec(x):
    return jax.ShapeDtypeStruct(jnp.shape(x), jnp.result_type(x))


@functools.lru_cache(maxsize=128)
def _record_bytes(treedef, specs: tuple, dtype) -> int:
    from ..core import _loop

    def one_step(leaves):
        cfg = _loop.cast(jax.tree_util.tree_unflatten(treedef, leaves), dtype)
        return _loop.step(cfg, _loop.init(cfg, dtype))[1]

    rec = jax.eval_shape(one_step, list(specs))
    return int(sum(math.prod(r.shape) * np.dtype(r.dtype).itemsize for r in jax.tree_util.tree_leaves(rec)))


def record_bytes(cfg, dtype) -> int:
    """Bytes of one logged sample (one ``Record``) of ``cfg`` in ``dtype``."""
    leaves, treedef = jax.tree_util.tree_flatten(cfg)
    args = (treedef, tuple(_spec(x) for x in leaves), jnp.dtype(dtype))
    try:
        hash(args)
    except TypeError:  # a static field that cannot be hashed: no cache
        return _record_bytes.__wrapped__(*args)
    return _record_bytes(*args)


def log_bytes(cfg, dtype) -> int:
    """Bytes of the log of ``simulate(cfg, log=True)``: samples x bytes per ``Record``."""
    from ._config import num_steps

    return (num_steps(cfg.sim) // cfg.sim.log_every) * record_bytes(cfg, dtype)


def check_log_memory(cfgs, dtype, budget=None) -> int:
    """``ConfigError`` if the logs of the runs of ``cfgs`` (one config or several, kept
    together) would exceed the budget; their bytes otherwise (-1 when even
    ``COARSE_RECORD`` bytes per sample fit, the exact size then not computed)."""
    from ._config import num_steps

    cfgs = [cfgs] if not isinstance(cfgs, (list, tuple)) else list(cfgs)
    limit = memory_budget(budget)
    samples = sum(num_steps(c.sim) // c.sim.log_every for c in cfgs)
    if samples * COARSE_RECORD <= limit:  # far inside the budget: no need to trace a step
        return -1
    total = sum(log_bytes(c, dtype) for c in cfgs)
    if total <= limit:
        return total
    c = cfgs[0]
    n = num_steps(c.sim)
    fit = max(1, math.ceil(c.sim.log_every * total / limit))
    runs = f" x {len(cfgs)} runs" if len(cfgs) > 1 else ""
    raise ConfigError(
        "sim.duration",
        c.sim.duration,
        f"a logged run of {n:.4g} steps keeps {n // c.sim.log_every:.4g} samples x {record_bytes(c, dtype)} B{runs} "
        f"= {format_bytes(total)} of logs, over the memory budget "
        f"of {format_bytes(limit)}; set sim.log_every >= {fit}, "
        f"run without logs (log=False), shorten sim.duration, or raise the budget ({_how_to_raise()})",
    )


def check_batch_memory(members: int, per_member: float, key: str, budget=None) -> None:
    """``ConfigError`` naming ``key`` (the option giving the batch) if ``members`` x
    ``per_member`` bytes exceed the budget."""
    limit = memory_budget(budget)
    if members * per_member > limit:
        fit = max(1, int(limit // per_member))
        raise ConfigError(
            key,
            members,
            f"{members} members x {format_bytes(per_member)} = {format_bytes(members * per_member)}, "
            f"over the memory budget of {format_bytes(limit)}; use a chunk of at most {fit} or raise the budget "
            f"({_how_to_raise()})",
        )


def _how_to_raise() -> str:
    return f"memory_budget= in Python, --memory-budget on the command line, or ${ENV_VAR}"
