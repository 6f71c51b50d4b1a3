"""The paper's L2 performance indices and divergence detection, accumulated in the scan
carry so that a sweep never stores a trajectory (``docs/model.md``, metrics).

``L2[x] = sqrt(mean of x² over the window t_k ≥ t0)``; angles in degrees.  A run diverges
when a state becomes non-finite, ``|roll|`` or ``|pitch|`` exceeds ``sim.angle_limit`` or
the position error exceeds ``sim.position_limit``.  From then on its sums are frozen, so
its indices cover ``[t0, fail_time)`` and stay finite.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ._math import spow

__all__ = ["Accum", "Metrics", "accum_init", "accumulate", "finalize", "RAD2DEG"]

RAD2DEG = 180.0 / math.pi


class Accum(NamedTuple):
    """Running sums over the L2 window."""

    e2: jax.Array  # (3,) Σ e² [rad²]
    ec2: jax.Array  # (3,) Σ e_c² [rad²]
    u2: jax.Array  # (3,) Σ u² [(rad²/s²)²]
    pos2: jax.Array  # (3,) Σ (p_d − p)² per world axis [m²]
    n: jax.Array  # () number of samples in the window
    max_angle: jax.Array  # () max |φ|, |θ| seen [rad]
    fail_time: jax.Array  # () time the run diverged (inf if never) [s]
    sat: jax.Array  # () steps in the window with a rotor command clipped (full model)


class Metrics(NamedTuple):
    """Performance indices; angles per axis (roll, pitch, yaw)."""

    l2_e: jax.Array  # (3,) L2[e], e = Θmc − Θ [deg]
    l2_ec: jax.Array  # (3,) L2[e_c], e_c = Θc − Θ [deg]
    l2_u: jax.Array  # (3,) L2[u] [rad²/s², paper units]
    pos_rms: jax.Array  # (3,) RMS position error per world axis x, y, z [m]
    pos_rms_total: jax.Array  # () RMS of the position-error norm [m]
    max_angle: jax.Array  # () largest |roll| or |pitch| [deg]
    ok: jax.Array  # () bool: the run never diverged
    fail_time: jax.Array  # () time it diverged (inf if never) [s]
    saturated_fraction: jax.Array  # () fraction of window steps with a rotor saturated (full model)


def accum_init(zeros) -> Accum:
    zero = jnp.zeros((), zeros.dtype)
    return Accum(zeros, zeros, zeros, zeros, zero, zero, jnp.asarray(jnp.inf, zeros.dtype), zero)


def _healthy(sim, plant_next, gains_next, pos_err):
    finite = [jnp.all(jnp.isfinite(x)) for x in (plant_next.ang, plant_next.pos, plant_next.rate, *gains_next)]
    ok = finite[0]
    for f in finite[1:]:
        ok = ok & f
    return ok & (jnp.max(jnp.abs(plant_next.ang[:2])) <= sim.angle_limit / RAD2DEG) & (jnp.sum(pos_err * pos_err) <= sim.position_limit**2)


def accumulate(sim, acc: Accum, t, dt, e, ec, u, pos_err, ang, saturated, plant_next, gains_next) -> Accum:
    """Add step ``t``'s sample (the true state at ``t``) and check the next state's health.

    A diverged run stops accumulating (NaN never reaches the sums); its sample at ``t``
    is still counted (the state was healthy), later ones are dropped.
    """
    dtype = e.dtype
    w_in = (t >= sim.t0 - 0.25 * dt).astype(dtype)
    healthy = _healthy(sim, plant_next, gains_next, pos_err)
    already = acc.fail_time < jnp.inf
    nxt = Accum(
        e2=acc.e2 + w_in * e * e,
        ec2=acc.ec2 + w_in * ec * ec,
        u2=acc.u2 + w_in * u * u,
        pos2=acc.pos2 + w_in * pos_err * pos_err,
        n=acc.n + w_in,
        max_angle=jnp.maximum(acc.max_angle, jnp.max(jnp.abs(ang[:2]))),
        fail_time=jnp.where(healthy | already, acc.fail_time, t + dt),
        sat=acc.sat + w_in * saturated,
    )
    return jax.tree_util.tree_map(lambda a, b: jnp.where(already, a, b), acc._replace(fail_time=nxt.fail_time), nxt)


def finalize(acc: Accum) -> Metrics:
    """The indices from the sums."""
    n = jnp.maximum(acc.n, 1.0)
    pos_ms = acc.pos2 / n
    # spow(·, 0.5), not sqrt: an index that is identically 0 (z in the reduced model, roll
    # in a pure yaw manoeuvre) would otherwise send 0·inf = NaN back into the whole carry.
    rms = lambda ms: spow(ms, 0.5)  # noqa: E731
    return Metrics(
        l2_e=rms(acc.e2 / n) * RAD2DEG,
        l2_ec=rms(acc.ec2 / n) * RAD2DEG,
        l2_u=rms(acc.u2 / n),
        pos_rms=rms(pos_ms),
        pos_rms_total=rms(jnp.sum(pos_ms)),
        max_angle=acc.max_angle * RAD2DEG,
        ok=~(acc.fail_time < jnp.inf),
        fail_time=acc.fail_time,
        saturated_fraction=acc.sat / n,
    )
