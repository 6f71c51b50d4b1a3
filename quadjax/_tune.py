"""Gradient-based tuning of mechanism and reference-model parameters with optax.

Parameters are optimised in log space (they are all positive), through the whole
closed-loop simulation, with the sign/abs smoothing ``ε`` annealed towards exact.  The
update step — cost, gradient, optimizer update, projection on the bounds — is one
jitted function ``vmap``-ed over the multi-start guesses; ``ε`` is a traced argument, so
annealing never recompiles.  Every recorded candidate is finally evaluated in exact mode
(ε = 0) and the best exact one is returned.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ._config import Config
from ._io import ConfigError
from ._params import c2

__all__ = ["CostWeights", "Robust", "TuneResult", "tune", "expand_params", "ALIASES", "tuning_cost"]

#: Short names accepted by ``--params``, per mechanism (None: applies to all).
ALIASES: dict[str, dict[str | None, tuple[str, ...]]] = {
    "gamma": {None: ("adapt.gamma_p", "adapt.gamma_d")},
    "beta": {"mit_sm": ("sm.beta_p", "sm.beta_v"), "mit_twisting": ("twisting.beta_x",)},
    "alpha": {"mit_hosm": ("hosm.alpha_p", "hosm.alpha_v"), "mit_twisting": ("twisting.alpha_x",)},
    "lambda": {
        "mit_twisting": ("diff1.lambda0", "diff1.lambda1"),
        "mit_hosm": ("diff2.lambda0", "diff2.lambda1", "diff2.lambda2"),
    },
    "zeta": {None: ("reference.zeta",)},
    "omega_n": {None: ("reference.omega_n",)},
    "k_theta": {None: ("adapt.k_theta",)},
    "kp0": {None: ("adapt.kp0_scale",)},
    "kd0": {None: ("adapt.kd0_scale",)},
}


@dataclasses.dataclass(frozen=True)
class CostWeights:
    """Weights of the tuning cost

    ``J = e · Σ L2[e] + ec · Σ L2[e_c] + pos · RMS|p_d − p| + u · Σ L2[C2 u]``

    with the sums over roll, pitch and yaw, L2[e] and L2[e_c] in degrees, the position
    error in metres and the normalised effort ``C2 u`` in rad/s².  Tuning ζ and ωn
    against L2[e] alone is degenerate (a slow reference model is easy to follow), so the
    default includes the command and position errors.
    """

    e: float = 1.0
    ec: float = 1.0
    pos: float = 1.0
    u: float = 0.0
    diverged: float = 1e3  # added to the cost of a run that diverges


@dataclasses.dataclass(frozen=True)
class Robust:
    """Robust tuning: the cost over a fixed, seeded batch of perturbed plants.

    Each plant has mass × (1 + U(−mass, mass)), each inertia × (1 + U(−inertia,
    inertia)) and C1 ~ U(c1_low, c1_high); the controller keeps the nominal values.
    ``risk = "mean"`` averages the costs, ``"cvar"`` averages the worst
    ``(1 − alpha)`` fraction.
    """

    samples: int = 8
    mass: float = 0.2
    inertia: float = 0.3
    c1_low: float = 0.0
    c1_high: float = 1.0
    risk: str = "mean"
    alpha: float = 0.75
    seed: int = 0


@dataclasses.dataclass
class TuneResult:
    """What ``tune`` returns."""

    config: Config  # the tuned configuration (exact mode, smoothing 0)
    keys: list[str]  # tuned leaves
    initial_values: dict[str, float]
    tuned_values: dict[str, float]
    initial_cost: float  # exact-mode cost of the starting config
    tuned_cost: float  # exact-mode cost of the tuned config
    history: dict[str, Any]  # per-step smoothed costs per start, ε, parameters, exact evaluations


def expand_params(names: Sequence[str], mechanism: str) -> list[str]:
    """Map ``--params`` names (aliases or dotted keys) to dotted leaf keys."""
    from ._sweep import _KEY

    keys: list[str] = []
    for n in names:
        n = n.strip()
        if not n:
            continue
        if n in ALIASES:
            table = ALIASES[n]
            got = table.get(None) or table.get(mechanism)
            if got is None:
                applies = ", ".join(m for m in table if m)
                raise ConfigError("--params", n, f"does not apply to mechanism {mechanism!r} (it applies to {applies})")
            keys += [k for k in got if k not in keys]
        elif _KEY.match(n):
            if n not in keys:
                keys.append(n)
        else:
            raise ConfigError("--params", n, "unknown parameter; use one of " + ", ".join(ALIASES) + " or a dotted key such as hosm.alpha_p")
    if not keys:
        raise ConfigError("--params", list(names), "name at least one parameter")
    return keys


def _validate_keys(cfg: Config, keys: Sequence[str]):
    from ._sweep import _field_meta

    for k in keys:
        meta = _field_meta(cfg, k)
        if meta.get("check") not in ("positive", "nonneg"):
            raise ConfigError("--params", k, "only positive parameters can be tuned (they are optimised in log space)")


def _current(cfg: Config, key: str) -> float:
    from ._sweep import _KEY

    m = _KEY.match(key)
    v = np.asarray(cfg.get(f"{m.group(1)}.{m.group(2)}"), dtype=np.float64)
    if m.group(3) is not None:
        return float(v[int(m.group(3))])
    if v.ndim and not np.all(v == v.flat[0]):
        raise ConfigError("--params", key, f"has different values per axis ({v.tolist()}); tune one axis at a time with {key}[i]")
    return float(v.flat[0])


def _perturbed_plants(cfg: Config, rb: Robust):

    rng = np.random.default_rng(rb.seed)
    n = rb.samples
    q = cfg.quad
    f = lambda lo, hi: rng.uniform(lo, hi, n)  # noqa: E731
    mass = np.asarray(q.mass) * (1 + f(-rb.mass, rb.mass))
    ix = np.asarray(q.ix) * (1 + f(-rb.inertia, rb.inertia))
    iy = np.asarray(q.iy) * (1 + f(-rb.inertia, rb.inertia))
    iz = np.asarray(q.iz) * (1 + f(-rb.inertia, rb.inertia))
    c1 = f(rb.c1_low, rb.c1_high)
    import jax

    base = jax.tree_util.tree_map(lambda x: np.broadcast_to(np.asarray(x), (n,) + np.shape(x)).copy(), q)
    return dataclasses.replace(base, mass=mass, ix=ix, iy=iy, iz=iz, c1=c1)


def tuning_cost(metrics, cfg: Config, weights: CostWeights):
    """The scalar cost ``J`` of ``CostWeights`` from a run's metrics."""
    import jax.numpy as jnp

    m = metrics
    effort = jnp.sum(m.l2_u * c2(cfg.quad))
    j = weights.e * jnp.sum(m.l2_e) + weights.ec * jnp.sum(m.l2_ec) + weights.pos * m.pos_rms_total + weights.u * effort
    return j + jnp.where(m.ok, 0.0, weights.diverged)


