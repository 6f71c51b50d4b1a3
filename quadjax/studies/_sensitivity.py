"""Sensitivity of the L2 indices to the tunable parameters of a config.

Two views, both in log-parameter space (every parameter here is positive):

* ``elasticities``: local log-sensitivities ``∂ log L / ∂ log p`` of every L2 index ``L``
  (the sweep's ``l2_e_*``, ``l2_ec_*``, ``l2_u_*``, ``pos_rms_*`` columns) at the config's
  values, from one forward- or reverse-mode Jacobian (whichever needs fewer passes)
  through ``simulate(log=False)``.  Exact mode unless the config says otherwise.
* ``sobol``: variance-based global indices, first order ``S1`` and total ``ST``, with each
  parameter log-uniform over a range around its value (default ``× [1/2, 2]``), estimated
  by ``scipy.stats.sobol_indices`` (Saltelli 2010, scrambled Sobol' design) from one
  batched ``simulate`` per mechanism, split over the devices as a sweep's (the indices
  computed on one device: the values do not depend on the device count) or over the
  workers of a Dask cluster (``executor=``).

A diverged run's indices cover only the time before it failed, so they are never mixed
with a stable run's: a diverged nominal run has no elasticities (NaN), and a Sobol' design
in which any run diverged gives no indices of the L2 indices (NaN and a ``note`` with the
diverged fraction) but still those of the divergence indicator.  With one parameter the
Sobol' indices are trivially 1 and are not estimated (the elasticities still run).

A per-axis field without an index (``reference.omega_n``) is one parameter: all axes are
scaled by the same factor.  ``reference.omega_n[1]`` scales pitch only.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ..config._advice import advised, ignored_keys, warn_inert
from ..config._config import Config
from ..config._keys import field_meta, get_value, leaf_keys, set_value
from ..core._errors import ConfigError
from ..core._metrics import METRIC_COLUMNS, default_metrics, index_fields
from ..core._registry import name_of

__all__ = [
    "INDEX_NAMES",
    "index_names",
    "DEFAULT_ADAPT_KEYS",
    "default_params",
    "check_params",
    "index_vector",
    "elasticities",
    "sobol",
    "sobol_uniform",
    "scan_fn",
    "finish_indices",
    "block_values",
    "sensitivity",
    "check_request",
    "check_samples",
    "check_ranges",
    "warn_analysed",
]


def index_names(metrics=None) -> tuple[str, ...]:
    """The analysed indices, in the order of ``index_vector``: the columns of the metrics'
    smooth fields (``Field.smooth``; default: the registered metrics) — for the built-ins
    ``l2_e_*``, ``l2_ec_*``, ``l2_u_*`` (roll, pitch, yaw) and ``pos_rms_*`` (x, y, z, total)."""
    return tuple(
        c for f in index_fields(default_metrics() if metrics is None else metrics) if f.smooth for c in f.columns
    )


#: The built-in metrics' analysed indices (``index_names()``).
INDEX_NAMES = tuple(c for c in METRIC_COLUMNS if c.startswith(("l2_e_", "l2_ec_", "l2_u_", "pos_rms_")))
#: The adaptive-law and reference-model keys every mechanism has.
DEFAULT_ADAPT_KEYS = (
    "adapt.gamma_p",
    "adapt.gamma_d",
    "adapt.k_theta",
    "adapt.kp0_scale",
    "adapt.kd0_scale",
    "reference.zeta",
    "reference.omega_n",
)


def index_vector(metrics):
    """The analysed indices of one run's ``Metrics`` as one vector, in ``index_names(metrics.metrics)`` order."""
    import jax.numpy as jnp

    m = metrics
    return jnp.concatenate([jnp.reshape(m.indices[f.name], (-1,)) for f in m.fields if f.smooth])


def _base(cfg: Config, key: str) -> np.ndarray:
    return np.asarray(get_value(cfg, key), dtype=np.float64)


