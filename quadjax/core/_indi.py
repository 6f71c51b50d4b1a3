"""Incremental nonlinear dynamic inversion under the geometric outer loop (``controller =
"indi"``; ``docs/model.md``, "Baseline controllers").

INDI (Smeur, Chu & de Croon 2016, "Adaptive incremental nonlinear dynamic inversion for
attitude control of micro air vehicles", JGCD 39(3); Tal & Karaman 2021, "Accurate tracking
of aggressive quadrotor trajectories using incremental nonlinear dynamic inversion and
differential flatness", IEEE TCST 29(3); the INDI baseline of AdaptiveQuadBench,
Dz298/AdaptiveQuadBench, on rotorpy's ``SE3Control``) replaces the model of the rotational
dynamics by the measured angular acceleration: the moment is the last one delivered plus the
inertia times the missing acceleration, so any moment the model does not know (a
disturbance, a centre-of-mass offset, drag) is measured and cancelled.

* Outer loop: :class:`~quadjax.core._baselines.Geometric`'s (its leaves are this controller's
  too): the thrust ``f = F_des · R e3``, the desired attitude ``R_d`` and the errors ``e_R``,
  ``e_Ω`` (``Geometric.errors``).
* Desired angular acceleration: ``α_des = −k_R e_R − k_Ω e_Ω`` (Geometric's law without the
  inertia and the ``Ω × JΩ`` term, which the increment measures).
* Measured angular acceleration: the finite difference ``ω̇_k = (Ω_k − Ω_{k−1})/dt`` of the
  measured body rate (``Observation.rate``; the reduced model's rates are its body rates).
* Delivered moment of the last step: the previous command ``(f, τ)_{k−1}`` through the
  nominal rotor limits (``_l1._deliverable``: mixed, clipped, back; full model only) and the
  nominal first-order motor lag ``τ_m`` (full model only; ``τ_m = 0``: none), solved exactly
  over the step on the wrench: the lag state ``u_k = d + λ (u_{k−1} − d)``, ``λ =
  e^{−dt/τ_m}``, and its mean over the step ``ū = d + (u_{k−1} − d) (1 − λ) τ_m/dt`` — the
  moment that made ``Ω_k − Ω_{k−1}`` (``ū = d`` without lag).
* Synchronisation (the key INDI point, Smeur et al. §III.B): ``ω̇`` and ``ū`` pass through
  the SAME low-pass filter, first order with cut-off ``ω_f`` (exact discretisation ``c =
  e^{−ω_f dt}``, ``y ← c y + (1 − c) x``): ``ω̇_f``, ``τ_f``.
* Incremental law: ``τ = τ_f + J (α_des − ω̇_f)``; command ``Command.accel = τ / J``,
  ``Command.thrust = f``, with the nominal vehicle ``cfg.quad``.

In steady state ``ω̇_f = 0`` and ``τ_f = τ`` (an unsaturated constant command is delivered),
so ``α_des = 0``: a constant unmodelled moment leaves no attitude offset, where the
geometric controller settles ``e_R = τ_d / (J k_R)`` (``tests/test_indi.py``).  With a
perfect actuator model, ``Jω̇ = Jα_des + (1 − H) τ_d`` for the filter ``H``: the disturbance
is removed below the cut-off.

Departures: a first-order filter (Smeur et al. and paparazzi use a second-order
Butterworth); no adaptation of the control
effectiveness (Smeur et al.'s "adaptive" part); the thrust is the geometric one, not an
incremental thrust loop (Tal & Karaman); the motor lag acts on the wrench rather than on each
rotor speed (as ``_l1``'s predictor).  State at the first step: the previous rate is the
measured one (``ω̇ = 0``), ``ω̇_f = 0``, ``τ_f = 0`` (the hover moment), no delivered moment.
"""

from __future__ import annotations

from typing import Any, ClassVar, NamedTuple

import jax
import jax.numpy as jnp

from ._baselines import Geometric, euler_of
from ._controllers import Command, Observation, info
from ._dynamics import lag_factor
from ._fields import Leaf, leaf, pytree_dataclass
from ._l1 import _deliverable
from ._registry import register

__all__ = ["INDI", "INDIState"]


class INDIState(NamedTuple):
    """The INDI loop's memory (of the previous step)."""

    rate: jax.Array  # (3,) measured body rate [rad/s]
    accel_f: jax.Array  # (3,) filtered measured angular acceleration ω̇_f [rad/s²]
    moment_f: jax.Array  # (3,) filtered delivered moment τ_f [N m]
    command: jax.Array  # (4,) the command: thrust [N] and moment [N m]
    lag: jax.Array  # (3,) the nominal actuator state: the moment the motors deliver at t_k [N m]


def mean_lag_factor(quad, t):
    """``(1 − e^{−t/τ_m}) τ_m / t``: the mean over ``[0, t]`` of the part of a step still to
    come (``lag_factor``); 0 when ``τ_m = 0``."""
    tau = jnp.where(quad.tau_m > 0, quad.tau_m, 1.0)
    return jnp.where(quad.tau_m > 0, (1.0 - lag_factor(quad, t)) * tau / t, 0.0)


@register("controller")
@pytree_dataclass
class INDI(Geometric):
    """Incremental nonlinear dynamic inversion of the body rates under geometric SE(3)
    position control (Smeur et al. 2016; Tal & Karaman 2021)."""

    name = "indi"
    label = "INDI + geometric SE(3) (Smeur 2016)"
    sections: ClassVar[tuple[str, ...]] = ()
    cutoff: Leaf = leaf(
        50.0,
        "low-pass cut-off of the measured angular acceleration and of the delivered moment, first order "
        "(choice; Smeur et al. 2016 and paparazzi use a second-order Butterworth)",
        "rad/s",
        check="positive",
    )

    def init(self, cfg, zeros) -> Any:
        z3 = jnp.zeros_like(zeros)
        return INDIState(z3, z3, z3, jnp.zeros(4, zeros.dtype), z3)

    def update(self, cfg, s: INDIState, obs: Observation, tp, k, dt):
        q = cfg.quad
        J = jnp.stack([q.ix, q.iy, q.iz])
        thrust, R_d, e_R, e_w = self.errors(cfg, obs, tp)
        alpha = -self.kp_att * e_R - self.kd_att * e_w
        first = k == 0
        w = obs.rate
        dw = jnp.where(first, 0.0, (w - s.rate) / dt)
        # the moment the last command delivered: rotor limits, then the motor lag (full model)
        if cfg.model.has_rotor_speeds:
            d = _deliverable(cfg, s.command)[1:]
            lag_end, lag_mean = lag_factor(q, dt), mean_lag_factor(q, dt)
        else:
            d = s.command[1:]
            lag_end = lag_mean = jnp.zeros((), w.dtype)
        d = jnp.where(first, 0.0, d)
        lag = d + lag_end * (s.lag - d)
        moment = d + lag_mean * (s.lag - d)
        c = jnp.exp(-self.cutoff * dt)
        accel_f = c * s.accel_f + (1.0 - c) * dw
        moment_f = c * s.moment_f + (1.0 - c) * moment
        tau = moment_f + J * (alpha - accel_f)
        state = INDIState(w, accel_f, moment_f, jnp.concatenate([thrust[None], tau]), lag)
        return Command(tau / J, thrust), state, info(euler_of(R_d))
