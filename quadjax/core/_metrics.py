"""Metrics as objects: the paper's L2 performance indices (Eqs 30–31), position RMS, the
largest angle and rotor saturation, and the comparison metrics (max and mean position
error, success within ``sim.success_bound``, heading error, control effort, convergence
time in x and y), each a
``Metric`` accumulated in the scan carry so that a sweep never stores a trajectory, and
divergence detection, built into ``Metrics`` (``docs/model.md``, metrics).

A metric is a frozen dataclass in the ``metric`` family with a ``name``, its ``fields``
(``Field``: name, unit, label, per-axis names, the direction that ranks members) and the
protocol ``init(zeros) -> carry``, ``update(carry, sample) -> carry`` (``sample`` a
``Sample``: the step's true signals and ``w``, 1 inside the L2 window), ``finalize(carry,
n) -> {field: value}`` (``n`` the number of window samples, at least 1).  A config's
``metrics`` (static; default: one of every registered metric) is what runs; every table,
CSV, JSON, plot, ranking, robustness and sensitivity list derives its columns from it.

``L2[x] = sqrt(mean of x² over the window t_k ≥ t0)``; angles in degrees.  A run diverges
when a state becomes non-finite, ``|roll|`` or ``|pitch|`` exceeds ``sim.tilt_limit`` or
the position error exceeds ``sim.position_limit``.  From then on its sums are frozen.

**A diverged run has no indices.**  Every index of ``Metrics`` (L2, position RMS, largest
angle, saturated fraction, the position errors, heading error, effort) of a run that
diverged is ``+inf`` (``Field.diverged``; ``success``, larger is better, is 0: a diverged
run is no success): the run did not finish, so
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

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._math import spow
from ._registry import FAMILIES, register

__all__ = [
    "Field",
    "Sample",
    "Carry",
    "Accum",
    "Metrics",
    "Indices",
    "PartialIndices",
    "INDEX_FIELDS",
    "accum_init",
    "accumulate",
    "finalize",
    "RAD2DEG",
    "FAIL_REASONS",
    "gain_runaway",
    "METRIC_COLUMNS",
    "metrics_table",
    "metrics_matrix",
    "metric_columns",
    "default_metrics",
    "index_fields",
    "field_of",
    "rms",
    "L2Error",
    "L2CommandError",
    "L2Input",
    "PositionRMS",
    "MaxAngle",
    "Saturation",
    "MaxPositionError",
    "MeanPositionError",
    "Success",
    "HeadingError",
    "ControlEffort",
    "wrap_angle",
]

#: ``Metrics.fail_reason`` codes.
FAIL_REASONS = ("none", "nonfinite", "angle", "position", "gain", "rate", "saturation")

RAD2DEG = 180.0 / math.pi
AXES = ("roll", "pitch", "yaw")
#: The columns every run has besides its metrics' (``metrics_table``, the sweep table).
FAILURE_COLUMNS = ("fail_time", "fail_reason")


class Field(NamedTuple):
    """One index of a metric: its ``name`` in ``Metrics`` (``m.l2_e``), unit and label, the
    per-axis names of a vector index (its columns are ``<column>_<axis>``), the column name
    if not ``name``, and how it ranks members (``"min"``: smaller is better)."""

    name: str
    unit: str
    label: str
    axes: tuple = ()
    column: str | None = None
    better: str = "min"
    smooth: bool = True  # differentiable in the parameters (analysed by elasticities and Sobol' indices)
    # its value for a diverged run: +inf (worse than any finished run under "min"); a
    # "max" index says its own worst value (``success``: 0, a diverged run is no success)
    diverged: float = math.inf

    @property
    def columns(self) -> tuple[str, ...]:
        base = self.column or self.name
        return tuple(f"{base}_{a}" for a in self.axes) if self.axes else (base,)


class Sample(NamedTuple):
    """One step's true signals, for ``Metric.update`` (the state at ``t``)."""

    t: jax.Array  # () time [s]
    dt: jax.Array  # () control step [s]
    w: jax.Array  # () 1 inside the L2 window t >= t0, else 0
    e: jax.Array  # (3,) e = Θmc − Θ [rad]
    ec: jax.Array  # (3,) e_c = Θc − Θ [rad]
    u: jax.Array  # (3,) control input u [rad²/s², paper units]
    pos_err: jax.Array  # (3,) p_d − p [m]
    ang: jax.Array  # (3,) Θ [rad]
    saturated: jax.Array  # () 1 when a rotor command was clipped (full model)
    accel: jax.Array = None  # type: ignore[assignment]  # accumulate gives it; (3,) angular-acceleration command a = C2 u (nominal C2) [rad/s²]
    yaw_err: jax.Array = None  # type: ignore[assignment]  # accumulate gives it; () heading error ψ − ψd wrapped to (−π, π] [rad]
    bound: jax.Array = None  # type: ignore[assignment]  # accumulate gives it; () sim.success_bound [m]
    settle: jax.Array = None  # type: ignore[assignment]  # accumulate gives it; () sim.success_settle [s]


