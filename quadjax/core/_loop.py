"""One control step of the closed loop, read against the paper's Fig. 3:

trajectory → planner (Eqs 8–12) → adaptive PD law (Eq 13) → mechanism (Eqs 20–29) →
gain update and sensitivity filter (Eqs 16–21) → reference model (Eq 15) → plant model
and integrator → metrics.

``init(cfg, dtype)`` builds the state, ``step(cfg, state) -> (state, Record)`` advances it
by ``sim.dt``.  The controller is designed with the nominal ``cfg.quad``; the plant is
``cfg.plant``.  Sensor noise corrupts what the controller sees; the metrics use the true
state.  Both functions are pure; ``quadjax.rollout`` scans ``step`` over a horizon.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from ._adaptive import AdaptiveState, adaptive_init, pd_law, sliding_variable, update_gains
from ._dynamics import PlantState
from ._metrics import Accum, accum_init, accumulate, gain_runaway
from ._planner import PlannerState, plan, planner_init
from ._reference import ReferenceState, reference_init, reference_step
from ._vehicle import c2

__all__ = ["State", "Record", "init", "step", "cast"]


class State(NamedTuple):
    """Everything that evolves, per control step."""

    k: jax.Array  # () int32 step index; t = k dt
    plant: PlantState  # the vehicle
    planner: PlannerState  # previous command (for Θ̇c)
    reference: ReferenceState  # reference-model output Θmc, Θ̇mc
    adaptive: AdaptiveState  # sensitivity filter ξ, ξ̇ and the gains κp, κd
    mechanism: Any  # the mechanism's own state (differentiator, integrator)
    acc: Accum  # running sums of the indices


class Record(NamedTuple):
    """What one step shows (the logged time series are decimated ``Record``s)."""

    time: jax.Array  # () [s]
    position: jax.Array  # (3,) world position [m]
    position_desired: jax.Array  # (3,) [m]
    angles: jax.Array  # (3,) Θ = roll, pitch, yaw [rad]
    angles_command: jax.Array  # (3,) Θc [rad]
    angles_reference: jax.Array  # (3,) Θmc [rad]
    u: jax.Array  # (3,) control inputs (u_φ, u_θ, u_ψ) [rad²/s²]
    kp: jax.Array  # (3,) adaptive gain k̂p [paper units: 1/(rad s²)·C2⁻¹]
    kd: jax.Array  # (3,) adaptive gain k̂d [paper units]
    sigma: jax.Array  # (3,) sliding variable σ [rad/s]
    cost: jax.Array  # (3,) J = e²/2 [rad²]
    rotor_speeds: jax.Array  # (4,) w1..w4 [rad/s] (zeros for the reduced model)


def cast(cfg, dtype):
    """Float leaves of ``cfg`` to ``dtype``; integer leaves (PRNG keys) stay as they are."""

    def one(x):
        x = jnp.asarray(x)
        return x.astype(dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x

    return jax.tree_util.tree_map(one, cfg)


def init(cfg, dtype) -> State:
    """The state at ``t = 0`` (``cfg`` already cast to ``dtype``)."""
    z3 = jnp.zeros(3, dtype)
    return State(
        k=jnp.zeros((), jnp.int32),
        plant=cfg.model.init(cfg.plant, cfg.init, z3),
        planner=planner_init(z3),
        reference=reference_init(cfg.init.angles, z3),
        adaptive=adaptive_init(cfg.adapt, cfg.reference, cfg.quad.c1, z3),
        mechanism=cfg.mechanism.init(z3),
        acc=accum_init(z3),
    )


def step(cfg, s: State):
    """One control step at ``t_k = k dt``: the next state and this step's ``Record``."""
    dt = cfg.sim.dt
    t = s.k.astype(s.plant.pos.dtype) * dt
    tp = cfg.trajectory(t)
    pos, vel = cfg.model.observe(s.plant, tp)
    m_pos, m_vel, m_ang, m_rate = cfg.noise.measure(s.k, pos, vel, s.plant.ang, s.plant.rate)
    (theta_c, dtheta_c), planner = plan(cfg.planner, s.planner, tp, m_pos, m_vel, cfg.quad.g, s.k, dt)
    a = pd_law(s.adaptive, theta_c, dtheta_c, m_ang, cfg.model.angle_rates(m_ang, m_rate))
    C2 = c2(cfg.quad)
    u = a / C2
    sigma, e_m = sliding_variable(cfg.adapt, s.reference.theta_mc, s.reference.dtheta_mc, m_ang, m_rate)
    (s_p, s_d), mechanism = cfg.mechanism.update(s.mechanism, sigma, e_m, dt, cfg.smoothing)
    r = cfg.adapt.regressor(m_ang, s.reference.theta_mc, theta_c)
    adaptive = update_gains(cfg.adapt, cfg.reference, s.adaptive, r, s_p, s_d, dt)
    reference = reference_step(cfg.reference, s.reference, theta_c, dt)
    plant, rotor, saturated = cfg.model.advance(cfg, s.plant, a, u, tp, (m_pos, m_vel, m_ang), cfg.disturbance(t), dt)
    ang = s.plant.ang
    e, ec, pos_err = s.reference.theta_mc - ang, theta_c - ang, tp.pos - pos
    ratio = c2(cfg.plant) / C2  # the plant's effective gains are κ C2,plant / C2
    runaway = gain_runaway(adaptive.kappa_p * ratio, adaptive.kappa_d * ratio, cfg.plant.c1, dt)
    acc = accumulate(cfg.sim, s.acc, t, dt, e, ec, u, pos_err, ang, saturated, plant, (adaptive.kappa_p, adaptive.kappa_d), runaway)
    record = Record(t, pos, tp.pos, ang, theta_c, s.reference.theta_mc, u, s.adaptive.kappa_p / C2,
                    s.adaptive.kappa_d / C2, sigma, 0.5 * e * e, rotor)
    nxt = (plant, planner, reference, adaptive, mechanism)
    # A diverged run is frozen at its last healthy state: its logs show where it failed (not
    # NaN), and reverse-mode derivatives of the partial indices stay finite (no 0·NaN).
    stop = acc.fail_time < jnp.inf
    nxt = jax.tree_util.tree_map(lambda old, new: jnp.where(stop, old, new), (s.plant, s.planner, s.reference, s.adaptive, s.mechanism), nxt)
    return State(s.k + 1, *nxt, acc), record
