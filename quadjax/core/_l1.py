"""L1 adaptive augmentation of the geometric controller (``controller = "l1_geometric"``;
``docs/model.md``, "Baseline controllers").

Wu, Cheng, Zhao, Gahlawat, Ackerman, Lakshmanan, Yang, Yu and Hovakimyan (2023), "L1Quad:
L1 adaptive augmentation of geometric control for agile quadrotors with performance
guarantees" (arXiv:2302.07208), in the discrete form of AdaptiveQuadBench's
``controller/geometric_control_l1.py`` (Dz298/AdaptiveQuadBench, on rotorpy).  The baseline
is :class:`~quadjax.core._baselines.Geometric` (its leaves are this controller's too); its
thrust and moment ``u_b = (f, M)`` are augmented by ``u_ad``:

* state predictor of ``z = (v, Ω)`` (world velocity, body rates), one Euler step of ``dt``
  with the previous step's attitude, inputs and estimates::

      v̂⁺ = v̂ + (−g e3 + R e3 (f_b + f_ad + σ_m,f)/m + (R e1 σ_um,1 + R e2 σ_um,2)/m + A_v ṽ) dt
      Ω̂⁺ = Ω̂ + (−J⁻¹ Ω × JΩ + J⁻¹ (M_b + M_ad + σ_m,M) + A_Ω Ω̃) dt

  with ``ṽ = v̂ − v``, ``Ω̃ = Ω̂ − Ω`` (the previous step's) and ``A = −a`` Hurwitz;
* piecewise-constant adaptation (sampling time ``dt``): ``Φ⁻¹μ = A e^{A dt} z̃ /
  (e^{A dt} − 1)`` on the new prediction error, then ``σ = −B̄⁻¹ Φ⁻¹μ``, i.e.
  ``σ_m,f = −m R e3·Φ⁻¹μ_v``, ``σ_um,i = −m R e_i·Φ⁻¹μ_v``, ``σ_m,M = −J Φ⁻¹μ_Ω``;
* low-pass filters (first order, exact discretisation ``e^{−ω dt}``): one on the thrust
  channel, two in series on the moment channel; ``u_ad = −filtered σ_m``;
* command ``u = u_b + u_ad``: thrust ``f_b + f_ad`` (``Command.thrust``) and body angular
  acceleration ``(M_b + M_ad)/J`` (``Command.accel``), with the nominal vehicle.

Defaults are AdaptiveQuadBench's ("for large uncertainties"): ``A_v = A_Ω = −1``
(``predictor_rate_* = 1`` here, as the leaves must be positive) and 500 rad/s cut-offs.
The state starts as theirs: predictions, previous measurements and inputs zero, ``R = I``.
"""

from __future__ import annotations

from typing import Any, ClassVar, NamedTuple

import jax
import jax.numpy as jnp

from ._baselines import Geometric
from ._controllers import Command, Observation
from ._dynamics import forces_torques, lag_factor, rotation
from ._fields import Leaf, leaf, pytree_dataclass
from ._models import commanded_speeds_sq
from ._registry import register
from ._vehicle import c2

__all__ = ["L1Geometric", "L1State"]

_AQB = "AdaptiveQuadBench (Dz298/AdaptiveQuadBench, controller/geometric_control_l1.py)"


class L1State(NamedTuple):
    """The L1 loop's memory (all of the previous step)."""

    v_hat: jax.Array  # (3,) predicted world velocity [m/s]
    w_hat: jax.Array  # (3,) predicted body rates [rad/s]
    R: jax.Array  # (3, 3) attitude
    v: jax.Array  # (3,) measured velocity
    w: jax.Array  # (3,) measured body rates
    u_b: jax.Array  # (4,) baseline thrust [N] and moment [N m]
    u_ad: jax.Array  # (4,) adaptive thrust and moment
    sigma_m: jax.Array  # (4,) matched uncertainty estimate (thrust, moment)
    sigma_um: jax.Array  # (2,) unmatched uncertainty estimate (body x, y forces) [N]
    lpf1: jax.Array  # (4,) first low-pass filter state
    lpf2: jax.Array  # (4,) second low-pass filter state (moment channel)
    u_lag: jax.Array  # (4,) the predictor's estimate of the applied thrust and moment (motor lag)