def wrap_angle(x):
    """``x`` wrapped to ``(−π, π]`` [rad] (``π`` stays ``π``, ``−π`` becomes ``π``)."""
    return x - 2.0 * jnp.pi * jnp.ceil((x - jnp.pi) / (2.0 * jnp.pi))


def _norm(v):
    """``|v|`` with a finite derivative at ``v = 0`` (``rms`` of the squares' sum)."""
    return rms(jnp.sum(v * v))


def rms(ms):
    """``sqrt`` as ``spow(·, 0.5)``: an index that is identically 0 (z in the reduced model,
    roll in a pure yaw manoeuvre) would otherwise send 0·inf = NaN back into the carry."""
    return spow(ms, 0.5)


@dataclasses.dataclass(frozen=True)
class L2Error:
    """``L2[e]``, e = Θmc − Θ, per axis (Eq 30) [deg]."""

    name = "l2_e"
    fields = (Field("l2_e", "deg", "L2[e]", AXES),)

    def init(self, zeros):
        return zeros

    def update(self, c, s: Sample):
        return c + s.w * s.e * s.e

    def finalize(self, c, n):
        return {"l2_e": rms(c / n) * RAD2DEG}


@dataclasses.dataclass(frozen=True)
class L2CommandError:
    """``L2[e_c]``, e_c = Θc − Θ, per axis [deg]."""

    name = "l2_ec"
    fields = (Field("l2_ec", "deg", "L2[e_c]", AXES),)

    def init(self, zeros):
        return zeros

    def update(self, c, s: Sample):
        return c + s.w * s.ec * s.ec

    def finalize(self, c, n):
        return {"l2_ec": rms(c / n) * RAD2DEG}


@dataclasses.dataclass(frozen=True)
class L2Input:
    """``L2[u]`` per axis (Eq 31) [rad²/s², paper units]."""

    name = "l2_u"
    fields = (Field("l2_u", "rad²/s²", "L2[u]", AXES),)

    def init(self, zeros):
        return zeros

    def update(self, c, s: Sample):
        return c + s.w * s.u * s.u

    def finalize(self, c, n):
        return {"l2_u": rms(c / n)}


@dataclasses.dataclass(frozen=True)
class PositionRMS:
    """RMS position error per world axis and of its norm [m]."""

    name = "pos_rms"
    fields = (Field("pos_rms", "m", "position RMS", ("x", "y", "z")), Field("pos_rms_total", "m", "total position RMS"))

    def init(self, zeros):
        return zeros

    def update(self, c, s: Sample):
        return c + s.w * s.pos_err * s.pos_err

    def finalize(self, c, n):
        pos_ms = c / n
        return {"pos_rms": rms(pos_ms), "pos_rms_total": rms(jnp.sum(pos_ms))}


@dataclasses.dataclass(frozen=True)
class MaxAngle:
    """The largest ``|roll|`` or ``|pitch|`` over the whole run [deg]."""

    name = "max_angle"
    fields = (Field("max_angle", "deg", "max angle", column="max_angle_deg", smooth=False),)

    def init(self, zeros):
        return jnp.zeros((), zeros.dtype)

    def update(self, c, s: Sample):
        return jnp.maximum(c, jnp.max(jnp.abs(s.ang[:2])))

    def finalize(self, c, n):
        return {"max_angle": c * RAD2DEG}


@dataclasses.dataclass(frozen=True)
class Saturation:
    """Fraction of window steps with a rotor command clipped (full model) [-, 0..1]."""

    name = "saturation"
    fields = (Field("saturated_fraction", "-", "saturated fraction", smooth=False),)

    def init(self, zeros):
        return jnp.zeros((), zeros.dtype)

    def update(self, c, s: Sample):
        return c + s.w * s.saturated

    def finalize(self, c, n):
        return {"saturated_fraction": c / n}


