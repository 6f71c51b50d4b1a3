"""Facts about a variant live on its class, and the registry imports nothing.

Each fact that used to sit in a central table keyed by a built-in's name is shown here to
work for a class defined only in this file, with no library file touched:

* a mechanism's tuning ``aliases`` (``tune --params``);
* a variant's cross-field ``check(cfg, key)`` (``validate``);
* a disturbance's ``active_window()`` (the advice that it never acts);
* a model's ``has_rotor_speeds`` and a plant state of its own (a ``NamedTuple`` with a
  field more than the loop reads), run through ``simulate``.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.cli._commands import npz_arrays
from quadjax.config._advice import advice, disturbance_text, disturbance_window
from quadjax.config._validate import validate
from quadjax.core._dynamics import PlantState
from quadjax.core._models import Reduced
from quadjax.studies._tune import ALIASES, expand_params

ROOT = Path(__file__).resolve().parents[1]
DURATION = 0.5
#: The families in documentation order (docs/config.md lists them so).
DOC_ORDER = (
    "mechanism",
    "model",
    "integrator",
    "smoothing",
    "regressor",
    "trajectory",
    "disturbance",
    "noise",
    "wind",
    "fault",
    "controller",
    "metric",
)


def _short(cfg):
    return cfg.set("sim.duration", DURATION).set("sim.dt", 1e-3)


@pytest.fixture
def registered():
    """``registered(family, cls)`` for the test; every registration is undone after it."""
    done = []

    def add(family, cls):
        assert cls.name not in qj.FAMILIES[family]
        qj.register(family, cls)
        done.append((family, cls.name))
        return cls

    yield add
    for family, name in done:
        qj.unregister(family, name)
        assert name not in qj.FAMILIES[family]


# --- the registry -------------------------------------------------------------------------


def test_the_registry_imports_only_errors_and_the_stdlib():
    tree = ast.parse((ROOT / "quadjax" / "core" / "_registry.py").read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            imported.add("." * node.level + (node.module or ""))
        elif isinstance(node, ast.Import):
            imported.update(a.name for a in node.names)
    relative = {m for m in imported if m.startswith(".")}
    assert relative == {"._errors"}, relative
    for m in imported - relative:
        assert m.split(".")[0] in sys.stdlib_module_names, m


def test_every_builtin_registers_itself_in_its_family():
    """In a fresh interpreter, reaching the registry registers every built-in variant: each
    class of the variant modules with a ``name`` is in its family, under that name, and the
    families keep the documentation order."""
    code = """if True:
        import importlib, json
        from quadjax.core._registry import FAMILIES, PROTOCOLS
        mods = ["_mechanisms", "_models", "_integrators", "_smoothing", "_adaptive", "_trajectory", "_disturbance"]
        mods += ["_environment"]
        classes = []
        for m in mods:
            mod = importlib.import_module("quadjax.core." + m)
            for n in mod.__all__:
                c = getattr(mod, n)
                if isinstance(c, type) and isinstance(getattr(c, "name", None), str) and n != "Custom":
                    classes.append((c.__module__ + "." + c.__qualname__, c.name))
        where = {f"{c.__module__}.{c.__qualname__}": (fam, n) for fam, t in FAMILIES.items() for n, c in t.items()}
        print(json.dumps([list(FAMILIES), classes, where]))
    """
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    families, classes, where = json.loads(out.stdout)
    assert tuple(families) == DOC_ORDER
    assert len(classes) >= 20
    for qualname, name in classes:
        assert qualname in where, qualname
        assert where[qualname][1] == name
    mine = {q for q, (fam, _) in where.items() if fam in DOC_ORDER[:10]}
    assert mine == {q for q, _ in classes}  # nothing registered in these families but the built-in classes


def test_register_as_a_decorator_keeps_its_checks(registered):
    with pytest.raises(qj.ConfigError, match="must be one of"):
        qj.register("wobble")
    with pytest.raises(qj.ConfigError, match="needs a class attribute `name`"):
        qj.register("mechanism")(type("NoName", (), {"init": None, "update": None}))
    with pytest.raises(qj.ConfigError, match="lacks the protocol methods finalize"):
        qj.register("metric")(type("Half", (), {"name": "half", "init": None, "update": None}))
    cls = type("Ctl", (), {"name": "toy_ctl", "init": None, "update": None})
    assert qj.register("controller")(cls) is cls and qj.FAMILIES["controller"]["toy_ctl"] is cls
    qj.unregister("controller", "toy_ctl")


# --- a mechanism's tuning aliases ---------------------------------------------------------


@qj.pytree_dataclass
class ScaledMIT:
    """The MIT rule with its signals scaled: ``s_p = s_d = gain · e``."""

    name = "mit_scaled"
    label = "MIT scaled"
    color = "tab:purple"
    aliases = {"gain": ("mechanism.gain",)}
    gain: Any = qj.leaf(1.0, "scale of e in both gain updates", "-", shape=(3,), check="positive")

    def init(self, zeros):
        return ()

    def update(self, state, sigma, e, dt, smoothing):
        return (self.gain * e, self.gain * e), state


def test_a_new_mechanism_brings_its_own_alias(registered):
    with pytest.raises(qj.ConfigError, match="unknown parameter"):
        expand_params(["gain"], "mit_scaled")  # not registered yet: no such name
    assert expand_params(["gain", "gamma"], ScaledMIT()) == ["mechanism.gain", "adapt.gamma_p", "adapt.gamma_d"]
    assert "gain" not in ALIASES
    registered("mechanism", ScaledMIT)
    assert expand_params(["gain"], "mit_scaled") == ["mechanism.gain"]
    assert ALIASES["gain"] == {"mit_scaled": ("mechanism.gain",)}
    with pytest.raises(qj.ConfigError, match=r"does not apply to mechanism 'mit' \(it applies to mit_scaled\)"):
        expand_params(["gain"], "mit")
    # the built-ins' aliases are still there, derived from their classes
    assert ALIASES["beta"] == {
        "mit_sm": ("mechanism.beta_p", "mechanism.beta_v"),
        "mit_twisting": ("mechanism.beta_x",),
    }
    assert ALIASES["gamma"] == {None: ("adapt.gamma_p", "adapt.gamma_d")}


def test_tune_accepts_the_new_alias(registered):
    registered("mechanism", ScaledMIT)
    cfg = _short(qj.paper("mit_scaled")).set("sim.duration", 0.1)
    res = qj.tune(cfg, ["gain"], steps=1, progress=False)
    assert res.keys == ["mechanism.gain"]
    assert res.initial_values == {"mechanism.gain": 1.0}
    with pytest.raises(qj.ConfigError, match="does not apply"):
        qj.tune(cfg, ["beta"], steps=1, progress=False)


# --- a disturbance's active window --------------------------------------------------------


@qj.pytree_dataclass
class SilentPulse:
    """A constant force on ``[start, start + width]``, zero elsewhere; it does not say
    when it acts."""

    name = "pulse_silent"
    force: Any = qj.leaf((0.5, 0.0, 0.0), "force, world x, y, z", "N", shape=(3,))
    torque: Any = qj.leaf(0.0, "torque, body x, y, z", "N m", shape=(3,))
    start: Any = qj.leaf(0.1, "switch-on time", "s", check="nonneg")
    width: Any = qj.leaf(0.1, "how long it lasts", "s", check="positive")

    def __call__(self, t):
        on = ((t >= self.start) & (t <= self.start + self.width)).astype(jnp.result_type(t))
        return on * self.force, on * self.torque


@qj.pytree_dataclass
class Pulse(SilentPulse):
    """The same pulse, saying when it acts."""

    name = "pulse"

    def active_window(self):
        start = float(self.start)
        return (start, start + float(self.width))


def test_the_advice_reads_a_new_disturbance_window(registered):
    registered("disturbance", Pulse)
    late = _short(qj.paper("mit")).set("disturbance", "pulse").set("disturbance.start", 10.0)
    assert disturbance_window(late.disturbance) == (10.0, 10.1)
    assert any(
        m.startswith("disturbance: pulse starts at 10 s, at or after the end of the 0.5 s run: it never acts")
        for m in advice(late)
    )
    assert disturbance_text(late) == "pulse never acts in the 0.5 s run (it would act on [10, 10.1] s)"
    early = late.set("disturbance.start", 0.1)
    assert disturbance_text(early) == "pulse acts on [0.1, 0.2] s"
    assert not any(m.startswith("disturbance:") for m in advice(early))
    # an L2 window after the pulse: the indices do not see it
    assert any("before the L2 window [0.3, 0.5] s" in m for m in advice(early.set("sim.t0", 0.3)))
    # without the method, when it acts is unknown and nothing is claimed
    silent = early.replace(disturbance=SilentPulse())
    assert disturbance_window(silent.disturbance) is None
    assert disturbance_text(silent) == "pulse_silent (when it acts is not known to quadjax)"
    assert not any(m.startswith("disturbance:") for m in advice(silent.set("disturbance.start", 10.0)))
    # a traced number: the window is unknown, never a wrong claim
    assert jax.jit(lambda s: jnp.asarray(disturbance_window(Pulse(start=s)) is None))(0.1)


@pytest.mark.parametrize(
    "name,sets",
    [
        ("constant", {"force": [1.0, 0.0, 0.0]}),
        ("step", {"force": [1.0, 0.0, 0.0], "start": 2.5}),
        ("sinusoid", {"force": [1.0, 0.0, 0.0]}),
        ("gust", {"start": 3.0, "duration": 2.0}),
        ("turbulence", {}),
        ("sinusoid", {"force": [1.0, 0.0, 0.0], "frequency": 0.0, "phase": 0.0}),
        ("none", {}),
    ],
)
def test_every_builtin_window_is_where_it_acts(name, sets):
    """Each built-in's declared window, against its own signal on a fine grid of [0, 8] s:
    zero outside the window, non-zero somewhere inside (``None``: zero everywhere)."""
    cfg = qj.paper().set("disturbance", name)
    for k, v in sets.items():
        cfg = cfg.set(f"disturbance.{k}", v)
    dist = cfg.disturbance
    w = dist.active_window()
    t = np.linspace(0.0, 8.0, 2001)
    out = jax.vmap(dist)(jnp.asarray(t))
    size = np.zeros_like(t) if out is None else sum(np.abs(np.asarray(x)).sum(axis=1) for x in out)
    if w is None:
        assert np.all(size == 0)
        return
    inside = (t >= w[0]) & (t <= w[1])
    assert np.all(size[~inside] == 0) and np.any(size[inside] > 0)


def test_a_window_after_the_run_really_changes_nothing(registered):
    """What the advice says is true: the late pulse leaves every index as without it."""
    registered("disturbance", Pulse)
    base = _short(qj.paper("mit"))
    with pytest.warns(qj.QuadjaxInertSettingWarning, match="pulse starts at 10 s"):
        late = qj.simulate(base.set("disturbance", "pulse").set("disturbance.start", 10.0), log=False).metrics
    none = qj.simulate(base, log=False).metrics
    early = qj.simulate(base.set("disturbance", "pulse"), log=False).metrics
    for a, b in zip(jax.tree_util.tree_leaves(late), jax.tree_util.tree_leaves(none)):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(early.l2_e, none.l2_e)  # the same pulse inside the run does act


# --- a model's own state, rotor speeds and cross-field check ------------------------------


class CountingState(NamedTuple):
    """The reduced model's state and a step counter the loop never reads."""

    pos: jax.Array  # (3,) [m]
    vel: jax.Array  # (3,) [m/s]
    ang: jax.Array  # (3,) [rad]
    rate: jax.Array  # (3,) [rad/s]
    steps: jax.Array  # () steps advanced


