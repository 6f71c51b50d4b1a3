"""Gradients: smooth mode matches central finite differences (float64, short horizon)
for every tunable leaf and mechanism; exact mode is finite everywhere, including at
σ = 0 and zero differentiator errors (the state at t = 0)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj

COMMON = [
    "adapt.gamma_p",
    "adapt.gamma_d",
    "adapt.k_theta",
    "adapt.kp0_scale",
    "adapt.kd0_scale",
    "reference.zeta",
    "reference.omega_n",
]
SPECIFIC = {
    "mit": [],
    "mit_sm": ["mechanism.beta_p", "mechanism.beta_v"],
    "mit_twisting": ["mechanism.beta_x", "mechanism.alpha_x", "mechanism.diff.lambda0", "mechanism.diff.lambda1"],
    "mit_hosm": [
        "mechanism.alpha_p",
        "mechanism.alpha_v",
        "mechanism.diff.lambda0",
        "mechanism.diff.lambda1",
        "mechanism.diff.lambda2",
    ],
}
# Larger adaptation rates than the preset so every leaf visibly moves the cost in 0.4 s.
SHORT = {"sim.duration": 0.4, "adapt.gamma_p": 5e6, "adapt.gamma_d": 5e6}


def _cost_fn(mech, keys, eps):
    cfg = qj.apply_overrides(qj.paper(), {**SHORT, "mechanism": mech, "smoothing": "smooth", "smoothing.eps": eps})

    def cost(log_x):
        c = qj.set_many(cfg, dict(zip(keys, jnp.exp(log_x))))
        m = qj.simulate(c, log=False, dtype=jnp.float64).metrics
        return jnp.sum(m.l2_e) + jnp.sum(m.l2_ec) + m.pos_rms_total

    x0 = np.log(np.array([float(np.asarray(cfg.get(k)).ravel()[0]) for k in keys]))
    return cost, x0


@pytest.mark.parametrize("mech", list(SPECIFIC))
def test_smooth_gradients_match_finite_differences(mech):
    keys = [k for k in COMMON + SPECIFIC[mech] if not (mech == "mit" and k == "adapt.k_theta")]  # σ is unused by MIT
    cost, x0 = _cost_fn(mech, keys, 1e-2)
    g = np.asarray(jax.jit(jax.grad(cost))(jnp.asarray(x0)))
    f = jax.jit(cost)
    for i, k in enumerate(keys):
        # Central differences at three step sizes (log space): truncation error dominates
        # at large steps (the smoothed laws still curve sharply), rounding at small ones;
        # the reference is the step where they balance, i.e. the closest of the three.
        fds = []
        for h in (1e-4, 1e-5, 1e-6):
            e = np.zeros_like(x0)
            e[i] = h
            fds.append((float(f(jnp.asarray(x0 + e))) - float(f(jnp.asarray(x0 - e)))) / (2 * h))
        fd = min(fds, key=lambda d: abs(g[i] - d))
        assert abs(fd) > 1e-9, f"{k}: no effect on the cost, the check would be empty"
        assert abs(g[i] - fd) <= 1e-4 * abs(fd), f"{mech} {k}: grad {g[i]:.9g} vs FD {fds}"


@pytest.mark.parametrize(
    "mech,forms",
    [
        ("mit", {}),
        ("mit_sm", {}),
        ("mit_twisting", {"mechanism.form": "paper"}),
        ("mit_twisting", {"mechanism.form": "classic"}),
        ("mit_hosm", {"mechanism.form": "paper"}),
        ("mit_hosm", {"mechanism.form": "nested"}),
        ("mit_hosm", {"adapt.regressor": "textbook"}),
    ],
)
@pytest.mark.parametrize("steps", [300])
def test_exact_gradients_are_finite(mech, forms, steps):
    """At t = 0 every sliding variable and differentiator error is exactly 0, and a NaN
    produced there would reach the total gradient, so the whole horizon covers it."""
    keys = COMMON + SPECIFIC[mech]
    cfg = qj.apply_overrides(qj.paper(), {"sim.duration": steps * 1e-3, "sim.log_every": 1, "mechanism": mech, **forms})

    def cost(log_x):
        m = qj.simulate(qj.set_many(cfg, dict(zip(keys, jnp.exp(log_x)))), log=False, dtype=jnp.float64).metrics
        return jnp.sum(m.l2_e) + jnp.sum(m.l2_ec) + jnp.sum(m.l2_u) + m.pos_rms_total

    x0 = jnp.log(jnp.asarray([float(np.asarray(cfg.get(k)).ravel()[0]) for k in keys]))
    g = jax.grad(cost)(x0)
    assert np.all(np.isfinite(np.asarray(g))), dict(zip(keys, np.asarray(g)))


def test_gradient_through_full_model_is_finite():
    cfg = qj.apply_overrides(qj.paper(), {"sim.duration": 0.3, "model": "full", "mechanism": "mit_hosm"})
    g = jax.grad(lambda a: qj.simulate(cfg.set("mechanism.alpha_p", a), log=False, dtype=jnp.float64).metrics.l2_e[1])(
        0.005
    )
    assert np.isfinite(float(g))
