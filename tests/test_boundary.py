"""Failure boundaries (``quadjax.studies.failure_boundary``) against a dense sweep run by
the sweep machinery (``quadjax.sweep``: another code path, one vmapped program per grid)."""

import numpy as np
import pytest

import quadjax as qj
from quadjax.studies import delay_margin, failure_boundary, level_crossing


def _base():
    return qj.set_many(qj.paper(), {"sim.duration": 2.0})


def _dense(cfg, key, values):
    spec = qj.SweepSpec(params=(qj.SweepParam(key, values=tuple(float(v) for v in values)),), mechanisms=("mit_hosm",))
    res = qj.sweep(cfg, spec, progress=False)
    return np.asarray(res.column(key), float), np.asarray(res.column("status")) == "ok"


def test_delay_margin_agrees_with_a_dense_sweep():
    """The paper preset's delay margin over 2 s: the bisection's bracket lies between the
    dense grid's last healthy delay and its first diverged one (the outcome is monotone)."""
    cfg = _base()
    b = delay_margin(cfg, 0.4, tol=1e-3)
    assert b.found and b.consistent, b.summary()
    lo, hi = b.bracket
    assert hi - lo <= 1e-3 and 0 < lo < hi < 0.4
    grid = np.linspace(0.0, 0.4, 41)
    values, ok = _dense(cfg.set("latency.buffer", 420), "latency.delay", grid)
    assert ok[0] and not ok[-1]
    assert np.all(ok[values <= lo]) and not np.any(ok[values >= hi])  # the grid agrees on both sides
    last_ok, first_bad = values[ok].max(), values[~ok].min()
    assert last_ok <= b.value + 1e-3 and first_bad >= b.value - 1e-3
    assert first_bad - last_ok <= 0.01 + 1e-12  # and brackets it at its own spacing


def test_adaptation_rate_boundary_agrees_with_a_dense_sweep():
    """A second kind of parameter: the adaptation rate at which the gains run away."""
    cfg = _base()
    b = failure_boundary(cfg, "adapt.gamma_p", 5e4, 5e9, tol=5e6, confirm=9)
    assert b.found, b.summary()
    grid = np.linspace(5e4, 5e9, 26)
    values, ok = _dense(cfg, "adapt.gamma_p", grid)
    lo, hi = b.bracket
    assert np.all(ok[values <= lo]) and not np.any(ok[values >= hi])


def test_rotor_loss_boundary_agrees_with_a_dense_sweep():
    """A fault (docs/model.md, "Wind and faults"): the lost fraction of rotor 1's thrust at
    which the paper's controller on the Crazyflie (full model) diverges after the fault."""
    cfg = qj.set_many(
        qj.paper().with_vehicle("crazyflie2"),
        {"model": "full", "sim.duration": 2.5, "fault": "step", "fault.time": 1.0},
    )
    b = failure_boundary(cfg, "fault.rotor_loss[0]", 0.0, 1.0, tol=5e-3, confirm=9)
    assert b.found and b.consistent, b.summary()
    lo, hi = b.bracket
    assert 0 < lo < hi < 1
    values, ok = _dense(cfg, "fault.rotor_loss[0]", np.linspace(0.0, 1.0, 41))
    assert ok[0] and not ok[-1]
    assert np.all(ok[values <= lo]) and not np.any(ok[values >= hi])


def test_a_level_crossing_by_gradients_agrees_with_the_bisection_in_fewer_runs():
    """Where the metric is smooth (MIT, no switching law): the delay at which roll L2[e]
    over [0, 2] s reaches 2 deg, by safeguarded Newton with ``jax.grad`` through the run,
    lies where the bisection of "L2[e] <= 2" (no gradients) puts it, in fewer runs."""
    cfg = qj.set_many(qj.paper("mit"), {"sim.duration": 2.0, "sim.t0": 0.0})
    c = level_crossing(cfg, "latency.delay", "l2_e[0]", 2.0, 0.0, 0.14, tol=1e-4)
    assert c.found and c.consistent, c.summary()
    b = failure_boundary(cfg, "latency.delay", 0.0, 0.14, tol=1e-4, success=lambda m: m.l2_e[0] <= 2.0)
    assert b.found and b.consistent, b.summary()
    (ca, cb), (ba, bb) = sorted(c.bracket), b.bracket
    assert max(ca, ba) < min(cb, bb), (c.bracket, b.bracket)  # the brackets overlap
    assert abs(cb - ca) <= 1e-4
    assert len(c.iterations) < len(b.probes), (len(c.iterations), len(b.probes))
    # each run's derivative is the run's own: a central difference at the last iterate
    x, _, d = c.iterations[-1]
    h = 1e-3

    def f(v):
        return float(qj.simulate(cfg.set("latency.buffer", 200).set("latency.delay", v), log=False).metrics.l2_e[0])

    np.testing.assert_allclose(d, (f(x + h) - f(x - h)) / (2 * h), rtol=0.05)


def test_no_bracket_and_bad_ranges():
    cfg = _base()
    b = delay_margin(cfg, 0.01)  # healthy at both ends: no boundary in the range
    assert not b.found and "no failure boundary" in b.summary()
    with pytest.raises(qj.ConfigError, match="low < high"):
        failure_boundary(cfg, "latency.delay", 0.1, 0.1)
    with pytest.raises(qj.ConfigError, match="latency.delay"):
        failure_boundary(cfg, "latency.delay", -1.0, 0.1)
