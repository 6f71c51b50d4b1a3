"""Nothing wrong is ever written: every bad input of every command is one
``quadjax: error: KEY = VALUE: what is allowed`` line on stderr and exit status 2, with no
file or directory created or changed, no simulation started and nothing compiled — never a traceback.

The cases run in-process through ``quadjax.cli._cli.main`` (the console script's entry point),
from inside the test's temporary directory, whose whole tree is compared before and after.
Two independent detectors watch for work: JAX's compile events (``jax.monitoring``; any
function traced or compiled that a parse-only ``quadjax config`` run does not also trace)
and a spy on the jitted simulation entry point (which also sees a run whose program was
compiled earlier in the session).  ``test_detectors_see_a_real_run`` shows both fire.
Cases marked xfail are input bugs of the sweep, tune and robustness modules (reasons in
the marks).
"""

import os
import shlex
import subprocess
import sys

import jax
import pytest

import quadjax.core._simulate as simulate_module  # the spy needs the jitted entry point: no public name
from quadjax.cli._cli import main

_EVENTS: list[str] = []
_COMPILE_EVENTS = ("/jax/core/compile/jaxpr_trace_duration", "/jax/core/compile/backend_compile_duration")


def _listener(event, duration, **kw):
    if event in _COMPILE_EVENTS:
        _EVENTS.append(str(kw.get("fun_name")))


jax.monitoring.register_event_duration_secs_listener(_listener)

# ------------------------------------------------------------------------ the inputs

SHORT = '"sim.duration" = 0.05\n'
ZETA = '[params."reference.zeta"]\nlow = 0.5\nhigh = 1.0\nnum = 2\n'


def spec(top: str = "", params: str = ZETA, sets: str = SHORT) -> str:
    """A sweep spec file: top-level keys, a [set] table, the [params] tables."""
    return f"{top}\n[set]\n{sets}{params}"


def param(key: str, body: str) -> str:
    return f'[params."{key}"]\n{body}\n'


def case(argv: str, named: str, value: str | None = None, *, files=None, f32=False, bug=None):
    """``argv`` (``{out}`` and ``{tmp}`` are filled in), the key the error line must name
    first, a text the line must hold (the value), input files, whether the run's dtype
    is float32 (the console script's default), and the reason of a known bug (xfail)."""
    marks = [pytest.mark.xfail(strict=True, reason=bug)] if bug else []
    return pytest.param(argv, named, value, files or {}, f32, marks=marks)


SIM = "simulate --out {out} --no-plots"
BAD_POSITIVE = {
    "0": "0",
    "-1": "-1",
    "nan": "nan",
    "inf": "inf",
    "-inf": "-inf",
    "abc": "'abc'",
    "true": "True",
    "[1,2]": "[1, 2]",
    '"1"': "'1'",
}
POSITIVE_KEYS = (
    "quad.mass",
    "quad.arm",
    "quad.ix",
    "quad.iy",
    "quad.iz",
    "quad.b",
    "quad.d",
    "quad.g",
    "quad.thrust_to_weight",
    "plant.mass",
    "planner.kp_x",
    "planner.kd_y",
    "trajectory.radius",
    "sim.tilt_limit",
    "sim.rate_limit",
)
AXIS_KEYS = ("reference.zeta", "reference.omega_n", "adapt.k_theta", "mechanism.alpha_p", "mechanism.diff.lambda1")
BAD_AXIS = {
    "[1,2]": "[1, 2]",
    "[1,2,3,4]": "[1, 2, 3, 4]",
    "[[1,2,3]]": "[[1, 2, 3]]",
    "[1,-1,1]": "[1, -1, 1]",
    "[1,nan,1]": "nan",
    '[1,"a",1]': "'a'",
    "[]": "[]",
}
NONNEG_KEYS = ("adapt.gamma_p", "adapt.gamma_d", "quad.c1", "quad.iw", "sim.t0", "quad.tau_m")
BAD_NONNEG = {"-1": "-1", "-1e-9": "-1e-09", "nan": "nan", "-inf": "-inf"}

GENERATED = (
    [
        case(f"{SIM} --set {shlex.quote(f'{k}={v}')}", k, shown)
        for k in POSITIVE_KEYS
        for v, shown in BAD_POSITIVE.items()
    ]
    + [case(f"{SIM} --set {shlex.quote(f'{k}={v}')}", k, shown) for k in AXIS_KEYS for v, shown in BAD_AXIS.items()]
    + [case(f"{SIM} --set {shlex.quote(f'{k}={v}')}", k, shown) for k in NONNEG_KEYS for v, shown in BAD_NONNEG.items()]
)

