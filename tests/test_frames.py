"""Rotor layouts as data (quadjax.core._frames): the allocation matrix and mixer of the X
layout against a hand-written closed form, the '+' layout through the general path against
the paper's own formulas bit for bit, torques against r × F, X-frame hover and roll, and
refused layouts."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.core import FRAMES, PLUS, Frame, X, allocation, c2, effectiveness, hover_speed, mixer
from quadjax.core._dynamics import PlantState, forces_torques, full_rhs, mix, net_rotor_speed

H = 1.0 / math.sqrt(2.0)


@pytest.fixture(autouse=True)
def _x64():
    with jax.enable_x64(True):
        yield


def _quad(frame="plus", **kw):
    return dataclasses.replace(qj.Quad(), frame=frame, **kw)


def test_x_allocation_matrix_is_the_closed_form():
    # rotors: 1 front-right, 2 back-right, 3 back-left, 4 front-left; 1 and 3 counter-clockwise
    expected = np.array(
        [
            [1.0, 1.0, 1.0, 1.0],  # S = Σ w²
            [-H, -H, H, H],  # τx/(l b): the left rotors 3, 4 lift the left side
            [-H, H, H, -H],  # τy/(l b): the back rotors 2, 3 pitch the nose down
            [-1.0, 1.0, -1.0, 1.0],  # τz/d: the clockwise rotors 2, 4 yaw the body left
        ]
    )
    np.testing.assert_allclose(allocation(X), expected, rtol=0, atol=1e-15)
    mixer_closed = 0.25 * np.array([[1, -1, -1, -1], [1, -1, 1, 1], [1, 1, 1, -1], [1, 1, -1, 1]], dtype=float)
    np.testing.assert_allclose(mixer(X), mixer_closed, rtol=0, atol=1e-15)
    np.testing.assert_allclose(effectiveness(X), (H, H, 1.0), rtol=1e-15)
    # the mixer inverts the allocation up to the effectiveness of each torque column
    np.testing.assert_allclose(allocation(X) @ mixer(X), np.diag([1.0, H, H, 1.0]), atol=1e-15)


def test_plus_mixer_is_the_papers_exactly():
    m = mixer(PLUS)
    paper = np.array([[0.25, 0, -0.5, -0.25], [0.25, -0.5, 0, 0.25], [0.25, 0, 0.5, -0.25], [0.25, 0.5, 0, 0.25]])
    assert np.array_equal(m, paper)
    assert effectiveness(PLUS) == (1.0, 1.0, 1.0)


def _old_mix(quad, thrust, u):  # the paper's '+' mixer as written before layouts were data
    s = thrust / quad.b
    uf, ut, up = u[0], u[1], u[2]
    return jnp.stack(
        [s / 4 - ut / 2 - up / 4, s / 4 - uf / 2 + up / 4, s / 4 + ut / 2 - up / 4, s / 4 + uf / 2 + up / 4]
    )


def _old_forces(quad, w_sq):
    thrust = quad.b * jnp.sum(w_sq)
    tx = quad.arm * quad.b * (w_sq[3] - w_sq[1])
    ty = quad.arm * quad.b * (w_sq[2] - w_sq[0])
    tz = quad.d * (w_sq[1] + w_sq[3] - w_sq[0] - w_sq[2])
    return thrust, jnp.stack([tx, ty, tz])


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_plus_layout_through_the_general_path_is_bit_identical(dtype):
    q = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), qj.Quad())
    rng = np.random.default_rng(0)
    for _ in range(20):
        thrust = jnp.asarray(rng.uniform(5, 15), dtype)
        u = jnp.asarray(rng.normal(0, 3e3, 3), dtype)
        w_sq = jnp.asarray(rng.uniform(3e4, 6e4, 4), dtype)
        for fn in (jax.jit, lambda f: f):
            assert np.array_equal(fn(mix)(q, thrust, u), fn(_old_mix)(q, thrust, u))
            a, b = fn(forces_torques)(q, w_sq), fn(_old_forces)(q, w_sq)
            assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
        w = jnp.sqrt(w_sq)
        assert np.array_equal(net_rotor_speed(q, w), w[0] - w[1] + w[2] - w[3])


@pytest.mark.parametrize("frame", ["plus", "x"])
def test_torques_are_r_cross_f(frame):
    """An independent torque: Σ r_i × (0, 0, b w_i²) plus the drag torque −s_i d w_i² e3."""
    q = _quad(frame)
    w_sq = np.array([4.1e4, 4.6e4, 3.9e4, 5.2e4])
    thrust, tau = forces_torques(q, jnp.asarray(w_sq))
    ref = np.zeros(3)
    for (x, y, s), w2 in zip(FRAMES[frame].rotors, w_sq):
        r = float(q.arm) * np.array([x, y, 0.0])
        ref += np.cross(r, [0.0, 0.0, float(q.b) * w2]) + np.array([0.0, 0.0, -s * float(q.d) * w2])
    np.testing.assert_allclose(np.asarray(tau), ref, rtol=1e-13, atol=1e-18)
    assert float(thrust) == pytest.approx(float(q.b) * w_sq.sum(), rel=1e-15)


def test_x_frame_hover_equilibrium():
    q = _quad("x")
    w_h = float(hover_speed(q))
    w_sq = mix(q, jnp.asarray(float(q.mass) * float(q.g)), jnp.zeros(3))
    np.testing.assert_allclose(np.asarray(w_sq), w_h**2, rtol=1e-14)  # all rotors at the hover speed
    z = jnp.zeros(3)
    st = PlantState(jnp.array([0.0, 0.0, 1.0]), z, z, z, jnp.full(4, w_h))
    d = full_rhs(q, st, w_sq)
    np.testing.assert_allclose(np.asarray(d.vel), 0.0, atol=1e-12)  # thrust balances weight
    np.testing.assert_allclose(np.asarray(d.rate), 0.0, atol=1e-12)  # zero torque, zero net rotor momentum
    _, tau = forces_torques(q, w_sq)
    np.testing.assert_allclose(np.asarray(tau), 0.0, atol=1e-15)


def test_x_frame_pure_roll_moves_the_left_and_right_pairs_opposite():
    q = _quad("x")
    t = float(q.mass) * float(q.g)
    u = 800.0
    dw = np.asarray(mix(q, jnp.asarray(t), jnp.array([u, 0.0, 0.0]))) - np.asarray(mix(q, jnp.asarray(t), jnp.zeros(3)))
    right, left = dw[[0, 1]], dw[[2, 3]]  # rotors 1, 2 at y < 0; 3, 4 at y > 0
    np.testing.assert_allclose(right, -u / 4, rtol=1e-12)
    np.testing.assert_allclose(left, u / 4, rtol=1e-12)
    _, tau = forces_torques(q, mix(q, jnp.asarray(t), jnp.array([u, 0.0, 0.0])))
    eff = np.asarray(c2(q))
    # the torque the reduced model assumes, C2 Ix u, with C2 = l b / (√2 Ix) for an X frame
    assert eff[0] == pytest.approx(float(q.arm) * float(q.b) / (math.sqrt(2.0) * float(q.ix)), rel=1e-14)
    np.testing.assert_allclose(np.asarray(tau), [eff[0] * float(q.ix) * u, 0.0, 0.0], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("frame", ["plus", "x"])
def test_full_and_reduced_models_agree_on_the_angular_acceleration(frame):
    """At rest, level, without damping or rotor inertia: the full model's ω̇ for the mixed
    speeds equals the reduced model's C2 u, on each axis."""
    q = _quad(frame, c1=np.asarray(0.0), iw=np.asarray(0.0))
    u = jnp.array([300.0, -500.0, 2000.0])
    w_sq = mix(q, jnp.asarray(float(q.mass) * float(q.g)), u)
    z = jnp.zeros(3)
    st = PlantState(jnp.array([0.0, 0.0, 1.0]), z, z, z, jnp.sqrt(w_sq))
    d = full_rhs(q, st, w_sq)
    np.testing.assert_allclose(np.asarray(d.rate), np.asarray(c2(q) * u), rtol=1e-10)


