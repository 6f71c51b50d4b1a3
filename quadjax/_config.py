"""The top-level ``Config`` and its presets."""

from __future__ import annotations

import dataclasses
from typing import Any

from ._params import (
    HOSM,
    Adaptation,
    Differentiator1,
    Differentiator2,
    Initial,
    Planner,
    Quad,
    Reference,
    Sim,
    SlidingMode,
    Twisting,
    pytree_dataclass,
)
from ._disturbance import NoDisturbance, NoNoise
from ._trajectory import Circle

__all__ = ["Config", "paper", "os4", "paper_tuned", "PAPER_TUNED", "PRESETS", "SECTIONS"]


@pytree_dataclass
class Config:
    """Everything one simulation needs.  A pytree: numbers are leaves, choices static."""

    quad: Quad = dataclasses.field(default_factory=Quad)
    reference: Reference = dataclasses.field(default_factory=Reference)
    adapt: Adaptation = dataclasses.field(default_factory=Adaptation)
    sm: SlidingMode = dataclasses.field(default_factory=SlidingMode)
    twisting: Twisting = dataclasses.field(default_factory=Twisting)
    hosm: HOSM = dataclasses.field(default_factory=HOSM)
    diff1: Differentiator1 = dataclasses.field(default_factory=Differentiator1)
    diff2: Differentiator2 = dataclasses.field(default_factory=Differentiator2)
    planner: Planner = dataclasses.field(default_factory=Planner)
    trajectory: Any = dataclasses.field(default_factory=Circle)
    init: Initial = dataclasses.field(default_factory=Initial)
    sim: Sim = dataclasses.field(default_factory=Sim)
    #: The simulated vehicle when it differs from the nominal ``quad`` the controller is
    #: designed with (model mismatch); ``None``: identical.
    plant: Any = None
    disturbance: Any = dataclasses.field(default_factory=NoDisturbance)
    noise: Any = dataclasses.field(default_factory=NoNoise)

    def replace(self, **changes) -> "Config":
        return dataclasses.replace(self, **changes)

    def set(self, key: str, value) -> "Config":
        """Return a copy with the leaf at dotted path ``key`` replaced by ``value``.

        Works with traced values (inside ``jit``/``vmap``/``grad``); a scalar given for a
        per-axis field is broadcast to all three axes.  No validation: use
        ``quadjax.apply_overrides`` for checked, user-facing input.
        """
        import jax.numpy as jnp

        section, _, name = key.partition(".")
        obj = getattr(self, section)
        f = {f.name: f for f in dataclasses.fields(obj)}[name]
        shape = f.metadata.get("shape", ())
        if f.metadata.get("kind") == "leaf" and len(shape) == 1 and jnp.ndim(value) == 0:
            value = jnp.broadcast_to(value, shape)
        return dataclasses.replace(self, **{section: dataclasses.replace(obj, **{name: value})})

    def get(self, key: str):
        """The value at dotted path ``key``."""
        section, _, name = key.partition(".")
        return getattr(getattr(self, section), name)

    def with_mechanism(self, name: str) -> "Config":
        return dataclasses.replace(self, adapt=dataclasses.replace(self.adapt, mechanism=name))

    def with_model(self, name: str) -> "Config":
        return dataclasses.replace(self, sim=dataclasses.replace(self.sim, model=name))


#: Config sections (TOML tables) in documentation order.
SECTIONS = (
    "quad",
    "reference",
    "adapt",
    "sm",
    "twisting",
    "hosm",
    "diff1",
    "diff2",
    "planner",
    "trajectory",
    "init",
    "sim",
    "plant",
    "disturbance",
    "noise",
)


def paper() -> Config:
    """The paper preset (SPEC §10): Bresciani's vehicle, circle R = 2 m, Ω = 0.5 rad/s."""
    return Config()


def os4() -> Config:
    """The alternative vehicle (Bouabdallah & Siegwart 2005, OS4), same controller."""
    q = Quad(
        mass=0.65, arm=0.23, ix=7.5e-3, iy=7.5e-3, iz=1.3e-2, iw=6e-5, b=3.13e-5, d=7.5e-7
    )
    import numpy as np

    q = dataclasses.replace(q, **{f.name: np.asarray(getattr(q, f.name), dtype=np.float64) for f in dataclasses.fields(q)})
    return Config(quad=q)


#: Found by the reproduction study (docs/reproduction.md): the paper preset with
#: per-mechanism, per-axis gains under which all eight of the paper's ordering claims
#: hold in the exact 40 s reduced-model run.  It reproduces the orderings, not the
#: magnitudes, and tracks worse than ``paper`` in absolute terms.
PAPER_TUNED = {
    "adapt.gamma_p": 418800.0,
    "adapt.gamma_d": 441500.0,
    "adapt.kp0_scale": 0.264,
    "adapt.kd0_scale": 0.1195,
    "adapt.k_theta": 12.16,
    "sm.beta_p": [0.01774, 0.001121, 0.4924],
    "sm.beta_v": [0.01977, 0.02092, 0.0166],
    "twisting.beta_x": [0.02558, 0.02384, 0.0001787],
    "twisting.alpha_x": [0.01293, 8.496e-06, 0.01866],
    "twisting.s_x": [0.001128, 0.8501, 0.1261],
    "hosm.alpha_p": [0.06984, 0.00043, 0.08866],
    "hosm.alpha_v": [0.007857, 0.001577, 5.976e-06],
}


def paper_tuned() -> Config:
    """The paper preset tuned so that the paper's ordering claims hold (see
    docs/reproduction.md): orderings, not magnitudes."""
    from ._io import apply_overrides

    return apply_overrides(paper(), PAPER_TUNED)


PRESETS = {"paper": paper, "os4": os4, "paper-tuned": paper_tuned}
