"""The edges of the config: one angle unit, bad-input messages that name only what the
user gave, surprises refused loudly (an upward smoothing schedule, ``samples`` with a
grid, a horizon that is not a whole number of steps) and the pre-flight memory estimate
(a run whose logs would exceed the budget is refused before anything is compiled).

Command-line cases run in-process through ``quadjax.cli._cli.main`` from inside the test's
temporary directory; a spy on the jitted simulation entry point sees any run started.
"""

import dataclasses
import math
import shlex

import numpy as np
import pytest

import quadjax as qj
import quadjax.core._simulate as simulate_module  # the spy needs the jitted entry point: no public name
from quadjax.cli._cli import main
from quadjax.core._registry import FAMILIES

SHORT = ["--set", "sim.duration=0.05"]
ZETA = '[params."reference.zeta"]\nlow = 0.5\nhigh = 1.0\nnum = 2\n'


def spec(top: str = "", params: str = ZETA) -> str:
    return f'{top}\n[set]\n"sim.duration" = 0.05\n{params}'


@pytest.fixture
def runs(monkeypatch):
    """Every simulation started (a spy on the jitted entry point)."""
    started = []
    real = simulate_module._run_jit

    def spy(*a, **k):
        started.append(1)
        return real(*a, **k)

    monkeypatch.setattr(simulate_module, "_run_jit", spy)
    return started


def cli(text: str, tmp_path, monkeypatch, capsys, files=None):
    """Run ``quadjax TEXT`` in ``tmp_path`` (``{out}`` filled in): (status, error lines, stderr)."""
    for name, content in (files or {}).items():
        (tmp_path / name).write_text(content)
    monkeypatch.chdir(tmp_path)
    status = main([a.replace("{out}", str(tmp_path / "out")) for a in shlex.split(text)])
    err = capsys.readouterr().err
    return status, [line for line in err.splitlines() if line.startswith("quadjax: error: ")], err


# --------------------------------------------------------------------- one angle unit


def _records(obj, prefix=""):
    """(key, field) of every field of ``obj`` and of the records inside it."""
    for f in dataclasses.fields(obj):
        yield prefix + f.name, f
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v) and f.metadata.get("kind") != "choice":
            yield from _records(v, f"{prefix}{f.name}.")


def test_every_angle_of_a_config_is_in_radians():
    """No field of the config or of any registered variant is in degrees."""
    objs = [("", qj.paper())] + [(f"{fam}.", cls()) for fam, table in FAMILIES.items() for cls in table.values()]
    units = {key: f.metadata.get("unit", "-") for prefix, obj in objs for key, f in _records(obj, prefix)}
    assert units["init.angles"] == "rad" and units["sim.tilt_limit"] == "rad"
    assert not [k for k, u in units.items() if "deg" in u or "°" in u]
    assert math.isclose(float(qj.paper().sim.tilt_limit), math.radians(80.0), rel_tol=1e-15)


def test_the_0_2_key_is_translated_with_a_warning_giving_the_new_value(tmp_path):
    with pytest.warns(
        qj.QuadjaxDeprecationWarning, match=r"sim\.angle_limit = 30 \[deg\] is now sim\.tilt_limit = 0\.523599 \[rad\]"
    ):
        cfg = qj.paper().set("sim.angle_limit", 30)
    assert float(cfg.sim.tilt_limit) == math.radians(30.0)
    (tmp_path / "old.toml").write_text("[sim]\nangle_limit = 45.0\n")  # a config file written by 0.2
    with pytest.warns(qj.QuadjaxDeprecationWarning, match="sim.tilt_limit"):
        assert float(qj.load_config(tmp_path / "old.toml").sim.tilt_limit) == math.radians(45.0)
    with pytest.raises(qj.ConfigError, match=r"^sim\.angle_limit = -1: .*sim\.tilt_limit"):
        qj.paper().set("sim.angle_limit", -1)
    assert "angle_limit" not in qj.config_to_toml(cfg) and "tilt_limit = 0.5235987755982988" in qj.config_to_toml(cfg)


@pytest.fixture(scope="module")
def healthy():
    """A short run's largest |roll|, |pitch| [deg] (no divergence)."""
    m = qj.simulate(qj.paper().set("sim.duration", 0.5), log=False).metrics
    assert bool(m.ok)
    return float(m.max_angle)


@pytest.mark.parametrize("factor,diverges", [(0.98, True), (1.02, False)])
def test_the_divergence_test_reads_the_limit_in_radians(healthy, factor, diverges):
    """A limit just below the run's largest tilt (given in rad) marks it diverged (angle);
    just above, it does not: the metrics read sim.tilt_limit in the config's unit."""
    cfg = qj.paper().set("sim.duration", 0.5).set("sim.tilt_limit", math.radians(healthy * factor))
    m = qj.simulate(cfg, log=False).metrics
    assert bool(m.ok) is not diverges
    if diverges:
        assert qj.core.FAIL_REASONS[int(m.fail_reason)] == "angle"


