"""Plant models: the reduced model (the paper's simulation model) and the full 6-DOF model
with its altitude loop, rotor mixer, saturation and motor lag (``docs/model.md``).

A model is a record with the protocol::

    init(plant, initial, zeros) -> state
    observe(state, tp) -> (pos, vel)                  # the true position and velocity
    angle_rates(ang, rate) -> Θ̇                       # what the PD law differentiates
    advance(cfg, state, a, u, tp, meas, dist, dt) -> (state, rotor, saturated)
    advance(..., thrust=T)                            # only for a controller that commands thrust
    advance(..., t=t)                                 # only with a wind or a fault (plant_events)

where ``a = C2 u`` is the controller's normalised input, designed with the nominal
vehicle ``cfg.quad`` and applied to the simulated vehicle ``cfg.plant``; ``meas`` is the
measured ``(pos, vel, ang)``, ``dist`` the disturbance's ``(force, torque)`` or ``None``;
``thrust`` [N] the controller's collective thrust when it makes one (``Command.thrust``; a
model that has no altitude ignores it, one with an altitude loop uses it instead).

A model's state is its own: any pytree with the fields ``pos``, ``vel`` (3,) world [m],
[m/s], ``ang`` (3,) Euler angles [rad] and ``rate`` (3,) [rad/s] (a ``NamedTuple`` with
more fields of its own is fine; both built-ins use ``PlantState``).  The loop reads only
``ang``, ``rate`` and ``pos`` (its dtype, and the divergence checks of ``_metrics``), and
the position and velocity through ``observe``; everything else stays inside the model.
``rotor`` (4,) [rad/s] is what ``advance`` says the rotors do: it is the logged
``Record.rotor_speeds``; ``saturated`` () is 1.0 when a rotor command was clipped.

Class attributes (facts the edge reads before tracing):

* ``name``: the config name (``@register("model")``);
* ``has_rotor_speeds``: whether ``rotor`` means anything (``False``: the saved run drops
  ``rotor_speeds``; a model without the attribute is taken to have them);
* ``reads`` / ``force_reads``: the vehicle fields it reads (``quadjax.config.advice``);
* ``plant_events``: whether ``advance`` takes the step's time ``t=`` and applies
  ``cfg.wind`` and ``cfg.fault`` (``quadjax.core._environment``; a model without it is
  refused a wind or a fault);
* ``check(cfg, key)``: optional cross-field rules on concrete values, raising
  ``ConfigError`` (``quadjax.config.validate``).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ._dynamics import PlantState, euler_rates, lag_factor, mix, net_rotor_speed, plant_rhs, reduced_rhs
from ._errors import ConfigError
from ._fields import Leaf, leaf, pytree_dataclass, static
from ._math import spow
from ._registry import register
from ._vehicle import (
    c2,
    has_thrust_curve,
    hover_speed,
    max_rotor_speed_sq,
    min_rotor_speed_sq,
    speed_sq_for_thrust,
)

__all__ = ["Reduced", "Full", "has_rotor_speeds", "motor_step", "commanded_speeds_sq"]


def has_rotor_speeds(model) -> bool:
    """Whether ``model``'s ``advance`` returns rotor speeds that mean anything."""
    return bool(getattr(model, "has_rotor_speeds", True))


def _initial_state(ini, zeros, rotor) -> PlantState:
    return PlantState(ini.position + zeros, ini.velocity + zeros, ini.angles + zeros, ini.rates + zeros, rotor)


