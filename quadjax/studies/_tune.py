"""Gradient-based tuning of mechanism and reference-model parameters with optax.

Parameters are optimised in log space (they are all positive), through the whole
closed-loop simulation, optionally with the sign/abs smoothing ``ε`` annealed towards
exact (``Smooth(eps)``).  The update step — cost, gradient, optimizer update, projection
on the bounds — is one jitted function ``vmap``-ed over the multi-start guesses; ``ε`` is
a traced argument, so annealing never recompiles.  Every recorded candidate is finally
evaluated in exact mode (``Exact()``) and the best exact one is returned.
"""

from __future__ import annotations

import collections.abc
import dataclasses
import functools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ..config._advice import advised, plant_field_acts, warn_inert
from ..config._config import Config
from ..config._keys import field_meta, parse, scalar_value
from ..core._errors import ConfigError
from ..core._registry import FAMILIES, name_of
from ..core._smoothing import Exact, Smooth
from ..core._vehicle import c2
from ._designs import apply_row, translate_key
from ._gradients import gradient_mode, value_and_grad
from ._optimizers import check_optimizer, initial_state, mode_text, optimizer_update
from ._progress import Progress

__all__ = [
    "CostWeights",
    "Robust",
    "TuneResult",
    "tune",
    "expand_params",
    "ALIASES",
    "COMMON_ALIASES",
    "mechanism_aliases",
    "tuning_cost",
    "perturbed_plants",
    "start_points",
    "zero_gradient_advice",
]

#: Short names accepted by ``--params`` for the paper controller's own numbers (every
#: mechanism).  A mechanism adds its own with a class attribute ``aliases``
#: (``MITSM.aliases = {"beta": ("mechanism.beta_p", "mechanism.beta_v")}``); a controller
#: that declares ``aliases`` replaces these.
COMMON_ALIASES: dict[str, tuple[str, ...]] = {
    "gamma": ("adapt.gamma_p", "adapt.gamma_d"),
    "zeta": ("reference.zeta",),
    "omega_n": ("reference.omega_n",),
    "k_theta": ("adapt.k_theta",),
    "kp0": ("adapt.kp0_scale",),
    "kd0": ("adapt.kd0_scale",),
}


def mechanism_aliases(mechanism) -> dict[str, tuple[str, ...]]:
    """The ``aliases`` of a mechanism (an object, a class or a registered name)."""
    cls = FAMILIES["mechanism"].get(mechanism) if isinstance(mechanism, str) else mechanism
    cls = cls if cls is None or isinstance(cls, type) else type(cls)
    return {a: tuple(k) for a, k in (getattr(cls, "aliases", None) or {}).items()}


class _AliasView(collections.abc.Mapping):
    """``alias -> {mechanism name or None (every mechanism): keys}``, derived on each
    access from ``COMMON_ALIASES`` and the registered mechanisms' ``aliases``."""

    def _table(self) -> dict[str, dict[str | None, tuple[str, ...]]]:
        table: dict[str, dict[str | None, tuple[str, ...]]] = {a: {None: k} for a, k in COMMON_ALIASES.items()}
        for name, cls in FAMILIES["mechanism"].items():
            for a, keys in mechanism_aliases(cls).items():
                table.setdefault(a, {})[name] = keys
        return table

    def __getitem__(self, alias):
        return self._table()[alias]

    def __iter__(self):
        return iter(self._table())

    def __len__(self):
        return len(self._table())

    def __repr__(self):
        return repr(self._table())


