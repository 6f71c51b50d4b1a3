"""Inputs that 0.1.0 accepted silently (or mishandled) now give one clear ``ConfigError``
naming key, value and what is allowed, before anything compiles, or do the right thing."""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj

DURATION = 0.6


def _short(cfg):
    return qj.set_many(cfg, {"sim.duration": DURATION, "sim.log_every": 10})


def _indices(cfg, **kw):
    m = qj.simulate(cfg, log=False, **kw).metrics
    return {k: np.asarray(v) for k, v in m._asdict().items() if k != "partial"}  # partial: the same numbers if ok


def _assert_same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def _differs(a, b, keys=("l2_e", "l2_ec", "l2_u")):
    return any(np.any(a[k] != b[k]) for k in keys)


class _CompileCounter:
    """Counts XLA backend compilations (``jax.monitoring`` events) inside a ``with``."""

    def __enter__(self):
        self.n = 0
        jax.monitoring.register_event_duration_secs_listener(self._on)
        return self

    def _on(self, event, duration, **kwargs):
        self.n += event == "/jax/core/compile/backend_compile_duration"

    def __exit__(self, *exc):
        jax.monitoring.unregister_event_duration_listener(self._on)


def _error(fn, *args, **kwargs) -> qj.ConfigError:
    """The ConfigError ``fn`` raises (one line), with no compilation before it."""
    qj.core.float_dtype()  # reading the default dtype compiles a constant once per process: not the run
    with _CompileCounter() as compiles, pytest.raises(qj.ConfigError) as info:
        fn(*args, **kwargs)
    assert compiles.n == 0, "the error came after compiling"
    msg = str(info.value)
    assert "\n" not in msg, msg
    return info.value


@pytest.fixture(scope="module")
def base():
    return _short(qj.paper())


@pytest.fixture(scope="module")
def exact(base):
    return _indices(base)


# ----------------------------------------------------------------- variant names


def test_unknown_model_lists_the_models(base):
    err = _error(lambda: qj.simulate(base.with_model("6dof")))
    assert err.key == "model" and err.value == "6dof"
    for name in qj.FAMILIES["model"]:
        assert repr(name) in str(err), err
    assert "'reduced'" in str(err) and "'full'" in str(err)


def test_unknown_mechanism_lists_the_four(base):
    err = _error(base.with_mechanism, "hosm")
    assert err.key == "mechanism"
    for name in ("mit", "mit_sm", "mit_twisting", "mit_hosm"):
        assert repr(name) in str(err), err


def test_a_name_where_an_object_belongs_is_refused_by_simulate(base):
    """``replace`` does not validate; ``simulate`` does, before compiling."""
    for field, name in (("mechanism", "mit"), ("model", "full"), ("smoothing", "smooth")):
        err = _error(qj.simulate, base.replace(**{field: name}))
        assert err.key == field and "object" in err.allowed, err


# --------------------------------------------------------------------- smoothing


def test_smoothing_keys_really_smooth(base, exact):
    by_keys = base.set("smoothing", "smooth").set("smoothing.eps", 0.05)
    assert isinstance(by_keys.smoothing, qj.Smooth) and float(by_keys.get("smoothing.eps")) == 0.05
    by_object = _short(qj.paper().set("smoothing", qj.Smooth(eps=0.05)))
    with pytest.warns(qj.QuadjaxDeprecationWarning, match="sim.smoothing"):
        legacy = _short(qj.apply_overrides(qj.paper(), {"sim.smoothing": 0.05}))
    assert isinstance(legacy.smoothing, qj.Smooth)
    a, b, c = _indices(by_keys), _indices(by_object), _indices(legacy)
    assert _differs(a, exact)  # it smooths
    _assert_same(a, b)
    _assert_same(a, c)  # the 0.1.0 key means the same
    # and the 0.1.0 "off" is the exact mode
    with pytest.warns(qj.QuadjaxDeprecationWarning):
        off = qj.apply_overrides(qj.paper(), {"sim.smoothing": 0.0})
    assert isinstance(off.smoothing, qj.Exact)