@pytest.mark.parametrize(
    "text,named",
    [
        ("sweep s.toml --out {out} --quiet", "params.sim.angle_limit"),
        ("robustness --samples 2 --perturb sim.angle_limit=uniform:10:20 --out {out}", "sim.angle_limit"),
        ("tune --params sim.angle_limit --out {out}", "--params"),
    ],
)
def test_the_0_2_key_is_refused_where_its_values_would_be_read_in_degrees(
    text, named, tmp_path, monkeypatch, capsys, runs
):
    files = {"s.toml": spec(params='[params."sim.angle_limit"]\nvalues = [30.0, 80.0]\n')}
    status, errors, err = cli(text + " " + " ".join(SHORT), tmp_path, monkeypatch, capsys, files)
    assert status == 2 and len(errors) == 1, err
    assert errors[0].startswith(f"quadjax: error: {named}") and "sim.tilt_limit [rad]" in errors[0], errors[0]
    assert not runs and not (tmp_path / "out").exists()


def test_the_cli_translates_the_0_2_key_with_a_warning(tmp_path, monkeypatch, capsys):
    status, errors, err = cli("config --set sim.angle_limit=1.4", tmp_path, monkeypatch, capsys)
    assert status == 0, err
    assert (
        "quadjax: warning: quadjax 0.2 key: sim.angle_limit = 1.4 [deg] is now sim.tilt_limit = 0.0244346 [rad]" in err
    )


# ------------------------------------------------- messages name what the user gave

NO_VALUE_CASES = [  # (command, files, the key the line starts with, what the user gave, if anything)
    ("simulate --no-plots --out {out} --set quad..mass=1", None, "quad..mass = 1:", None),
    ("simulate --no-plots --out {out} --set QUAD.MASS=2", None, "QUAD.MASS = 2:", None),
    ("simulate --no-plots --out {out} --set reference.zeta[-1]=1", None, "reference.zeta[-1] = 1:", None),
    ("simulate --no-plots --out {out} --set foo", None, "foo:", None),
    ("tune --params quad.nope --out {out}", None, "quad.nope:", None),
    ("tune --params reference.zeta[7] --out {out}", None, "reference.zeta[7]:", None),
    ("tune --params mechanism.beta_p --out {out}", None, "mechanism.beta_p:", None),
    ("robustness --samples 2 --out {out} --perturb nope=±20%", None, "nope:", None),
    ("robustness --samples 2 --out {out} --perturb quad.nope=±20%", None, "quad.nope:", None),
    ("robustness --samples 2 --out {out} --perturb sim.dt=±20%", None, "sim.dt:", None),
    (
        "robustness --samples 2 --out {out} --perturb disturbance.force[0]=uniform:0:2",
        None,
        "disturbance.force[0]:",
        None,
    ),
    ("sweep s.toml --out {out} --set foo", {"s.toml": spec()}, "foo:", None),
    (
        "sweep s.toml --out {out}",
        {
            "s.toml": spec(
                'mechanisms = ["mit", "mit_hosm"]', '[params."mechanism.alpha_p"]\nlow = 0.1\nhigh = 1.0\nnum = 2\n'
            )
        },
        "mechanism.alpha_p:",
        None,
    ),
    (
        "sweep s.toml --out {out}",
        {"s.toml": spec(params=ZETA.replace("num = 2\n", ""))},
        "params.reference.zeta.num:",
        None,
    ),
    (
        "sweep s.toml --out {out}",
        {"s.toml": spec(params='[params."reference.zeta"]\nhigh = 1.0\nnum = 2\n')},
        "params.reference.zeta:",
        None,
    ),
    (
        "sweep s.toml --out {out}",
        {"s.toml": spec(params='[params."reference.nope"]\nlow = 0.1\nhigh = 1.0\nnum = 2\n')},
        "reference.nope:",
        None,
    ),
    (
        "sweep s.toml --out {out}",
        {"s.toml": spec(params='[params."sim.dt"]\nlow = 0.1\nhigh = 1.0\nnum = 2\n')},
        "sim.dt:",
        None,
    ),
    (
        "sweep s.toml --out {out}",
        {"s.toml": spec(params='[params."reference.zeta[5]"]\nlow = 0.1\nhigh = 1.0\nnum = 2\n')},
        "reference.zeta[5]:",
        None,
    ),
    (
        "sweep s.toml --out {out}",
        {
            "s.toml": spec(
                params='[params."adapt.gamma_p"]\nlow = 1.0\nhigh = 2.0\nnum = 2\n'
                '[params."adapt.gamma_p[1]"]\nlow = 1.0\nhigh = 2.0\nnum = 2\n'
            )
        },
        "params.adapt.gamma_p[1]:",
        None,
    ),
]