@pytest.mark.parametrize(
    "rotors, why",
    [
        (((1.0, 0.0, 1), (-1.0, 0.0, -1), (0.5, 0.0, 1), (-0.5, 0.0, -1)), "all on the x axis: no roll torque"),
        (((1.0, 0.0, 1), (0.0, -1.0, 1), (-1.0, 0.0, 1), (0.0, 1.0, 1)), "all spinning one way: yaw is thrust"),
    ],
)
def test_a_singular_layout_is_refused(rotors, why):
    with pytest.raises(qj.ConfigError, match="singular") as e:
        Frame("bad", rotors)
    assert "\n" not in str(e.value), why


def test_frame_key_and_its_error():
    cfg = qj.Config().set("quad.frame", "x")
    assert cfg.quad.frame == "x" and cfg.plant.frame == "x"
    with pytest.raises(qj.ConfigError) as e:
        qj.Config().set("quad.frame", "h")
    assert "'plus'" in str(e.value) and "'x'" in str(e.value) and "\n" not in str(e.value)


def test_an_unregistered_frame_set_by_hand_is_refused_before_compiling():
    q = dataclasses.replace(qj.Quad(), frame="hexa")
    cfg = qj.Config().replace(plant=q)
    with pytest.raises(qj.ConfigError, match="plant.frame") as e:
        qj.simulate(cfg.set("sim.duration", 0.01))
    assert "'plus'" in str(e.value) and "\n" not in str(e.value)
