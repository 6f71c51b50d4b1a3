"""Failure boundaries: the smallest value of one parameter at which a run stops succeeding,
found by bisection and confirmed by a dense batch around it (``docs/compare.md``, "Failure
boundaries").

``failure_boundary(cfg, key, low, high)`` needs the run to succeed at ``low`` and to fail at
``high``; it halves the bracket ``[last success, first failure]`` until it is narrower than
``tol`` and then runs ``confirm`` values spread over a window around it (one vmapped
program).  A parameter whose outcome is not monotone in the window is reported as such
(``consistent = False``, with the values that disagree): the bracket is then one boundary
among several, not *the* margin.  Success is, by default, "the run did not diverge"
(``Metrics.ok``: no tilt, rate, position-error, gain or saturation limit crossed; set
``sim.position_limit`` to make it "position error below a bound throughout").

``delay_margin(cfg, high)`` is the boundary in ``latency.delay`` from 0.

``level_crossing(cfg, key, metric, level, low, high)`` is the boundary of the success
criterion "``metric <= level``" when the metric is a smooth function of ``key``: a
safeguarded Newton iteration on ``metric(x) − level`` with the derivative from ``jax.grad``
through the whole run (a bisection step wherever Newton would leave the bracket), then the
same confirming batch.  Where it applies it needs fewer runs than the bisection.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from ..config import Config, num_steps, simulate
from ..core._errors import ConfigError
from ..core._latency import line_size

__all__ = ["Boundary", "Crossing", "failure_boundary", "delay_margin", "level_crossing"]


@dataclasses.dataclass(frozen=True)
class Boundary:
    """The result of ``failure_boundary``.

    Attributes:
      key: the parameter.
      value: the boundary estimate, the middle of ``bracket`` (``nan`` if not found).
      bracket: ``(last success, first failure)`` of the bisection.
      found: whether ``low`` succeeded and ``high`` failed (else there is no bracket).
      probes: every bisection probe, ``(value, success)``, in order.
      confirm_values, confirm_success: the dense batch around the bracket.
      consistent: every confirming value below the bracket succeeded and every one above it
        failed (the outcome is monotone there).
    """

    key: str
    value: float
    bracket: tuple[float, float]
    found: bool
    probes: tuple[tuple[float, bool], ...]
    confirm_values: np.ndarray
    confirm_success: np.ndarray
    consistent: bool

    def summary(self) -> str:
        if not self.found:
            return (
                f"{self.key}: no failure boundary in the range ("
                + ", ".join(f"{v:g}: {'success' if ok else 'failure'}" for v, ok in self.probes[:2])
                + ")"
            )
        lo, hi = self.bracket
        note = "" if self.consistent else " (not monotone around it: see confirm_values/confirm_success)"
        return f"{self.key}: succeeds up to {lo:.6g}, fails from {hi:.6g} (boundary ≈ {self.value:.6g}){note}"


def check_search(low, high, tol, confirm, prefix: str = "failure_boundary") -> tuple[float, float, float]:
    """``(low, high, tol)`` of a bisection as floats (``tol`` default ``(high − low) / 1000``),
    or one ``ConfigError`` naming ``prefix``'s field: finite ``low < high``, ``tol > 0``,
    ``confirm`` an integer ``>= 3``."""
    name = (lambda f: f"{prefix}.{f}") if prefix else (lambda f: f)
    lo, hi = float(low), float(high)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ConfigError(prefix or "low, high", [low, high], "needs finite low < high")
    tol = (hi - lo) / 1000.0 if tol is None else float(tol)
    if not tol > 0:
        raise ConfigError(name("tol"), tol, "must be > 0")
    if not (isinstance(confirm, int) and not isinstance(confirm, bool) and confirm >= 3):
        raise ConfigError(name("confirm"), confirm, "must be an integer >= 3")
    return lo, hi, tol


def _default_success(m) -> jax.Array:
    return m.ok


def failure_boundary(
    cfg: Config,
    key: str,
    low: float,
    high: float,
    *,
    tol: float | None = None,
    confirm: int = 17,
    success: Callable | None = None,
    dtype=None,
) -> Boundary:
    """The smallest ``key`` in ``[low, high]`` at which the run stops succeeding.

    Args:
      cfg: the base configuration.
      key: a numeric key (``latency.delay``, ``plant.mass``, ``adapt.gamma_p``…) set to one
        number per probe (a per-axis key gets it on every axis; ``key[i]`` for one axis).
      low, high: the search range; the run must succeed at ``low`` and fail at ``high``.
      tol: the bracket width to stop at (default ``(high − low) / 1000``).
      confirm: values in the confirming batch (≥ 3), spread over the bracket widened to
        four times its width on each side.
      success: ``Metrics -> bool`` (traceable); default ``Metrics.ok``.
    """
    lo, hi, tol = check_search(low, high, tol, confirm)
    cfg.set(key, lo), cfg.set(key, hi)  # both ends checked like the CLI (key, range) before compiling
    if key == "latency.delay" and not cfg.latency.buffer:  # one delay line for every probe (one program)
        cfg = cfg.set("latency.buffer", line_size(hi, cfg.sim.dt, num_steps(cfg.sim)))
    ok_of = _default_success if success is None else success

    def one(v):
        return ok_of(simulate(cfg.set(key, v), log=False, dtype=dtype).metrics)

    run = jax.jit(one)
    probes: list[tuple[float, bool]] = []

    def probe(v: float) -> bool:
        r = bool(np.asarray(run(jnp.asarray(v))))
        probes.append((v, r))
        return r

    ok_lo, ok_hi = probe(lo), probe(hi)
    if not ok_lo or ok_hi:
        empty = np.zeros(0)
        return Boundary(key, math.nan, (lo, hi), False, tuple(probes), empty, empty.astype(bool), False)
    a, b = lo, hi
    while b - a > tol:
        mid = 0.5 * (a + b)
        if probe(mid):
            a = mid
        else:
            b = mid
    width = b - a
    values = np.linspace(max(lo, a - 4 * width), min(hi, b + 4 * width), confirm)
    batch = np.asarray(jax.jit(jax.vmap(one))(jnp.asarray(values)), dtype=bool)
    consistent = bool(np.all(batch[values <= a]) and not np.any(batch[values >= b]))
    return Boundary(key, 0.5 * (a + b), (a, b), True, tuple(probes), values, batch, consistent)


def delay_margin(cfg: Config, high: float, *, tol: float | None = None, **kw) -> Boundary:
    """The smallest control delay (``latency.delay``, s) in ``[0, high]`` at which the run
    stops succeeding: ``failure_boundary(cfg, "latency.delay", 0, high)``."""
    return failure_boundary(cfg, "latency.delay", 0.0, high, tol=tol, **kw)


@dataclasses.dataclass(frozen=True)
class Crossing:
    """The result of ``level_crossing``.

    Attributes:
      key, metric, level: the parameter, the metric and the level it crosses.
      value: the crossing estimate (``nan`` if not found).
      bracket: ``(a, b)`` around it with ``metric <= level`` at ``a`` and ``> level`` at
        ``b`` (either may be the larger), narrower than ``tol``.
      found: whether the metric was on either side of ``level`` at ``low`` and ``high``.
      iterations: every run, ``(x, metric(x), d metric / dx)``, in order.
      confirm_values, confirm_metric: a dense batch around the crossing (one vmapped run).
      consistent: every confirming value on ``a``'s side has ``metric <= level`` and every
        one on ``b``'s side ``> level``.
    """

    key: str
    metric: str
    level: float
    value: float
    bracket: tuple[float, float]
    found: bool
    iterations: tuple[tuple[float, float, float], ...]
    confirm_values: np.ndarray
    confirm_metric: np.ndarray
    consistent: bool

    def summary(self) -> str:
        if not self.found:
            return f"{self.key}: {self.metric} does not cross {self.level:g} in the range"
        note = "" if self.consistent else " (not monotone around it: see confirm_values/confirm_metric)"
        return (
            f"{self.key}: {self.metric} crosses {self.level:g} at {self.value:.6g} "
            f"(bracket {self.bracket[0]:.6g}, {self.bracket[1]:.6g}; {len(self.iterations)} runs){note}"
        )


def _metric_fn(metric: str | Callable) -> tuple[str, Callable]:
    if callable(metric):
        return getattr(metric, "__name__", "metric"), metric
    name, _, index = str(metric).partition("[")
    i = int(index.rstrip("]")) if index else None

    def read(m):
        v = getattr(m, name)
        return v[i] if i is not None else v

    return str(metric), read


def level_crossing(
    cfg: Config,
    key: str,
    metric: str | Callable,
    level: float,
    low: float,
    high: float,
    *,
    tol: float | None = None,
    max_runs: int = 40,
    confirm: int = 17,
    dtype=None,
) -> Crossing:
    """The value of ``key`` in ``[low, high]`` at which ``metric`` crosses ``level``.

    Args:
      cfg: the base configuration (use ``smoothing = "smooth"`` for a switching law: the
        exact one has no useful derivative).
      key: a numeric key, as ``failure_boundary``'s.
      metric: a ``Metrics`` field name (``"pos_rms_total"``; ``"l2_e[1]"`` for one axis) or
        a traceable ``Metrics -> scalar``.
      level: the level; ``metric(low)`` and ``metric(high)`` must be on either side of it.
      tol: the bracket width to stop at (default ``(high − low) / 1000``).
      max_runs: the most gradient runs (each a forward and a backward pass).
      confirm: values in the confirming batch (≥ 3), over the bracket widened fourfold.
    """
    lo, hi, tol = check_search(low, high, tol, confirm, prefix="level_crossing")
    if not math.isfinite(float(level)):
        raise ConfigError("level_crossing.level", level, "must be a finite number")
    if not (isinstance(max_runs, int) and max_runs >= 2):
        raise ConfigError("level_crossing.max_runs", max_runs, "must be an integer >= 2")
    cfg.set(key, lo), cfg.set(key, hi)
    if key == "latency.delay" and not cfg.latency.buffer:
        cfg = cfg.set("latency.buffer", line_size(hi, cfg.sim.dt, num_steps(cfg.sim)))
    name, read = _metric_fn(metric)
    lvl = float(level)

    def value(v):
        return read(simulate(cfg.set(key, v), log=False, dtype=dtype).metrics)

    grad_run = jax.jit(jax.value_and_grad(value))
    its: list[tuple[float, float, float]] = []

    def run(v: float) -> tuple[float, float]:
        f, d = grad_run(jnp.asarray(v, dtype=jnp.result_type(float)))
        its.append((v, float(f), float(d)))
        return float(f) - lvl, float(d)

    f_lo, d_lo = run(lo)
    f_hi, d_hi = run(hi)
    empty = np.zeros(0)
    if not (math.isfinite(f_lo) and math.isfinite(f_hi)) or (f_lo <= 0) == (f_hi <= 0):
        return Crossing(key, name, lvl, math.nan, (lo, hi), False, tuple(its), empty, empty, False)
    # a: the side with metric <= level, b: the side above it
    (a, fa, da), (b, fb, db) = (
        ((lo, f_lo, d_lo), (hi, f_hi, d_hi)) if f_lo <= 0 else ((hi, f_hi, d_hi), (lo, f_lo, d_lo))
    )
    x, fx, dx = (a, fa, da) if abs(fa) < abs(fb) else (b, fb, db)
    while abs(b - a) > tol and len(its) < max_runs:
        left, right = min(a, b), max(a, b)
        step = -fx / dx if dx != 0 and math.isfinite(dx) else math.nan
        nxt = x + step
        if not (math.isfinite(nxt) and left < nxt < right) or abs(step) < 0.25 * tol:
            # Newton leaves the bracket (or stalls): bisect, or nudge across the root by tol/2
            nxt = (
                0.5 * (a + b)
                if not (math.isfinite(nxt) and left < nxt < right)
                else nxt + math.copysign(0.5 * tol, step)
            )
            nxt = min(max(nxt, left + 1e-15 * (right - left)), right - 1e-15 * (right - left))
        fx, dx = run(nxt)
        x = nxt
        if not math.isfinite(fx):
            fx, dx = 1.0, math.nan  # a diverged run reads above the level
        if fx <= 0:
            a = nxt
        else:
            b = nxt
    width = abs(b - a)
    lo_c, hi_c = max(lo, min(a, b) - 4 * width), min(hi, max(a, b) + 4 * width)
    values = np.linspace(lo_c, hi_c, confirm)
    batch = np.asarray(jax.jit(jax.vmap(value))(jnp.asarray(values)), dtype=np.float64)
    below = batch <= lvl
    side_a = values <= min(a, b) if a < b else values >= max(a, b)
    side_b = values >= max(a, b) if a < b else values <= min(a, b)
    consistent = bool(np.all(below[side_a]) and not np.any(below[side_b]))
    return Crossing(key, name, lvl, 0.5 * (a + b), (a, b), True, tuple(its), values, batch, consistent)
