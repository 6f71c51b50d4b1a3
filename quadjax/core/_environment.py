"""Wind and faults: changes of the simulated plant that a force/torque disturbance cannot
express (``docs/model.md``, "Wind and faults").

* ``wind`` (config section ``wind``): the air moves.  ``wind.air_velocity(t) -> (3,)``
  world [m/s] enters the full model's rotor drag as the air-relative velocity: the drag
  acts on ``R^T (v − v_w)`` instead of ``R^T v`` (as rotorpy's ``body_airspeed_vector``).
  A vehicle without rotor drag (``plant.k_rd = 0``) feels no wind, so a wind on it is
  refused rather than silently doing nothing.
* ``fault`` (config section ``fault``): at ``fault.time`` the rotors lose efficiency
  (each rotor's thrust and drag torque times ``1 − fault.rotor_loss[i]``) and a payload
  of ``fault.payload`` kg carried until then is released (the plant's mass steps down).
  ``fault.apply(plant, t) -> (plant at t, (4,) efficiencies or None)``.

Both act on the full model only (``Full.plant_events``): the reduced model has no rotors
and no drag.  Both are read at the start of each control step and held through it, as
the disturbances are.  ``NoWind`` and ``NoFault`` (the defaults) are skipped when the
program is built, so a run without them is the same program as before they existed.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from ._disturbance import spectral_sum
from ._errors import ConfigError
from ._fields import Leaf, key_leaf, leaf, pytree_dataclass, static
from ._registry import register

__all__ = ["NoWind", "Wind", "NoFault", "Fault", "takes_plant_events", "is_active"]


def takes_plant_events(model) -> bool:
    """Whether ``model.advance`` takes the step's time ``t=`` to apply a wind and a fault."""
    return bool(getattr(model, "plant_events", False))


def is_active(obj) -> bool:
    """False for ``NoWind``/``NoFault`` (compiled away)."""
    return getattr(obj, "name", "none") != "none"


def _needs_full_model(cfg, key: str, what: str) -> None:
    if not takes_plant_events(cfg.model):
        raise ConfigError(
            key,
            getattr(cfg.model, "name", type(cfg.model).__name__),
            f"{what} acts only with model = 'full' (the model {getattr(cfg.model, 'name', '?')!r} has no rotors "
            "and no rotor drag); set model = 'full' or remove it",
        )


@register("wind")
@pytree_dataclass
class NoWind:
    """Still air (the default; compiled away)."""

    name = "none"

    def air_velocity(self, t):
        return None


@register("wind")
@pytree_dataclass
class Wind:
    """A steady wind plus seeded gusts: ``v_w(t) = velocity + g(t)`` [m/s, world], each
    gust channel ``g_c`` a band-limited Gaussian process with standard deviation
    ``gust_std[c]`` and the first-order spectrum of ``Turbulence`` (the same spectral
    representation, ``spectral_sum``).  A pure function of ``t`` and ``key``."""

    name = "wind"

    velocity: Leaf = leaf((2.0, 0.0, 0.0), "mean air velocity per world axis", "m/s", shape=(3,))
    gust_std: Leaf = leaf(0.0, "gust standard deviation per world axis", "m/s", shape=(3,), check="nonneg")
    time_constant: Leaf = leaf(0.5, "gusts' correlation time τ of the spectrum", "s", check="positive")
    f_max: Leaf = leaf(5.0, "gusts' highest represented frequency", "Hz", check="positive")
    modes: int = static(128, "number of sinusoids per gust channel", check="ge1", maximum=65536)
    key: Leaf = key_leaf(2)

    def air_velocity(self, t):
        k = jax.random.wrap_key_data(jnp.asarray(self.key, dtype=jnp.uint32))
        phases = jax.random.uniform(k, (3, self.modes), minval=0.0, maxval=2 * math.pi)
        gust = spectral_sum(phases, self.gust_std, self.time_constant, self.f_max, self.modes, t)
        return self.velocity + gust

    def check(self, cfg, key: str) -> None:
        """Cross-field rules (concrete values): the full model, and a plant with rotor drag
        when the wind blows."""
        _needs_full_model(cfg, key, "a wind")
        blows = np.any(np.asarray(self.velocity) != 0) or np.any(np.asarray(self.gust_std) != 0)
        k_rd = np.asarray(cfg.plant.k_rd)
        if blows and np.any(k_rd == 0):
            raise ConfigError(
                "plant.k_rd",
                k_rd.tolist(),
                "must be > 0 for a wind: the wind acts through the rotor drag, and this vehicle has none "
                "(choose a vehicle with rotor drag, e.g. crazyflie2, or set plant.k_rd)",
            )


@register("fault")
@pytree_dataclass
class NoFault:
    """No fault (the default; compiled away)."""

    name = "none"

    def apply(self, plant, t):
        return plant, None


@register("fault")
@pytree_dataclass
class Fault:
    """At ``time`` rotor ``i`` loses the fraction ``rotor_loss[i]`` of its thrust and drag
    torque (both times the efficiency ``1 − rotor_loss[i]``) and the payload of ``payload`` kg
    carried until then is released: the plant's mass is ``plant.mass + payload`` before
    ``time`` and ``plant.mass`` from it on (a point mass at the centre of mass: the inertia
    is unchanged).  The controller keeps its nominal vehicle (``quad``)."""

    name = "step"

    time: Leaf = leaf(2.0, "when the fault happens", "s", check="nonneg")
    rotor_loss: Leaf = leaf(
        0.0, "each rotor's lost fraction of thrust and drag torque from time on", "-", shape=(4,), check="nonneg"
    )
    payload: Leaf = leaf(0.0, "payload carried until time and released then", "kg", check="nonneg")

    def apply(self, plant, t):
        before = t < self.time
        mass = plant.mass + jnp.where(before, self.payload, 0.0)
        eff = jnp.where(before, jnp.ones_like(self.rotor_loss), 1.0 - self.rotor_loss)
        return dataclasses.replace(plant, mass=mass), eff

    def check(self, cfg, key: str) -> None:
        """Cross-field rules (concrete values): the full model; losses at most 1."""
        _needs_full_model(cfg, key, "a fault")
        loss = np.asarray(self.rotor_loss)
        if np.any(loss > 1):
            raise ConfigError(
                f"{key}.rotor_loss", loss.tolist(), "must be in [0, 1] per rotor (0: no loss, 1: the rotor is lost)"
            )