#: A read-only view of every alias: ``ALIASES["beta"] == {"mit_sm": (...), "mit_twisting": (...)}``.
ALIASES: Mapping[str, Mapping[str | None, tuple[str, ...]]] = _AliasView()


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

    Each plant is the config's simulated vehicle with each inertia × (1 + U(−inertia,
    inertia)), the arm length, thrust and drag coefficients × (1 + U(−arm, arm)),
    (1 + U(−b, b)), (1 + U(−d, d)) (with the inertias they set C2), C1 ~ U(c1_low,
    c1_high), and the mass × (1 + U(−mass, mass)) where the model reads it (the full
    model; the reduced one only through a disturbance force: without one it stays
    nominal).  The controller keeps the nominal values.  ``risk = "mean"`` averages the
    costs, ``"cvar"`` averages the worst ``(1 − alpha)`` fraction.
    """

    samples: int = 8
    mass: float = 0.2
    inertia: float = 0.3
    c1_low: float = 0.0
    c1_high: float = 1.0
    arm: float = 0.1
    b: float = 0.1
    d: float = 0.1
    risk: str = "mean"
    alpha: float = 0.75
    seed: int = 0


@dataclasses.dataclass
class TuneResult:
    """What ``tune`` returns."""

    config: Config  # the tuned configuration (exact mode: smoothing = Exact())
    keys: list[str]  # tuned leaves
    initial_values: dict[str, float]
    tuned_values: dict[str, float]
    initial_cost: float  # exact-mode cost of the starting config
    tuned_cost: float  # exact-mode cost of the tuned config
    history: dict[str, Any]  # per-step smoothed costs per start, ε, parameters, exact evaluations
    # settings that cannot act, products tuned together, keys with a zero gradient at the start (quadjax.config.advice)
    advice: list[str] = dataclasses.field(default_factory=list)


def _dotted(n: str) -> bool:
    try:
        parse(n)
    except ConfigError:
        return False
    return "." in n


def expand_params(names: Sequence[str], mechanism, controller=None) -> list[str]:
    """Map ``--params`` names (aliases or dotted keys) to dotted leaf keys for
    ``mechanism`` (an object, or a registered name): the aliases are the controller's
    (its class attribute ``aliases``; without one, ``COMMON_ALIASES``, the paper
    controller's) and the mechanism class's own ``aliases`` (which win on a clash).
    0.1.0 keys are translated with a warning."""
    own = mechanism_aliases(mechanism)
    common = dict(getattr(controller, "aliases", None) or COMMON_ALIASES)
    mech = mechanism if isinstance(mechanism, str) else name_of(mechanism)
    keys: list[str] = []
    for n in (n.strip() for n in names):
        if not n:
            continue
        if n in own or n in common:
            got = own.get(n) or common[n]
            keys += [k for k in got if k not in keys]
        elif n in ALIASES and any(ALIASES[n]):
            applies = ", ".join(m for m in ALIASES[n] if m)
            raise ConfigError("--params", n, f"does not apply to mechanism {mech!r} (it applies to {applies})")
        elif n in ALIASES:
            raise ConfigError(
                "--params", n, f"does not apply to controller {name_of(controller)!r} (the paper controller's alias)"
            )
        elif _dotted(n):
            n = translate_key(n, (mech,), "--params")
            keys += [n] if n not in keys else []
        else:
            known = list(dict.fromkeys([*common, *own, *ALIASES]))
            raise ConfigError(
                "--params",
                n,
                "unknown parameter; use one of " + ", ".join(known) + " or a dotted key such as mechanism.alpha_p",
            )
    if not keys:
        raise ConfigError("--params", list(names), "name at least one parameter")
    return keys


def _check_request(cfg: Config, keys: Sequence[str], steps, starts, robust: Robust | None) -> np.ndarray:
    """Every check before compiling; returns the start values."""
    for k in keys:
        meta = field_meta(cfg, k)
        if meta.get("kind") != "leaf" or len(meta.get("shape", ())) > 1:
            raise ConfigError(
                "--params", k, "not a numeric leaf (tune numbers such as mechanism.alpha_p or reference.omega_n[1])"
            )
        if meta.get("check") not in ("positive", "nonneg"):
            raise ConfigError("--params", k, "only positive parameters can be tuned (they are optimised in log space)")
    if not isinstance(steps, int) or isinstance(steps, bool) or steps <= 0:
        raise ConfigError("--steps", steps, "must be an integer > 0")
    if not isinstance(starts, int) or isinstance(starts, bool) or starts < 1:
        raise ConfigError("--starts", starts, "must be an integer >= 1")
    if robust is not None and robust.risk not in ("mean", "cvar"):
        raise ConfigError("robust.risk", robust.risk, "must be 'mean' or 'cvar'")
    x0 = np.asarray([scalar_value(cfg, k) for k in keys])
    if np.any(x0 <= 0):
        bad = keys[int(np.argmin(x0))]
        raise ConfigError("--params", bad, f"starts at {x0.min()}: tuning in log space needs a start > 0")
    return x0


def _log_bounds(keys: Sequence[str], x0: np.ndarray, bounds, mechanism: str) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.full(len(keys), -np.inf), np.full(len(keys), np.inf)
    for k, (b_lo, b_hi) in (bounds or {}).items():
        k = translate_key(k, (mechanism,), "--bounds") if _dotted(k) else k
        if k not in keys:
            raise ConfigError("--bounds", k, "is not a tuned parameter (tuned: " + ", ".join(keys) + ")")
        if not (0 < b_lo < b_hi):
            raise ConfigError("--bounds", f"{k}={b_lo}:{b_hi}", "needs 0 < low < high")
        i = keys.index(k)
        if not (b_lo <= x0[i] <= b_hi):
            raise ConfigError("--bounds", f"{k}={b_lo}:{b_hi}", f"excludes the start {x0[i]:g}")
        lo[i], hi[i] = math.log(b_lo), math.log(b_hi)
    return lo, hi


#: Without a bound, a tuned ``latency.delay`` may grow to this many times its start (the
#: delay line's capacity, at most the run); the capacity is its upper bound.
DELAY_HEADROOM = 4.0


def _delay_line(cfg: Config, keys: Sequence[str], x0: np.ndarray, hi: np.ndarray) -> tuple[Config, np.ndarray]:
    """``cfg`` with a delay line for every delay the tuning can reach, and the log upper
    bounds with the line's capacity as the bound of a tuned ``latency.delay``."""
    from ..config._validate import validate
    from ..core._latency import line_size, sized
    from ..core._simulate import num_steps

    if "latency.delay" not in keys:
        return sized(cfg), hi
    validate(cfg)  # the start: shorter than the run, inside a set buffer
    i, dt, n = keys.index("latency.delay"), cfg.sim.dt, num_steps(cfg.sim)
    if np.isfinite(hi[i]):  # a given bound: it must fit in the run (and a set buffer)
        top = math.exp(hi[i])
        try:
            validate(cfg.set("latency.delay", top))
        except ConfigError as exc:
            raise ConfigError("--bounds", f"latency.delay=...:{top:g}", f"{exc.key}: {exc.allowed}") from None
    else:
        top = max(float(x0[i]), min(DELAY_HEADROOM * float(x0[i]), cfg.sim.duration - dt))
    buffer = cfg.latency.buffer or line_size(top, dt, n)
    cfg = cfg.replace(latency=dataclasses.replace(cfg.latency, buffer=buffer))
    hi = hi.copy()
    hi[i] = min(hi[i], math.log(buffer * dt))
    return cfg, hi


def _delay_note(keys: Sequence[str], values, hi: np.ndarray, buffer: int, dt: float) -> list[str]:
    """A message when the tuned delay ends at the delay line's capacity (its upper bound)."""
    if "latency.delay" not in keys:
        return []
    i = keys.index("latency.delay")
    cap = buffer * dt
    if not (math.isclose(math.log(cap), hi[i]) and float(values[i]) >= cap * (1 - 1e-6)):
        return []
    return [
        f"latency.delay: tuned to {float(values[i]):g} s, the capacity of the delay line ({buffer} steps of "
        f"sim.dt = {dt:g} s), which bounds it: the best delay may lie beyond; give --bounds "
        f"latency.delay=LOW:HIGH (or a larger latency.buffer) to search further"
    ]


def start_points(x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, starts: int, spread: float, seed: int) -> np.ndarray:
    """(starts, P) log-space guesses: ``log x0`` first, then log-normal perturbations of it."""
    rng = np.random.default_rng(seed)
    noise = spread * rng.standard_normal((starts - 1, len(x0)))
    return np.clip(np.log(x0)[None, :] + np.concatenate([np.zeros((1, len(x0))), noise]), lo, hi)


def perturbed_plants(cfg: Config, rb: Robust):
    """A batched ``Quad`` (leading axis ``rb.samples``): ``cfg.plant`` perturbed as ``rb`` says."""
    import jax

    rng = np.random.default_rng(rb.seed)
    n, q = rb.samples, cfg.plant
    f = lambda lo, hi: rng.uniform(lo, hi, n)  # noqa: E731
    mass = np.asarray(q.mass) * (1 + f(-rb.mass, rb.mass))
    ix = np.asarray(q.ix) * (1 + f(-rb.inertia, rb.inertia))
    iy = np.asarray(q.iy) * (1 + f(-rb.inertia, rb.inertia))
    iz = np.asarray(q.iz) * (1 + f(-rb.inertia, rb.inertia))
    c1 = f(rb.c1_low, rb.c1_high)
    coef = {k: np.asarray(getattr(q, k)) * (1 + f(-getattr(rb, k), getattr(rb, k))) for k in ("arm", "b", "d")}
    if not plant_field_acts(cfg, "mass"):  # drawn all the same: the other draws do not depend on the model
        mass = np.full(n, np.asarray(q.mass, dtype=np.float64))
    base = jax.tree_util.tree_map(lambda x: np.broadcast_to(np.asarray(x), (n,) + np.shape(x)).copy(), q)
    return dataclasses.replace(base, mass=mass, ix=ix, iy=iy, iz=iz, c1=c1, **coef)


def _robust_keys(rb: Robust | None) -> list[str]:
    """The plant keys a robust tuning perturbs (for ``advice``)."""
    if rb is None:
        return []
    rel = dict(ix=rb.inertia, iy=rb.inertia, iz=rb.inertia, arm=rb.arm, b=rb.b, d=rb.d)
    return [f"plant.{k}" for k, v in rel.items() if v > 0] + ["plant.c1"]


def tuning_cost(metrics, cfg: Config, weights: CostWeights):
    """The scalar cost ``J`` of ``CostWeights`` from a run's metrics: the weighted
    indices up to the failure (``Metrics.partial``, differentiable) plus
    ``weights.diverged`` if the run diverged."""
    import jax.numpy as jnp

    m = metrics.partial
    effort = jnp.sum(m.l2_u * c2(cfg.quad))
    j = weights.e * jnp.sum(m.l2_e) + weights.ec * jnp.sum(m.l2_ec) + weights.pos * m.pos_rms_total + weights.u * effort
    return j + jnp.where(metrics.ok, 0.0, weights.diverged)


def _cost_fn(keys, weights: CostWeights, robust: Robust | None, plants, dtype) -> Callable:
    """``cost(theta, eps, base)``: the (robust) cost at log-parameters ``theta``;
    ``eps=None`` keeps ``base``'s smoothing, a value sets ``smoothing.eps``."""
    import jax
    import jax.numpy as jnp

    from ..config._run import simulate

    def one(theta, eps, plant, base):
        c = apply_row(base, keys, jnp.exp(theta))
        c = c if eps is None else c.set("smoothing.eps", eps)
        c = c if plant is None else c.replace(plant=plant)
        return tuning_cost(simulate(c, log=False, dtype=dtype).metrics, c, weights)

    def cost(theta, eps, base):
        if plants is None:
            return one(theta, eps, None, base)
        cs = jax.vmap(lambda p: one(theta, eps, p, base))(plants)
        if robust.risk == "mean":
            return jnp.mean(cs)
        k = max(1, int(math.ceil((1 - robust.alpha) * cs.shape[0])))
        return jnp.mean(jnp.sort(cs)[-k:])

    return cost


def _build_update(cost, base: Config, smooth: bool, opt, lo, hi, dtype, grad_mode: str = "reverse"):
    """The jitted, start-vmapped update ``(theta, opt_state, eps) -> (theta, opt_state,
    cost, grad)`` (``grad`` as computed: a non-finite entry is not applied) and a counter
    of its traces."""
    import jax
    import jax.numpy as jnp
    import optax

    lo_j, hi_j = jnp.asarray(lo, dtype), jnp.asarray(hi, dtype)
    traces = {"n": 0}

    def update(theta, opt_state, eps):
        traces["n"] += 1  # runs only when (re)traced
        e = eps if smooth else None
        val, raw = value_and_grad(cost, grad_mode)(theta, e, base)
        g = jnp.where(jnp.isfinite(raw), raw, 0.0)
        upd, opt_state = optimizer_update(opt, g, opt_state, theta, val, lambda th: cost(th, e, base))
        theta = jnp.clip(optax.apply_updates(theta, upd), lo_j, hi_j)
        return theta, opt_state, val, raw

    return jax.jit(jax.vmap(update, in_axes=(0, 0, None))), traces


def check_smoothing(smoothing, key: str = "smoothing", shown=None) -> tuple[float, float]:
    """``(ε_start, ε_end)``: finite, both > 0 (annealed from large to small, ``ε_start >=
    ε_end``) or both 0 (exact mode); else the ``ConfigError`` (``shown``: what the user typed)."""
    shown = smoothing if shown is None else shown
    try:
        e0, e1 = (float(x) for x in smoothing)
        ok = all(math.isfinite(x) and x >= 0 for x in (e0, e1)) and (e0 > 0) == (e1 > 0)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ConfigError(
            key, shown, "must be (FROM, TO) with both > 0 (ε annealed, e.g. 1e-2:1e-5) or both 0 (exact mode)"
        )
    if e0 < e1:
        raise ConfigError(
            key, shown, f"anneals ε upward ({e0:g} -> {e1:g}): annealing goes from large ε to small, e.g. {e1:g}:{e0:g}"
        )
    return e0, e1


def _eps_at(smoothing: tuple[float, float], i: int, steps: int) -> float:
    eps0, eps1 = smoothing
    if eps0 > 0 and eps1 > 0:
        return eps0 * (eps1 / eps0) ** (i / max(1, steps - 1))
    return eps0 if i < steps - 1 else eps1


def _show(progress, bar, i: int, vals: np.ndarray, eps: float, smooth: bool) -> None:
    if callable(progress):
        progress(i + 1, float(vals.min()), eps)
    elif bar is not None:  # the first step compiles: not in the rate
        bar.update(1, compiled=i == 0, info=f"cost {vals.min():.5g} ({mode_text(smooth, eps)})")


def _descend(step_fn, opt, theta0, steps: int, smoothing, eval_every: int, dtype, progress, on_start=None) -> dict:
    """The optimisation loop: per-step history and the candidates for the exact
    evaluation; ``on_start(grad)`` sees the gradient at the first start point."""
    import jax.numpy as jnp

    theta = jnp.asarray(theta0, dtype)
    opt_state = initial_state(opt, theta)
    hist: dict[str, Any] = dict(smoothed_cost=[], smoothing=[], values=[])
    recorded = [np.asarray(theta)]
    smooth = smoothing[0] > 0 or smoothing[1] > 0
    bar = Progress(
        steps, desc="tune", unit="steps", rate_unit="steps/s", enabled=bool(progress) and not callable(progress)
    )
    t_start = time.perf_counter()
    for i in range(steps):
        eps = _eps_at(smoothing, i, steps)
        theta, opt_state, val, grad = step_fn(theta, opt_state, jnp.asarray(eps, dtype))
        if i == 0 and on_start is not None:
            on_start(np.asarray(grad, dtype=np.float64)[0])
        vals = np.asarray(val, dtype=np.float64)
        hist["smoothed_cost"].append(vals.tolist())
        hist["smoothing"].append(float(eps))
        hist["values"].append(np.exp(np.asarray(theta, dtype=np.float64)).tolist())
        if (i + 1) % eval_every == 0 or i == steps - 1:
            recorded.append(np.asarray(theta))
        _show(progress, bar, i, vals, eps, smooth)
    bar.close()
    hist["candidates"] = np.concatenate(recorded, axis=0)  # (R*starts, P); row 0 is the start
    hist["t_start"] = t_start
    return hist


def _exact_best(cost, exact_base: Config, cand: np.ndarray, x0: np.ndarray, dtype):
    """Exact-mode costs of every candidate; the best one (the start unless beaten)."""
    import jax
    import jax.numpy as jnp

    exact = np.asarray(
        jax.jit(jax.vmap(lambda th: cost(th, None, exact_base)))(jnp.asarray(cand, dtype)), dtype=np.float64
    )
    exact = np.where(np.isfinite(exact), exact, np.inf)
    best = int(np.argmin(exact))
    values = np.exp(cand[best].astype(np.float64))
    if exact[best] >= exact[0]:  # nothing beat the start in exact mode: keep it
        best, values = 0, x0
    return exact, best, values


def zero_gradient_advice(keys: Sequence[str], grad: np.ndarray, notes: Sequence[str] = ()) -> list[str]:
    """A message for each tuned key whose gradient at the start point is exactly zero
    (or not finite): the optimizer does not move it from there.  Keys ``notes`` already
    name (``key: ...``) are left out."""
    out = []
    for k, g in zip(keys, grad):
        if any(n.startswith(f"{k}:") for n in notes) or (np.isfinite(g) and g != 0):
            continue
        what = "exactly zero" if g == 0 else f"not finite ({g})"
        out.append(
            f"{k}: the gradient of the tuning cost with respect to it is {what} at the start point: the "
            f"optimizer does not move it from there (the key may not act in this run, e.g. a dead zone or a "
            f"threshold never crossed)"
        )
    return out


def _say_zero_gradients(keys, notes: list, grad) -> None:
    """``tune``'s ``on_start``: the zero-gradient advice, warned once each (attributed to
    the caller of ``tune``) and kept in ``notes``."""
    notes.extend(warn_inert([], extra=zero_gradient_advice(keys, grad, notes), stacklevel=5))


def _result(exact_base, keys, x0, values, cand, exact, best, history, notes) -> TuneResult:
    """The tuned config (float64 NumPy leaves: config files round-trip exactly) and record."""
    tuned = exact_base
    for k, v in zip(keys, values):
        tuned = tuned.set(k, float(v))
    history["exact_candidates"] = [
        dict(values=np.exp(c.astype(np.float64)).tolist(), cost=float(e)) for c, e in zip(cand, exact)
    ]
    return TuneResult(
        config=tuned,
        keys=keys,
        initial_values=dict(zip(keys, x0.tolist())),
        tuned_values=dict(zip(keys, [float(v) for v in values])),
        initial_cost=float(exact[0]),
        tuned_cost=float(exact[best]),
        history=history,
        advice=notes,
    )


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
    grad_mode: str = "auto",
    progress: bool | Callable[[int, float, float], None] = True,
) -> TuneResult:
    """Tune positive leaves of ``cfg`` by gradient descent on the closed-loop cost.

    Args:
      cfg: the starting configuration (its mechanism object is the one tuned).
      params: aliases (``gamma``, ``beta``, ``alpha``, ``lambda``, ``zeta``, ``omega_n``,
        ``k_theta``, ``kp0``, ``kd0``) or dotted keys (``mechanism.alpha_p``,
        ``reference.omega_n[1]``).  A per-axis field is tuned as one value for all axes
        unless indexed.
      steps: optimizer steps (> 0).
      optimizer: an optax ``GradientTransformation`` (default ``optax.adam``).
      learning_rate: of the default optimizer, in log-parameter units per step.
      weights: the cost (see ``CostWeights``).
      smoothing: ``(ε_start, ε_end)``, ``ε_start >= ε_end``; ε decays geometrically over the steps, with
        ``Smooth(eps)`` laws.  The default ``(0, 0)`` uses exact-mode gradients
        (``Exact()``) throughout: in ``benchmarks/tuning_vs_random.py`` they (with
        learning rate 0.2) beat random search for every mechanism, while annealing to
        ε = 1e-5 stalled Twisting and HOSM.
      starts: number of initial guesses, ``vmap``-ed; the first is ``cfg``'s values, the
        others log-normal perturbations of it with standard deviation ``spread``.
      bounds: optional ``{key: (low, high)}``; the start must lie inside.  A tuned
        ``latency.delay`` runs with a delay line for its upper bound (default: the
        capacity ``latency.buffer`` when set, else ``DELAY_HEADROOM`` times the start,
        at most the run), which bounds it; ending at that capacity is warned about.
      robust: optimise the mean or CVaR of the cost over perturbed plants.
      eval_every: record candidates every this many steps for the final exact evaluation.
      grad_mode: ``"forward"``, ``"reverse"`` or ``"auto"`` (``quadjax.studies._gradients.value_and_grad``:
        forward mode for a few keys and few starts x robust plants).

    Returns:
      ``TuneResult``; its config and costs are exact mode (``smoothing = Exact()``).
    """
    import optax

    from ..core._simulate import float_dtype

    mech = name_of(cfg.mechanism)
    smoothing = check_smoothing(smoothing)
    keys = expand_params(params, cfg.mechanism, getattr(cfg, "controller", None))
    x0 = _check_request(cfg, keys, steps, starts, robust)
    notes = warn_inert(cfg, tuned_keys=keys, perturbed_keys=_robust_keys(robust))
    lo, hi = _log_bounds(keys, x0, bounds, mech)
    given = cfg
    cfg, hi = _delay_line(cfg, keys, x0, hi)  # a tuned delay: bounded by the delay line's capacity
    dtype = np.dtype(dtype or float_dtype())
    opt = optimizer or optax.adam(learning_rate)
    check_optimizer(opt)
    plants = perturbed_plants(cfg, robust) if robust is not None else None
    smooth = smoothing[0] > 0 or smoothing[1] > 0
    exact_base = cfg.replace(smoothing=Exact())
    base = cfg.replace(smoothing=Smooth()) if smooth else exact_base
    cost = _cost_fn(keys, weights, robust, plants, dtype)
    mode = gradient_mode(grad_mode, len(keys), starts * (robust.samples if robust is not None else 1))
    step_fn, traces = _build_update(cost, base, smooth, opt, lo, hi, dtype, mode)
    theta0, on_start = (
        start_points(x0, lo, hi, starts, spread, seed),
        functools.partial(_say_zero_gradients, keys, notes),
    )
    with advised():  # said above, with the tuned keys
        hist = _descend(step_fn, opt, theta0, steps, smoothing, eval_every, dtype, progress, on_start)
        cand, t_start = hist.pop("candidates"), hist.pop("t_start")
        exact, best, values = _exact_best(cost, exact_base, cand, x0, dtype)
    history = dict(
        keys=keys,
        steps=steps,
        starts=starts,
        **hist,
        compiles=traces["n"],
        wall_s=time.perf_counter() - t_start,
        weights=dataclasses.asdict(weights),
        robust=None if robust is None else dataclasses.asdict(robust),
    )
    notes.extend(warn_inert([], extra=_delay_note(keys, values, hi, cfg.latency.buffer, cfg.sim.dt), stacklevel=3))
    res = _result(exact_base, keys, x0, values, cand, exact, best, history, notes)
    res.config = res.config.replace(latency=dataclasses.replace(res.config.latency, buffer=given.latency.buffer))
    return res