# The comparison metrics below are ``smooth=False``: the sensitivity studies' index vector
# (elasticities, Sobol' indices) stays the paper's L2 indices and the position RMS.  The
# mean position error, heading error and effort are differentiable (``_norm`` has a finite
# derivative at 0), but analysing them too would change those studies' default output and
# their forward/reverse mode choice.


@dataclasses.dataclass(frozen=True)
class MaxPositionError:
    """The largest position-error norm ``max |p − p_d|`` over the window ``t ≥ t0`` [m]."""

    name = "pos_err_max"
    fields = (Field("pos_err_max", "m", "max position error", smooth=False),)

    def init(self, zeros):
        return jnp.zeros((), zeros.dtype)

    def update(self, c, s: Sample):
        return jnp.maximum(c, s.w * _norm(s.pos_err))

    def finalize(self, c, n):
        return {"pos_err_max": c}


@dataclasses.dataclass(frozen=True)
class MeanPositionError:
    """The time-mean position-error norm ``mean |p − p_d|`` over the window ``t ≥ t0`` [m]
    (``pos_rms_total`` is its RMS: the mean weighs a short excursion less)."""

    name = "pos_err_mean"
    fields = (Field("pos_err_mean", "m", "mean position error", smooth=False),)

    def init(self, zeros):
        return jnp.zeros((), zeros.dtype)

    def update(self, c, s: Sample):
        return c + s.w * _norm(s.pos_err)

    def finalize(self, c, n):
        return {"pos_err_mean": c / n}


@dataclasses.dataclass(frozen=True)
class Success:
    """1 if ``|p − p_d| ≤ sim.success_bound`` at every step ``t ≥ sim.success_settle``, else
    0 [-]; a diverged run is no success (0; higher is better: the mean over seeds is the
    success rate)."""

    name = "success"
    fields = (Field("success", "-", "success", better="max", smooth=False, diverged=0.0),)

    def init(self, zeros):
        return jnp.zeros((), zeros.dtype)

    def update(self, c, s: Sample):
        after = s.t >= s.settle - 0.25 * s.dt
        out = jnp.sum(s.pos_err * s.pos_err) > s.bound * s.bound
        return c + (after & out).astype(c.dtype)

    def finalize(self, c, n):
        return {"success": (c == 0).astype(c.dtype)}


@dataclasses.dataclass(frozen=True)
class HeadingError:
    """RMS of the heading error ``ψ − ψd`` (the trajectory's desired yaw), wrapped to
    ``(−π, π]``, over the window ``t ≥ t0`` [rad]."""

    name = "heading"
    fields = (Field("heading_rms", "rad", "heading error RMS", smooth=False),)

    def init(self, zeros):
        return jnp.zeros((), zeros.dtype)

    def update(self, c, s: Sample):
        return c + s.w * s.yaw_err * s.yaw_err

    def finalize(self, c, n):
        return {"heading_rms": rms(c / n)}


@dataclasses.dataclass(frozen=True)
class ControlEffort:
    """RMS over the window ``t ≥ t0`` of the norm of the body angular-acceleration command
    ``|a|``, ``a = C2 u`` (``Command.accel``, with the nominal vehicle's C2) [rad/s²].

    Every controller gives ``a`` (one that also commands the collective thrust, and one
    that leaves it to the model's altitude loop), and in rad/s² it does not depend on the
    paper's normalisation (``L2[u]`` is ``a / C2``).  The collective thrust is not in it:
    not every controller commands one."""

    name = "effort"
    fields = (Field("effort", "rad/s²", "control effort", smooth=False),)

    def init(self, zeros):
        return jnp.zeros((), zeros.dtype)

    def update(self, c, s: Sample):
        return c + s.w * jnp.sum(s.accel * s.accel)

    def finalize(self, c, n):
        return {"effort": rms(c / n)}


#: Position tolerance defining convergence in x and y [m] (the paper's "converges fastest").
CONVERGENCE_TOL = 0.05


