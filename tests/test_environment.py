"""Wind and faults (``quadjax.core._environment``, docs/model.md "Wind and faults").

Independent references:

* rotorpy's ``Multirotor`` with its aerodynamics on (``k_d = k_rd``, every other aero term
  0) and a wind in its state: the world acceleration at random states with zero body
  rates (where rotorpy's per-rotor local airspeed is the body airspeed), and the angular
  acceleration at equal rotor speeds (where rotorpy's rotor-drag moment cancels);
* a NumPy cross-product computation of the wrench of rotors with efficiencies;
* closed forms: the geometric controller (nominal mass, no integral) hovers
  ``Δm g / (m kp_z)`` low while it carries a payload and returns to the set point after
  the release; in a steady wind it settles ``D / (m kp)`` downwind, with the drag
  ``D = k_rd · 4 w_h · v_w`` of the hover speed ``w_h``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.config import VEHICLES
from quadjax.core import ConfigError
from quadjax.core._dynamics import PlantState, forces_torques, full_rhs, plant_rhs
from quadjax.core._frames import frame_of

DRAG = sorted(n for n in VEHICLES if float(VEHICLES[n].quad().k_rd) > 0)


def _hover(name="bresciani2008", duration=8.0):
    cfg = qj.paper().with_vehicle(name).set("model", "full").set("trajectory", "hover").set("trajectory.yaw", 0.0)
    cfg = cfg.set("controller", "geometric").set("sim.duration", duration)
    return cfg.set("trajectory.position", np.asarray(cfg.init.position))


def test_there_are_vehicles_with_rotor_drag():
    assert DRAG, "no preset has rotor drag: the wind tests below would test nothing"


# --- wind against rotorpy -------------------------------------------------------------


@pytest.mark.parametrize("name", DRAG)
def test_wind_enters_the_drag_as_rotorpys_airspeed(name):
    multirotor = pytest.importorskip("rotorpy.vehicles.multirotor", reason="rotorpy is in the test extra")
    from _rotorpy import rotorpy_params
    from test_conformance import _rp_state

    q = VEHICLES[name].quad()
    q = dataclasses.replace(q, c1=np.float64(0.0), iw=np.float64(0.0), tau_m=np.float64(0.05))
    vehicle = multirotor.Multirotor(
        rotorpy_params(q, k_d=float(q.k_rd)),
        control_abstraction="cmd_motor_speeds",
        aero=True,
    )
    rng = np.random.default_rng(3)
    wh = float(qj.core.hover_speed(q))
    for equal in (False, True):
        for _ in range(6):
            pos, vel, wind = rng.normal(0, 1, 3), rng.normal(0, 2, 3), rng.normal(0, 3, 3)
            ang = rng.uniform(-0.8, 0.8, 3)
            rotor = wh * (np.ones(4) * rng.uniform(0.8, 1.2) if equal else rng.uniform(0.7, 1.3, 4))
            st = PlantState(*(jnp.asarray(x) for x in (pos, vel, ang, np.zeros(3), rotor)))
            d = plant_rhs(q, st, jnp.asarray(rotor), air=jnp.asarray(wind))
            rs = _rp_state(pos, vel, ang, np.zeros(3), rotor)
            rs["wind"] = wind
            ref = np.asarray(vehicle._s_dot_fn(0.0, multirotor.Multirotor._pack_state(rs), rotor))
            np.testing.assert_allclose(np.asarray(d.vel), ref[3:6], rtol=0, atol=1e-9 * np.max(np.abs(ref[3:6])))
            if equal:  # rotorpy's rotor-drag moment −k_d Σ w_i r_i × v is 0 at equal speeds
                np.testing.assert_allclose(
                    np.asarray(d.rate), ref[10:13], rtol=0, atol=1e-9 + 1e-9 * np.abs(ref[10:13]).max()
                )
            # and the wind matters: the still-air acceleration differs
            still = plant_rhs(q, st, jnp.asarray(rotor))
            assert np.max(np.abs(np.asarray(still.vel) - ref[3:6])) > 1e-6


def test_a_still_wind_is_still_air():
    q = VEHICLES["crazyflie2"].quad()
    rng = np.random.default_rng(0)
    st = PlantState(*(jnp.asarray(rng.normal(0, 1, 3)) for _ in range(4)), jnp.full(4, 2000.0))
    a = full_rhs(q, st, st.rotor**2)
    b = full_rhs(q, st, st.rotor**2, air=jnp.zeros(3))
    for x, y in zip(a, b):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_steady_wind_pushes_the_hover_downwind_by_the_closed_form():
    cfg = _hover("crazyflie2", duration=8.0)
    vw = np.array([2.0, -1.0, 0.0])
    r = qj.simulate(cfg.set("wind", "wind").set("wind.velocity", vw.tolist()), log=False)
    q = cfg.quad
    wh = float(qj.core.hover_speed(q))
    drag = float(q.k_rd) * 4 * wh * vw  # still vehicle: the air moves past at v_w
    kp = np.asarray(cfg.controller.kp_pos)
    expected = drag[:2] / (float(q.mass) * kp[:2])
    err = np.asarray(r.final.plant.pos)[:2] - np.asarray(cfg.trajectory.position)[:2]
    assert np.all(np.abs(expected) > 1e-3)  # a visible offset
    np.testing.assert_allclose(err, expected, rtol=0.02)


def test_gusts_are_seeded_and_have_their_standard_deviation():
    w = qj.core.Wind(velocity=np.zeros(3), gust_std=np.array([1.0, 0.5, 0.0]), modes=256)
    t = jnp.linspace(0.0, 400.0, 40001)
    g = np.asarray(jax.vmap(w.air_velocity)(t))
    np.testing.assert_allclose(g.std(axis=0)[:2], [1.0, 0.5], rtol=0.1)
    assert np.all(g[:, 2] == 0)
    other = dataclasses.replace(w, key=np.asarray(jax.random.key_data(jax.random.key(9)), dtype=np.uint32))
    assert not np.allclose(np.asarray(jax.vmap(other.air_velocity)(t[:100])), g[:100])
    np.testing.assert_array_equal(np.asarray(jax.vmap(w.air_velocity)(t[:100])), g[:100])


# --- rotor efficiency -----------------------------------------------------------------


def _wrench_numpy(q, w, eff):
    """Rotor i at l (x̂_i, ŷ_i, 0), thrust f_i = η_i (b w² + b1 w + b0) along body z, drag
    torque q_i = η_i (d w² + d1 w + d0) about −s_i z: F = Σ f_i, M = Σ r_i × f_i e3 − Σ s_i q_i e3."""
    fr = frame_of(q.frame)
    f = eff * (float(q.b) * w**2 + float(q.b1) * w + float(q.b0))
    qq = eff * (float(q.d) * w**2 + float(q.d1) * w + float(q.d0))
    m = np.zeros(3)
    for i, (x, y, s) in enumerate(fr.rotors):
        m += np.cross(float(q.arm) * np.array([x, y, 0.0]), [0.0, 0.0, f[i]]) - s * qq[i] * np.array([0, 0, 1.0])
    return f.sum(), m


@pytest.mark.parametrize("name", sorted(VEHICLES))
def test_rotor_efficiency_scales_each_rotors_thrust_and_torque(name):
    q = VEHICLES[name].quad()
    rng = np.random.default_rng(5)
    wh = float(qj.core.hover_speed(q))
    for _ in range(4):
        w = wh * rng.uniform(0.6, 1.4, 4)
        eff = rng.uniform(0.3, 1.0, 4)
        thrust, tau = forces_torques(q, jnp.asarray(w**2), jnp.asarray(eff))
        ft, mt = _wrench_numpy(q, w, eff)
        np.testing.assert_allclose(float(thrust), ft, rtol=1e-12)
        np.testing.assert_allclose(np.asarray(tau), mt, rtol=1e-10, atol=1e-12 * np.abs(mt).max())
    # all ones: the fault-free wrench
    a = forces_torques(q, jnp.asarray(w**2))
    b = forces_torques(q, jnp.asarray(w**2), jnp.ones(4))
    np.testing.assert_allclose(float(a[0]), float(b[0]), rtol=1e-14)
    np.testing.assert_allclose(np.asarray(a[1]), np.asarray(b[1]), rtol=1e-12, atol=1e-18)


def test_a_rotor_fault_changes_nothing_before_its_time_and_is_flown_after():
    cfg = _hover("crazyflie2", duration=4.0).set("trajectory", "circle").set("trajectory.radius", 0.5)
    fault = cfg.set("fault", "step").set("fault.time", 2.0).set("fault.rotor_loss", [0.2, 0.0, 0.0, 0.0])
    a, b = qj.simulate(cfg), qj.simulate(fault)
    t = np.asarray(a.log.time)
    before = t < 2.0
    pa, pb = np.asarray(a.log.position), np.asarray(b.log.position)
    # the same numbers up to the rounding of the per-rotor sum (the fault's path sums η_i f_i)
    np.testing.assert_allclose(pa[before], pb[before], rtol=0, atol=1e-12)
    assert np.max(np.abs(pa[~before] - pb[~before])) > 1e-4  # the fault acts
    assert bool(b.metrics.ok)


# --- payload drop ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def dropped():
    cfg = _hover()
    c = cfg.set("fault", "step").set("fault.payload", 0.3 * float(cfg.quad.mass)).set("fault.time", 4.0)
    return c, qj.simulate(c)


def test_the_payload_hangs_the_hover_low_by_the_closed_form_until_it_is_dropped(dropped):
    cfg, r = dropped
    q = cfg.quad
    expected = -float(cfg.fault.payload) * float(q.g) / (float(q.mass) * float(cfg.controller.kp_pos[2]))
    t, z = np.asarray(r.log.time), np.asarray(r.log.position)[:, 2] - float(cfg.trajectory.position[2])
    np.testing.assert_allclose(z[t < 4.0][-1], expected, rtol=1e-3)
    assert abs(z[-1]) < 0.01 * abs(expected), z[-1]  # released: back at the set point
    assert z[(t > 4.0) & (t < 4.5)].max() > 0.5 * expected  # rising after the release


def test_a_fault_is_the_plant_seen_at_its_time():
    f = qj.core.Fault(time=np.float64(1.0), rotor_loss=np.array([0.5, 0, 0, 0.0]), payload=np.float64(0.2))
    q = VEHICLES["crazyflie2"].quad()
    p0, e0 = f.apply(q, 0.999)
    p1, e1 = f.apply(q, 1.0)
    assert float(p0.mass) == pytest.approx(float(q.mass) + 0.2)
    assert float(p1.mass) == float(q.mass)
    np.testing.assert_array_equal(np.asarray(e0), np.ones(4))
    np.testing.assert_array_equal(np.asarray(e1), [0.5, 1, 1, 1])


# --- bad input ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "sets, key, text",
    [
        ([("wind", "wind")], "wind", "acts only with model = 'full'"),
        ([("model", "full"), ("wind", "wind")], "plant.k_rd", "must be > 0 for a wind"),
        ([("fault", "step")], "fault", "acts only with model = 'full'"),
        (
            [("model", "full"), ("fault", "step"), ("fault.rotor_loss", [1.2, 0, 0, 0])],
            "fault.rotor_loss",
            "must be in [0, 1]",
        ),
        ([("model", "full"), ("fault", "step"), ("fault.payload", -0.1)], "fault.payload", ">= 0"),
    ],
)
def test_a_wind_or_fault_that_cannot_act_is_refused_in_one_line(sets, key, text):
    cfg = qj.paper()
    with pytest.raises(ConfigError) as e:
        for k, v in sets:
            cfg = cfg.set(k, v)
        qj.config.validate(cfg)
    msg = str(e.value)
    assert msg.startswith(key), msg
    assert text in msg and "\n" not in msg


# --- the compare scenarios --------------------------------------------------------------


def test_the_wind_and_fault_scenarios_share_one_program_per_arm_with_the_same_numbers(monkeypatch):
    """``wind``, ``rotor_fault`` and ``payload_drop`` (and the turbulence) in one compiled
    program per arm give the metrics of one program per scenario and arm, and each
    scenario's plant change acts (its metrics differ from the turbulence's)."""
    from quadjax.studies import _sweep
    from quadjax.studies._compare import compare

    calls = []
    real = _sweep.sweep
    monkeypatch.setattr(_sweep, "sweep", lambda *a, **k: calls.append(1) or real(*a, **k))
    cfg = qj.paper().with_vehicle("crazyflie2").set("model", "full").set("sim.duration", 0.6).set("sim.t0", 0.0)
    slow = {"controller": "geometric", "controller.kp_pos": [3.0, 3.0, 10.0]}
    arms = {"geometric": {"controller": "geometric"}, "slow": slow}
    scen = ["turbulence", "wind", "rotor_fault", "payload_drop"]
    kw = dict(scenarios=scen, metrics=["pos_rms_total", "effort"], resamples=200, progress=False)
    shared = compare(cfg, arms, 2, **kw)
    n_shared = len(calls)
    single = compare(cfg, arms, 2, share_compiles=False, **kw)
    assert (n_shared, len(calls) - n_shared) == (2, 8)
    for key, one in single.runs.items():
        both = shared.runs[key]
        np.testing.assert_array_equal(both.column("status"), one.column("status"))
        for m in ("pos_rms_total", "effort"):
            np.testing.assert_allclose(both.column(m), one.column(m), rtol=1e-9, atol=1e-12, err_msg=f"{key} {m}")
    base = single.runs[("turbulence", "geometric")].column("pos_rms_total")
    for sc in ("wind", "rotor_fault", "payload_drop"):
        assert not np.allclose(single.runs[(sc, "geometric")].column("pos_rms_total"), base, rtol=1e-6), sc


def test_a_wind_scenario_on_a_vehicle_without_drag_is_refused_before_anything_compiles():
    from quadjax.studies._compare import compare

    cfg = qj.paper().set("model", "full").set("sim.duration", 0.5)
    with pytest.raises(ConfigError, match=r"^plant\.k_rd") as e:
        compare(cfg, {"a": {}, "b": {"mechanism": "mit"}}, 2, scenarios=["wind"], progress=False)
    assert "\n" not in str(e.value)


def test_a_rotor_loss_after_the_end_of_the_run_is_advised_as_inert():
    from quadjax.config._advice import advice

    cfg = _hover("crazyflie2", duration=2.0).set("fault", "step").set("fault.rotor_loss", [0.2, 0.0, 0.0, 0.0])
    late = [m for m in advice(cfg.set("fault.time", 2.0)) if m.startswith("fault.rotor_loss")]
    assert len(late) == 1 and "never acts" in late[0], late
    assert not [m for m in advice(cfg.set("fault.time", 1.0)) if m.startswith("fault.")]
    # swept: no claim
    assert not [m for m in advice(cfg.set("fault.time", 2.0), swept_keys=["fault.time"]) if m.startswith("fault.")]
