"""The paper's L2 performance indices and divergence detection, accumulated in the scan
carry so that a sweep never stores a trajectory (``docs/model.md``, metrics).

``L2[x] = sqrt(mean of x² over the window t_k ≥ t0)``; angles in degrees.  A run diverges
when a state becomes non-finite, ``|roll|`` or ``|pitch|`` exceeds ``sim.tilt_limit`` or
the position error exceeds ``sim.position_limit``.  From then on its sums are frozen.

**A diverged run has no indices.**  Every index of ``Metrics`` (L2, position RMS, largest
angle, saturated fraction) of a run that diverged is ``+inf``: the run did not finish, so
under every "smaller is better" reduction (``argmin``, sorting, ranking, quantiles) it
scores worse than any run that did, and ``ok``, ``fail_time`` and ``fail_reason`` say what
happened.  The values over ``[t0, fail_time)`` are kept under their own name,
``Metrics.partial`` (a ``PartialIndices``; the same numbers as the indices for a healthy
run): tuning's differentiable cost uses them, with its divergence penalty, and reports
show them labelled as partial.  In strict JSON ``+inf`` is written ``null``.

The criteria, checked on the state after each step, in this order (``fail_reason``):

1. ``nonfinite``: an angle, position, rate or gain is NaN or infinite;
2. ``angle``: ``|roll|`` or ``|pitch|`` exceeds ``sim.tilt_limit`` [rad];
3. ``position``: the position-error norm exceeds ``sim.position_limit`` [m];
4. ``gain``: gain runaway past the discrete stability bound of the Euler-discretised
   attitude loop, ``4 − 2 dt (C1 + κd) + dt² κp ≤ 0`` on an axis (the plant's effective
   gains ``κ C2,plant / C2``): the sampled loop then amplifies its fastest mode every step;
5. ``rate``: a body (reduced model: Euler) rate exceeds ``sim.rate_limit`` [rad/s];
6. ``saturation``: a rotor command has been clipped at every step for
   ``sim.saturation_limit`` seconds (sustained bang-bang; full model).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._math import spow

__all__ = ["Accum", "Metrics", "PartialIndices", "INDEX_FIELDS", "accum_init", "accumulate", "finalize", "RAD2DEG", "FAIL_REASONS", "gain_runaway",
           "METRIC_COLUMNS", "metrics_table", "metrics_matrix"]

#: ``Metrics.fail_reason`` codes.
FAIL_REASONS = ("none", "nonfinite", "angle", "position", "gain", "rate", "saturation")

RAD2DEG = 180.0 / math.pi
AXES = ("roll", "pitch", "yaw")
#: The names of the indices everywhere (Python ``metrics_table``, the sweep CSV/Parquet,
#: JSON outputs, plots' ``--index``), in the sweep table's order.  Units: ``l2_e_*``,
#: ``l2_ec_*``, ``max_angle_deg`` deg; ``l2_u_*`` rad²/s²; ``pos_rms_*`` m;
#: ``saturated_fraction`` 1; ``fail_time`` s (inf: never diverged); ``fail_reason`` a
#: name of ``FAIL_REASONS``.
METRIC_COLUMNS = (
    tuple(f"l2_e_{a}" for a in AXES)
    + tuple(f"l2_ec_{a}" for a in AXES)
    + tuple(f"l2_u_{a}" for a in AXES)
    + ("pos_rms_x", "pos_rms_y", "pos_rms_z", "pos_rms_total", "max_angle_deg", "saturated_fraction", "fail_time",
       "fail_reason")
)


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
    sat_run: jax.Array  # () consecutive steps with a rotor command clipped, up to now
    reason: jax.Array  # () int32 code of the first failure (FAIL_REASONS; 0: none)


#: The fields of ``Metrics`` that are indices (``+inf`` for a diverged run), as in ``PartialIndices``.
INDEX_FIELDS = ("l2_e", "l2_ec", "l2_u", "pos_rms", "pos_rms_total", "max_angle", "saturated_fraction")


class PartialIndices(NamedTuple):
    """The indices over ``[t0, min(fail_time, T))``: for a healthy run the same numbers as
    ``Metrics``; for a diverged run the truncated values, finite, never comparable with a
    healthy run's (``Metrics.partial``)."""

    l2_e: jax.Array  # (3,) L2[e] over the window up to the failure [deg]
    l2_ec: jax.Array  # (3,) L2[e_c] [deg]
    l2_u: jax.Array  # (3,) L2[u] [rad²/s²]
    pos_rms: jax.Array  # (3,) RMS position error per world axis [m]
    pos_rms_total: jax.Array  # () RMS of the position-error norm [m]
    max_angle: jax.Array  # () largest |roll| or |pitch| [deg]
    saturated_fraction: jax.Array  # () fraction of window steps with a rotor saturated [-]


