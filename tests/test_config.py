"""Config loading: every bad input is rejected before any compile, with key, value and
what is allowed; good input round-trips through config.toml; 0.1.0 files still load."""

import dataclasses
import math
import warnings

import jax
import numpy as np
import pytest

import quadjax as qj
from quadjax import ConfigError, config_to_toml, load_config

BAD = [
    # (overrides, key named in the message, words that must appear)
    (["quad.mass=0"], "quad.mass", "> 0"),
    (["quad.mass=-1.0"], "quad.mass", "> 0"),
    (["quad.ix=0"], "quad.ix", "> 0"),
    (["quad.iy=-2e-3"], "quad.iy", "> 0"),
    (["quad.iz=0.0"], "quad.iz", "> 0"),
    (["plant.mass=0"], "plant.mass", "> 0"),
    (["sim.dt=0"], "sim.dt", "> 0"),
    (["sim.dt=-0.001"], "sim.dt", "> 0"),
    (["sim.duration=0.0005"], "sim.duration", ">= sim.dt"),
    (["reference.zeta=0"], "reference.zeta", "> 0"),
    (["reference.zeta=[0.8, -0.1, 0.8]"], "reference.zeta", "> 0"),
    (["reference.omega_n=-5"], "reference.omega_n", "> 0"),
    (["reference.omega_n[1]=-5"], "reference.omega_n[1]", "> 0"),
    (["reference.omega_n[3]=5"], "reference.omega_n[3]", "no axis index 3"),
    (["mechanism=mit_twisting", "mechanism.diff.lambda0=0"], "mechanism.diff.lambda0", "> 0"),
    (["mechanism.diff.lambda2=-1"], "mechanism.diff.lambda2", "> 0"),
    (["mechanism=mit_sm", "mechanism.beta_p=-0.1"], "mechanism.beta_p", "> 0"),
    (["mechanism.alpha_v=0"], "mechanism.alpha_v", "> 0"),
    (["mechanism.kind=mit_twisting", "mechanism.beta_x=-1"], "mechanism.beta_x", "> 0"),
    (["mechanism.beta_p=0.01"], "mechanism.beta_p", "'mit_hosm' mechanism"),  # the default runs HOSM
    (["adapt.gamma_p=-1"], "adapt.gamma_p", ">= 0"),
    (["adapt.k_theta=0"], "adapt.k_theta", "> 0"),
    (["planner.kp_x=-1"], "planner.kp_x", "> 0"),
    (["planner.kd_y=0"], "planner.kd_y", "> 0"),
    (["quad.c1=-0.5"], "quad.c1", ">= 0"),
    (["quad.mass=nan"], "quad.mass", "finite"),
    (["quad.b=inf"], "quad.b", "finite"),
    (["sim.dt=nan"], "sim.dt", "finite"),
    (["reference.omega_n=[5, inf, 5]"], "reference.omega_n", "finite"),
    (['quad.mass="heavy"'], "quad.mass", "number"),
    (["quad.mass=true"], "quad.mass", "number"),
    (["reference.zeta=[0.8, 0.8]"], "reference.zeta", "list of 3"),
    (["integrator.substeps=0"], "integrator.substeps", "integer >= 1"),
    (["integrator.substeps=2.5"], "integrator.substeps", "integer >= 1"),
    (["sim.log_every=0"], "sim.log_every", "integer >= 1"),
    (["model=full", "model.kp_z=0"], "model.kp_z", "> 0"),
    (["model.kp_z=5"], "model.kp_z", "model.kind selects another"),  # the reduced model has no altitude loop
    (["smoothing=smooth", "smoothing.eps=-1"], "smoothing.eps", ">= 0"),
    (["noise=gaussian", "noise.seed=-1"], "noise.seed", "integer seed"),
    (["disturbance.kind=gust", "disturbance.duration=0"], "disturbance.duration", "> 0"),
    (["quad.mas=1"], "quad.mas", "quad.mass"),
    (["plant.nope=1"], "plant.nope", "plant.mass"),
    (["qaud.mass=1"], "qaud.mass", "valid keys: trajectory, controller, planner"),
    (["sim=1"], "sim", "must be a Sim"),
    (["mechanism=pid"], "mechanism", "'mit_hosm'"),
    (["mechanism.kind=pid"], "mechanism.kind", "'mit_twisting'"),
    (["trajectory.kind=spiral"], "trajectory.kind", "'lemniscate'"),
    (["model=quadratic"], "model", "'full'"),
    (["integrator=rk45"], "integrator", "'rk4'"),
    (["mechanism=mit_twisting", "mechanism.form=super"], "mechanism.form", "'classic'"),
    (["mechanism.form=x"], "mechanism.form", "'nested'"),
    (["adapt.regressor=y"], "adapt.regressor", "'textbook'"),
    (["trajectory.step=1"], "trajectory.step", "trajectory.kind"),
    (["sim.t0=50"], "sim.t0", "< sim.duration"),
    (["nokeyvalue"], "nokeyvalue", "key=value"),
]


