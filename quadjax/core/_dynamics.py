"""Equations of motion (paper Eqs 1–7, ``docs/model.md``): pure right-hand sides.

Both models share one state record, ``PlantState``; the reduced model leaves ``rotor``
unused (zeros) and keeps ``pos[2]`` and ``vel[2]`` constant (altitude is not simulated).
A right-hand side is ``f(quad, state, inputs) -> d state / dt`` with the inputs held over
the step.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ._frames import allocation, combine, frame_of, mixer
from ._math import spow
from ._vehicle import Quad, has_thrust_curve

__all__ = [
    "PlantState",
    "reduced_rhs",
    "full_rhs",
    "rotation",
    "euler_rates",
    "mix",
    "forces_torques",
    "net_rotor_speed",
    "rotor_rhs",
    "plant_rhs",
    "lag_factor",
]


class PlantState(NamedTuple):
    """Vehicle state."""

    pos: jax.Array  # (3,) world position x, y, z (z up) [m]
    vel: jax.Array  # (3,) world velocity [m/s]
    ang: jax.Array  # (3,) Euler angles roll φ, pitch θ, yaw ψ (ZYX) [rad]
    rate: jax.Array  # (3,) full: body rates wx, wy, wz; reduced: Euler rates [rad/s]
    rotor: jax.Array  # (4,) rotor speeds w1..w4 [rad/s] (full model; zeros when reduced)


def rotation(ang):
    """``R = Rz(ψ) Ry(θ) Rx(φ)``: body vectors to world vectors."""
    phi, th, psi = ang[0], ang[1], ang[2]
    cf, sf = jnp.cos(phi), jnp.sin(phi)
    ct, st = jnp.cos(th), jnp.sin(th)
    cp, sp = jnp.cos(psi), jnp.sin(psi)
    return jnp.stack(
        [
            jnp.stack([cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf]),
            jnp.stack([sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf]),
            jnp.stack([-st, ct * sf, ct * cf]),
        ]
    )


def euler_rates(ang, omega):
    """Eq 3: Euler-angle rates (φ̇, θ̇, ψ̇) from body rates (wx, wy, wz)."""
    phi, th = ang[0], ang[1]
    cf, sf, ct, tt = jnp.cos(phi), jnp.sin(phi), jnp.cos(th), jnp.tan(th)
    wx, wy, wz = omega[0], omega[1], omega[2]
    return jnp.stack([wx + wy * sf * tt + wz * cf * tt, wy * cf - wz * sf, (wy * sf + wz * cf) / ct])


def reduced_rhs(quad: Quad, state: PlantState, accel_cmd, dist=None, force_acc=None):
    """Reduced model: ``Θ̈ = −C1 Θ̇ + C2 u (+ d)`` and Eqs 6–7 for x, y.

    ``accel_cmd`` is the normalised input ``C2 u`` [rad/s²] per axis (roll, pitch, yaw);
    ``dist`` an angular-acceleration disturbance [rad/s²]; ``force_acc`` a (3,) world
    acceleration disturbance [m/s²] of which x and y act.
    """
    phi, th, psi = state.ang[0], state.ang[1], state.ang[2]
    g = quad.g
    ax = g * (th * jnp.cos(psi) + phi * jnp.sin(psi))
    ay = g * (th * jnp.sin(psi) - phi * jnp.cos(psi))
    acc = jnp.stack([ax, ay, jnp.zeros_like(ax)])
    if force_acc is not None:
        acc = acc + force_acc.at[2].set(0.0)
    ang_acc = -quad.c1 * state.rate + accel_cmd
    if dist is not None:
        ang_acc = ang_acc + dist
    return PlantState(
        pos=state.vel.at[2].set(0.0), vel=acc, ang=state.rate, rate=ang_acc, rotor=jnp.zeros_like(state.rotor)
    )


def mix(quad: Quad, thrust, u):
    """Rotor mixing, before saturation: (4,) commanded squared rotor speeds.

    ``w² = M (T/b, u_φ, u_θ, u_ψ)`` with ``M`` the mixer of ``quad.frame``
    (``quadjax.core._frames``); for the '+' layout ``w1² = S/4 − u_θ/2 − u_ψ/4``,
    ``w2² = S/4 − u_φ/2 + u_ψ/4``, ``w3² = S/4 + u_θ/2 − u_ψ/4``, ``w4² = S/4 + u_φ/2 + u_ψ/4``.

    Args:
      thrust: total thrust T [N].
      u: (3,) paper-unit inputs (u_φ, u_θ, u_ψ) [rad²/s²].
    """
    m = mixer(frame_of(quad.frame))
    xs = (thrust / quad.b, u[0], u[1], u[2])
    return jnp.stack([combine(m[i], xs) for i in range(4)])


def forces_torques(quad: Quad, w_sq, eff=None):
    """Eq 4 for any layout: ``T = b Σ w_i²``, ``τx = l b Σ ŷ_i w_i²``, ``τy = −l b Σ x̂_i w_i²``,
    ``τz = −d Σ s_i w_i²`` (for '+': ``l b (w4² − w2²)``, ``l b (w3² − w1²)``,
    ``d (w2² + w4² − w1² − w3²)``).

    With polynomial curves (``quad.rotor_curve``: ``b0 + b1 w + b w²``, ``d0 + d1 w + d w²``,
    ``docs/model.md``) each ``w_i²`` stands for ``w_i² + (b1 w_i + b0)/b`` in the thrust and
    the arm torques and ``w_i² + (d1 w_i + d0)/d`` in the drag torque; their terms are
    added to the quadratic ones.

    ``eff``: (4,) rotor efficiencies (a ``fault``, ``quadjax.core._environment``): rotor
    ``i``'s thrust and drag torque times ``eff[i]``; ``None``: all 1 (not computed)."""
    a = allocation(frame_of(quad.frame))
    if eff is not None:
        return _forces_torques_eff(quad, a, w_sq, eff)
    ws = [w_sq[i] for i in range(4)]
    thrust = quad.b * jnp.sum(w_sq)
    tx = quad.arm * quad.b * combine(a[1], ws, positive_first=True)
    ty = quad.arm * quad.b * combine(a[2], ws, positive_first=True)
    tz = quad.d * combine(a[3], ws, positive_first=True)
    if has_thrust_curve(quad):  # static: a quadratic vehicle computes exactly the lines above
        w = spow(w_sq, 0.5)
        fl = quad.b1 * w + quad.b0
        ql = quad.d1 * w + quad.d0
        fls, qls = [fl[i] for i in range(4)], [ql[i] for i in range(4)]
        thrust = thrust + jnp.sum(fl)
        tx = tx + quad.arm * combine(a[1], fls, positive_first=True)
        ty = ty + quad.arm * combine(a[2], fls, positive_first=True)
        tz = tz + combine(a[3], qls, positive_first=True)
    return thrust, jnp.stack([tx, ty, tz])


