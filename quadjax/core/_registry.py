"""The one registry: config and command-line names to types, used at the edge only.

Every family of variants is a set of classes; each class carries its ``name`` (and, for
mechanisms, ``label`` and ``color``).  Names are mapped to types before tracing; inside
the step only the objects act.  ``register(family, cls)`` adds a variant: a new mechanism
is one class and one call.
"""

from __future__ import annotations

from ._adaptive import PaperRegressor, TextbookRegressor
from ._disturbance import (ConstantDisturbance, GustDisturbance, NoDisturbance, NoNoise, SensorNoise,
                           SinusoidDisturbance, StepDisturbance, Turbulence)
from ._errors import ConfigError
from ._integrators import RK4, Euler
from ._mechanisms import MIT, MITHOSM, MITSM, MITTwisting
from ._models import Full, Reduced
from ._smoothing import Exact, Smooth
from ._trajectory import Circle, Helix, Hover, Lemniscate, Waypoints

__all__ = ["FAMILIES", "register", "unregister", "lookup", "names", "name_of", "PROTOCOLS"]

#: family -> {name: class}, in documentation order.
FAMILIES: dict[str, dict[str, type]] = {
    "mechanism": {c.name: c for c in (MIT, MITSM, MITTwisting, MITHOSM)},
    "model": {c.name: c for c in (Reduced, Full)},
    "integrator": {c.name: c for c in (Euler, RK4)},
    "smoothing": {c.name: c for c in (Exact, Smooth)},
    "regressor": {c.name: c for c in (PaperRegressor, TextbookRegressor)},
    "trajectory": {c.name: c for c in (Circle, Hover, Lemniscate, Helix, Waypoints)},
    "disturbance": {c.name: c for c in (NoDisturbance, ConstantDisturbance, StepDisturbance,
                                        SinusoidDisturbance, GustDisturbance, Turbulence)},
    "noise": {c.name: c for c in (NoNoise, SensorNoise)},
    "controller": {},  # the built-ins register themselves (core/_controllers.py)
    "metric": {},  # the built-ins register themselves (core/_metrics.py)
}

#: The methods an object of each family must have (checked when one is set directly).
PROTOCOLS = {
    "mechanism": ("init", "update"),
    "model": ("init", "observe", "angle_rates", "advance"),
    "integrator": ("__call__",),
    "smoothing": ("sign", "abs", "signed_pow"),
    "regressor": ("__call__",),
    "trajectory": ("__call__",),
    "disturbance": ("__call__",),
    "noise": ("measure",),
    "controller": ("init", "update"),
    "metric": ("init", "update", "finalize"),
}


def register(family: str, cls: type) -> type:
    """Add ``cls`` (a pytree dataclass with a ``name``) to ``family``; returns ``cls``."""
    if family not in FAMILIES:
        raise ConfigError("family", family, "must be one of " + ", ".join(map(repr, FAMILIES)))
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
    return getattr(cls, "label", obj_or_name if isinstance(obj_or_name, str) else cls.__name__)


def color_of(obj_or_name) -> str | None:
    cls = FAMILIES["mechanism"].get(obj_or_name) if isinstance(obj_or_name, str) else type(obj_or_name)
    return getattr(cls, "color", None)