@pytest.mark.parametrize(
    "text,files,starts,_", NO_VALUE_CASES, ids=[f"{c[0].split()[0]}-{c[2]}" for c in NO_VALUE_CASES]
)
def test_a_message_names_no_value_the_user_did_not_give(text, files, starts, _, tmp_path, monkeypatch, capsys, runs):
    status, errors, err = cli(text, tmp_path, monkeypatch, capsys, files)
    assert status == 2 and len(errors) == 1, err
    assert errors[0].startswith(f"quadjax: error: {starts} "), errors[0]
    assert "None" not in errors[0], errors[0]
    assert not runs and not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "call,starts",
    [
        (lambda c: c.get("Adapt.k_theta"), "Adapt.k_theta: keys look like"),
        (lambda c: c.get("quad.nope"), "quad.nope: unknown key"),
        (lambda c: c.set("quad..mass", 2.0), "quad..mass = 2.0: keys look like"),
        (
            lambda c: qj.sweep(
                c,
                qj.SweepSpec(
                    (qj.SweepParam("adapt.gamma_p", values=(1.0,)), qj.SweepParam("adapt.gamma_p[1]", values=(1.0,)))
                ),
                progress=False,
            ),
            "params.adapt.gamma_p[1]: overlaps",
        ),
    ],
)
def test_python_messages_name_no_value_the_user_did_not_give(call, starts):
    with pytest.raises(qj.ConfigError) as info:
        call(qj.paper().set("sim.duration", 0.05))
    assert str(info.value).startswith(starts) and "None" not in str(info.value), str(info.value)


# ----------------------------------------------------------- surprises refused loudly


def test_an_upward_smoothing_schedule_is_refused(tmp_path, monkeypatch, capsys, runs):
    status, errors, err = cli(
        "tune --params gamma --steps 1 --smoothing 1e-4:1e-2 --out {out} " + " ".join(SHORT),
        tmp_path,
        monkeypatch,
        capsys,
    )
    assert status == 2 and len(errors) == 1, err
    assert errors[0].startswith("quadjax: error: --smoothing = '1e-4:1e-2': anneals ε upward"), errors[0]
    assert not runs and not (tmp_path / "out").exists()
    with pytest.raises(qj.ConfigError, match=r"^smoothing = \(0\.0001, 0\.01\): anneals"):
        qj.tune(qj.paper().set("sim.duration", 0.05), ["gamma"], steps=1, smoothing=(1e-4, 1e-2), progress=False)
    assert not runs


def test_samples_with_a_grid_design_is_refused(tmp_path, monkeypatch, capsys, runs):
    status, errors, err = cli(
        "sweep s.toml --out {out} --quiet", tmp_path, monkeypatch, capsys, {"s.toml": spec("samples = 8")}
    )
    assert status == 2 and len(errors) == 1, err
    assert errors[0].startswith("quadjax: error: samples = 8: is not used by design = 'grid'"), errors[0]
    assert not runs and not (tmp_path / "out").exists()
    with pytest.raises(qj.ConfigError, match="^samples = 3: "):
        qj.sweep(
            qj.paper().set("sim.duration", 0.05),
            qj.SweepSpec((qj.SweepParam("reference.zeta", values=(0.7,)),), samples=3),
            progress=False,
        )


@pytest.mark.parametrize(
    "dt,duration,near",
    [
        (1e-3, 0.0125, "0.012 or 0.013"),
        (1e-3, 2.0005, "2 or 2.001"),
        (0.003, 40.0, "39.999 or 40.002"),
        (0.4, 1.0, "0.8 or 1.2"),
    ],
)
def test_a_horizon_that_is_not_a_whole_number_of_steps_is_refused(dt, duration, near, runs):
    cfg = qj.paper().set("sim.dt", dt).set("sim.log_every", 1).set("sim.duration", duration)
    with pytest.raises(qj.ConfigError, match=r"^sim\.duration = ") as info:
        qj.simulate(cfg)
    assert f"nearest valid durations: {near}" in str(info.value), str(info.value)
    assert not runs
    for ok in (0.3, 0.013, 0.05):  # T/dt off a whole number by floating-point rounding only: accepted
        qj.config.validate(
            qj.paper().set("sim.dt", 1e-3 if ok != 0.3 else 0.1).set("sim.log_every", 1).set("sim.duration", ok)
        )