@qj.pytree_dataclass
class CountingReduced:
    """The reduced model on a state of its own that also counts its steps."""

    name = "counting"
    has_rotor_speeds = False
    reads = Reduced.reads
    force_reads = Reduced.force_reads
    limit: Any = qj.leaf(10.0, "a number that must stay below sim.position_limit", "m", check="positive")

    def init(self, plant, ini, zeros):
        s = Reduced().init(plant, ini, zeros)
        return CountingState(s.pos, s.vel, s.ang, s.rate, jnp.zeros((), zeros.dtype))

    def observe(self, state, tp):
        return Reduced().observe(state, tp)

    def angle_rates(self, ang, rate):
        return Reduced().angle_rates(ang, rate)

    def advance(self, cfg, state, a, u, tp, meas, dist, dt):
        plant = PlantState(state.pos, state.vel, state.ang, state.rate, jnp.zeros(4, state.pos.dtype))
        nxt, rotor, sat = Reduced().advance(cfg, plant, a, u, tp, meas, dist, dt)
        return CountingState(nxt.pos, nxt.vel, nxt.ang, nxt.rate, state.steps + 1), rotor, sat

    def check(self, cfg, key):
        lim, pl = np.asarray(self.limit), np.asarray(cfg.sim.position_limit)
        if not lim < pl:
            raise qj.ConfigError(f"{key}.limit", float(lim), f"must be < sim.position_limit = {float(pl):g}")


