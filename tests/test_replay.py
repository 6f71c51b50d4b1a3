"""Every output replays bit for bit from its own directory, and says what made it.

A rerun from the files an output directory holds (``quadjax simulate DIR/config.toml``,
``quadjax paper DIR/config.toml``, ``quadjax sweep DIR/spec.toml``, ``quadjax rerun DIR``)
gives the same numbers, bit for bit: every JSON value (but wall-clock times and the
provenance record), every array of the ``.npz`` logs, every byte of ``results.csv``.
The original runs are made in the states that used to break the replay: ``--x64`` in a
float32 process (the rerun then runs in float32 unless the file says float64), a
float32 run replayed in a float64 process, the ``paper-tuned`` preset (whose other
mechanisms' tuned gains the rerun dropped).
"""

import json
import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
import quadjax.viz._plots as plots_module
from quadjax.cli._cli import main

SHORT = ["--set", "sim.duration=0.5", "--set", "sim.log_every=5"]
VERSIONS = ("quadjax", "jax", "jaxlib", "numpy", "python")
_VOLATILE = ("provenance", "wall_s")  # what differs between two identical runs


@pytest.fixture(autouse=True)
def no_figures(monkeypatch):
    """Figures are not numbers: skip drawing them (it is the slow part of these runs)."""
    for name in ("plot_run", "plot_paper", "plot_sweep", "plot_tune", "plot_robustness"):
        monkeypatch.setattr(plots_module, name, lambda *a, **k: [])


@pytest.fixture
def x64_off():
    """A float32 process, as the console script starts (conftest turns x64 on)."""
    jax.config.update("jax_enable_x64", False)
    yield lambda on=False: jax.config.update("jax_enable_x64", on)
    jax.config.update("jax_enable_x64", True)


def _strip(obj):
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k not in _VOLATILE}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


def _json(path):
    return json.loads(path.read_text())


def _toml(path):
    return _strip(tomllib.loads(path.read_text()))


def _same_npz(a, b):
    with np.load(a) as x, np.load(b) as y:
        assert sorted(x.files) == sorted(y.files)
        for k in x.files:
            assert x[k].dtype == y[k].dtype and x[k].shape == y[k].shape, k
            assert x[k].tobytes() == y[k].tobytes(), f"{a.name}:{k} differs"


def _same_outputs(a, b, names):
    """Every named file of ``a`` equals ``b``'s, bit for bit (JSON and TOML without the
    volatile fields)."""
    for name in names:
        pa, pb = a / name, b / name
        if name.endswith(".json"):
            assert _strip(_json(pa)) == _strip(_json(pb)), name
        elif name.endswith(".toml"):
            assert _toml(pa) == _toml(pb), name
        elif name.endswith(".npz"):
            _same_npz(pa, pb)
        else:
            assert pa.read_bytes() == pb.read_bytes(), name


def _provenance_ok(record, dtype):
    assert all(isinstance(record[k], str) and record[k] for k in VERSIONS), record
    assert record["quadjax"] == qj.__version__ and record["jax"] == jax.__version__
    assert record["precision"] == dtype and record["devices"] >= 1 and record["platform"]


def _all_provenance(d, dtype):
    """Every JSON file and every config file of the directory says what made it."""
    files = sorted(d.glob("*.json")) + sorted(d.glob(".*.json"))
    assert files
    for p in files:
        _provenance_ok(_json(p)["provenance"], dtype)
    for p in d.glob("*.toml"):
        if p.name == "spec.toml":
            continue
        t = tomllib.loads(p.read_text())
        _provenance_ok(t["provenance"], dtype)
        assert t["run"]["precision"] == dtype, p.name


# -------------------------------------------------------------------- simulate


SIM_FILES = ("metrics.json", "run.npz", "config.toml", "command.json")


def test_simulate_x64_replays_in_float64(tmp_path, x64_off, capsys):
    """``simulate --x64`` in a float32 process; its config.toml reruns in float64."""
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    assert main(["simulate", *SHORT, "--x64", "--no-plots", "--out", str(a)]) == 0
    x64_off()  # a new float32 process
    assert main(["simulate", str(a / "config.toml"), "--no-plots", "--out", str(b)]) == 0
    assert not jax.config.jax_enable_x64  # the file's precision ended with the command
    assert _json(b / "metrics.json")["dtype"] == "float64"
    with np.load(b / "run.npz") as z:
        assert z["time"].dtype == np.float64
    _same_outputs(a, b, SIM_FILES)
    assert main(["rerun", str(a), "--out", str(c)]) == 0
    _same_outputs(a, c, SIM_FILES)
    _all_provenance(a, "float64")


