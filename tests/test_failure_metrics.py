"""A diverged run has no indices: every index is +inf, the truncated values live in
``Metrics.partial`` (checked against an independent computation from the logged series),
so the README's vmap + argmin recipe picks the best run that finished."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

import quadjax as qj
from quadjax.core._metrics import INDEX_FIELDS, PartialIndices


@pytest.fixture(scope="module")
def gamma_scan():
    """The README recipe: vmap over γ, 15 values in logspace(3, 10), a 5 s run."""
    cfg = qj.paper("mit_hosm").set("sim.duration", 5.0)
    gammas = jnp.logspace(3, 10, 15)
    run = jax.jit(
        jax.vmap(lambda g: qj.simulate(cfg.set("adapt.gamma_p", g).set("adapt.gamma_d", g), log=False).metrics)
    )
    return gammas, run(gammas)


def test_readme_argmin_recipe_picks_the_best_healthy_member(gamma_scan):
    gammas, m = gamma_scan
    table = qj.metrics_table(m)
    ok = table["status"] == "ok"
    assert ok.any() and not ok.all()  # the scan has both kinds
    # the trap: some diverged member's truncated index is lower than every healthy one
    truncated = np.asarray(m.partial.l2_e[:, 1])
    assert truncated[~ok].min() < truncated[ok].min()
    best = int(np.argmin(table["l2_e_pitch"]))
    assert ok[best]
    assert best == int(np.flatnonzero(ok)[np.argmin(truncated[ok])])  # the healthy minimum, found independently


def test_every_index_of_a_diverged_member_is_inf_and_partial_is_finite(gamma_scan):
    _, m = gamma_scan
    ok = np.asarray(m.ok)
    for f in INDEX_FIELDS:
        full, part = np.asarray(getattr(m, f)), np.asarray(getattr(m.partial, f))
        assert np.all(np.isposinf(full[~ok])), f
        assert np.all(np.isfinite(part)), f
        np.testing.assert_array_equal(full[ok], part[ok], err_msg=f)  # healthy: the same bits
    assert np.all(np.isfinite(np.asarray(m.fail_time)[~ok])) and np.all(np.isposinf(np.asarray(m.fail_time)[ok]))


def _l2_deg(x, keep):
    return math.degrees(math.sqrt(float(np.mean(np.asarray(x)[keep] ** 2))))


def test_partial_indices_equal_an_independent_computation_from_the_log():
    """L2 over the samples before the failure, computed from a log of every step."""
    cfg = qj.paper("mit").set("sim.duration", 2.0).set("sim.log_every", 1)
    cfg = cfg.set("adapt.gamma_p", 3e7).set("adapt.gamma_d", 3e7)
    r = qj.simulate(cfg)
    assert not bool(r.metrics.ok)
    t = np.asarray(r.log.time)
    keep = t < float(r.metrics.fail_time) - 0.5 * cfg.sim.dt  # samples of healthy states
    e = np.asarray(r.log.angles_reference) - np.asarray(r.log.angles)
    for axis in range(3):
        np.testing.assert_allclose(float(r.metrics.partial.l2_e[axis]), _l2_deg(e[:, axis], keep), rtol=1e-9)
        assert math.isinf(float(r.metrics.l2_e[axis]))
    row = r.metrics.to_dict()
    assert row["status"] == "diverged" and math.isinf(row["l2_e_pitch"]) and row["fail_reason"] != "none"


def test_a_healthy_run_is_unchanged_and_its_partial_is_itself():
    m = qj.simulate(qj.paper().set("sim.duration", 0.5), log=False).metrics
    assert bool(m.ok) and isinstance(m.partial, PartialIndices)
    for f in INDEX_FIELDS:
        np.testing.assert_array_equal(np.asarray(getattr(m, f)), np.asarray(getattr(m.partial, f)))
        assert np.all(np.isfinite(np.asarray(getattr(m, f))))


def test_one_run_metrics_table_is_a_one_row_dataframe():
    m = qj.simulate(qj.paper().set("sim.duration", 0.3), log=False).metrics
    df = pd.DataFrame(qj.metrics_table(m))
    assert df.shape == (1, len(qj.studies.METRIC_COLUMNS) + 1)
    assert df.loc[0, "l2_e_pitch"] == m.to_dict()["l2_e_pitch"] == float(m.l2_e[1])


def test_tuning_cost_of_a_diverged_run_is_finite_with_a_finite_gradient():
    """The tuner's cost uses the partial indices plus its penalty, so a diverged start
    point still has a finite cost and a finite forward-mode derivative (not inf; the
    tuner's mode for few leaves)."""
    cfg = qj.paper("mit").set("sim.duration", 1.0)
    w = qj.studies.CostWeights()

    def cost(log_g):
        c = cfg.set("adapt.gamma_p", jnp.exp(log_g)).set("adapt.gamma_d", jnp.exp(log_g))
        return qj.studies.tuning_cost(qj.simulate(c, log=False).metrics, c, w)

    j, g = jax.jvp(cost, (jnp.log(3e7),), (1.0,))
    m = qj.simulate(cfg.set("adapt.gamma_p", 3e7).set("adapt.gamma_d", 3e7), log=False).metrics
    assert not bool(m.ok)
    assert np.isfinite(float(j)) and np.isfinite(float(g))
    assert float(j) >= w.diverged


def test_reverse_mode_through_a_diverged_run_is_finite_and_equals_forward_mode():
    """The state is frozen at its last healthy value once a run diverges, so reverse mode
    (0 times a finite Jacobian) agrees with forward mode instead of giving 0·NaN = NaN."""
    cfg = qj.paper("mit").set("sim.duration", 1.0)
    w = qj.studies.CostWeights()

    def cost(log_g):
        c = cfg.set("adapt.gamma_p", jnp.exp(log_g)).set("adapt.gamma_d", jnp.exp(log_g))
        return qj.studies.tuning_cost(qj.simulate(c, log=False).metrics, c, w)

    x = jnp.log(3e7)
    _, fwd = jax.jvp(cost, (x,), (1.0,))
    rev = jax.grad(cost)(x)
    assert np.isfinite(float(rev))
    np.testing.assert_allclose(float(rev), float(fwd), rtol=1e-8)


def test_a_diverged_run_is_frozen_at_its_last_healthy_state():
    cfg = qj.paper("mit").set("sim.duration", 2.0).set("sim.log_every", 1)
    r = qj.simulate(cfg.set("adapt.gamma_p", 3e7).set("adapt.gamma_d", 3e7))
    ang = np.asarray(r.log.angles)
    t = np.asarray(r.log.time)
    after = t >= float(r.metrics.fail_time)
    assert after.any() and np.all(np.isfinite(ang))
    np.testing.assert_array_equal(ang[after], np.broadcast_to(ang[after][0], ang[after].shape))
    assert np.all(np.isfinite(np.asarray(r.final.plant.pos)))
