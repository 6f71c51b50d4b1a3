"""Sweep throughput on a Dask LocalCluster of 1 and 2 worker processes against one
process, and the fixed overhead of one task (so that a user can choose ``--chunk``).

* **members/s**: a sweep of MIT-HOSM members (paper preset, reduced model, float32,
  ``--horizon`` s, ``--members`` members in chunks of ``--chunk``) into a fresh output
  directory.  One process: the chunks computed by one compiled runner, after a first
  chunk that compiles (the sweep's work minus nothing but its bookkeeping); Dask: a whole
  ``quadjax.sweep(..., executor=client)``, run once to compile on every worker, then timed
  (the workers keep their compiled program between sweeps of the same work).
* **overhead per task**: the same with a horizon of 0.01 s and chunks of 8 members (the
  compute is then negligible): (wall time on 1 worker) / tasks - (one process's time per
  chunk).

Not a test: prints and writes ``results/dask_scaling.json``; the machine's load (busy
CPUs besides this benchmark, from /proc/stat) is reported beside each figure.

    python benchmarks/dask_scaling.py [--members 512 --chunk 64 --horizon 5]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import log, machine_busy_seconds, write_json  # noqa: E402

HERE = Path(__file__).resolve().parent


def spec_for(members: int, horizon: float):
    import quadjax as qj

    cfg = qj.apply_overrides(qj.paper(), {"sim.duration": horizon})
    spec = qj.SweepSpec(
        (qj.SweepParam("mechanism.alpha_p", 1e-4, 1e-1, "log"), qj.SweepParam("reference.omega_n", 2.0, 10.0)),
        design="lhs",
        samples=members,
        seed=1,
        mechanisms=("mit_hosm",),
    )
    return cfg, spec


def timed(fn):
    """(seconds, busy CPUs on the machine during fn)."""
    b0, t0 = machine_busy_seconds(), time.perf_counter()
    fn()
    dt = time.perf_counter() - t0
    return dt, (machine_busy_seconds() - b0) / dt


def one_process(cfg, spec, chunk: int) -> dict:
    """The chunks of one compiled runner, after a first (compiling) chunk."""
    from quadjax.studies._designs import design_points, mechanism_configs
    from quadjax.studies._sweep import _Plan, _Runner

    points = design_points(spec)
    plan = _Plan([p.key for p in spec.params], points, chunk, np.dtype("float32"), None)
    run = _Runner(mechanism_configs(cfg, spec)["mit_hosm"], "mit_hosm", plan)
    run(0)
    dt, busy = timed(lambda: [run(ci) for ci in range(plan.n_chunks)])
    return dict(seconds=dt, busy_cpus=busy, chunks=plan.n_chunks, members_per_s=points.shape[0] / dt)


def on_cluster(cfg, spec, chunk: int, workers: int, tmp: Path) -> dict:
    import distributed

    import quadjax as qj

    with (
        distributed.LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=40
        ) as lc,
        distributed.Client(lc) as client,
    ):
        t_start = time.perf_counter()
        qj.sweep(cfg, spec, tmp / f"w{workers}_cold", chunk=chunk, dtype="float32", progress=False, executor=client)
        cold = time.perf_counter() - t_start
        dt, busy = timed(
            lambda: qj.sweep(
                cfg, spec, tmp / f"w{workers}", chunk=chunk, dtype="float32", progress=False, executor=client
            )
        )
    members = spec.samples
    return dict(
        workers=workers,
        seconds=dt,
        busy_cpus=busy,
        first_sweep_s=cold,
        members_per_s=members / dt,
        tasks=-(-members // chunk),
    )


def measure(members: int, chunk: int, horizon: float, tmp: Path) -> dict:
    cfg, spec = spec_for(members, horizon)
    out = dict(members=members, chunk=chunk, horizon_s=horizon, one_process=one_process(cfg, spec, chunk))
    log(
        f"  one process  : {out['one_process']['members_per_s']:9.1f} members/s "
        f"({out['one_process']['seconds']:.2f} s, machine busy {out['one_process']['busy_cpus']:.2f} CPUs)"
    )
    for w in (1, 2):
        out[f"dask_{w}"] = r = on_cluster(cfg, spec, chunk, w, tmp)
        log(
            f"  dask {w} worker{'s' if w > 1 else ' '}: {r['members_per_s']:9.1f} members/s ({r['seconds']:.2f} s, "
            f"machine busy {r['busy_cpus']:.2f} CPUs; first sweep with compile {r['first_sweep_s']:.1f} s)"
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, default=512)
    ap.add_argument("--chunk", type=int, default=64)
    ap.add_argument("--horizon", type=float, default=5.0)
    ap.add_argument("--json", default=str(HERE / "results" / "dask_scaling.json"))
    a = ap.parse_args()
    import jax

    import quadjax as qj

    devices = qj.parallel.use_all_cores()  # the one-process run uses every core, as the command line does
    log(
        f"jax {jax.__version__}, {os.cpu_count()} CPUs, float32, reduced model, MIT-HOSM; one process: {devices} "
        "JAX CPU devices; each Dask worker: one process, one thread, one device"
    )
    with tempfile.TemporaryDirectory() as d:
        log(f"throughput: {a.members} members, chunk {a.chunk}, {a.horizon:g} s horizon")
        rate = measure(a.members, a.chunk, a.horizon, Path(d))
        log("overhead: 256 members, chunk 8, 0.01 s horizon")
        over = measure(256, 8, 0.01, Path(d) / "o")
    per_chunk = over["one_process"]["seconds"] / over["one_process"]["chunks"]
    overhead = {f"dask_{w}": over[f"dask_{w}"]["seconds"] * w / over[f"dask_{w}"]["tasks"] - per_chunk for w in (1, 2)}
    log(
        f"overhead per task: {1e3 * overhead['dask_1']:.1f} ms on 1 worker ({1e3 * per_chunk:.1f} ms per chunk in one "
        f"process); {1e3 * overhead['dask_2']:.1f} ms worker-time per task on 2 workers"
    )
    write_json(
        Path(a.json),
        dict(
            throughput=rate,
            overhead_run=over,
            overhead_per_task_s=overhead,
            cpus=os.cpu_count(),
            one_process_devices=devices,
            jax=jax.__version__,
            python=platform.python_version(),
            note="single timed runs; busy_cpus = all CPUs busy on the machine during the run",
        ),
    )


if __name__ == "__main__":
    main()
