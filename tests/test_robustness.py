"""Robustness: disturbances against closed forms, seeded randomness, null objects,
the turbulence spectrum, motor saturation and lag, and the Monte Carlo command."""

import dataclasses
import json
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.cli._cli import main
from quadjax.studies._robust import report_markdown


def _hover_yaw(model, duration=12.0, extra=None):
    items = {
        "trajectory.kind": "hover",
        "trajectory.yaw": 0.1,
        "trajectory.step_time": 0.0,
        "adapt.gamma_p": 0.0,
        "adapt.gamma_d": 0.0,
        "sim.duration": duration,
        "model": model,
        "sim.log_every": 1,
    }
    items.update(extra or {})
    return qj.apply_overrides(qj.paper(), items)


@pytest.mark.parametrize("model", ["reduced", "full"])
def test_constant_torque_shifts_yaw_as_closed_form(model):
    """Adaptation off: ψ̈ = −C1 ψ̇ + κp (ψc − ψ) − κd ψ̇ + τ/Iz, so ψ_ss − ψc = τ/(Iz κp)."""
    tau = 2e-4
    cfg = _hover_yaw(model, extra={"disturbance.kind": "constant", "disturbance.torque": [0.0, 0.0, tau]})
    r = qj.simulate(cfg, dtype=jnp.float64)
    psi = np.asarray(r.log.angles)[:, 2]
    kappa_p = 0.5 * 5.0**2  # kp0_scale · ωn²
    expected = tau / (14.2e-3 * kappa_p)
    np.testing.assert_allclose(psi[-1] - 0.1, expected, rtol=2e-3)
    # without the torque the offset vanishes
    r0 = qj.simulate(_hover_yaw(model), dtype=jnp.float64)
    assert abs(np.asarray(r0.log.angles)[-1, 2] - 0.1) < 1e-3 * expected


@pytest.mark.parametrize("model", ["reduced", "full"])
def test_zero_and_disabled_agree(model):
    """A zero disturbance or zero-std noise changes nothing but rounding.  Adding the zero
    force/torque is exact, but it is a different XLA program, and XLA's CPU backend may
    contract a*b + c into a fused multiply-add in one program and not the other: in the
    full model that shows at ~1e-15 (the reduced model happens to be bit-identical)."""
    base = qj.apply_overrides(qj.paper(), {"sim.duration": 2.0, "model": model})
    zero_d = qj.apply_overrides(base, {"disturbance.kind": "constant"})
    zero_n = qj.apply_overrides(base, {"noise.kind": "gaussian"})  # all standard deviations 0
    a, b, c = (qj.simulate(x, log=False).metrics for x in (base, zero_d, zero_n))
    for f in ("l2_e", "l2_ec", "l2_u", "pos_rms"):
        if model == "reduced":
            assert np.array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(b, f))), f
        np.testing.assert_allclose(np.asarray(getattr(a, f)), np.asarray(getattr(b, f)), rtol=1e-13, atol=1e-15)
        # zero-std noise goes through other fused arithmetic: equal to rounding only
        np.testing.assert_allclose(np.asarray(getattr(a, f)), np.asarray(getattr(c, f)), rtol=1e-12, atol=1e-15)


def test_turbulence_is_seeded():
    t = jnp.linspace(0.0, 10.0, 501)

    def f(seed):
        cfg = qj.apply_overrides(qj.paper(), {"disturbance.kind": "turbulence", "disturbance.seed": seed})
        return np.asarray(jax.vmap(lambda tt: cfg.disturbance(tt)[0])(t))

    a, b, c = f(3), f(3), f(4)
    assert np.array_equal(a, b) and not np.allclose(a, c)
    assert np.std(a[:, 0]) > 0.05


