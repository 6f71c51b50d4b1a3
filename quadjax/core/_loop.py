"""One control step of the closed loop, read against the paper's Fig. 3:

trajectory → controller (the paper's: planner, Eqs 8–12 → adaptive PD law, Eq 13 →
mechanism, Eqs 20–29 → gain update and sensitivity filter, Eqs 16–21 → reference model,
Eq 15) → plant model and integrator → metrics.

``init(cfg, dtype)`` builds the state, ``step(cfg, state) -> (state, Record)`` advances it
by ``sim.dt``.  The controller (``cfg.controller``, ``core/_controllers.py``) is designed
with the nominal ``cfg.quad``; the plant is ``cfg.plant``.  Sensor noise corrupts what the
controller sees; with a delay line (``cfg.latency``, ``core/_latency.py``) it sees the
measurement ``latency.delay`` old.  The metrics (``cfg.metrics``) use the true state.
Both functions are pure; ``quadjax.rollout`` scans ``step`` over a horizon.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from ._controllers import Observation
from ._environment import is_active
from ._latency import init_line, push_and_read
from ._metrics import Carry, accum_init, accumulate, gain_runaway
from ._vehicle import c2

__all__ = ["State", "Record", "init", "step", "cast"]


class State(NamedTuple):
    """Everything that evolves, per control step."""

    k: jax.Array  # () int32 step index; t = k dt
    plant: Any  # the vehicle (the model's state: ``PlantState`` for the built-ins)
    controller: Any  # the controller's own state (``AdaptivePDState`` for the paper's)
    acc: Carry  # running sums of the metrics and the failure bookkeeping
    # (latency.buffer + 1, 12) past measurements (m_pos, m_vel, m_ang, m_rate), slot j the one
    # j steps old; None without a delay line (latency.buffer = 0)
    delay_line: Any = None

    # The paper controller's parts, as 0.2 read them (``state.adaptive.kappa_p``).
    @property
    def planner(self):
        return self.controller.planner

    @property
    def reference(self):
        return self.controller.reference

    @property
    def adaptive(self):
        return self.controller.adaptive

    @property
    def mechanism(self):
        return self.controller.mechanism


class Record(NamedTuple):
    """What one step shows (the logged time series are decimated ``Record``s)."""

    time: jax.Array  # () [s]
    position: jax.Array  # (3,) world position [m]
    position_desired: jax.Array  # (3,) [m]
    angles: jax.Array  # (3,) Θ = roll, pitch, yaw [rad]
    angles_command: jax.Array  # (3,) Θc [rad]
    angles_reference: jax.Array  # (3,) Θmc [rad]
    u: jax.Array  # (3,) control inputs (u_φ, u_θ, u_ψ) [rad²/s²]
    kp: jax.Array  # (3,) the controller's gain k̂p [paper units: 1/(rad s²)·C2⁻¹]
    kd: jax.Array  # (3,) the controller's gain k̂d [paper units]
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
    plant = cfg.model.init(cfg.plant, cfg.init, z3)
    line = None
    if cfg.latency.buffer:  # the delay line starts full of the initial state's (noise-free) measurement
        pos, vel = cfg.model.observe(plant, cfg.trajectory(jnp.zeros((), dtype)))
        line = init_line(cfg.latency.buffer, (pos, vel, plant.ang, plant.rate))
    return State(
        k=jnp.zeros((), jnp.int32),
        plant=plant,
        controller=cfg.controller.init(cfg, z3),
        acc=accum_init(z3, cfg.metrics),
        delay_line=line,
    )


def step(cfg, s: State):
    """One control step at ``t_k = k dt``: the next state and this step's ``Record``."""
    dt = cfg.sim.dt
    t = s.k.astype(s.plant.pos.dtype) * dt
    tp = cfg.trajectory(t)
    pos, vel = cfg.model.observe(s.plant, tp)
    m_pos, m_vel, m_ang, m_rate = cfg.noise.measure(s.k, pos, vel, s.plant.ang, s.plant.rate)
    line = s.delay_line
    if line is not None:  # control latency: what the controller sees is latency.delay old
        line, (m_pos, m_vel, m_ang, m_rate) = push_and_read(
            line, s.k, (m_pos, m_vel, m_ang, m_rate), cfg.latency.delay, dt
        )
    obs = Observation(m_pos, m_vel, m_ang, m_rate, cfg.model.angle_rates(m_ang, m_rate))
    command, controller, shown = cfg.controller.update(cfg, s.controller, obs, tp, s.k, dt)
    a = command.accel
    C2 = c2(cfg.quad)
    u = a / C2
    meas = (m_pos, m_vel, m_ang)
    # a controller that commands the thrust: models that take it (``thrust=``); a wind or a
    # fault: models with ``plant_events`` (``t=``, checked by validate); else every model's
    # protocol, with its own altitude loop
    extra: dict = {} if command.thrust is None else {"thrust": command.thrust}
    if is_active(getattr(cfg, "wind", None)) or is_active(getattr(cfg, "fault", None)):
        extra["t"] = t
    plant, rotor, saturated = cfg.model.advance(cfg, s.plant, a, u, tp, meas, cfg.disturbance(t), dt, **extra)
    ang = s.plant.ang
    theta_c, theta_mc = shown.angles_command, shown.angles_reference
    e, ec, pos_err = theta_mc - ang, theta_c - ang, tp.pos - pos
    if shown.gains is None:
        runaway = jnp.zeros((), bool)
    else:
        ratio = c2(cfg.plant) / C2  # the plant's effective gains are κ C2,plant / C2
        runaway = gain_runaway(shown.gains[0] * ratio, shown.gains[1] * ratio, cfg.plant.c1, dt)
    acc = accumulate(
        cfg.sim, s.acc, t, dt, e, ec, u, pos_err, ang, saturated, plant, shown.gains, runaway, yaw_d=tp.yaw, accel=a
    )
    record = Record(t, pos, tp.pos, ang, theta_c, theta_mc, u, shown.kp, shown.kd, shown.sigma, 0.5 * e * e, rotor)
    # A diverged run is frozen at its last healthy state: its logs show where it failed (not
    # NaN), and reverse-mode derivatives of the partial indices stay finite (no 0·NaN).
    stop = acc.fail_time < jnp.inf
    nxt = jax.tree_util.tree_map(
        lambda old, new: jnp.where(stop, old, new), (s.plant, s.controller), (plant, controller)
    )
    plant_next, controller_next = nxt
    if line is not None:
        line = jnp.where(stop, s.delay_line, line)
    return State(s.k + 1, plant_next, controller_next, acc, line), record