@pytest.fixture(scope="module")
def counting_runs():
    qj.register("model", CountingReduced)
    try:
        cfg = _short(qj.paper("mit"))
        ours = qj.simulate(cfg.set("model", "counting"))
        ref = qj.simulate(cfg)
    finally:
        qj.unregister("model", "counting")
    return cfg, ours, ref


def test_a_model_with_its_own_state_runs_through_simulate(counting_runs):
    cfg, ours, ref = counting_runs
    assert isinstance(ours.final.plant, CountingState)
    n = round(DURATION / 1e-3)
    assert int(ours.final.plant.steps) == n  # its own field went through every step
    # the same equations on another record: the same bits
    for a, b in zip(jax.tree_util.tree_leaves(ours.metrics), jax.tree_util.tree_leaves(ref.metrics)):
        np.testing.assert_array_equal(a, b)
    for f in ("position", "angles", "u", "kp", "rotor_speeds"):
        np.testing.assert_array_equal(getattr(ours.log, f), getattr(ref.log, f))


def test_has_rotor_speeds_decides_what_a_saved_run_keeps(counting_runs):
    cfg, ours, _ = counting_runs
    assert "rotor_speeds" not in npz_arrays(ours.log, CountingReduced())
    assert "position" in npz_arrays(ours.log, CountingReduced())

    @qj.pytree_dataclass
    class WithRotors(CountingReduced):
        has_rotor_speeds = True

    assert "rotor_speeds" in npz_arrays(ours.log, WithRotors())
    assert "rotor_speeds" in npz_arrays(ours.log, object())  # undeclared: whatever it returned is kept
    assert "rotor_speeds" not in npz_arrays(ours.log, qj.Reduced())
    assert "rotor_speeds" in npz_arrays(ours.log, qj.Full())