@pytest.mark.parametrize("items,key,words", BAD, ids=[" ".join(b[0]) for b in BAD])
def test_bad_input_is_named(items, key, words):
    with pytest.raises(ConfigError) as info:
        load_config(sets=items)
    msg = str(info.value)
    assert msg.startswith((key + " = ", key + ": ")), msg  # "KEY: ..." when no value was given
    assert words in msg, msg
    assert "\n" not in msg


def test_unknown_preset_lists_valid():
    with pytest.raises(ConfigError, match="'paper-tuned'"):
        load_config(preset="nope")


def test_classic_twisting_needs_r1_above_r2():
    with pytest.raises(ConfigError, match="r1 > r2"):
        load_config(
            sets=["mechanism=mit_twisting", "mechanism.form=classic", "mechanism.r1=0.001", "mechanism.r2=0.002"]
        )
    load_config(
        sets=["mechanism=mit_twisting", "mechanism.r1=0.001", "mechanism.r2=0.002"]
    )  # the paper form ignores r1, r2


def test_waypoint_times_must_increase():
    with pytest.raises(ConfigError, match="strictly increasing"):
        load_config(sets=["trajectory.kind=waypoints", "trajectory.times=[0,2,2,3,4]"])


def test_waypoints_of_any_count():
    ok = load_config(
        sets=["trajectory.kind=waypoints", "trajectory.points=[[0,0,1],[1,0,1],[1,1,1]]", "trajectory.times=[0,2,4]"]
    )
    assert ok.trajectory.points.shape == (3, 3)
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
    cfg = load_config(f, sets=["quad.c1=0.25", "adapt.gamma_p=1e3", "reference.omega_n[2]=7"])
    assert float(cfg.quad.mass) == 0.65  # from the os4 preset
    assert float(cfg.plant.mass) == 0.65  # the plant is the nominal vehicle
    assert cfg.sim.duration == 2.0
    np.testing.assert_array_equal(cfg.reference.zeta, [0.7, 0.8, 0.9])
    np.testing.assert_array_equal(cfg.reference.omega_n, [5.0, 5.0, 7.0])
    np.testing.assert_array_equal(cfg.adapt.gamma_p, [1e3, 1e3, 1e3])
    assert float(cfg.quad.c1) == 0.25 and float(cfg.plant.c1) == 0.25


def test_variant_keys_in_any_order():
    """A choice is applied before the numbers, whatever the order they come in."""
    a = load_config(sets=["mechanism.beta_p=0.01", "mechanism=mit_sm"])
    b = load_config(sets=["mechanism.kind=mit_sm", "mechanism.beta_p=0.01"])
    assert isinstance(a.mechanism, qj.MITSM) and _same(a, b)
    np.testing.assert_array_equal(a.mechanism.beta_p, [0.01] * 3)
    np.testing.assert_array_equal(a.mechanism.beta_v, qj.MITSM().beta_v)  # the rest: that mechanism's defaults


def test_plant_follows_quad_where_equal():
    cfg = load_config(sets=["plant.mass=1.2", "quad.mass=0.9", "quad.ix=9e-3"])
    assert float(cfg.quad.mass) == 0.9 and float(cfg.plant.mass) == 1.2  # a mismatch stays
    assert float(cfg.quad.ix) == 9e-3 and float(cfg.plant.ix) == 9e-3  # no mismatch: the plant follows


def test_parse_set_reads_toml_values():
    from quadjax.config._configfile import parse_set  # the --set parser has no public name

    assert parse_set("a.b=1") == ("a.b", 1)
    assert parse_set("a.b=[1, 2.5]") == ("a.b", [1, 2.5])
    assert parse_set("a.b=mit_sm") == ("a.b", "mit_sm")
    assert parse_set('a.b="x=y"') == ("a.b", "x=y")


def _same(a, b) -> bool:
    """Same structure (types and static fields) and bit-identical leaves."""
    la, ta = jax.tree_util.tree_flatten(a)
    lb, tb = jax.tree_util.tree_flatten(b)
    return ta == tb and all(np.asarray(x).dtype == np.asarray(y).dtype and np.array_equal(x, y) for x, y in zip(la, lb))