def tune(
    cfg: Config,
    params: Sequence[str],
    *,
    steps: int = 50,
    optimizer=None,
    learning_rate: float = 0.2,
    weights: CostWeights = CostWeights(),
    smoothing: tuple[float, float] = (0.0, 0.0),
    starts: int = 1,
    spread: float = 0.5,
    seed: int = 0,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    robust: Robust | None = None,
    eval_every: int = 5,
    dtype=None,
    progress: bool | Callable[[int, float, float], None] = True,
) -> TuneResult:
    """Tune positive leaves of ``cfg`` by gradient descent on the closed-loop cost.

    Args:
      cfg: the starting configuration (its mechanism is the one tuned).
      params: aliases (``gamma``, ``beta``, ``alpha``, ``lambda``, ``zeta``, ``omega_n``,
        ``k_theta``, ``kp0``, ``kd0``) or dotted keys (``hosm.alpha_p``,
        ``reference.omega_n[1]``).  A per-axis field is tuned as one value for all axes
        unless indexed.
      steps: optimizer steps (> 0).
      optimizer: an optax ``GradientTransformation`` (default ``optax.adam``).
      learning_rate: of the default optimizer, in log-parameter units per step.
      weights: the cost (see ``CostWeights``).
      smoothing: ``(ε_start, ε_end)``; ε decays geometrically over the steps.  The
        default ``(0, 0)`` uses exact-mode gradients throughout: in
        ``benchmarks/tuning_vs_random.py`` they (with learning rate 0.2) beat random
        search for every mechanism, while annealing to ε = 1e-5 stalled Twisting and HOSM.
      starts: number of initial guesses, ``vmap``-ed; the first is ``cfg``'s values, the
        others log-normal perturbations of it with standard deviation ``spread``.
      bounds: optional ``{key: (low, high)}``; the start must lie inside.
      robust: optimise the mean or CVaR of the cost over perturbed plants.
      eval_every: record candidates every this many steps for the final exact evaluation.

    Returns:
      ``TuneResult``.
    """
    import jax
    import jax.numpy as jnp
    import optax

    from ._simulate import float_dtype, simulate
    from ._sweep import _apply

    mech = cfg.adapt.mechanism
    keys = expand_params(params, mech)
    _validate_keys(cfg, keys)
    if not isinstance(steps, int) or steps <= 0:
        raise ConfigError("--steps", steps, "must be an integer > 0")
    if not isinstance(starts, int) or starts < 1:
        raise ConfigError("--starts", starts, "must be an integer >= 1")
    if robust is not None and robust.risk not in ("mean", "cvar"):
        raise ConfigError("robust.risk", robust.risk, "must be 'mean' or 'cvar'")
    x0 = np.asarray([_current(cfg, k) for k in keys])
    if np.any(x0 <= 0):
        bad = keys[int(np.argmin(x0))]
        raise ConfigError("--params", bad, f"starts at {x0.min()}: tuning in log space needs a start > 0")
    lo = np.full(len(keys), -np.inf)
    hi = np.full(len(keys), np.inf)
    for k, (b_lo, b_hi) in (bounds or {}).items():
        if k not in keys:
            raise ConfigError("--bounds", k, "is not a tuned parameter (tuned: " + ", ".join(keys) + ")")
        if not (0 < b_lo < b_hi):
            raise ConfigError("--bounds", f"{k}={b_lo}:{b_hi}", "needs 0 < low < high")
        i = keys.index(k)
        if not (b_lo <= x0[i] <= b_hi):
            raise ConfigError("--bounds", f"{k}={b_lo}:{b_hi}", f"excludes the start {x0[i]:g}")
        lo[i], hi[i] = math.log(b_lo), math.log(b_hi)

    dtype = np.dtype(dtype or float_dtype())
    opt = optimizer or optax.adam(learning_rate)
    rng = np.random.default_rng(seed)
    theta0 = np.log(x0)[None, :] + np.concatenate([np.zeros((1, len(keys))), spread * rng.standard_normal((starts - 1, len(keys)))])
    theta0 = np.clip(theta0, lo, hi)
    plants = _perturbed_plants(cfg, robust) if robust is not None else None

    smooth = smoothing[0] > 0 or smoothing[1] > 0
    base = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, smooth=smooth))
    exact_base = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, smooth=False))

    def one_cost(theta, eps, plant, base=base):
        c = _apply(base, keys, jnp.exp(theta)).set("sim.smoothing", eps)
        if plant is not None:
            c = dataclasses.replace(c, plant=plant)
        m = simulate(c, log=False, dtype=dtype).metrics
        return tuning_cost(m, c, weights)

    def cost(theta, eps, base=base):
        if plants is None:
            return one_cost(theta, eps, None, base)
        cs = jax.vmap(lambda p: one_cost(theta, eps, p, base))(plants)
        if robust.risk == "mean":
            return jnp.mean(cs)
        k = max(1, int(math.ceil((1 - robust.alpha) * cs.shape[0])))
        return jnp.mean(jnp.sort(cs)[-k:])

    lo_j, hi_j = jnp.asarray(lo, dtype), jnp.asarray(hi, dtype)
    trace_count = {"n": 0}

    def update(theta, opt_state, eps):
        trace_count["n"] += 1  # runs only when (re)traced
        val, g = jax.value_and_grad(cost)(theta, eps)
        g = jnp.where(jnp.isfinite(g), g, 0.0)
        upd, opt_state = opt.update(g, opt_state, theta)
        theta = jnp.clip(optax.apply_updates(theta, upd), lo_j, hi_j)
        return theta, opt_state, val, g

    step_fn = jax.jit(jax.vmap(update, in_axes=(0, 0, None)))
    exact_fn = jax.jit(jax.vmap(lambda th: cost(th, jnp.zeros((), dtype), exact_base)))

    theta = jnp.asarray(theta0, dtype)
    opt_state = jax.vmap(opt.init)(theta)
    eps0, eps1 = smoothing
    hist_cost, hist_eps, hist_theta = [], [], []
    recorded = [np.asarray(theta)]
    t_start = time.perf_counter()
    for i in range(steps):
        if eps0 > 0 and eps1 > 0:
            eps = eps0 * (eps1 / eps0) ** (i / max(1, steps - 1))
        else:
            eps = eps0 if i < steps - 1 else eps1
        theta, opt_state, val, _ = step_fn(theta, opt_state, jnp.asarray(eps, dtype))
        vals = np.asarray(val, dtype=np.float64)
        hist_cost.append(vals.tolist())
        hist_eps.append(float(eps))
        hist_theta.append(np.exp(np.asarray(theta, dtype=np.float64)).tolist())
        if (i + 1) % eval_every == 0 or i == steps - 1:
            recorded.append(np.asarray(theta))
        if callable(progress):
            progress(i + 1, float(vals.min()), eps)
        elif progress:
            el = time.perf_counter() - t_start
            left = el / (i + 1) * (steps - i - 1)
            bar = "#" * int(30 * (i + 1) / steps)
            sys.stderr.write(f"\r[{bar:<30}] step {i + 1}/{steps}  cost {vals.min():.5g} (smoothed, ε={eps:.1e})  left {left:5.0f} s")
            sys.stderr.flush()
    if progress is True:
        sys.stderr.write("\n")

    cand = np.concatenate(recorded, axis=0)  # (R*starts, P); row 0 is the start
    exact = np.asarray(exact_fn(jnp.asarray(cand, dtype)), dtype=np.float64)
    exact = np.where(np.isfinite(exact), exact, np.inf)
    best = int(np.argmin(exact))
    values = np.exp(cand[best].astype(np.float64))
    if exact[best] >= exact[0]:  # nothing beat the start in exact mode: keep it
        best, values = 0, x0
    tuned = cfg
    for k, v in zip(keys, values):
        tuned = _set_value(tuned, k, float(v))
    tuned = tuned.set("sim.smoothing", np.asarray(0.0))
    tuned = dataclasses.replace(tuned, sim=dataclasses.replace(tuned.sim, smooth=False))
    history = dict(
        keys=keys,
        steps=steps,
        starts=starts,
        smoothed_cost=hist_cost,
        smoothing=hist_eps,
        values=hist_theta,
        exact_candidates=[dict(values=np.exp(c.astype(np.float64)).tolist(), cost=float(e)) for c, e in zip(cand, exact)],
        compiles=trace_count["n"],
        wall_s=time.perf_counter() - t_start,
        weights=dataclasses.asdict(weights),
        robust=None if robust is None else dataclasses.asdict(robust),
    )
    return TuneResult(
        config=tuned,
        keys=keys,
        initial_values=dict(zip(keys, x0.tolist())),
        tuned_values=dict(zip(keys, [float(v) for v in values])),
        initial_cost=float(exact[0]),
        tuned_cost=float(exact[best]),
        history=history,
    )


def _set_value(cfg: Config, key: str, value: float) -> Config:
    """Set a tuned value as a float64 numpy leaf (so config files round-trip exactly)."""
    from ._sweep import _KEY

    m = _KEY.match(key)
    base = f"{m.group(1)}.{m.group(2)}"
    cur = np.array(cfg.get(base), dtype=np.float64)
    if m.group(3) is None:
        new = np.full_like(cur, value) if cur.ndim else np.asarray(value)
    else:
        new = cur.copy()
        new[int(m.group(3))] = value
    return cfg.set(base, new)
