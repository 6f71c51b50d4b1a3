"""Vehicle presets (quadjax.config._vehicles): provenance records, the ``vehicle`` pseudo-key
in Python, ``--set`` and TOML, the errors, and every preset flying the default circle."""

import dataclasses
import math

import jax
import numpy as np
import pytest

import quadjax as qj
from quadjax.config import VEHICLES, config_to_toml, load_config, published_ranges, set_many
from quadjax.core import FRAMES

LEAVES = [f.name for f in dataclasses.fields(qj.Quad) if f.metadata.get("kind") == "leaf"]


def _same(a, b) -> bool:
    la, ta = jax.tree_util.tree_flatten(a)
    lb, tb = jax.tree_util.tree_flatten(b)
    return ta == tb and all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(la, lb))


@pytest.mark.parametrize("name", sorted(VEHICLES))
def test_every_parameter_has_a_unit_a_source_and_a_consistent_range(name):
    v = VEHICLES[name]
    assert v.frame in FRAMES
    assert set(LEAVES) <= set(v.params), "every Quad number is mapped"
    for k, p in v.params.items():
        assert p.unit and p.source, k
        assert math.isfinite(p.value), k
        if p.has_range:
            assert p.low < p.high and p.low <= p.value <= p.high, (k, p)
    for k in v.ranges():
        assert k in LEAVES


def test_the_paper_vehicle_is_the_default_and_os4_the_os4_preset():
    assert _same(VEHICLES["bresciani2008"].quad(), qj.Quad())
    assert _same(VEHICLES["os4"].quad(), qj.os4().quad)


def test_published_ranges_include_the_disagreements_the_issue_lists():
    cf = published_ranges("crazyflie2")
    assert cf["mass"] == (0.027, 0.03) and cf["iz"] == (2.17e-5, 2.89e-5) and cf["tau_m"] == (0.0, 0.072)
    hb = published_ranges("hummingbird")
    assert hb["mass"] == (0.5, pytest.approx(0.716)) and hb["ix"] == (3.65e-3, 7e-3)
    # gym-pybullet-drones gives kf per rpm²: 3.16e-10 N/rpm² = 3.16e-10 (60/2π)² N s²
    assert cf["b"][1] == pytest.approx(3.16e-10 * 3600 / (4 * math.pi**2), rel=1e-12)


def test_with_vehicle_takes_a_name_or_a_quad():
    cfg = qj.Config().with_vehicle("crazyflie2")
    assert cfg.quad.frame == "x" and float(cfg.quad.mass) == 0.03 and float(cfg.plant.mass) == 0.03
    q = dataclasses.replace(qj.Quad(), mass=np.asarray(1.2))
    cfg2 = qj.Config().with_vehicle(q)
    assert cfg2.quad is q and cfg2.plant is q


def test_vehicle_key_applies_before_the_others_in_either_order():
    a = set_many(qj.Config(), [("vehicle", "crazyflie2"), ("quad.mass", 0.031), ("plant.ix", 1.5e-5)])
    b = set_many(qj.Config(), [("plant.ix", 1.5e-5), ("quad.mass", 0.031), ("vehicle", "crazyflie2")])
    assert _same(a, b)
    assert float(a.quad.mass) == 0.031 and float(a.plant.mass) == 0.031
    assert float(a.plant.ix) == 1.5e-5 and float(a.quad.ix) == 1.43e-5
    assert float(a.quad.iz) == 2.89e-5 and a.plant.frame == "x"


def test_an_unknown_vehicle_is_one_line_listing_the_valid_ones():
    for make in (lambda: qj.Config().set("vehicle", "cf3"), lambda: load_config(sets=["vehicle=cf3"])):
        with pytest.raises(qj.ConfigError) as e:
            make()
        msg = str(e.value)
        assert "\n" not in msg and "cf3" in msg
        assert all(repr(n) in msg for n in VEHICLES)