@register("controller")
@pytree_dataclass
class L1Geometric(Geometric):
    """L1 adaptive augmentation of geometric SE(3) control (Wu et al. 2023, L1Quad)."""

    name = "l1_geometric"
    label = "L1 + geometric SE(3) (Wu 2023)"
    sections: ClassVar[tuple[str, ...]] = ()
    predictor_rate_v: Leaf = leaf(1.0, f"velocity predictor rate a_v, A_s = -a_v ({_AQB})", "1/s", check="positive")
    predictor_rate_w: Leaf = leaf(1.0, f"body-rate predictor rate a_Omega ({_AQB})", "1/s", check="positive")
    cutoff_thrust: Leaf = leaf(500.0, f"thrust-channel low-pass cut-off ({_AQB})", "rad/s", check="positive")
    cutoff_moment: Leaf = leaf(500.0, f"moment-channel first low-pass cut-off ({_AQB})", "rad/s", check="positive")
    cutoff_moment2: Leaf = leaf(500.0, f"moment-channel second low-pass cut-off ({_AQB})", "rad/s", check="positive")

    def init(self, cfg, zeros) -> Any:
        z3 = jnp.zeros_like(zeros)
        z4 = jnp.zeros(4, zeros.dtype)
        return L1State(z3, z3, jnp.eye(3, dtype=zeros.dtype), z3, z3, z4, z4, z4, jnp.zeros(2, zeros.dtype), z4, z4, z4)

    def update(self, cfg, s: L1State, obs: Observation, tp, k, dt):
        q = cfg.quad
        m, g = q.mass, q.g
        J = jnp.stack([q.ix, q.iy, q.iz])
        base, _, shown = Geometric.update(self, cfg, (), obs, tp, k, dt)
        u_b = jnp.concatenate([base.thrust[None], base.accel * J])
        R, v, w = rotation(obs.ang), obs.vel, obs.rate
        e3 = jnp.array([0.0, 0.0, 1.0], dtype=v.dtype)
        a_v, a_w = -self.predictor_rate_v, -self.predictor_rate_w
        # state predictor: the previous step's attitude, delivered wrench and estimates
        u = s.u_lag + s.sigma_m
        v_hat = (
            s.v_hat
            + (
                -e3 * g
                + s.R[:, 2] * u[0] / m
                + s.R[:, 0] * s.sigma_um[0] / m
                + s.R[:, 1] * s.sigma_um[1] / m
                + (s.v_hat - s.v) * a_v
            )
            * dt
        )
        w_hat = s.w_hat + (-jnp.cross(s.w, J * s.w) / J + u[1:] / J + (s.w_hat - s.w) * a_w) * dt
        # piecewise-constant adaptation on this step's prediction error
        ev, ew = jnp.exp(a_v * dt), jnp.exp(a_w * dt)
        mu_v = (v_hat - v) / (ev - 1.0) * a_v * ev
        mu_w = (w_hat - w) / (ew - 1.0) * a_w * ew
        sigma_m = jnp.concatenate([(-jnp.dot(R[:, 2], mu_v) * m)[None], -J * mu_w])
        sigma_um = jnp.stack([-jnp.dot(R[:, 0], mu_v) * m, -jnp.dot(R[:, 1], mu_v) * m])
        # low-pass filters: thrust once, moments twice
        c1 = jnp.exp(
            -jnp.concatenate([jnp.asarray(self.cutoff_thrust)[None], jnp.broadcast_to(self.cutoff_moment, (3,))]) * dt
        )
        lpf1 = c1 * s.lpf1 + (1.0 - c1) * sigma_m
        c2_ = jnp.exp(-self.cutoff_moment2 * dt)
        lpf2 = jnp.concatenate([lpf1[:1], c2_ * s.lpf2[1:] + (1.0 - c2_) * lpf1[1:]])
        u_ad = -lpf2
        first = k == 0  # warm start: predictions at the measurement, no estimate yet
        u_ad = jnp.where(first, 0.0, u_ad)
        total = u_b + u_ad
        # what the motors will deliver of it: the nominal rotor limits, then the nominal lag
        delivered = _deliverable(cfg, total) if cfg.model.has_rotor_speeds else total
        lag = lag_factor(q, dt)
        u_lag = jnp.where(first, delivered, delivered + lag * (s.u_lag - delivered))
        z = jnp.zeros_like(sigma_m)
        state = L1State(
            jnp.where(first, v, v_hat),
            jnp.where(first, w, w_hat),
            R,
            v,
            w,
            u_b,
            u_ad,
            jnp.where(first, z, sigma_m),
            jnp.where(first, 0.0, sigma_um),
            jnp.where(first, z, lpf1),
            jnp.where(first, z, lpf2),
            u_lag,
        )
        return Command(total[1:] / J, total[0]), state, shown


def _deliverable(cfg, wrench):
    """The thrust and moment the nominal vehicle's rotors can give of ``wrench`` (4,):
    mixed to rotor speeds as the full model mixes, clipped to the rotor limits, and back
    (``_models.commanded_speeds_sq``, ``forces_torques``); ``wrench`` itself when no rotor
    saturates."""
    q = cfg.quad
    J = jnp.stack([q.ix, q.iy, q.iz])
    _, sat = commanded_speeds_sq(q, wrench[0], wrench[1:] / J / c2(q))
    f, tau = forces_torques(q, sat)
    return jnp.concatenate([f[None], tau])