FLOAT32 = [  # finite in float64, not representable in float32 (the default run dtype)
    case(f"{SIM} --set adapt.gamma_p=1e308", "adapt.gamma_p", "1e+308", f32=True),
    case(f"{SIM} --set quad.mass=1e308", "quad.mass", "1e+308", f32=True),
    case(f"{SIM} --set quad.ix=1e-60", "quad.ix", "1e-60", f32=True),
    case(f"{SIM} --set plant.iz=1e-45", "plant.iz", "1e-45", f32=True),
    case(f"{SIM} --set reference.omega_n=[1,1e39,1]", "reference.omega_n", "1e+39", f32=True),
    case(f"{SIM} --set init.position=[0,0,-1e39]", "init.position", "1e+39", f32=True),
    case(f"{SIM} --set trajectory.altitude=1e-40", "trajectory.altitude", "1e-40", f32=True),
    case(f"{SIM} --set sim.position_limit=1e300", "sim.position_limit", "1e+300", f32=True),
    case("paper --set quad.mass=1e308 --out {out}", "quad.mass", "1e+308", f32=True),
    case("config --set quad.mass=1e308", "quad.mass", "1e+308", f32=True),
    case("tune --params gamma --set adapt.gamma_p=1e308 --out {out}", "adapt.gamma_p", "1e+308", f32=True),
    case("tune --params gamma --smoothing 1e308:1e308 --out {out}", "--smoothing", "1e+308", f32=True),
    case("tune --params gamma --lr 1e300 --out {out}", "--lr", "1e+300", f32=True),
    case("tune --params gamma --weights e=1e308 --out {out}", "--weights e", "1e+308", f32=True),
    case(
        "robustness --samples 2 --perturb mass=±20% --set quad.mass=1e308 --out {out}", "quad.mass", "1e+308", f32=True
    ),
    case("robustness --samples 2 --perturb quad.ix=±20% --set quad.ix=1e-60 --out {out}", "quad.ix", "1e-60", f32=True),
    case(
        "robustness --samples 2 --perturb init.angles[0]=normal:1e308:1 --out {out}",
        "--perturb init.angles[0]",
        "1e+308",
        f32=True,
    ),
    case(
        "sweep {tmp}/s.toml --out {out}",
        "params.adapt.gamma_p",
        "1e+308",
        f32=True,
        files={"s.toml": spec(params=param("adapt.gamma_p", "low = 1.0\nhigh = 1e308\nnum = 2"))},
    ),
    case(
        "sweep {tmp}/s.toml --out {out}",
        "params.quad.ix",
        "1e-60",
        f32=True,
        files={"s.toml": spec(params=param("quad.ix", "low = 1e-60\nhigh = 1.0\nnum = 2"))},
    ),
    case(
        "sweep {tmp}/s.toml --out {out}",
        "params.reference.zeta",
        "1e+308",
        f32=True,
        files={"s.toml": spec(params=param("reference.zeta", "values = [0.5, 1e308]"))},
    ),
    case(
        "sweep {tmp}/s.toml --out {out}",
        "quad.mass",
        "1e+308",
        f32=True,
        files={"s.toml": spec(sets=SHORT + '"quad.mass" = 1e308\n')},
    ),
]

