"""Forward- and reverse-mode gradients of a closed-loop cost (``value_and_grad``)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.studies import gradient_mode, value_and_grad

KEYS = ("adapt.gamma_p", "mechanism.alpha_p", "reference.omega_n")


def _cost():
    cfg = qj.apply_overrides(
        qj.paper(), {"sim.duration": 0.25, "mechanism": "mit_hosm", "smoothing.kind": "smooth", "smoothing.eps": 1e-2}
    )
    weights = qj.studies.CostWeights()

    def cost(theta, scale):
        c = cfg
        for j, k in enumerate(KEYS):
            c = c.set(k, jnp.exp(theta[j]))
        return scale * qj.studies.tuning_cost(qj.simulate(c, log=False).metrics, c, weights)

    x0 = np.log([float(np.asarray(cfg.get(k)).ravel()[0]) for k in KEYS])
    return cost, jnp.asarray(x0)


@pytest.fixture(scope="module")
def grads():
    cost, x0 = _cost()
    out = {m: jax.jit(value_and_grad(cost, m))(x0, 1.0) for m in ("forward", "reverse", "auto")}
    return cost, x0, out


def test_forward_equals_reverse(grads):
    _, _, out = grads
    (vf, gf), (vr, gr) = out["forward"], out["reverse"]
    assert float(vf) == float(vr)  # the same forward run
    np.testing.assert_allclose(np.asarray(gf), np.asarray(gr), rtol=1e-10, atol=0)
    assert np.all(np.abs(np.asarray(gr)) > 0)  # every key matters on this horizon


def test_both_match_central_differences(grads):
    cost, x0, out = grads
    f = jax.jit(cost)

    def central(j, h):
        return (float(f(x0.at[j].add(h), 1.0)) - float(f(x0.at[j].add(-h), 1.0))) / (2 * h)

    h = 1e-3  # Richardson: O(h^4) truncation, rounding ~1e-13 / h
    fd = np.array([(4 * central(j, h / 2) - central(j, h)) / 3 for j in range(len(KEYS))])
    for m in ("forward", "reverse"):
        np.testing.assert_allclose(np.asarray(out[m][1]), fd, rtol=1e-6)


def test_auto_picks_forward_for_few_leaves(grads):
    _, _, out = grads
    assert gradient_mode("auto", len(KEYS)) == "forward"
    assert np.asarray(out["auto"][1]).tobytes() == np.asarray(out["forward"][1]).tobytes()
    assert gradient_mode("auto", 9) == "reverse" and gradient_mode("auto", 3, batch=64) == "reverse"
    assert gradient_mode("reverse", 1) == "reverse" and gradient_mode("forward", 100) == "forward"


def test_pytree_parameters_and_extra_args():
    def f(p, a):
        return jnp.sum(jnp.sin(p["x"]) * p["y"][0]) * a

    p = {"x": jnp.array([0.1, 0.2, 0.3]), "y": jnp.array([2.0])}
    for m in ("forward", "reverse"):
        v, g = value_and_grad(f, m)(p, 3.0)
        assert float(v) == pytest.approx(3.0 * 2.0 * float(np.sum(np.sin([0.1, 0.2, 0.3]))), rel=1e-15)
        np.testing.assert_allclose(np.asarray(g["x"]), 6.0 * np.cos([0.1, 0.2, 0.3]), rtol=1e-15)
        np.testing.assert_allclose(np.asarray(g["y"]), [3.0 * np.sum(np.sin([0.1, 0.2, 0.3]))], rtol=1e-15)


def test_bad_mode_is_a_config_error():
    with pytest.raises(qj.ConfigError, match="grad_mode"):
        value_and_grad(lambda x: x, "sideways")


def test_tune_same_path_in_both_modes():
    cfg = qj.paper().set("sim.duration", 0.2).with_mechanism("mit_sm")
    kw = dict(steps=2, eval_every=1, progress=False, smoothing=(1e-2, 1e-2))
    a = qj.tune(cfg, ["beta"], grad_mode="forward", **kw)
    b = qj.tune(cfg, ["beta"], grad_mode="reverse", **kw)
    for k in a.tuned_values:
        assert a.tuned_values[k] == pytest.approx(b.tuned_values[k], rel=1e-9)
    assert a.tuned_cost == pytest.approx(b.tuned_cost, rel=1e-9)
    with pytest.raises(qj.ConfigError, match="grad_mode"):
        qj.tune(cfg, ["beta"], grad_mode="nope", **kw)
