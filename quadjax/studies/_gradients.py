"""Gradients of a closed-loop cost in forward or reverse mode, chosen by size.

A cost through ``simulate`` is a scan of N steps.  Reverse mode (``jax.value_and_grad``
through ``simulate``'s default ``Checkpoint()``) costs about one forward pass to
rematerialise the residuals plus the backward pass, whatever the number P of tuned
leaves; forward mode (``jax.jvp`` along the P basis vectors, vmapped) is one scan that
carries P tangents, no residuals.  Measured (``benchmarks/gradients.py``, 10 s horizon,
six leaves; ``benchmarks/README.md``): at batch 1 forward mode costs ~2.6-2.8 forward
runs and reverse mode ~4.6-4.8; at batch 64 reverse mode ~4.3-4.9 and forward mode
~4.7 (float64) to ~8.3 (float32).  So ``mode="auto"`` takes forward mode when P
is small (``FORWARD_MAX_LEAVES``) and the batch the cost is vmapped over is small
(``FORWARD_MAX_BATCH``), reverse mode otherwise.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

__all__ = ["value_and_grad", "gradient_mode", "GRAD_MODES", "FORWARD_MAX_LEAVES", "FORWARD_MAX_BATCH"]

GRAD_MODES = ("auto", "forward", "reverse")
#: ``auto`` uses forward mode up to this many scalar parameters ...
FORWARD_MAX_LEAVES = 8
#: ... and up to this many members in the batch the gradient is vmapped over.
FORWARD_MAX_BATCH = 8


def gradient_mode(mode: str, leaves: int, batch: int = 1) -> str:
    """``"forward"`` or ``"reverse"``: what ``mode`` means for ``leaves`` scalar
    parameters and a gradient vmapped over ``batch`` members."""
    from ..core._errors import ConfigError

    if mode not in GRAD_MODES:
        raise ConfigError("grad_mode", mode, "one of " + ", ".join(GRAD_MODES))
    if mode != "auto":
        return mode
    return "forward" if leaves <= FORWARD_MAX_LEAVES and batch <= FORWARD_MAX_BATCH else "reverse"


def _forward(cost: Callable) -> Callable:
    def vg(theta, *args):
        flat, unravel = ravel_pytree(theta)
        basis = jnp.eye(flat.shape[0], dtype=flat.dtype)

        def along(v):
            return jax.jvp(lambda f: cost(unravel(f), *args), (flat,), (v,))

        val, dvals = jax.vmap(along, out_axes=(None, 0))(basis)
        return val, unravel(dvals)

    return vg


def value_and_grad(cost: Callable, mode: str = "auto", batch: int = 1) -> Callable:
    """``vg(theta, *args) -> (cost(theta, *args), d cost / d theta)`` for a scalar ``cost``.

    Args:
      cost: a scalar function of a pytree ``theta`` (e.g. log-parameters) and further
        arguments that are not differentiated.
      mode: ``"forward"`` (jvp over the basis of ``theta``'s leaves, vmapped: one scan
        carrying the tangents), ``"reverse"`` (``jax.value_and_grad``; through
        ``simulate`` that is its checkpointed scan) or ``"auto"`` (``gradient_mode``).
      batch: the number of members the returned function will be vmapped over (for
        ``"auto"``).

    The two modes agree to rounding (float64: ~1e-12 relative on the paper preset).
    """
    gradient_mode(mode, 0)  # a ConfigError for an unknown mode

    def vg(theta, *args):
        size = sum(int(np.size(x)) for x in jax.tree_util.tree_leaves(theta))
        if gradient_mode(mode, size, batch) == "forward":
            return _forward(cost)(theta, *args)
        return jax.value_and_grad(cost)(theta, *args)

    return vg