@dataclasses.dataclass(frozen=True)
class ConvergenceTime:
    """Per axis x, y: the time after which the position error on that axis stays within
    0.05 m (``CONVERGENCE_TOL``), from t = 0 (the step after the last sample outside; 0 if
    there is none) [s], and whether the run ends within it (1) or not (0).

    **A run that has not converged by its end reads the horizon** in ``t_conv`` (the time
    of the sample after its last one, a lower bound of a convergence that may never come)
    and 0 in ``converged``: read ``t_conv`` only with ``converged`` (``compare``'s
    convergence claims keep a verdict "A converges faster" only when none of A's seeds is
    censored).  The paper's "MIT-HOSM converges fastest" in x and in y (Tables 2–3;
    ``studies.convergence_time`` reads it from a logged series, to the log's resolution
    ``sim.log_every · dt``).  A diverged run: ``+inf`` and 0."""

    name = "convergence"
    fields = (
        Field("t_conv", "s", "convergence time", axes=("x", "y"), smooth=False),
        Field("converged", "-", "converged", axes=("x", "y"), better="max", smooth=False, diverged=0.0),
    )

    def init(self, zeros):
        return (jnp.zeros(2, zeros.dtype), jnp.zeros(2, zeros.dtype))

    def update(self, c, s: Sample):
        t_after, _ = c
        outside = ~(jnp.abs(s.pos_err[:2]) <= CONVERGENCE_TOL)  # NaN counts as outside
        return (jnp.where(outside, s.t + s.dt, t_after), outside.astype(t_after.dtype))

    def finalize(self, c, n):
        t_after, outside_last = c
        return {"t_conv": t_after, "converged": 1.0 - outside_last}


BUILTIN = (
    L2Error,
    L2CommandError,
    L2Input,
    PositionRMS,
    MaxAngle,
    Saturation,
    MaxPositionError,
    MeanPositionError,
    Success,
    HeadingError,
    ControlEffort,
    ConvergenceTime,
)


def default_metrics() -> tuple:
    """One of every registered metric (the built-ins first): what a new config runs."""
    return tuple(cls() for cls in FAMILIES["metric"].values())


def index_fields(metrics) -> tuple[Field, ...]:
    return tuple(f for m in metrics for f in m.fields)


def metric_columns(metrics=None) -> tuple[str, ...]:
    """The table columns of ``metrics`` (default: the registered ones), then
    ``fail_time, fail_reason``."""
    metrics = default_metrics() if metrics is None else metrics
    return tuple(c for f in index_fields(metrics) for c in f.columns) + FAILURE_COLUMNS


def field_of(column: str, metrics=None) -> Field | None:
    """The ``Field`` a column belongs to (None for ``fail_time``/``fail_reason``)."""
    for f in index_fields(default_metrics() if metrics is None else metrics):
        if column in f.columns:
            return f
    return None


@jax.tree_util.register_pytree_node_class
class Indices:
    """Index name -> value, read as attributes (``m.partial.l2_e``) or items."""

    def __init__(self, values: dict):
        object.__setattr__(self, "_values", dict(values))

    def __getattr__(self, name):
        try:
            return self.__dict__["_values"][name]
        except KeyError:
            raise AttributeError(f"no index {name!r}: the indices are {', '.join(self.__dict__['_values'])}") from None

    def __getitem__(self, name):
        return self._values[name]

    def __iter__(self):
        return iter(self._values)

    def __len__(self):
        return len(self._values)

    def keys(self):
        return self._values.keys()

    def items(self):
        return self._values.items()

    def __repr__(self):
        return "Indices(" + ", ".join(f"{k}={v!r}" for k, v in self._values.items()) + ")"

    def tree_flatten(self):
        return tuple(self._values.values()), tuple(self._values)

    @classmethod
    def tree_unflatten(cls, keys, children):
        return cls(dict(zip(keys, children)))


#: 0.2's name of ``Metrics.partial``'s type.
PartialIndices = Indices


