"""JAX transformations: jit ≡ eager, vmap ≡ loop, float32 ≈ float64, finite and correct
gradients, no recompilation for new numbers (STYLE: "numbers are leaves")."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj

MECHANISMS = tuple(qj.FAMILIES["mechanism"])  # every registered mechanism, at collection


def _short(cfg, duration, **sim):
    # Durations give N = round(T/dt) a perfect square: the checkpointed scan of log=False
    # runs then has no remainder scan, i.e. one copy of the step to compile, not two.
    return qj.set_many(cfg, {"sim.duration": duration, **{f"sim.{k}": v for k, v in sim.items()}})


def _assert_trees_close(a, b, rtol, atol=0.0):
    la, ta = jax.tree_util.tree_flatten_with_path(a)
    lb, tb = jax.tree_util.tree_flatten(b)
    assert ta == tb
    for (path, x), y in zip(la, lb):
        np.testing.assert_allclose(
            np.asarray(x), np.asarray(y), rtol=rtol, atol=atol, err_msg=jax.tree_util.keystr(path)
        )


# ------------------------------------------------------------------ jit vs eager


@pytest.mark.parametrize(
    "mechanism, model",
    [("mit", "reduced"), ("mit_sm", "full"), ("mit_twisting", "reduced"), ("mit_hosm", "reduced")],
)
def test_jit_equals_eager(mechanism, model):
    """The compiled scan vs the same Python code run op by op (``jax.disable_jit`` turns
    ``lax.scan`` into a Python loop); every mechanism, and the full model once.  The final
    state holds every state and every running sum, so comparing it and the metrics
    compares the whole run.  Only rounding may differ (XLA fusion and reassociation)."""
    cfg = _short(qj.paper().with_mechanism(mechanism).with_model(model), 0.016)
    fast = qj.simulate(cfg, log=False)
    with jax.disable_jit():
        slow = qj.simulate(cfg, log=False, jit=False)
    _assert_trees_close(fast.metrics, slow.metrics, rtol=1e-11)
    _assert_trees_close(fast.final, slow.final, rtol=1e-10, atol=1e-13)
    # the run is not trivially at rest: the gains have adapted
    assert np.all(np.asarray(fast.final.adaptive.kappa_p) != np.asarray(qj.config.init_state(cfg).adaptive.kappa_p))


# ------------------------------------------------------------------ vmap vs loop


def _stack(cfgs):
    return jax.tree_util.tree_map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *cfgs)


def _batch_vs_loop(cfgs):
    batched = jax.vmap(lambda c: qj.simulate(c, log=False).metrics)(_stack(cfgs))
    for i, c in enumerate(cfgs):
        one = qj.simulate(c, log=False).metrics
        _assert_trees_close(jax.tree_util.tree_map(lambda x, i=i: x[i], batched), one, rtol=1e-10, atol=1e-14)
    return batched


class _CompileCounter:
    """Counts XLA backend compilations (``jax.monitoring`` events) inside a ``with``."""

    EVENT = "/jax/core/compile/backend_compile_duration"

    def __enter__(self):
        self.n = 0
        jax.monitoring.register_event_duration_secs_listener(self._on)
        return self

    def _on(self, event, duration, **kwargs):
        if event == self.EVENT:
            self.n += 1

    def __exit__(self, *exc):
        jax.monitoring.unregister_event_duration_listener(self._on)


def test_vmap_equals_loop_and_numbers_do_not_recompile():
    """MIT-SM with three (βp, βv, ωn) triples: vmap over the stacked configs vs one run each.
    The single runs differ only in leaves, so after the first one compiles, the others
    compile nothing; a new static choice (the twisting form) does compile (the counter
    works)."""
    base = _short(qj.paper().with_mechanism("mit_sm"), 0.9)
    cfgs = [
        qj.set_many(base, {"mechanism.beta_p": bp, "mechanism.beta_v": bv, "reference.omega_n": wn})
        for bp, bv, wn in [(0.005, 0.005, 5.0), (0.02, 0.001, 4.0), (0.001, 0.03, 6.5)]
    ]
    batched = _batch_vs_loop(cfgs)  # compiles the single run once
    with _CompileCounter() as numbers:
        for c in cfgs:
            qj.simulate(qj.set_many(c, {"adapt.gamma_p": 6e4, "quad.c1": 0.4}), log=False)
    assert numbers.n == 0
    with _CompileCounter() as choice:
        qj.simulate(cfgs[0].set("adapt.regressor", "textbook"), log=False)
    assert choice.n >= 1
    l2 = np.asarray(batched.l2_e)
    assert np.all(np.abs(np.diff(l2, axis=0)) > 1e-6)  # the three cases really differ


def test_numbers_are_traced_leaves_under_jit():
    """A jitted function of the numbers (set through the key paths under tracing) is
    traced once for any values; the values do reach the result."""
    traces = []
    base = _short(qj.paper().with_mechanism("mit_sm"), 0.9)

    @jax.jit
    def run(beta_p, omega_n):
        traces.append(1)  # a Python side effect: runs only while tracing
        cfg = base.set("mechanism.beta_p", beta_p).set("reference.omega_n", omega_n)
        return qj.simulate(cfg, log=False).metrics.l2_e

    outs = [np.asarray(run(jnp.full(3, bp), jnp.asarray(wn))) for bp, wn in [(0.005, 5.0), (0.02, 4.0), (0.001, 6.5)]]
    assert len(traces) == 1
    assert np.all(np.abs(np.diff(np.stack(outs), axis=0)) > 1e-6)
    direct = qj.simulate(qj.set_many(base, {"mechanism.beta_p": 0.02, "reference.omega_n": 4.0}), log=False)
    np.testing.assert_allclose(outs[1], np.asarray(direct.metrics.l2_e), rtol=1e-12)


# ---------------------------------------------------------------- float32 vs float64


@pytest.mark.parametrize("mechanism", MECHANISMS)
def test_float32_matches_float64_paper_preset(mechanism):
    """The paper preset, full 40 s horizon, reduced model: thanks to the normalised gains
    (SPEC §12) every L2 index in float32 is within 1 % of float64."""
    cfg = qj.paper().with_mechanism(mechanism)
    assert cfg.sim.duration == 40.0
    m32 = qj.simulate(cfg, log=False, dtype=jnp.float32).metrics
    m64 = qj.simulate(cfg, log=False, dtype=jnp.float64).metrics
    assert m32.l2_e.dtype == jnp.float32 and m64.l2_e.dtype == jnp.float64
    assert bool(m32.ok) and bool(m64.ok)
    for name in ("l2_e", "l2_ec", "l2_u"):
        np.testing.assert_allclose(
            np.asarray(getattr(m32, name), np.float64), getattr(m64, name), rtol=1e-2, err_msg=name
        )
    # z is not simulated in the reduced model (its RMS is exactly 0): compare x and y
    np.testing.assert_allclose(np.asarray(m32.pos_rms[:2], np.float64), m64.pos_rms[:2], rtol=1e-2)


# ------------------------------------------------------------------------ gradients


def _loss(cfg):
    """Every L2 index, including the ones identically 0 (z in the reduced model)."""
    m = qj.simulate(cfg, log=False).metrics
    return jnp.sum(m.l2_e) + 0.1 * jnp.sum(m.l2_ec) + 1e-4 * jnp.sum(m.l2_u) + jnp.sum(m.pos_rms)


# One jitted gradient for the module: its cache is keyed on the static choices only, so
# the finite-gradient and finite-difference tests of a mechanism share one compile.
_grad = jax.jit(jax.grad(_loss))

#: the mechanism's own gain whose gradient must be non-zero (MIT has none: its rate)
OWN_GAIN = {
    "mit": "adapt.gamma_p",
    "mit_sm": "mechanism.beta_p",
    "mit_twisting": "mechanism.beta_x",
    "mit_hosm": "mechanism.alpha_p",
}


def _grad_cfg(mechanism, duration=0.4):
    cfg = _short(qj.paper().with_mechanism(mechanism), duration)
    if mechanism == "mit":
        # MIT itself is smooth; its case carries the full model's own square roots instead:
        # a 2 rad yaw step makes the mixer ask for negative w² on two rotors, clipped to 0
        # (w = √0), while roll and pitch errors stay exactly 0 (L2 = √0).
        cfg = cfg.with_model("full").set(
            "trajectory", qj.Hover(position=np.array([0.0, 0.0, 1.0]), yaw=np.asarray(2.0))
        )
    return cfg


@pytest.mark.parametrize("mechanism", MECHANISMS)
def test_exact_mode_gradients_are_finite(mechanism):
    """Exact smoothing: exact sign and |x|^p, hit exactly at 0 at t = 0 (σ(0) = 0, the
    differentiators start at 0), and √ of identically-zero indices (z RMS of the reduced
    model).  The gradient w.r.t. *every* leaf of the config must be finite, and the
    mechanism's own gain must have a non-zero gradient (the path is not cut)."""
    cfg = _grad_cfg(mechanism)
    assert isinstance(cfg.smoothing, qj.Exact)
    if mechanism == "mit":
        r = qj.simulate(cfg, log=True)
        assert float(np.min(np.asarray(r.log.rotor_speeds))) == 0.0  # a rotor really is at 0
        np.testing.assert_array_equal(np.asarray(r.metrics.l2_e[:2]), 0.0)
    g = _grad(cfg)
    bad = [jax.tree_util.keystr(p) for p, x in jax.tree_util.tree_leaves_with_path(g) if not np.all(np.isfinite(x))]
    assert not bad, bad
    own = qj.get_value(g, OWN_GAIN.get(mechanism, "adapt.gamma_p"))
    assert np.any(np.abs(np.asarray(own)) > 0), own
    assert np.any(np.abs(np.asarray(g.reference.omega_n)) > 0)