def _reload(tmp_path, cfg, name="config.toml"):
    p = tmp_path / name
    p.write_text(config_to_toml(cfg))
    return load_config(p)


@pytest.mark.parametrize("preset", sorted(qj.PRESETS))
@pytest.mark.parametrize("model", ["reduced", "full"])
def test_written_config_round_trips_exactly(tmp_path, preset, model):
    for mech in ("mit", "mit_sm", "mit_twisting", "mit_hosm"):
        cfg = qj.PRESETS[preset](mech).with_model(model)
        again = _reload(tmp_path, cfg)
        assert _same(again, cfg), (preset, model, mech)
        assert type(again.mechanism) is type(cfg.mechanism) and type(again.model) is type(cfg.model)


def test_round_trip_of_every_variant_and_a_mismatch(tmp_path):
    cfg = load_config(
        sets=[
            "trajectory.kind=helix",
            "trajectory.climb_rate=0.3",
            "mechanism=mit_twisting",
            "mechanism.form=classic",
            "mechanism.diff.lambda1=[20, 21, 22]",
            "reference.zeta=[0.6,0.7,0.8]",
            "integrator=rk4",
            "integrator.substeps=2",
            "smoothing=smooth",
            "smoothing.eps=0.02",
            "adapt.regressor=textbook",
            "plant.mass=1.3",
            "quad.ix=9e-3",
            "disturbance=turbulence",
            "disturbance.seed=7",
            "noise=gaussian",
            "noise.angle_std=1e-3",
            "noise.seed=3",
        ]
    )
    again = _reload(tmp_path, cfg)
    assert _same(again, cfg)
    assert isinstance(again.trajectory, qj.Helix) and isinstance(again.integrator, qj.core.RK4)
    assert float(again.plant.mass) == 1.3 and float(again.quad.mass) == 1.0 and float(again.plant.ix) == 9e-3
    # a different seed is a different stream: the comparison can fail
    assert not _same(
        load_config(sets=["disturbance=turbulence", "disturbance.seed=8"]),
        load_config(sets=["disturbance=turbulence", "disturbance.seed=7"]),
    )


OLD = """\
# written by quadjax 0.1.0
[adapt]
mechanism = "mit_sm"
gamma_p = 4e4
[sm]
beta_p = 0.01
[sim]
model = "full"
smoothing = 0.01
substeps = 2
[planner]
kp_z = 5
"""

NEW = """\
[adapt]
gamma_p = 4e4
[mechanism]
kind = "mit_sm"
beta_p = 0.01
[model]
kind = "full"
kp_z = 5
[integrator]
substeps = 2
[smoothing]
kind = "smooth"
eps = 0.01
"""


def test_old_config_file_loads_with_warnings(tmp_path):
    old, new = tmp_path / "old.toml", tmp_path / "new.toml"
    old.write_text(OLD)
    new.write_text(NEW)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cfg_old = load_config(old)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the current keys load silently
        cfg_new = load_config(new)
    assert _same(cfg_old, cfg_new)
    assert isinstance(cfg_old.mechanism, qj.MITSM) and isinstance(cfg_old.model, qj.Full)
    assert isinstance(cfg_old.smoothing, qj.Smooth) and float(cfg_old.smoothing.eps) == 0.01
    assert float(cfg_old.model.kp_z) == 5.0 and cfg_old.integrator.substeps == 2
    texts = " ".join(str(w.message) for w in caught if issubclass(w.category, qj.QuadjaxDeprecationWarning))
    for new_key in ("mechanism", "mechanism.beta_p", "model", "model.kp_z", "integrator.substeps", "smoothing.eps"):
        assert f"is now {new_key}" in texts or f"and {new_key}" in texts, (new_key, texts)
    for old_key in ("adapt.mechanism", "sm.beta_p", "sim.model", "planner.kp_z", "sim.substeps", "sim.smoothing"):
        assert old_key in texts, (old_key, texts)


