"""The top-level ``Config``, its time-stepping record ``Sim``, the initial state and the
presets.

A ``Config`` is a pytree: numbers are leaves, choices are the types of its variant fields
(``mechanism``, ``model``, ``integrator``, ``smoothing``, ``trajectory``, ``disturbance``,
``noise``, ``adapt.regressor``, ``controller``), sizes (``latency.buffer``) and the
``metrics`` computed are static.  ``quad`` is the nominal vehicle the
controller is designed with; ``plant`` the simulated vehicle, always explicit (equal to
``quad`` unless given).  Read top-down, the sections follow the paper's Fig. 3.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from ..core._adaptive import Adaptation
from ..core._controllers import AdaptivePD
from ..core._disturbance import NoDisturbance, NoNoise
from ..core._environment import NoFault, NoWind
from ..core._fields import Leaf, choice, leaf, pytree_dataclass, static
from ..core._integrators import Euler
from ..core._latency import Latency
from ..core._mechanisms import MITHOSM
from ..core._metrics import default_metrics
from ..core._models import Reduced
from ..core._planner import Planner
from ..core._reference import Reference
from ..core._simulate import num_steps
from ..core._smoothing import Exact
from ..core._trajectory import Circle
from ..core._vehicle import Quad

__all__ = ["Config", "Sim", "Initial", "num_steps", "paper", "os4", "paper_tuned", "PAPER_TUNED", "PRESETS"]


@pytree_dataclass
class Initial:
    """Initial state: at rest unless set."""

    position: Leaf = leaf((0.0, 0.0, 1.0), "world position x, y, z (z up)", "m", shape=(3,))
    velocity: Leaf = leaf(0.0, "world velocity", "m/s", shape=(3,))
    angles: Leaf = leaf(0.0, "Euler angles roll φ, pitch θ, yaw ψ", "rad", shape=(3,))
    rates: Leaf = leaf(0.0, "body rates wx, wy, wz (reduced model: Euler rates)", "rad/s", shape=(3,))


@pytree_dataclass
class Sim:
    """Time stepping, the L2 window and the divergence limits."""

    dt: float = static(1e-3, "control step (the plant uses dt/substeps)", check="positive", unit="s")
    duration: float = static(40.0, "horizon T, a whole number N = T/dt of steps", check="positive", unit="s")
    log_every: int = static(10, "keep one logged sample every this many steps", check="ge1")
    t0: Leaf = leaf(0.0, "start of the L2 window [t0, T]", "s", check="nonneg")
    tilt_limit: Leaf = leaf(
        math.radians(80.0),
        "a run is marked diverged when |roll| or |pitch| exceeds this (80 deg)",
        "rad",
        check="positive",
    )
    position_limit: Leaf = leaf(
        50.0, "a run is marked diverged when the position error norm exceeds this", "m", check="positive"
    )
    rate_limit: Leaf = leaf(
        20.0,
        "a run is marked diverged when a body rate (reduced model: Euler rate) exceeds this",
        "rad/s",
        check="positive",
    )
    saturation_limit: Leaf = leaf(
        0.5, "a run is marked diverged when a rotor command stays clipped this long (full model)", "s", check="positive"
    )
    success_bound: Leaf = leaf(
        0.5,
        "the success metric's bound: a run succeeds when the position error norm stays at or below this",
        "m",
        check="positive",
    )
    success_settle: Leaf = leaf(
        0.0, "the success metric's settling time: the bound applies from this time on", "s", check="nonneg"
    )


@pytree_dataclass
class Config:
    """Everything one simulation needs, in the order of the paper's block diagram."""

    trajectory: Any = choice(Circle, "desired trajectory", "trajectory")
    controller: Any = choice(
        AdaptivePD,
        "the controller at the top of the step (the paper's: adaptive PD with its "
        "planner, reference model and mechanism)",
        "controller",
    )
    planner: Planner = dataclasses.field(default_factory=Planner)
    reference: Reference = dataclasses.field(default_factory=Reference)
    adapt: Adaptation = dataclasses.field(default_factory=Adaptation)
    mechanism: Any = choice(MITHOSM, "adjustment mechanism", "mechanism")
    quad: Quad = dataclasses.field(default_factory=Quad)
    plant: Any = dataclasses.field(
        default=None,
        metadata=dict(
            kind="vehicle", doc="the simulated vehicle (model mismatch); the constructor's None means: equal to quad"
        ),
    )
    model: Any = choice(Reduced, "plant model", "model")
    integrator: Any = choice(Euler, "plant integrator", "integrator")
    smoothing: Any = choice(Exact, "switching laws: exact, or smooth surrogates for gradients", "smoothing")
    disturbance: Any = choice(NoDisturbance, "external force and torque", "disturbance")
    noise: Any = choice(NoNoise, "sensor noise", "noise")
    wind: Any = choice(NoWind, "air velocity, acting through the full model's rotor drag", "wind")
    fault: Any = choice(NoFault, "rotor efficiency loss and payload release at a time (full model)", "fault")
    latency: Latency = dataclasses.field(default_factory=Latency)
    init: Initial = dataclasses.field(default_factory=Initial)
    sim: Sim = dataclasses.field(default_factory=Sim)
    metrics: tuple = dataclasses.field(
        default_factory=default_metrics,
        metadata=dict(
            kind="metrics",
            static=True,
            doc="the metrics computed (names of the metric family; default: every registered one)",
        ),
    )

    def __post_init__(self):
        if self.plant is None:  # resolved once, here: the stored plant is always explicit
            object.__setattr__(self, "plant", self.quad)

    def replace(self, **changes) -> Config:
        """``dataclasses.replace`` (no validation; ``plant`` is not changed with ``quad``:
        use ``with_vehicle``)."""
        return dataclasses.replace(self, **changes)

    def set(self, key: str, value) -> Config:
        """A copy with the value at dotted ``key`` replaced, validated like the CLI.

        Concrete values get every check (unknown key, type, shape, range, name); traced
        values (inside ``jit``/``vmap``/``grad``) the static ones (key, shape).  A scalar
        or a list is accepted for a per-axis field.  ``quad.X`` changes the nominal
        vehicle, and the plant with it where the plant's ``X`` equals the nominal one.
        See ``quadjax.config._keys``.
        """
        from ._keys import set_value

        return set_value(self, key, value)

    def get(self, key: str):
        """The value at dotted ``key`` (``mechanism.alpha_p``, ``reference.omega_n[1]``)."""
        from ._keys import get_value

        return get_value(self, key)

    def with_mechanism(self, mechanism) -> Config:
        """This config with another mechanism: a registered name (its defaults) or an object."""
        return self.set("mechanism", mechanism)

    def with_model(self, model) -> Config:
        """This config with another plant model (``"reduced"``, ``"full"`` or an object)."""
        return self.set("model", model)

    def with_vehicle(self, quad: Quad | str) -> Config:
        """Nominal and simulated vehicle both ``quad``: a ``Quad`` or the name of a vehicle
        preset (``quadjax.config.VEHICLES``, ``docs/vehicles.md``).  A preset's
        ``controller`` keys (the few numbers its default controller needs) are set too."""
        if not isinstance(quad, Quad):  # a preset's name
            from ._keys import set_many
            from ._vehicles import VEHICLES, vehicle_quad

            q = vehicle_quad(quad)
            cfg = dataclasses.replace(self, quad=q, plant=q)
            extra = VEHICLES[quad].controller
            return set_many(cfg, extra) if extra else cfg
        return dataclasses.replace(self, quad=quad, plant=quad)


