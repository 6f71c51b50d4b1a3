"""Every JSON file quadjax writes is strict JSON (no NaN/Infinity tokens): non-finite
numbers are ``null`` (``fail_time: null`` = never diverged)."""

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest

from quadjax.cli._cli import main
from quadjax.config._jsonio import dumps_strict, to_strict


def _reject(token):
    raise ValueError(f"non-standard JSON constant {token}")


def strict_loads(text: str):
    return json.loads(text, parse_constant=_reject)


def test_strict_parser_rejects_what_json_dumps_writes_by_default():
    with pytest.raises(ValueError, match="Infinity"):
        strict_loads(json.dumps({"fail_time": math.inf}))


def test_dumps_strict_turns_non_finite_into_null():
    obj = {
        "fail_time": math.inf,
        "a": [1.0, -math.inf, float("nan")],
        "n": np.float32(np.nan),
        "i": np.int64(3),
        "b": np.bool_(True),
        "arr": np.array([1.5, np.inf]),
        "j": jnp.asarray([2.0, jnp.nan]),
        "t": (1, "x"),
        "s": "inf",
        "z": np.float64(0.25),
        4: None,
    }
    back = strict_loads(dumps_strict(obj))
    assert back == {
        "fail_time": None,
        "a": [1.0, None, None],
        "n": None,
        "i": 3,
        "b": True,
        "arr": [1.5, None],
        "j": [2.0, None],
        "t": [1, "x"],
        "s": "inf",
        "z": 0.25,
        "4": None,
    }
    assert type(back["i"]) is int and back["b"] is True
    assert to_strict(np.float64(2.5)) == 2.5 and type(to_strict(np.float64(2.5))) is float


SHORT = ["--set", "sim.duration=0.4", "--set", "sim.log_every=10"]


def _all_json(root) -> dict:
    files = sorted(root.rglob("*.json"))
    assert files, f"no JSON written under {root}"
    return {p.relative_to(root).as_posix(): strict_loads(p.read_text()) for p in files}


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    """Each command's output directory, run once with tiny horizons."""
    base = tmp_path_factory.mktemp("cli")
    spec = base / "sweep.toml"
    spec.write_text(
        'preset = "paper"\nmechanisms = ["mit_hosm"]\n[set]\n"sim.duration" = 1.5\n'
        '[params."mechanism.alpha_p"]\nvalues = [0.005, 50.0]\n'
    )  # α = 50 diverges
    runs = {
        "simulate": ["simulate", *SHORT, "--no-plots"],
        "paper": ["paper", "--set", "sim.duration=1", "--set", "sim.log_every=20"],
        "sweep": ["sweep", str(spec), "--quiet"],
        "tune": ["tune", *SHORT, "--mechanism", "mit", "--params", "gamma", "--steps", "2"],
        "robustness": [
            "robustness",
            *SHORT,
            "--samples",
            "4",
            "--perturb",
            "ix=±10%",
            "--mechanisms",
            "mit,mit_hosm",
            "--quiet",
        ],
    }
    out = {}
    for name, argv in runs.items():
        d = base / name
        assert main([*argv, "--out", str(d)]) == 0, name
        out[name] = d
    return out


@pytest.mark.parametrize(
    "command, expected",
    [
        ("simulate", ["metrics.json"]),
        ("paper", ["tables.json"]),
        ("sweep", ["manifest.json"]),
        ("tune", ["history.json", "metrics.json"]),
        ("robustness", ["manifest.json", "report.json"]),
    ],
)
def test_every_json_the_cli_writes_is_strict(outputs, command, expected):
    docs = _all_json(outputs[command])
    for name in expected:
        assert name in docs, (command, sorted(docs))


def test_never_diverged_is_null_fail_time(outputs):
    m = strict_loads((outputs["simulate"] / "metrics.json").read_text())
    assert m["fail_time"] is None and m["status"] == "ok" and m["fail_reason"] == "none"
    assert all(isinstance(v, float) for v in m["l2_e"].values())
    tables = strict_loads((outputs["paper"] / "tables.json").read_text())
    assert all(r["fail_time"] is None for r in tables["ours"].values())
    tuned = strict_loads((outputs["tune"] / "metrics.json").read_text())
    assert tuned["before"]["fail_time"] is None and tuned["after"]["status"] == "ok"


def test_robustness_worst_cases_are_strict(outputs):
    rep = strict_loads((outputs["robustness"] / "report.json").read_text())
    for s in rep["summary"].values():
        for w in s["worst"]:
            assert w["fail_time"] is None or w["fail_time"] > 0
