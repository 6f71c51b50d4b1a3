"""Studies on a Dask cluster (``dask.distributed``, the ``quadjax[dask]`` extra).

``quadjax sweep SPEC --out DIR --dask local:N`` (or ``tcp://HOST:PORT``, or a scheduler
file), ``quadjax.sweep(..., executor=client)`` from Python: one task per chunk not yet on
disk.  A worker compiles each mechanism once (its runners are kept per worker process;
with ``JAX_COMPILATION_CACHE_DIR`` set on the workers, JAX's persistent cache shares the
compiled programs between them) and returns the chunk *encoded as a chunk file*
(``_store.encode_chunk``: data, header, sha256).  The client verifies every returned chunk
against what this sweep expects (``_store.verify_chunk``) and writes it atomically into
``--out``: the workers need no shared filesystem, a task rerun after a worker died or run
twice gives the same verified bytes, and a client that dies leaves only whole chunks (and
no ``results.csv``), from which ``--resume`` continues.

Sobol' sensitivity (``sensitivity(..., executor=client)``) sends each block of its design
(``_sensitivity._Batch``) as one task (``run_block``); a worker compiles the batch once
and returns the block's values, which the client takes in design order, so the indices
are those of a one-process run.

The scheduler reruns a lost worker's tasks on the others (Dask's ``allowed-failures``);
a task that raised is retried ``RETRIES`` times.  Before anything is submitted the
workers' quadjax, JAX and NumPy versions are compared with the client's
(``check_workers``); each task checks them again, for workers that join later.
"""

from __future__ import annotations

import contextlib
import importlib.util
import logging
import math
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np

from ..core._errors import ConfigError

_T = TypeVar("_T")

__all__ = [
    "parse_dask",
    "dask_client",
    "check_workers",
    "check_executor",
    "cluster_chunk",
    "run_on_cluster",
    "run_chunk",
    "run_blocks",
    "run_block",
    "versions",
    "RETRIES",
    "TIMEOUT",
    "TASKS_PER_WORKER",
]

#: Retries of a task that raised (a worker that died is handled by the scheduler).
RETRIES = 2
#: Seconds to wait for a scheduler to answer and for its first worker ($QUADJAX_DASK_TIMEOUT, default 10).
TIMEOUT = float(os.environ.get("QUADJAX_DASK_TIMEOUT", "10") or 10)
#: A sweep's default chunk under an executor leaves at least this many tasks per worker thread.
TASKS_PER_WORKER = 2
#: Most worker processes ``local:N`` starts.
MAX_LOCAL = 1024

_ADDRESS = re.compile(r"^(tcp|tls|inproc|ucx)://[^\s/:]+(:\d{1,5})?/?$")
_ALLOWED = (
    "must be local:N (N worker processes here, 1 <= N <= 1024), "
    "tcp://HOST:PORT, tls://HOST:PORT or an existing scheduler file"
)


def parse_dask(text: str) -> tuple[str, int | str]:
    """``("local", N)``, ``("address", "tcp://...")`` or ``("file", path)`` for a
    ``--dask`` value; a ConfigError naming the value otherwise (nothing is contacted)."""
    raw = str(text).strip()
    if raw.startswith("local:") or raw == "local":
        n = raw[len("local:") :]
        if not n.isdigit() or not 1 <= int(n) <= MAX_LOCAL:
            raise ConfigError("--dask", text, _ALLOWED)
        return "local", int(n)
    if "://" in raw:
        if not _ADDRESS.match(raw):
            raise ConfigError("--dask", text, _ALLOWED)
        return "address", raw
    if raw and Path(raw).is_file():
        return "file", raw
    raise ConfigError("--dask", text, _ALLOWED)


def versions() -> dict:
    """The versions a worker must share with the client (its numbers depend on them)."""
    import jax

    from .._version import __version__

    return dict(quadjax=__version__, jax=jax.__version__, numpy=np.__version__)


def _distributed():
    try:
        import distributed
    except ImportError:
        raise ConfigError(
            "--dask", "", "needs dask.distributed, which is not installed: pip install 'quadjax[dask]'"
        ) from None
    return distributed


def _connect(distributed, kind: str, value, text: str, timeout: float):
    """(client, cluster or None) for a parsed ``--dask`` value."""
    if kind == "local":
        cluster = distributed.LocalCluster(
            n_workers=value, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=logging.ERROR
        )
        return distributed.Client(cluster), cluster
    where = dict(address=value) if kind == "address" else dict(scheduler_file=value)
    try:
        return distributed.Client(**where, timeout=timeout), None
    except (OSError, TimeoutError, ValueError) as exc:  # refused, unreachable, a bad scheduler file
        raise ConfigError(
            "--dask", text, f"no scheduler answered within {timeout:g} s ({type(exc).__name__})"
        ) from None