def test_simulate_float32_replays_in_float32(tmp_path, x64_off, capsys):
    """A float32 run, replayed from a process where x64 is on: float32 again."""
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["simulate", *SHORT, "--mechanism", "mit_sm", "--no-plots", "--out", str(a)]) == 0
    x64_off(True)
    assert main(["simulate", str(a / "config.toml"), "--no-plots", "--out", str(b)]) == 0
    assert jax.config.jax_enable_x64
    assert _json(a / "metrics.json")["dtype"] == "float32"
    with np.load(b / "run.npz") as z:
        assert z["time"].dtype == np.float32
    _same_outputs(a, b, SIM_FILES)
    _all_provenance(b, "float32")


def test_precision_key_is_checked_and_overridable(tmp_path, capsys):
    """``[run] precision`` is checked like every key; ``--set run.precision=...`` and
    ``--x64`` override the file's."""
    bad = tmp_path / "bad.toml"
    bad.write_text('[run]\nprecision = "float16"\n')
    assert main(["simulate", str(bad), "--out", str(tmp_path / "x")]) == 2
    assert "run.precision = 'float16'" in capsys.readouterr().err
    bad.write_text('[run]\nprecison = "float32"\n')
    assert main(["config", str(bad)]) == 2
    assert "run.precison" in capsys.readouterr().err
    good = tmp_path / "good.toml"
    good.write_text('[run]\nprecision = "float32"\n')
    assert main(["config", str(good), "--set", "run.precision=float64"]) == 0
    assert 'precision = "float64"' in capsys.readouterr().out
    assert main(["config", str(good)]) == 0
    assert 'precision = "float32"' in capsys.readouterr().out
    assert main(["config", str(good), "--x64"]) == 0
    assert 'precision = "float64"' in capsys.readouterr().out


# ----------------------------------------------------------------------- paper


@pytest.mark.parametrize("preset", ["paper", "paper-tuned"])
def test_paper_replays_the_whole_comparison(preset, tmp_path, capsys):
    """``quadjax paper DIR/config.toml`` reruns every mechanism with its own numbers
    (paper-tuned: each mechanism's tuned gains), bit for bit."""
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["paper", "--preset", preset, "--set", "sim.duration=0.5", "--out", str(a)]) == 0
    assert main(["paper", str(a / "config.toml"), "--out", str(b)]) == 0
    names = ["tables.json", "tables.md", "config.toml", "command.json"]
    mechs = list(_json(a / "tables.json")["ours"])
    assert mechs == list(qj.FAMILIES["mechanism"])
    names += [f"config_{m}.toml" for m in mechs] + [f"run_{m}.npz" for m in mechs]
    _same_outputs(a, b, names)
    tables = _json(b / "tables.json")
    want = qj.PRESETS[preset]("mit_sm").mechanism.beta_p  # the preset's own numbers, not the defaults
    assert tables["configs"]["mit_sm"]["mechanism"]["beta_p"] == np.asarray(want).tolist()
    _all_provenance(a, tables["dtype"])


# ------------------------------------------------------------------ the studies


def test_sweep_replays_from_its_spec(tmp_path, x64_off, capsys):
    """A sweep run with ``--x64`` in a float32 process reruns (``sweep DIR/spec.toml``,
    ``rerun DIR``) in float64 with the same table, bit for bit."""
    spec = tmp_path / "spec.toml"
    spec.write_text(
        'preset = "paper-tuned"\nmechanisms = ["mit_hosm"]\n[set]\n"sim.duration" = 0.5\n'
        '"mechanism.alpha_v" = 0.003\n[params."adapt.gamma_p"]\nvalues = [2e5, 4e5]\n'
    )
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    assert main(["sweep", str(spec), "--x64", "--quiet", "--out", str(a)]) == 0
    x64_off()
    assert main(["sweep", str(a / "spec.toml"), "--quiet", "--out", str(b)]) == 0
    assert main(["rerun", str(a), "--out", str(c)]) == 0
    for d in (b, c):
        _same_outputs(a, d, ["results.csv", "best.md", "base.toml", "spec.toml"])
        ma, md = _json(a / "manifest.json"), _json(d / "manifest.json")
        assert {k: v for k, v in ma.items() if k != "provenance"} == {k: v for k, v in md.items() if k != "provenance"}
    assert _json(a / "manifest.json")["dtype"] == "float64"
    assert _json(a / "manifest.json")["spec"]["fixed"] == {"mechanism.alpha_v": 0.003}
    _all_provenance(a, "float64")