def test_turbulence_spectrum_matches_design():
    """Measured power spectrum (periodogram over whole periods, so no leakage) against
    the design spectrum integrated over bands, and the variance against its closed form."""
    sigma, tau, fmax, modes = 0.4, 0.3, 5.0, 128
    turb = qj.Turbulence(
        force_std=np.array([0.0, sigma, 0.0]),
        torque_std=np.zeros(3),
        time_constant=np.asarray(tau),
        f_max=np.asarray(fmax),
        modes=modes,
    )
    period = modes / fmax  # the process repeats after 1/Δf
    dt = 0.01
    n = int(round(2 * period / dt))
    t = jnp.arange(n, dtype=jnp.float64) * dt
    x = np.asarray(jax.jit(jax.vmap(lambda tt: turb(tt)[0][1]))(t))
    var = sigma**2 * 2 / math.pi * math.atan(2 * math.pi * fmax * tau)  # ∫_0^fmax S df
    np.testing.assert_allclose(np.var(x), var, rtol=0.01)
    X = np.fft.rfft(x - x.mean())
    power = 2 * np.abs(X) ** 2 / n**2  # variance carried by each frequency bin
    f = np.fft.rfftfreq(n, dt)
    df = fmax / modes
    edges = [0, 13, 26, 51, 90, 128]  # band edges on the line grid (about 0, 0.5, 1, 2, 3.5, 5 Hz)
    for lo, hi in zip(np.multiply(edges[:-1], df), np.multiply(edges[1:], df)):
        band = (f > lo) & (f < hi)
        fine = np.linspace(lo, hi, 4001)
        design = np.trapezoid(qj.core.turbulence_psd(fine, sigma, tau), fine)
        np.testing.assert_allclose(power[band].sum(), design, rtol=0.02, err_msg=f"band {lo:.2f}-{hi:.2f} Hz")
    assert power[f > fmax + 0.05].sum() < 1e-12 * var  # band-limited
    assert np.all(np.asarray(jax.vmap(lambda tt: turb(tt)[0][0])(t[:50])) == 0.0)  # other channels silent


def test_sensor_noise_is_seeded_and_matters():
    base = qj.apply_overrides(qj.paper(), {"sim.duration": 2.0, "noise.kind": "gaussian", "noise.angle_std": 1e-3})
    a = qj.simulate(base, log=False).metrics.l2_e
    b = qj.simulate(qj.apply_overrides(base, {}), log=False).metrics.l2_e
    c = qj.simulate(qj.apply_overrides(base, {"noise.seed": 9}), log=False).metrics.l2_e
    clean = qj.simulate(qj.apply_overrides(qj.paper(), {"sim.duration": 2.0}), log=False).metrics.l2_e
    assert np.array_equal(np.asarray(a), np.asarray(b))
    assert not np.array_equal(np.asarray(a), np.asarray(c))
    assert not np.allclose(np.asarray(a), np.asarray(clean))


def _climb(tau_m):
    return qj.apply_overrides(
        qj.paper(),
        {
            "model": "full",
            "sim.duration": 0.2,
            "sim.log_every": 1,
            "trajectory.kind": "hover",
            "trajectory.yaw": 0.0,
            "trajectory.step": [0.0, 0.0, 5.0],
            "trajectory.step_time": 0.0,
            "quad.tau_m": tau_m,
        },
    )


def test_saturation_closed_form_on_a_step():
    """A 5 m altitude step asks for more than ttw·m·g: all four rotors sit at w_max, so
    z̈ = (ttw − 1) g exactly, z = z0 + (ttw − 1) g t²/2 (Euler: exact up to O(dt))."""
    r = qj.simulate(_climb(0.0), dtype=jnp.float64)
    t = np.asarray(r.log.time)
    z = np.asarray(r.log.position)[:, 2]
    g = 9.81
    np.testing.assert_allclose(z, 1.0 + 0.5 * g * t**2, atol=g * 0.2 * 1e-3)
    w = np.asarray(r.log.rotor_speeds)
    w_max = math.sqrt(2.0 * 1.0 * g / (4 * 54.2e-6))
    np.testing.assert_allclose(w, w_max, rtol=1e-12)
    assert float(r.metrics.saturated_fraction) == 1.0
    full = qj.simulate(qj.apply_overrides(qj.paper(), {"model": "full", "sim.duration": 5.0}), log=False)
    assert float(full.metrics.saturated_fraction) == 0.0