def check_workers(client, text: str = "executor", timeout: float = TIMEOUT) -> int:
    """Wait for a worker (``timeout`` s) and compare every worker's versions with this
    process's; returns the number of workers.  A ConfigError names the first that differs."""
    try:
        client.wait_for_workers(1, timeout=timeout)
    except TimeoutError:
        raise ConfigError("--dask", text, f"the scheduler has no workers (waited {timeout:g} s)") from None
    mine, theirs = versions(), client.run(versions)
    for addr, v in sorted(theirs.items()):
        if v != mine:
            raise ConfigError(
                "--dask",
                text,
                f"worker {addr} runs {_text(v)}, this process {_text(mine)}: install the same versions on every worker",
            )
    return len(theirs)


def _text(v: dict) -> str:
    return ", ".join(f"{k} {v.get(k)}" for k in ("quadjax", "jax", "numpy"))


@contextlib.contextmanager
def dask_client(text: str | None, timeout: float = TIMEOUT):
    """The ``--dask`` value's client, checked (``check_workers``), closed at the end (with
    its ``local:N`` cluster); ``None`` yields ``None`` (compute in this process)."""
    if text is None:
        yield None
        return
    kind, value = parse_dask(text)
    client, cluster = _connect(_distributed(), kind, value, text, timeout)
    try:
        n = check_workers(client, text, timeout)
        board = (
            f"; dashboard {client.dashboard_link}"
            if importlib.util.find_spec("bokeh")
            else " (no dashboard: pip install bokeh)"
        )
        print(f"quadjax: dask: {n} worker{'s' * (n != 1)} at {client.scheduler.address}{board}", flush=True)
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# ------------------------------------------------------------------- on a worker

_RUNNERS: dict = {}  # per worker process: (work hash, mechanism) -> compiled _Runner
_BATCHES: dict = {}  # per worker process: sensitivity batch key -> its scan_fn (run_batch compiles it once)


def _cached(cache: dict, key, make: Callable[[], _T]) -> tuple[_T, bool]:
    """``(cache[key], made now)``, made by ``make()`` on first use; at most 16 kept (a
    long-lived worker serving many studies)."""
    if key in cache:
        return cache[key], False
    if len(cache) >= 16:
        cache.pop(next(iter(cache)))
    cache[key] = make()
    return cache[key], True


def _same_versions(job: dict) -> None:
    if versions() != job["versions"]:
        raise RuntimeError(f"quadjax worker runs {_text(versions())}, the client {_text(job['versions'])}")


def _x64(on: bool):
    """The client's float width for this task's thread (the worker's global JAX config is
    left alone)."""
    import jax

    if hasattr(jax, "enable_x64"):
        return jax.enable_x64(on)
    from jax.experimental import disable_x64, enable_x64  # type: ignore[attr-defined]  # older JAX only

    return enable_x64() if on else disable_x64()


def run_chunk(job: dict) -> tuple[bytes, bool]:
    """One chunk on a worker: ``(chunk file bytes, compiled here)``.  ``job`` holds the
    mechanism's config, the keys, the chunk's design points, dtype, chunk, work hash,
    index and bounds, and the client's versions."""
    from ..core._metrics import metric_columns
    from ._store import chunk_header, encode_chunk
    from ._sweep import _Plan, _Runner

    _same_versions(job)
    plan = _Plan(
        job["keys"],
        np.zeros((0, len(job["keys"]))),
        job["chunk"],
        np.dtype(job["dtype"]),
        None,
        job["work"],
        columns=metric_columns(job["mcfg"].metrics),
    )
    runner, compiled = _cached(_RUNNERS, (job["work"], job["mech"]), lambda: _Runner(job["mcfg"], job["mech"], plan))
    with _x64(np.dtype(job["dtype"]) == np.float64):
        data = runner.compute(job["points"])
    header = chunk_header(job["work"], job["mech"], job["ci"], job["lo"], job["hi"], job["dtype"], data)
    return encode_chunk(data, header), compiled


def run_block(job: dict) -> tuple[np.ndarray, bool]:
    """One block of a Sobol' design on a worker: ``(values, compiled here)``, the
    ``_sensitivity.block_values`` of ``job["points"]``.  ``job`` holds the mechanism's
    config, the parameter keys, dtype, chunk, the batch's key and the client's versions."""
    from ._sensitivity import block_values, scan_fn
    from ._sweep import _THROTTLE

    _same_versions(job)
    dtype = np.dtype(job["dtype"])
    fn, compiled = _cached(_BATCHES, job["batch"], lambda: scan_fn(job["cfg"], job["keys"], dtype))
    with _x64(dtype == np.float64):
        vals = block_values(fn, job["points"], dtype, job["chunk"])
    if _THROTTLE:  # testing aid, as in sweep chunks: a kill lands mid-study
        import time

        time.sleep(_THROTTLE)
    return vals, compiled