@jax.tree_util.register_pytree_node_class
class Metrics:
    """Performance indices of a run, one attribute per metric field (``m.l2_e``: per axis
    roll, pitch, yaw).  Every index is ``+inf`` when the run diverged (``ok`` False;
    ``fail_time``, ``fail_reason`` say when and why); ``partial`` keeps the values up to
    the failure.  ``metrics`` are the metric objects that made them; ``to_dict()``
    (= ``metrics_row``) gives them flat under their column names."""

    def __init__(self, indices: Indices, ok, fail_time, fail_reason, partial: Indices, metrics: tuple):
        d = self.__dict__
        d["indices"], d["ok"], d["fail_time"], d["fail_reason"] = indices, ok, fail_time, fail_reason
        d["partial"], d["metrics"] = partial, metrics

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        try:
            return self.__dict__["indices"]._values[name]
        except KeyError:
            raise AttributeError(
                f"Metrics has no {name!r}: its indices are {', '.join(self.__dict__['indices']._values)}"
            ) from None

    def __setattr__(self, name, value):
        raise AttributeError("Metrics is immutable")

    def __repr__(self):
        inner = ", ".join(f"{k}={v!r}" for k, v in self.indices.items())
        return f"Metrics({inner}, ok={self.ok!r}, fail_time={self.fail_time!r}, fail_reason={self.fail_reason!r})"

    @property
    def fields(self) -> tuple[Field, ...]:
        return index_fields(self.metrics)

    @property
    def columns(self) -> tuple[str, ...]:
        return metric_columns(self.metrics)

    def _asdict(self) -> dict:
        return {
            **self.indices._values,
            "ok": self.ok,
            "fail_time": self.fail_time,
            "fail_reason": self.fail_reason,
            "partial": self.partial,
        }

    def to_dict(self) -> dict:
        """The flat view of one run, ``metrics_row(self)``."""
        return metrics_row(self)

    def tree_flatten(self):
        return (self.indices, self.ok, self.fail_time, self.fail_reason, self.partial), self.metrics

    @classmethod
    def tree_unflatten(cls, metrics, children):
        return cls(*children, metrics)


def accum_init(zeros, metrics) -> Carry:
    """The carry at t = 0 for ``metrics`` (a tuple of metric objects)."""
    zero = jnp.zeros((), zeros.dtype)
    return Carry(
        zero,
        jnp.asarray(jnp.inf, zeros.dtype),
        zero,
        jnp.zeros((), jnp.int32),
        tuple(m.init(zeros) for m in metrics),
        tuple(metrics),
    )


@jax.tree_util.register_pytree_node_class
class Carry:
    """The metrics' scan carry: failure bookkeeping and one carry per metric (the metric
    objects are static data, so that a config's ``metrics`` are part of what compiles)."""

    __slots__ = ("n", "fail_time", "sat_run", "reason", "values", "metrics")

    def __init__(self, n, fail_time, sat_run, reason, values, metrics):
        self.n, self.fail_time, self.sat_run, self.reason, self.values, self.metrics = (
            n,
            fail_time,
            sat_run,
            reason,
            values,
            metrics,
        )

    def replace(self, **kw) -> Carry:
        d = {k: getattr(self, k) for k in self.__slots__}
        d.update(kw)
        return Carry(**d)

    def tree_flatten(self):
        return (self.n, self.fail_time, self.sat_run, self.reason, self.values), self.metrics

    @classmethod
    def tree_unflatten(cls, metrics, children):
        return cls(*children, metrics)


def gain_runaway(kappa_p, kappa_d, c1, dt):
    """True where ``4 − 2 dt (C1 + κd) + dt² κp ≤ 0``: the Euler-discretised loop
    ``θ̈ = −(C1 + κd) θ̇ − κp θ`` has an eigenvalue at or beyond −1."""
    return jnp.any(4.0 - 2.0 * dt * (c1 + kappa_d) + dt * dt * kappa_p <= 0.0)


def _failure(sim, plant_next, gains_next, pos_err, sat_run, runaway, dt):
    """The code of the first failed criterion (0 if healthy)."""
    finite = jnp.all(jnp.isfinite(plant_next.ang))
    for x in (plant_next.pos, plant_next.rate, *(gains_next or ())):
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


def accumulate(
    sim, acc: Carry, t, dt, e, ec, u, pos_err, ang, saturated, plant_next, gains_next, runaway, yaw_d=None, accel=None
) -> Carry:
    """Add step ``t``'s sample (the true state at ``t``) and check the next state's health.
    ``yaw_d``: the desired yaw ψd [rad] (default 0); ``accel``: the angular-acceleration
    command a [rad/s²] (default 0).

    A diverged run stops accumulating (NaN never reaches the sums); its sample at ``t``
    is still counted (the state was healthy), later ones are dropped.
    """
    dtype = e.dtype
    w_in = (t >= sim.t0 - 0.25 * dt).astype(dtype)
    sat_run = (acc.sat_run + 1.0) * saturated
    code = _failure(sim, plant_next, gains_next, pos_err, sat_run, runaway, dt)
    healthy = code == 0
    already = acc.fail_time < jnp.inf
    yaw_d = jnp.zeros((), dtype) if yaw_d is None else yaw_d
    accel = jnp.zeros_like(u) if accel is None else accel
    bound = jnp.asarray(sim.success_bound, dtype)
    settle = jnp.asarray(sim.success_settle, dtype)
    yaw_err = wrap_angle(ang[2] - yaw_d)
    sample = Sample(t, dt, w_in, e, ec, u, pos_err, ang, saturated, accel, yaw_err, bound, settle)
    nxt = Carry(
        n=acc.n + w_in,
        fail_time=jnp.where(healthy | already, acc.fail_time, t + dt),
        sat_run=sat_run,
        reason=jnp.where(healthy | already, acc.reason, code),
        values=tuple(m.update(c, sample) for m, c in zip(acc.metrics, acc.values)),
        metrics=acc.metrics,
    )
    kept = acc.replace(fail_time=nxt.fail_time, reason=nxt.reason)
    return jax.tree_util.tree_map(lambda a, b: jnp.where(already, a, b), kept, nxt)