SIMULATE = [
    case(f"{SIM} --set sim.duration=1e308", "sim.duration", "1e+308"),
    case(f"{SIM} --set sim.duration=0", "sim.duration", "0"),
    case(f"{SIM} --set sim.duration=nan", "sim.duration", "nan"),
    case(f"{SIM} --set sim.dt=1e-300", "sim.dt", "1e-300"),
    case(f"{SIM} --set sim.dt=0", "sim.dt", "0"),
    case(f"{SIM} --set sim.dt=-1e-3", "sim.dt", "-0.001"),
    case(f"{SIM} --set sim.dt=abc", "sim.dt", "'abc'"),
    case(f"{SIM} --set sim.dt=100", "sim.duration"),  # a horizon shorter than one step
    case(f"{SIM} --set sim.log_every=0", "sim.log_every", "0"),
    case(f"{SIM} --set sim.log_every=1.5", "sim.log_every", "1.5"),
    case(f"{SIM} --set sim.log_every=true", "sim.log_every", "True"),
    case(f"{SIM} --set sim.log_every=100000000000", "sim.log_every", "100000000000"),
    case(f"{SIM} --set sim.duration=0.01 --set sim.log_every=100", "sim.log_every", "100"),
    case(f"{SIM} --set sim.t0=100", "sim.t0", "100"),
    case(f"{SIM} --set integrator.substeps=0", "integrator.substeps", "0"),
    case(f"{SIM} --set integrator.substeps=1e10", "integrator.substeps", "10000000000.0"),
    case(f"{SIM} --set integrator.substeps=4294967296", "integrator.substeps", "4294967296"),
    case(
        f"{SIM} --set disturbance.kind=turbulence --set disturbance.modes=100000000000",
        "disturbance.modes",
        "100000000000",
    ),
    case(f"{SIM} --set disturbance.kind=turbulence --set disturbance.modes=0", "disturbance.modes", "0"),
    case(f"{SIM} --set trajectory.kind=[1]", "trajectory.kind", "[1]"),
    case(f"{SIM} --set trajectory.kind=spiral", "trajectory.kind", "'spiral'"),
    case(f"{SIM} --set trajectory.kind=true", "trajectory.kind", "True"),
    case(f"{SIM} --set trajectory.kind=custom", "trajectory.kind", "'custom'"),
    case(f"{SIM} --set disturbance.kind={{a=1}}", "disturbance.kind", "{'a': 1}"),
    case(f"{SIM} --set disturbance.kind=tornado", "disturbance.kind", "'tornado'"),
    case(f"{SIM} --set noise.kind=laser", "noise.kind", "'laser'"),
    case(f"{SIM} --set mechanism=pid", "mechanism", "'pid'"),
    case(f"{SIM} --set mechanism=5", "mechanism", "5"),
    case(f"{SIM} --set mechanism.kind=[1]", "mechanism.kind", "[1]"),
    case(f"{SIM} --set model=quadratic", "model", "'quadratic'"),
    case(f"{SIM} --set integrator=rk5", "integrator", "'rk5'"),
    case(f"{SIM} --set smoothing=fuzzy", "smoothing", "'fuzzy'"),
    case(f"{SIM} --set adapt.regressor=x", "adapt.regressor", "'x'"),
    case(f"{SIM} --set mechanism=mit_twisting --set mechanism.form=x", "mechanism.form", "'x'"),
    case(f"{SIM} --set mechanism=mit_hosm --set mechanism.form=5", "mechanism.form", "5"),
    case(f"{SIM} --set mechanism.diff=3", "mechanism.diff", "3"),
    case(f"{SIM} --set quad=3", "quad", "3"),
    case(f"{SIM} --set trajectory.kind=hover --set trajectory.position=[1,2]", "trajectory.position", "[1, 2]"),
    case(f"{SIM} --set trajectory.kind=hover --set trajectory.step=[1,2,3,4,5]", "trajectory.step", "[1, 2, 3, 4, 5]"),
    case(f"{SIM} --set trajectory.kind=hover --set trajectory.step_time=-1", "trajectory.step_time", "-1"),
    case(f"{SIM} --set trajectory.kind=waypoints --set trajectory.points=[[0,0,1]]", "trajectory.points"),
    case(f"{SIM} --set trajectory.kind=waypoints --set trajectory.times=[0,1,1,2,3]", "trajectory.times"),
    case(f"{SIM} --set trajectory.kind=waypoints --set trajectory.times=[0,1,2]", "trajectory.times"),
    case(f"{SIM} --set trajectory.kind=waypoints --set trajectory.points=[[0,0],[1,1]]", "trajectory.points"),
    case(
        f"{SIM} --set disturbance.kind=turbulence --set disturbance.seed=4294967296", "disturbance.seed", "4294967296"
    ),
    case(f"{SIM} --set disturbance.kind=turbulence --set disturbance.seed=-1", "disturbance.seed", "-1"),
    case(f"{SIM} --set disturbance.kind=turbulence --set disturbance.seed=1.5", "disturbance.seed", "1.5"),
    case(f"{SIM} --set disturbance.kind=turbulence --set disturbance.seed=true", "disturbance.seed", "True"),
    case(f"{SIM} --set noise.kind=gaussian --set noise.seed=abc", "noise.seed", "'abc'"),
    case(f"{SIM} --set noise.kind=gaussian --set noise.key=[1,2,3]", "noise.key", "[1, 2, 3]"),
    case(f"{SIM} --set noise.kind=gaussian --set noise.key=[-1,2]", "noise.key", "[-1, 2]"),
    case(f"{SIM} --set noise.kind=gaussian --set noise.angle_std=-1", "noise.angle_std", "-1"),
    case(f"{SIM} --set disturbance.kind=gust --set disturbance.duration=0", "disturbance.duration", "0"),
    case(f"{SIM} --set smoothing.kind=smooth --set smoothing.eps=-1", "smoothing.eps", "-1"),
    case(f"{SIM} --set model=full --set model.kp_z=-1", "model.kp_z", "-1"),
    case(f"{SIM} --set model=full --set plant.thrust_to_weight=0.5", "plant.thrust_to_weight", "0.5"),
    case(f"{SIM} --set quad.nope=1", "quad.nope", "1"),
    case(f"{SIM} --set nope.x=1", "nope.x", "1"),
    case(f"{SIM} --set quad..mass=1", "quad..mass"),
    case(f"{SIM} --set QUAD.MASS=1", "QUAD.MASS"),
    case(f"{SIM} --set quad.mass[0]=1", "quad.mass[0]", "1"),
    case(f"{SIM} --set reference.zeta[3]=1", "reference.zeta[3]", "1"),
    case(f"{SIM} --set reference.zeta[-1]=1", "reference.zeta[-1]"),
    case(f"{SIM} --set mechanism=mit_sm --set mechanism.alpha_p=0.01", "mechanism.alpha_p", "0.01"),
    case(f"{SIM} --set preset=paper", "preset", "'paper'"),
    case(f"{SIM} --set =1", "--set", "'=1'"),
    case(f"{SIM} --set foo", "foo"),
    # quadjax 0.1.0 keys with bad values
    case(f"{SIM} --set adapt.mechanism=pid", "mechanism", "'pid'"),
    case(f"{SIM} --set adapt.mechanism=mit_sm --set sm.beta_p=-1", "mechanism.beta_p", "-1"),
    case(f"{SIM} --set adapt.mechanism=mit_hosm --set hosm.alpha_p=0", "mechanism.alpha_p", "0"),
    case(f"{SIM} --set adapt.mechanism=mit_hosm --set diff2.lambda0=nan", "mechanism.diff.lambda0", "nan"),
    case(f"{SIM} --set adapt.mechanism=mit_twisting --set twisting.alpha_x=abc", "mechanism.alpha_x", "'abc'"),
    case(f"{SIM} --set sim.model=quadratic", "model", "'quadratic'"),
    case(f"{SIM} --set sim.integrator=rk5", "integrator", "'rk5'"),
    case(f"{SIM} --set sim.substeps=0", "integrator.substeps", "0"),
    case(f"{SIM} --set sim.smoothing=-1", "sim.smoothing", "-1"),
    case(f"{SIM} --set sim.smoothing=abc", "sim.smoothing", "'abc'"),
    case(f"{SIM} --set sim.smooth=3", "sim.smooth", "3"),
    case(f"{SIM} --set sim.model=full --set planner.kp_z=-1", "model.kp_z", "-1"),
    # options
    case(f"{SIM} --mechanism pid", "--mechanism", "'pid'"),
    case(f"{SIM} --mechanism ''", "--mechanism", "''"),
    case(f"{SIM} --model quadratic", "--model", "'quadratic'"),
    case(f"{SIM} --preset nope", "preset", "'nope'"),
    case(f"{SIM} --preset ''", "preset", "''"),
    case(f"{SIM} --foo", "--foo"),
    case(f"{SIM} --x64=1", "--x64"),
    case("simulate --no-plots", "--out"),
    case("simulate --out", "--out"),
    case("launch --out {out}", "COMMAND", "'launch'"),
]

