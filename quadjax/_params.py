"""Parameter records: frozen dataclasses registered as pytrees.

Numbers are leaves (so ``vmap`` can sweep them and ``grad`` can tune them); choices are
static metadata resolved before tracing; sizes are static.  Only primitives are stored:
derived quantities (``C2``, ideal gains, hover speed, ``N``) are computed by functions.

Every field carries metadata used by the config loader (validation) and by the
generated config reference (``docs/config.md``):

* ``doc``: what it is, with frame and unit;
* ``shape``: ``()`` or ``(3,)`` (per axis, ordered roll φ, pitch θ, yaw ψ) or ``(2,)``;
* ``check``: the allowed range, one of ``positive``, ``nonneg``, ``any``, ``unit``
  (in ``(0, 1]``), ``ge1`` (integer ≥ 1);
* ``choices``: for static string fields.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import numpy as np

__all__ = [
    "Quad",
    "Reference",
    "Adaptation",
    "SlidingMode",
    "Twisting",
    "HOSM",
    "Differentiator1",
    "Differentiator2",
    "Planner",
    "Initial",
    "Sim",
    "MECHANISMS",
    "MODELS",
    "INTEGRATORS",
]

MECHANISMS = ("mit", "mit_sm", "mit_twisting", "mit_hosm")
MODELS = ("reduced", "full")
INTEGRATORS = ("euler", "rk4")


def leaf(default, doc: str, unit: str = "-", shape=(), check: str = "any"):
    """A numeric (traced) field."""
    if shape == ():
        factory = lambda: np.asarray(default, dtype=np.float64)  # noqa: E731
    else:
        factory = lambda: np.broadcast_to(  # noqa: E731
            np.asarray(default, dtype=np.float64), shape
        ).copy()
    return dataclasses.field(
        default_factory=factory,
        metadata=dict(kind="leaf", doc=doc, unit=unit, shape=tuple(shape), check=check),
    )


def static(default, doc: str, choices=None, check: str = "any", unit: str = "-"):
    """A static (compile-time) field: a choice or a size."""
    return dataclasses.field(
        default=default,
        metadata=dict(
            kind="static", doc=doc, choices=choices, check=check, unit=unit, static=True
        ),
    )


def pytree_dataclass(cls):
    cls = dataclasses.dataclass(frozen=True, eq=False)(cls)
    return jax.tree_util.register_dataclass(cls)


def replace(obj, **changes):
    """``dataclasses.replace`` (re-exported for convenience)."""
    return dataclasses.replace(obj, **changes)


# --------------------------------------------------------------------------- vehicle


@pytree_dataclass
class Quad:
    """Physical parameters of the vehicle (SPEC §2, §10; Bresciani 2008 by default)."""

    mass: Any = leaf(1.0, "vehicle mass m", "kg", check="positive")
    arm: Any = leaf(0.24, "arm length l (rotor to centre)", "m", check="positive")
    ix: Any = leaf(8.1e-3, "roll inertia Ix", "kg m^2", check="positive")
    iy: Any = leaf(8.1e-3, "pitch inertia Iy", "kg m^2", check="positive")
    iz: Any = leaf(14.2e-3, "yaw inertia Iz", "kg m^2", check="positive")
    iw: Any = leaf(104e-6, "rotor inertia Iw (gyroscopic term, full model)", "kg m^2", check="nonneg")
    b: Any = leaf(54.2e-6, "thrust coefficient b (thrust = b w^2)", "N s^2", check="positive")
    d: Any = leaf(1.1e-6, "drag-torque coefficient d (torque = d w^2)", "N m s^2", check="positive")
    g: Any = leaf(9.81, "gravitational acceleration", "m/s^2", check="positive")
    c1: Any = leaf(0.5, "rotational aerodynamic damping C1 (Appendix: in [0, 1])", "1/s", check="nonneg")
    k_rd: Any = leaf(0.0, "rotor-drag coefficient (the paper's m_w term; full model)", "N s^2/m", check="nonneg")
    thrust_to_weight: Any = leaf(
        2.0, "motor limit as thrust-to-weight ratio: w_max^2 = ttw m g / (4 b) (full model)", "-", check="positive"
    )
    tau_m: Any = leaf(0.0, "first-order motor time constant (0: no lag; full model)", "s", check="nonneg")


def c2(quad: Quad):
    """Control effectiveness per axis (roll, pitch, yaw): ``l b/Ix, l b/Iy, d/Iz``."""
    import jax.numpy as jnp

    return jnp.stack([quad.arm * quad.b / quad.ix, quad.arm * quad.b / quad.iy, quad.d / quad.iz])


def hover_speed(quad: Quad):
    """Rotor speed at hover ``sqrt(m g / (4 b))`` [rad/s]."""
    import jax.numpy as jnp

    return jnp.sqrt(quad.mass * quad.g / (4.0 * quad.b))


# ----------------------------------------------------------------------- controller


@pytree_dataclass
class Reference:
    """Second-order reference model, Eq 15: ``wn^2 / (s^2 + 2 zeta wn s + wn^2)``."""

    zeta: Any = leaf(0.8, "damping ratio ζ", "-", shape=(3,), check="positive")
    omega_n: Any = leaf(5.0, "natural frequency ωn", "rad/s", shape=(3,), check="positive")


@pytree_dataclass
class Adaptation:
    """Adaptive PD law (Eq 13) and the MIT gradient common to every mechanism.

    The adaptation rates are *normalised*: ``gamma_p = γ1 C2²`` and
    ``gamma_d = γ2 C2²``, the rates at which ``κp = C2 k̂p`` and ``κd = C2 k̂d`` move.
    The paper's γ are ``gamma / C2²`` (reported in ``metrics.json``); the normalised form
    has the same value on every axis and keeps float32 exact (SPEC §12).
    """

    mechanism: str = static("mit_hosm", "adjustment mechanism", choices=MECHANISMS)
    regressor: str = static(
        "paper",
        "sensitivity-filter input: 'paper' r = Θ - Θmc, 'textbook' r = Θ - Θc",
        choices=("paper", "textbook"),
    )
    gamma_p: Any = leaf(5e4, "normalised adaptation rate of k̂p, γ1·C2²", "1/(rad^2 s^5)", shape=(3,), check="nonneg")
    gamma_d: Any = leaf(5e4, "normalised adaptation rate of k̂d, γ2·C2²", "1/(rad^2 s^3)", shape=(3,), check="nonneg")
    k_theta: Any = leaf(2.0, "sliding-manifold slope kΘ in σ = Θ̇mc - w + kΘ e", "1/s", shape=(3,), check="positive")
    kp0_scale: Any = leaf(0.5, "initial k̂p as a fraction of the ideal kp* = ωn²/C2", "-", shape=(3,), check="nonneg")
    kd0_scale: Any = leaf(0.5, "initial k̂d as a fraction of the ideal kd* = (2ζωn - C1)/C2", "-", shape=(3,), check="nonneg")


@pytree_dataclass
class SlidingMode:
    """MIT-SM (Eqs 22–23): ``s_p = βp sign σ``, ``s_d = βv sign σ``."""

    beta_p: Any = leaf(0.005, "βp (plays the role of e in the MIT rule)", "rad", shape=(3,), check="positive")
    beta_v: Any = leaf(0.005, "βv", "rad", shape=(3,), check="positive")


@pytree_dataclass
class Twisting:
    """MIT-Twisting (Eqs 25–27)."""

    form: str = static(
        "paper",
        "'paper': δ = βx sign σ + δx with the bounded integrator of Eq 27; "
        "'classic': δ = r1 sign σ + r2 sign σ̇",
        choices=("paper", "classic"),
    )
    beta_x: Any = leaf(0.005, "βx", "rad", shape=(3,), check="positive")
    alpha_x: Any = leaf(0.01, "αx (integrator rate inside |σ| ≤ Sx)", "rad/s", shape=(3,), check="positive")
    s_x: Any = leaf(0.1, "Sx (integrator boundary on |σ|)", "rad/s", shape=(3,), check="positive")
    r1: Any = leaf(0.005, "r1 (classic form, r1 > r2 > 0)", "rad", shape=(3,), check="positive")
    r2: Any = leaf(0.0025, "r2 (classic form)", "rad", shape=(3,), check="positive")


@pytree_dataclass
class HOSM:
    """MIT-HOSM (Eq 29)."""

    form: str = static(
        "paper", "'paper': s = α H; 'nested': s = α sign(H) (Levant's 3-sliding controller)",
        choices=("paper", "nested"),
    )
    alpha_p: Any = leaf(0.005, "αp (H is in rad/s^3)", "s^3", shape=(3,), check="positive")
    alpha_v: Any = leaf(0.005, "αv", "s^3", shape=(3,), check="positive")


_L = 20.0


@pytree_dataclass
class Differentiator1:
    """First-order Levant differentiator (Eq 24); defaults from L = 20."""

    lambda0: Any = leaf(1.5 * math.sqrt(_L), "λ0 (1.5 √L)", "-", shape=(3,), check="positive")
    lambda1: Any = leaf(1.1 * _L, "λ1 (1.1 L)", "-", shape=(3,), check="positive")


@pytree_dataclass
class Differentiator2:
    """Second-order Levant differentiator (Eq 28); defaults from L = 20."""

    lambda0: Any = leaf(2.0 * _L ** (1 / 3), "λ0 (2 L^(1/3))", "-", shape=(3,), check="positive")
    lambda1: Any = leaf(1.5 * _L**0.5, "λ1 (1.5 L^(1/2))", "-", shape=(3,), check="positive")
    lambda2: Any = leaf(1.1 * _L, "λ2 (1.1 L)", "-", shape=(3,), check="positive")


# ------------------------------------------------------------------ planner and sim


@pytree_dataclass
class Planner:
    """Outer PD position loop (Eqs 8–9) and the full model's altitude loop."""

    kp_x: Any = leaf(1.0, "kp1", "1/s^2", check="positive")
    kd_x: Any = leaf(1.5, "kd1", "1/s", check="positive")
    kp_y: Any = leaf(1.0, "kp2", "1/s^2", check="positive")
    kd_y: Any = leaf(1.5, "kd2", "1/s", check="positive")
    kp_z: Any = leaf(4.0, "altitude kpz (full model)", "1/s^2", check="positive")
    kd_z: Any = leaf(4.0, "altitude kdz (full model)", "1/s", check="positive")


