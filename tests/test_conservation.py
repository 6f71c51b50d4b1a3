"""Conservation laws of the full model, checked where a closed form exists.

A torque-free, undamped body with spinning rotors conserves its world angular momentum
``L = R (I ω + Iw Ω_r e3)``; with the drive ``τz = d (w2² + w4² − w1² − w3²)`` rotors 1
and 3 spin about +z, so the rotors' net speed is ``Ω_r = w1 − w2 + w3 − w4``.  The
rotational kinetic energy ``½ ωᵀ I ω`` is conserved whatever the sign (the gyroscopic
term does no work), so only the momentum test can catch a sign error.  Without forces
(and g = 0) linear momentum is conserved, and with gravity alone the energy
``½ m v² + m g z`` is.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

import quadjax as qj
from quadjax.core._dynamics import PlantState, full_rhs, rotation

I_FREE = dict(ix=8.1e-3, iy=1.1e-2, iz=14.2e-3)  # distinct inertias: the body tumbles


def _free_body(**kw):
    """No thrust or torque (b = d = 0), no damping or drag; rotors still spin (Iw > 0)."""
    base = dict(mass=1.0, b=0.0, d=0.0, c1=0.0, k_rd=0.0, g=0.0, iw=1.04e-4, **I_FREE)
    base.update(kw)
    q = qj.Quad()
    return dataclasses.replace(q, **{k: np.asarray(v, dtype=np.float64) for k, v in base.items()})


def _state(ang, rate, vel=(0.0, 0.0, 0.0), pos=(0.0, 0.0, 0.0)):
    f = lambda x: jnp.asarray(x, dtype=jnp.float64)  # noqa: E731
    return PlantState(f(pos), f(vel), f(ang), f(rate), jnp.zeros(4, jnp.float64))


def _run(quad, s0, w, T=2.0, n=4000):
    w_sq = jnp.asarray(np.asarray(w) ** 2)
    integ = qj.core.RK4(substeps=n)
    return jax.jit(lambda s: integ(lambda y: full_rhs(quad, y, w_sq), s, T))(s0)


def _momentum(quad, s, w):
    I = np.diag([float(quad.ix), float(quad.iy), float(quad.iz)])
    om_r = w[0] - w[1] + w[2] - w[3]
    body = I @ np.asarray(s.rate) + float(quad.iw) * om_r * np.array([0.0, 0.0, 1.0])
    return np.asarray(rotation(s.ang)) @ body


def test_world_angular_momentum_is_conserved_with_spinning_rotors():
    quad = _free_body()
    w = np.array([900.0, 300.0, 700.0, 200.0])  # net rotor speed Ω_r = 1100 rad/s
    s0 = _state(ang=(0.3, -0.2, 0.5), rate=(2.0, -1.5, 1.0))
    s1 = _run(quad, s0, w)
    L0, L1 = _momentum(quad, s0, w), _momentum(quad, s1, w)
    np.testing.assert_allclose(L1, L0, rtol=1e-9, atol=1e-12)
    # the opposite sign convention drifts by a large fraction of |L|: the test can fail
    wrong = _momentum(quad, s1, -w) - _momentum(quad, s0, -w)
    assert np.linalg.norm(wrong) > 0.05 * np.linalg.norm(_momentum(quad, s0, -w))


def test_rotational_energy_is_conserved_torque_free():
    quad = _free_body()
    w = np.array([900.0, 300.0, 700.0, 200.0])
    s0 = _state(ang=(0.1, 0.4, -0.3), rate=(-1.0, 2.5, 0.7))
    s1 = _run(quad, s0, w)
    I = np.diag([float(quad.ix), float(quad.iy), float(quad.iz)])
    e = lambda s: 0.5 * np.asarray(s.rate) @ I @ np.asarray(s.rate)  # noqa: E731
    np.testing.assert_allclose(e(s1), e(s0), rtol=1e-10)


def test_linear_momentum_without_forces_and_energy_under_gravity():
    quad = _free_body()
    s0 = _state(ang=(0.2, 0.1, 0.0), rate=(0.5, 0.2, -0.3), vel=(1.0, -2.0, 0.5))
    s1 = _run(quad, s0, np.zeros(4))
    np.testing.assert_allclose(np.asarray(s1.vel), np.asarray(s0.vel), atol=1e-13)
    g = 9.81
    qg = _free_body(g=g)
    s1 = _run(qg, s0, np.zeros(4))
    energy = lambda s: 0.5 * float(np.asarray(s.vel) @ np.asarray(s.vel)) + g * float(s.pos[2])  # noqa: E731
    np.testing.assert_allclose(energy(s1), energy(s0), rtol=1e-10)