def default_params(cfg: Config) -> list[str]:
    """``DEFAULT_ADAPT_KEYS`` and every positive numeric leaf under ``mechanism.*``
    (``mechanism.diff.*`` included), keeping those whose value is > 0 and that the
    mechanism reads: a key its ``ignores()`` declares (MIT's ``adapt.k_theta``, the numbers
    of Twisting's other form) has a zero sensitivity and is left out."""
    mech = [
        k
        for k in leaf_keys(cfg)
        if k.startswith("mechanism.")
        and field_meta(cfg, k).get("check") == "positive"
        and len(field_meta(cfg, k).get("shape", ())) <= 1
    ]
    ign = ignored_keys(cfg.mechanism)
    return [k for k in (*DEFAULT_ADAPT_KEYS, *mech) if k not in ign and np.all(_base(cfg, k) > 0)]


def warn_analysed(mcfgs: Mapping[str, Config], params) -> dict[str, list[str]]:
    """The advice of each mechanism's config with its analysed keys (``check_params``):
    keys the mechanism ignores, keys that act only through a product, settings that
    cannot act; warned once each, attributed to the caller of ``sensitivity``."""
    out = {}
    for m, c in mcfgs.items():  # a loop, not a comprehension: the stack level counts frames
        out[m] = warn_inert(c, analysed_keys=check_params(c, params), stacklevel=4)
    return out


def check_params(cfg: Config, params: Sequence[str] | None) -> list[str]:
    """The parameter keys (``None``: ``default_params``), each a positive numeric leaf
    of ``cfg`` with a value > 0 (aliases such as ``gamma`` or ``lambda`` as in ``tune``)."""
    from ._tune import expand_params

    if params is None:
        return default_params(cfg)
    if isinstance(params, str):
        params = params.split(",")
    keys = expand_params(list(params), name_of(cfg.mechanism))
    for k in keys:
        try:
            meta = field_meta(cfg, k)
        except ConfigError as exc:
            if not k.startswith("mechanism."):
                raise ConfigError("--params", k, exc.allowed) from None
            own = [x for x in leaf_keys(cfg) if x.startswith("mechanism.")]
            raise ConfigError(
                "--params",
                k,
                f"mechanism {name_of(cfg.mechanism)!r} has no such key; its keys: " + (", ".join(own) or "none"),
            ) from None
        if meta.get("kind") != "leaf" or len(meta.get("shape", ())) > 1:
            raise ConfigError(
                "--params", k, "not a numeric leaf (name numbers such as mechanism.alpha_p or reference.omega_n[1])"
            )
        if meta.get("check") not in ("positive", "nonneg"):
            raise ConfigError("--params", k, "only positive parameters have log-sensitivities")
        if not np.all(_base(cfg, k) > 0):
            raise ConfigError("--params", k, f"is {_base(cfg, k).tolist()}: a log-sensitivity needs a value > 0")
    return keys


def _with_line(cfg: Config, keys: Sequence[str], factor: float = 1.0) -> Config:
    """``cfg`` with a delay line for an analysed ``latency.delay`` up to ``factor`` times its
    value (refused past the run or a set buffer) or for its own concrete delay
    (``core._latency.sized``): the analysed value is traced, so it cannot size it."""
    from ..config._validate import validate
    from ..core._latency import sized

    if "latency.delay" not in keys:
        return sized(cfg)
    top = float(np.max(_base(cfg, "latency.delay"))) * factor
    try:
        validate(set_value(cfg, "latency.delay", top))
    except ConfigError as exc:
        raise ConfigError("ranges.latency.delay", f"x{factor:g} = {top:g} s", f"{exc.key}: {exc.allowed}") from None
    return sized(cfg, top)


def _scaled(cfg: Config, keys: Sequence[str], bases: Sequence[np.ndarray], s):
    """``cfg`` with parameter ``j`` at ``bases[j] · exp(s[j])`` (``s`` may be traced)."""
    for j, (k, b) in enumerate(zip(keys, bases)):
        cfg = set_value(cfg, k, jnp.asarray(b, dtype=s.dtype) * jnp.exp(s[j]))
    return cfg


def _index_fn(cfg: Config, keys: Sequence[str], dtype) -> Callable:
    from ..config._run import simulate

    bases = [_base(cfg, k) for k in keys]

    def f(s):
        with advised():  # sensitivity() says the advice, with the analysed keys
            m = simulate(_scaled(cfg, keys, bases, s), log=False, dtype=dtype).metrics
        return index_vector(m), m.ok, m.fail_time

    return f


