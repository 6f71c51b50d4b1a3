"""Conformance of the full model with rotorpy (spencerfolk/rotorpy, an independent NumPy/SciPy
simulator; the ``test`` extra installs it), for every vehicle preset, with motor lag on.

The convention mapping (``docs/model.md``, "Conformance with rotorpy"): rotorpy's state is
``x, v`` (world, z up), the attitude quaternion ``[i, j, k, w]`` (body to world), body rates
``w`` and the rotor speeds; its rotor ``i`` sits at ``r_i`` and pushes ``k_eta w_i²`` along
body z, with the yaw torque ``dir_i k_m w_i²``.  quadjax's rotor ``i`` sits at
``l (x̂_i, ŷ_i)`` with spin ``s_i`` and drag torque ``−s_i d w_i²``: so ``r_i = l (x̂_i, ŷ_i, 0)``,
``dir_i = −s_i``, ``k_eta = b``, ``k_m = d``, and the ZYX Euler angles map to the quaternion
of ``Rz(ψ) Ry(θ) Rx(φ)``.  rotorpy has no linear rotational damping (quadjax ``c1 = 0``
here), its aerodynamic drag is switched off (``aero=False``; quadjax ``k_rd = 0``), and it
models no rotor inertia: with ``Iw > 0`` and the spin-up torque on, the reference is rotorpy
plus the two textbook rotor-momentum terms ``−ω × (Iw Ω_r e3) − Iw Ω̇_r e3`` in its body
torque (a subclass below; everything else is rotorpy's own code).  Presets without a motor
time constant (rotorpy needs one) are compared at ``τ_m = 0.05 s``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _rotorpy import rotorpy_params  # tests/_rotorpy.py: the mapping

import quadjax as qj
from quadjax.config import VEHICLES
from quadjax.core import RK4
from quadjax.core._dynamics import PlantState, euler_rates, plant_rhs, rotation
from quadjax.core._frames import frame_of
from quadjax.core._models import motor_step

multirotor = pytest.importorskip("rotorpy.vehicles.multirotor", reason="rotorpy is in the test extra")
from scipy.spatial.transform import Rotation  # noqa: E402

jax.config.update("jax_enable_x64", True)

PRESETS = sorted(VEHICLES)
IW_FOR_SPIN_UP = 3e-6  # kg m^2 per unit of Iz/1e-2 scale, see _quad: presets with Iw = 0 get one


def _quad(name: str, spin_up: bool):
    q = VEHICLES[name].quad()
    tau = float(q.tau_m) if float(q.tau_m) > 0 else 0.05
    iw = float(q.iw)
    if spin_up and iw == 0.0:  # a rotor inertia of the vehicle's scale: 1 % of Iz
        iw = 0.01 * float(q.iz)
    if not spin_up:
        iw = 0.0
    f64 = np.float64
    return dataclasses.replace(q, c1=f64(0.0), k_rd=f64(0.0), tau_m=f64(tau), iw=f64(iw))


class WithRotorInertia(multirotor.Multirotor):
    """rotorpy plus the rotors' angular momentum ``Iw Ω_r e3`` (``Ω_r = Σ spin_i w_i``, spin
    opposite to rotorpy's torque direction): gyroscopic ``−ω × h`` and spin-up ``−ḣ``."""

    def __init__(self, params, iw, **kw):
        super().__init__(params, **kw)
        self.iw = iw
        self.spin = -np.asarray(params["rotor_directions"], dtype=float)

    def _s_dot_fn(self, t, s, cmd_rotor_speeds):
        sd = super()._s_dot_fn(t, s, cmd_rotor_speeds)
        w, rotor, rotor_acc = s[10:13], s[16:20], sd[16:20]
        h = self.iw * (self.spin @ rotor) * np.array([0.0, 0.0, 1.0])
        hdot = self.iw * (self.spin @ rotor_acc) * np.array([0.0, 0.0, 1.0])
        sd[10:13] += self.inv_inertia @ (-np.cross(w, h) - hdot)
        return sd


