"""The command line, run in a temporary directory."""

import json
import re
import subprocess
import sys
import tomllib
from typing import Any

import numpy as np
import pytest

import quadjax as qj
from quadjax.cli._cli import main
from quadjax.core._fields import leaf, pytree_dataclass  # a test-only mechanism needs the field helpers

SHORT = ["--set", "sim.duration=0.6", "--set", "sim.log_every=5"]


def test_simulate_writes_everything(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", *SHORT, "--mechanism", "mit_sm", "--out", str(out)]) == 0
    for name in (
        "run.npz",
        "metrics.json",
        "config.toml",
        "tracking.png",
        "top_view.png",
        "angles.png",
        "control.png",
        "gains.png",
    ):
        assert (out / name).is_file(), name
    data = np.load(out / "run.npz")
    for name in (
        "time",
        "position",
        "position_desired",
        "angles",
        "angles_command",
        "angles_reference",
        "u",
        "kp",
        "kd",
        "sigma",
        "cost",
    ):
        assert name in data.files, name
    assert "rotor_speeds" not in data.files  # reduced model
    n = data["time"].shape[0]
    assert n == 600 // 5 and data["angles"].shape == (n, 3)
    np.testing.assert_allclose(data["time"][1] - data["time"][0], 5e-3)
    m = json.loads((out / "metrics.json").read_text())
    assert m["mechanism"] == "mit_sm" and m["model"] == "reduced" and m["ok"] is True
    assert all(np.isfinite(v) for v in m["l2_e"].values())
    # the paper-unit γ1 reported is the normalised rate over C2²
    assert m["gamma1_paper_units"]["pitch"] == pytest.approx(5e4 / (0.24 * 54.2e-6 / 8.1e-3) ** 2)
    # the indices are those of the library run of the same config
    ref = qj.simulate(qj.load_config(out / "config.toml")).metrics
    np.testing.assert_array_equal([m["l2_e"][a] for a in ("roll", "pitch", "yaw")], np.asarray(ref.l2_e))
    assert capsys.readouterr().err == ""


def test_resolved_config_reproduces_run(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["simulate", *SHORT, "--set", "quad.c1=0.3", "--model", "full", "--out", str(a), "--no-plots"]) == 0
    assert main(["simulate", str(a / "config.toml"), "--out", str(b), "--no-plots"]) == 0
    ma, mb = (json.loads((d / "metrics.json").read_text()) for d in (a, b))
    assert ma["model"] == "full"
    for key in ("l2_e", "l2_ec", "l2_u", "pos_rms"):
        assert ma[key] == mb[key]
    assert "rotor_speeds" in np.load(a / "run.npz").files


def test_mechanism_option_goes_before_set(tmp_path):
    """``--mechanism`` selects first, so ``--set mechanism.*`` sets that mechanism's numbers."""
    out = tmp_path / "o"
    argv = [
        "simulate",
        *SHORT,
        "--mechanism",
        "mit_sm",
        "--set",
        "mechanism.beta_p=0.01",
        "--set",
        "mechanism.beta_v=[0.01, 0.02, 0.03]",
    ]
    assert main([*argv, "--out", str(out), "--no-plots"]) == 0
    d = tomllib.loads((out / "config.toml").read_text())
    assert d["mechanism"]["kind"] == "mit_sm"
    assert d["mechanism"]["beta_p"] == [0.01] * 3 and d["mechanism"]["beta_v"] == [0.01, 0.02, 0.03]


def test_old_keys_warn_once_each(capsys):
    argv = ["config", "--set", "adapt.mechanism=mit_sm", "--set", "sm.beta_p=0.02", "--set", "sim.integrator=rk4"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert lines and all(line.startswith("quadjax: warning: ") for line in lines), lines
    assert len(lines) == len(set(lines))
    text = " ".join(lines)
    for words in (
        "adapt.mechanism is now mechanism",
        "sm.beta_p is now mechanism.beta_p",
        "sim.integrator is now integrator",
    ):
        assert words in text, text
    d = tomllib.loads(captured.out)
    assert d["mechanism"] == {"kind": "mit_sm", "beta_p": [0.02] * 3, "beta_v": [0.005] * 3}
    assert d["integrator"]["kind"] == "rk4"


@pytest.mark.parametrize(
    "argv,named",
    [
        (["simulate", "--set", "quad.mass=0"], "quad.mass"),
        (["simulate", "--set", "sim.dt=-1"], "sim.dt"),
        (["simulate", "--set", "quad.nope=1"], "quad.nope"),
        (["simulate", "--set", "mechanism=pid"], "mechanism"),
        (["simulate", "--mechanism", "pid"], "--mechanism"),
        (["simulate", "--model", "quadratic"], "--model"),
        (["simulate", "--mechanism", "mit_sm", "--set", "mechanism.alpha_p=0.01"], "mechanism.alpha_p"),
        (["simulate", "--set", "trajectory.kind=spiral"], "trajectory.kind"),
        (["simulate", "--set", "reference.omega_n=nan"], "reference.omega_n"),
        (["paper", "--set", "reference.zeta=0"], "reference.zeta"),
        (["paper", "--model", "quadratic"], "--model"),
        (["paper", "--preset", "nope"], "preset"),
        (["tune", "--mechanism", "pid", "--params", "gamma"], "--mechanism"),
        (["robustness", "--mechanisms", "mit,pid", "--samples", "2"], "--mechanisms"),
        (["robustness", "--disturbance", "tornado", "--samples", "2"], "--disturbance"),
    ],
)
def test_bad_input_writes_nothing(tmp_path, capsys, argv, named):
    out = tmp_path / "out"
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"quadjax: error: {named} = "), err
    assert err.count("\n") == 1  # one line
    assert not out.exists()


def test_console_script_exit_code(tmp_path):
    p = subprocess.run(
        [sys.executable, "-m", "quadjax.cli._cli", "simulate", "--set", "sim.duration=0", "--out", str(tmp_path / "x")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2
    assert "sim.duration = 0" in p.stderr and "> 0" in p.stderr
    assert not (tmp_path / "x").exists()


@pytree_dataclass
class Toy:
    """A mechanism defined only here: the plain MIT rule with a gain on the signal."""

    name = "toy_cli"
    label = "Toy"
    gain: Any = leaf(0.5, "gain on e", "-", shape=(3,), check="positive")

    def init(self, zeros):
        return ()

    def update(self, state, sigma, e, dt, smoothing):
        return (self.gain * e, self.gain * e), state


@pytest.fixture
def toy():
    qj.register("mechanism", Toy)
    yield Toy
    qj.unregister("mechanism", Toy.name)


def test_registered_mechanism_is_accepted(tmp_path, toy, capsys):
    out = tmp_path / "toy"
    assert (
        main(
            [
                "simulate",
                *SHORT,
                "--mechanism",
                "toy_cli",
                "--set",
                "mechanism.gain=0.25",
                "--out",
                str(out),
                "--no-plots",
            ]
        )
        == 0
    )
    m = json.loads((out / "metrics.json").read_text())
    assert m["mechanism"] == "toy_cli" and m["ok"] is True
    d = tomllib.loads((out / "config.toml").read_text())
    assert d["mechanism"] == {"kind": "toy_cli", "gain": [0.25] * 3}
    # the numbers are those of the toy run, not of the default mechanism
    ref = qj.simulate(
        qj.paper().set("mechanism", Toy(gain=np.full(3, 0.25))).set("sim.duration", 0.6).set("sim.log_every", 5)
    ).metrics
    np.testing.assert_array_equal([m["l2_e"][a] for a in ("roll", "pitch", "yaw")], np.asarray(ref.l2_e))
    assert main(["simulate", *SHORT, "--mechanism", "toy_cli", "--out", str(tmp_path / "x"), "--no-plots"]) == 0


def test_paper_job(tmp_path, capsys):
    """The paper job under the tuned preset: each mechanism runs with its own tuned
    numbers; a 0.1.0 key is translated with one warning, however many configs use it."""
    out = tmp_path / "paper"
    argv = [
        "paper",
        "--preset",
        "paper-tuned",
        "--set",
        "sim.duration=1.0",
        "--set",
        "sim.log_every=20",
        "--set",
        "sim.integrator=euler",
    ]
    assert main([*argv, "--out", str(out)]) == 0
    captured = capsys.readouterr()
    text = captured.out
    assert len(re.findall(r"^\[\d/4\] MIT", text, flags=re.M)) == 4  # one progress line per mechanism
    assert "ordering claims" in text
    assert [line for line in captured.err.splitlines() if line.startswith("quadjax: warning:")] == [
        "quadjax: warning: quadjax 0.1.0 keys: sim.integrator is now integrator"
    ]
    tables = json.loads((out / "tables.json").read_text())
    assert set(tables["ours"]) == {"mit", "mit_sm", "mit_twisting", "mit_hosm"}
    for r in tables["ours"].values():
        for idx in ("l2_e", "l2_ec", "l2_u"):
            assert all(np.isfinite(v) for v in r[idx].values())
    assert len(tables["claims"]) == 8 and all(isinstance(c["holds"], bool) for c in tables["claims"][:6])
    # in 1 s no mechanism stays within 0.05 m: the convergence claims are undecided, not ties at the horizon
    assert [(c["holds"], c["why"]) for c in tables["claims"][6:]] == [
        (None, "no mechanism converges within the horizon")
    ] * 2
    for mech in ("mit_sm", "mit_twisting", "mit_hosm"):  # each mechanism's own tuned numbers
        written = tables["configs"][mech]["mechanism"]
        for key, value in qj.config.PAPER_TUNED[mech].items():
            assert written[key.split(".", 1)[1]] == value, (mech, key)
        again = qj.load_config(out / f"config_{mech}.toml")
        assert again.get("mechanism.kind") == mech
    assert tables["configs"]["mit_hosm"]["adapt"]["k_theta"] == [qj.config.PAPER_TUNED["common"]["adapt.k_theta"]] * 3
    md = (out / "tables.md").read_text()
    assert "Table 1: pitch" in md and "Table 3: yaw" in md and "0.5452" in md
    assert md.count("| MIT-SM |") == 5  # three angle tables, the position table and the other indices
    figs = sorted(p.name for p in out.glob("fig*.png"))
    assert len(figs) == 23 and figs[0].startswith("fig04") and figs[-1].startswith("fig26")
    assert sorted(p.name for p in out.glob("run_*.npz")) == [f"run_{m}.npz" for m in sorted(tables["ours"])]


def test_config_command_prints_toml(capsys):
    assert main(["config", "--set", "quad.mass=1.5"]) == 0
    d = tomllib.loads(capsys.readouterr().out)
    assert d["quad"]["mass"] == 1.5 and d["trajectory"]["kind"] == "circle" and d["mechanism"]["kind"] == "mit_hosm"
    assert "plant" not in d  # the plant followed the nominal vehicle


def test_paper_tuned_preset_reproduces_the_orderings():
    """docs/reproduction.md: under the paper-tuned preset all eight ordering claims hold
    in the exact 40 s run (float64 here; the study checked float32 and float64)."""
    results, _ = qj.run_paper(qj.config.load_paper_configs(preset="paper-tuned"))
    claims = qj.studies.ordering_claims(results)
    assert len(claims) == 8
    assert all(c["holds"] for c in claims), [c["id"] for c in claims if not c["holds"]]