def _meta_rows(cfg: Config, keys: Sequence[str]) -> list[dict]:
    rows = []
    for k in keys:
        meta, v = field_meta(cfg, k), _base(cfg, k)
        value = float(v.flat[0]) if v.size and np.all(v == v.flat[0]) else v.tolist()
        rows.append(dict(key=k, value=value, unit=meta.get("unit", ""), doc=meta.get("doc", "")))
    return rows


def elasticities(cfg: Config, params: Sequence[str] | None = None, *, dtype=None) -> dict:
    """Local log-sensitivities ``E[i, j] = ∂ log L_i / ∂ log p_j`` at ``cfg``.

    One Jacobian of the index vector with respect to the log parameters: forward mode
    (``jax.jacfwd``) when there are fewer parameters than indices, else reverse mode
    (``jax.jacrev``), through ``simulate(log=False)``.  An index that is 0 at ``cfg`` has
    no log-sensitivity (NaN).

    Returns a dict: ``mechanism``, ``params`` (rows with key, value, unit, doc),
    ``indices`` (``INDEX_NAMES``), ``values`` (the indices at ``cfg``), ``elasticity``
    (indices × params, a nested list), ``mode`` (``"forward"`` / ``"reverse"``), ``ok``
    (the run did not diverge), ``fail_time`` (inf: never).  A diverged run has no
    elasticities: its indices cover only ``[t0, fail_time)``, so ``values`` are +inf and
    ``elasticity`` NaN (``null`` in strict JSON).
    """
    from ..config._validate import validate
    from ..core._simulate import float_dtype

    validate(cfg)
    keys = check_params(cfg, params)
    cfg = _with_line(cfg, keys)
    dtype = jnp.dtype(dtype or float_dtype())
    f = _index_fn(cfg, keys, dtype)

    def g(s):  # the indices (differentiated) and, as aux, their values and the health flag
        out = f(s)
        return out[0], out

    mode = "forward" if len(keys) < len(index_names(cfg.metrics)) else "reverse"
    jac = (jax.jacfwd if mode == "forward" else jax.jacrev)(g, has_aux=True)
    J, (y, ok, fail_time) = jax.jit(jac)(jnp.zeros(len(keys), dtype))
    J, y, ok = np.asarray(J, dtype=np.float64), np.asarray(y, dtype=np.float64), bool(ok)
    with np.errstate(divide="ignore", invalid="ignore"):
        E = np.where((y[:, None] > 0) & ok, J / y[:, None], np.nan)
    y = y if ok else np.full_like(y, np.inf)
    return dict(
        mechanism=name_of(cfg.mechanism),
        params=_meta_rows(cfg, keys),
        indices=list(index_names(cfg.metrics)),
        values=y.tolist(),
        elasticity=E.tolist(),
        mode=mode,
        ok=ok,
        fail_time=float(fail_time),
        dtype=str(dtype),
    )


def check_samples(samples) -> int:
    """``samples`` for a Sobol' estimate: an integer power of two >= 2."""
    if (
        isinstance(samples, bool)
        or not isinstance(samples, (int, np.integer))
        or samples < 2
        or samples & (samples - 1)
    ):
        raise ConfigError("--samples", samples, "must be a power of two >= 2 (Sobol' design), e.g. 64, 256 or 1024")
    return int(samples)


def check_ranges(keys: Sequence[str], ranges) -> dict[str, tuple[float, float]]:
    """Factor ranges per key: ``None`` (``× [1/2, 2]``), one ``(lo, hi)`` for all, or
    ``{key: (lo, hi)}`` (keys not named keep the default); ``0 < lo < hi``, finite."""
    out = {k: (0.5, 2.0) for k in keys}
    if ranges is None:
        return out
    given = dict(ranges) if isinstance(ranges, Mapping) else {k: ranges for k in keys}
    for k, r in given.items():
        if k not in out:
            raise ConfigError("ranges", k, "is not one of the parameters: " + ", ".join(keys))
        try:
            lo, hi = (float(x) for x in r)
        except (TypeError, ValueError):
            raise ConfigError(f"ranges.{k}", r, "must be a pair (low factor, high factor)") from None
        if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
            raise ConfigError(f"ranges.{k}", [lo, hi], "factors must be finite with 0 < low < high")
        out[k] = (lo, hi)
    return out