def test_toml_vehicle_then_the_files_own_values(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('vehicle = "hummingbird"\n[quad]\nmass = 0.6\n[plant]\nix = 0.005\n')
    cfg = load_config(p)
    assert float(cfg.quad.mass) == 0.6 and float(cfg.plant.mass) == 0.6
    assert float(cfg.quad.ix) == 0.007 and float(cfg.plant.ix) == 0.005
    assert float(cfg.quad.b) == VEHICLES["hummingbird"].params["b"].value


@pytest.mark.parametrize("name", ["crazyflie2", "px4_sih_quadx"])
def test_a_config_made_with_a_vehicle_round_trips_through_toml(tmp_path, name):
    cfg = load_config(sets=[f"vehicle={name}", "quad.mass=0.9", "model=full"])
    p = tmp_path / "config.toml"
    p.write_text(config_to_toml(cfg))
    again = load_config(p)
    assert _same(again, cfg)
    assert again.quad.frame == VEHICLES[name].frame


@pytest.fixture(scope="module")
def flights():
    """Every preset on the default circle for 3 s, both models (programs shared per frame)."""
    out = {}
    for model in ("reduced", "full"):
        for name in VEHICLES:
            cfg = qj.Config().with_vehicle(name).set("model", model).set("sim.duration", 3.0)
            out[name, model] = qj.simulate(cfg, log=False).metrics
    return out


@pytest.mark.parametrize("model", ["reduced", "full"])
@pytest.mark.parametrize("name", sorted(VEHICLES))
def test_every_preset_flies(flights, name, model):
    m, ref = flights[name, model], flights["bresciani2008", model]
    assert bool(m.ok), (name, model, m.fail_reason)
    # the same circle asks for the same tilt whatever the vehicle (Eqs 10–12 do not read it):
    # a healthy attitude loop stays near the paper vehicle's peak angle and tracking error
    assert float(m.max_angle) < 1.25 * float(ref.max_angle), (float(m.max_angle), float(ref.max_angle))
    assert float(m.pos_rms_total) < 1.25 * float(ref.pos_rms_total)


@pytest.fixture(scope="module")
def fixed_flights():
    """The paper's own baseline, fixed-gain PD (adaptation off: compare's ``fixed_pd`` arm),
    on every preset's default circle for 3 s, both models."""
    out = {}
    for model in ("reduced", "full"):
        for name in VEHICLES:
            cfg = qj.Config().with_vehicle(name).set("model", model).set("sim.duration", 3.0)
            cfg = qj.set_many(cfg, {"adapt.gamma_p": 0.0, "adapt.gamma_d": 0.0})
            out[name, model] = qj.simulate(cfg, log=False).metrics
    return out


@pytest.mark.parametrize("model", ["reduced", "full"])
@pytest.mark.parametrize("name", sorted(VEHICLES))
def test_fixed_gain_pd_flies_every_preset(fixed_flights, flights, name, model):
    m, adaptive = fixed_flights[name, model], flights[name, model]
    assert bool(m.ok), (name, model, m.fail_reason)
    # with the same initial gains, switching adaptation off leaves the tracking about as it was
    assert float(m.max_angle) < 1.25 * float(adaptive.max_angle)
    assert float(m.pos_rms_total) < 1.25 * float(adaptive.pos_rms_total)


def test_the_vehicle_table_in_the_docs_is_current():
    """docs/vehicles.md's table is generated; regenerate with python -m quadjax.cli.docs."""
    from pathlib import Path

    from quadjax.cli._docgen import refresh_vehicle_doc  # the generator has no public name

    doc = Path(__file__).resolve().parents[1] / "docs" / "vehicles.md"
    assert doc.read_text() == refresh_vehicle_doc(doc.read_text()), "run python -m quadjax.cli.docs"


def test_perturb_vehicle_published_expands_to_the_published_ranges():
    from quadjax.studies import parse_perturbations

    cfg = qj.Config().with_vehicle("crazyflie2")
    ps = parse_perturbations(cfg, ["vehicle=published", "plant.g=uniform:9.7:9.9"])
    expected = {f"plant.{k}": r for k, r in published_ranges("crazyflie2").items()}
    got = {p.key: (p.a, p.b) for p in ps if p.key != "plant.g"}
    assert got == expected and all(p.dist == "uniform" for p in ps)
    assert {p.key for p in parse_perturbations(qj.Config(), ["vehicle=published:hummingbird"])} == {
        f"plant.{k}" for k in published_ranges("hummingbird")
    }
    odd = qj.Config().set("quad.mass", 1.1)  # not a preset: the user must name one
    for cfg_, text in ((odd, "vehicle=published"), (cfg, "vehicle=published:cf3"), (cfg, "vehicle=typical")):
        with pytest.raises(qj.ConfigError) as e:
            parse_perturbations(cfg_, [text])
        assert "\n" not in str(e.value)