def _quat(ang):
    """[i, j, k, w] of ``Rz(ψ) Ry(θ) Rx(φ)`` (half-angle products), in JAX for its jvp."""
    hp, ht, hs = ang[0] / 2, ang[1] / 2, ang[2] / 2
    cf, sf, ct, st, cs, ss = jnp.cos(hp), jnp.sin(hp), jnp.cos(ht), jnp.sin(ht), jnp.cos(hs), jnp.sin(hs)
    return jnp.stack(
        [
            sf * ct * cs - cf * st * ss,
            cf * st * cs + sf * ct * ss,
            cf * ct * ss - sf * st * cs,
            cf * ct * cs + sf * st * ss,
        ]
    )


def _vehicle(q, spin_up):
    p = rotorpy_params(q)
    kw = dict(control_abstraction="cmd_motor_speeds", aero=False)
    kw["integrator_kwargs"] = {"method": "DOP853", "rtol": 1e-12, "atol": 1e-12}
    return WithRotorInertia(p, float(q.iw), **kw) if spin_up else multirotor.Multirotor(p, **kw)


def _rp_state(pos, vel, ang, rate, rotor):
    return {
        "x": np.asarray(pos, float),
        "v": np.asarray(vel, float),
        "q": np.asarray(_quat(jnp.asarray(ang))),
        "w": np.asarray(rate, float),
        "wind": np.zeros(3),
        "rotor_speeds": np.asarray(rotor, float),
    }


def _rel(a, b, scale):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / scale)


def test_the_quaternion_map_is_scipys_zyx():
    rng = np.random.default_rng(0)
    for _ in range(5):
        ang = rng.uniform(-1.2, 1.2, 3)
        R = Rotation.from_quat(np.asarray(_quat(jnp.asarray(ang)))).as_matrix()
        np.testing.assert_allclose(R, np.asarray(rotation(jnp.asarray(ang))), atol=1e-14)


@pytest.mark.parametrize("spin_up", [False, True], ids=["lag", "lag+spin_up"])
@pytest.mark.parametrize("name", PRESETS)
def test_state_derivatives_agree(name, spin_up):
    """At random states and commands: world acceleration, body angular acceleration, rotor
    accelerations and the attitude rate agree to 1e-9 relative (of each vector's size)."""
    q = _quad(name, spin_up)
    vehicle = _vehicle(q, spin_up)
    rng = np.random.default_rng(1)
    wh = float(qj.core.hover_speed(q))
    for _ in range(8):
        pos, vel = rng.normal(0, 1, 3), rng.normal(0, 2, 3)
        ang = rng.uniform(-0.8, 0.8, 3)
        rate = rng.normal(0, 2, 3)
        rotor = wh * rng.uniform(0.7, 1.3, 4)
        cmd = wh * rng.uniform(0.7, 1.3, 4)
        st = PlantState(*(jnp.asarray(x) for x in (pos, vel, ang, rate, rotor)))
        d = plant_rhs(q, st, jnp.asarray(cmd), spin_up=spin_up)
        qdot = jax.jvp(_quat, (jnp.asarray(ang),), (euler_rates(jnp.asarray(ang), jnp.asarray(rate)),))[1]
        s = multirotor.Multirotor._pack_state(_rp_state(pos, vel, ang, rate, rotor))
        ref = vehicle._s_dot_fn(0.0, s, cmd)
        for mine, theirs in ((d.vel, ref[3:6]), (d.rate, ref[10:13]), (d.rotor, ref[16:20]), (qdot, ref[6:10])):
            theirs = np.asarray(theirs)
            assert _rel(mine, theirs, np.max(np.abs(theirs))) <= 1e-9, (name, np.asarray(mine), theirs)
        np.testing.assert_allclose(np.asarray(d.pos), vel, rtol=1e-15)