def test_old_numbers_of_another_mechanism_are_named(tmp_path):
    """0.1.0 files held every mechanism's numbers: those of a mechanism not run are
    dropped, with a warning when they are not that mechanism's defaults."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cfg = load_config(sets=["adapt.mechanism=mit_sm", "hosm.alpha_p=0.02", "hosm.alpha_v=0.005"])
    texts = [str(w.message) for w in caught]
    assert any("hosm.alpha_p" in t and "ignored" in t for t in texts), texts
    assert not any("hosm.alpha_v" in t for t in texts), texts  # the default value: nothing lost, nothing said
    assert isinstance(cfg.mechanism, qj.MITSM)


def test_config_command_output_reloads(tmp_path, capsys):
    from quadjax.cli._cli import main

    sets = ["--set", "quad.mass=1.5", "--set", "mechanism.beta_p=0.02", "--set", "plant.c1=0.3"]
    assert main(["config", "--preset", "os4", "--mechanism", "mit_sm", "--model", "full", *sets]) == 0
    p = tmp_path / "printed.toml"
    p.write_text(capsys.readouterr().out)
    direct = load_config(
        sets=["mechanism=mit_sm", "model=full", "quad.mass=1.5", "mechanism.beta_p=0.02", "plant.c1=0.3"], preset="os4"
    )
    again = load_config(p)
    assert _same(again, direct)
    assert float(again.quad.mass) == 1.5 and float(again.plant.c1) == 0.3 and float(again.quad.c1) == 0.5


def test_config_reference_is_current():
    """docs/config.md is generated from the field metadata; regenerate with python -m quadjax.cli.docs."""
    from pathlib import Path

    from quadjax.cli._docgen import field_table  # the generator has no public name

    doc = Path(__file__).resolve().parents[1] / "docs" / "config.md"
    assert doc.read_text() == field_table(), "docs/config.md is stale: run python -m quadjax.cli.docs"


def test_reference_documents_every_key():
    """Every leaf of every registered kind, and every 0.1.0 key family, is in docs/config.md."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "config.md").read_text()
    for family, kinds in qj.FAMILIES.items():
        section = "adapt.regressor" if family == "regressor" else family
        for name in kinds:
            assert f"`{name}`" in text, (family, name)
            if family == "metric":  # a static tuple of objects: their fields are documented in a table
                assert f"`{name}` |" in text, name
            elif family != "regressor":
                cfg = qj.Config().set(f"{section}.kind", name)
                for key in qj.config.leaf_keys(cfg):
                    if key.startswith(section + "."):
                        assert f"`{key}`" in text, key
    for key in qj.config.leaf_keys(qj.Config()):
        key = "quad." + key[len("plant.") :] if key.startswith("plant.") else key  # plant.X: the keys of quad
        assert f"`{key}`" in text, key
    assert "`plant.X` sets the simulated vehicle only" in text
    for old in ("adapt.mechanism", "sim.model", "sm.*", "diff2.*", "planner.kp_z", "sim.smoothing"):
        assert f"`{old}`" in text, old


def test_every_field_is_documented():
    def walk(obj, prefix):
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            assert f.metadata.get("doc") or dataclasses.is_dataclass(v), f"{prefix}{f.name} has no doc"
            if dataclasses.is_dataclass(v):
                walk(v, f"{prefix}{f.name}.")

    for family, kinds in qj.FAMILIES.items():
        for name, cls in kinds.items():
            walk(cls(), f"{family}[{name}].")
    walk(qj.Config(), "")


def test_defaults_match_the_derivations():
    """Differentiator gains from L = 20; derived C2 and hover speed."""
    L = 20.0
    d1 = qj.paper("mit_twisting").mechanism.diff
    d2 = qj.paper("mit_hosm").mechanism.diff
    np.testing.assert_allclose(d1.lambda0, 1.5 * math.sqrt(L))
    np.testing.assert_allclose(d1.lambda1, 1.1 * L)
    np.testing.assert_allclose(d2.lambda0, 2 * L ** (1 / 3))
    np.testing.assert_allclose(d2.lambda1, 1.5 * math.sqrt(L))
    np.testing.assert_allclose(d2.lambda2, 1.1 * L)
    cfg = qj.paper()
    np.testing.assert_allclose(np.asarray(qj.core.c2(cfg.quad)), [1.606e-3, 1.606e-3, 7.746e-5], rtol=1e-3)
    np.testing.assert_allclose(float(qj.core.hover_speed(cfg.quad)), 212.7, rtol=1e-3)


def test_file_mechanism_numbers_dropped_when_another_mechanism_is_picked(tmp_path):
    """A written config names its mechanism's numbers; --mechanism picks another: those
    numbers do not apply to it (a warning says so) and the run uses its defaults."""
    import warnings

    import quadjax as qj

    p = tmp_path / "c.toml"
    p.write_text(qj.config_to_toml(qj.paper("mit_hosm").set("mechanism.alpha_p", 0.02)))
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        cfg = load_config(p, ["mechanism=mit_sm"])
    assert cfg.mechanism.name == "mit_sm"
    assert np.array_equal(cfg.mechanism.beta_p, qj.MITSM().beta_p)
    assert any("mechanism.alpha_p" in str(x.message) for x in w)
    # the same mechanism keeps the file's numbers
    assert np.allclose(load_config(p, ["mechanism=mit_hosm"]).mechanism.alpha_p, 0.02)