OUTPUTS = [  # --out checked before anything runs, for every command that writes
    *[
        case(f"{cmd} --out ''", "--out", "''", files={"s.toml": spec()})
        for cmd in (
            "simulate",
            "paper",
            "tune --params gamma",
            "sweep {tmp}/s.toml",
            "robustness --samples 2 --perturb mass=±20%",
        )
    ],
    *[
        case(f"{cmd} --out {{tmp}}/afile", "--out", "afile", files={"afile": "x", "s.toml": spec()})
        for cmd in (
            "simulate",
            "paper",
            "tune --params gamma",
            "sweep {tmp}/s.toml",
            "robustness --samples 2 --perturb mass=±20%",
        )
    ],
    *[
        case(f"{cmd} --out {{tmp}}/afile/sub", "--out", "afile/sub", files={"afile": "x", "s.toml": spec()})
        for cmd in ("simulate", "tune --params gamma", "sweep {tmp}/s.toml")
    ],
    *[
        case(f"{cmd} --out {{tmp}}/{'x' * 256}", "--out", "x" * 64, files={"s.toml": spec()})
        for cmd in ("simulate", "paper", "sweep {tmp}/s.toml", "robustness --samples 2 --perturb mass=±20%")
    ],
    case("simulate --out {tmp}/" + "/".join(["d" * 200] * 21), "--out", "ddd"),
    *[
        case(f"{cmd} --out {{tmp}}/mine", "--out", "mine", files={"mine/notes.txt": "keep me"})
        for cmd in ("simulate", "paper", "tune --params gamma")
    ],  # a directory that is not a quadjax output
    case(
        "simulate --out {tmp}/mine", "--out", "experiment.toml", files={"mine/experiment.toml": "[quad]\nmass = 1.0\n"}
    ),
    case("simulate --out {tmp}/mine", "--out", "sub", files={"mine/sub/run.npz": "x"}),
    case("simulate --out .", "--out", "'.'"),
    case("simulate --out /", "--out", "'/'"),
    *[
        case(f"{cmd} --out {{unwritable}}/x", "--out", "x", files={"s.toml": spec()})
        for cmd in (
            "simulate",
            "paper",
            "tune --params gamma",
            "sweep {tmp}/s.toml",
            "robustness --samples 2 --perturb mass=±20%",
        )
    ],
]

FILES = [  # config files
    case(
        f"{SIM.replace('simulate', 'simulate {tmp}/c.toml')}",
        "CONFIG",
        "c.toml",
        files={"c.toml": b"\x00\x01\xff\xfe binary"},
    ),
    case(
        f"{SIM.replace('simulate', 'simulate {tmp}/c.toml')}",
        "CONFIG",
        "UTF-8",
        files={"c.toml": "# caf\xe9\n".encode("latin-1")},
    ),
    case(f"{SIM.replace('simulate', 'simulate {tmp}/c.toml')}", "CONFIG", "TOML", files={"c.toml": "x = \n"}),
    case(
        f"{SIM.replace('simulate', 'simulate {tmp}/c.toml')}",
        "preset",
        "['paper']",
        files={"c.toml": 'preset = ["paper"]\n'},
    ),
    case(f"{SIM.replace('simulate', 'simulate {tmp}/c.toml')}", "preset", "5", files={"c.toml": "preset = 5\n"}),
    case(
        f"{SIM.replace('simulate', 'simulate {tmp}/c.toml')}",
        "quad.mass",
        "'heavy'",
        files={"c.toml": '[quad]\nmass = "heavy"\n'},
    ),
    case(
        f"{SIM.replace('simulate', 'simulate {tmp}/c.toml')}",
        "quad.massx",
        "1",
        files={"c.toml": "[quad]\nmassx = 1\n"},
    ),
    case(f"{SIM.replace('simulate', 'simulate {tmp}/c.toml')}", "quad", "5", files={"c.toml": "quad = 5\n"}),
    case(f"{SIM.replace('simulate', 'simulate {tmp}/c.toml')}", "sim.dt", "0", files={"c.toml": "[sim]\ndt = 0\n"}),
    case(
        f"{SIM.replace('simulate', 'simulate {tmp}/c.toml')}",
        "sim.duration",
        "1e+308",
        files={"c.toml": "[sim]\nduration = 1e308\n"},
    ),
    case(
        f"{SIM.replace('simulate', 'simulate {tmp}/c.toml')}",
        "mechanism.beta_p",
        "-1",
        files={"c.toml": '[adapt]\nmechanism = "mit_sm"\n[sm]\nbeta_p = -1\n'},
    ),
    case(
        f"{SIM.replace('simulate', 'simulate {tmp}/c.toml')}",
        "mechanism",
        "'pid'",
        files={"c.toml": '[adapt]\nmechanism = "pid"\n'},
    ),
    case(
        f"{SIM.replace('simulate', 'simulate {tmp}/c.toml')}",
        "sim.smooth",
        "'yes'",
        files={"c.toml": '[sim]\nsmooth = "yes"\n'},
    ),
    case(f"{SIM.replace('simulate', 'simulate {tmp}/nope.toml')}", "CONFIG", "nope.toml"),
    case(f"{SIM.replace('simulate', 'simulate {tmp}')}", "CONFIG"),
    case("paper {tmp}/c.toml --out {out}", "CONFIG", "UTF-8", files={"c.toml": "# r\xe9sum\xe9\n".encode("latin-1")}),
    case("config {tmp}/c.toml", "CONFIG", "c.toml", files={"c.toml": b"\xff\xfe"}),
    case("tune {tmp}/c.toml --params gamma --out {out}", "quad.mass", "-1", files={"c.toml": "[quad]\nmass = -1\n"}),
    case(
        "robustness {tmp}/c.toml --samples 2 --perturb mass=±20% --out {out}",
        "preset",
        "'nope'",
        files={"c.toml": 'preset = "nope"\n'},
    ),
]