def _commands(q):
    """A constant rotor command near hover that rolls, pitches and yaws the vehicle slowly
    (about 0.3 rad/s² on roll and pitch) so that 2 s stay well inside the Euler chart."""
    wh = float(qj.core.hover_speed(q))
    fr = frame_of(q.frame)
    L, b, d = float(q.arm), float(q.b), float(q.d)
    # per-rotor speed offsets giving +roll, +pitch and +yaw torque (from the layout's geometry)
    rows = np.array([[r[1] for r in fr.rotors], [-r[0] for r in fr.rotors], [-r[2] for r in fr.rotors]])
    gain = np.array([L * b * 2 * wh / float(q.ix), L * b * 2 * wh / float(q.iy), d * 2 * wh / float(q.iz)])
    alpha = np.array([0.3, -0.2, 0.5])  # rad/s^2 wanted
    dw = sum(alpha[k] / gain[k] * rows[k] / np.sum(rows[k] ** 2) for k in range(3))
    return wh * np.ones(4) * 1.002 + dw, wh * np.ones(4) * 0.98


@pytest.mark.parametrize("spin_up", [False, True], ids=["lag", "lag+spin_up"])
@pytest.mark.parametrize("name", PRESETS)
def test_two_second_open_loop_trajectories_agree(name, spin_up):
    """2 s at a constant command, starting from rotors 2 % below hover (the lag acts): the
    position, velocity, attitude, body rates and rotor speeds agree to 1e-6 relative."""
    q = _quad(name, spin_up)
    vehicle = _vehicle(q, spin_up)
    cmd, w0 = _commands(q)
    dt, T = 0.01, 2.0
    st = PlantState(jnp.array([0.0, 0.0, 1.0]), jnp.zeros(3), jnp.zeros(3), jnp.zeros(3), jnp.asarray(w0))
    step = jax.jit(lambda s: motor_step(q, s, jnp.asarray(cmd), dt, RK4(substeps=10), spin_up=spin_up))
    rs = _rp_state(st.pos, st.vel, st.ang, st.rate, st.rotor)
    for _ in range(round(T / dt)):
        st = step(st)
        rs = vehicle.step(rs, {"cmd_motor_speeds": cmd}, dt)
    ang = np.asarray(st.ang)
    assert np.max(np.abs(ang[:2])) < 1.0, ang  # the test stays inside the Euler chart
    assert np.max(np.abs(np.asarray(st.rate))) > 0.1  # and something happened
    R_mine = np.asarray(rotation(st.ang))
    R_theirs = Rotation.from_quat(rs["q"]).as_matrix()
    checks = {
        "position": (st.pos, rs["x"]),
        "velocity": (st.vel, rs["v"]),
        "attitude": (R_mine, R_theirs),
        "rates": (st.rate, rs["w"]),
        "rotors": (st.rotor, rs["rotor_speeds"]),
    }
    for what, (mine, theirs) in checks.items():
        scale = max(float(np.max(np.abs(theirs))), 1e-12)
        assert _rel(mine, theirs, scale) <= 1e-6, (name, what, np.asarray(mine), theirs)


def test_spin_up_torque_is_what_rotorpy_leaves_out():
    """Where the peer models less: without the rotor-inertia terms rotorpy's yaw rate after
    the same 2 s differs from quadjax's (spin-up on) by about Iw ΔΩ_r / Iz — the size the
    docs quote for the paper vehicle."""
    q = _quad("bresciani2008", True)
    plain = _vehicle(q, False)
    cmd, w0 = _commands(q)
    dt = 0.01
    st = PlantState(jnp.array([0.0, 0.0, 1.0]), jnp.zeros(3), jnp.zeros(3), jnp.zeros(3), jnp.asarray(w0))
    step = jax.jit(lambda s: motor_step(q, s, jnp.asarray(cmd), dt, RK4(substeps=10), spin_up=True))
    rs = _rp_state(st.pos, st.vel, st.ang, st.rate, st.rotor)
    for _ in range(200):
        st = step(st)
        rs = plain.step(rs, {"cmd_motor_speeds": cmd}, dt)
    spins = np.array([r[2] for r in frame_of(q.frame).rotors])
    predicted = float(q.iw) * spins @ (np.asarray(st.rotor) - w0) / float(q.iz)
    gap = float(rs["w"][2] - st.rate[2])
    assert abs(predicted) > 1e-3
    np.testing.assert_allclose(gap, predicted, rtol=0.05)
