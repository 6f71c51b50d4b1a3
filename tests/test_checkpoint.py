"""The checkpointed time scan (``qj.core.Checkpoint``): the same forward bits and the same
gradient whatever the scheme, and reverse-mode memory that grows as the square root of the
horizon once the segments are grouped into super-segments."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj

#: small segments so that a short run already has many of them: 0.3 s = 300 steps = 60
#: segments > 4, grouped isqrt(60) = 7 at a time (8 super-segments and 4 left over)
NESTED = qj.core.Checkpoint(segment=5, max_stored=4)
FLAT = qj.core.Checkpoint(segment=5, max_stored=None)


def _bits(tree):
    return [np.asarray(x).tobytes() for x in jax.tree_util.tree_leaves(tree)]


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_forward_bits_do_not_depend_on_the_scheme(dtype):
    cfg = qj.paper().set("sim.duration", 0.3).with_mechanism("mit_hosm")
    runs = [
        qj.simulate(cfg, log=False, dtype=dtype, checkpoint=ck).final
        for ck in (NESTED, FLAT, qj.core.Checkpoint(), None)
    ]
    for r in runs[1:]:
        assert _bits(r) == _bits(runs[0])


def _cost(T, ck):
    cfg = qj.paper().set("sim.duration", T).with_mechanism("mit_sm")

    def cost(lg):
        c = cfg.set("adapt.gamma_p", jnp.exp(lg[0])).set("reference.omega_n", jnp.exp(lg[1]))
        return jnp.sum(qj.simulate(c, log=False, dtype="float64", checkpoint=ck).metrics.l2_e)

    x0 = jnp.log(
        jnp.asarray([float(np.ravel(cfg.get("adapt.gamma_p"))[0]), float(np.ravel(cfg.get("reference.omega_n"))[0])])
    )
    return cost, x0


def test_gradient_does_not_depend_on_the_scheme():
    grads = []
    for ck in (NESTED, FLAT, None):
        cost, x0 = _cost(0.3, ck)
        grads.append(np.asarray(jax.jit(jax.grad(cost))(x0)))
    assert np.all(np.isfinite(grads[0])) and np.all(grads[0] != 0)
    for g in grads[1:]:
        np.testing.assert_allclose(grads[0], g, rtol=1e-12)


def _temp_bytes(T, ck):
    cost, x0 = _cost(T, ck)
    return jax.jit(jax.grad(cost)).lower(x0).compile().memory_analysis().temp_size_in_bytes


def test_reverse_memory_grows_as_sqrt_of_the_horizon():
    # XLA's own buffer accounting of the compiled gradient (no run): 16x the horizon
    # costs ~4x the temporaries when grouped, ~16x with one flat scan of segments
    short, long_ = 0.4, 6.4
    nested = _temp_bytes(long_, NESTED) / _temp_bytes(short, NESTED)
    flat = _temp_bytes(long_, FLAT) / _temp_bytes(short, FLAT)
    assert nested < 6.0, nested
    assert flat > 10.0, flat


def test_checkpoint_fields_checked():
    for bad in (0, -3, 2.5, True):
        with pytest.raises(ValueError, match="Checkpoint"):
            qj.core.Checkpoint(segment=bad)
        with pytest.raises(ValueError, match="Checkpoint"):
            qj.core.Checkpoint(max_stored=bad)
