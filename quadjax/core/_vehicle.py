"""The vehicle's physical parameters (``docs/model.md``, Eqs 1–7) and what derives from them."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from ._fields import Leaf, leaf, pytree_dataclass, static
from ._frames import effectiveness, frame_of
from ._math import spow

__all__ = [
    "Quad",
    "VEHICLE_FIELDS",
    "c2",
    "hover_speed",
    "max_rotor_speed_sq",
    "min_rotor_speed_sq",
    "speed_sq_for_thrust",
    "has_thrust_curve",
]


@pytree_dataclass
class Quad:
    """Physical parameters of the vehicle (Bresciani 2008 by default)."""

    mass: Leaf = leaf(1.0, "vehicle mass m", "kg", check="positive")
    arm: Leaf = leaf(0.24, "arm length l (rotor to centre)", "m", check="positive")
    ix: Leaf = leaf(8.1e-3, "roll inertia Ix", "kg m^2", check="positive")
    iy: Leaf = leaf(8.1e-3, "pitch inertia Iy", "kg m^2", check="positive")
    iz: Leaf = leaf(14.2e-3, "yaw inertia Iz", "kg m^2", check="positive")
    iw: Leaf = leaf(104e-6, "rotor inertia Iw (gyroscopic term, full model)", "kg m^2", check="nonneg")
    b: Leaf = leaf(54.2e-6, "thrust coefficient b (thrust = b w^2)", "N s^2", check="positive")
    d: Leaf = leaf(1.1e-6, "drag-torque coefficient d (torque = d w^2)", "N m s^2", check="positive")
    g: Leaf = leaf(9.81, "gravitational acceleration", "m/s^2", check="positive")
    c1: Leaf = leaf(0.5, "rotational aerodynamic damping C1 (Appendix: in [0, 1])", "1/s", check="nonneg")
    k_rd: Leaf = leaf(0.0, "rotor-drag coefficient (the paper's m_w term; full model)", "N s^2/m", check="nonneg")
    thrust_to_weight: Leaf = leaf(
        2.0, "motor limit as thrust-to-weight ratio: w_max^2 = ttw m g / (4 b) (full model)", "-", check="positive"
    )
    tau_m: Leaf = leaf(
        0.0,
        "first-order motor time constant, integrated exactly within the step (0: no lag; full model)",
        "s",
        check="nonneg",
    )
    rotor_speed_min: Leaf = leaf(0.0, "lowest rotor speed a motor holds (full model)", "rad/s", check="nonneg")
    rotor_speed_max: Leaf = leaf(
        0.0,
        "highest rotor speed, if lower than the thrust_to_weight limit (0: thrust_to_weight alone; full model)",
        "rad/s",
        check="nonneg",
    )
    b0: Leaf = leaf(
        0.0, "thrust curve, constant term: thrust = b0 + b1 w + b w^2 per rotor (rotor_curve polynomial)", "N"
    )
    b1: Leaf = leaf(0.0, "thrust curve, linear term b1 (rotor_curve polynomial)", "N s")
    d0: Leaf = leaf(
        0.0, "drag-torque curve, constant term: torque = d0 + d1 w + d w^2 per rotor (rotor_curve polynomial)", "N m"
    )
    d1: Leaf = leaf(0.0, "drag-torque curve, linear term d1 (rotor_curve polynomial)", "N m s")
    rotor_curve: str = static(
        "quadratic",
        "rotor thrust and torque curves: 'quadratic' (b w^2, d w^2) or 'polynomial' (b0 + b1 w + b w^2, "
        "d0 + d1 w + d w^2; full model)",
        choices=("quadratic", "polynomial"),
    )
    frame: str = static(
        "plus",
        "rotor layout, a registered name: 'plus' (the paper's) or 'x' (docs/vehicles.md)",
        check="frame",
    )


#: The vehicle's numeric fields (leaves), in declaration order; ``frame`` is static.
VEHICLE_FIELDS = tuple(f.name for f in dataclasses.fields(Quad) if f.metadata.get("kind") == "leaf")


def c2(quad: Quad):
    """Control effectiveness per axis (roll, pitch, yaw): ``e_φ l b/Ix, e_θ l b/Iy, e_ψ d/Iz``.

    ``e`` is the rotor layout's effectiveness (``quadjax.core._frames``): 1 for the paper's
    '+' layout (``l b/Ix, l b/Iy, d/Iz``), ``1/√2`` on roll and pitch for an X layout."""
    e = effectiveness(frame_of(quad.frame))
    lb = quad.arm * quad.b
    return jnp.stack([lb * e[0] / quad.ix, lb * e[1] / quad.iy, quad.d * e[2] / quad.iz])


def has_thrust_curve(quad: Quad) -> bool:
    """Whether the rotors follow polynomial curves (``rotor_curve = "polynomial"``: the
    ``b0``, ``b1``, ``d0``, ``d1`` terms act); a static fact, so a quadratic vehicle runs
    exactly the program it ran before curves existed."""
    return quad.rotor_curve == "polynomial"


def speed_sq_for_thrust(quad: Quad, f):
    """``w²`` for a per-rotor thrust ``f`` [N] on the curve ``b0 + b1 w + b w² = f``
    (the non-negative root; 0 where ``f`` is below what ``w = 0`` gives)."""
    disc = jnp.maximum(quad.b1 * quad.b1 + 4.0 * quad.b * (f - quad.b0), 0.0)
    w = jnp.maximum((spow(disc, 0.5) - quad.b1) / (2.0 * quad.b), 0.0)  # spow: finite slope at 0
    return w * w


def hover_speed(quad: Quad):
    """Rotor speed at hover [rad/s]: ``sqrt(m g / (4 b))``, or the root of the polynomial
    thrust curve at ``m g / 4``."""
    if has_thrust_curve(quad):
        return spow(speed_sq_for_thrust(quad, quad.mass * quad.g / 4.0), 0.5)
    return jnp.sqrt(quad.mass * quad.g / (4.0 * quad.b))


def max_rotor_speed_sq(quad: Quad):
    """The motor limit [rad²/s²]: ``w_max² = ttw · m g / (4 b)`` (the rotor speed whose
    ``b w²`` is ``ttw`` times the hover thrust), lowered to ``rotor_speed_max²`` when that
    is set (> 0)."""
    ttw = quad.thrust_to_weight * quad.mass * quad.g / (4.0 * quad.b)
    cap = quad.rotor_speed_max * quad.rotor_speed_max
    return jnp.where(quad.rotor_speed_max > 0, jnp.minimum(ttw, cap), ttw)


def min_rotor_speed_sq(quad: Quad):
    """The lowest rotor speed squared, ``rotor_speed_min²`` [rad²/s²]."""
    return quad.rotor_speed_min * quad.rotor_speed_min
