"""The minimum-snap trajectory (``MinSnap``, ``trajectory.kind = "minsnap"``; Mellinger &
Kumar, ICRA 2011) against references not written from its code: the snap integral
minimised directly as a quadratic program (NumPy/SciPy, physical time, constraints only up
to jerk), the closed-form rest-to-rest 7th-order polynomial, finite differences; and a
short closed-loop flight of a Crazyflie."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import numpy.polynomial.polynomial as npoly
import pytest
import scipy.linalg

import quadjax as qj
from quadjax.config import load_config, validate
from quadjax.core import MinSnap

jax.config.update("jax_enable_x64", True)


def _derivative_row(t: float, j: int, order: int = 8) -> np.ndarray:
    """Values at ``t`` of d^j/dt^j t^k, k = 0..order-1 (NumPy's own polynomial calculus)."""
    return np.array([npoly.polyval(t, npoly.polyder(np.eye(order)[k], j)) if j <= k else 0.0 for k in range(order)])


def _snap_hessian(h: float) -> np.ndarray:
    """Q with ∫_0^h (p''''(t))² dt = aᵀ Q a for p(t) = Σ a_k t^k, by Gauss–Legendre quadrature
    (7 nodes integrate the degree-6 squared snap exactly)."""
    x, w = np.polynomial.legendre.leggauss(7)
    q = np.zeros((8, 8))
    for xi, wi in zip(x, w, strict=True):
        row = _derivative_row(0.5 * h * (xi + 1.0), 4)
        q += 0.5 * h * wi * np.outer(row, row)
    return q


def reference_qp(points: np.ndarray, times: np.ndarray) -> list[np.ndarray]:
    """Minimise Σ_i ∫ ‖p_i''''‖² over 7th-order pieces in local physical time t − t_i, with
    the waypoints interpolated, rest (velocity, acceleration, jerk zero) at both ends and
    only velocity, acceleration and jerk continuous at the interior points (position
    continuity follows from interpolation): the KKT system of that QP, solved by SciPy.
    Returns the coefficients of each segment, shape (8, 3)."""
    n = len(points)
    m = n - 1
    h = np.diff(times)
    nv = 8 * m
    big_q = scipy.linalg.block_diag(*[_snap_hessian(hi) for hi in h])
    rows, rhs = [], []

    def cond(entries, value):
        r = np.zeros(nv)
        for seg, vec in entries:
            r[8 * seg : 8 * seg + 8] += vec
        rows.append(r)
        rhs.append(value)

    zero = np.zeros(3)
    for i in range(m):
        cond([(i, _derivative_row(0.0, 0))], points[i])
        cond([(i, _derivative_row(h[i], 0))], points[i + 1])
    for j in (1, 2, 3):
        cond([(0, _derivative_row(0.0, j))], zero)
        cond([(m - 1, _derivative_row(h[-1], j))], zero)
    for i in range(m - 1):
        for j in (1, 2, 3):
            cond([(i, _derivative_row(h[i], j)), (i + 1, -_derivative_row(0.0, j))], zero)
    a, b = np.array(rows), np.array(rhs)
    nc = a.shape[0]
    kkt = np.block([[2.0 * big_q, a.T], [a, np.zeros((nc, nc))]])
    sol = scipy.linalg.solve(kkt, np.vstack([np.zeros((nv, 3)), b]))
    return [sol[8 * i : 8 * i + 8] for i in range(m)]


def reference_eval(coef, times, t: float):
    i = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2))
    tl = t - times[i]
    return tuple(_derivative_row(tl, j) @ coef[i] for j in (0, 1, 2))


def _traj(points, times, dtype=jnp.float64):
    return MinSnap(points=jnp.asarray(points, dtype), times=jnp.asarray(times, dtype), yaw=jnp.asarray(0.1, dtype))