def test_the_cli_refuses_a_horizon_that_is_not_a_whole_number_of_steps(tmp_path, monkeypatch, capsys, runs):
    status, errors, err = cli(
        "simulate --no-plots --out {out} --set sim.duration=0.0125 --set sim.log_every=1", tmp_path, monkeypatch, capsys
    )
    assert status == 2 and len(errors) == 1, err
    assert errors[0].startswith("quadjax: error: sim.duration = 0.0125: is 12.5 steps of sim.dt = 0.001"), errors[0]
    assert "0.012 or 0.013" in errors[0] and not runs


# --------------------------------------------------------------- pre-flight estimate


@pytest.fixture(scope="module")
def logged():
    """The 0.5 s paper run with its log (float64: 50 samples of 35 numbers, 14000 B)."""
    return qj.simulate(qj.paper().set("sim.duration", 0.5), memory_budget="1G")


def test_the_log_estimate_is_the_log_that_is_kept(logged):
    """The estimate (from the Record's structure) equals the bytes of a real run's log."""
    from quadjax.config._memory import log_bytes

    cfg = qj.paper().set("sim.duration", 0.5)
    assert log_bytes(cfg, np.float64) == sum(np.asarray(x).nbytes for x in logged.log) == 14000
    assert log_bytes(cfg, np.float32) == 7000
    full = qj.paper("mit_sm").set("model", "full").set("sim.duration", 0.5).set("sim.log_every", 1)
    assert log_bytes(full, np.float64) == 10 * 14000  # every step logged, the same Record (rotor speeds included)


def test_a_logged_run_over_the_budget_is_refused_before_compiling(logged, healthy, runs, monkeypatch):
    cfg = qj.paper().set("sim.duration", 0.5)
    with pytest.raises(qj.ConfigError) as info:
        qj.simulate(cfg, memory_budget=8000)
    msg = str(info.value)
    assert msg.startswith(
        "sim.duration = 0.5: a logged run of 500 steps keeps 50 samples x 280 B = 13.7 KiB of logs"
    ), msg
    assert "over the memory budget of 7.81 KiB" in msg and "sim.log_every >= 18" in msg and "log=False" in msg, msg
    assert not runs
    monkeypatch.setenv("QUADJAX_MEMORY_BUDGET", "8k")
    with pytest.raises(qj.ConfigError, match="over the memory budget of 7.81 KiB"):
        qj.simulate(cfg)
    assert not runs
    assert qj.simulate(cfg, log=False).log is None  # no log, no limit
    assert qj.simulate(cfg, memory_budget="15k").log.time.shape == (50,)  # the budget raised: it runs
    monkeypatch.setenv("QUADJAX_MEMORY_BUDGET", "lots")
    with pytest.raises(qj.ConfigError, match="^QUADJAX_MEMORY_BUDGET = 'lots': must be a size"):
        qj.simulate(cfg)


def test_the_cli_refuses_a_run_over_the_budget_and_takes_a_larger_one(tmp_path, monkeypatch, capsys, runs):
    status, errors, err = cli(
        "simulate --no-plots --out {out} --set sim.duration=0.3 --memory-budget 4k", tmp_path, monkeypatch, capsys
    )
    assert status == 2 and len(errors) == 1, err
    assert (
        errors[0].startswith("quadjax: error: sim.duration = 0.3: a logged run of 300 steps")
        and "memory budget of 3.91 KiB" in errors[0]
    )
    assert not runs and not (tmp_path / "out").exists()
    status, errors, err = cli(
        "paper --out {out} --set sim.duration=0.3 --memory-budget 10k", tmp_path, monkeypatch, capsys
    )
    assert status == 2 and "x 4 runs" in errors[0], err  # paper keeps every mechanism's log
    assert not runs and not (tmp_path / "out").exists()
    status, errors, err = cli("simulate --no-plots --out {out} --memory-budget 1x", tmp_path, monkeypatch, capsys)
    assert status == 2 and errors[0].startswith("quadjax: error: --memory-budget = '1x': must be a size"), err


def test_a_sweep_chunk_honours_the_budget(monkeypatch):
    from quadjax.studies._sweep import choose_chunk

    monkeypatch.setenv("QUADJAX_MEMORY_BUDGET", "16M")  # 16e6 B / (4096 float32 per member) = 976 members
    assert choose_chunk(10**6, qj.paper(), np.float32) < 1000
    spec_ = qj.SweepSpec((qj.SweepParam("reference.zeta", values=(0.7,)),))
    with pytest.raises(qj.ConfigError, match="^chunk = 2000: .*over the memory budget"):
        qj.sweep(qj.paper().set("sim.duration", 0.05), spec_, chunk=2000, dtype=np.float32, progress=False)
