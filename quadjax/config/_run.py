"""The checked entries to the core: ``simulate`` and ``init_state`` check a config's
concrete values (as the command line does), refuse a log that would not fit in memory and
warn about settings that cannot act, then run the core's compiled program unchanged."""

from __future__ import annotations

import jax.numpy as jnp

from ..core._simulate import Checkpoint, Result, State, float_dtype, initial_state, run
from ._advice import advise_run
from ._memory import check_log_memory
from ._validate import validate

__all__ = ["simulate", "init_state"]


def init_state(cfg, dtype=None) -> State:
    """The state at ``t = 0`` for ``step_state``; ``dtype`` as in ``simulate``."""
    dtype = jnp.dtype(dtype or float_dtype())
    validate(cfg, dtype)
    return initial_state(cfg, dtype)


def simulate(
    cfg, *, log: bool = True, dtype=None, jit: bool = True, checkpoint=Checkpoint(), memory_budget=None
) -> Result:
    """Simulate the closed loop over ``cfg.sim.duration``.

    Args:
      cfg: the configuration (a pytree; may hold traced values under ``vmap``/``grad``).
        Its concrete values are checked first (as the command line does), and settings
        that cannot act are warned about (``quadjax.config.advice``).
      log: keep the decimated time series (``Result.log``); ``False`` keeps only the
        metrics (what sweeps and tuning use).
      dtype: float dtype of the computation; default float64 when x64 is enabled,
        float32 otherwise.
      jit: compile (default).  ``jit=False`` runs the same code op by op.
      checkpoint: reverse-mode checkpointing of a ``log=False`` run (``Checkpoint``), or
        ``None`` for a plain scan.
      memory_budget: bytes (or ``"16G"``) the log may take; a larger one is refused
        before compiling (``ConfigError`` with the estimate).  Default
        ``$QUADJAX_MEMORY_BUDGET``, else ``min(8 GiB, half the physical memory)``
        (``quadjax.config._memory``).

    Returns:
      ``Result(metrics, log, final, config)``; ``config`` is ``cfg`` (under ``vmap`` its
      leaves are batched like the metrics).
    """
    dtype = jnp.dtype(dtype or float_dtype())
    validate(cfg, dtype)
    if log:
        check_log_memory(cfg, dtype, memory_budget)
    advise_run(cfg)
    return run(cfg, log=log, dtype=dtype, jit=jit, checkpoint=checkpoint)