def test_validate_calls_a_new_variants_check():
    cfg = _short(qj.paper("mit")).replace(model=CountingReduced())
    validate(cfg)
    bad = cfg.replace(model=CountingReduced(limit=np.asarray(60.0)))
    with pytest.raises(qj.ConfigError, match=r"model\.limit.*must be < sim\.position_limit = 50"):
        validate(bad)
    validate(bad.set("sim.position_limit", 100.0))  # the rule is across fields
    # a traced value is not inspected (its shape was checked when it was set)
    jax.jit(lambda lim: validate(cfg.replace(model=CountingReduced(limit=lim))) or lim)(60.0)


def test_the_builtins_checks_moved_to_their_classes():
    """The three cross-field rules that ``validate`` special-cased, now on their classes
    (same keys and messages); called for every variant the config holds."""
    with pytest.raises(qj.ConfigError, match="classic twisting needs r1 > r2 > 0 on every axis") as info:
        validate(qj.paper("mit_twisting").set("mechanism.form", "classic").set("mechanism.r2", 0.01))
    assert info.value.key == "mechanism.r1"
    with pytest.raises(qj.ConfigError, match="must be strictly increasing") as info:
        validate(qj.paper().set("trajectory", "waypoints").set("trajectory.times", [0.0, 8.0, 8.0, 24.0, 32.0]))
    assert info.value.key == "trajectory.times"
    with pytest.raises(qj.ConfigError, match="must be >= 1") as info:
        validate(qj.paper().set("model", "full").set("plant.thrust_to_weight", 0.9))
    assert info.value.key == "plant.thrust_to_weight"
    validate(qj.paper().set("plant.thrust_to_weight", 0.9))  # the reduced model has no such rule
    assert not hasattr(qj.Reduced, "check")


def test_a_controller_with_aliases_replaces_the_paper_controllers():
    class FixedGains:  # only what expand_params reads of a controller
        name = "fixed_gains"
        aliases = {"kp": ("controller.kp",)}

    assert expand_params(["kp", "beta"], "mit_sm", FixedGains()) == [
        "controller.kp",
        "mechanism.beta_p",
        "mechanism.beta_v",
    ]
    with pytest.raises(qj.ConfigError, match="does not apply to controller 'fixed_gains'"):
        expand_params(["gamma"], "mit_sm", FixedGains())
    assert expand_params(["gamma"], "mit_sm", object()) == ["adapt.gamma_p", "adapt.gamma_d"]  # no aliases: the paper's


def test_validate_reaches_variants_in_a_tuple():
    """A static tuple of named objects (as the config's metrics) is walked too."""
    from quadjax.config._validate import variants

    @qj.pytree_dataclass
    class Holder:
        items: tuple = qj.static((), "named objects")

    class Named:
        name = "n"

    got = list(variants(Holder(items=(Named(), Named()))))
    assert [k for k, _ in got] == ["items[0]", "items[1]"]
    assert list(variants(Holder(items=(1, 2)))) == []
    keys = [k for k, _ in variants(qj.paper())]
    assert {"trajectory", "mechanism", "model", "adapt.regressor", "disturbance", "noise"} <= set(keys)
