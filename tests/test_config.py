"""Config loading: every bad input is rejected before any compile, with key, value and
what is allowed; good input round-trips through config.toml."""

import math

import numpy as np
import pytest

import quadjax as qj
from quadjax._io import ConfigError, config_to_toml, load_config, parse_set

BAD = [
    # (override, key named in the message, words that must appear)
    ("quad.mass=0", "quad.mass", "> 0"),
    ("quad.mass=-1.0", "quad.mass", "> 0"),
    ("quad.ix=0", "quad.ix", "> 0"),
    ("quad.iy=-2e-3", "quad.iy", "> 0"),
    ("quad.iz=0.0", "quad.iz", "> 0"),
    ("sim.dt=0", "sim.dt", "> 0"),
    ("sim.dt=-0.001", "sim.dt", "> 0"),
    ("sim.duration=0.0005", "sim.duration", ">= sim.dt"),
    ("reference.zeta=0", "reference.zeta", "> 0"),
    ("reference.zeta=[0.8, -0.1, 0.8]", "reference.zeta", "> 0"),
    ("reference.omega_n=-5", "reference.omega_n", "> 0"),
    ("diff1.lambda0=0", "diff1.lambda0", "> 0"),
    ("diff2.lambda2=-1", "diff2.lambda2", "> 0"),
    ("sm.beta_p=-0.1", "sm.beta_p", "> 0"),
    ("hosm.alpha_v=0", "hosm.alpha_v", "> 0"),
    ("twisting.beta_x=-1", "twisting.beta_x", "> 0"),
    ("adapt.gamma_p=-1", "adapt.gamma_p", ">= 0"),
    ("adapt.k_theta=0", "adapt.k_theta", "> 0"),
    ("planner.kp_x=-1", "planner.kp_x", "> 0"),
    ("planner.kd_y=0", "planner.kd_y", "> 0"),
    ("quad.c1=-0.5", "quad.c1", ">= 0"),
    ("quad.mass=nan", "quad.mass", "finite"),
    ("quad.b=inf", "quad.b", "finite"),
    ("sim.dt=nan", "sim.dt", "finite"),
    ("reference.omega_n=[5, inf, 5]", "reference.omega_n", "finite"),
    ('quad.mass="heavy"', "quad.mass", "number"),
    ("quad.mass=true", "quad.mass", "number"),
    ("reference.zeta=[0.8, 0.8]", "reference.zeta", "list of 3"),
    ("sim.substeps=0", "sim.substeps", "integer >= 1"),
    ("sim.substeps=2.5", "sim.substeps", "integer >= 1"),
    ("sim.log_every=0", "sim.log_every", "integer >= 1"),
    ("quad.mas=1", "quad.mas", "quad.mass"),
    ("qaud.mass=1", "qaud.mass", "valid sections"),
    ("sim=1", "sim", "valid keys"),
    ("adapt.mechanism=pid", "adapt.mechanism", "'mit_hosm'"),
    ("trajectory.kind=spiral", "trajectory.kind", "'lemniscate'"),
    ("sim.model=quadratic", "sim.model", "'full'"),
    ("sim.integrator=rk45", "sim.integrator", "'rk4'"),
    ("twisting.form=super", "twisting.form", "'classic'"),
    ("hosm.form=x", "hosm.form", "'nested'"),
    ("adapt.regressor=y", "adapt.regressor", "'textbook'"),
    ("trajectory.step=1", "trajectory.step", "trajectory.kind"),
    ("sim.t0=50", "sim.t0", "< sim.duration"),
    ("nokeyvalue", "nokeyvalue", "key=value"),
]


@pytest.mark.parametrize("item,key,words", BAD, ids=[b[0] for b in BAD])
def test_bad_input_is_named(item, key, words):
    with pytest.raises(ConfigError) as info:
        load_config(sets=[item])
    msg = str(info.value)
    assert msg.startswith(key), msg
    assert words in msg, msg


def test_unknown_preset_lists_valid():
    with pytest.raises(ConfigError, match="'paper'"):
        load_config(preset="nope")


def test_classic_twisting_needs_r1_above_r2():
    with pytest.raises(ConfigError, match="r1 > r2"):
        load_config(sets=["twisting.form=classic", "twisting.r1=0.001", "twisting.r2=0.002"])
    load_config(sets=["twisting.r1=0.001", "twisting.r2=0.002"])  # paper form ignores r1, r2


