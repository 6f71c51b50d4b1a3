"""Plant models against closed forms and independent NumPy formulas (SPEC §2–§3, §8).

Nothing here is checked against numbers produced by the same code: the expected values
come from elementary rotations, Euler's rigid-body equations in vector form, the
small-angle expansions of SPEC Eqs 6–7, free-fall kinematics, and SciPy's DOP853.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
from jax.flatten_util import ravel_pytree

import quadjax as qj

# The plant right-hand sides are the physics under test; they have no public name.
from quadjax.core._dynamics import PlantState, euler_rates, full_rhs, reduced_rhs, rotation

QUAD = qj.paper().quad
M, G, L_ARM, B, D = (float(getattr(QUAD, k)) for k in ("mass", "g", "arm", "b", "d"))
I_DIAG = np.array([float(QUAD.ix), float(QUAD.iy), float(QUAD.iz)])
IW, C1 = float(QUAD.iw), float(QUAD.c1)
HOVER = M * G / (4 * B)  # hover speed squared, from T = 4 b w² = m g
C2 = np.array([L_ARM * B / I_DIAG[0], L_ARM * B / I_DIAG[1], D / I_DIAG[2]])


def _state(pos=(0.0, 0.0, 1.0), vel=(0.0, 0.0, 0.0), ang=(0.0, 0.0, 0.0), rate=(0.0, 0.0, 0.0)):
    f = lambda v: jnp.asarray(v, dtype=jnp.float64)  # noqa: E731
    return PlantState(f(pos), f(vel), f(ang), f(rate), jnp.zeros(4))


def _np_rot(phi, th, psi):
    """Rz(ψ) Ry(θ) Rx(φ) from the elementary rotations (SPEC §1)."""
    c, s = np.cos, np.sin
    rx = np.array([[1, 0, 0], [0, c(phi), -s(phi)], [0, s(phi), c(phi)]])
    ry = np.array([[c(th), 0, s(th)], [0, 1, 0], [-s(th), 0, c(th)]])
    rz = np.array([[c(psi), -s(psi), 0], [s(psi), c(psi), 0], [0, 0, 1]])
    return rz @ ry @ rx


def _eq4(w_sq):
    """Eq 4 written out: thrust and body torques of the '+' layout."""
    w1, w2, w3, w4 = w_sq
    return B * (w1 + w2 + w3 + w4), np.array([L_ARM * B * (w4 - w2), L_ARM * B * (w3 - w1), D * (w2 + w4 - w1 - w3)])


# ----------------------------------------------------------------- kinematics


def test_rotation_is_zyx_and_body_z_matches_spec(rng):
    for _ in range(5):
        phi, th, psi = rng.uniform(-1.2, 1.2, 3)
        R = np.asarray(rotation(jnp.array([phi, th, psi])))
        np.testing.assert_allclose(R, _np_rot(phi, th, psi), atol=1e-14)
        cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th), np.cos(psi), np.sin(psi)
        np.testing.assert_allclose(R[:, 2], [cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct], atol=1e-14)


def test_euler_rates_satisfy_rdot_equals_r_skew_omega(rng):
    """Eq 3 is the unique map with d/dt R(Θ(t)) = R [ω]× ; check it by central differences."""
    for _ in range(5):
        ang = rng.uniform(-0.8, 0.8, 3)
        om = rng.uniform(-2.0, 2.0, 3)
        dang = np.asarray(euler_rates(jnp.asarray(ang), jnp.asarray(om)))
        h = 1e-6
        rdot = (_np_rot(*(ang + h * dang)) - _np_rot(*(ang - h * dang))) / (2 * h)
        skew = np.array([[0, -om[2], om[1]], [om[2], 0, -om[0]], [-om[1], om[0], 0]])
        np.testing.assert_allclose(rdot, _np_rot(*ang) @ skew, atol=1e-8)


# ------------------------------------------------------------ hover, free fall


def test_hover_is_an_equilibrium(rng):
    """At w_i = hover_speed, level attitude and zero rates, every derivative vanishes
    (any position, any yaw: yaw is a symmetry)."""
    w_h = float(qj.core.hover_speed(QUAD))
    np.testing.assert_allclose(w_h**2, HOVER, rtol=1e-14)
    for psi in (0.0, 0.7, -2.5):
        s = _state(pos=rng.normal(size=3), ang=(0.0, 0.0, psi))
        d = full_rhs(QUAD, s, jnp.full(4, w_h) ** 2)
        for name, leaf in zip(d._fields, d):
            np.testing.assert_allclose(np.asarray(leaf), 0.0, atol=1e-12, err_msg=name)


def test_hover_constant_velocity_is_uniform_motion():
    w_h = float(qj.core.hover_speed(QUAD))
    s = _state(vel=(0.4, -0.3, 0.2), ang=(0.0, 0.0, 0.3))
    d = full_rhs(QUAD, s, jnp.full(4, w_h) ** 2)
    np.testing.assert_allclose(np.asarray(d.pos), [0.4, -0.3, 0.2], atol=1e-15)
    np.testing.assert_allclose(np.asarray(d.vel), 0.0, atol=1e-12)


def test_closed_loop_full_model_holds_hover_position():
    """Full model, Hover at the start position: the planner asks for zero roll and pitch,
    the 5° yaw command turns the vehicle in place (the mixer keeps T and τx, τy exactly),
    so the position must not move (rounding only) while yaw does."""
    start = np.array([0.3, -0.2, 1.5])
    cfg = qj.set_many(
        qj.paper().with_model("full"),
        {
            "trajectory": "hover",
            "trajectory.position": start.tolist(),
            "trajectory.yaw": np.radians(5.0),
            "init.position": start.tolist(),
            "sim.duration": 3.0,
            "sim.log_every": 50,
        },
    )
    r = qj.simulate(cfg, log=True)
    pos = np.asarray(r.log.position)
    assert np.abs(pos - start).max() < 1e-9
    np.testing.assert_allclose(np.asarray(r.final.plant.vel), 0.0, atol=1e-9)
    np.testing.assert_allclose(np.asarray(r.log.angles[:, :2]), 0.0, atol=1e-12)
    yaw = np.asarray(r.log.angles[:, 2])
    assert yaw[-1] > np.radians(2.5)  # the test did exercise a yaw manoeuvre
    assert bool(r.metrics.ok)


def test_free_fall_with_rotors_off(rng):
    """Rotors off: p̈ = −g e3 at any attitude, velocity and rate (drag ∝ Σw vanishes)."""
    quad = qj.paper().set("quad.k_rd", 0.3).quad
    for _ in range(4):
        s = _state(vel=rng.normal(size=3), ang=rng.uniform(-1, 1, 3), rate=rng.normal(size=3))
        d = full_rhs(quad, s, jnp.zeros(4))
        np.testing.assert_allclose(np.asarray(d.vel), [0.0, 0.0, -G], atol=1e-14)

    # Integrated: RK4 is exact on a quadratic, so z(t) = z0 + vz0 t − g t²/2 to rounding.
    s0 = _state(pos=(1.0, 2.0, 10.0), vel=(0.5, -0.2, 3.0), ang=(0.2, -0.1, 0.4), rate=(0.5, 0.3, -0.2))
    T = 1.3
    s1 = qj.core.RK4(substeps=13)(lambda s: full_rhs(QUAD, s, jnp.zeros(4)), s0, T)
    expect = np.array([1.0 + 0.5 * T, 2.0 - 0.2 * T, 10.0 + 3.0 * T - 0.5 * G * T**2])
    np.testing.assert_allclose(np.asarray(s1.pos), expect, atol=1e-12)
    np.testing.assert_allclose(np.asarray(s1.vel), [0.5, -0.2, 3.0 - G * T], atol=1e-12)


# ------------------------------------------------------------ rigid body


def test_rotational_dynamics_are_euler_equations(rng):
    """Eq 5 in vector form: I ω̇ = τ − ω × (I ω + h) − C1 I ω with Eq 4 torques and h the
    rotors' angular momentum Iw Σ s_i w_i e3.  The spin directions s_i follow from Eq 4
    itself: a rotor's reaction torque on the body opposes its spin, so
    τz = d (w2² + w4² − w1² − w3²) means rotors 1, 3 spin about +z and 2, 4 about −z
    (Ω_r = w1 − w2 + w3 − w4).  And the energy identity ωᵀ I ω̇ = ω·τ − C1 ωᵀ I ω (neither
    the inertial cross terms nor the gyroscopic term does work)."""
    I = np.diag(I_DIAG)
    spins = -np.array([_eq4(np.eye(4)[i])[1][2] for i in range(4)]) / D  # −∂τz/∂wi² / d
    np.testing.assert_array_equal(spins, [1.0, -1.0, 1.0, -1.0])
    for _ in range(5):
        w = np.sqrt(HOVER) * rng.uniform(0.8, 1.2, 4)
        om = rng.normal(size=3) * 3.0
        s = _state(ang=rng.uniform(-0.5, 0.5, 3), rate=om)
        d = np.asarray(full_rhs(QUAD, s, jnp.asarray(w**2)).rate)
        _, tau = _eq4(w**2)
        om_r = spins @ w
        expect = np.linalg.solve(I, tau - np.cross(om, I @ om + IW * om_r * np.array([0, 0, 1.0])) - C1 * I @ om)
        np.testing.assert_allclose(d, expect, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(om @ I @ d, om @ tau - C1 * om @ I @ om, rtol=1e-10, atol=1e-12)


# --------------------------------------------------- small-angle limit (Eqs 6–7)


def _slope(x, y):
    return np.polyfit(np.log(x), np.log(y), 1)[0]


@pytest.mark.parametrize("psi", [0.0, 0.6, -2.2])
def test_full_translation_small_angle_limit_is_eqs_6_7(psi):
    """At T = m g (all rotors at hover) the full model's x, y acceleration is
    g R e3 = g (cφ sθ cψ + sφ sψ, cφ sθ sψ − sφ cψ); Eqs 6–7 keep its linear part, so the
    difference is the cubic remainder −g((θφ²/2 + θ³/6) cψ + φ³/6 sψ, …): it must vanish
    like angle³ (exact to second order).  Velocity is non-zero and k_rd = 0 (default)."""
    direction = np.array([0.7, -0.4])  # (φ, θ) direction
    scales = np.array([0.08, 0.04, 0.02, 0.01])
    errs = []
    for a in scales:
        phi, th = a * direction
        s = _state(vel=(0.5, -0.3, 0.1), ang=(phi, th, psi))
        acc = np.asarray(full_rhs(QUAD, s, jnp.full(4, HOVER)).vel)
        eq67 = G * np.array([th * np.cos(psi) + phi * np.sin(psi), th * np.sin(psi) - phi * np.cos(psi)])
        errs.append(np.abs(acc[:2] - eq67).max())
        # the z residual is second order: g(cφ cθ − 1) ≈ −g (φ² + θ²)/2 (z is not simulated)
        np.testing.assert_allclose(acc[2], -0.5 * G * (phi**2 + th**2), rtol=0.02)
    errs = np.array(errs)
    assert abs(_slope(scales, errs) - 3.0) < 0.15, errs
    # and the leading constant is the one of the expansion above
    phi, th = scales[-1] * direction
    lead = G * max(
        abs((th * phi**2 / 2 + th**3 / 6) * np.cos(psi) + phi**3 / 6 * np.sin(psi)),
        abs((th * phi**2 / 2 + th**3 / 6) * np.sin(psi) - phi**3 / 6 * np.cos(psi)),
    )
    np.testing.assert_allclose(errs[-1], lead, rtol=0.05)


def test_rotor_drag_at_level_attitude():
    """k_rd > 0, level attitude, hover thrust: the drag −k_rd Σw [vx_b, vy_b, 0] rotated back
    to the world is −k_rd Σw (vx, vy, 0) for any yaw (Rz keeps the horizontal plane)."""
    k_rd = 2e-3
    quad = qj.paper().set("quad.k_rd", k_rd).quad
    v = np.array([0.8, -0.5, 0.3])
    for psi in (0.0, 1.1):
        acc = np.asarray(full_rhs(quad, _state(vel=v, ang=(0, 0, psi)), jnp.full(4, HOVER)).vel)
        np.testing.assert_allclose(acc, -k_rd * 4 * np.sqrt(HOVER) * np.array([v[0], v[1], 0.0]) / M, atol=1e-12)
        # at zero velocity (the Eqs 6–7 setting) drag vanishes whatever k_rd
        acc0 = np.asarray(full_rhs(quad, _state(ang=(0.01, 0.02, psi)), jnp.full(4, HOVER)).vel)
        acc_nodrag = np.asarray(full_rhs(QUAD, _state(ang=(0.01, 0.02, psi)), jnp.full(4, HOVER)).vel)
        np.testing.assert_allclose(acc0, acc_nodrag, atol=1e-15)


def test_full_rotation_small_rate_limit_is_reduced_model():
    """At small rates the full model's ω̇ tends to the reduced model's −C1 ω + C2 u with
    u = (w4² − w2², w3² − w1², w2² + w4² − w1² − w3²) (SPEC §3).  Rotor speeds are chosen
    with Ω_r = 0 and u ≠ 0 on every axis, so the neglected terms (inertial cross coupling)
    are quadratic in the rates: the error must fall like rate²."""
    h, a, c = np.sqrt(HOVER), 4.0, 6.0
    w = np.array([h, h + a / 2 + c, h + a, h + a / 2 - c])
    assert abs(w[0] - w[1] + w[2] - w[3]) < 1e-12
    w_sq = w**2
    u = np.array([w_sq[3] - w_sq[1], w_sq[2] - w_sq[0], w_sq[1] + w_sq[3] - w_sq[0] - w_sq[2]])
    assert np.all(np.abs(u) > 10)
    direction = np.array([0.6, -0.8, 0.5])
    scales = np.array([0.1, 0.05, 0.025, 0.0125])
    errs = []
    for sc in scales:
        om = sc * direction
        d = np.asarray(full_rhs(QUAD, _state(rate=om), jnp.asarray(w_sq)).rate)
        errs.append(np.abs(d - (-C1 * om + C2 * u)).max())
    assert abs(_slope(scales, np.array(errs)) - 2.0) < 0.1, errs

    # The reduced model itself is exactly that law (and Eqs 6–7) for the same input.
    s = _state(vel=(0.1, 0.2, 0.0), ang=(0.03, -0.02, 0.4), rate=(0.2, -0.1, 0.3))
    d = reduced_rhs(QUAD, s, jnp.asarray(C2 * u))
    np.testing.assert_allclose(np.asarray(d.rate), -C1 * np.asarray(s.rate) + C2 * u, rtol=1e-13)
    np.testing.assert_allclose(np.asarray(d.ang), np.asarray(s.rate), rtol=0)
    phi, th, psi = 0.03, -0.02, 0.4
    np.testing.assert_allclose(
        np.asarray(d.vel),
        [G * (th * np.cos(psi) + phi * np.sin(psi)), G * (th * np.sin(psi) - phi * np.cos(psi)), 0.0],
        rtol=1e-13,
    )
    np.testing.assert_allclose(np.asarray(d.pos), [0.1, 0.2, 0.0], rtol=0)


# ------------------------------------------------------------ convergence order


@pytest.fixture(scope="module")
def tumbling():
    """Rotor speeds held slightly off hover: a smooth 3-D tumble over T = 1 s, with the
    reference from SciPy's DOP853 at rtol = atol = 1e-13 (independent of the integrators)."""
    w = np.sqrt(HOVER) * np.array([1.01, 0.995, 1.0, 1.008])
    s0 = _state(vel=(0.1, 0.0, 0.0), ang=(0.05, -0.03, 0.2), rate=(0.3, -0.2, 0.5))
    s0 = s0._replace(rotor=jnp.asarray(w))
    rhs = lambda s: full_rhs(QUAD, s, jnp.asarray(w**2))  # noqa: E731
    y0, unravel = ravel_pytree(s0)
    f = jax.jit(lambda y: ravel_pytree(rhs(unravel(y)))[0])
    T = 1.0
    sol = scipy.integrate.solve_ivp(
        lambda t, y: np.asarray(f(y)), (0.0, T), np.asarray(y0), method="DOP853", rtol=1e-13, atol=1e-13
    )
    assert sol.success
    return rhs, s0, T, sol.y[:, -1]


@pytest.mark.parametrize(
    "method, substeps, order, tol",
    [(qj.core.Euler, (25, 50, 100, 200), 1.0, 0.15), (qj.core.RK4, (8, 16, 32, 64), 4.0, 0.3)],
)
def test_integrator_convergence_order(tumbling, method, substeps, order, tol):
    """Global error at T vs step size T/n, fitted log-log slope (cf. diffrax test_ode_order)."""
    rhs, s0, T, ref = tumbling
    errs = []
    for n in substeps:
        y = jax.jit(lambda s: method(substeps=n)(rhs, s, T))(s0)  # noqa: B023
        errs.append(np.abs(np.asarray(ravel_pytree(y)[0]) - ref).max())
    h = T / np.array(substeps)
    assert abs(_slope(h, np.array(errs)) - order) < tol, errs
    assert errs[-1] < (1e-1 if method is qj.core.Euler else 1e-7)
