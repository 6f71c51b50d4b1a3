"""Plant models: the reduced model (the paper's simulation model) and the full 6-DOF model
with its altitude loop, rotor mixer, saturation and motor lag (``docs/model.md``).

A model is a record with the protocol::

    init(plant, initial, zeros) -> state
    observe(state, tp) -> (pos, vel)                  # the true position and velocity
    angle_rates(ang, rate) -> Θ̇                       # what the PD law differentiates
    advance(cfg, state, a, u, tp, meas, dist, dt) -> (state, rotor, saturated)

where ``a = C2 u`` is the controller's normalised input, designed with the nominal
vehicle ``cfg.quad`` and applied to the simulated vehicle ``cfg.plant``; ``meas`` is the
measured ``(pos, vel, ang)``, ``dist`` the disturbance's ``(force, torque)`` or ``None``.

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
* ``check(cfg, key)``: optional cross-field rules on concrete values, raising
  ``ConfigError`` (``quadjax.config.validate``).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ._dynamics import PlantState, euler_rates, full_rhs, mix, reduced_rhs
from ._errors import ConfigError
from ._fields import Leaf, leaf, pytree_dataclass
from ._math import spow
from ._registry import register
from ._vehicle import c2, hover_speed, max_rotor_speed_sq

__all__ = ["Reduced", "Full", "has_rotor_speeds"]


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

    def advance(self, cfg, state: PlantState, a, u, tp, meas, dist, dt):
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
    damping, an altitude PD loop, rotor mixing, saturation to ``[0, w_max]`` and an
    optional first-order motor lag."""

    name = "full"
    has_rotor_speeds = True
    reads = ("mass", "arm", "ix", "iy", "iz", "iw", "b", "d", "g", "c1", "k_rd", "thrust_to_weight", "tau_m")
    kp_z: Leaf = leaf(4.0, "altitude loop kpz", "1/s^2", check="positive")
    kd_z: Leaf = leaf(4.0, "altitude loop kdz", "1/s", check="positive")

    def init(self, plant, ini, zeros) -> PlantState:
        return _initial_state(ini, zeros, jnp.full(4, hover_speed(plant), zeros.dtype))

    def observe(self, state: PlantState, tp):
        return state.pos, state.vel

    def angle_rates(self, ang, rate):
        return euler_rates(ang, rate)

    def check(self, cfg, key: str) -> None:
        """Cross-field rule (``quadjax.config.validate``): the simulated vehicle must be able to
        hover, ``plant.thrust_to_weight >= 1`` (concrete values)."""
        ttw = np.asarray(cfg.plant.thrust_to_weight)
        if np.any(ttw < 1.0):
            raise ConfigError(
                "plant.thrust_to_weight", ttw.tolist(), "must be >= 1 (the vehicle must be able to hover)"
            )

    def thrust(self, q, tp, m_pos, m_vel, m_ang):
        """Altitude loop: total thrust [N] for ``z̈ = z̈d + kpz (zd − z) + kdz (żd − ż)``."""
        cf, ct = jnp.cos(m_ang[0]), jnp.cos(m_ang[1])
        return (
            q.mass
            * (q.g + tp.acc[2] + self.kp_z * (tp.pos[2] - m_pos[2]) + self.kd_z * (tp.vel[2] - m_vel[2]))
            / (cf * ct)
        )

    def advance(self, cfg, state: PlantState, a, u, tp, meas, dist, dt):
        q, qp = cfg.quad, cfg.plant
        m_pos, m_vel, m_ang = meas
        w_sq_cmd = mix(q, self.thrust(q, tp, m_pos, m_vel, m_ang), u)
        w_sq_sat = jnp.clip(w_sq_cmd, 0.0, max_rotor_speed_sq(qp))
        saturated = jnp.any(w_sq_sat != w_sq_cmd).astype(a.dtype)
        w_cmd = spow(w_sq_sat, 0.5)  # sqrt with a finite derivative at a rotor clipped to 0
        tau_safe = jnp.where(qp.tau_m > 0, qp.tau_m, 1.0)
        lag = jnp.where(qp.tau_m > 0, jnp.exp(-dt / tau_safe), 0.0)
        rotor = w_cmd + (state.rotor - w_cmd) * lag
        w_sq = rotor * rotor
        f_d, t_d = (None, None) if dist is None else dist
        nxt = cfg.integrator(lambda s: full_rhs(qp, s, w_sq, f_d, t_d), state._replace(rotor=rotor), dt)
        return nxt._replace(rotor=rotor), rotor, saturated