PAPER = [
    case("paper --set reference.zeta=0 --out {out}", "reference.zeta", "0"),
    case("paper --set sim.duration=1e308 --out {out}", "sim.duration", "1e+308"),
    case("paper --set quad.nope=1 --out {out}", "quad.nope", "1"),
    case("paper --set mechanism.alpha_p=-1 --out {out}", "mechanism.alpha_p", "-1"),
    case("paper --model quadratic --out {out}", "--model", "'quadratic'"),
    case("paper --preset nope --out {out}", "preset", "'nope'"),
    case("paper --set sim.smoothing=-1 --out {out}", "sim.smoothing", "-1"),
    case("paper --mechanism mit --out {out}", "--mechanism"),  # paper runs every mechanism: no such option
]

CONFIG = [
    case("config --set quad.mass=-1", "quad.mass", "-1"),
    case("config --mechanism nope", "--mechanism", "'nope'"),
    case("config --model nope", "--model", "'nope'"),
    case("config --preset nope", "preset", "'nope'"),
    case("config --set sim.log_every=0", "sim.log_every", "0"),
    case("config --set disturbance.kind=constant --set disturbance.force=[1,2]", "disturbance.force", "[1, 2]"),
    case("config --out {out}", "--out"),
]

TUNE = [
    *[
        case(f"tune --params gamma --out {{out}} {opt}", key, *shown[:1])
        for opt, key, *shown in (
            ("--seed -1", "--seed", "'-1'"),
            ("--seed 4294967296", "--seed", "'4294967296'"),
            ("--seed 1.5", "--seed", "'1.5'"),
            ("--lr nan", "--lr", "'nan'"),
            ("--lr inf", "--lr", "'inf'"),
            ("--lr -1", "--lr", "'-1'"),
            ("--lr 0", "--lr", "'0'"),
            ("--lr abc", "--lr", "'abc'"),
            ("--steps 0", "--steps", "'0'"),
            ("--steps -1", "--steps", "'-1'"),
            ("--steps 2.5", "--steps", "'2.5'"),
            ("--steps 10000000000", "--steps", "'10000000000'"),
            ("--starts 0", "--starts", "'0'"),
            ("--starts 10000000000", "--starts", "'10000000000'"),
            ("--robust -1", "--robust", "'-1'"),
            ("--robust 10000000000", "--robust", "'10000000000'"),
            ("--risk max", "--risk", "'max'"),
            ("--smoothing -1:0", "--smoothing", "'-1:0'"),
            ("--smoothing 1:0", "--smoothing", "'1:0'"),
            ("--smoothing 1", "--smoothing", "'1'"),
            ("--smoothing a:b", "--smoothing", "'a:b'"),
            ("--smoothing nan:nan", "--smoothing", "'nan:nan'"),
            ("--smoothing inf:1", "--smoothing", "'inf:1'"),
            ("--smoothing 1:2:3", "--smoothing", "'1:2:3'"),
            ("--smoothing=-1e-3:-1e-5", "--smoothing", "'-1e-3:-1e-5'"),
            ("--bounds x", "--bounds", "'x'"),
            ("--bounds adapt.gamma_p=1", "--bounds", "'adapt.gamma_p=1'"),
            ("--bounds adapt.gamma_p=a:b", "--bounds", "'adapt.gamma_p=a:b'"),
            ("--bounds =1:2", "--bounds", "'=1:2'"),
            ("--bounds adapt.gamma_p=2:1", "--bounds", "adapt.gamma_p"),
            ("--bounds adapt.gamma_p=-1:1e6", "--bounds", "adapt.gamma_p"),
            ("--bounds adapt.gamma_p=1:inf", "--bounds", "'adapt.gamma_p=1:inf'"),
            ("--bounds quad.mass=1:2", "--bounds", "quad.mass"),
            ("--bounds adapt.gamma_p=1:2", "--bounds", "adapt.gamma_p"),
            ("--bounds adapt.gamma_p=1:2:3", "--bounds", "'adapt.gamma_p=1:2:3'"),
            ("--bounds adapt.gamma_p=1:1e6 --bounds adapt.gamma_p=2:1e6", "--bounds", "twice"),
            ("--weights e", "--weights", "'e'"),
            ("--weights x=1", "--weights", "'x=1'"),
            ("--weights e=-1", "--weights", "'e=-1'"),
            ("--weights e=nan", "--weights", "'e=nan'"),
            ("--weights e=abc", "--weights", "'e=abc'"),
            ("--weights e=0,ec=0,pos=0,u=0", "--weights", "'e=0,ec=0,pos=0,u=0'"),
            ("--weights e=inf", "--weights", "'e=inf'"),
            ("--mechanism nope", "--mechanism", "'nope'"),
            ("--model nope", "--model", "'nope'"),
            ("--preset nope", "preset", "'nope'"),
            ("--set quad.mass=-1", "quad.mass", "-1"),
            ("--set nope.x=1", "nope.x", "1"),
            ("--unknown 1", "--unknown"),
        )
    ],
    *[
        case(f"tune --params {p} --out {{out}}", key, *shown[:1])
        for p, key, *shown in (
            ("nope", "--params", "'nope'"),
            (",", "--params", "[]"),
            ("''", "--params", "[]"),
            ("quad.nope", "quad.nope"),
            ("sim.dt", "--params", "'sim.dt'"),
            ("init.position", "--params", "'init.position'"),
            ("reference.zeta[7]", "reference.zeta[7]"),
            ("mechanism.beta_p", "mechanism.beta_p"),
        )
    ],
    case("tune --params beta --mechanism mit --out {out}", "--params", "'beta'"),
    case("tune --params adapt.gamma_p --set adapt.gamma_p=0 --out {out}", "--params", "'adapt.gamma_p'"),
    case("tune --params hosm.alpha_p --mechanism mit --out {out}", "--params", "hosm.alpha_p"),
    case("tune --params gamma --out {out}", "--out", files={"out/notes.txt": "x"}),
]