class Metrics(NamedTuple):
    """Performance indices; angles per axis (roll, pitch, yaw).  Every index is ``+inf``
    when the run diverged (``ok`` False; ``fail_time``, ``fail_reason`` say when and why);
    ``partial`` keeps the values up to the failure.  ``to_dict()`` (= ``metrics_row``)
    gives them flat under the ``METRIC_COLUMNS`` names."""

    l2_e: jax.Array  # (3,) L2[e], e = Θmc − Θ; inf if diverged [deg]
    l2_ec: jax.Array  # (3,) L2[e_c], e_c = Θc − Θ; inf if diverged [deg]
    l2_u: jax.Array  # (3,) L2[u]; inf if diverged [rad²/s², paper units]
    pos_rms: jax.Array  # (3,) RMS position error per world axis x, y, z; inf if diverged [m]
    pos_rms_total: jax.Array  # () RMS of the position-error norm; inf if diverged [m]
    max_angle: jax.Array  # () largest |roll| or |pitch|; inf if diverged [deg]
    ok: jax.Array  # () bool: the run never diverged [-]
    fail_time: jax.Array  # () time it diverged (inf if never) [s]
    saturated_fraction: jax.Array  # () fraction of window steps with a rotor saturated (full model); inf if diverged [-, 0..1]
    fail_reason: jax.Array  # () int32 code of the first failure criterion, FAIL_REASONS[code] [-]
    partial: PartialIndices  # the indices up to the failure, finite (= the above for a healthy run) [as above]

    def to_dict(self) -> dict:
        """The flat view of one run, ``metrics_row(self)``."""
        return metrics_row(self)


def accum_init(zeros) -> Accum:
    zero = jnp.zeros((), zeros.dtype)
    return Accum(zeros, zeros, zeros, zeros, zero, zero, jnp.asarray(jnp.inf, zeros.dtype), zero, zero,
                 jnp.zeros((), jnp.int32))


def gain_runaway(kappa_p, kappa_d, c1, dt):
    """True where ``4 − 2 dt (C1 + κd) + dt² κp ≤ 0``: the Euler-discretised loop
    ``θ̈ = −(C1 + κd) θ̇ − κp θ`` has an eigenvalue at or beyond −1."""
    return jnp.any(4.0 - 2.0 * dt * (c1 + kappa_d) + dt * dt * kappa_p <= 0.0)


def _failure(sim, plant_next, gains_next, pos_err, sat_run, runaway, dt):
    """The code of the first failed criterion (0 if healthy)."""
    finite = jnp.all(jnp.isfinite(plant_next.ang))
    for x in (plant_next.pos, plant_next.rate, *gains_next):
        finite = finite & jnp.all(jnp.isfinite(x))
    checks = (
        ~finite,
        ~(jnp.max(jnp.abs(plant_next.ang[:2])) <= sim.tilt_limit),
        ~(jnp.sum(pos_err * pos_err) <= sim.position_limit**2),
        runaway,
        ~(jnp.max(jnp.abs(plant_next.rate)) <= sim.rate_limit),
        sat_run * dt >= sim.saturation_limit,
    )
    code = jnp.zeros((), jnp.int32)
    for i, bad in reversed(list(enumerate(checks, start=1))):
        code = jnp.where(bad, i, code)
    return code