def test_waypoint_checks():
    ok = load_config(sets=["trajectory.kind=waypoints", "trajectory.points=[[0,0,1],[1,0,1],[1,1,1]]", "trajectory.times=[0,2,4]"])
    assert ok.trajectory.points.shape == (3, 3)
    with pytest.raises(ConfigError, match="strictly increasing"):
        load_config(sets=["trajectory.kind=waypoints", "trajectory.times=[0,2,2,3,4]"])
    with pytest.raises(ConfigError, match="one time per point"):
        load_config(sets=["trajectory.kind=waypoints", "trajectory.times=[0,2,4]"])


def test_toml_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="existing TOML file"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[quad\nmass = 1")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)
    unknown = tmp_path / "u.toml"
    unknown.write_text("[quad]\nweight = 1.0\n")
    with pytest.raises(ConfigError, match="quad.weight"):
        load_config(unknown)


def test_overrides_apply_and_broadcast(tmp_path):
    f = tmp_path / "exp.toml"
    f.write_text('preset = "os4"\nsim.duration = 2.0\n[reference]\nzeta = [0.7, 0.8, 0.9]\n')
    cfg = load_config(f, sets=["quad.c1=0.25", "adapt.gamma_p=1e3"])
    assert float(cfg.quad.mass) == 0.65  # from the os4 preset
    assert cfg.sim.duration == 2.0
    np.testing.assert_array_equal(cfg.reference.zeta, [0.7, 0.8, 0.9])
    np.testing.assert_array_equal(cfg.adapt.gamma_p, [1e3, 1e3, 1e3])
    assert float(cfg.quad.c1) == 0.25


def test_parse_set_reads_toml_values():
    assert parse_set("a.b=1") == ("a.b", 1)
    assert parse_set("a.b=[1, 2.5]") == ("a.b", [1, 2.5])
    assert parse_set("a.b=mit_sm") == ("a.b", "mit_sm")
    assert parse_set('a.b="x=y"') == ("a.b", "x=y")


def test_resolved_config_round_trips(tmp_path):
    cfg = load_config(sets=["trajectory.kind=helix", "trajectory.climb_rate=0.3", "adapt.mechanism=mit_sm", "reference.zeta=[0.6,0.7,0.8]", "sim.substeps=2"])
    p = tmp_path / "config.toml"
    p.write_text(config_to_toml(cfg))
    again = load_config(p)
    assert qj.config_to_dict(again) == qj.config_to_dict(cfg)
    assert isinstance(again.trajectory, qj.Helix)


def test_config_reference_is_current():
    """docs/config.md is generated from the field metadata; regenerate with python -m quadjax.docs."""
    from pathlib import Path

    from quadjax._io import field_table

    doc = Path(__file__).resolve().parents[1] / "docs" / "config.md"
    assert doc.read_text() == field_table()


def test_every_field_is_documented():
    import dataclasses

    cfg = qj.paper()
    for sec in ("quad", "reference", "adapt", "sm", "twisting", "hosm", "diff1", "diff2", "planner", "init", "sim"):
        for f in dataclasses.fields(getattr(cfg, sec)):
            assert f.metadata.get("doc"), f"{sec}.{f.name} has no doc"


def test_defaults_match_spec_derivations():
    """SPEC §7 and §10: differentiator gains from L = 20; derived C2 and hover speed."""
    cfg = qj.paper()
    L = 20.0
    np.testing.assert_allclose(cfg.diff1.lambda0, 1.5 * math.sqrt(L))
    np.testing.assert_allclose(cfg.diff1.lambda1, 1.1 * L)
    np.testing.assert_allclose(cfg.diff2.lambda0, 2 * L ** (1 / 3))
    np.testing.assert_allclose(cfg.diff2.lambda1, 1.5 * math.sqrt(L))
    np.testing.assert_allclose(cfg.diff2.lambda2, 1.1 * L)
    np.testing.assert_allclose(np.asarray(qj.c2(cfg.quad)), [1.606e-3, 1.606e-3, 7.746e-5], rtol=1e-3)
    np.testing.assert_allclose(float(qj.hover_speed(cfg.quad)), 212.7, rtol=1e-3)
