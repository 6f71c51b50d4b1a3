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

__all__ = ["Boundary", "failure_boundary", "delay_margin"]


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
    lo, hi = float(low), float(high)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ConfigError("failure_boundary", [low, high], "needs finite low < high")
    tol = (hi - lo) / 1000.0 if tol is None else float(tol)
    if not tol > 0:
        raise ConfigError("failure_boundary.tol", tol, "must be > 0")
    if not (isinstance(confirm, int) and confirm >= 3):
        raise ConfigError("failure_boundary.confirm", confirm, "must be an integer >= 3")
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
