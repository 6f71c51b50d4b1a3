"""Sweeps over thousands of settings: chunked ``jit(vmap(...))`` execution sharded over
local devices (and over the workers of a Dask cluster: ``executor=``, ``_dask``), verified
per-chunk results on disk (``_store``: lock, manifest first, self-describing chunks),
``--resume``, and a table of columns (``SweepResult``).  Designs and their checks:
``_designs``; spec files: ``_sweepspec``.

The numbers of one member never depend on the others nor on the batching: members are
independent lanes of a ``vmap``, every compiled call is padded to a per-device batch that
is a multiple of ``LANE`` (XLA's CPU code then rounds every lane the same way), and a
member that diverges is frozen and flagged (``status = diverged``, ``fail_time``).
See ``docs/reliability.md``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import json
import math
import os
import time
from pathlib import Path
from typing import Any

import jax
import numpy as np

from ..config._advice import advised, warn_inert
from ..config._config import Config, num_steps
from ..config._configfile import config_to_dict
from ..config._jsonio import dumps_strict
from ..config._provenance import provenance
from ..core._errors import ConfigError
from ..core._metrics import FAIL_REASONS, METRIC_COLUMNS, metric_columns, metrics_matrix
from ..parallel import device_count, padded_size, run_batch
from ._designs import (
    DESIGNS,
    SweepParam,
    SweepSpec,
    apply_row,
    check_design,
    check_keys,
    design_points,
    mechanism_configs,
    size_delay_lines,
    validate_spec,
)
from ._progress import Progress
from ._store import (
    atomic_write,
    chunk_header,
    deferred_sigint,
    load_or_none,
    locked,
    open_store,
    read_manifest,
    work_hash,
    write_chunk,
)
from ._sweepspec import load_sweep_spec
from ._table import SweepResult

__all__ = [
    "SweepParam",
    "SweepSpec",
    "sweep",
    "design_points",
    "load_sweep_spec",
    "SweepResult",
    "DESIGNS",
    "METRIC_COLUMNS",
    "apply_row",
    "validate_spec",
    "choose_chunk",
]

_THROTTLE = float(os.environ.get("QUADJAX_SWEEP_THROTTLE", "0") or 0)


# ----------------------------------------------------------------------- execution


def choose_chunk(members: int, cfg: Config, dtype, memory_budget: float = 512e6, max_chunk: int = 4096) -> int:
    """Chunk size: as many members as fit ``memory_budget`` (and the global budget,
    ``quadjax.config._memory``), a multiple of the devices.

    One member's carry and per-step temporaries are a few hundred floats; 4096 floats
    leave slack for XLA's buffers (the scan stores no trajectory)."""
    from ..config._memory import memory_budget as global_budget

    ndev = device_count()
    fit = int(min(memory_budget, global_budget()) // (4096 * np.dtype(dtype).itemsize))
    chunk = max(1, min(members, fit, max_chunk))
    return max(ndev, (chunk + ndev - 1) // ndev * ndev)


def _scan_fn(cfg: Config, keys, dtype):
    """``row -> final accumulators`` of one member: the part ``run_batch`` splits over the
    devices; the metrics (``finalize``) follow in its one-device ``finish`` program, so the
    rows do not depend on how the scan was partitioned (``quadjax.parallel``)."""
    from ..config._run import simulate

    return lambda row: simulate(apply_row(cfg, keys, row), log=False, dtype=dtype).final.acc


def _bar(plan: _Plan, mechs, steps: int, enabled: bool, resume: bool) -> Progress:
    """The sweep's progress bar; on resume it first says how many chunks are on disk."""
    bar = Progress(
        plan.points.shape[0] * len(mechs),
        desc="sweep",
        unit="members",
        per_unit=steps,
        rate_unit="M member-steps/s",
        rate_scale=1e6,
        enabled=enabled,
    )
    if resume and plan.outp is not None:
        n = plan.n_chunks * len(mechs)
        k = sum((c := plan.chunk_path(m, ci)) is not None and c.is_file() for m in mechs for ci in range(plan.n_chunks))
        bar.note(f"resuming: {k} of {n} chunks done")
    return bar


# ------------------------------------------------------------------------ manifest


def _manifest(cfg: Config, spec: SweepSpec, chunk: int, dtype, points: np.ndarray) -> dict:
    prov = provenance(dtype)
    m = dict(
        kind="quadjax-sweep",
        base_config=config_to_dict(cfg),
        spec=spec.to_dict(),
        seed=spec.seed,
        chunk=chunk,
        dtype=str(np.dtype(dtype)),
        members=int(points.shape[0]),
        versions={k: prov[k] for k in ("quadjax", "jax", "jaxlib", "numpy", "python")},
        provenance=prov,
        points_sha256=hashlib.sha256(np.ascontiguousarray(points).tobytes()).hexdigest(),
    )
    return json.loads(dumps_strict(m))  # compare as it will be read back (strict JSON: inf/NaN -> null)


def spec_to_toml(spec: SweepSpec, base: str = "base.toml") -> str:
    """``spec`` as a sweep spec file on top of the config file ``base`` (``load_sweep_spec``
    reads it back to the same spec)."""
    import tomli_w

    from ..config._configfile import _plain

    d: dict[str, Any] = dict(
        base=base, mechanisms=list(spec.mechanisms), design=spec.design, samples=spec.samples, seed=spec.seed
    )
    if spec.fixed:
        d["set"] = {k: _plain(v) for k, v in spec.fixed}
    d["params"] = {
        p.key: {
            k: list(v) if isinstance(v, tuple) else v
            for k, v in dataclasses.asdict(p).items()
            if v is not None and k != "key"
        }
        for p in spec.params
    }
    return "# quadjax sweep: run it again with `quadjax sweep spec.toml --out NEW`\n" + tomli_w.dumps(d)


def _replay_files(outp: Path, cfg: Config, spec: SweepSpec, dtype, prov: dict) -> None:
    """``base.toml`` (the base config, its precision, the provenance) and ``spec.toml``."""
    from ..config._configfile import config_to_toml

    atomic_write(outp / "base.toml", config_to_toml(cfg, precision=np.dtype(dtype).name, provenance=prov))
    atomic_write(outp / "spec.toml", spec_to_toml(spec))


def _check_single_process() -> None:
    """A sweep is no longer split over ``jax.distributed`` processes (each would run it
    all): refuse, pointing to the Dask executor."""
    if jax.process_count() > 1:
        raise ConfigError(
            "jax.distributed",
            f"{jax.process_count()} processes",
            "a sweep runs in one process or on a "
            "Dask cluster: call quadjax.sweep(..., executor=client) from one process (quadjax sweep "
            "--dask ADDRESS); see docs/cluster.md",
        )


# -------------------------------------------------------------------------- running


@dataclasses.dataclass
class _Plan:
    keys: list[str]
    points: np.ndarray
    chunk: int
    dtype: Any
    outp: Path | None
    work: str = ""
    interrupt: Any = None
    columns: tuple = METRIC_COLUMNS  # the base config's metric columns (``metric_columns(cfg.metrics)``)

    @property
    def n_chunks(self) -> int:
        return math.ceil(self.points.shape[0] / self.chunk)

    @property
    def batch(self) -> int:
        """The compiled batch: the chunk padded to a multiple of LANE per device."""
        return padded_size(self.chunk)

    def bounds(self, ci: int) -> tuple[int, int]:
        return ci * self.chunk, min(self.points.shape[0], (ci + 1) * self.chunk)

    def chunk_path(self, mech: str, ci: int) -> Path | None:
        return self.outp / "chunks" / f"{mech}_{ci:06d}.npy" if self.outp is not None else None

    def expect(self, mech: str, ci: int) -> dict:
        lo, hi = self.bounds(ci)
        return chunk_header(self.work, mech, ci, lo, hi, str(self.dtype), np.zeros((hi - lo, len(self.columns))))

    def load(self, mech: str, ci: int) -> np.ndarray | None:
        cpath = self.chunk_path(mech, ci)
        return None if cpath is None else load_or_none(cpath, self.expect(mech, ci), self.columns.index("fail_time"))


class _Runner:
    """Computes (and stores) chunks of one mechanism; compiles on first use."""

    def __init__(self, mcfg: Config, mech: str, plan: _Plan):
        self.mcfg, self.mech, self.plan, self.fn = mcfg, mech, plan, None

    def compute(self, points: np.ndarray) -> np.ndarray:
        """The (members, plan.columns) float64 matrix of one chunk's design points."""
        from ..core._metrics import finalize

        plan = self.plan
        self.fn = self.fn or _scan_fn(self.mcfg, plan.keys, plan.dtype)  # compiled on its first run
        block = np.asarray(points, dtype=plan.dtype)  # padded to the one compiled shape
        data = np.ascontiguousarray(
            metrics_matrix(run_batch(self.fn, block, finish=finalize, size=plan.batch)), dtype="<f8"
        )
        if _THROTTLE:  # testing aid: slow chunks down so a kill lands mid-sweep
            time.sleep(_THROTTLE)
        return data

    def __call__(self, ci: int) -> np.ndarray:
        plan = self.plan
        lo, hi = plan.bounds(ci)
        data = self.compute(plan.points[lo:hi])
        cpath = plan.chunk_path(self.mech, ci)
        if cpath is not None:
            write_chunk(cpath, data, chunk_header(plan.work, self.mech, ci, lo, hi, str(plan.dtype), data))
        return data


def _run_mechanism(mcfg: Config, mech: str, plan: _Plan, bar: Progress) -> list[np.ndarray]:
    """The chunks of one mechanism, in this process (verified finished chunks on disk are reused)."""
    run = _Runner(mcfg, mech, plan)
    out: list[np.ndarray] = []
    for ci in range(plan.n_chunks):
        lo, hi = plan.bounds(ci)
        data = plan.load(mech, ci)
        if data is not None:
            bar.update(hi - lo, computed=False, desc=mech)
        else:
            compiles = run.fn is None  # this chunk's time includes compiling: not in the rate
            data = run(ci)
            bar.update(hi - lo, compiled=compiles, desc=mech)
        out.append(data)
        if plan.interrupt is not None:
            plan.interrupt.check()
    return out


def _table(results: dict, plan: _Plan) -> SweepResult:
    """The columns ``mechanism, member, <keys>, <metric columns>, status`` of every chunk."""
    cols = plan.columns
    n, fr = plan.points.shape[0], cols.index("fail_reason")
    mats = [np.concatenate(parts, axis=0) if parts else np.zeros((0, len(cols))) for parts in results.values()]
    mat = np.concatenate(mats, axis=0) if mats else np.zeros((0, len(cols)))
    data = {
        "mechanism": np.repeat(np.asarray(list(results), dtype=str), n),
        "member": np.tile(np.arange(n, dtype=np.int64), len(results)),
    }
    data.update({k: np.tile(plan.points[:, j], len(results)) for j, k in enumerate(plan.keys)})
    data.update({c: mat[:, j] for j, c in enumerate(cols)})
    data["fail_reason"] = np.asarray(FAIL_REASONS, dtype=str)[mat[:, fr].astype(np.int64)]
    data["status"] = np.where(np.isinf(data["fail_time"]), "ok", "diverged")
    return SweepResult.from_columns(data)


def _points(cfg: Config, spec: SweepSpec, points) -> tuple[dict[str, Config], np.ndarray]:
    """The mechanism configs (with their delay lines sized for the design) and the design, checked."""
    keys = [p.key for p in spec.params]
    if points is None:
        validate_spec(cfg, spec)
        points = design_points(spec)
        return size_delay_lines(mechanism_configs(cfg, spec), keys, points), points
    # a given design (e.g. Monte Carlo samples): check the keys and the shape only
    points = np.asarray(points, dtype=np.float64)
    check_design(dataclasses.replace(spec, design="grid"))
    mcfgs = mechanism_configs(cfg, spec)
    check_keys(mcfgs, [p.key for p in spec.params])
    if points.ndim != 2 or points.shape[1] != len(spec.params) or points.shape[0] < 1:
        raise ConfigError("points", list(points.shape), f"must be (members, {len(spec.params)})")
    return size_delay_lines(mcfgs, keys, points), points


def _default_chunk(cfg, points, out, memory_budget, dtype, resume: bool, executor) -> int:
    """``resume``: the chunk of the sweep in ``out`` (a ``--dask`` run's default may
    differ from a local one's); else ``choose_chunk``, split into enough tasks for every
    worker of ``executor`` (``_dask.cluster_chunk``).  The rows do not depend on it."""
    mpath = Path(out) / "manifest.json" if out is not None else None
    if resume and mpath is not None and mpath.is_file():
        old = read_manifest(mpath).get("chunk")
        if isinstance(old, int) and not isinstance(old, bool) and old >= 1:
            return old
    chunk = choose_chunk(points.shape[0], cfg, dtype, memory_budget)
    if executor is not None:
        from ._dask import cluster_chunk

        chunk = cluster_chunk(chunk, points.shape[0], executor)
    return chunk


def _plan(cfg, spec, points, out, chunk, memory_budget, dtype, resume=False, executor=None) -> _Plan:
    from ..core._simulate import float_dtype

    dtype = np.dtype(dtype or float_dtype())
    chunk = chunk or _default_chunk(cfg, points, out, memory_budget, dtype, resume, executor)
    if chunk < 1:
        raise ConfigError("chunk", chunk, "must be an integer >= 1")
    from ..config._memory import check_batch_memory

    check_batch_memory(chunk, 4096 * dtype.itemsize, "chunk")  # as choose_chunk counts a member
    return _Plan(
        [p.key for p in spec.params],
        points,
        chunk,
        dtype,
        Path(out) if out is not None else None,
        columns=metric_columns(cfg.metrics),
    )


def sweep(
    cfg: Config,
    spec: SweepSpec,
    out: str | Path | None = None,
    *,
    resume: bool = False,
    chunk: int | None = None,
    memory_budget: float = 512e6,
    dtype=None,
    progress: bool = True,
    points: np.ndarray | None = None,
    executor=None,
) -> SweepResult:
    """Run ``spec`` on top of ``cfg``; one compiled program per mechanism.

    Args:
      cfg: the base configuration (validated).  Each of ``spec.mechanisms`` runs with
        ``cfg``'s own mechanism object if it has that name, else with the registered
        class's defaults; ``spec.fixed`` applies to each.
      spec: the design (see ``SweepSpec``).
      out: directory for ``manifest.json``, ``chunks/``, ``results.csv`` and (with
        pyarrow installed) ``results.parquet``; ``None`` keeps everything in memory.
      resume: continue a killed sweep in ``out`` from its finished chunks (each is
        verified; a bad one is named, deleted and recomputed).  Refused if the spec, base
        config, chunk or dtype differ.  ``out`` is locked for the whole run.
      chunk: members per chunk file (default from ``memory_budget``; with an ``executor``
        at most members / (2 × its worker threads), rounded up to a multiple of ``LANE``:
        ``_dask.cluster_chunk``);
        the compiled call is padded to a multiple of ``LANE`` members per device, so rows
        do not depend on it (it is in the manifest; ``resume`` without ``chunk`` takes the manifest's).
      dtype: float dtype (default: float64 with x64 enabled, else float32).
      progress: show a progress bar on stderr.
      points: a given (members, params) design instead of ``design_points(spec)``.
      executor: a ``dask.distributed.Client``: one task per chunk on its workers (a lost
        worker's tasks rerun elsewhere); this process checks each returned chunk and
        writes it to ``out`` as it arrives (``quadjax[dask]``, ``docs/cluster.md``).
        ``None``: compute here.  The table is byte-identical either way.

    Returns:
      ``SweepResult`` with columns ``mechanism, member, <swept keys>, <metric columns>, status``
      (``.column(name)``, ``.to_pandas()``, ``.to_polars()``, ``.to_arrow()``, ``.to_csv()``).
    """
    designed = points is None  # a design of the spec's own (not given points): spec.toml replays it
    mcfgs, points = _points(cfg, spec, points)
    warn_inert(list(mcfgs.values()), swept_keys=[p.key for p in spec.params])
    _check_single_process()
    plan = _plan(cfg, spec, points, out, chunk, memory_budget, dtype, resume, executor)
    # only a sweep that writes needs its config as data (a Custom trajectory is refused there, runs here)
    manifest = _manifest(cfg, spec, plan.chunk, plan.dtype, points) if plan.outp is not None else None
    plan.work = work_hash(manifest) if manifest is not None else ""
    with deferred_sigint() as plan.interrupt, locked(plan.outp):
        if plan.outp is not None and manifest is not None:  # (one implies the other)
            open_store(plan.outp, manifest, resume)
            if designed:
                _replay_files(plan.outp, cfg, spec, plan.dtype, manifest["provenance"])
        bar = _bar(plan, list(mcfgs), num_steps(cfg.sim), progress, resume)
        try:
            with advised():  # said above, with the swept keys
                if executor is None:
                    results = {mech: _run_mechanism(mcfg, mech, plan, bar) for mech, mcfg in mcfgs.items()}
                else:
                    from ._dask import run_on_cluster

                    results = run_on_cluster(executor, mcfgs, plan, bar)
        finally:
            bar.close()
        res = _table(results, plan)
        if plan.outp is not None:
            res.path = res.write_csv(plan.outp / "results.csv")
            if importlib.util.find_spec("pyarrow") is not None:  # Parquet beside the CSV
                res.to_parquet(plan.outp / "results.parquet")
    return res
