"""Sweeps over thousands of settings: chunked ``jit(vmap(...))`` execution sharded over
local devices (and over processes with ``jax.distributed``), verified per-chunk results
on disk (``_store``: lock, manifest first, self-describing chunks), ``--resume``, and a CSV
table.  Designs and their checks: ``_designs``; spec files: ``_sweepspec``.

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

import numpy as np

from ._advice import advised, warn_inert
from ._config import Config, num_steps
from ._configfile import config_to_dict
from ._devices import LANE, device_count, padded_size, run_batch
from ._designs import (DESIGNS, SweepParam, SweepSpec, apply_row, check_design, check_keys, design_points,
                       mechanism_configs, validate_spec)
from ._errors import NO_VALUE, ConfigError
from ._jsonio import dumps_strict
from ._metrics import FAIL_REASONS, METRIC_COLUMNS, metrics_matrix
from ._progress import Progress
from ._provenance import provenance
from ._store import atomic_write, chunk_header, deferred_sigint, load_or_none, locked, open_store, read_manifest, same_work, work_hash, write_chunk
from ._sweepspec import load_sweep_spec
from ._table import SweepResult

__all__ = ["SweepParam", "SweepSpec", "sweep", "design_points", "load_sweep_spec", "SweepResult", "DESIGNS",
           "METRIC_COLUMNS", "apply_row", "validate_spec", "choose_chunk"]

_THROTTLE = float(os.environ.get("QUADJAX_SWEEP_THROTTLE", "0") or 0)


# ----------------------------------------------------------------------- execution


def choose_chunk(members: int, cfg: Config, dtype, memory_budget: float = 512e6, max_chunk: int = 4096) -> int:
    """Chunk size: as many members as fit ``memory_budget`` (and the global budget,
    ``quadjax._memory``), a multiple of the devices.

    One member's carry and per-step temporaries are a few hundred floats; 4096 floats
    leave slack for XLA's buffers (the scan stores no trajectory)."""
    from ._memory import memory_budget as global_budget

    ndev = device_count()
    fit = int(min(memory_budget, global_budget()) // (4096 * np.dtype(dtype).itemsize))
    chunk = max(1, min(members, fit, max_chunk))
    return max(ndev, (chunk + ndev - 1) // ndev * ndev)


def _scan_fn(cfg: Config, keys, dtype):
    """``row -> final accumulators`` of one member: the part ``run_batch`` splits over the
    devices; the metrics (``finalize``) follow in its one-device ``finish`` program, so the
    rows do not depend on how the scan was partitioned (``_devices``)."""
    from ._simulate import simulate

    return lambda row: simulate(apply_row(cfg, keys, row), log=False, dtype=dtype).final.acc


def _bar(plan: "_Plan", mechs, steps: int, enabled: bool, resume: bool) -> Progress:
    """The sweep's progress bar; on resume it first says how many chunks are on disk."""
    bar = Progress(plan.points.shape[0] * len(mechs), desc="sweep", unit="members", per_unit=steps,
                   rate_unit="M member-steps/s", rate_scale=1e6, enabled=enabled)
    if resume and plan.outp is not None:
        n = plan.n_chunks * len(mechs)
        k = sum(plan.chunk_path(m, ci).is_file() for m in mechs for ci in range(plan.n_chunks))
        bar.note(f"resuming: {k} of {n} chunks done")
    return bar


# ------------------------------------------------------------------------ manifest


def _manifest(cfg: Config, spec: SweepSpec, chunk: int, dtype, points: np.ndarray) -> dict:
    prov = provenance(dtype)
    m = dict(kind="quadjax-sweep", base_config=config_to_dict(cfg), spec=spec.to_dict(), seed=spec.seed, chunk=chunk,
             dtype=str(np.dtype(dtype)), members=int(points.shape[0]),
             versions={k: prov[k] for k in ("quadjax", "jax", "jaxlib", "numpy", "python")}, provenance=prov,
             points_sha256=hashlib.sha256(np.ascontiguousarray(points).tobytes()).hexdigest())
    return json.loads(dumps_strict(m))  # compare as it will be read back (strict JSON: inf/NaN -> null)


def spec_to_toml(spec: SweepSpec, base: str = "base.toml") -> str:
    """``spec`` as a sweep spec file on top of the config file ``base`` (``load_sweep_spec``
    reads it back to the same spec)."""
    import tomli_w

    from ._configfile import _plain

    d: dict[str, Any] = dict(base=base, mechanisms=list(spec.mechanisms), design=spec.design, samples=spec.samples,
                             seed=spec.seed)
    if spec.fixed:
        d["set"] = {k: _plain(v) for k, v in spec.fixed}
    d["params"] = {p.key: {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(p).items()
                           if v is not None and k != "key"} for p in spec.params}
    return "# quadjax sweep: run it again with `quadjax sweep spec.toml --out NEW`\n" + tomli_w.dumps(d)


def _replay_files(outp: Path, cfg: Config, spec: SweepSpec, dtype, prov: dict) -> None:
    """``base.toml`` (the base config, its precision, the provenance) and ``spec.toml``."""
    from ._configfile import config_to_toml

    atomic_write(outp / "base.toml", config_to_toml(cfg, precision=np.dtype(dtype).name, provenance=prov))
    atomic_write(outp / "spec.toml", spec_to_toml(spec))


def _open_out(outp: Path | None, manifest: dict, resume: bool, pidx: int, pcount: int) -> int:
    """Write or check ``manifest.json`` (process 0 owns it, under the lock); returns the
    token all processes share for their completion markers."""
    import jax

    if outp is None:
        return 0
    mpath = outp / "manifest.json"
    if pidx == 0:
        open_store(outp, manifest, resume)
    token = 0
    if pcount > 1 and jax.process_count() > 1:  # also a barrier: process 0 has written (or checked) the manifest
        from jax.experimental import multihost_utils

        token = int(multihost_utils.broadcast_one_to_all(np.int32(np.random.default_rng().integers(1, 2**31 - 1))))
    if pidx != 0:
        deadline = time.monotonic() + 600
        while not mpath.exists():
            if time.monotonic() > deadline:
                raise TimeoutError("sweep: process 0 wrote no manifest")
            time.sleep(0.05)
        same_work(read_manifest(mpath), manifest, outp)
    (outp / "chunks").mkdir(parents=True, exist_ok=True)
    return token


# -------------------------------------------------------------------------- running


@dataclasses.dataclass
class _Plan:
    keys: list[str]
    points: np.ndarray
    chunk: int
    dtype: Any
    outp: Path | None
    pidx: int
    pcount: int
    work: str = ""
    interrupt: Any = None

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
        return chunk_header(self.work, mech, ci, lo, hi, str(self.dtype), np.zeros((hi - lo, len(METRIC_COLUMNS))))

    def load(self, mech: str, ci: int) -> np.ndarray | None:
        cpath = self.chunk_path(mech, ci)
        return None if cpath is None else load_or_none(cpath, self.expect(mech, ci), METRIC_COLUMNS.index("fail_time"))


class _Runner:
    """Computes (and stores) chunks of one mechanism; compiles on first use."""

    def __init__(self, mcfg: Config, mech: str, plan: _Plan):
        self.mcfg, self.mech, self.plan, self.fn = mcfg, mech, plan, None

    def __call__(self, ci: int) -> np.ndarray:
        from ._metrics import finalize

        plan = self.plan
        self.fn = self.fn or _scan_fn(self.mcfg, plan.keys, plan.dtype)  # compiled on its first run
        lo, hi = plan.bounds(ci)
        block = np.asarray(plan.points[lo:hi], dtype=plan.dtype)  # padded to the one compiled shape
        data = np.ascontiguousarray(metrics_matrix(run_batch(self.fn, block, finish=finalize, size=plan.batch)), dtype="<f8")
        cpath = plan.chunk_path(self.mech, ci)
        if cpath is not None:
            write_chunk(cpath, data, chunk_header(plan.work, self.mech, ci, lo, hi, str(plan.dtype), data))
        if _THROTTLE:  # testing aid: slow chunks down so a kill lands mid-sweep
            time.sleep(_THROTTLE)
        return data


def _run_mechanism(mcfg: Config, mech: str, plan: _Plan, bar: Progress) -> list[np.ndarray | None]:
    """This process's chunks of one mechanism (verified finished chunks on disk are reused)."""
    run, out = _Runner(mcfg, mech, plan), [None] * plan.n_chunks
    for ci in range(plan.n_chunks):
        lo, hi = plan.bounds(ci)
        out[ci] = plan.load(mech, ci)
        if out[ci] is not None:
            bar.update(hi - lo, computed=False, desc=mech)
        elif ci % plan.pcount == plan.pidx:
            compiles = run.fn is None  # this chunk's time includes compiling: not in the rate
            out[ci] = run(ci)
            bar.update(hi - lo, compiled=compiles, desc=mech)
        if plan.interrupt is not None:
            plan.interrupt.check()
    return out


def _gather(results: dict, mcfgs: dict, plan: _Plan, token: int, wait_timeout: float) -> None:
    """Wait for the other processes and read their chunks.  Completion markers in the
    shared output directory, named by a token all processes agreed on at the start: no
    long-running collective can time out while a slower process is still computing."""
    chunks = plan.outp / "chunks"
    atomic_write(chunks / f".done_{token}_{plan.pidx}", b"")
    deadline = time.monotonic() + wait_timeout
    while not all((chunks / f".done_{token}_{i}").exists() for i in range(plan.pcount)):
        if time.monotonic() > deadline:
            raise TimeoutError(f"sweep: other processes did not finish within {wait_timeout} s")
        time.sleep(0.1)
    for mech, parts in results.items():
        run = _Runner(mcfgs[mech], mech, plan)
        for ci, part in enumerate(parts):
            if part is None:
                parts[ci] = plan.load(mech, ci)
                parts[ci] = run(ci) if parts[ci] is None else parts[ci]


def _table(results: dict, plan: _Plan) -> SweepResult:
    columns = ["mechanism", "member", *plan.keys, *METRIC_COLUMNS, "status"]
    fi, fr = METRIC_COLUMNS.index("fail_time"), METRIC_COLUMNS.index("fail_reason")
    rows = []
    for mech, parts in results.items():
        mat = np.concatenate(parts, axis=0)
        for i in range(plan.points.shape[0]):
            status = "ok" if math.isinf(mat[i, fi]) else "diverged"
            metrics = mat[i].tolist()
            metrics[fr] = FAIL_REASONS[int(metrics[fr])]
            rows.append([mech, i, *plan.points[i].tolist(), *metrics, status])
    return SweepResult(columns, rows)


def _points(cfg: Config, spec: SweepSpec, points) -> tuple[dict[str, Config], np.ndarray]:
    """The mechanism configs and the design, checked."""
    if points is None:
        validate_spec(cfg, spec)
        return mechanism_configs(cfg, spec), design_points(spec)
    # a given design (e.g. Monte Carlo samples): check the keys and the shape only
    points = np.asarray(points, dtype=np.float64)
    check_design(dataclasses.replace(spec, design="grid"))
    mcfgs = mechanism_configs(cfg, spec)
    check_keys(mcfgs, [p.key for p in spec.params])
    if points.ndim != 2 or points.shape[1] != len(spec.params) or points.shape[0] < 1:
        raise ConfigError("points", list(points.shape), f"must be (members, {len(spec.params)})")
    return mcfgs, points


def _plan(cfg, spec, points, out, chunk, memory_budget, dtype, process_index, process_count) -> _Plan:
    import jax

    from ._simulate import float_dtype

    dtype = np.dtype(dtype or float_dtype())
    chunk = chunk or choose_chunk(points.shape[0], cfg, dtype, memory_budget)
    if chunk < 1:
        raise ConfigError("chunk", chunk, "must be an integer >= 1")
    from ._memory import check_batch_memory

    check_batch_memory(chunk, 4096 * dtype.itemsize, "chunk")  # as choose_chunk counts a member
    pidx = jax.process_index() if process_index is None else process_index
    pcount = jax.process_count() if process_count is None else process_count
    if pcount > 1 and out is None:
        raise ConfigError("out", NO_VALUE, "a multi-process sweep needs a shared output directory")
    return _Plan([p.key for p in spec.params], points, chunk, dtype, Path(out) if out is not None else None, pidx, pcount)


def sweep(cfg: Config, spec: SweepSpec, out: str | Path | None = None, *, resume: bool = False, chunk: int | None = None,
          memory_budget: float = 512e6, dtype=None, progress: bool = True, process_index: int | None = None,
          process_count: int | None = None, wait_timeout: float = 7 * 24 * 3600.0, points: np.ndarray | None = None) -> SweepResult:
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
      chunk: members per chunk file (default from ``memory_budget``); the compiled call
        is padded to a multiple of ``LANE`` members per device, so rows do not depend on it.
      dtype: float dtype (default: float64 with x64 enabled, else float32).
      progress: show a progress bar on stderr.
      process_index, process_count: for multi-process runs (default from
        ``jax.process_index()``/``jax.process_count()``); process p computes chunks
        ``p, p + count, ...``; every process returns the whole table once all are done
        (waiting at most ``wait_timeout`` s); process 0 writes it.
      points: a given (members, params) design instead of ``design_points(spec)``.

    Returns:
      ``SweepResult`` with columns ``mechanism, member, <swept keys>, <METRIC_COLUMNS>, status``
      (``.to_pandas()``, ``.to_polars()``, ``.to_arrow()``, ``.to_csv()``).
    """
    designed = points is None  # a design of the spec's own (not given points): spec.toml replays it
    mcfgs, points = _points(cfg, spec, points)
    warn_inert(list(mcfgs.values()), swept_keys=[p.key for p in spec.params])
    plan = _plan(cfg, spec, points, out, chunk, memory_budget, dtype, process_index, process_count)
    # only a sweep that writes needs its config as data (a Custom trajectory is refused there, runs here)
    manifest = _manifest(cfg, spec, plan.chunk, plan.dtype, points) if plan.outp is not None else None
    plan.work = work_hash(manifest) if manifest is not None else ""
    with deferred_sigint() as plan.interrupt, locked(plan.outp if plan.pidx == 0 else None):
        token = _open_out(plan.outp, manifest, resume, plan.pidx, plan.pcount)
        if designed and plan.outp is not None and plan.pidx == 0:
            _replay_files(plan.outp, cfg, spec, plan.dtype, manifest["provenance"])
        bar = _bar(plan, list(mcfgs), num_steps(cfg.sim), progress and plan.pidx == 0, resume)
        try:
            with advised():  # said above, with the swept keys
                results = {mech: _run_mechanism(mcfg, mech, plan, bar) for mech, mcfg in mcfgs.items()}
        finally:
            bar.close()
        if plan.pcount > 1:
            _gather(results, mcfgs, plan, token, wait_timeout)
        res = _table(results, plan)
        if plan.outp is not None and plan.pidx == 0:
            res.path = plan.outp / "results.csv"
            atomic_write(res.path, res.to_csv().encode())
            if importlib.util.find_spec("pyarrow") is not None:  # Parquet beside the CSV
                atomic_write(plan.outp / "results.parquet", res.parquet_bytes())
    return res