def test_tune_replays_from_its_command(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    argv = [
        "tune",
        *SHORT,
        "--mechanism",
        "mit",
        "--params",
        "gamma",
        "--steps",
        "2",
        "--lr",
        "0.1",
        "--weights",
        "e=1,u=0.5",
        "--bounds",
        "adapt.gamma_p=1e3:1e7",
        "--out",
        str(a),
    ]
    assert main(argv) == 0
    assert main(["rerun", str(a), "--out", str(b)]) == 0
    record = _json(a / "command.json")
    assert record["command"] == "tune" and record["config"] == "config_initial.toml"
    assert "--lr=0.1" in record["argv"] and "--steps=2" in record["argv"] and "--seed=0" in record["argv"]
    _same_outputs(a, b, ["history.json", "metrics.json", "config.toml", "config_initial.toml", "command.json"])
    _all_provenance(a, _json(a / "metrics.json")["dtype"])


def test_robustness_replays_from_its_command(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    argv = [
        "robustness",
        *SHORT,
        "--samples",
        "3",
        "--mechanisms",
        "mit",
        "--perturb",
        "mass=±20%",
        "--perturb",
        "c1=uniform:0:1",
        "--seed",
        "5",
        "--bound",
        "2.5",
        "--quiet",
        "--out",
        str(a),
    ]
    assert main(argv) == 0
    assert main(["rerun", str(a), "--out", str(b)]) == 0
    _same_outputs(a, b, ["report.json", "report.md", "results.csv", "config.toml", "command.json"])
    assert _json(b / "report.json")["seed"] == 5
    _all_provenance(a, _json(a / "manifest.json")["dtype"])


def test_sensitivity_replays_from_its_command(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    argv = [
        "sensitivity",
        "--set",
        "sim.duration=0.3",
        "--samples",
        "2",
        "--mechanisms",
        "mit",
        "--params",
        "adapt.gamma_p,adapt.gamma_d",
        "--quiet",
        "--out",
        str(a),
    ]
    assert main(argv) == 0
    assert main(["rerun", str(a), "--out", str(b)]) == 0
    _same_outputs(a, b, ["sensitivity.json", "sensitivity.md", "config.toml", "command.json"])
    _all_provenance(a, _json(a / "sensitivity.json")["dtype"])


def test_rerun_of_a_directory_without_a_record(tmp_path, capsys):
    assert main(["rerun", str(tmp_path), "--out", str(tmp_path / "x")]) == 2
    assert "command.json" in capsys.readouterr().err


# ------------------------------------------------------------- Result.config


def test_result_carries_its_config():
    cfg = qj.paper("mit").set("sim.duration", 0.01)
    r = qj.simulate(cfg, log=False)
    assert r.config is cfg and qj.simulate(cfg, log=True).config is cfg
    gammas = jnp.asarray([1e4, 3e4, 1e5])
    rb = jax.vmap(lambda g: qj.simulate(cfg.set("adapt.gamma_p", g), log=False))(gammas)
    assert rb.config.adapt.gamma_p.shape == (3, 3) and np.allclose(rb.config.adapt.gamma_p[:, 0], gammas)
    one = qj.simulate(cfg.set("adapt.gamma_p", 3e4), log=False)  # a vmap lane agrees with a single run
    np.testing.assert_allclose(np.asarray(rb.metrics.l2_e)[1], np.asarray(one.metrics.l2_e), rtol=1e-12)


# --------------------------------------------------- a trajectory that is code


def _custom_config():
    fn = lambda t: (jnp.stack([2.0 * jnp.cos(0.5 * t), 2.0 * jnp.sin(0.5 * t), 1.0 + 0.0 * t]), 0.0 * t)  # noqa: E731
    return qj.paper("mit").set("sim.duration", 0.05).replace(trajectory=qj.Custom(fn))


def _refuses(call):
    with pytest.raises(qj.ConfigError) as err:
        call()
    text = str(err.value)
    assert err.value.key == "trajectory" and "\n" not in text and "Python function" in text, text


def test_custom_trajectory_refused_where_saved_and_run_elsewhere(tmp_path):
    cfg = _custom_config()
    spec = qj.SweepSpec((qj.SweepParam("adapt.gamma_p", values=(2e4, 4e4)),), mechanisms=("mit",))
    assert np.isfinite(np.asarray(qj.simulate(cfg, log=False).metrics.l2_e)).all()
    res = qj.sweep(cfg, spec, progress=False)  # no output directory: nothing to write
    assert list(res.column("status")) == ["ok", "ok"]
    _refuses(lambda: qj.config_to_toml(cfg))
    _refuses(lambda: qj.config.config_to_dict(cfg))
    _refuses(lambda: qj.sweep(cfg, spec, tmp_path / "sw", progress=False))
    _refuses(
        lambda: qj.robustness(
            cfg, [qj.studies.parse_perturbation("ix=±10%")], 2, mechanisms=["mit"], out=tmp_path / "rb", progress=False
        )
    )
    assert not (tmp_path / "sw").exists() and not (tmp_path / "rb").exists()