def _directional_fd(cfg, direction, h):
    plus = jax.tree_util.tree_map(lambda x, d: x + h * d, cfg, direction)  # float leaves only (all are)
    minus = jax.tree_util.tree_map(lambda x, d: x - h * d, cfg, direction)
    return (float(_loss(plus)) - float(_loss(minus))) / (2 * h)


def _direction(cfg, scales):
    """A tangent along a few leaves, each scaled to its own magnitude (a tangent is not a
    config: its entries may be negative, so it is built with dataclasses.replace)."""
    d = jax.tree_util.tree_map(lambda x: np.zeros_like(np.asarray(x)), cfg)
    for (section, field), s in scales.items():
        sec = getattr(d, section)
        d = d.replace(
            **{section: dataclasses.replace(sec, **{field: np.broadcast_to(s, np.shape(getattr(sec, field))).copy()})}
        )
    return d


def test_gradient_equals_central_differences():
    """Reverse-mode directional derivative vs central finite differences along a direction
    mixing ωn, ζ, the adaptation rate, C1 (nominal and simulated vehicle) and the
    outer-loop kp, for MIT-HOSM with the smooth surrogates (ε > 0, the tuning setting;
    exact mode is only piecewise smooth).  (The smooth surrogates are a static choice, so
    this compiles its own gradient.)"""
    cfg = _grad_cfg("mit_hosm").set("smoothing", "smooth").set("smoothing.eps", 0.05)
    direction = _direction(
        cfg,
        {
            ("reference", "omega_n"): np.array([0.5, -0.3, 0.4]),
            ("reference", "zeta"): np.array([0.05, 0.03, -0.04]),
            ("adapt", "gamma_p"): np.array([1e4, -5e3, 2e4]),
            ("quad", "c1"): 0.1,
            ("plant", "c1"): 0.1,
            ("planner", "kp_x"): 0.2,
        },
    )
    g = _grad(cfg)
    ad = sum(
        float(np.sum(np.asarray(a) * np.asarray(b)))
        for a, b in zip(jax.tree_util.tree_leaves(g), jax.tree_util.tree_leaves(direction))
    )
    fd = _directional_fd(cfg, direction, 1e-4)
    fd2 = _directional_fd(cfg, direction, 2e-4)
    assert abs(fd - fd2) < 1e-3 * abs(fd)  # the finite difference itself has converged
    np.testing.assert_allclose(ad, fd, rtol=1e-4)
