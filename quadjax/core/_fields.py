"""Field helpers for the parameter records: frozen dataclasses registered as pytrees.

Numbers are leaves (so ``vmap`` can sweep them and ``grad`` can tune them); choices are
static metadata resolved before tracing; sizes are static.  Every field carries metadata
read by the key-path module (validation) and by the generated ``docs/config.md``:

* ``doc``: what it is, with frame and unit;
* ``shape``: ``()``, ``(3,)`` (per axis: roll φ, pitch θ, yaw ψ) or another fixed shape;
* ``check``: the allowed range, one of ``positive``, ``nonneg``, ``any``, ``ge1``, ``ge0``
  (integer ≥ 1, ≥ 0);
* ``choices``: for static fields that take one of a few values.

A field whose value is itself a record (a mechanism's differentiator) is a ``child``.
"""

from __future__ import annotations

import dataclasses
import typing

import jax
import numpy as np

__all__ = ["leaf", "static", "child", "choice", "key_leaf", "pytree_dataclass", "Leaf"]

#: The type of a numeric field: a float64 NumPy array as stored by default, a JAX array
#: under ``jit``/``vmap``/``grad``, or a Python number set by hand.
Leaf: typing.TypeAlias = "jax.Array | np.ndarray | float"


def leaf(default, doc: str, unit: str = "-", shape=(), check: str = "any", variable_rows: bool = False):
    """A numeric (traced) field, stored as a float64 NumPy array by default.

    ``variable_rows``: the leading dimension of ``shape`` is only the default's (a list
    of waypoints may be longer or shorter)."""
    if shape == ():
        factory = lambda: np.asarray(default, dtype=np.float64)  # noqa: E731
    else:
        factory = lambda: np.broadcast_to(np.asarray(default, dtype=np.float64), shape).copy()  # noqa: E731
    return dataclasses.field(
        default_factory=factory,
        metadata=dict(kind="leaf", doc=doc, unit=unit, shape=tuple(shape), check=check, variable_rows=variable_rows),
    )


def static(default, doc: str, choices=None, check: str = "any", unit: str = "-", maximum: int | None = None):
    """A static (compile-time) field: a choice or a size (``maximum``: the largest size)."""
    return dataclasses.field(
        default=default,
        metadata=dict(kind="static", doc=doc, choices=choices, check=check, unit=unit, static=True, maximum=maximum),
    )


def child(factory, doc: str):
    """A field holding another record (its leaves are leaves of this one)."""
    return dataclasses.field(default_factory=factory, metadata=dict(kind="child", doc=doc))


def key_leaf(seed: int = 0):
    """A PRNG key (raw uint32 key data; never cast to float).  Set with ``seed``."""
    return dataclasses.field(
        default_factory=lambda: np.asarray(jax.random.key_data(jax.random.key(seed))),
        metadata=dict(
            kind="key",
            doc="PRNG key data (set it with the `seed` key in config files)",
            unit="-",
            shape=(2,),
            check="any",
        ),
    )


@typing.dataclass_transform(frozen_default=True, eq_default=False, field_specifiers=(dataclasses.field,))
def pytree_dataclass(cls):
    """``@dataclass(frozen=True)`` registered with ``jax.tree_util`` (static fields as
    metadata)."""
    cls = dataclasses.dataclass(frozen=True, eq=False)(cls)
    return jax.tree_util.register_dataclass(cls)


def choice(factory, doc: str, family: str):
    """A field holding one variant of ``family`` (a mechanism, a model, ...): the object is
    the choice and carries its own numbers.  Set by name at the edge (registry)."""
    return dataclasses.field(default_factory=factory, metadata=dict(kind="choice", doc=doc, family=family))
