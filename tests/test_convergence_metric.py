"""The convergence time (``core._metrics.ConvergenceTime``, the paper's "converges
fastest", Tables 2–3) against ``studies.convergence_time``, a NumPy reading of a recorded
error series: on synthetic sequences (none outside the tolerance, outside at the last
sample, NaN), on a run with every step logged that converges and one that does not within
its horizon, and a diverged run (no time, not converged)."""

from __future__ import annotations

import numpy as np
import pytest

import quadjax as qj
from quadjax.core._metrics import CONVERGENCE_TOL, ConvergenceTime, Sample
from quadjax.studies import convergence_time

DT = 0.01


def _accumulate(err_xy: np.ndarray) -> dict:
    """The metric's update over ``err_xy`` (k, 2) sampled at t = 0, DT, 2 DT, ..."""
    m = ConvergenceTime()
    z = np.zeros(3, np.float64)
    c = m.init(np.zeros((), np.float64))
    for k, e in enumerate(err_xy):
        pos_err = np.array([e[0], e[1], 0.0])
        c = m.update(c, Sample(k * DT, DT, 1.0, z, z, z, pos_err, z, 0.0))
    return {k: np.asarray(v) for k, v in m.finalize(c, len(err_xy)).items()}


@pytest.mark.parametrize("case", ["random", "inside", "last_outside", "nan"])
def test_the_metric_reads_what_numpy_reads_from_the_series(case):
    rng = np.random.default_rng(3)
    err = rng.normal(0.0, 0.04, size=(200, 2)) * np.linspace(3.0, 0.2, 200)[:, None]
    if case == "inside":
        err = np.clip(err, -0.5 * CONVERGENCE_TOL, 0.5 * CONVERGENCE_TOL)
    elif case == "last_outside":
        err[-1, 1] = 2 * CONVERGENCE_TOL
    elif case == "nan":
        err[120, 0] = np.nan
    t = DT * np.arange(len(err))
    got = _accumulate(err)
    for i in range(2):
        want = convergence_time(t, err[:, i])
        if want is None:  # not converged: the metric reads the horizon and says so
            assert got["converged"][i] == 0.0
            assert got["t_conv"][i] == pytest.approx(len(err) * DT)
        else:
            assert got["converged"][i] == 1.0
            assert got["t_conv"][i] == pytest.approx(want, abs=1e-12)
    if case == "inside":
        assert np.all(got["t_conv"] == 0.0)
    if case == "nan":
        assert got["t_conv"][0] >= 121 * DT - 1e-12


@pytest.mark.parametrize("duration", [4.5, 1.0])
def test_a_run_logged_every_step_agrees(duration):
    cfg = qj.paper().set("sim.duration", duration).set("sim.log_every", 1)
    r = qj.simulate(cfg)
    assert bool(r.metrics.ok)
    t = np.asarray(r.log.time, np.float64)
    err = np.asarray(r.log.position_desired, np.float64) - np.asarray(r.log.position, np.float64)
    row = r.metrics.to_dict()
    for i, axis in enumerate("xy"):
        want = convergence_time(t, err[:, i])
        if want is None:
            assert row[f"converged_{axis}"] == 0.0
            assert row[f"t_conv_{axis}"] == pytest.approx(duration, abs=1e-4)
        else:
            assert 0.5 < want < duration  # the paper's circle starts 2 m away: a real convergence
            assert row[f"converged_{axis}"] == 1.0
            assert row[f"t_conv_{axis}"] == pytest.approx(want, abs=1e-4)  # float32 time
    assert (duration > 4.0) == (row["converged_x"] == 1.0)


def test_a_diverged_run_has_no_convergence_time():
    row = qj.simulate(qj.paper().set("sim.duration", 0.3).set("sim.position_limit", 0.1), log=False).metrics.to_dict()
    assert row["status"] == "diverged"
    assert row["t_conv_x"] == np.inf and row["converged_x"] == 0.0
