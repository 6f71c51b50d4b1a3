"""The command line, run in a temporary directory."""

import json
import subprocess
import sys

import numpy as np
import pytest

from quadjax._cli import main

SHORT = ["--set", "sim.duration=0.6", "--set", "sim.log_every=5"]


def test_simulate_writes_everything(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", *SHORT, "--mechanism", "mit_sm", "--out", str(out)]) == 0
    for name in ("run.npz", "metrics.json", "config.toml", "tracking.png", "top_view.png", "angles.png", "control.png", "gains.png"):
        assert (out / name).is_file(), name
    data = np.load(out / "run.npz")
    for name in ("time", "position", "position_desired", "angles", "angles_command", "angles_reference", "u", "kp", "kd", "sigma", "cost"):
        assert name in data.files, name
    assert "rotor_speeds" not in data.files  # reduced model
    n = data["time"].shape[0]
    assert n == 600 // 5 and data["angles"].shape == (n, 3)
    np.testing.assert_allclose(data["time"][1] - data["time"][0], 5e-3)
    m = json.loads((out / "metrics.json").read_text())
    assert m["mechanism"] == "mit_sm" and m["ok"] is True
    assert all(np.isfinite(v) for v in m["l2_e"].values())
    # the paper-unit γ1 reported is the normalised rate over C2²
    assert m["gamma1_paper_units"]["pitch"] == pytest.approx(5e4 / (0.24 * 54.2e-6 / 8.1e-3) ** 2)


def test_resolved_config_reproduces_run(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["simulate", *SHORT, "--set", "quad.c1=0.3", "--model", "full", "--out", str(a), "--no-plots"]) == 0
    assert main(["simulate", str(a / "config.toml"), "--out", str(b), "--no-plots"]) == 0
    ma, mb = (json.loads((d / "metrics.json").read_text()) for d in (a, b))
    for key in ("l2_e", "l2_ec", "l2_u", "pos_rms"):
        assert ma[key] == mb[key]
    assert "rotor_speeds" in np.load(a / "run.npz").files


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--set", "quad.mass=0"],
        ["simulate", "--set", "sim.dt=-1"],
        ["simulate", "--set", "quad.nope=1"],
        ["simulate", "--set", "adapt.mechanism=pid"],
        ["simulate", "--set", "trajectory.kind=spiral"],
        ["simulate", "--set", "reference.omega_n=nan"],
        ["paper", "--set", "reference.zeta=0"],
    ],
)
def test_bad_input_writes_nothing(tmp_path, capsys, argv):
    out = tmp_path / "out"
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("quadjax: error: ") and argv[-1].split("=")[0] in err
    assert not out.exists()


def test_console_script_exit_code(tmp_path):
    p = subprocess.run(
        [sys.executable, "-m", "quadjax._cli", "simulate", "--set", "sim.duration=0", "--out", str(tmp_path / "x")],
        capture_output=True, text=True, timeout=120,
    )
    assert p.returncode == 2
    assert "sim.duration = 0" in p.stderr and "> 0" in p.stderr
    assert not (tmp_path / "x").exists()


def test_paper_job(tmp_path, capsys):
    out = tmp_path / "paper"
    assert main(["paper", "--set", "sim.duration=1.0", "--set", "sim.log_every=20", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    import re

    assert len(re.findall(r"^\[\d/4\] MIT", text, flags=re.M)) == 4  # one progress line per mechanism
    assert "ordering claims" in text
    tables = json.loads((out / "tables.json").read_text())
    assert set(tables["ours"]) == {"mit", "mit_sm", "mit_twisting", "mit_hosm"}
    for r in tables["ours"].values():
        for idx in ("l2_e", "l2_ec", "l2_u"):
            assert all(np.isfinite(v) for v in r[idx].values())
    assert len(tables["claims"]) == 8 and all(isinstance(c["holds"], bool) for c in tables["claims"])
    md = (out / "tables.md").read_text()
    assert "Table 1: pitch" in md and "Table 3: yaw" in md and "0.5452" in md
    figs = sorted(p.name for p in out.glob("fig*.png"))
    assert len(figs) == 23 and figs[0].startswith("fig04") and figs[-1].startswith("fig26")


def test_config_command_prints_toml(capsys):
    assert main(["config", "--set", "quad.mass=1.5"]) == 0
    import tomllib

    d = tomllib.loads(capsys.readouterr().out)
    assert d["quad"]["mass"] == 1.5 and d["trajectory"]["kind"] == "circle"


def test_paper_tuned_preset_reproduces_the_orderings():
    """docs/reproduction.md: under the paper-tuned preset all eight ordering claims hold
    in the exact 40 s run (float64 here; the study checked float32 and float64)."""
    import quadjax as qj

    results, _ = qj.run_paper(qj.paper_tuned())
    claims = qj.ordering_claims(results)
    assert len(claims) == 8
    assert all(c["holds"] for c in claims), [c["id"] for c in claims if not c["holds"]]