@register("model")
@pytree_dataclass
class Reduced:
    """Reduced model: ``Θ̈ = −C1 Θ̇ + C2 u`` per axis and the small-angle Eqs 6–7 for x, y;
    altitude is not simulated (``z ≡ z_d``)."""

    name = "reduced"
    has_rotor_speeds = False  # it returns zeros: altitude and rotors are not simulated
    #: plant (``quad``/``plant``) fields this model reads; the others cannot act
    reads = ("arm", "ix", "iy", "iz", "b", "d", "g", "c1", "mass")
    #: fields it reads only to turn a disturbance force into an acceleration
    force_reads = ("mass",)

    def init(self, plant, ini, zeros) -> PlantState:
        return _initial_state(ini, zeros, jnp.zeros(4, zeros.dtype))

    def observe(self, state: PlantState, tp):
        return state.pos.at[2].set(tp.pos[2]), state.vel.at[2].set(tp.vel[2])

    def angle_rates(self, ang, rate):
        return rate

    def advance(self, cfg, state: PlantState, a, u, tp, meas, dist, dt, thrust=None):  # no altitude: thrust unused
        qp = cfg.plant
        # the plant's own effectiveness acts on the nominal controller's input: C2p u
        accel = a * (c2(qp) / c2(cfg.quad))
        ang_d = acc_d = None
        if dist is not None:
            ang_d = dist[1] / jnp.stack([qp.ix, qp.iy, qp.iz])
            acc_d = dist[0] / qp.mass
        nxt = cfg.integrator(lambda s: reduced_rhs(qp, s, accel, ang_d, acc_d), state, dt)
        return nxt, state.rotor, jnp.zeros((), a.dtype)


@register("model")
@pytree_dataclass
class Full:
    """Full 6-DOF model (Eqs 1–5) with rotor speeds, gyroscopic and Coriolis terms, C1
    damping, an altitude PD loop, rotor mixing, rotor speed limits, an optional first-order
    motor lag (exact within the step), thrust and torque curves and, optionally, the
    spin-up reaction torque (``docs/model.md``)."""

    name = "full"
    has_rotor_speeds = True
    plant_events = True
    reads = (
        "mass",
        "arm",
        "ix",
        "iy",
        "iz",
        "iw",
        "b",
        "d",
        "g",
        "c1",
        "k_rd",
        "thrust_to_weight",
        "tau_m",
        "rotor_speed_min",
        "rotor_speed_max",
        "b0",
        "b1",
        "d0",
        "d1",
    )
    kp_z: Leaf = leaf(4.0, "altitude loop kpz", "1/s^2", check="positive")
    kd_z: Leaf = leaf(4.0, "altitude loop kdz", "1/s", check="positive")
    spin_up: bool = static(
        False,
        "spin-up reaction torque -Iw dOmega_r/dt about body z when rotor speeds change (docs/model.md)",
        choices=(False, True),
    )

    def init(self, plant, ini, zeros) -> PlantState:
        return _initial_state(ini, zeros, jnp.full(4, hover_speed(plant), zeros.dtype))

    def observe(self, state: PlantState, tp):
        return state.pos, state.vel

    def angle_rates(self, ang, rate):
        return euler_rates(ang, rate)

    def check(self, cfg, key: str) -> None:
        """Cross-field rules (``quadjax.config.validate``, concrete values): the simulated
        vehicle must be able to hover, ``plant.thrust_to_weight >= 1``; curve terms need
        ``rotor_curve = "polynomial"``; ``rotor_speed_min < rotor_speed_max`` when that is set."""
        ttw = np.asarray(cfg.plant.thrust_to_weight)
        if np.any(ttw < 1.0):
            raise ConfigError(
                "plant.thrust_to_weight", ttw.tolist(), "must be >= 1 (the vehicle must be able to hover)"
            )
        for side in ("quad", "plant"):
            v = getattr(cfg, side)
            for f in ("b0", "b1", "d0", "d1"):
                x = np.asarray(getattr(v, f))
                if v.rotor_curve != "polynomial" and np.any(x != 0):
                    raise ConfigError(f"{side}.{f}", x.tolist(), f"acts only with {side}.rotor_curve = 'polynomial'")
            lo, hi = np.asarray(v.rotor_speed_min), np.asarray(v.rotor_speed_max)
            if np.any((hi > 0) & (lo >= hi)):
                raise ConfigError(f"{side}.rotor_speed_min", lo.tolist(), f"must be below {side}.rotor_speed_max")

    def thrust(self, q, tp, m_pos, m_vel, m_ang):
        """Altitude loop: total thrust [N] for ``z̈ = z̈d + kpz (zd − z) + kdz (żd − ż)``."""
        cf, ct = jnp.cos(m_ang[0]), jnp.cos(m_ang[1])
        return (
            q.mass
            * (q.g + tp.acc[2] + self.kp_z * (tp.pos[2] - m_pos[2]) + self.kd_z * (tp.vel[2] - m_vel[2]))
            / (cf * ct)
        )

    def advance(self, cfg, state: PlantState, a, u, tp, meas, dist, dt, thrust=None, t=None):
        """``thrust`` [N]: a controller's collective thrust command; ``None``: the altitude loop.
        ``t`` [s]: the step's time, given with a wind or a fault (held through the step)."""
        q, qp = cfg.quad, cfg.plant
        air = eff = None
        if t is not None:
            air = cfg.wind.air_velocity(t)
            qp, eff = cfg.fault.apply(qp, t)
        m_pos, m_vel, m_ang = meas
        if thrust is None:
            thrust = self.thrust(q, tp, m_pos, m_vel, m_ang)
        w_sq_want, w_sq_sat = commanded_speeds_sq(q, thrust, u, limits=qp)
        saturated = jnp.any(w_sq_sat != w_sq_want).astype(a.dtype)
        w_cmd = spow(w_sq_sat, 0.5)  # sqrt with a finite derivative at a rotor clipped to 0
        f_d, t_d = (None, None) if dist is None else dist
        nxt = motor_step(qp, state, w_cmd, dt, cfg.integrator, f_d, t_d, spin_up=self.spin_up, air=air, eff=eff)
        return nxt, nxt.rotor, saturated