@pytree_dataclass
class Initial:
    """Initial state: at rest unless set."""

    position: Any = leaf((0.0, 0.0, 1.0), "world position x, y, z (z up)", "m", shape=(3,))
    velocity: Any = leaf(0.0, "world velocity", "m/s", shape=(3,))
    angles: Any = leaf(0.0, "Euler angles roll φ, pitch θ, yaw ψ", "rad", shape=(3,))
    rates: Any = leaf(0.0, "body rates wx, wy, wz (reduced model: Euler rates)", "rad/s", shape=(3,))


@pytree_dataclass
class Sim:
    """Time stepping and outputs (SPEC §8–§9)."""

    model: str = static("reduced", "plant model", choices=MODELS)
    integrator: str = static("euler", "plant integrator", choices=INTEGRATORS)
    dt: float = static(1e-3, "control step (the plant uses dt/substeps)", check="positive", unit="s")
    duration: float = static(40.0, "horizon T; N = round(T/dt) steps", check="positive", unit="s")
    substeps: int = static(1, "plant sub-steps per control step", check="ge1")
    log_every: int = static(10, "keep one logged sample every this many steps", check="ge1")
    t0: Any = leaf(0.0, "start of the L2 window [t0, T]", "s", check="nonneg")
    smooth: bool = static(
        False,
        "build the smooth sign/abs surrogates (set automatically when sim.smoothing > 0 is "
        "given in a config); false: exact laws only, the fast path",
        choices=(False, True),
    )
    smoothing: Any = leaf(
        0.0, "ε of the smooth sign/abs surrogates, used when sim.smooth (0: exact; SPEC §12)", "-", check="nonneg"
    )
    angle_limit: Any = leaf(
        80.0, "a run is marked diverged when |roll| or |pitch| exceeds this", "deg", check="positive"
    )
    position_limit: Any = leaf(
        50.0, "a run is marked diverged when the position error norm exceeds this", "m", check="positive"
    )


def num_steps(sim: Sim) -> int:
    """Number of control steps ``N = round(T / dt)`` (static)."""
    return int(round(sim.duration / sim.dt))