def _partial(acc: Carry) -> Indices:
    n = jnp.maximum(acc.n, 1.0)
    out: dict = {}
    for m, c in zip(acc.metrics, acc.values):
        vals = m.finalize(c, n)
        names = [f.name for f in m.fields]
        if set(vals) != set(names):
            raise ValueError(f"metric {m.name!r}: finalize returned {sorted(vals)}, its fields are {names}")
        out.update({k: vals[k] for k in names})
    return Indices(out)


def finalize(acc: Carry) -> Metrics:
    """One run's indices from its sums (``vmap`` it for a batch): ``+inf`` for a diverged
    run, whose values up to the failure are ``partial``."""
    part = _partial(acc)
    ok = ~(acc.fail_time < jnp.inf)
    fill = {f.name: f.diverged for f in index_fields(acc.metrics)}
    full = Indices({f: jnp.where(ok, v, fill[f]) for f, v in part.items()})
    return Metrics(full, ok, acc.fail_time, acc.reason, part, acc.metrics)


def metrics_matrix(m: Metrics) -> np.ndarray:
    """``(members, len(m.columns))`` float64, leading (vmap) axes flattened;
    ``fail_reason`` as its code."""
    cols = []
    for f in m.fields:
        v = np.asarray(m.indices[f.name], dtype=np.float64)
        cols.append(v.reshape(-1, len(f.axes)) if f.axes else v.reshape(-1, 1))
    for x in (m.fail_time, m.fail_reason):
        cols.append(np.asarray(x, dtype=np.float64).reshape(-1, 1))
    return np.concatenate(cols, axis=1)


def metrics_table(m: Metrics) -> dict:
    """The indices as a table: a flat dict of 1-D columns under the metrics' column names
    (``m.columns``), plus ``status`` (``"ok"``/``"diverged"``); ``fail_reason`` is the name
    (``FAIL_REASONS``).  One row per member (leading vmap axes flattened, C order; one row
    for a single run), so that ``pandas.DataFrame(metrics_table(m))`` is the table.

    A diverged member's indices are ``+inf`` (``Metrics``), so ``np.argmin`` of a column
    picks the best member that finished; the truncated values are in ``m.partial``.
    """
    return _columns(m)


def metrics_row(m: Metrics) -> dict:
    """One run's ``metrics_table`` as plain Python values (floats and strings)."""
    if np.size(m.fail_time) != 1:
        raise ValueError(
            f"metrics_row: one run's metrics expected, got a batch of {np.size(m.fail_time)}; "
            "use metrics_table for a batch"
        )
    return {k: (str(v[0]) if v.dtype.kind == "U" else float(v[0])) for k, v in _columns(m).items()}


def _columns(m: Metrics) -> dict:
    mat = metrics_matrix(m)
    names = m.columns
    codes = mat[:, names.index("fail_reason")].astype(np.int64)
    status = np.where(np.isposinf(mat[:, names.index("fail_time")]), "ok", "diverged")
    out = {c: mat[:, i] for i, c in enumerate(names)}
    out["fail_reason"] = np.asarray(FAIL_REASONS)[codes]
    out["status"] = status
    return out


for _cls in BUILTIN:
    register("metric", _cls)

#: The built-in metrics' columns (``metric_columns()`` is a config's or the registered set's).
METRIC_COLUMNS = metric_columns(tuple(cls() for cls in BUILTIN))
#: The built-in index fields that are ``+inf`` for a diverged run (all but ``success``, 0).
INDEX_FIELDS = tuple(f.name for f in index_fields(tuple(cls() for cls in BUILTIN)) if f.diverged == math.inf)

#: 0.2's name of the metrics' carry.
Accum = Carry
