"""Motor dynamics of the full model (``docs/model.md``, "Motor dynamics") against closed forms.

The expected values are integrals written out by hand: a first-order lag
``w(t) = wc + (w0 − wc) e^{−t/τ}`` integrated analytically (thrust impulse, drag-torque
impulse), conservation of angular momentum about z for the spin-up reaction torque, the
roots of a quadratic thrust curve, and central finite differences for the gradient.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.core._dynamics import PlantState, forces_torques
from quadjax.core._models import motor_step

jax.config.update("jax_enable_x64", True)

BASE = dataclasses.replace(qj.paper().quad, c1=np.float64(0.0))  # no rotational damping: clean integrals
M, G, B, D = (float(getattr(BASE, k)) for k in ("mass", "g", "b", "d"))
IZ = float(BASE.iz)
SPINS = np.array([1.0, -1.0, 1.0, -1.0])  # '+': rotors 1 and 3 spin about +z (docs/model.md)


def _quad(**kw):
    return dataclasses.replace(BASE, **{k: v if isinstance(v, str) else np.float64(v) for k, v in kw.items()})


def _state(rotor):
    z = jnp.zeros(3)
    return PlantState(jnp.array([0.0, 0.0, 1.0]), z, z, z, jnp.asarray(rotor, jnp.float64))


def _run(quad, w0, wc, T, dt, spin_up=False, substeps=4):
    step = jax.jit(
        lambda s: motor_step(quad, s, jnp.asarray(wc, jnp.float64), dt, qj.core.RK4(substeps=substeps), spin_up=spin_up)
    )
    s = _state(w0)
    for _ in range(round(T / dt)):
        s = step(s)
    return s


def _int_w(w0, wc, tau, T):
    """∫0^T w dt and ∫0^T w² dt for w = wc + (w0 − wc) e^{−t/τ} (τ = 0: w = wc)."""
    d = np.asarray(w0) - np.asarray(wc)
    if tau == 0:
        return wc * T, wc**2 * T
    e1, e2 = 1 - np.exp(-T / tau), 1 - np.exp(-2 * T / tau)
    return wc * T + d * tau * e1, wc**2 * T + 2 * wc * d * tau * e1 + d**2 * tau / 2 * e2


@pytest.mark.parametrize("tau", [0.02, 0.1])
def test_lagged_rotor_speed_and_thrust_impulse_are_exact(tau):
    """All four rotors step from w0 to wc: the speed follows the exponential, and the
    vertical velocity is (b/m) ∫ Σ w² dt − g T (the lag is resolved within every step, not
    held at its end-of-step value); what remains is RK4's O(h⁴) error of integrating the
    exponentials (h = dt/4)."""
    q = _quad(tau_m=tau)
    w0 = np.full(4, 380.0)
    wc = np.full(4, 260.0)
    T, dt = 0.3, 0.01
    s = _run(q, w0, wc, T, dt)
    np.testing.assert_allclose(np.asarray(s.rotor), wc + (w0 - wc) * np.exp(-T / tau), rtol=1e-13)
    _, i2 = _int_w(w0, wc, tau, T)
    vz = B / M * i2.sum() - G * T
    np.testing.assert_allclose(float(s.vel[2]), vz, rtol=1e-6)


def test_the_old_held_lag_would_fail_the_thrust_impulse():
    """The check above can fail: holding the end-of-step speed over the step (0.2's
    discretisation) misses the thrust impulse by O(dt)."""
    tau, T, dt = 0.05, 0.3, 0.01
    w0, wc = 380.0, 260.0
    n = round(T / dt)
    held = sum((wc + (w0 - wc) * np.exp(-(k + 1) * dt / tau)) ** 2 for k in range(n)) * dt * 4
    _, i2 = _int_w(np.full(4, w0), np.full(4, wc), tau, T)
    assert abs(held - i2.sum()) / i2.sum() > 1e-3


@pytest.mark.parametrize("tau", [0.0, 0.05])
@pytest.mark.parametrize("spin_up", [False, True])
def test_yaw_step_conserves_angular_momentum(tau, spin_up):
    """Rotors 1, 3 speed up and 2, 4 slow down (no roll or pitch torque): about z,
    Iz ωz(T) = ∫ τz dt − Iw ΔΩ_r with τz = −d Σ s_i w_i² — the last term only with the
    spin-up reaction torque, and then for an instantaneous motor too (an impulse)."""
    iw = 3e-4
    q = _quad(tau_m=tau, iw=iw)
    w0 = np.full(4, 350.0)
    wc = np.array([420.0, 280.0, 420.0, 280.0])
    T, dt = 0.5, 0.005
    s = _run(q, w0, wc, T, dt, spin_up=spin_up)
    _, i2 = _int_w(w0, wc, tau, T)
    w_end = wc + (w0 - wc) * (np.exp(-T / tau) if tau > 0 else 0.0)
    d_omega_r = SPINS @ (w_end - w0)
    wz = (-D * SPINS @ i2 - (iw * d_omega_r if spin_up else 0.0)) / IZ
    np.testing.assert_allclose(float(s.rate[2]), wz, rtol=1e-8)
    assert abs(iw * d_omega_r / IZ) > 1e-2 * abs(wz)  # the spin-up term is not negligible here
    np.testing.assert_allclose(np.asarray(s.rate[:2]), 0.0, atol=1e-12)


def test_thrust_curve_hover_speed_and_forces():
    """With thrust b0 + b1 w + b w² and torque d0 + d1 w + d w² per rotor: the hover speed
    is the positive root at m g / 4, and thrust and torques are the per-rotor sums."""
    b0, b1, d0, d1 = -0.05, 2.0e-4, 1e-4, 3e-7
    q = _quad(b0=b0, b1=b1, d0=d0, d1=d1, rotor_curve="polynomial")
    wh = float(qj.core.hover_speed(q))
    root = (-b1 + np.sqrt(b1**2 - 4 * B * (b0 - M * G / 4))) / (2 * B)
    np.testing.assert_allclose(wh, root, rtol=1e-13)
    w = np.array([300.0, 320.0, 340.0, 360.0])
    f = b0 + b1 * w + B * w**2
    qz = d0 + d1 * w + D * w**2
    thrust, tau = forces_torques(q, jnp.asarray(w**2))
    L = float(q.arm)
    np.testing.assert_allclose(float(thrust), f.sum(), rtol=1e-13)
    np.testing.assert_allclose(
        np.asarray(tau), [L * (f[3] - f[1]), L * (f[2] - f[0]), qz[1] + qz[3] - qz[0] - qz[2]], rtol=1e-12
    )


def _full(**quad):
    cfg = qj.paper().set("model", "full").set("sim.duration", 2.0)
    for k, v in quad.items():
        cfg = cfg.set(f"quad.{k}", v)
    return cfg


def test_closed_loop_hovers_on_a_thrust_curve():
    """The mixer inverts the curve: the full model holds its altitude (the circle's z is
    constant) with a curve that has an offset and a linear term."""
    cfg = _full(rotor_curve="polynomial", b0=-0.05, b1=2.0e-4)
    run = qj.simulate(cfg, dtype=jnp.float64)
    assert bool(run.metrics.ok)
    z = np.asarray(run.log.position)[:, 2]
    assert np.max(np.abs(z - 1.0)) < 0.02, np.max(np.abs(z - 1.0))


def test_speed_limits_hold_and_count_as_saturation():
    """Rotor speeds stay inside [rotor_speed_min, rotor_speed_max]; a limit inside the
    flight envelope clips (the saturation metric rises)."""
    free = qj.simulate(_full(), dtype=jnp.float64)
    w = np.asarray(free.log.rotor_speeds)
    lo, hi = float(np.min(w)), float(np.max(w))
    cap = qj.simulate(
        _full(rotor_speed_min=lo + 0.3 * (hi - lo), rotor_speed_max=hi - 0.3 * (hi - lo)), dtype=jnp.float64
    )
    wc = np.asarray(cap.log.rotor_speeds)
    assert wc.min() >= lo + 0.3 * (hi - lo) - 1e-9 and wc.max() <= hi - 0.3 * (hi - lo) + 1e-9
    assert float(cap.metrics.saturated_fraction) > float(free.metrics.saturated_fraction)


def test_motor_lag_gradient_matches_finite_difference():
    """d(vz after a rotor step)/dτ_m through the exact lag, against a central difference."""
    w0, wc = np.full(4, 380.0), np.full(4, 260.0)

    def vz(tau):
        q = dataclasses.replace(BASE, tau_m=tau)
        one = lambda _, s: motor_step(q, s, jnp.asarray(wc), 0.01, qj.core.RK4(substeps=2))  # noqa: E731
        return jax.lax.fori_loop(0, 10, one, _state(w0)).vel[2]

    g = float(jax.jit(jax.grad(vz))(0.05))
    h = 1e-6
    f = jax.jit(vz)
    fd = (float(f(0.05 + h)) - float(f(0.05 - h))) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-6)
    # and it agrees with the closed form's derivative
    _, i2p = _int_w(w0, wc, 0.05 + h, 0.1)
    _, i2m = _int_w(w0, wc, 0.05 - h, 0.1)
    np.testing.assert_allclose(g, B / M * (i2p.sum() - i2m.sum()) / (2 * h), rtol=1e-5)


def test_curve_terms_without_a_polynomial_curve_are_refused():
    with pytest.raises(qj.ConfigError, match="quad.b1.*rotor_curve = 'polynomial'"):
        qj.simulate(_full(b1=2.0e-4))
    with pytest.raises(qj.ConfigError, match="rotor_speed_min"):
        qj.simulate(_full(rotor_speed_min=500.0, rotor_speed_max=400.0))


def test_spin_up_is_a_switch_of_the_full_model():
    cfg = qj.paper().set("model", "full")
    assert cfg.model.spin_up is False
    assert cfg.set("model.spin_up", True).model.spin_up is True
    with pytest.raises(qj.ConfigError, match="model.spin_up"):
        cfg.set("model.spin_up", "yes")