def test_motor_lag_closed_form_on_a_step():
    """Saturated command held at w_max: w_k = w_max + (w_h − w_max) e^{−(k+1) dt/τ}
    (the lag is discretised exactly)."""
    tau = 0.05
    r = qj.simulate(_climb(tau), dtype=jnp.float64)
    w = np.asarray(r.log.rotor_speeds)
    g, b = 9.81, 54.2e-6
    w_max, w_h = math.sqrt(2 * g / (4 * b)), math.sqrt(g / (4 * b))
    k = np.arange(w.shape[0])
    expected = w_max + (w_h - w_max) * np.exp(-(k + 1) * 1e-3 / tau)
    for i in range(4):
        np.testing.assert_allclose(w[:, i], expected, rtol=1e-12)


BAD = [
    (["--perturb", "mass=±120%"], "between 0% and 100%"),
    (["--perturb", "mass=uniform:2:1"], "empty range"),
    (["--perturb", "mass"], "KEY=SPEC"),
    (["--perturb", "mass=gauss:1:2"], "must be ±P%"),
    (["--perturb", "c1=normal:0.5:0.1"], "bounded"),
    (["--perturb", "c1=loguniform:0:1"], "LO > 0"),
    (["--perturb", "plant.mas=±10%"], "unknown key; valid keys: plant.mass"),
    (["--perturb", "model=±10%"], "not a numeric leaf"),
    (["--perturb", "hosm.alpha_p=±10%"], "now mechanism.alpha_p"),
    (["--perturb", "mass=uniform:-1:2"], "must stay > 0"),
    (["--perturb", "mass=±10%", "--perturb", "plant.mass=±5%"], "perturbed twice"),
    (["--perturb", "mass=±10%", "--samples", "0"], "--samples"),
    (["--perturb", "mass=±10%", "--mechanisms", "pid"], "--mechanisms"),
    (["--perturb", "reference.zeta[7]=uniform:0.5:1"], "no axis index"),
]


@pytest.mark.parametrize("argv,words", BAD, ids=[w for _, w in BAD])
def test_bad_perturbations_fail_before_compile(tmp_path, capsys, argv, words):
    out = tmp_path / "r"
    assert main(["robustness", *argv, "--out", str(out)]) == 2
    assert words in capsys.readouterr().err
    assert not out.exists()


ARGS = [
    "--samples",
    "6",
    "--perturb",
    "mass=±20%",
    "--perturb",
    "ix=±30%",
    "--perturb",
    "c1=uniform:0:1",
    "--disturbance",
    "turbulence",
    "--set",
    "sim.duration=0.4",
    "--mechanisms",
    "mit_sm,mit_hosm",
    "--quiet",
    "--chunk",
    "4",
]


def test_monte_carlo_is_seeded_resumable_and_reported(tmp_path):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    assert main(["robustness", *ARGS, "--out", str(a)]) == 0
    assert main(["robustness", *ARGS, "--out", str(b)]) == 0
    assert main(["robustness", *ARGS, "--seed", "1", "--out", str(c)]) == 0
    ta, tb, tc = ((d / "results.csv").read_text() for d in (a, b, c))
    assert ta == tb and ta != tc
    for name in ("report.md", "report.json", "ecdf.png", "boxplots.png", "stable_fraction.png", "manifest.json"):
        assert (a / name).is_file(), name
    rep = json.loads((a / "report.json").read_text())
    assert set(rep["summary"]) == {"mit_sm", "mit_hosm"}
    s = rep["summary"]["mit_hosm"]
    assert s["samples"] == 6 and 0 <= s["within_bound"] <= s["stable"] <= 1
    # each sample has its own turbulence realisation and its own plant
    import csv

    rows = [r for r in csv.DictReader((a / "results.csv").open()) if r["mechanism"] == "mit_hosm"]
    assert len({r["disturbance.key"] for r in rows}) == 6 and len({r["plant.mass"] for r in rows}) == 6
    assert len({r["l2_e_pitch"] for r in rows}) == 6
    # the same samples for every mechanism
    other = [r for r in csv.DictReader((a / "results.csv").open()) if r["mechanism"] == "mit_sm"]
    assert [r["plant.mass"] for r in rows] == [r["plant.mass"] for r in other]
    # a finished study is not rerun without --resume; with it the table is unchanged
    assert main(["robustness", *ARGS, "--out", str(a)]) == 2
    assert main(["robustness", *ARGS, "--out", str(a), "--resume"]) == 0
    assert (a / "results.csv").read_text() == ta
    assert main(["robustness", *ARGS, "--seed", "5", "--out", str(a), "--resume"]) == 2


