"""The optimizer side of tuning: which optax transformations ``quadjax.tune`` accepts and
how their ``update`` is called (optimizers with extra arguments such as ``optax.lbfgs`` get
``value=``, ``grad=`` and ``value_fn=``), their initial state, and how a step's cost is
labelled (``exact`` or ``smoothed, ε=...``)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax

from ..core._errors import ConfigError

__all__ = ["check_optimizer", "optimizer_update", "initial_state", "mode_text"]


def check_optimizer(opt) -> None:
    """An optax ``GradientTransformation`` (``init``, ``update``), or a ``ConfigError``."""
    if not (callable(getattr(opt, "init", None)) and callable(getattr(opt, "update", None))):
        raise ConfigError(
            "optimizer",
            type(opt).__name__,
            "must be an optax GradientTransformation (optax.adam(0.2), "
            "optax.sgd(...), optax.lbfgs(), ...) with init and update",
        )


def optimizer_update(opt, g, state, theta, value, value_fn):
    """``opt.update`` with what it may need: optimizers with extra arguments (optax's
    ``GradientTransformationExtraArgs``: ``optax.lbfgs``, line searches,
    ``reduce_on_plateau``) also get ``value=``, ``grad=`` and ``value_fn=``."""
    if not isinstance(opt, optax.GradientTransformationExtraArgs):
        return opt.update(g, state, theta)
    try:
        return opt.update(g, state, theta, value=value, grad=g, value_fn=value_fn)
    except TypeError as exc:
        raise ConfigError(
            "optimizer",
            type(opt).__name__,
            "its update needs arguments quadjax cannot give: supported are "
            f"optax transformations whose update takes at most value=, grad=, value_fn= ({exc})",
        ) from None


def initial_state(opt, theta):
    """``opt.init`` per start, cast to the dtypes its ``update`` returns (found on a cheap
    quadratic): otherwise an optimizer such as ``optax.lbfgs`` retraces the whole
    simulation at the second step."""
    state = jax.vmap(opt.init)(theta)
    p = theta[0]
    quad = lambda q: jnp.sum(q * q)  # noqa: E731
    try:
        out = jax.eval_shape(lambda: optimizer_update(opt, 2 * p, opt.init(p), p, quad(p), quad)[1])
        return jax.tree.map(lambda x, o: x if o.weak_type else jnp.asarray(x, o.dtype), state, out)
    except (ValueError, TypeError, ConfigError):  # another structure: keep init's
        return state


def mode_text(smooth: bool, eps: float) -> str:
    """How the cost is computed at this step: ``"exact"`` or ``"smoothed, ε=1.0e-03"``."""
    return f"smoothed, ε={eps:.1e}" if smooth else "exact"
