"""A new mechanism is one class and one ``register`` call: a dead-zone MIT rule defined in
this file only runs through the whole library (names, key paths, validation, simulate,
config files, sweeps, tuning, the paper's tables) without touching a library file.

The dead zone stops adaptation while the model-following error is small::

    s_p = s_d = e  where |e| > width,  0 elsewhere.

Two limits are exactly known: a width below every non-zero |e| of the run is the MIT rule
(at the exact zeros, e = 0 at t = 0, s = 0 = e), and a width above every |e| freezes the
gains, i.e. the MIT rule with adaptation rates 0.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj

DURATION = 0.6


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class DeadZoneMIT:
    """MIT rule with a dead zone on the model-following error."""

    name = "mit_deadzone"
    label = "MIT dead-zone"
    color = "tab:purple"
    width: Any = dataclasses.field(
        default_factory=lambda: np.full(3, 1e-3),
        metadata=dict(kind="leaf", doc="dead-zone half-width", unit="rad", shape=(3,), check="positive"),
    )

    def init(self, zeros):
        return ()

    def update(self, state, sigma, e, dt, smoothing):
        s = jnp.where(jnp.abs(e) > self.width, e, 0.0)
        return (s, s), state


@pytest.fixture
def deadzone():
    assert "mit_deadzone" not in qj.FAMILIES["mechanism"]
    qj.register("mechanism", DeadZoneMIT)
    try:
        yield DeadZoneMIT
    finally:
        qj.unregister("mechanism", "mit_deadzone")
    assert "mit_deadzone" not in qj.FAMILIES["mechanism"]


def _base():
    return qj.set_many(qj.paper(), {"sim.duration": DURATION, "sim.log_every": 10})


def _assert_runs_equal(a, b):
    for (path, x), (_, y) in zip(*(jax.tree_util.tree_leaves_with_path(r.metrics) for r in (a, b))):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=jax.tree_util.keystr(path))
    for name, x, y in zip(a.log._fields, a.log, b.log):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=name)


# ------------------------------------------------------------------ the class alone


def test_update_is_the_dead_zone_rule():
    """Direct: on both sides of the width, per axis."""
    mech = DeadZoneMIT(width=np.array([0.01, 0.02, 0.03]))
    e = jnp.array([0.011, -0.019, 0.0])
    (sp, sd), st = mech.update(mech.init(jnp.zeros(3)), jnp.zeros(3), e, 1e-3, qj.Exact())
    np.testing.assert_array_equal(np.asarray(sp), [0.011, 0.0, 0.0])
    np.testing.assert_array_equal(np.asarray(sd), np.asarray(sp))
    assert st == ()


# --------------------------------------------------------- names, keys, validation


def test_names_keys_and_validation(deadzone):
    cfg = _base().with_mechanism("mit_deadzone")
    assert type(cfg.mechanism) is DeadZoneMIT and cfg.get("mechanism.kind") == "mit_deadzone"
    np.testing.assert_array_equal(cfg.get("mechanism.width"), np.full(3, 1e-3))
    assert "mechanism.width" in qj.config.leaf_keys(cfg)
    assert qj.config.field_meta(cfg, "mechanism.width")["unit"] == "rad"
    cfg2 = _base().set("mechanism", "mit_deadzone").set("mechanism.width", 0.002)
    np.testing.assert_array_equal(cfg2.get("mechanism.width"), np.full(3, 0.002))
    np.testing.assert_array_equal(cfg2.set("mechanism.width[1]", 0.005).get("mechanism.width"), [0.002, 0.005, 0.002])
    # the field's metadata drives the checks
    for bad in (0.0, -1e-3, float("nan"), float("inf"), [1e-3, 2e-3], "wide"):
        with pytest.raises(qj.ConfigError, match="mechanism.width"):
            cfg2.set("mechanism.width", bad)
    with pytest.raises(qj.ConfigError, match="mechanism.width"):
        cfg2.set("mechanism.widht", 1e-3)  # a typo lists the valid keys
    with pytest.raises(qj.ConfigError, match="mit_deadzone"):
        cfg2.with_mechanism("deadzone")  # the unknown name lists the registered ones
    with pytest.raises(qj.ConfigError, match="mechanism.width"):
        qj.simulate(cfg2.replace(mechanism=DeadZoneMIT(width=np.zeros(3))))  # validate() too


def test_unregistered_name_is_refused():
    with pytest.raises(qj.ConfigError, match="mit_hosm"):
        qj.paper().with_mechanism("mit_deadzone")


# --------------------------------------------------------------------- simulate


def test_simulate_and_exact_limits(deadzone):
    base = _base()
    mit = qj.simulate(base.with_mechanism("mit"), log=True)
    dz = qj.simulate(base.with_mechanism("mit_deadzone"), log=True)
    dz2 = qj.simulate(base.set("mechanism", "mit_deadzone").set("mechanism.width", 0.002), log=True)
    assert bool(dz.metrics.ok) and bool(dz2.metrics.ok)
    # the dead zone acts: the runs differ, and a wider zone moves the gains less
    assert np.any(np.asarray(dz.metrics.l2_e) != np.asarray(mit.metrics.l2_e))
    moved = lambda r: np.abs(np.asarray(r.log.kp[-1] - r.log.kp[0])).sum()  # noqa: E731
    assert moved(dz2) < moved(dz) < moved(mit)

    # width below every non-zero |e| of the run: exactly the MIT rule
    nonzero = np.abs(np.asarray(mit.log.angles_reference - mit.log.angles))
    assert nonzero[nonzero > 0].min() > 1e-30
    tiny = qj.simulate(base.with_mechanism(DeadZoneMIT(width=np.full(3, 1e-300))), log=True)
    _assert_runs_equal(tiny, mit)

    # width above every |e|: the gains never move, exactly MIT with adaptation rates 0
    frozen = qj.simulate(base.with_mechanism("mit_deadzone").set("mechanism.width", 1e6), log=True)
    still = qj.simulate(qj.set_many(base.with_mechanism("mit"), {"adapt.gamma_p": 0.0, "adapt.gamma_d": 0.0}), log=True)
    _assert_runs_equal(frozen, still)
    np.testing.assert_array_equal(
        np.asarray(frozen.log.kp), np.broadcast_to(np.asarray(frozen.log.kp[0]), frozen.log.kp.shape)
    )


def test_toml_round_trip(deadzone, tmp_path):
    cfg = _base().set("mechanism", "mit_deadzone").set("mechanism.width", 0.002)
    path = tmp_path / "deadzone.toml"
    path.write_text(qj.config_to_toml(cfg))
    back = qj.load_config(path)
    assert type(back.mechanism) is DeadZoneMIT
    np.testing.assert_array_equal(back.get("mechanism.width"), cfg.get("mechanism.width"))
    _assert_runs_equal(qj.simulate(back, log=True), qj.simulate(cfg, log=True))


# ------------------------------------------------------------- sweeps and tuning


def test_sweep_over_width(deadzone):
    cfg = _base()
    spec = qj.SweepSpec(
        params=(qj.SweepParam("mechanism.width", low=1e-4, high=1e-2, num=3),), mechanisms=("mit_deadzone",)
    )
    res = qj.sweep(cfg, spec, progress=False)
    assert len(res.rows) == 3
    assert set(res.column("mechanism")) == {"mit_deadzone"}
    widths = res.column("mechanism.width").astype(float)
    np.testing.assert_allclose(widths, [1e-4, 5.05e-3, 1e-2], rtol=1e-12)
    # each row is the single run at that width
    for w, row in zip(widths, res.rows):
        m = qj.simulate(cfg.set("mechanism", "mit_deadzone").set("mechanism.width", float(w)), log=False).metrics
        got = [row[res.columns.index(f"l2_e_{a}")] for a in ("roll", "pitch", "yaw")]
        np.testing.assert_allclose(got, np.asarray(m.l2_e), rtol=1e-10)
    assert len(set(res.column("l2_e_pitch").tolist())) == 3  # the width matters


def test_tune_width(deadzone):
    """Two tuning steps on the width.  The dead zone's output is piecewise constant in its
    width (``where`` has derivative 0), so the exact-mode gradient is 0 and Adam's first
    steps are exactly 0: the width stays where it started, and the cost is the run's."""
    cfg = _base().with_mechanism("mit_deadzone")
    res = qj.tune(cfg, ["mechanism.width"], steps=2, progress=False)
    assert res.keys == ["mechanism.width"]
    assert type(res.config.mechanism) is DeadZoneMIT
    assert res.initial_values == {"mechanism.width": 1e-3}
    assert res.tuned_values == {"mechanism.width": 1e-3}
    np.testing.assert_array_equal(res.config.get("mechanism.width"), np.full(3, 1e-3))
    expect = qj.studies.tuning_cost(qj.simulate(cfg, log=False).metrics, cfg, qj.studies.CostWeights())
    np.testing.assert_allclose(res.initial_cost, float(expect), rtol=1e-12)
    assert res.tuned_cost == res.initial_cost


# ------------------------------------------------------------------ paper tables


def test_paper_tables_have_a_dead_zone_row(deadzone):
    cfg = _base()
    results, logs = qj.run_paper(cfg, mechanisms=["mit", "mit_deadzone"])
    assert list(results) == ["mit", "mit_deadzone"]
    md = qj.studies.tables_markdown(results, qj.studies.ordering_claims(results))
    rows = [
        [c.strip() for c in line.strip().strip("|").split("|")]
        for line in md.splitlines()
        if line.startswith("| MIT dead-zone |")
    ]
    assert len(rows) == 5, md  # the three angle tables, the position table and the other indices
    m = qj.simulate(cfg.with_mechanism("mit_deadzone"), log=True).metrics
    for axis, row in zip((1, 0, 2), rows[:3]):  # pitch, roll, yaw
        assert row[1] == f"{float(m.l2_e[axis]):.4f}"
        assert row[4] == "—" and row[5] == "—"  # the paper has no such mechanism
    assert any(line.startswith("| MIT |") for line in md.splitlines())