def sobol_uniform(func: Callable, low, high, samples: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """First-order and total Sobol' indices ``(S1, ST)``, each (outputs, inputs), of a
    vectorised ``func`` (``x`` of shape (inputs, n) -> (outputs, n)) with independent
    inputs uniform on ``[low_j, high_j]``: ``scipy.stats.sobol_indices`` on a seeded,
    scrambled Sobol' design of ``samples · (inputs + 2)`` evaluations.  An output that is
    constant over the design has no indices (NaN)."""
    from scipy import stats

    low, high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    dists = [stats.uniform(loc=lo, scale=hi - lo) for lo, hi in zip(low, high)]
    seen: list[np.ndarray] = []

    def wrapped(x):
        y = np.atleast_2d(np.asarray(func(x), dtype=np.float64))
        seen.append(y)
        return y

    res = stats.sobol_indices(func=wrapped, n=check_samples(samples), dists=dists, rng=np.random.default_rng(seed))
    d = low.size  # scipy drops a length-1 axis (one input or one output): restore (outputs, inputs)
    s1, st = (np.asarray(r, dtype=np.float64).reshape(-1, d).copy() for r in (res.first_order, res.total_order))
    allv = np.concatenate(seen, axis=1)
    constant = np.ptp(allv, axis=1) <= 1e-12 * np.maximum(1.0, np.max(np.abs(allv), axis=1))
    s1[constant], st[constant] = np.nan, np.nan
    return s1, st


def scan_fn(cfg: Config, keys: Sequence[str], dtype) -> Callable:
    """``s -> final accumulators`` of one run at parameters ``bases · exp(s)``: the part of
    a Sobol' block that ``run_batch`` splits over the devices (``finish_indices`` follows
    on one device, as in a sweep, so the values do not depend on the device count)."""
    from ..config._run import simulate

    bases = [_base(cfg, k) for k in keys]

    def f(s):
        with advised():  # sensitivity() says the advice, with the analysed keys
            return simulate(_scaled(cfg, keys, bases, s), log=False, dtype=dtype).final.acc

    return f


def finish_indices(acc):
    """One run's ``(index_vector, ok)`` from its accumulators (``finalize``)."""
    from ..core._metrics import finalize

    m = finalize(acc)
    return index_vector(m), m.ok


def block_values(fn, block: np.ndarray, dtype, chunk: int) -> np.ndarray:
    """``run_batch(fn, ..., finish=finish_indices)`` (``fn``: one ``scan_fn``, the same
    object for every block, so compiled once) on one block of design points, padded to
    the fixed batch of ``chunk``: the (points, indices + 1) float64 values, the L2 indices
    (0 for a diverged run: ``sobol`` then discards them, keeping scipy finite) and, last,
    1 for a run that diverged."""
    from ..parallel import padded_size, run_batch

    y, ok = run_batch(fn, np.asarray(block, dtype=dtype), finish=finish_indices, size=padded_size(chunk))
    bad = ~np.asarray(ok)
    vals = np.array(y, dtype=np.float64)
    vals[bad] = 0.0
    return np.concatenate([vals, bad[:, None]], axis=1)


class _Batch:
    """``func`` for ``sobol_uniform``: a compiled ``jit(vmap)`` over the design columns in
    blocks of ``chunk`` (``block_values``), here or one task per block on ``executor``'s
    workers (``_dask.run_blocks``: each worker compiles once; the blocks are taken back in
    design order, so the values are those of this process), with progress lines."""

    def __init__(self, cfg: Config, keys, chunk: int, total: int, dtype, progress: bool, executor=None):
        self.fn = scan_fn(cfg, keys, dtype) if executor is None else None
        self.chunk, self.total, self.dtype, self.progress = chunk, total, dtype, progress
        self.done, self.diverged, self.t0 = 0, 0, time.perf_counter()
        self.shown = self.t0
        self.label = name_of(cfg.mechanism)
        self.executor, self.job = executor, None
        if executor is not None:
            self.job = self._job(cfg, keys)

    def _job(self, cfg: Config, keys) -> dict:
        """What every task of this batch carries (the cache key of the compiled batch: a
        hash of config, keys, dtype and chunk)."""
        import hashlib
        import pickle
        import uuid

        batch = hashlib.sha256(pickle.dumps((cfg, list(keys), str(self.dtype), self.chunk))).hexdigest()
        return dict(
            cfg=cfg,
            keys=list(keys),
            dtype=str(self.dtype),
            chunk=self.chunk,
            batch=batch,
            outputs=len(index_names(cfg.metrics)) + 1,
            run=uuid.uuid4().hex[:8],
            calls=0,
        )

    def _values(self, blocks: list):
        if self.executor is None:
            return (block_values(self.fn, b, self.dtype, self.chunk) for b in blocks)
        from ._dask import run_blocks

        job = self.job
        assert job is not None  # made in __init__ whenever there is an executor
        job["calls"] += 1
        return run_blocks(self.executor, dict(job, call=f"{job['run']}-{job['calls']}"), blocks)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        pts = np.asarray(x, dtype=np.float64).T
        blocks = [pts[lo : lo + self.chunk] for lo in range(0, pts.shape[0], self.chunk)]
        out = []
        for i, vals in enumerate(self._values(blocks)):
            out.append(vals)
            self.diverged += int(vals[:, -1].sum())
            self.done += vals.shape[0]
            if self.progress and (i == len(blocks) - 1 or time.perf_counter() - self.shown > 5.0):
                self.shown = time.perf_counter()
                print(
                    f"  sobol {self.label}: {self.done}/{self.total} runs, {self.shown - self.t0:.1f} s",
                    file=sys.stderr,
                    flush=True,
                )
        return np.concatenate(out, axis=0).T


def sobol(
    cfg: Config,
    params: Sequence[str] | None = None,
    samples: int = 256,
    ranges=None,
    seed: int = 0,
    *,
    dtype=None,
    progress: bool = False,
    executor=None,
) -> dict:
    """Global Sobol' indices of every L2 index over log-uniform parameter ranges.

    Each parameter ``p_j`` is ``value_j · f`` with ``log f`` uniform on
    ``[log lo_j, log hi_j]`` (``ranges``: see ``check_ranges``; default ``[1/2, 2]``).
    ``samples`` (a power of two) sets the design: ``samples · (params + 2)`` runs, one
    compiled batch, run in blocks of ``min(samples, 256)`` here or, with ``executor`` (a
    ``dask.distributed.Client``), one task per block on its workers (a lost worker's
    blocks rerun elsewhere; the indices are those of a one-process run).

    Diverged runs: a diverged run's indices cover only ``[t0, fail_time)``, and the
    estimator needs every run of its design, so when any run diverged the indices of the
    L2 indices are not estimated (NaN, ``null`` in JSON; ``note`` says why and how many
    runs diverged); the indices of the divergence indicator (``divergence``: which
    parameters decide whether the loop diverges; NaN if no run or every run diverged) are
    always returned.  Narrow the ranges until no run diverges to get the L2 indices.

    One parameter: ``S1 = ST = 1`` trivially for every index that varies, so nothing is
    run (``runs = 0``, NaN indices, a ``note``); the elasticities still say how the
    indices move.

    Returns a dict: ``mechanism``, ``params`` (rows with key, value, unit, doc, range),
    ``indices``, ``first_order`` and ``total_order`` (indices × params), ``divergence``
    (``first_order``, ``total_order``: one per param), ``samples``, ``runs``,
    ``diverged``, ``diverged_fraction``, ``note`` (``""`` when the indices are estimated),
    ``seed``.
    """
    from ..config._validate import validate
    from ..core._simulate import float_dtype

    validate(cfg)
    _check_executor(executor)
    keys = check_params(cfg, params)
    n, rng_ = check_samples(samples), check_ranges(keys, ranges)
    dtype = jnp.dtype(dtype or float_dtype())
    rows = [dict(r, range=list(rng_[r["key"]])) for r in _meta_rows(cfg, keys)]
    out = dict(
        mechanism=name_of(cfg.mechanism),
        params=rows,
        indices=list(index_names(cfg.metrics)),
        samples=n,
        seed=seed,
        dtype=str(dtype),
    )
    if len(keys) == 1:
        s1 = st = np.full((len(index_names(cfg.metrics)) + 1, 1), np.nan)
        return dict(out, **_sobol_fields(s1, st, 0, 0), note=ONE_PARAMETER)
    total = n * (len(keys) + 2)
    cfg = _with_line(cfg, keys, rng_.get("latency.delay", (1.0, 1.0))[1])
    batch = _Batch(cfg, keys, min(n, 256), total, dtype, progress, executor)
    low = np.log([rng_[k][0] for k in keys])
    high = np.log([rng_[k][1] for k in keys])
    s1, st = sobol_uniform(batch, low, high, n, seed)
    note = ""
    if batch.diverged:
        s1[:-1], st[:-1] = np.nan, np.nan
        note = DIVERGED_NOTE.format(d=batch.diverged, n=total, pct=100 * batch.diverged / total)
    return dict(out, **_sobol_fields(s1, st, total, batch.diverged), note=note)


#: Why ``sobol`` gives no indices for one parameter.
ONE_PARAMETER = (
    "one parameter: Sobol' indices are S1 = ST = 1 trivially for every index that varies, so none were "
    "estimated; the elasticities say how the indices move with it"
)
#: Why ``sobol`` gives no indices of the L2 indices when a run diverged.
DIVERGED_NOTE = (
    "{d} of {n} runs ({pct:.1f}%) diverged: a diverged run's indices cover only the time before it failed and "
    "cannot be mixed with a stable run's, so the Sobol' indices of the L2 indices were not estimated; those "
    "of the divergence indicator say which parameters decide stability (narrow the ranges, --range, until "
    "no run diverges)"
)


def _sobol_fields(s1, st, runs: int, diverged: int) -> dict:
    """The index matrices of ``sobol`` (the last row: the divergence indicator) and the counts."""
    return dict(
        first_order=s1[:-1].tolist(),
        total_order=st[:-1].tolist(),
        divergence=dict(first_order=s1[-1].tolist(), total_order=st[-1].tolist()),
        runs=runs,
        diverged=diverged,
        diverged_fraction=diverged / runs if runs else float("nan"),
    )


def _check_executor(executor) -> None:
    if executor is not None:
        from ._dask import check_executor

        check_executor(executor)


def check_request(cfg: Config, mechanisms, params, samples, ranges) -> dict[str, Config]:
    """Every check of a ``sensitivity`` request, for every mechanism, before anything
    compiles; the config of each mechanism."""
    from ..config._validate import validate
    from ..core._registry import names
    from ._designs import check_mechanism_names, mechanism_config

    mechs = check_mechanism_names(list(names("mechanism")) if mechanisms is None else list(mechanisms), "--mechanisms")
    check_samples(samples)
    mcfgs = {m: mechanism_config(cfg, m) for m in mechs}
    for mcfg in mcfgs.values():
        validate(mcfg)
        check_ranges(check_params(mcfg, params), ranges)
    return mcfgs


def sensitivity(
    cfg: Config,
    mechanisms: Sequence[str] | None = None,
    params: Sequence[str] | None = None,
    samples: int = 256,
    ranges=None,
    seed: int = 0,
    *,
    dtype=None,
    progress: bool = False,
    executor=None,
) -> dict:
    """``elasticities`` and ``sobol`` for each of ``mechanisms`` (registered names;
    default: every registered mechanism), each run on ``cfg`` with that mechanism (its
    own object if ``cfg`` has it, else the class defaults).  Every check is done for
    every mechanism before anything compiles, and the advice of each is warned once
    (``warn_analysed``).  ``executor`` (a ``dask.distributed.Client``) runs the Sobol'
    blocks as its tasks (``sobol``); the elasticities, one Jacobian, run here.
    Returns ``{name: {"elasticities": ..., "sobol": ..., "advice": [...]}}``."""
    _check_executor(executor)
    mcfgs = check_request(cfg, mechanisms, params, samples, ranges)
    notes, out = warn_analysed(mcfgs, params), {}
    for m, mcfg in mcfgs.items():
        t0 = time.perf_counter()
        el = elasticities(mcfg, params, dtype=dtype)
        if progress:
            print(
                f"  {m}: elasticities ({el['mode']} mode, {len(el['params'])} parameters) in "
                f"{time.perf_counter() - t0:.1f} s",
                file=sys.stderr,
                flush=True,
            )
        out[m] = dict(
            elasticities=el,
            sobol=sobol(mcfg, params, samples, ranges, seed, dtype=dtype, progress=progress, executor=executor),
            advice=notes[m],
        )
    return out