def _forces_torques_eff(quad: Quad, a, w_sq, eff):
    """``forces_torques`` with rotor ``i``'s thrust ``f_i`` and drag torque ``q_i`` times
    ``eff[i]``: ``T = Σ f_i``, ``τx = l Σ ŷ_i f_i``, ``τy = −l Σ x̂_i f_i``, ``τz = −Σ s_i q_i``."""
    f = quad.b * w_sq
    q = quad.d * w_sq
    if has_thrust_curve(quad):
        w = spow(w_sq, 0.5)
        f = f + quad.b1 * w + quad.b0
        q = q + quad.d1 * w + quad.d0
    f, q = eff * f, eff * q
    fs, qs = [f[i] for i in range(4)], [q[i] for i in range(4)]
    tx = quad.arm * combine(a[1], fs, positive_first=True)
    ty = quad.arm * combine(a[2], fs, positive_first=True)
    tz = combine(a[3], qs, positive_first=True)
    return jnp.sum(f), jnp.stack([tx, ty, tz])


def net_rotor_speed(quad: Quad, w):
    """``Ω_r = Σ s_i w_i`` [rad/s] (the rotors' angular momentum about z is ``Iw Ω_r``);
    '+': ``w1 − w2 + w3 − w4``."""
    spins = [r[2] for r in frame_of(quad.frame).rotors]
    return combine(spins, [w[i] for i in range(4)])