def commanded_speeds_sq(q, thrust, u, limits=None):
    """``(wanted, clipped)`` (4,) squared rotor speeds for the thrust ``thrust`` [N] and the
    paper-unit inputs ``u`` (3,): mixed with the nominal vehicle ``q`` (``_dynamics.mix``:
    each rotor asked for the thrust ``b w²``; on a thrust curve the nominal curve is
    inverted for the speed that gives it), then clipped to the rotor range of ``limits``
    (default ``q``; the full model clips to the simulated vehicle's)."""
    limits = q if limits is None else limits
    w_sq = mix(q, thrust, u)
    want = speed_sq_for_thrust(q, q.b * w_sq) if has_thrust_curve(q) else w_sq
    return want, jnp.clip(want, min_rotor_speed_sq(limits), max_rotor_speed_sq(limits))


def motor_step(
    quad, state: PlantState, w_cmd, h, integrator, force_dist=None, torque_dist=None, spin_up=False, air=None, eff=None
):
    """Advance the full model with its motors by ``h`` at the command ``w_cmd`` (4,) [rad/s]
    (``docs/model.md``, "Motor dynamics").

    The first-order lag is solved exactly within the step: the rotors run at
    ``w(t) = w_cmd + (w0 − w_cmd) e^{−t/τ_m}`` (a local clock ``t`` integrated with the
    state), so every stage of the integrator sees the speed of its own time and the step
    ends on the exact lagged speed.  With ``spin_up`` the rotors' change of momentum acts
    on the body: ``−Iw Ω̇_r`` about z, and for ``τ_m = 0`` (speeds that jump) the impulse
    ``Δω_z = −Iw ΔΩ_r / Iz`` at the start of the step.
    """
    w0 = state.rotor
    if spin_up:
        jump = jnp.where(quad.tau_m > 0, 0.0, net_rotor_speed(quad, w_cmd) - net_rotor_speed(quad, w0))
        state = state._replace(rate=state.rate.at[2].add(-quad.iw * jump / quad.iz))

    def rotor_at(t):
        return w_cmd + (w0 - w_cmd) * lag_factor(quad, t)

    def rhs(y):
        s, t = y
        d = plant_rhs(
            quad, s._replace(rotor=rotor_at(t)), w_cmd, force_dist, torque_dist, spin_up=spin_up, air=air, eff=eff
        )
        return d, jnp.ones_like(t)

    clock = jnp.zeros((), w0.dtype)
    nxt, _ = integrator(rhs, (state._replace(rotor=rotor_at(clock)), clock), h)
    return nxt._replace(rotor=rotor_at(h + clock))