ROBUST = [
    *[
        case(f"robustness --samples 2 --out {{out}} {opt}", key, *shown[:1])
        for opt, key, *shown in (
            ("--perturb mass=±20% --mechanisms ,", "--mechanisms", "','"),
            ("--perturb mass=±20% --mechanisms ''", "--mechanisms", "''"),
            ("--perturb mass=±20% --mechanisms mit,pid", "--mechanisms", "'pid'"),
            ("--perturb mass=±20% --mechanisms mit,mit", "--mechanisms", "'mit,mit'"),
            ("--perturb mass=±20% --seed -1", "--seed", "'-1'"),
            ("--perturb mass=±20% --seed 4294967296", "--seed", "'4294967296'"),
            ("--perturb mass=±20% --seed x", "--seed", "'x'"),
            ("--perturb mass=±20% --chunk 0", "--chunk", "'0'"),
            ("--perturb mass=±20% --chunk 1000000000", "--chunk", "'1000000000'"),
            ("--perturb mass=±20% --bound 0", "--bound", "'0'"),
            ("--perturb mass=±20% --bound nan", "--bound", "'nan'"),
            ("--perturb mass=±20% --bound inf", "--bound", "'inf'"),
            ("--perturb mass=±20% --bound -1", "--bound", "'-1'"),
            ("--perturb mass", "--perturb", "'mass'"),
            ("--perturb mass=±120%", "--perturb plant.mass", "'±120%'"),
            ("--perturb mass=±0%", "--perturb plant.mass", "'±0%'"),
            ("--perturb mass=20%", "--perturb plant.mass", "'20%'"),
            ("--perturb mass=uniform:1", "--perturb plant.mass", "'uniform:1'"),
            ("--perturb mass=uniform:2:1", "--perturb plant.mass", "'uniform:2:1'"),
            ("--perturb mass=uniform:a:b", "--perturb plant.mass", "'uniform:a:b'"),
            ("--perturb mass=uniform:-1:1", "--perturb plant.mass", "uniform:-1"),
            ("--perturb mass=uniform:0:inf", "--perturb plant.mass", "'uniform:0:inf'"),
            ("--perturb mass=loguniform:0:1", "--perturb plant.mass", "'loguniform:0:1'"),
            ("--perturb mass=normal:1:0", "--perturb plant.mass", "'normal:1:0'"),
            ("--perturb mass=normal:1:0.1", "--perturb plant.mass", "normal:1"),
            ("--perturb mass=gamma:1:2", "--perturb plant.mass", "'gamma:1:2'"),
            ("--perturb nope=±20%", "nope"),
            ("--perturb quad.nope=±20%", "quad.nope"),
            ("--perturb sim.dt=±20%", "sim.dt"),
            ("--perturb mass=±20% --perturb mass=±10%", "--perturb plant.mass", "±10%"),
            ("--perturb disturbance.force[0]=uniform:0:2", "disturbance.force[0]"),
            ("--perturb noise.key=uniform:0:1 --noise gaussian", "--perturb noise.key"),
            ("--perturb mass=±20% --disturbance nope", "--disturbance", "'nope'"),
            ("--perturb mass=±20% --noise nope", "--noise", "'nope'"),
            ("--perturb mass=±20% --set quad.mass=0", "quad.mass", "0"),
            ("--perturb mass=±20% --model nope", "--model", "'nope'"),
        )
    ],
    *[
        case(f"robustness --perturb mass=±20% --out {{out}} --samples {n}", "--samples", f"'{n}'")
        for n in ("0", "-1", "100000000", "x")
    ],
]

SWEEP_OPTIONS = [
    case(f"sweep {{tmp}}/s.toml --out {{out}} {opt}", key, *shown[:1], files={"s.toml": spec()})
    for opt, key, *shown in (
        ("--chunk 0", "--chunk", "'0'"),
        ("--chunk -5", "--chunk", "'-5'"),
        ("--chunk abc", "--chunk", "'abc'"),
        ("--chunk 1000000000", "--chunk", "'1000000000'"),
        ("--index nope", "--index", "'nope'"),
        ("--set quad.mass=-1", "quad.mass", "-1"),
        ("--set mechanism.alpha_p=-1", "mechanism.alpha_p", "-1"),
        ("--set foo", "foo"),
        ("--mechanism mit", "--mechanism"),
    )
] + [
    case("sweep {tmp}/nope.toml --out {out}", "SPEC", "nope.toml"),
    case("sweep {tmp} --out {out}", "SPEC"),
    case("sweep --out {out}", "spec"),
]