# ---------------------------------------------------------------- on the client


def _jobs(mcfgs: dict, plan, results: dict) -> dict:
    """``{task key: job}`` for every chunk not yet in ``results``."""
    mine, jobs = versions(), {}
    for mech, parts in results.items():
        for ci, part in enumerate(parts):
            if part is None:
                lo, hi = plan.bounds(ci)
                jobs[f"quadjax-chunk-{plan.work[:16]}-{mech}-{ci:06d}"] = dict(
                    mcfg=mcfgs[mech],
                    mech=mech,
                    keys=list(plan.keys),
                    points=np.ascontiguousarray(plan.points[lo:hi]),
                    dtype=str(plan.dtype),
                    chunk=plan.chunk,
                    work=plan.work,
                    ci=ci,
                    lo=lo,
                    hi=hi,
                    versions=mine,
                )
    return jobs


def _accept(raw: bytes, job: dict, plan) -> np.ndarray:
    """A returned chunk, verified as a chunk file read back from disk would be, then
    written atomically into ``out`` (if any)."""
    from ._store import atomic_write, decode_chunk, verify_chunk

    data, header = decode_chunk(raw)
    reason = verify_chunk(data, header, plan.expect(job["mech"], job["ci"]), plan.columns.index("fail_time"))
    if reason is not None:
        raise RuntimeError(f"a worker returned a bad chunk {job['mech']} {job['ci']}: {reason}")
    cpath = plan.chunk_path(job["mech"], job["ci"])
    if cpath is not None:
        atomic_write(cpath, raw)
    return data


def check_executor(executor):
    """``dask.distributed`` if ``executor`` is one of its clients; a ConfigError otherwise."""
    distributed = _distributed()
    if not isinstance(executor, distributed.Client):
        raise ConfigError("executor", type(executor).__name__, "must be a dask.distributed.Client (or None)")
    return distributed


def cluster_chunk(chunk: int, members: int, executor) -> int:
    """A sweep's default chunk on ``executor``: the smaller of ``chunk`` (the memory
    budget's) and the multiple of ``LANE`` that gives ``TASKS_PER_WORKER`` tasks per
    worker thread.
    The rows do not depend on the chunk; the manifest records it (``--resume`` reuses it)."""
    from ..parallel import LANE

    check_executor(executor)
    threads = max(1, sum(executor.nthreads().values()))
    per = math.ceil(members / (TASKS_PER_WORKER * threads))
    return max(1, min(chunk, math.ceil(per / LANE) * LANE))


def run_blocks(executor, job: dict, blocks: list):
    """The values of each of ``blocks`` (``run_block``), one task each on ``executor``'s
    workers, yielded in the order of ``blocks`` (a lost worker's tasks rerun elsewhere)."""
    mine = versions()
    futures = [
        executor.submit(
            run_block,
            dict(job, points=np.ascontiguousarray(b), versions=mine),
            retries=RETRIES,
            pure=False,
            key=f"quadjax-sobol-{job['batch'][:16]}-{job['call']}-{i:06d}",
        )
        for i, b in enumerate(blocks)
    ]
    try:
        for fut, block in zip(futures, blocks):
            vals, _ = fut.result()
            fut.release()
            vals = np.asarray(vals)
            if vals.shape != (block.shape[0], job["outputs"]) or vals.dtype != np.float64:
                raise RuntimeError(f"a worker returned a bad block {fut.key}: shape {vals.shape}, dtype {vals.dtype}")
            yield vals
    finally:
        executor.cancel([f for f in futures if not f.done()])


def run_on_cluster(executor, mcfgs: dict, plan, bar) -> dict:
    """Every chunk of every mechanism: verified chunks on disk reused, the others one
    task each on ``executor``'s workers, written as they arrive (any order)."""
    distributed = check_executor(executor)
    results = {mech: [plan.load(mech, ci) for ci in range(plan.n_chunks)] for mech in mcfgs}
    for mech, parts in results.items():
        for ci, part in enumerate(parts):
            if part is not None:
                lo, hi = plan.bounds(ci)
                bar.update(hi - lo, computed=False, desc=mech)
    jobs = _jobs(mcfgs, plan, results)
    if not jobs:
        return results
    futures = [executor.submit(run_chunk, job, key=key, retries=RETRIES, pure=False) for key, job in jobs.items()]
    owner = {f.key: jobs[f.key] for f in futures}
    try:
        for fut in distributed.as_completed(futures):
            raw, compiled = fut.result()
            job = owner[fut.key]
            results[job["mech"]][job["ci"]] = _accept(raw, job, plan)
            fut.release()
            bar.update(job["hi"] - job["lo"], compiled=compiled, desc=job["mech"])
            if plan.interrupt is not None:
                plan.interrupt.check()
    finally:
        executor.cancel([f for f in futures if not f.done()])
    return results