def test_smoothing_eps_is_checked(base):
    smooth = base.set("smoothing", "smooth")
    for bad in (-0.1, float("nan"), float("inf"), [0.1, 0.1]):
        assert _error(smooth.set, "smoothing.eps", bad).key == "smoothing.eps"
    err = _error(base.set, "smoothing.eps", 0.05)  # Exact has no ε: say how to get one
    assert "smoothing.kind" in str(err)


# ------------------------------------------------------------------ the vehicles


def test_plant_mass_is_the_simulated_vehicle_only():
    cfg = qj.paper().set("plant.mass", 1.2)
    assert float(cfg.get("plant.mass")) == 1.2
    assert float(cfg.get("quad.mass")) == 1.0 and float(qj.paper().get("quad.mass")) == 1.0
    assert float(cfg.quad.mass) == 1.0  # the controller's nominal vehicle is unchanged
    # Full model: the altitude loop is designed for 1 kg and now lifts 1.2 kg
    full = _short(qj.paper().with_model("full"))
    heavy = full.set("plant.mass", 1.2)
    a, b = qj.simulate(full, log=True), qj.simulate(heavy, log=True)
    sag_nominal = np.abs(np.asarray(a.log.position[:, 2] - a.log.position_desired[:, 2])).max()
    sag_heavy = np.abs(np.asarray(b.log.position[:, 2] - b.log.position_desired[:, 2])).max()
    assert sag_heavy > 10 * sag_nominal + 1e-3
    # Reduced model: mass enters only through external forces (Eqs 6–7 are mass-free),
    # so without a disturbance the run is the nominal one, with a force it is not.
    red = _short(qj.paper())
    _assert_same(_indices(red), _indices(red.set("plant.mass", 1.2)))
    pushed = red.set("disturbance", "constant").set("disturbance.force", [0.3, -0.2, 0.0])
    assert _differs(_indices(pushed), _indices(pushed.set("plant.mass", 1.2)), keys=("pos_rms",))


def test_quad_keys_move_the_plant_where_it_follows():
    both = qj.paper().set("quad.mass", 1.3)
    assert float(both.get("quad.mass")) == 1.3 and float(both.get("plant.mass")) == 1.3
    mismatch = qj.paper().set("plant.mass", 1.2).set("quad.mass", 1.3)
    assert float(mismatch.get("quad.mass")) == 1.3 and float(mismatch.get("plant.mass")) == 1.2
    # a field the plant does not override still follows
    other = mismatch.set("quad.ix", 9e-3)
    assert float(other.get("plant.ix")) == 9e-3 and float(other.get("plant.mass")) == 1.2


def test_config_plant_defaults_to_its_quad():
    q = qj.os4().quad
    cfg = qj.Config(quad=q)
    assert cfg.plant is q
    assert float(cfg.get("plant.mass")) == 0.65
    c = qj.Config()
    assert c.plant is c.quad
    assert qj.Config(quad=q, plant=qj.Quad()).plant is not q  # an explicit plant is kept


# ------------------------------------------------------------------ trajectories


def test_custom_trajectory_simulates(base):
    """A Custom trajectory written as the paper's circle reproduces the Circle run."""

    def circle(t):
        w = 0.5
        pos = jnp.stack([2.0 * jnp.cos(w * t), 2.0 * jnp.sin(w * t), 1.0 + 0.0 * t])
        return pos, jnp.radians(5.0) + 0.0 * t

    cfg = base.set("trajectory", qj.Custom(circle))
    assert isinstance(cfg.trajectory, qj.Custom)
    a, b = _indices(cfg), _indices(base)
    for k in ("l2_e", "l2_ec", "l2_u", "pos_rms"):
        np.testing.assert_allclose(a[k], b[k], rtol=1e-9, atol=1e-12, err_msg=k)


def test_bad_trajectory_names_the_kinds(base):
    err = _error(base.set, "trajectory", 5)
    assert err.key == "trajectory"
    for name in qj.FAMILIES["trajectory"]:
        assert repr(name) in str(err), err
    assert "'circle'" in str(err)