BUG_SWEEP = "_sweepspec/_designs accept or crash on this spec"
SWEEP_SPECS = [
    case("sweep {tmp}/s.toml --out {out} --quiet", key, shown, files={"s.toml": text}, bug=bug)
    for text, key, shown, bug in (
        (b'mechanisms = ["mit_hosm"]\n\xff\xfe\x00\x01\n', "SPEC", "UTF-8", None),
        ("# caf\xe9\n".encode("latin-1") + spec().encode(), "SPEC", "UTF-8", None),
        ("x = = 1\n", "SPEC", "TOML", None),
        (spec('design = "lhs"\nsamples = true'), "samples", "True", None),
        (spec("samples = -1"), "samples", "-1", None),
        (spec('design = "uniform"\nsamples = 0', ZETA.replace("num = 2\n", "")), "samples", "0", None),
        (spec("seed = 1.5"), "seed", "1.5", None),
        (spec('design = "cubic"'), "design", "'cubic'", None),
        (spec("design = 5"), "design", "5", None),
        (spec("foo = 5"), "foo", "5", None),
        (spec("preset = 5"), "preset", "5", None),
        (spec('preset = ["paper"]'), "preset", "['paper']", None),
        (spec('mechanisms = ["pid"]'), "mechanisms", "'pid'", None),
        (spec("mechanisms = []"), "mechanisms", "[]", None),
        (
            spec('mechanisms = ["mit", "mit_hosm"]', param("mechanism.alpha_p", "low = 0.1\nhigh = 1.0\nnum = 2")),
            "mechanism.alpha_p",
            None,
            None,
        ),
        (spec('base = "nope.toml"'), "CONFIG", "nope.toml", None),
        ("set = 5\n" + ZETA, "set", "5", None),
        ("params = 5\n", "params", "5", None),
        (spec(params=""), "params", None, None),
        (spec(sets=SHORT + '"quad.mass" = -1\n'), "quad.mass", "-1", None),
        (spec(sets=SHORT + '"quad.nope" = 1\n'), "quad.nope", "1", None),
        (spec(params=ZETA.replace("num = 2", "num = 0")), "params.reference.zeta.num", "0", None),
        (spec(params=ZETA.replace("num = 2", "num = -3")), "params.reference.zeta.num", "-3", None),
        (spec(params=ZETA.replace("num = 2", "num = 2.5")), "params.reference.zeta.num", "2.5", None),
        (spec(params=ZETA.replace("num = 2", "num = true")), "params.reference.zeta.num", "True", None),
        (spec(params=ZETA.replace("num = 2\n", "")), "params.reference.zeta.num", None, None),
        (
            spec(params=param("reference.zeta", "low = 1.0\nhigh = 0.1\nnum = 2")),
            "params.reference.zeta.high",
            "0.1",
            None,
        ),
        (spec(params=param("reference.zeta", "low = -1.0\nhigh = 1.0\nnum = 2")), "params.reference.zeta", "-1", None),
        (
            spec(params=param("reference.zeta", 'low = 0.0\nhigh = 1.0\nnum = 2\nscale = "log"')),
            "params.reference.zeta",
            None,
            None,
        ),
        (spec(params=ZETA + 'scale = "cubic"\n'), "params.reference.zeta.scale", "'cubic'", None),
        (spec(params=ZETA + "foo = 1\n"), "params.reference.zeta.foo", "1", None),
        (
            spec(params=param("reference.zeta", 'low = "a"\nhigh = 1.0\nnum = 2')),
            "params.reference.zeta.low",
            "'a'",
            None,
        ),
        (spec(params=param("reference.zeta", "high = 1.0\nnum = 2")), "params.reference.zeta", None, None),
        (spec(params=param("reference.nope", "low = 0.1\nhigh = 1.0\nnum = 2")), "reference.nope", None, None),
        (spec(params=param("sim.dt", "low = 0.1\nhigh = 1.0\nnum = 2")), "sim.dt", None, None),
        (spec(params=param("reference.zeta[5]", "low = 0.1\nhigh = 1.0\nnum = 2")), "reference.zeta[5]", None, None),
        (spec(params=param("reference.zeta", "values = []")), "params.reference.zeta.values", "[]", None),
        (spec(params=param("reference.zeta", 'values = "a"')), "params.reference.zeta.values", "'a'", None),
        (spec(params=param("reference.zeta", "values = [true]")), "params.reference.zeta.values", "True", None),
        (spec(params=param("reference.zeta", "values = [0.5, nan]")), "params.reference.zeta", "nan", None),
        (
            spec(params=ZETA + param("reference.zeta", "values = [1.0]")),
            "SPEC",
            None,
            None,
        ),  # a TOML error: the table twice
        # refused by _sweepspec / _designs themselves, before any design is built
        (spec("base = 5"), "base", "5", None),
        (spec("mechanisms = 5"), "mechanisms", "5", None),
        (spec('mechanisms = ["mit", "mit"]'), "mechanisms", "'mit'", None),
        (spec("seed = -1"), "seed", "-1", None),
        (spec("seed = 4294967296"), "seed", "4294967296", None),
        (
            spec(params=param("reference.zeta", "low = 0.5\nhigh = 1.0\nnum = 10000000000")),
            "params.reference.zeta.num",
            "10000000000",
            None,
        ),
        (
            spec(
                params=param("reference.zeta", "low = 0.5\nhigh = 1.0\nnum = 100000")
                + param("adapt.gamma_p", "low = 0.5\nhigh = 1.0\nnum = 100000")
            ),
            "params",
            None,
            None,
        ),
        (spec('design = "lhs"\nsamples = 10000000000'), "samples", "10000000000", None),
        # non-finite values and bounds, overlapping keys, empty L2 windows, stream indices out of range
        (spec(params=param("reference.zeta", "values = [0.5, inf]")), "params.reference.zeta", "inf", None),
        (spec(params=param("init.position", "values = [0.5, nan]")), "params.init.position", "nan", None),
        (
            spec(params=param("reference.zeta", "low = 0.5\nhigh = inf\nnum = 2")),
            "params.reference.zeta.high",
            "inf",
            None,
        ),
        (
            spec(params=param("reference.zeta", "low = 0.5\nhigh = nan\nnum = 2")),
            "params.reference.zeta.high",
            "nan",
            None,
        ),
        (
            spec(
                params=param("adapt.gamma_p", "low = 1.0\nhigh = 2.0\nnum = 2")
                + param("adapt.gamma_p[1]", "low = 1.0\nhigh = 2.0\nnum = 2")
            ),
            "params.adapt.gamma_p[1]",
            None,
            None,
        ),
        (spec(params=param("sim.t0", "low = 0.0\nhigh = 100.0\nnum = 2")), "params.sim.t0", "100", None),
        (
            spec(
                sets=SHORT + '"noise.kind" = "gaussian"\n', params=param("noise.key", "low = 0.0\nhigh = 1e12\nnum = 2")
            ),
            "params.noise.key",
            "1e+12",
            None,
        ),
    )
]

