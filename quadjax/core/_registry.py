"""The one registry: config and command-line names to types, used at the edge only.

Every family of variants is a set of classes; each class carries its ``name`` (and, for
mechanisms, ``label`` and ``color``) and the other facts about it (tuning ``aliases``,
cross-field ``check``, ...; see the family's module).  Names are mapped to types before
tracing; inside the step only the objects act.

This module imports nothing of quadjax but ``_errors``: the built-in variants register
themselves where they are defined, with the same call a new variant uses::

    @register("mechanism")
    @pytree_dataclass
    class MyMechanism: ...

or ``register("mechanism", MyMechanism)``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import overload

from ._errors import ConfigError

__all__ = ["FAMILIES", "register", "unregister", "lookup", "names", "name_of", "label_of", "color_of", "PROTOCOLS"]

#: The methods an object of each family must have (checked when one is registered or set
#: directly), in documentation order.
PROTOCOLS: dict[str, tuple[str, ...]] = {
    "mechanism": ("init", "update"),
    "model": ("init", "observe", "angle_rates", "advance"),
    "integrator": ("__call__",),
    "smoothing": ("sign", "abs", "signed_pow"),
    "regressor": ("__call__",),
    "trajectory": ("__call__",),
    "disturbance": ("__call__",),
    "noise": ("measure",),
    "wind": ("air_velocity",),
    "fault": ("apply",),
    "controller": ("init", "update"),
    "metric": ("init", "update", "finalize"),
}

#: family -> {name: class}, in documentation order (each family in registration order).
FAMILIES: dict[str, dict[str, type]] = {family: {} for family in PROTOCOLS}


@overload
def register(family: str) -> Callable[[type], type]: ...
@overload
def register(family: str, cls: type) -> type: ...
def register(family: str, cls: type | None = None):
    """Add ``cls`` (a pytree dataclass with a ``name``) to ``family``; returns ``cls``.

    Without ``cls``, a class decorator: ``@register("mechanism")``."""
    if family not in FAMILIES:
        raise ConfigError("family", family, "must be one of " + ", ".join(map(repr, FAMILIES)))
    if cls is None:
        return lambda c: register(family, c)
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{family} class", cls.__name__, "needs a class attribute `name` (a string)")
    missing = [m for m in PROTOCOLS[family] if not hasattr(cls, m)]
    if missing:
        raise ConfigError(f"{family} class", cls.__name__, "lacks the protocol methods " + ", ".join(missing))
    FAMILIES[family][name] = cls
    return cls


def unregister(family: str, name: str) -> None:
    """Remove a registered name (for tests and notebooks)."""
    FAMILIES[family].pop(name, None)


def names(family: str) -> tuple[str, ...]:
    return tuple(FAMILIES[family])


def lookup(family: str, name, key: str) -> type:
    """The class registered as ``name``, or a ``ConfigError`` listing the valid names."""
    table = FAMILIES[family]
    if not isinstance(name, str) or name not in table:
        raise ConfigError(key, name, "must be one of " + ", ".join(map(repr, table)))
    return table[name]


def name_of(obj) -> str:
    """The registered name of ``obj``'s type (``custom`` for an unregistered one)."""
    return getattr(type(obj), "name", "custom")


def label_of(obj_or_name) -> str:
    """A mechanism's label for tables and figures."""
    cls = FAMILIES["mechanism"].get(obj_or_name) if isinstance(obj_or_name, str) else type(obj_or_name)
    if isinstance(obj_or_name, str):
        return getattr(cls, "label", obj_or_name)
    return getattr(cls, "label", type(obj_or_name).__name__)


def color_of(obj_or_name) -> str | None:
    cls = FAMILIES["mechanism"].get(obj_or_name) if isinstance(obj_or_name, str) else type(obj_or_name)
    return getattr(cls, "color", None)