def paper(mechanism: str | None = None) -> Config:
    """The paper preset: Bresciani's vehicle, circle R = 2 m, Ω = 0.5 rad/s."""
    cfg = Config()
    return cfg if mechanism is None else cfg.with_mechanism(mechanism)


def os4(mechanism: str | None = None) -> Config:
    """The alternative vehicle (Bouabdallah & Siegwart 2005, OS4), same controller: the
    ``os4`` vehicle preset (``docs/vehicles.md``)."""
    return paper(mechanism).with_vehicle("os4")


#: Found by the reproduction study (docs/reproduction.md): the paper preset with per-axis
#: gains for each mechanism under which all eight of the paper's ordering claims hold in
#: the exact 40 s reduced-model run.  It reproduces the orderings, not the magnitudes.
PAPER_TUNED: dict[str, dict[str, Any]] = {
    "common": {
        "adapt.gamma_p": 418800.0,
        "adapt.gamma_d": 441500.0,
        "adapt.kp0_scale": 0.264,
        "adapt.kd0_scale": 0.1195,
        "adapt.k_theta": 12.16,
    },
    "mit_sm": {"mechanism.beta_p": [0.01774, 0.001121, 0.4924], "mechanism.beta_v": [0.01977, 0.02092, 0.0166]},
    "mit_twisting": {
        "mechanism.beta_x": [0.02558, 0.02384, 0.0001787],
        "mechanism.alpha_x": [0.01293, 8.496e-06, 0.01866],
        "mechanism.s_x": [0.001128, 0.8501, 0.1261],
    },
    "mit_hosm": {
        "mechanism.alpha_p": [0.06984, 0.00043, 0.08866],
        "mechanism.alpha_v": [0.007857, 0.001577, 5.976e-06],
    },
}


def paper_tuned(mechanism: str | None = None) -> Config:
    """The paper preset tuned so that the paper's ordering claims hold (docs/reproduction.md):
    orderings, not magnitudes.  ``mechanism`` picks whose tuned numbers (default MIT-HOSM)."""
    from ._keys import set_many

    cfg = paper(mechanism)
    return set_many(cfg, {**PAPER_TUNED["common"], **PAPER_TUNED.get(cfg.mechanism.name, {})})


#: Preset name -> function(mechanism=None) -> Config.
PRESETS = {"paper": paper, "os4": os4, "paper-tuned": paper_tuned}