CASES = GENERATED + FLOAT32 + SIMULATE + OUTPUTS + FILES + PAPER + CONFIG + TUNE + ROBUST + SWEEP_OPTIONS + SWEEP_SPECS

# ------------------------------------------------------------------------ the test


def _tree(root):
    """Every path under ``root`` with its size and modification time."""
    out = {}
    for d, dirs, files in os.walk(root):
        for n in dirs + files:
            p = os.path.join(d, n)
            st = os.lstat(p)
            out[os.path.relpath(p, root)] = (st.st_size, st.st_mtime_ns)
    return out


def _unwritable(tmp_path):
    """A directory this process cannot create anything in, even as root."""
    if os.geteuid() != 0:
        d = tmp_path / "ro"
        d.mkdir(mode=0o500)
        return str(d)
    try:
        os.mkdir("/sys/quadjax-probe")
    except OSError:
        return "/sys"
    os.rmdir("/sys/quadjax-probe")
    pytest.skip("running as root with a writable /sys: no unwritable directory to test")


@pytest.fixture(scope="module")
def parse_only():
    """The functions a parse-only command traces (PRNG seeds, small casts): allowed."""
    argv = [
        "config",
        "--set",
        "disturbance.kind=turbulence",
        "--set",
        "disturbance.seed=7",
        "--set",
        "noise.kind=gaussian",
        "--set",
        "noise.seed=3",
    ]
    _EVENTS.clear()
    for f32 in (True, False):
        _run(argv, f32)
    return frozenset(_EVENTS)


@pytest.fixture
def watch(monkeypatch):
    """Count simulations started (the spy) and collect compile events."""
    runs = []
    real = simulate_module._run_jit

    def spy(*a, **k):
        runs.append(1)
        return real(*a, **k)

    monkeypatch.setattr(simulate_module, "_run_jit", spy)
    _EVENTS.clear()
    return runs


def _run(argv, f32):
    if f32:
        jax.config.update("jax_enable_x64", False)
    try:
        return main(argv)
    finally:
        jax.config.update("jax_enable_x64", True)


@pytest.mark.parametrize("text,named,value,files,f32", CASES)
def test_bad_input(text, named, value, files, f32, tmp_path, monkeypatch, capsys, watch, parse_only):
    for name, content in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_bytes(content if isinstance(content, bytes) else content.encode())
    out = tmp_path / "out"
    fill = {"{out}": str(out), "{tmp}": str(tmp_path)}
    if "{unwritable}" in text:
        fill["{unwritable}"] = _unwritable(tmp_path)
    argv = shlex.split(text)
    for placeholder, path in fill.items():
        argv = [a.replace(placeholder, path) for a in argv]
    monkeypatch.chdir(tmp_path)
    before = _tree(tmp_path)
    status = _run(argv, f32)
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    errors = [line for line in lines if line.startswith("quadjax: error: ")]
    assert status == 2, captured.err
    assert len(errors) == 1 and all(line.startswith(("quadjax: error: ", "quadjax: warning: ")) for line in lines), (
        lines
    )
    assert errors[0].startswith(f"quadjax: error: {named}"), errors[0]
    assert value is None or value in errors[0], errors[0]
    # at most the command's header (tune's own checks run inside tune(), after it)
    assert all(line.startswith(f"quadjax {argv[0]}: ") for line in captured.out.splitlines()), captured.out
    assert _tree(tmp_path) == before  # nothing created, changed or removed
    assert not out.exists() or "out/notes.txt" in files
    assert not watch, "a simulation was started"
    assert set(_EVENTS) <= parse_only, f"compiled: {sorted(set(_EVENTS) - parse_only)}"


def test_there_are_enough_cases():
    assert len(CASES) >= 250


def test_detectors_see_a_real_run(tmp_path, watch, parse_only, capsys):
    """The two detectors are not blind: a good run (a new horizon, so a new program) trips both."""
    assert (
        main(
            [
                "simulate",
                "--set",
                "sim.duration=0.013",
                "--set",
                "sim.log_every=1",
                "--no-plots",
                "--out",
                str(tmp_path / "ok"),
            ]
        )
        == 0
    )
    assert watch and set(_EVENTS) - parse_only
    assert (tmp_path / "ok" / "metrics.json").is_file()


def test_console_script_bad_input_is_one_line(tmp_path):
    """The real console entry point, float32 by default: one line, status 2, no traceback."""
    p = subprocess.run(
        [sys.executable, "-m", "quadjax.cli._cli", "simulate", "--set", "quad.ix=1e-60", "--out", str(tmp_path / "x")],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert p.returncode == 2, p.stderr
    assert p.stderr.splitlines() == [p.stderr.strip()] and p.stderr.startswith("quadjax: error: quad.ix = 1e-60: "), (
        p.stderr
    )
    assert os.listdir(tmp_path) == []
