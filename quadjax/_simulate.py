"""The closed loop as one ``jit``-compiled ``lax.scan`` (SPEC §4–§9).

``simulate(cfg)`` runs a whole horizon.  Its metrics are accumulated in the scan carry,
so a sweep (``log=False``) never stores a trajectory.  Choices in ``cfg`` (mechanism,
model, integrator, forms, sizes) are static: each combination compiles once.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ._config import Config
from ._control import MECHANISM_TYPES
from ._disturbance import NoNoise
from ._math import spow
from ._dynamics import PlantState, euler_rates, full_rhs, integrate, mix, reduced_rhs
from ._params import c2, hover_speed, num_steps

__all__ = ["simulate", "Metrics", "Log", "Result", "ControllerState", "float_dtype", "plant_of"]

RAD2DEG = 180.0 / math.pi


class ControllerState(NamedTuple):
    """Discrete controller states (all per axis roll, pitch, yaw; shape (3,))."""

    theta_mc: jax.Array  # reference-model output Θmc [rad]
    dtheta_mc: jax.Array  # its rate Θ̇mc [rad/s]
    xi: jax.Array  # sensitivity-filter state ξ [rad s^2]
    dxi: jax.Array  # ξ̇ [rad s]
    kappa_p: jax.Array  # normalised gain κp = C2 k̂p [1/s^2]
    kappa_d: jax.Array  # normalised gain κd = C2 k̂d [1/s]
    prev_theta_c: jax.Array  # Θc at the previous control step [rad]


class Accum(NamedTuple):
    """Running sums over the L2 window (SPEC §9)."""

    e2: jax.Array  # (3,) Σ e² [rad²]
    ec2: jax.Array  # (3,) Σ e_c² [rad²]
    u2: jax.Array  # (3,) Σ u² [(rad²/s²)²]
    pos2: jax.Array  # (3,) Σ (p_d - p)² per world axis [m²]
    n: jax.Array  # () number of samples in the window
    max_angle: jax.Array  # () max |φ|, |θ| seen [rad]
    fail_time: jax.Array  # () time the run diverged (inf if never) [s]
    sat: jax.Array  # () steps in the window with a rotor command clipped (full model)


class Carry(NamedTuple):
    k: jax.Array
    plant: PlantState
    ctrl: ControllerState
    mech: tuple
    acc: Accum


class Metrics(NamedTuple):
    """Performance indices; angles per axis (roll, pitch, yaw)."""

    l2_e: jax.Array  # (3,) L2[e], e = Θmc - Θ [deg]
    l2_ec: jax.Array  # (3,) L2[e_c], e_c = Θc - Θ [deg]
    l2_u: jax.Array  # (3,) L2[u] [rad²/s², paper units]
    pos_rms: jax.Array  # (3,) RMS position error per world axis x, y, z [m]
    pos_rms_total: jax.Array  # () RMS of the position-error norm [m]
    max_angle: jax.Array  # () largest |roll| or |pitch| [deg]
    ok: jax.Array  # () bool: the run never diverged
    fail_time: jax.Array  # () time it diverged (inf if never) [s]
    saturated_fraction: jax.Array  # () fraction of window steps with a rotor saturated (full model)

    # A run diverges when a state becomes non-finite, |roll| or |pitch| exceeds
    # ``sim.angle_limit`` or the position error exceeds ``sim.position_limit``.  From then
    # on its state is frozen, so its indices cover [t0, fail_time) and stay finite.


class Log(NamedTuple):
    """Decimated time series (one row every ``sim.log_every`` steps)."""

    time: jax.Array  # (n,) [s]
    position: jax.Array  # (n, 3) world position [m]
    position_desired: jax.Array  # (n, 3) [m]
    angles: jax.Array  # (n, 3) Θ = roll, pitch, yaw [rad]
    angles_command: jax.Array  # (n, 3) Θc [rad]
    angles_reference: jax.Array  # (n, 3) Θmc [rad]
    u: jax.Array  # (n, 3) control inputs (u_φ, u_θ, u_ψ) [rad²/s²]
    kp: jax.Array  # (n, 3) adaptive gain k̂p [rad/s² per rad, paper units / C2]
    kd: jax.Array  # (n, 3) adaptive gain k̂d [paper units]
    sigma: jax.Array  # (n, 3) sliding variable σ [rad/s]
    cost: jax.Array  # (n, 3) J = e²/2 [rad²]
    rotor_speeds: jax.Array  # (n, 4) w1..w4 [rad/s] (zeros for the reduced model)


class Result(NamedTuple):
    metrics: Metrics
    log: Log | None
    final: Carry


def float_dtype():
    """The default float dtype (float64 if ``jax_enable_x64`` is on, else float32)."""
    return jnp.asarray(1.0).dtype


def _cast(cfg: Config, dtype):
    """Float leaves to ``dtype``; integer leaves (PRNG keys) stay as they are."""

    def cast(x):
        x = jnp.asarray(x)
        return x.astype(dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x

    return jax.tree_util.tree_map(cast, cfg)


def plant_of(cfg: Config):
    """The simulated vehicle: ``cfg.plant``, or the nominal ``cfg.quad`` when None."""
    return cfg.quad if cfg.plant is None else cfg.plant


def _init(cfg: Config, dtype) -> Carry:
    z3 = jnp.zeros(3, dtype)
    ref, ad, q = cfg.reference, cfg.adapt, cfg.quad
    kp_star = ref.omega_n**2  # κp* = C2 kp*
    kd_star = 2 * ref.zeta * ref.omega_n - q.c1  # κd* = C2 kd*
    rotor = jnp.zeros(4, dtype)
    if cfg.sim.model == "full":
        rotor = jnp.full(4, hover_speed(plant_of(cfg)), dtype)
    ini = cfg.init
    plant = PlantState(ini.position + z3, ini.velocity + z3, ini.angles + z3, ini.rates + z3, rotor)
    ctrl = ControllerState(
        theta_mc=ini.angles + z3,
        dtheta_mc=z3,
        xi=z3,
        dxi=z3,
        kappa_p=ad.kp0_scale * kp_star,
        kappa_d=ad.kd0_scale * kd_star,
        prev_theta_c=z3,
    )
    mech = MECHANISM_TYPES[ad.mechanism].init(z3)
    zero = jnp.zeros((), dtype)
    acc = Accum(z3, z3, z3, z3, zero, zero, jnp.asarray(jnp.inf, dtype), zero)
    return Carry(jnp.zeros((), jnp.int32), plant, ctrl, mech, acc)


class _Out(NamedTuple):
    """Per-step outputs before decimation."""

    t: jax.Array
    pos: jax.Array
    pos_d: jax.Array
    ang: jax.Array
    theta_c: jax.Array
    theta_mc: jax.Array
    u: jax.Array
    kp: jax.Array
    kd: jax.Array
    sigma: jax.Array
    cost: jax.Array
    rotor: jax.Array


def _step(cfg: Config, carry: Carry):
    """One control step at ``t_k = k dt``; returns the next carry and the step's record.

    The controller (gains, planner, altitude loop, mixing) is designed with the nominal
    ``cfg.quad``; the plant is ``plant_of(cfg)``.  Sensor noise corrupts what the
    controller sees; the metrics use the true state.
    """
    sim, q, ref, ad, pl = cfg.sim, cfg.quad, cfg.reference, cfg.adapt, cfg.planner
    qp = plant_of(cfg)
    dt = sim.dt
    eps = sim.smoothing if sim.smooth else None  # None: exact laws only (static)
    k, plant, ctrl, mech, acc = carry
    dtype = plant.pos.dtype
    t = k.astype(dtype) * dt
    full = sim.model == "full"

    # --- true state (reduced model: altitude not simulated, z ≡ z_d)
    tp = cfg.trajectory(t)
    pos, vel = plant.pos, plant.vel
    if not full:
        pos = pos.at[2].set(tp.pos[2])
        vel = vel.at[2].set(tp.vel[2])
    ang = plant.ang
    # --- measurements
    m_pos, m_vel, m_ang, m_rate = pos, vel, ang, plant.rate
    if not isinstance(cfg.noise, NoNoise):
        n_ang, n_rate, n_pos, n_vel = cfg.noise.sample(k, dtype)
        m_pos, m_vel, m_ang, m_rate = pos + n_pos, vel + n_vel, ang + n_ang, plant.rate + n_rate
    w_body = m_rate
    dang = euler_rates(m_ang, m_rate) if full else m_rate

    # --- planner (Eqs 8–12)
    ax_c = pl.kp_x * (tp.pos[0] - m_pos[0]) + pl.kd_x * (tp.vel[0] - m_vel[0]) + tp.acc[0]
    ay_c = pl.kp_y * (tp.pos[1] - m_pos[1]) + pl.kd_y * (tp.vel[1] - m_vel[1]) + tp.acc[1]
    cy, sy = jnp.cos(tp.yaw), jnp.sin(tp.yaw)
    theta_c = jnp.stack([(ax_c * sy - ay_c * cy) / q.g, (ax_c * cy + ay_c * sy) / q.g, tp.yaw])
    dtheta_c = jnp.where(k > 0, (theta_c - ctrl.prev_theta_c) / dt, 0.0)

    # --- adaptive PD law (Eq 13), normalised: a = C2 u  [rad/s²]
    e_m = ctrl.theta_mc - m_ang
    a = ctrl.kappa_p * (theta_c - m_ang) + ctrl.kappa_d * (dtheta_c - dang)
    C2 = c2(q)
    u = a / C2

    # --- adjustment mechanism (SPEC §5–§6)
    sigma = ctrl.dtheta_mc - w_body + ad.k_theta * e_m
    (s_p, s_d), mech_next = MECHANISM_TYPES[ad.mechanism].update(cfg, mech, sigma, e_m, dt, eps)
    r = m_ang - (ctrl.theta_mc if ad.regressor == "paper" else theta_c)
    zeta, wn = ref.zeta, ref.omega_n
    ddxi = -2 * zeta * wn * ctrl.dxi - wn**2 * ctrl.xi + r
    # dκ/dt = C2 · dk̂/dt = -γ C2² ξ s  (Fp = C2 ξ, Fd = C2 ξ̇)
    kappa_p = ctrl.kappa_p - dt * ad.gamma_p * ctrl.xi * s_p
    kappa_d = ctrl.kappa_d - dt * ad.gamma_d * ctrl.dxi * s_d
    ddmc = wn**2 * (theta_c - ctrl.theta_mc) - 2 * zeta * wn * ctrl.dtheta_mc
    ctrl_next = ControllerState(
        theta_mc=ctrl.theta_mc + dt * ctrl.dtheta_mc,
        dtheta_mc=ctrl.dtheta_mc + dt * ddmc,
        xi=ctrl.xi + dt * ctrl.dxi,
        dxi=ctrl.dxi + dt * ddxi,
        kappa_p=kappa_p,
        kappa_d=kappa_d,
        prev_theta_c=theta_c,
    )

    # --- disturbance at t_k, held over the step
    dist = cfg.disturbance(t)

    # --- plant over [t_k, t_k + dt] with the input held
    saturated = jnp.zeros((), dtype)
    if full:
        cf, ct = jnp.cos(m_ang[0]), jnp.cos(m_ang[1])
        thrust = q.mass * (
            q.g + tp.acc[2] + pl.kp_z * (tp.pos[2] - m_pos[2]) + pl.kd_z * (tp.vel[2] - m_vel[2])
        ) / (cf * ct)
        w_sq_cmd = mix(q, thrust, u)
        w_max_sq = qp.thrust_to_weight * qp.mass * qp.g / (4.0 * qp.b)
        w_sq_sat = jnp.clip(w_sq_cmd, 0.0, w_max_sq)
        saturated = jnp.any(w_sq_sat != w_sq_cmd).astype(dtype)
        w_cmd = spow(w_sq_sat, 0.5)  # sqrt with a finite derivative at a rotor clipped to 0
        tau_safe = jnp.where(qp.tau_m > 0, qp.tau_m, 1.0)
        lag = jnp.where(qp.tau_m > 0, jnp.exp(-dt / tau_safe), 0.0)
        rotor = w_cmd + (plant.rotor - w_cmd) * lag
        w_sq = rotor * rotor
        f_d, t_d = (None, None) if dist is None else dist
        rhs = lambda s: full_rhs(qp, s, w_sq, f_d, t_d)  # noqa: E731
        plant_next = integrate(rhs, plant._replace(rotor=rotor), dt, sim.substeps, sim.integrator)
        plant_next = plant_next._replace(rotor=rotor)
    else:
        rotor = plant.rotor
        # the plant's own effectiveness acts on the nominal controller's u
        accel = a if cfg.plant is None else c2(qp) * u
        ang_d = acc_d = None
        if dist is not None:
            ang_d = dist[1] / jnp.stack([qp.ix, qp.iy, qp.iz])
            acc_d = dist[0] / qp.mass
        rhs = lambda s: reduced_rhs(qp, s, accel, ang_d, acc_d)  # noqa: E731
        plant_next = integrate(rhs, plant, dt, sim.substeps, sim.integrator)

    # --- metrics over the window t_k >= t0 (true state)
    e = ctrl.theta_mc - ang
    ec = theta_c - ang
    pos_err = tp.pos - pos
    w_in = (t >= sim.t0 - 0.25 * dt).astype(dtype)
    healthy = (
        jnp.all(jnp.isfinite(plant_next.ang))
        & jnp.all(jnp.isfinite(plant_next.pos))
        & jnp.all(jnp.isfinite(plant_next.rate))
        & jnp.all(jnp.isfinite(ctrl_next.kappa_p))
        & jnp.all(jnp.isfinite(ctrl_next.kappa_d))
        & (jnp.max(jnp.abs(plant_next.ang[:2])) <= sim.angle_limit / RAD2DEG)
        & (jnp.sum(pos_err * pos_err) <= sim.position_limit**2)
    )
    already = acc.fail_time < jnp.inf
    acc_next = Accum(
        e2=acc.e2 + w_in * e * e,
        ec2=acc.ec2 + w_in * ec * ec,
        u2=acc.u2 + w_in * u * u,
        pos2=acc.pos2 + w_in * pos_err * pos_err,
        n=acc.n + w_in,
        max_angle=jnp.maximum(acc.max_angle, jnp.max(jnp.abs(ang[:2]))),
        fail_time=jnp.where(healthy | already, acc.fail_time, t + dt),
        sat=acc.sat + w_in * saturated,
    )
    out = _Out(
        t=t,
        pos=pos,
        pos_d=tp.pos,
        ang=ang,
        theta_c=theta_c,
        theta_mc=ctrl.theta_mc,
        u=u,
        kp=ctrl.kappa_p / C2,
        kd=ctrl.kappa_d / C2,
        sigma=sigma,
        cost=0.5 * e * e,
        rotor=rotor,
    )
    # A diverged run stops accumulating (its sums cover [t0, fail_time); NaN never
    # reaches them); its states may run on to NaN, which no index reads.
    # The sample at t_k is finite (the state was healthy); only later samples are dropped.
    acc_next = jax.tree_util.tree_map(lambda a, b: jnp.where(already, a, b), acc._replace(fail_time=acc_next.fail_time), acc_next)
    return Carry(k + 1, plant_next, ctrl_next, mech_next, acc_next), out


def _metrics(acc: Accum) -> Metrics:
    n = jnp.maximum(acc.n, 1.0)
    pos_ms = acc.pos2 / n
    # spow(·, 0.5), not sqrt: an index that is identically 0 (z in the reduced model, roll
    # in a pure yaw manoeuvre) would otherwise send 0·inf = NaN back into the whole carry.
    rms = lambda ms: spow(ms, 0.5)  # noqa: E731
    return Metrics(
        l2_e=rms(acc.e2 / n) * RAD2DEG,
        l2_ec=rms(acc.ec2 / n) * RAD2DEG,
        l2_u=rms(acc.u2 / n),
        pos_rms=rms(pos_ms),
        pos_rms_total=rms(jnp.sum(pos_ms)),
        max_angle=acc.max_angle * RAD2DEG,
        ok=~(acc.fail_time < jnp.inf),
        fail_time=acc.fail_time,
        saturated_fraction=acc.sat / n,
    )


def _to_log(o: _Out) -> Log:
    return Log(
        time=o.t,
        position=o.pos,
        position_desired=o.pos_d,
        angles=o.ang,
        angles_command=o.theta_c,
        angles_reference=o.theta_mc,
        u=o.u,
        kp=o.kp,
        kd=o.kd,
        sigma=o.sigma,
        cost=o.cost,
        rotor_speeds=o.rotor,
    )


def _scan_checkpointed(f, carry, n: int, seg: int):
    """``n`` applications of ``f`` as a scan of ``jax.checkpoint``-ed segments.

    Reverse mode stores one carry per segment and recomputes each segment (step by step,
    each step itself checkpointed) during the backward pass: memory O(n / seg) carries
    plus one step's residuals, for about one extra forward pass.  ``seg`` is short
    (40 steps in float32, 20 in float64): benchmarks/gradients.py measured a segment's
    backward pass getting about twice as slow once its stored residuals exceed about 512
    bytes per array.  Without differentiation it is an ordinary (nested) scan.
    """
    seg = max(1, min(seg, n))
    n_seg, rest = divmod(n, seg)
    step = jax.checkpoint(f, prevent_cse=False)

    @functools.partial(jax.checkpoint, prevent_cse=False)
    def segment(c):
        return jax.lax.scan(lambda cc, _: (step(cc), None), c, None, length=seg)[0]

    carry = jax.lax.scan(lambda c, _: (segment(c), None), carry, None, length=n_seg)[0]
    if rest:
        carry = jax.lax.scan(lambda c, _: (f(c), None), carry, None, length=rest)[0]
    return carry


def _run(cfg: Config, log: bool, dtype) -> Result:
    cfg = _cast(cfg, dtype)
    n_steps = num_steps(cfg.sim)
    carry = _init(cfg, dtype)
    step = functools.partial(_step, cfg)
    if not log:
        seg = 40 if jnp.dtype(dtype).itemsize <= 4 else 20
        carry = _scan_checkpointed(lambda c: step(c)[0], carry, n_steps, seg)
        return Result(_metrics(carry.acc), None, carry)
    every = cfg.sim.log_every
    n_blocks, rest = divmod(n_steps, every)

    def block(c, _):
        c, out = step(c)
        if every > 1:
            c, _ = jax.lax.scan(lambda cc, _: (step(cc)[0], None), c, None, length=every - 1)
        return c, out

    carry, outs = jax.lax.scan(block, carry, None, length=n_blocks)
    if rest:
        carry, _ = jax.lax.scan(lambda c, _: (step(c)[0], None), carry, None, length=rest)
    return Result(_metrics(carry.acc), _to_log(outs), carry)


_run_jit = jax.jit(_run, static_argnames=("log", "dtype"))


def simulate(cfg: Config, *, log: bool = True, dtype=None, jit: bool = True) -> Result:
    """Simulate the closed loop over ``cfg.sim.duration``.

    Args:
      cfg: the configuration (a pytree; may hold traced values under ``vmap``/``grad``).
      log: keep the decimated time series (``Result.log``); ``False`` keeps only the
        metrics (what sweeps and tuning use).
      dtype: float dtype of the computation; default float64 when x64 is enabled,
        float32 otherwise.
      jit: compile (default).  ``jit=False`` runs the same code op by op.

    Returns:
      ``Result(metrics, log, final)``.
    """
    dtype = jnp.dtype(dtype or float_dtype())
    if jit:
        return _run_jit(cfg, log=log, dtype=dtype)
    return _run(cfg, log, dtype)