def full_rhs(
    quad: Quad, state: PlantState, w_sq, force_dist=None, torque_dist=None, rotor_acc=None, air=None, eff=None
):
    """Full 6-DOF model (Eqs 1–5, z up) at the rotor speeds ``w_sq``.

    Args:
      w_sq: (4,) squared rotor speeds [rad²/s²].
      rotor_acc: (4,) rotor accelerations ẇ_i [rad/s²] for the spin-up reaction torque
        ``−Iw Ω̇_r`` about body z (``Ω̇_r = Σ s_i ẇ_i``); ``None``: not modelled.
      air: (3,) the air's velocity [m/s, world] (a ``wind``): the rotor drag acts on the
        air-relative velocity ``R^T (v − air)``; ``None``: still air.
      eff: (4,) rotor efficiencies (``forces_torques``); ``None``: all 1.
    """
    thrust, tau = forces_torques(quad, w_sq) if eff is None else forces_torques(quad, w_sq, eff)
    R = rotation(state.ang)
    m = quad.mass
    e3 = jnp.array([0.0, 0.0, 1.0], dtype=state.vel.dtype)
    w = spow(w_sq, 0.5)  # sqrt with a finite derivative at w = 0 (rotor off or clipped)
    f = R[:, 2] * thrust - m * quad.g * e3
    # Rotor drag (the paper's m_w term), body x-y, proportional to the summed rotor speed.
    v_body = R.T @ (state.vel if air is None else state.vel - air)
    drag_b = -quad.k_rd * jnp.sum(w) * v_body * jnp.array([1.0, 1.0, 0.0], dtype=v_body.dtype)
    f = f + R @ drag_b
    if force_dist is not None:
        f = f + force_dist
    acc = f / m
    wx, wy, wz = state.rate[0], state.rate[1], state.rate[2]
    ix, iy, iz = quad.ix, quad.iy, quad.iz
    # net rotor speed Σ s_i w_i ('+': w1 − w2 + w3 − w4, rotors 1 and 3 spin about +z)
    om_r = net_rotor_speed(quad, w)
    tq = tau if torque_dist is None else tau + torque_dist
    dwx = (tq[0] - (iz - iy) * wy * wz - quad.iw * wy * om_r) / ix - quad.c1 * wx
    dwy = (tq[1] - (ix - iz) * wx * wz + quad.iw * wx * om_r) / iy - quad.c1 * wy
    yaw = tq[2] if rotor_acc is None else tq[2] - quad.iw * net_rotor_speed(quad, rotor_acc)
    dwz = (yaw - (iy - ix) * wx * wy) / iz - quad.c1 * wz
    return PlantState(
        pos=state.vel,
        vel=acc,
        ang=euler_rates(state.ang, state.rate),
        rate=jnp.stack([dwx, dwy, dwz]),
        rotor=jnp.zeros_like(state.rotor),
    )


def lag_factor(quad: Quad, t):
    """``exp(−t/τ_m)``, the part of a rotor speed step still to come after ``t`` [s]; 0 when
    ``τ_m = 0`` (no lag)."""
    tau = jnp.where(quad.tau_m > 0, quad.tau_m, 1.0)
    return jnp.where(quad.tau_m > 0, jnp.exp(-t / tau), 0.0)


def rotor_rhs(quad: Quad, w, w_cmd):
    """First-order motor: ``ẇ = (w_cmd − w)/τ_m`` [rad/s²]; 0 when ``τ_m = 0`` (the rotors
    follow the command at once)."""
    tau = jnp.where(quad.tau_m > 0, quad.tau_m, 1.0)
    return jnp.where(quad.tau_m > 0, (w_cmd - w) / tau, jnp.zeros_like(w))


def plant_rhs(
    quad: Quad, state: PlantState, w_cmd, force_dist=None, torque_dist=None, spin_up: bool = False, air=None, eff=None
) -> PlantState:
    """The full model with its motors (``docs/model.md``): the body at the rotor speeds
    ``state.rotor`` (:func:`full_rhs`) and ``ẇ = (w_cmd − w)/τ_m`` (:func:`rotor_rhs`).

    Args:
      w_cmd: (4,) commanded rotor speeds [rad/s], after the limits.
      spin_up: add the spin-up reaction torque ``−Iw Ω̇_r`` about body z.
      air, eff: a wind's air velocity and a fault's rotor efficiencies (``full_rhs``).
    """
    w = state.rotor
    w_dot = rotor_rhs(quad, w, w_cmd)
    d = full_rhs(quad, state, w * w, force_dist, torque_dist, rotor_acc=w_dot if spin_up else None, air=air, eff=eff)
    return d._replace(rotor=w_dot)