# ----------------------------------------------------------- numbers and shapes


def test_list_for_a_per_axis_gain(base):
    lst = base.set("adapt.gamma_p", [4e5, 4e5, 4e5])
    one = base.set("adapt.gamma_p", 4e5)
    np.testing.assert_array_equal(lst.get("adapt.gamma_p"), np.full(3, 4e5))
    np.testing.assert_array_equal(lst.get("adapt.gamma_p"), one.get("adapt.gamma_p"))
    _assert_same(_indices(lst), _indices(one))
    assert _differs(_indices(one), _indices(base))
    for bad in ([4e5, 4e5], [4e5] * 4, [[4e5] * 3]):
        err = _error(base.set, "adapt.gamma_p", bad)
        assert err.key == "adapt.gamma_p" and "list of 3" in err.allowed, err


def test_misspelt_key_lists_the_valid_keys(base):
    err = _error(base.set, "adapt.gama_p", 1)
    assert err.key == "adapt.gama_p"
    for k in ("adapt.gamma_p", "adapt.gamma_d", "adapt.k_theta"):
        assert k in str(err), err
    assert _error(base.set, "adaptation.gamma_p", 1).key == "adaptation.gamma_p"


@pytest.mark.parametrize(
    "key",
    [
        "adapt.gamma_p",
        "reference.omega_n",
        "mechanism.alpha_p",
        "quad.mass",
        "plant.ix",
        "sim.tilt_limit",
        "mechanism.diff.lambda1",
    ],
)
@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), -float("inf")])
def test_bad_numbers_are_refused(base, key, bad):
    err = _error(base.set, key, bad)
    assert err.key == key
    # as a NumPy scalar, and hidden in one axis of a per-axis list
    assert _error(base.set, key, np.float64(bad)).key == key
    if np.ndim(base.get(key)):
        assert _error(base.set, key, [1.0, bad, 1.0]).key == key


def test_bad_numbers_in_a_replaced_record_are_refused_by_simulate(base):
    ref = qj.core.Reference(zeta=np.full(3, 0.8), omega_n=np.array([5.0, -5.0, 5.0]))
    err = _error(qj.simulate, base.replace(reference=ref))
    assert err.key == "reference.omega_n"


def test_traced_values_are_shape_checked(base):
    def run(v, key="adapt.gamma_p"):
        return qj.simulate(base.set(key, v), log=False).metrics.l2_e

    for transform, bad in ((jax.jit, jnp.ones(2)), (jax.vmap, jnp.ones((4, 2)))):
        with pytest.raises(qj.ConfigError, match="adapt.gamma_p") as info:
            transform(run)(bad)
        assert "(3,)" in str(info.value)
    # the right shapes work and equal the concrete runs
    gammas = jnp.array([2e4, 5e4, 8e4])
    batched = np.asarray(jax.vmap(run)(gammas))  # scalar per member: broadcast to the axes
    jitted = np.asarray(jax.jit(run)(jnp.full(3, 8e4)))
    for i, g in enumerate(gammas):
        np.testing.assert_allclose(batched[i], _indices(base.set("adapt.gamma_p", float(g)))["l2_e"], rtol=1e-10)
    np.testing.assert_allclose(jitted, batched[2], rtol=1e-10)
    # a static field cannot be traced
    with pytest.raises(qj.ConfigError, match="sim.duration"):
        jax.jit(lambda d: base.set("sim.duration", d))(1.0)


def test_legacy_keys_warn_once_and_translate(base):
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        cfg = qj.apply_overrides(qj.paper(), {"adapt.mechanism": "mit_sm", "sm.beta_p": 0.02})
    assert [w.category for w in rec] == [qj.QuadjaxDeprecationWarning] * len(rec) and rec
    assert cfg.get("mechanism.kind") == "mit_sm"
    np.testing.assert_array_equal(cfg.get("mechanism.beta_p"), np.full(3, 0.02))
