"""The comparison metrics (max and mean position error, success, heading error, control
effort) against independent NumPy computations from a recorded trajectory (every step
logged), the success bound on both sides of a recorded error, the heading error across
the ±π seam, and a diverged run (no success, no indices)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import quadjax as qj
from quadjax.core._metrics import wrap_angle

#: every step logged: the trace is exactly what the metrics saw (the true state at t_k)
BASE = qj.Config().set("sim.duration", 0.6).set("sim.log_every", 1).set("sim.t0", 0.2)


def _trace(r):
    log = r.log
    t = np.asarray(log.time, np.float64)
    err = np.asarray(log.position_desired, np.float64) - np.asarray(log.position, np.float64)
    return t, np.linalg.norm(err, axis=1), np.asarray(log.angles, np.float64), np.asarray(log.u, np.float64)


def _desired_yaw(cfg, t):
    # every built-in trajectory but Custom has a constant desired yaw, the ``yaw`` leaf
    return np.full_like(t, float(cfg.trajectory.yaw))


def _c2_plus(q) -> np.ndarray:
    """Control effectiveness of a '+' vehicle: l b / Ix, l b / Iy, d / Iz."""
    assert q.frame == "plus"
    lb = float(q.arm) * float(q.b)
    return np.array([lb / float(q.ix), lb / float(q.iy), float(q.d) / float(q.iz)])


def _np_wrap(x):
    """(−π, π] by complex phase (another method than ``wrap_angle``'s ceil), ``−π`` -> ``π``."""
    w = np.angle(np.exp(1j * np.asarray(x)))
    return np.where(w <= -np.pi + 1e-12, np.pi, w)


@pytest.fixture(scope="module")
def circle():
    r = qj.simulate(BASE)
    assert bool(r.metrics.ok)
    return r


def test_position_heading_and_effort_match_numpy_on_the_trace(circle):
    m = circle.metrics.to_dict()
    t, err, ang, u = _trace(circle)
    assert t.size == round(BASE.sim.duration / BASE.sim.dt)
    win = t >= BASE.sim.t0 - 0.25 * BASE.sim.dt
    assert 0 < win.sum() < t.size  # the window excludes the first samples
    assert m["pos_err_max"] == pytest.approx(err[win].max(), rel=1e-5)
    assert m["pos_err_mean"] == pytest.approx(err[win].mean(), rel=1e-5)
    assert m["pos_err_mean"] < m["pos_err_max"]
    # the RMS (existing index) and the mean differ, and the RMS is the larger
    assert m["pos_rms_total"] == pytest.approx(np.sqrt(np.mean(err[win] ** 2)), rel=1e-5)
    assert m["pos_rms_total"] >= m["pos_err_mean"]
    psi_err = _np_wrap(ang[:, 2] - _desired_yaw(BASE, t))
    assert m["heading_rms"] == pytest.approx(np.sqrt(np.mean(psi_err[win] ** 2)), rel=1e-4)
    a = u * _c2_plus(BASE.quad)  # the angular-acceleration command a = C2 u [rad/s²]
    assert m["effort"] == pytest.approx(np.sqrt(np.mean(np.sum(a[win] ** 2, axis=1))), rel=1e-4)
    assert m["effort"] > 0


def test_success_flips_at_the_recorded_error(circle):
    t, err, _, _ = _trace(circle)
    settle = 0.3
    after = t >= settle - 0.25 * BASE.sim.dt
    worst = err[after].max()  # the largest error after the settling time, from the trace
    assert err[~after].max() > worst  # the settling time matters: earlier errors were larger
    cfg = BASE.set("sim.success_settle", settle)
    above = qj.simulate(cfg.set("sim.success_bound", worst * 1.001), log=False).metrics.to_dict()
    below = qj.simulate(cfg.set("sim.success_bound", worst * 0.999), log=False).metrics.to_dict()
    assert above["success"] == 1.0 and above["status"] == "ok"
    assert below["success"] == 0.0 and below["status"] == "ok"
    # without the settling time the early error counts
    early = qj.simulate(BASE.set("sim.success_bound", worst * 1.001), log=False).metrics.to_dict()
    assert early["success"] == 0.0


def test_a_run_on_its_target_succeeds_and_one_off_it_fails(circle):
    hover = BASE.set("trajectory", "hover")
    r = qj.simulate(hover)
    _, err, _, _ = _trace(r)
    assert err.max() <= hover.sim.success_bound
    assert r.metrics.to_dict()["success"] == 1.0
    # the paper's circle starts 2 m from the vehicle: beyond the default 0.5 m bound
    _, err0, _, _ = _trace(circle)
    assert err0[0] > BASE.sim.success_bound
    r0 = circle.metrics.to_dict()
    assert r0["success"] == 0.0 and r0["status"] == "ok"


def test_wrap_angle_matches_the_complex_phase():
    x = np.concatenate([np.linspace(-10, 10, 401), [np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 0.0]])
    np.testing.assert_allclose(np.asarray(wrap_angle(x)), _np_wrap(x), atol=1e-9)
    assert float(wrap_angle(np.pi)) == pytest.approx(np.pi) and float(wrap_angle(-np.pi)) == pytest.approx(np.pi)


def test_heading_error_is_wrapped_across_the_seam():
    # desired yaw just below +π, the vehicle's yaw just above −π: 0.1 rad apart, not 2π − 0.1
    psi_d = math.pi - 0.05
    cfg = BASE.set("trajectory.yaw", psi_d).set("init.angles", [0.0, 0.0, -math.pi + 0.05]).set("sim.t0", 0.0)
    cfg = cfg.set("sim.duration", 0.05)
    r = qj.simulate(cfg)
    t, _, ang, _ = _trace(r)
    raw = ang[:, 2] - psi_d
    assert np.all(np.abs(raw) > 5.0)  # unwrapped, the error is near −2π throughout
    ref = np.sqrt(np.mean(_np_wrap(raw) ** 2))
    m = r.metrics.to_dict()
    assert m["status"] == "ok"
    assert m["heading_rms"] == pytest.approx(ref, rel=1e-4)
    assert m["heading_rms"] < 1.0


def test_a_diverged_run_is_no_success_and_has_no_indices():
    cfg = BASE.set("sim.position_limit", 0.1)  # the circle starts 2 m off: diverged at once
    m = qj.simulate(cfg, log=False).metrics
    row = m.to_dict()
    assert row["status"] == "diverged" and row["fail_reason"] == "position"
    assert row["success"] == 0.0
    for c in ("pos_err_max", "pos_err_mean", "heading_rms", "effort", "pos_rms_total"):
        assert not np.isfinite(row[c]), c
    # the values up to the failure are kept as partial, labelled so
    assert np.isfinite(float(m.partial.pos_err_max))


def test_the_new_columns_are_in_the_default_table_with_their_directions():
    from quadjax.studies._table import index_directions

    cols = qj.studies.METRIC_COLUMNS
    for c in ("pos_err_max", "pos_err_mean", "success", "heading_rms", "effort"):
        assert c in cols
    d = index_directions()
    assert d["success"] == "max"
    assert all(d[c] == "min" for c in ("pos_err_max", "pos_err_mean", "heading_rms", "effort"))