CASES = {
    "default square": (np.asarray(MinSnap().points), np.asarray(MinSnap().times)),
    "uneven 3d": (
        np.array([[0.0, 0.0, 1.0], [1.0, 0.5, 1.5], [1.5, -0.5, 1.2], [0.5, -1.0, 0.8], [-0.3, 0.2, 1.0]]),
        np.array([0.0, 1.0, 2.6, 3.4, 5.0]),
    ),
    "three points": (np.array([[0.0, 0.0, 0.0], [1.0, 2.0, -1.0], [3.0, 1.0, 0.5]]), np.array([0.5, 1.7, 2.9])),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_matches_the_snap_qp_solved_directly(case):
    """The QP constrains only derivatives 0..3 at the interior points; its minimiser is C6
    there, so the C6 continuity system must give the same polynomial."""
    points, times = CASES[case]
    ref = reference_qp(points, times)
    tr = jax.jit(_traj(points, times).__call__)
    samples = np.concatenate([np.linspace(times[0], times[-1], 97), times])
    for t in samples:
        got = tr(jnp.asarray(t))
        want = reference_eval(ref, times, float(t))
        for g, w in zip((got.pos, got.vel, got.acc), want, strict=True):
            np.testing.assert_allclose(np.asarray(g), w, rtol=0, atol=1e-8)
    # and its snap cost is the QP's minimum (the same number from the QP's own Hessian)
    coef = np.asarray(_traj(points, times).coefficients())
    h = np.diff(times)
    cost_ours = 0.0
    for i, hi in enumerate(h):
        phys = coef[i] / (hi ** np.arange(8))[:, None]  # τ^k = (t/h)^k
        cost_ours += np.trace(phys.T @ _snap_hessian(hi) @ phys)
    cost_ref = sum(np.trace(c.T @ _snap_hessian(hi) @ c) for c, hi in zip(ref, h, strict=True))
    np.testing.assert_allclose(cost_ours, cost_ref, rtol=1e-9)


def test_the_qp_check_tells_another_feasible_interpolant_apart():
    """Test 1 is not met by any smooth interpolant: stopping at every point (the closed-form
    rest-to-rest 7th-order piece per segment) satisfies every constraint of the QP, costs
    more snap and differs from ``MinSnap`` by far more than that test's tolerance."""
    points, times = CASES["uneven 3d"]
    ref = reference_qp(points, times)
    h = np.diff(times)
    cost = sum(np.trace(c.T @ _snap_hessian(hi) @ c) for c, hi in zip(ref, h, strict=True))
    s = np.array([0, 0, 0, 0, 35, -84, 70, -20], dtype=float)
    stops = []
    for i, hi in enumerate(h):
        c = np.outer(s / hi ** np.arange(8), points[i + 1] - points[i])
        c[0] += points[i]
        stops.append(c)
    cost_stops = sum(np.trace(c.T @ _snap_hessian(hi) @ c) for c, hi in zip(stops, h, strict=True))
    assert cost_stops > 1.1 * cost, (cost_stops, cost)
    t = 0.5 * (times[1] + times[2])
    gap = np.asarray(jax.jit(_traj(points, times).__call__)(jnp.asarray(t)).pos) - reference_eval(stops, times, t)[0]
    assert np.abs(gap).max() > 1e-2, gap


def test_continuity_rest_interpolation_and_finite_differences():
    points, times = CASES["uneven 3d"]
    tr = jax.jit(_traj(points, times).__call__)
    for k, tk in enumerate(times):
        np.testing.assert_allclose(np.asarray(tr(jnp.asarray(tk)).pos), points[k], atol=1e-12)
    eps = 1e-7
    for tk in times[1:-1]:
        left, right = tr(jnp.asarray(tk - eps)), tr(jnp.asarray(tk + eps))
        for a, b in ((left.pos, right.pos), (left.vel, right.vel), (left.acc, right.acc)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-5)
        assert np.linalg.norm(np.asarray(tr(jnp.asarray(tk)).vel)) > 0.1  # not stopped at the point
    for te, pe, outside in ((times[0], points[0], -1.0), (times[-1], points[-1], 1.0)):
        for t in (te, te + outside, te + 3 * outside):  # at the end point and held outside
            p = tr(jnp.asarray(t))
            np.testing.assert_allclose(np.asarray(p.pos), pe, atol=1e-12)
            np.testing.assert_allclose(np.asarray(p.vel), 0.0, atol=1e-12)
            np.testing.assert_allclose(np.asarray(p.acc), 0.0, atol=1e-10)
    d = 1e-5
    for t in np.linspace(times[0] + 0.01, times[-1] - 0.01, 41):
        p0, pm, pp = tr(jnp.asarray(t)), tr(jnp.asarray(t - d)), tr(jnp.asarray(t + d))
        np.testing.assert_allclose(np.asarray(p0.vel), (np.asarray(pp.pos) - np.asarray(pm.pos)) / (2 * d), atol=1e-7)
        np.testing.assert_allclose(np.asarray(p0.acc), (np.asarray(pp.vel) - np.asarray(pm.vel)) / (2 * d), atol=1e-6)
        assert float(p0.yaw) == pytest.approx(0.1)


def test_two_points_are_the_closed_form_rest_to_rest_polynomial():
    p0, p1 = np.array([0.2, -1.0, 1.0]), np.array([1.5, 0.5, 2.0])
    t0, t1 = 0.7, 3.2
    tr = jax.jit(_traj(np.stack([p0, p1]), np.array([t0, t1])).__call__)
    s = np.array([0, 0, 0, 0, 35, -84, 70, -20], dtype=float)  # s(τ) = 35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷
    h = t1 - t0
    for t in np.linspace(t0, t1, 23):
        tau = (t - t0) / h
        got = tr(jnp.asarray(t))
        np.testing.assert_allclose(np.asarray(got.pos), p0 + npoly.polyval(tau, s) * (p1 - p0), atol=1e-12)
        np.testing.assert_allclose(
            np.asarray(got.vel), npoly.polyval(tau, npoly.polyder(s)) / h * (p1 - p0), atol=1e-11
        )
        np.testing.assert_allclose(
            np.asarray(got.acc), npoly.polyval(tau, npoly.polyder(s, 2)) / h**2 * (p1 - p0), atol=1e-10
        )


def test_jit_vmap_grad_and_float32():
    points, times = CASES["uneven 3d"]
    tr = _traj(points, times)
    ts = jnp.linspace(-0.5, 5.5, 61)
    batched = jax.jit(jax.vmap(tr))(ts)
    assert batched.pos.shape == (61, 3) and batched.yaw.shape == (61,)
    one = jax.jit(tr.__call__)
    for k in (0, 17, 60):
        np.testing.assert_allclose(np.asarray(batched.pos[k]), np.asarray(one(ts[k]).pos), atol=1e-13)

    t = jnp.asarray(1.9)

    @jax.jit
    def x_of(p10):
        return MinSnap(points=jnp.asarray(points).at[1, 0].set(p10), times=jnp.asarray(times))(t).pos[0]

    g = float(jax.jit(jax.grad(x_of))(jnp.asarray(points[1, 0])))
    d = 1e-5
    fd = (float(x_of(points[1, 0] + d)) - float(x_of(points[1, 0] - d))) / (2 * d)
    assert math.isfinite(g) and abs(g) > 1e-3
    assert g == pytest.approx(fd, rel=1e-6, abs=1e-9)

    @jax.jit
    def y_of(t2):  # times are leaves too
        return MinSnap(points=jnp.asarray(points), times=jnp.asarray(times).at[2].set(t2))(t).pos[1]

    g_t = float(jax.jit(jax.grad(y_of))(jnp.asarray(times[2])))
    fd_t = (float(y_of(times[2] + d)) - float(y_of(times[2] - d))) / (2 * d)
    assert math.isfinite(g_t) and g_t == pytest.approx(fd_t, rel=1e-5, abs=1e-8)

    # float32 end to end (normalised time keeps the system well conditioned)
    tr32 = _traj(points, times, jnp.float32)
    out32 = jax.jit(jax.vmap(tr32))(ts.astype(jnp.float32))
    assert out32.pos.dtype == jnp.float32 and out32.acc.dtype == jnp.float32
    for a, b in ((out32.pos, batched.pos), (out32.vel, batched.vel), (out32.acc, batched.acc)):
        np.testing.assert_allclose(np.asarray(a, dtype=np.float64), np.asarray(b), atol=2e-4)


def test_the_default_is_gentle_and_starts_at_the_default_start():
    """The leaf docs' claims: from ``init.position``, peak speed about 0.9 m/s and
    acceleration below 1 m/s² (well inside a Crazyflie's reach)."""
    tr = MinSnap()
    np.testing.assert_array_equal(np.asarray(tr.points)[0], np.asarray(qj.Config().init.position))
    out = jax.jit(jax.vmap(tr))(jnp.linspace(0.0, 10.0, 2001))
    speed = np.linalg.norm(np.asarray(out.vel), axis=1).max()
    assert 0.8 < speed < 1.0, speed
    assert np.linalg.norm(np.asarray(out.acc), axis=1).max() < 1.0


def test_a_crazyflie_flies_it():
    """Crazyflie, full model, geometric controller, 4 s of the default square (the first leg
    and most of the second).  The reference starts at rest at the initial position and the
    controller feeds the reference acceleration forward, so the error comes only from the
    attitude and motor lags: bounded by 10 cm (10 % of a leg) at every logged step, while
    the vehicle has gone most of the way along (over 0.8 m from the start).  In float64
    and in float32 (the program's cast of the leaves; the solve in float32)."""
    cfg = (
        qj.Config()
        .with_vehicle("crazyflie2")
        .set("model", "full")
        .set("controller", "geometric")
        .set("trajectory", "minsnap")
        .set("sim.duration", 4.0)
    )
    worst = {}
    for dtype in (jnp.float64, jnp.float32):
        r = qj.simulate(cfg, dtype=dtype)
        m = r.metrics
        assert bool(m.ok), (dtype, int(m.fail_reason), float(m.fail_time))
        assert r.log.position.dtype == dtype
        err = np.linalg.norm(np.asarray(r.log.position) - np.asarray(r.log.position_desired), axis=-1)
        assert err.max() < 0.1, (dtype, err.max())
        assert float(m.pos_err_max) < 0.1
        assert np.linalg.norm(np.asarray(r.log.position)[-1] - np.asarray(cfg.init.position)) > 0.8
        worst[dtype] = float(m.pos_err_max)
    assert worst[jnp.float32] == pytest.approx(worst[jnp.float64], abs=1e-4)  # float32 flies the same path


def _bad(sets):
    with pytest.raises(qj.ConfigError) as info:
        load_config(sets=["trajectory.kind=minsnap", *sets])
    return info.value


def test_bad_points_and_times_are_named():
    e = _bad(["trajectory.times=[0,2,2,3,4]"])
    assert e.key == "trajectory.times" and "strictly increasing" in str(e) and "[0.0, 2.0, 2.0" in str(e)
    e = _bad(["trajectory.times=[0,2,4]"])
    assert e.key == "trajectory.times" and "one time per point (5)" in str(e)
    e = _bad(["trajectory.points=[[0,0,1]]", "trajectory.times=[0]"])
    assert e.key == "trajectory.points" and "at least 2 rows of x, y, z" in str(e)
    e = _bad(["trajectory.points=[[0,0],[1,1]]", "trajectory.times=[0,1]"])
    assert e.key == "trajectory.points"
    with pytest.raises(qj.ConfigError, match="strictly increasing") as info:
        validate(qj.paper().set("trajectory", "minsnap").set("trajectory.times", [0.0, 3.0, 2.0, 7.5, 10.0]))
    assert info.value.key == "trajectory.times"


def test_set_by_name_in_a_toml_file(tmp_path):
    f = tmp_path / "ms.toml"
    f.write_text('[trajectory]\nkind = "minsnap"\npoints = [[0, 0, 1], [1, 1, 1.5], [2, 0, 1]]\ntimes = [0, 2, 5]\n')
    cfg = load_config(f)
    validate(cfg)
    assert isinstance(cfg.trajectory, MinSnap)
    assert cfg.trajectory.points.shape == (3, 3)
    np.testing.assert_allclose(np.asarray(cfg.trajectory(jnp.asarray(2.0)).pos), [1.0, 1.0, 1.5], atol=1e-12)


def test_the_prepared_trajectory_is_the_same_trajectory():
    """``rollout`` flies ``MinSnap.prepare()`` (the system solved once, before the scan):
    it gives the trajectory's own values at every time, inside and outside the waypoints."""
    traj = qj.Config().set("trajectory", "minsnap").trajectory
    ready = traj.prepare()
    for t in np.linspace(-1.0, 11.0, 97):
        a, b = traj(jnp.asarray(t)), ready(jnp.asarray(t))
        for x, y in zip(a, b):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-12, atol=1e-12)
