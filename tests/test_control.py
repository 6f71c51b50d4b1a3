"""Controller against closed forms, SciPy and an independent NumPy step (SPEC §4–§8).

* the reference model (Eq 15) against the analytic under-damped step response;
* the non-adaptive closed loop (Eq 14) against ``scipy.signal.lsim``;
* one control step of every update law against a NumPy transcription of the SPEC,
  written in the paper's units (k̂, γ) rather than the library's normalised ones (κ, gamma);
* Levant's differentiators on a sinusoid, with the accuracy orders of the theory.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal

import quadjax as qj

ZETA, WN = 0.8, 5.0  # paper preset reference model (SPEC §10)
C1 = 0.5


def _no_adaptation(cfg, dt, duration, trajectory):
    """Adaptation off (γ = 0) at the ideal gains kp* = ωn²/C2, kd* = (2ζωn − C1)/C2."""
    return qj.set_many(
        cfg,
        {
            "trajectory": trajectory,
            "adapt.gamma_p": 0.0,
            "adapt.gamma_d": 0.0,
            "adapt.kp0_scale": 1.0,
            "adapt.kd0_scale": 1.0,
            "sim.dt": dt,
            "sim.duration": duration,
            "sim.log_every": 1,
        },
    )


# ------------------------------------------------- reference model step (Eq 15)

YAW_STEP = 0.1


@pytest.fixture(scope="module")
def yaw_step_runs():
    """Hover at the start position with ψd = 0.1 rad from t = 0 and initial angles 0:
    a clean yaw step Θc = 0.1 (roll/pitch commands are exactly 0).  Two step sizes for
    a Richardson check of first-order convergence."""
    cfg = qj.paper().with_mechanism("mit")
    runs = {}
    for dt in (1e-3, 5e-4):
        c = _no_adaptation(cfg, dt, 3.0, qj.Hover(position=np.array([0.0, 0.0, 1.0]), yaw=np.asarray(YAW_STEP)))
        r = qj.simulate(c, log=True)
        runs[dt] = jax.tree_util.tree_map(np.asarray, r.log)
    return runs


def _step_response(t, zeta=ZETA, wn=WN):
    """Unit step response of ωn²/(s² + 2ζωn s + ωn²), ζ < 1, and its second derivative."""
    wd = wn * np.sqrt(1 - zeta**2)
    ex = np.exp(-zeta * wn * t)
    y = 1 - ex * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))
    dy = wn / np.sqrt(1 - zeta**2) * ex * np.sin(wd * t)  # impulse response
    ddy = wn / np.sqrt(1 - zeta**2) * ex * (wd * np.cos(wd * t) - zeta * wn * np.sin(wd * t))
    return y, dy, ddy


def test_reference_model_step_response(yaw_step_runs):
    """Θmc vs the closed form.  Forward Euler applies exp(hA) ≈ I + hA = exp(hA − h²A²/2 + …),
    i.e. it solves ẋ = (A − hA²/2) x exactly, so to first order the global error of the
    step response y is (h/2)·t·ÿ(t).  The tolerance is that bound (+10 %), and the error
    must halve with h."""
    errs = {}
    for dt, log in yaw_step_runs.items():
        t = log.time
        np.testing.assert_allclose(np.diff(t), dt, rtol=1e-9)
        y, _, ddy = _step_response(t)
        err = np.abs(log.angles_reference[:, 2] - YAW_STEP * y)
        bound = 0.5 * dt * np.max(np.abs(t * YAW_STEP * ddy))
        assert err.max() <= 1.1 * bound, (err.max(), bound)
        assert err.max() > 0.5 * bound  # the error is the Euler error, not something smaller by luck
        errs[dt] = err.max()
        np.testing.assert_allclose(log.angles_command[:, 2], YAW_STEP, rtol=0)
        # the roll and pitch reference models see Θc = 0 and stay at rest
        np.testing.assert_allclose(log.angles_reference[:, :2], 0.0, atol=1e-15)
    assert 1.8 < errs[1e-3] / errs[5e-4] < 2.2


# ------------------------------------------- non-adaptive closed loop (Eq 14)


def test_ideal_gains_yaw_step_matches_lsim(yaw_step_runs):
    """Yaw, adaptation off, ideal gains.  Eq 13 with Θc a step at t = 0: the backward
    difference Θ̇c is 0 at the first step (SPEC §5) and 0 afterwards, so the kd term acts
    on −Θ̇ only and the closed loop is C2 kp/(s² + (C1 + C2 kd)s + C2 kp) — without the
    zero C2 kd s of Eq 14 (which needs the Dirac of a step's true derivative).  At the
    ideal gains its denominator is the reference model's, so Θ ≡ Θmc (Eq 19), e ≡ 0."""
    kp, kd = WN**2, 2 * ZETA * WN - C1  # κ = C2 k̂ at the ideal gains
    errs = {}
    for dt, log in yaw_step_runs.items():
        t, yaw = log.time, log.angles[:, 2]
        u = np.full_like(t, YAW_STEP)
        _, y_pd, _ = scipy.signal.lsim(([kp], [1.0, C1 + kd, kp]), u, t)
        _, y_zero, _ = scipy.signal.lsim(([kd, kp], [1.0, C1 + kd, kp]), u, t)
        _, _, ddy = _step_response(t)
        bound = 0.5 * dt * np.max(np.abs(t * YAW_STEP * ddy))  # Euler error, as above
        errs[dt] = np.abs(yaw - y_pd).max()
        assert errs[dt] <= 1.1 * bound
        assert np.abs(yaw - y_zero).max() > 50 * bound  # the zero really is absent
        np.testing.assert_allclose(yaw, log.angles_reference[:, 2], atol=1e-14)  # e ≡ 0
        np.testing.assert_allclose(log.angles[:, :2], 0.0, atol=1e-15)
    assert 1.8 < errs[1e-3] / errs[5e-4] < 2.2


def _yaw_wave(t):
    """A yaw step of 0.05 rad at t = 1 s on top of 0.05 sin 3t; position fixed."""
    p = jnp.stack([0.0 * t, 0.0 * t, 1.0 + 0.0 * t])
    return p, 0.05 * (t >= 1.0).astype(t.dtype) + 0.05 * jnp.sin(3.0 * t)


def test_ideal_gains_yaw_with_moving_command_matches_eq14():
    """Now Θ̇c ≠ 0: the backward difference of a smooth command is its derivative (lagged
    dt/2) and that of a step at t > 0 is a one-sample pulse of area Δ, i.e. the Dirac.
    So the loop is the full Eq 14, C2(kp + kd s)/(s² + (C1 + C2 kd)s + C2 kp), with its
    zero, up to O(dt) (Euler, the dt/2 lag, the dropped first-step derivative); checked
    by Richardson (error halves with dt)."""
    kp, kd = WN**2, 2 * ZETA * WN - C1
    cfg = qj.paper().with_mechanism("mit")
    errs = {}
    for dt in (1e-3, 5e-4):
        log = qj.simulate(_no_adaptation(cfg, dt, 4.0, qj.Custom(_yaw_wave)), log=True).log
        t, yaw = np.asarray(log.time), np.asarray(log.angles[:, 2])
        u = np.asarray(log.angles_command[:, 2])
        np.testing.assert_allclose(u, 0.05 * (t >= 1.0) + 0.05 * np.sin(3.0 * t), atol=1e-15)
        _, y14, _ = scipy.signal.lsim(([kd, kp], [1.0, C1 + kd, kp]), u, t)
        _, y_pd, _ = scipy.signal.lsim(([kp], [1.0, C1 + kd, kp]), u, t)
        errs[dt] = np.abs(yaw - y14).max()
        # all O(dt) effects are dt times rates of order (amplitude)·(ωn + 3 rad/s)
        assert errs[dt] < 0.1 * (WN + 3.0) * dt
        assert np.abs(yaw - y_pd).max() > 20 * errs[dt]
    assert 1.7 < errs[1e-3] / errs[5e-4] < 2.3


# ----------------------------------------------------- one hand-computed step


def _np_sign(x, eps):
    return np.tanh(x / eps) if eps > 0 else np.sign(x)


def _np_abs(x, eps):
    return np.sqrt(x * x + eps * eps) if eps > 0 else np.abs(x)


def _np_spow(x, p, eps):  # ⌈x⌋^p
    return _np_abs(x, eps) ** p * _np_sign(x, eps)


def _np_levant1(l0, l1, x0, x1, f, dt, eps=0.0):
    v0 = -l0 * _np_spow(x0 - f, 0.5, eps) + x1
    return x0 + dt * v0, x1 + dt * (-l1 * _np_sign(x1 - v0, eps))


def _np_levant2(l0, l1, l2, x0, x1, x2, f, dt, eps=0.0):
    v0 = -l0 * _np_spow(x0 - f, 2 / 3, eps) + x1
    v1 = -l1 * _np_spow(x1 - v0, 0.5, eps) + x2
    return x0 + dt * v0, x1 + dt * v1, x2 + dt * (-l2 * _np_sign(x2 - v1, eps))


def _np_H(s0, s1, s2, eps):
    a0, a1 = _np_abs(s0, eps), _np_abs(s1, eps)
    return s2 + 2 * (a1**3 + a0**2) ** (1 / 6) * _np_sign(s1 + _np_spow(s0, 2 / 3, eps), eps)


def _np_step(cfg, k, st, eps):
    """One reduced-model control step transcribed from SPEC §3–§8, in paper units.

    ``st`` is a ``qj.core.State``; only its numbers are read (as float64 NumPy arrays)."""
    q, ad, ref, pl, traj, mc = cfg.quad, cfg.adapt, cfg.reference, cfg.planner, cfg.trajectory, cfg.mechanism
    f = lambda x: np.asarray(x, dtype=np.float64)  # noqa: E731
    g, c1 = float(q.g), float(q.c1)
    C2 = np.array([q.arm * q.b / q.ix, q.arm * q.b / q.iy, q.d / q.iz], dtype=np.float64)
    dt = cfg.sim.dt
    t = k * dt
    # circle (paper preset), Eqs 8–12
    R, W, psi_d = float(traj.radius), float(traj.omega), float(traj.yaw)
    pd = np.array([R * np.cos(W * t), R * np.sin(W * t)])
    vd = np.array([-R * W * np.sin(W * t), R * W * np.cos(W * t)])
    ad_ = -(W**2) * pd
    x, v = f(st.plant.pos), f(st.plant.vel)
    axc = float(pl.kp_x) * (pd[0] - x[0]) + float(pl.kd_x) * (vd[0] - v[0]) + ad_[0]
    ayc = float(pl.kp_y) * (pd[1] - x[1]) + float(pl.kd_y) * (vd[1] - v[1]) + ad_[1]
    th_c = np.array(
        [
            (axc * np.sin(psi_d) - ayc * np.cos(psi_d)) / g,
            (axc * np.cos(psi_d) + ayc * np.sin(psi_d)) / g,
            psi_d,
        ]
    )
    dth_c = (th_c - f(st.planner.prev_theta_c)) / dt  # k > 0
    ang, rate = f(st.plant.ang), f(st.plant.rate)
    th_mc, dth_mc = f(st.reference.theta_mc), f(st.reference.dtheta_mc)
    xi, dxi = f(st.adaptive.xi), f(st.adaptive.dxi)
    kp_hat, kd_hat = f(st.adaptive.kappa_p) / C2, f(st.adaptive.kappa_d) / C2  # paper units
    gamma1, gamma2 = f(ad.gamma_p) / C2**2, f(ad.gamma_d) / C2**2  # paper units

    u = kp_hat * (th_c - ang) + kd_hat * (dth_c - rate)  # Eq 13
    e = th_mc - ang
    sigma = dth_mc - rate + f(ad.k_theta) * e  # reduced model: w = Θ̇
    name = cfg.get("mechanism.kind")
    new_mech = None
    if name == "mit":
        sp = sd = e
    elif name == "mit_sm":
        sp, sd = f(mc.beta_p) * _np_sign(sigma, eps), f(mc.beta_v) * _np_sign(sigma, eps)
    elif name == "mit_twisting":
        df = mc.diff
        x0, x1, dx = f(st.mechanism.diff.x0), f(st.mechanism.diff.x1), f(st.mechanism.delta_x)
        if mc.form == "paper":
            delta = f(mc.beta_x) * _np_sign(x0, eps) + dx
            ddx = np.where(_np_abs(x0, eps) > f(mc.s_x), -delta, f(mc.alpha_x) * _np_sign(x0, eps))
            dx = dx + dt * ddx
        else:
            delta = f(mc.r1) * _np_sign(x0, eps) + f(mc.r2) * _np_sign(x1, eps)
        sp = sd = delta
        x0n, x1n = _np_levant1(f(df.lambda0), f(df.lambda1), x0, x1, sigma, dt, eps)
        new_mech = dict(x0=x0n, x1=x1n, delta_x=dx)
    else:
        df = mc.diff
        x0, x1, x2 = f(st.mechanism.x0), f(st.mechanism.x1), f(st.mechanism.x2)
        H = _np_H(x0, x1, x2, eps)
        if mc.form == "nested":
            H = _np_sign(H, eps)
        sp, sd = f(mc.alpha_p) * H, f(mc.alpha_v) * H
        new_mech = dict(
            zip(
                ("x0", "x1", "x2"), _np_levant2(f(df.lambda0), f(df.lambda1), f(df.lambda2), x0, x1, x2, sigma, dt, eps)
            )
        )

    r = ang - (th_mc if cfg.get("adapt.regressor.kind") == "paper" else th_c)
    Fp, Fd = C2 * xi, C2 * dxi
    zw, wn = f(ref.zeta), f(ref.omega_n)
    expected = dict(
        reference=dict(
            theta_mc=th_mc + dt * dth_mc,
            dtheta_mc=dth_mc + dt * (wn**2 * (th_c - th_mc) - 2 * zw * wn * dth_mc),
        ),
        adaptive=dict(
            xi=xi + dt * dxi,
            dxi=dxi + dt * (-2 * zw * wn * dxi - wn**2 * xi + r),
            kappa_p=C2 * (kp_hat + dt * (-gamma1 * Fp * sp)),
            kappa_d=C2 * (kd_hat + dt * (-gamma2 * Fd * sd)),
        ),
        planner=dict(prev_theta_c=th_c),
    )
    phi, th, psi = ang
    acc = g * np.array([th * np.cos(psi) + phi * np.sin(psi), th * np.sin(psi) - phi * np.cos(psi), 0.0])
    expected["plant"] = dict(
        pos=x + dt * np.array([v[0], v[1], 0.0]),
        vel=v + dt * acc,
        ang=ang + dt * rate,
        rate=rate + dt * (-c1 * rate + C2 * u),
    )
    return expected, new_mech, dict(u=u, sigma=sigma, angles_command=th_c)


CASES = [
    ("mit", {}, "paper"),
    ("mit", {}, "textbook"),
    ("mit_sm", {}, "paper"),
    ("mit_twisting", {"mechanism.form": "paper"}, "paper"),
    ("mit_twisting", {"mechanism.form": "classic"}, "paper"),
    ("mit_hosm", {"mechanism.form": "paper"}, "paper"),
    ("mit_hosm", {"mechanism.form": "nested"}, "paper"),
]
#: smoothing object -> the ε of the transcription (Smooth(0) falls back to the exact laws)
SMOOTHINGS = {"exact": (qj.Exact(), 0.0), "smooth": (qj.Smooth(eps=0.05), 0.05), "smooth0": (qj.Smooth(eps=0.0), 0.0)}


def _assert_close(got, want, what):
    np.testing.assert_allclose(np.asarray(got), want, rtol=1e-12, atol=1e-15, err_msg=what)


@pytest.mark.parametrize("smoothing", list(SMOOTHINGS))
@pytest.mark.parametrize("mechanism, forms, regressor", CASES)
def test_one_step_matches_hand_computation(mechanism, forms, regressor, smoothing):
    """``qj.core.step_state`` from a hand-made state vs the NumPy transcription."""
    smooth, eps = SMOOTHINGS[smoothing]
    cfg = qj.set_many(
        qj.paper().with_mechanism(mechanism),
        {
            **forms,
            "adapt.regressor": regressor,
            "adapt.gamma_p": [3e4, 5e4, 7e4],
            "adapt.gamma_d": [6e4, 2e4, 4e4],
            "smoothing": smooth,
        },
    )

    # A state away from every special point (k > 0 so Θ̇c is a real backward difference).
    k = 1234
    a = lambda *v: jnp.asarray(v, dtype=jnp.float64)  # noqa: E731
    base = qj.config.init_state(cfg, jnp.float64)
    mech = base.mechanism
    # differentiator states chosen so that |x0| > Sx on roll only and signs differ per axis
    if mechanism == "mit_twisting":
        mech = mech._replace(
            diff=mech.diff._replace(x0=a(0.3, -0.05, 0.02), x1=a(-0.4, 0.2, 0.1)), delta_x=a(1e-3, -2e-3, 5e-4)
        )
    elif mechanism == "mit_hosm":
        mech = mech._replace(x0=a(0.04, -0.02, 0.01), x1=a(-0.3, 0.1, 0.05), x2=a(0.5, -2.0, 1.0))
    st = base._replace(
        k=jnp.asarray(k, jnp.int32),
        plant=base.plant._replace(
            pos=a(1.3, 0.9, 1.0), vel=a(-0.4, 0.6, 0.0), ang=a(0.03, -0.05, 0.07), rate=a(0.2, -0.1, 0.05)
        ),
        controller=base.controller._replace(
            planner=base.planner._replace(prev_theta_c=a(0.02, -0.04, np.radians(5.0))),
            reference=base.reference._replace(theta_mc=a(0.025, -0.06, 0.08), dtheta_mc=a(0.15, -0.05, 0.02)),
            adaptive=base.adaptive._replace(
                xi=a(2e-3, -1e-3, 5e-4),
                dxi=a(-4e-3, 3e-3, 1e-3),
                kappa_p=a(0.7, 0.6, 0.9) * WN**2,
                kappa_d=a(0.4, 0.8, 0.5) * (2 * ZETA * WN - C1),
            ),
            mechanism=mech,
        ),
    )
    nxt, rec = qj.core.step_state(cfg, st)

    expected, m_exp, rec_exp = _np_step(cfg, k, st, eps)
    assert int(nxt.k) == k + 1
    for block, fields in expected.items():
        for name, v in fields.items():
            _assert_close(getattr(getattr(nxt, block), name), v, f"{block}.{name}")
    if mechanism == "mit_twisting":
        for name in ("x0", "x1"):
            _assert_close(getattr(nxt.mechanism.diff, name), m_exp[name], f"mechanism.diff.{name}")
        _assert_close(nxt.mechanism.delta_x, m_exp["delta_x"], "mechanism.delta_x")
    elif m_exp is not None:
        for name, v in m_exp.items():
            _assert_close(getattr(nxt.mechanism, name), v, f"mechanism.{name}")
    for name, v in rec_exp.items():
        _assert_close(getattr(rec, name), v, f"record.{name}")
    # the adaptation did something on every axis (the comparison is not 0 = 0)
    assert np.all(np.abs(np.asarray(nxt.adaptive.kappa_p - st.adaptive.kappa_p)) > 1e-8)
    assert np.all(np.abs(np.asarray(nxt.adaptive.kappa_d - st.adaptive.kappa_d)) > 1e-8)


@pytest.mark.parametrize("smoothing", list(SMOOTHINGS))
def test_differentiator_and_H_formulas(rng, smoothing):
    """qj.core.Levant1/Levant2 ``step`` and MIT-HOSM's bracket H (read off ``update`` with
    αp = 1, αv = 2) against the Eq 24, 28, 29 transcriptions, on random points of every
    sign combination."""
    smooth, eps = SMOOTHINGS[smoothing]
    s = lambda v: jnp.asarray(v, dtype=jnp.float64)  # noqa: E731
    for _ in range(20):
        x = rng.normal(size=5) * rng.choice([0.01, 1.0, 10.0], 5)
        lam = rng.uniform(0.5, 30.0, 3)
        dt = 1e-3
        d1 = qj.core.Levant1(lambda0=s(lam[0]), lambda1=s(lam[1]))
        got1 = d1.step(d1.init(s(0.0))._replace(x0=s(x[0]), x1=s(x[1])), s(x[4]), dt, smooth)
        np.testing.assert_allclose(np.asarray(got1), _np_levant1(lam[0], lam[1], x[0], x[1], x[4], dt, eps), rtol=1e-13)
        d2 = qj.core.Levant2(lambda0=s(lam[0]), lambda1=s(lam[1]), lambda2=s(lam[2]))
        st2 = d2.init(s(0.0))._replace(x0=s(x[0]), x1=s(x[1]), x2=s(x[2]))
        got2 = d2.step(st2, s(x[4]), dt, smooth)
        want2 = _np_levant2(lam[0], lam[1], lam[2], x[0], x[1], x[2], x[4], dt, eps)
        np.testing.assert_allclose(np.asarray(got2), want2, rtol=1e-13)
        hosm = qj.MITHOSM(alpha_p=s(1.0), alpha_v=s(2.0), diff=d2)
        (h, h2), st_next = hosm.update(st2, s(x[4]), s(x[3]), dt, smooth)
        np.testing.assert_allclose(float(h), _np_H(x[0], x[1], x[2], eps), rtol=1e-13)
        np.testing.assert_allclose(float(h2), 2 * _np_H(x[0], x[1], x[2], eps), rtol=1e-13)
        np.testing.assert_allclose(np.asarray(st_next), want2, rtol=1e-13)  # the mechanism steps its differentiator


# ---------------------------------------------------------------- differentiators


def _run_levant(order, L, dt, T, amp, freq):
    """Iterate the differentiator on f = amp sin(freq t) sampled at t_k = k dt; gains from L
    as in SPEC §7.  Returns t and the estimates x_i(t_k) (before the update at t_k)."""
    n = int(round(T / dt))
    t = np.arange(n) * dt
    f = jnp.asarray(amp * np.sin(freq * t))
    s = lambda v: jnp.asarray(v, dtype=jnp.float64)  # noqa: E731
    if order == 1:
        diff = qj.core.Levant1(lambda0=s(1.5 * np.sqrt(L)), lambda1=s(1.1 * L))
    else:
        diff = qj.core.Levant2(lambda0=s(2 * L ** (1 / 3)), lambda1=s(1.5 * np.sqrt(L)), lambda2=s(1.1 * L))
    exact = qj.Exact()
    step = lambda c, ft: (diff.step(c, ft, dt, exact), jnp.stack(c))  # noqa: E731
    _, xs = jax.jit(lambda f: jax.lax.scan(step, diff.init(s(0.0)), f))(f)
    return t, np.asarray(xs)


def _fit(h, e):
    return np.polyfit(np.log(h), np.log(e), 1)[0]


@pytest.mark.parametrize("amp, freq", [(1.0, 1.0), (0.5, 2.0)])
def test_levant1_on_sinusoid(amp, freq):
    """First-order differentiator, L = 2 |f''|max.  Levant (1998), sampled input with step
    τ: after a finite transient |x0 − f| ≤ μ0 L τ² and |x1 − f'| ≤ μ1 L τ.  Checked: the
    fitted orders (2 and 1, ±0.3) and the constants μ0 ≤ 10, μ1 ≤ 5."""
    L = 2 * amp * freq**2
    hs = np.array([1e-3, 2.5e-4, 1e-4])
    e0, e1 = [], []
    for dt in hs:
        t, xs = _run_levant(1, L, dt, 5.0, amp, freq)
        m = t >= 3.0  # converged (transient < 1 s here)
        e0.append(np.abs(xs[m, 0] - amp * np.sin(freq * t[m])).max())
        e1.append(np.abs(xs[m, 1] - amp * freq * np.cos(freq * t[m])).max())
    e0, e1 = np.array(e0), np.array(e1)
    assert abs(_fit(hs, e0) - 2.0) < 0.3, e0
    assert abs(_fit(hs, e1) - 1.0) < 0.3, e1
    assert np.all(e0 <= 10 * L * hs**2), e0 / (L * hs**2)
    assert np.all(e1 <= 5 * L * hs), e1 / (L * hs)


@pytest.mark.parametrize("amp, freq", [(1.0, 1.0), (0.5, 2.0)])
def test_levant2_on_sinusoid(amp, freq):
    """Second-order differentiator, L = 2 |f'''|max.  Levant (2003): |x_i − f^(i)| ≤ μ_i L
    τ^(3−i).  With the forward-Euler realisation (SPEC §8) x0 can only follow f if
    x1 ≈ (f(t+τ) − f(t))/τ, so x1 estimates f' at the half step t + τ/2 (a known
    property of the Euler discretisation, Livne & Levant 2014); against f'(t + τ/2) the
    τ² order is recovered.  Checked: orders 3, 2 (at the half step), 1 for x2 (±0.4),
    and the explicit Euler bias |x1 − f'(t)| ≈ τ/2 |f''|max."""
    L = 2 * amp * freq**3
    hs = np.array([1e-3, 2.5e-4, 1e-4])
    e0, e1h, e1, e2 = [], [], [], []
    for dt in hs:
        t, xs = _run_levant(2, L, dt, 7.0, amp, freq)
        m = t >= 4.5  # converged (transient ≈ 2.5 s at L = 2)
        tm = t[m]
        e0.append(np.abs(xs[m, 0] - amp * np.sin(freq * tm)).max())
        e1h.append(np.abs(xs[m, 1] - amp * freq * np.cos(freq * (tm + dt / 2))).max())
        e1.append(np.abs(xs[m, 1] - amp * freq * np.cos(freq * tm)).max())
        e2.append(np.abs(xs[m, 2] + amp * freq**2 * np.sin(freq * tm)).max())
    e0, e1h, e1, e2 = map(np.array, (e0, e1h, e1, e2))
    assert abs(_fit(hs, e0) - 3.0) < 0.4, e0
    assert abs(_fit(hs, e1h) - 2.0) < 0.4, e1h
    assert abs(_fit(hs, e2) - 1.0) < 0.4, e2
    np.testing.assert_allclose(e1, hs / 2 * amp * freq**2, rtol=0.1)
    assert np.all(e2 <= 5 * L * hs), e2 / (L * hs)


def test_float64_thirds_and_sixths_are_accurate_and_differentiable():
    # float64 a^(1/3), a^(2/3), a^(1/6) come from a vectorised cube root (bit-level guess and
    # three Halley steps) instead of exp(p log a): compared with NumPy's cbrt over 600 decades
    from quadjax.core._math import spow

    with jax.enable_x64(True):
        x = np.concatenate([np.geomspace(1e-300, 1e300, 60001), np.random.default_rng(0).uniform(0, 10, 20000)])
        c = np.cbrt(x)
        for p, ref in ((1 / 3, c), (2 / 3, c * c), (1 / 6, np.sqrt(c))):
            got = np.asarray(jax.jit(lambda a, p=p: spow(a, p))(jnp.asarray(x, jnp.float64)))
            assert got.dtype == np.float64
            np.testing.assert_allclose(got, ref, rtol=2e-15, atol=0)
        assert np.asarray(spow(jnp.asarray([0.0, -1.0], jnp.float64), 2 / 3)).tolist() == [0.0, 0.0]
        for p in (1 / 3, 2 / 3, 1 / 6):  # the derivative p a^(p-1), also through jit and vmap
            a = jnp.asarray([1e-6, 0.3, 2.0, 7e5], jnp.float64)
            g = jax.jit(jax.vmap(jax.grad(lambda t, p=p: spow(t, p))))(a)
            np.testing.assert_allclose(np.asarray(g), p * np.asarray(a) ** (p - 1), rtol=1e-14)
