"""Divergence with a reason: each criterion of ``quadjax.core._metrics`` trips on a case built
to trip it, and names itself in ``fail_reason``; healthy runs trip none."""

import numpy as np
import pytest

import quadjax as qj


def _reason(cfg):
    m = qj.simulate(cfg, log=False).metrics
    return bool(m.ok), float(m.fail_time), qj.core.FAIL_REASONS[int(m.fail_reason)]


def test_saturating_mit_yaw_step_is_gain_runaway():
    """Full model, MIT, a 2-rad yaw step with saturating rotors: k̂d winds up until the
    Euler-discretised loop is past its stability bound (0.1.0 reported this run as ok)."""
    cfg = (
        qj.paper("mit")
        .set("model", "full")
        .set("trajectory", "hover")
        .set("trajectory.yaw", 2.0)
        .set("sim.duration", 3.0)
    )
    ok, t, why = _reason(cfg)
    assert not ok and why == "gain" and 0.0 < t < 3.0
    # the bound itself: 4 − 2 dt (C1 + κd) + dt² κp ≤ 0 is where the sampled loop's
    # eigenvalue reaches −1 (checked against numpy's eigenvalues of the Euler map)
    dt, c1, kp = 1e-3, 0.5, 25.0
    for kd in (1000.0, 1990.0, 2010.0, 3000.0):
        A = np.array([[1.0, dt], [-dt * kp, 1.0 - dt * (c1 + kd)]])
        unstable = np.max(np.abs(np.linalg.eigvals(A))) >= 1.0
        assert bool(qj.core._metrics.gain_runaway(kp, kd, c1, dt)) == unstable


@pytest.mark.parametrize(
    "key,value,reason",
    [
        ("sim.tilt_limit", np.radians(1.0), "angle"),  # the circle's start-up tilts beyond 1 degree
        ("sim.position_limit", 0.5, "position"),  # the run starts 2 m off the circle
        ("sim.rate_limit", 0.05, "rate"),  # start-up rates exceed 0.05 rad/s
    ],
)
def test_each_limit_names_itself(key, value, reason):
    ok, t, why = _reason(qj.paper("mit_hosm").set("sim.duration", 2.0).set(key, value))
    assert not ok and why == reason


def test_sustained_saturation_names_itself():
    cfg = qj.paper("mit_sm").set("model", "full").set("plant.thrust_to_weight", 1.05).set("sim.duration", 2.0)
    cfg = cfg.set("sim.saturation_limit", 0.05)
    ok, t, why = _reason(cfg)
    assert not ok and why == "saturation"


def test_healthy_paper_runs_trip_nothing():
    for m in ("mit", "mit_sm", "mit_twisting", "mit_hosm"):
        ok, t, why = _reason(qj.paper(m).set("sim.duration", 4.0))
        assert ok and why == "none" and t == float("inf")
