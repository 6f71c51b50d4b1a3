"""Control latency (``latency.delay``, ``latency.buffer``; docs/model.md, Control latency):
the delay line against an independent reference loop (a Python list of past
measurements), the interpolation of fractional delays, the gradient in the delay against
central finite differences, a delay sweep that finds a delay margin, tuning with a delay,
and every bad input as one ``ConfigError``."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.cli._cli import main
from quadjax.config import QuadjaxInertSettingWarning
from quadjax.core import Observation, c2
from quadjax.core._loop import cast

DT = 1e-3
# Larger adaptation rates than the preset, so a few hundred steps visibly react to the delay.
SHORT = {"sim.duration": 0.3, "sim.log_every": 1, "adapt.gamma_p": 5e6, "adapt.gamma_d": 5e6}


def _cfg(**extra):
    return qj.set_many(qj.paper(), {**SHORT, **extra})


def _leaves_equal(a, b) -> bool:
    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    return len(la) == len(lb) and all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(la, lb))


# ------------------------------------------------------------------- delay 0, buffer off


def test_no_delay_line_by_default():
    cfg = _cfg()
    assert cfg.latency.buffer == 0 and float(cfg.latency.delay) == 0
    assert qj.config.init_state(cfg).delay_line is None  # the state of before: no extra leaf
    assert qj.simulate(cfg.set("sim.duration", 0.01), log=False).final.delay_line is None


def test_zero_delay_with_a_buffer_is_the_run_without():
    """Op by op (``jit=False``) the delay line at delay 0 returns the stored bits: the run is
    the no-buffer run bit for bit, sensor noise included.  Compiled, XLA fuses the two
    programs differently (the measurement is read back from the ring), so they agree to
    rounding only; that is checked over a longer horizon."""
    cfg = _cfg(**{"sim.duration": 0.012, "noise": "gaussian", "noise.position_std": 0.01, "noise.rate_std": 0.05})
    with jax.disable_jit():
        a = qj.simulate(cfg, jit=False)
        b = qj.simulate(cfg.set("latency.buffer", 4), jit=False)
    assert _leaves_equal(a.log, b.log) and _leaves_equal(a.metrics, b.metrics)
    assert _leaves_equal(a.final[:4], b.final[:4])
    cfg = cfg.set("sim.duration", 0.3)
    a, b = qj.simulate(cfg, log=False), qj.simulate(cfg.set("latency.buffer", 4), log=False)
    for x, y in zip(jax.tree_util.tree_leaves(a.metrics), jax.tree_util.tree_leaves(b.metrics)):
        np.testing.assert_allclose(np.asarray(y), np.asarray(x), rtol=1e-9, atol=1e-12)


# ------------------------------------------------------ the reference: a list of measurements


def _reference(cfg, delay_steps: float, steps: int):
    """An independent delay: the loop of ``core._loop.step`` written out again (no metrics),
    the measurements kept in a Python list and the controller fed ``(1 - f) m[k - n] +
    f m[k - n - 1]`` with ``n = floor(D)``, ``f = D - n``; before the start, the noise-free
    measurement of the initial state.  Returns per step (position, angles, u)."""
    cfg = cast(cfg, jnp.float64)
    dt = cfg.sim.dt

    @jax.jit
    def measure(k, plant):
        tp = cfg.trajectory(k * dt)
        pos, vel = cfg.model.observe(plant, tp)
        return pos, cfg.noise.measure(k, pos, vel, plant.ang, plant.rate)

    @jax.jit
    def advance(k, plant, ctrl, m):
        t = k * dt
        tp = cfg.trajectory(t)
        m_pos, m_vel, m_ang, m_rate = m
        obs = Observation(m_pos, m_vel, m_ang, m_rate, cfg.model.angle_rates(m_ang, m_rate))
        command, ctrl, _ = cfg.controller.update(cfg, ctrl, obs, tp, k, dt)
        u = command.accel / c2(cfg.quad)
        plant_next, _, _ = cfg.model.advance(cfg, plant, command.accel, u, tp, (m_pos, m_vel, m_ang), None, dt)
        return plant_next, ctrl, u

    s = qj.core._simulate.initial_state(cfg.set("latency.buffer", 0), jnp.float64)
    plant, ctrl = s.plant, s.controller
    tp0 = cfg.trajectory(jnp.zeros((), jnp.float64))
    first = (*cfg.model.observe(plant, tp0), plant.ang, plant.rate)
    n, f = int(np.floor(delay_steps)), delay_steps - np.floor(delay_steps)
    history, out = [], []
    for k in range(steps):
        kk = jnp.asarray(k, jnp.int32)
        pos, m = measure(kk, plant)
        history.append(m)
        older, newer = (history[k - j] if k - j >= 0 else first for j in (n + 1, n))
        seen = tuple((1 - f) * a + f * b for a, b in zip(newer, older))
        out.append((np.asarray(pos), np.asarray(plant.ang)))
        plant, ctrl, u = advance(kk, plant, ctrl, seen)
        out[-1] += (np.asarray(u),)
    return [np.stack(c) for c in zip(*out)]


NOISY = {"noise": "gaussian", "noise.angle_std": 0.002, "noise.position_std": 0.005}


@pytest.mark.parametrize("delay_steps", [3, 7.5])
def test_delay_matches_a_reference_loop(delay_steps):
    """An integer delay of N steps and a fractional one halfway between N and N + 1, with
    sensor noise (the delayed measurement is the noisy one of then), against the
    reference; a delay one step off is far from it, so the check discriminates."""
    steps = 120
    cfg = _cfg(**{"sim.duration": steps * DT, **NOISY})
    ref_pos, ref_ang, ref_u = _reference(cfg, delay_steps, steps)
    for d, close in ((delay_steps, True), (delay_steps + 1, False), (delay_steps - 1, False)):
        log = qj.simulate(cfg.set("latency.delay", d * DT)).log
        err = np.max(np.abs(np.asarray(log.u) - ref_u)) / np.max(np.abs(ref_u))
        if close:
            assert err < 1e-9, err
            np.testing.assert_allclose(np.asarray(log.angles), ref_ang, rtol=1e-9, atol=1e-13)
            np.testing.assert_allclose(np.asarray(log.position), ref_pos, rtol=1e-12, atol=1e-13)
        else:
            assert err > 1e-4, (d, err)


def test_half_step_blends_the_two_integer_delays():
    """Up to step N the runs with delays N, N + 1/2 and N + 1 steps all see the initial
    state, so their commands are equal; at step N + 1 the plant is still the same in all
    three and the half-step run sees exactly the mean of the two measurements the integer
    runs see.  One step apart they differ little, so its command is their mean to first
    order: a wrong weight (1/4, 3/4) would be off by a quarter of their difference."""
    n, steps = 4, 8
    cfg = _cfg(**{"sim.duration": steps * DT, "latency.buffer": 8})  # one program for the three
    u = {d: np.asarray(qj.simulate(cfg.set("latency.delay", d * DT)).log.u) for d in (n, n + 0.5, n + 1)}
    np.testing.assert_array_equal(u[n][: n + 1], u[n + 1][: n + 1])
    np.testing.assert_array_equal(u[n][: n + 1], u[n + 0.5][: n + 1])
    diff = np.abs(u[n][n + 1] - u[n + 1][n + 1])
    assert np.max(diff) > 1e-6 * np.max(np.abs(u[n][n + 1]))  # the check is not empty
    mean = 0.5 * (u[n][n + 1] + u[n + 1][n + 1])
    assert np.all(np.abs(u[n + 0.5][n + 1] - mean) <= 1e-3 * np.max(diff) + 1e-300), (u[n + 0.5][n + 1], mean, diff)


@pytest.mark.parametrize("delay, steps", [(0.07, 7), (0.29, 29)])
def test_integer_delay_is_exactly_that_many_steps(delay, steps):
    """``0.07 / 0.01`` is 7.000000000000001 and ``0.29 / 0.01`` 28.999999999999996 in
    floating point: each counts as its whole number of steps (the stored bits of that
    slot), not as an interpolation with the neighbouring slot."""
    from quadjax.core._latency import push_and_read

    assert delay / 0.01 != steps
    k = 40
    line = (k - 1 - jnp.arange(64.0))[:, None] * jnp.ones((64, 2))  # the measurement of step k-1-j in slot j
    _, (got,) = push_and_read(line, jnp.int32(k), (jnp.full(2, float(k)),), jnp.asarray(delay), 0.01)
    np.testing.assert_array_equal(np.asarray(got), [k - steps, k - steps])
    _, (half,) = push_and_read(line, jnp.int32(k), (jnp.full(2, float(k)),), jnp.asarray(delay + 0.005), 0.01)
    np.testing.assert_allclose(np.asarray(half), [k - steps - 0.5] * 2, rtol=1e-12)


def test_a_traced_delay_past_the_capacity_reads_the_oldest_slot():
    """Under tracing the delay cannot be refused: it is clamped to the capacity (never
    garbage), so it runs as the largest delay the line holds."""
    cfg = _cfg(**{"sim.duration": 0.05, "latency.buffer": 5})
    f = jax.jit(lambda d: qj.simulate(cfg.set("latency.delay", d), log=False).metrics.l2_e)
    np.testing.assert_array_equal(np.asarray(f(0.02)), np.asarray(f(0.005)))
    assert not np.array_equal(np.asarray(f(0.004)), np.asarray(f(0.005)))


# ------------------------------------------------------------------------ the gradient


def _cost(cfg):
    def cost(d):
        m = qj.simulate(cfg.set("latency.delay", d), log=False, dtype=jnp.float64).metrics
        return jnp.sum(m.l2_e) + jnp.sum(m.l2_ec) + m.pos_rms_total

    return cost


def test_gradient_in_the_delay_matches_finite_differences():
    """Smooth surrogates, float64: d cost / d delay inside a step (a fractional delay:
    central differences) and at delay 0 (one-sided, second order: the delay line's
    interpolation has a derivative there too)."""
    cfg = _cfg(**{"smoothing": "smooth", "smoothing.eps": 1e-2, "latency.buffer": 16})
    cost = _cost(cfg)
    g, f = jax.jit(jax.grad(cost)), jax.jit(cost)
    d0 = 12.3 * DT
    fds = [(float(f(d0 + h)) - float(f(d0 - h))) / (2 * h) for h in (1e-6, 1e-7)]
    gd = float(g(d0))
    assert abs(fds[0]) > 1e-3
    assert min(abs(gd - fd) for fd in fds) <= 1e-5 * abs(fds[0]), (gd, fds)
    h = 1e-7
    one_sided = (-3 * float(f(0.0)) + 4 * float(f(h)) - float(f(2 * h))) / (2 * h)
    g0 = float(g(0.0))
    assert g0 != 0 and abs(g0 - one_sided) <= 1e-4 * abs(one_sided), (g0, one_sided)


def test_a_traced_delay_without_a_delay_line_is_warned():
    cfg = _cfg(**{"sim.duration": 0.01})
    with pytest.warns(QuadjaxInertSettingWarning, match="latency.delay: traced"):
        g = jax.grad(lambda d: qj.simulate(cfg.set("latency.delay", d), log=False).metrics.pos_rms_total)(0.002)
    assert float(g) == 0.0  # what the warning says: no delay line, no effect


# ------------------------------------------------------------- sweep: a delay margin


def test_delay_sweep_finds_a_delay_margin():
    """One vmapped sweep over the delay (the sweep sizes the delay line for its largest
    value): the pitch tracking error grows with the delay and a long enough delay makes
    the loop diverge.  Each row is the single run with that delay."""
    cfg = qj.set_many(qj.paper(), {"sim.duration": 2.0})
    delays = (0.0, 0.02, 0.05, 0.1, 0.2, 0.4)
    spec = qj.SweepSpec(params=(qj.SweepParam("latency.delay", values=delays),))
    res = qj.sweep(cfg, spec, progress=False)
    status, l2 = res.column("status"), res.column("l2_e_pitch")
    assert list(status[:-1]) == ["ok"] * (len(delays) - 1) and status[-1] == "diverged"
    assert np.all(np.diff(l2[:-1]) > 0), l2
    one = qj.simulate(cfg.set("latency.delay", 0.1), log=False).metrics
    np.testing.assert_allclose(l2[3], float(one.l2_e[1]), rtol=1e-9)


# ----------------------------------------------------------------------------- tune


def test_tune_runs_with_a_delay_and_tunes_it():
    """Tuning with a nonzero delay, the delay itself among the tuned keys: without a bound
    the delay line holds 4x the start, which bounds the delay."""
    cfg = _cfg(**{"sim.duration": 0.2, "latency.delay": 0.01})
    r = qj.tune(cfg, ["latency.delay", "reference.zeta"], steps=2, progress=False)
    d = r.tuned_values["latency.delay"]
    assert 0 < d <= 0.04 + 1e-12 and np.isfinite(r.tuned_cost) and r.tuned_cost <= r.initial_cost
    assert r.config.latency.buffer == 0  # the tuned config sizes its own delay line
    assert np.isfinite(float(qj.simulate(r.config, log=False).metrics.pos_rms_total))


def test_tune_warns_at_the_delay_lines_capacity():
    """A delay tuned up to the capacity of its delay line (its upper bound) is said; the
    gradient at the capacity is the one from below (not zero)."""
    cfg = _cfg(**{"sim.duration": 0.2, "latency.delay": 0.008, "latency.buffer": 10})
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        r = qj.tune(cfg, ["latency.delay"], steps=4, learning_rate=1.0, progress=False)
    said = [str(w.message) for w in seen if issubclass(w.category, QuadjaxInertSettingWarning)]
    assert len(said) == 1 and "capacity of the delay line" in said[0], said  # no zero-gradient advice
    assert said == r.advice
    assert r.tuned_values["latency.delay"] == pytest.approx(0.01)
    assert r.config.latency.buffer == 10


# ------------------------------------------------------------------------- bad inputs


@pytest.mark.parametrize(
    "items, key, text",
    [
        ({"latency.delay": -0.01}, "latency.delay", "finite number >= 0"),
        ({"latency.delay": float("nan")}, "latency.delay", "finite number >= 0"),
        ({"latency.delay": float("inf")}, "latency.delay", "finite number >= 0"),
        ({"latency.delay": 0.3}, "latency.delay", "longer than the run"),
        ({"latency.delay": 5.0}, "latency.delay", "longer than the run"),
        ({"latency.delay": 0.02, "latency.buffer": 5}, "latency.buffer", "at least 20"),
        ({"latency.buffer": -1}, "latency.buffer", "integer >= 0"),
        ({"latency.buffer": 2.5}, "latency.buffer", "integer >= 0"),
        ({"latency.buffer": 10**6}, "latency.buffer", "number of steps (300)"),
    ],
)
def test_bad_latency_is_one_config_error(items, key, text):
    with pytest.raises(qj.ConfigError) as exc:
        qj.simulate(qj.set_many(_cfg(), items))
    assert exc.value.key == key and text in str(exc.value) and "\n" not in str(exc.value)


def test_bad_swept_or_tuned_delay_is_refused_before_compiling():
    cfg = _cfg()
    spec = qj.SweepSpec(params=(qj.SweepParam("latency.delay", values=(0.0, 0.5)),))
    with pytest.raises(qj.ConfigError, match=r"params.latency.delay = 0.5: is longer than the run"):
        qj.sweep(cfg, spec, progress=False)
    spec = qj.SweepSpec(params=(qj.SweepParam("latency.delay", low=-0.1, high=0.1, num=3),))
    with pytest.raises(qj.ConfigError, match="params.latency.delay"):
        qj.sweep(cfg, spec, progress=False)
    small = cfg.set("latency.buffer", 5)
    spec = qj.SweepSpec(params=(qj.SweepParam("latency.delay", values=(0.0, 0.01)),))
    with pytest.raises(qj.ConfigError, match="latency.buffer = 5: .* at least 10"):
        qj.sweep(small, spec, progress=False)
    with pytest.raises(qj.ConfigError, match="tuning in log space needs a start > 0"):
        qj.tune(cfg, ["latency.delay"], steps=1, progress=False)
    with pytest.raises(qj.ConfigError, match="--bounds"):
        qj.tune(cfg.set("latency.delay", 0.01), ["latency.delay"], bounds={"latency.delay": (0.001, 1.0)}, steps=1)


@pytest.mark.parametrize(
    "sets, shown",
    [
        (["latency.delay=-1"], "latency.delay = -1: must be a finite number >= 0"),
        (["latency.delay=nan"], "latency.delay = nan"),
        (["latency.delay=2"], "latency.delay = 2.0: is longer than the run"),
        (["latency.delay=0.02", "latency.buffer=3"], "latency.buffer = 3: holds delays up to 3 steps"),
    ],
)
def test_cli_bad_latency_is_one_line(sets, shown, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = ["simulate", "--out", str(tmp_path / "out"), "--no-plots", "--set", "sim.duration=0.5"]
    for s in sets:
        argv += ["--set", s]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"quadjax: error: {shown}"), err
    assert not (tmp_path / "out").exists()


def test_delay_round_trips_through_a_config_file(tmp_path):
    cfg = qj.set_many(qj.paper(), {"latency.delay": 0.0125})
    path = tmp_path / "c.toml"
    path.write_text(qj.config.config_to_toml(cfg))
    back = qj.config.load_config(path)
    assert float(back.latency.delay) == 0.0125 and back.latency.buffer == 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        qj.config.validate(back)