def accumulate(sim, acc: Accum, t, dt, e, ec, u, pos_err, ang, saturated, plant_next, gains_next, runaway) -> Accum:
    """Add step ``t``'s sample (the true state at ``t``) and check the next state's health.

    A diverged run stops accumulating (NaN never reaches the sums); its sample at ``t``
    is still counted (the state was healthy), later ones are dropped.
    """
    dtype = e.dtype
    w_in = (t >= sim.t0 - 0.25 * dt).astype(dtype)
    sat_run = (acc.sat_run + 1.0) * saturated
    code = _failure(sim, plant_next, gains_next, pos_err, sat_run, runaway, dt)
    healthy = code == 0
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
        sat_run=sat_run,
        reason=jnp.where(healthy | already, acc.reason, code),
    )
    kept = acc._replace(fail_time=nxt.fail_time, reason=nxt.reason)
    return jax.tree_util.tree_map(lambda a, b: jnp.where(already, a, b), kept, nxt)


def _partial(acc: Accum) -> PartialIndices:
    n = jnp.maximum(acc.n, 1.0)
    pos_ms = acc.pos2 / n
    # spow(·, 0.5), not sqrt: an index that is identically 0 (z in the reduced model, roll
    # in a pure yaw manoeuvre) would otherwise send 0·inf = NaN back into the whole carry.
    rms = lambda ms: spow(ms, 0.5)  # noqa: E731
    return PartialIndices(
        l2_e=rms(acc.e2 / n) * RAD2DEG,
        l2_ec=rms(acc.ec2 / n) * RAD2DEG,
        l2_u=rms(acc.u2 / n),
        pos_rms=rms(pos_ms),
        pos_rms_total=rms(jnp.sum(pos_ms)),
        max_angle=acc.max_angle * RAD2DEG,
        saturated_fraction=acc.sat / n,
    )


def finalize(acc: Accum) -> Metrics:
    """One run's indices from its sums (``vmap`` it for a batch): ``+inf`` for a diverged
    run, whose values up to the failure are ``partial``."""
    part = _partial(acc)
    ok = ~(acc.fail_time < jnp.inf)
    full = {f: jnp.where(ok, getattr(part, f), jnp.inf) for f in INDEX_FIELDS}
    return Metrics(**full, ok=ok, fail_time=acc.fail_time, fail_reason=acc.reason, partial=part)


def metrics_matrix(m: Metrics) -> np.ndarray:
    """``(members, len(METRIC_COLUMNS))`` float64, leading (vmap) axes flattened;
    ``fail_reason`` as its code."""
    vec = [np.asarray(x, dtype=np.float64) for x in (m.l2_e, m.l2_ec, m.l2_u, m.pos_rms)]
    rest = [np.asarray(x, dtype=np.float64) for x in (m.pos_rms_total, m.max_angle, m.saturated_fraction, m.fail_time,
                                                      m.fail_reason)]
    cols = [v.reshape(-1, 3) for v in vec] + [r.reshape(-1, 1) for r in rest]
    return np.concatenate(cols, axis=1)


def metrics_table(m: Metrics) -> dict:
    """The indices as a table: a flat dict of 1-D columns under the ``METRIC_COLUMNS``
    names, plus ``status`` (``"ok"``/``"diverged"``); ``fail_reason`` is the name
    (``FAIL_REASONS``).  One row per member (leading vmap axes flattened, C order; one row
    for a single run), so that ``pandas.DataFrame(metrics_table(m))`` is the table.

    A diverged member's indices are ``+inf`` (``Metrics``), so ``np.argmin`` of a column
    picks the best member that finished; the truncated values are in ``m.partial``.
    """
    return _columns(m)


def metrics_row(m: Metrics) -> dict:
    """One run's ``metrics_table`` as plain Python values (floats and strings)."""
    if np.size(m.fail_time) != 1:
        raise ValueError(f"metrics_row: one run's metrics expected, got a batch of {np.size(m.fail_time)}; "
                         "use metrics_table for a batch")
    return {k: (str(v[0]) if v.dtype.kind == "U" else float(v[0])) for k, v in _columns(m).items()}


def _columns(m: Metrics) -> dict:
    mat = metrics_matrix(m)
    fr = METRIC_COLUMNS.index("fail_reason")
    codes = mat[:, fr].astype(np.int64)
    status = np.where(np.isposinf(mat[:, METRIC_COLUMNS.index("fail_time")]), "ok", "diverged")
    out = {c: mat[:, i] for i, c in enumerate(METRIC_COLUMNS)}
    out["fail_reason"] = np.asarray(FAIL_REASONS)[codes]
    out["status"] = status
    return out