def test_large_seeds_keep_streams_distinct():
    """Each sample has its own turbulence stream, whatever the seed (stream indices stay
    exact in float32; the seed goes into the base key)."""
    cfg = qj.apply_overrides(
        qj.paper(), {"sim.duration": 0.3, "disturbance.kind": "turbulence", "disturbance.torque_std": 0.01}
    )
    for seed in (2024, 987654):
        rep = qj.robustness(cfg, [], 8, mechanisms=("mit",), seed=seed, progress=False)
        assert len(set(rep.result.column("l2_e_pitch").tolist())) == 8
    a = qj.robustness(cfg, [], 4, mechanisms=("mit",), seed=3, progress=False).result.column("l2_e_pitch")
    b = qj.robustness(cfg, [], 4, mechanisms=("mit",), seed=4, progress=False).result.column("l2_e_pitch")
    assert not np.array_equal(a, b)


def test_plant_mismatch_changes_only_the_plant():
    cfg = qj.apply_overrides(qj.paper(), {"sim.duration": 3.0, "plant.mass": 1.0})
    same = qj.simulate(cfg, log=False).metrics
    base = qj.simulate(qj.apply_overrides(qj.paper(), {"sim.duration": 3.0}), log=False).metrics
    np.testing.assert_allclose(np.asarray(same.l2_e), np.asarray(base.l2_e), rtol=1e-6)
    heavy_inertia = qj.apply_overrides(cfg, {"plant.iy": 2 * 8.1e-3})
    m = qj.simulate(heavy_inertia, log=False).metrics
    assert float(m.l2_e[1]) > 1.2 * float(base.l2_e[1])  # pitch suffers from the mismatch
    np.testing.assert_allclose(float(m.l2_e[2]), float(base.l2_e[2]), rtol=1e-3)  # yaw does not care


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class HalfMIT:
    """A toy mechanism defined only here: s_p = s_d = gain · e."""

    name = "half_mit_robust_test"
    label = "Half-MIT"
    color = "tab:gray"
    gain: Any = dataclasses.field(
        default_factory=lambda: np.full(3, 0.5), metadata=dict(kind="leaf", shape=(3,), check="positive", doc="gain")
    )

    def init(self, zeros):
        return ()

    def update(self, state, sigma, e, dt, smoothing):
        return (self.gain * e, self.gain * e), state


def test_default_mechanisms_are_the_registered_ones_at_call_time():
    cfg = qj.apply_overrides(qj.paper(), {"sim.duration": 0.2})
    perturbs = [qj.studies.parse_perturbation("mass=±10%")]
    qj.register("mechanism", HalfMIT)
    try:
        rep = qj.robustness(cfg, perturbs, 2, seed=1, progress=False)
        assert list(rep.summary) == list(qj.FAMILIES["mechanism"]) and HalfMIT.name in rep.summary
        mech = np.asarray([r[0] for r in rep.result.rows])
        for name in (HalfMIT.name, "mit"):
            rows = np.nonzero(mech == name)[0]
            for i in rows:
                mass = float(rep.result.column("plant.mass")[i])
                ref = qj.simulate(cfg.with_mechanism(name).set("plant.mass", mass), log=False).metrics
                np.testing.assert_allclose(rep.result.column("l2_e_pitch")[i], float(ref.l2_e[1]), rtol=1e-12)
        text = report_markdown(rep, perturbs, "# t")
        assert "| Half-MIT | 2 |" in text and "### MIT-HOSM" in text
    finally:
        qj.unregister("mechanism", HalfMIT.name)
    with pytest.raises(qj.ConfigError, match="--mechanisms"):
        qj.robustness(cfg, perturbs, 2, mechanisms=(HalfMIT.name,), progress=False)
