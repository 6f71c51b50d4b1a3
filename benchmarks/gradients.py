#!/usr/bin/env python
"""Cost of one gradient through the closed loop, relative to one forward run, and the
peak memory of a batch-64 gradient against the horizon.

The scalar is the tuning cost ``qj.studies.tuning_cost`` (default ``CostWeights``) of the paper
preset with MIT-HOSM, differentiated with respect to six leaves in log space, as
``qj.tune`` does (``adapt.gamma_p``, ``adapt.gamma_d``, ``mechanism.alpha_p``,
``mechanism.alpha_v``, ``reference.omega_n``, ``reference.zeta``; per-axis fields set to
one value on all axes), with the smooth laws ``smoothing.kind = "smooth"``,
``smoothing.eps = 1e-2`` (the starting ε of the tuner's annealed mode).  Batch 64 is
``jax.vmap`` over 64 parameter sets (log-normal spread 0.1 around the preset).

Timing (one subprocess per dtype, so that x64 is switched on only for float64): every
program is compiled first (``lower().compile()``, timed separately), run once as a
warm-up, then the programs are called in turn, ``--repeats`` rounds, so that all of them
see the same machine load; the table gives medians of the wall time and of the process
CPU time.  The machine is shared: the CPU used by other processes during each block is
recorded (``others_cpus``) and the CPU-time ratio is the one to trust when it is high.

Besides the library's gradient (``library``: ``jax.grad`` through ``qj.simulate``'s
default ``checkpoint=qj.core.Checkpoint()``, segments of 40 steps in float32 and 20 in float64,
each step rematerialised inside its segment), the same gradient is timed with the other
scan schemes that ``qj.simulate(cfg, log=False, checkpoint=...)`` offers: ``plain``
(``checkpoint=None``, one ``lax.scan``, no checkpoints), ``short_segments``
(``qj.core.Checkpoint(segment=480 // (3 * itemsize), per_step=False)``: the same short segments
without the per-step remat) and ``sqrt_segments`` (``qj.core.Checkpoint(segment=isqrt(N),
per_step=False)``: the segment length of quadjax 0.1.0 up to commit 284c1ce, which the
``library`` rows of the committed 0.1.0 results measured; both checkpoints now use
``prevent_cse=False`` and the step includes the later changes, so it is not that code's
timing); and with forward-mode
differentiation (``forward_mode``: ``jax.jvp`` over the six basis vectors, one scan).
The library's own ``quadjax.studies.value_and_grad(cost, mode)`` is timed in both of its modes,
``vg_forward`` (``mode="forward"``, what ``mode="auto"`` and ``qj.tune`` pick for up to 8
keys and 8 vmapped members) and ``vg_reverse`` (``mode="reverse"``: ``jax.value_and_grad``
through the default checkpointed scan).

Memory (one fresh subprocess per configuration, since the resident set never shrinks):
peak RSS (``ru_maxrss``) after compiling and running one batch-64 gradient, at horizons
2.5, 5, 10, 20, 40 s (dt = 1 ms), for the library's checkpointed scan, the plain scan and
forward mode; the idle baseline is a subprocess that imports quadjax and runs one tiny
simulation.  XLA's own buffer accounting (``compiled.memory_analysis()``) is recorded too.

Usage::

    python benchmarks/gradients.py            # full run (~15 min on 2 shared cores)
    python benchmarks/gradients.py --quick    # smoke run (~3 min)

Writes ``benchmarks/results/gradients[_quick].json`` and prints the tables.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from _machine import log, machine_busy_seconds, write_json  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

MECHANISM = "mit_hosm"
KEYS = (
    "adapt.gamma_p",
    "adapt.gamma_d",
    "mechanism.alpha_p",
    "mechanism.alpha_v",
    "reference.omega_n",
    "reference.zeta",
)
SMOOTHING = 1e-2
SPREAD = 0.1
DTYPES = ("float32", "float64")
BATCHES = (1, 64)
TIMING_HORIZON = 10.0
MEM_BATCH = 64
MEM_HORIZONS = (2.5, 5.0, 10.0, 20.0, 40.0)
MEM_METHODS = ("library", "plain", "forward_mode")
GOAL_RATIO = 3.0  # issue 9: the gradient (six leaves) at most 3x a forward run, batch 1 and 64
GOAL_MEM_BYTES = 2 * 1024**3

QUICK = dict(timing_horizon=1.0, mem_horizons=(0.5, 1.0, 2.0), repeats=3, mem_methods=("library", "plain"))

#: Residual stacks of at most this many bytes per array keep XLA:CPU on its fast path at
#: batch 1 (measured cliff between 480 and 576 bytes, in float32 and float64 alike).
SHORT_SEGMENT_BYTES = 480


# ------------------------------------------------------------------------ machine load


def others_load(seconds: float = 1.0) -> float:
    """CPUs used by other processes over ``seconds`` while this one sleeps."""
    b0, c0, t0 = machine_busy_seconds(), time.process_time(), time.perf_counter()
    time.sleep(seconds)
    return max(0.0, (machine_busy_seconds() - b0 - (time.process_time() - c0)) / (time.perf_counter() - t0))


def quietest_cpu(seconds: float = 1.0) -> int:
    """The allowed CPU with the least load over ``seconds`` (from /proc/stat per-CPU lines)."""
    allowed = sorted(os.sched_getaffinity(0))

    def per_cpu():
        busy = {}
        with open("/proc/stat") as f:
            for line in f:
                if line.startswith("cpu") and line[3].isdigit():
                    name, *v = line.split()
                    v = [int(x) for x in v[:8]]
                    busy[int(name[3:])] = sum(v) - v[3] - v[4]
        return busy

    try:
        a = per_cpu()
        time.sleep(seconds)
        b = per_cpu()
        return min(allowed, key=lambda c: b.get(c, 0) - a.get(c, 0))
    except (OSError, ValueError):
        return allowed[0]


def pin_to_one_cpu() -> int:
    """Pin this process (and the threads XLA creates later) to one CPU.

    Unpinned, the process CPU time of a batch-64 run is about twice the single-core work
    (XLA:CPU's worker threads wait actively on the second core), so CPU-time ratios would
    mix work with waiting; pinned, CPU time is the work and wall time adds the time other
    processes held the core.
    """
    cpu = quietest_cpu()
    os.sched_setaffinity(0, {cpu})
    return cpu


# ----------------------------------------------------------------------- the programs


def _setup_jax(dtype_name: str):
    import jax

    if dtype_name == "float64":
        jax.config.update("jax_enable_x64", True)
    return jax


def base_config(horizon: float):
    import quadjax as qj

    return qj.apply_overrides(
        qj.paper(),
        {"sim.duration": horizon, "mechanism": MECHANISM, "smoothing.kind": "smooth", "smoothing.eps": SMOOTHING},
    )


def make_cost(horizon: float, dtype, checkpoint="default"):
    """The tuning cost as a function of the log-parameters (public API only); the forward
    run inside uses ``checkpoint`` (``"default"``: ``qj.simulate``'s own default)."""
    import jax.numpy as jnp

    import quadjax as qj

    cfg = base_config(horizon)
    weights = qj.studies.CostWeights()
    kw = {} if isinstance(checkpoint, str) else dict(checkpoint=checkpoint)

    def cost(theta):
        c = cfg
        vals = jnp.exp(theta)
        for j, k in enumerate(KEYS):
            c = c.set(k, vals[j])
        m = qj.simulate(c, log=False, dtype=dtype, **kw).metrics
        return qj.studies.tuning_cost(m, c, weights)

    x0 = np.log(np.asarray([float(np.asarray(cfg.get(k)).ravel()[0]) for k in KEYS]))
    return cost, x0


def thetas(x0: np.ndarray, batch: int, dtype):
    import jax.numpy as jnp

    rng = np.random.default_rng(0)
    th = x0[None, :] + SPREAD * rng.standard_normal((batch, x0.size))
    th[0] = x0
    return jnp.asarray(th if batch > 1 else th[0], dtype)


def checkpoint_for(method: str, horizon: float, dtype):
    """The ``checkpoint`` argument of ``qj.simulate`` for a reverse-mode ``method``."""
    import quadjax as qj

    itemsize = np.dtype(dtype).itemsize
    if method == "library":
        return "default"
    if method == "plain":  # one lax.scan over all steps, no checkpoints (O(N) residuals)
        return None
    if method == "short_segments":
        return qj.core.Checkpoint(segment=SHORT_SEGMENT_BYTES // (3 * itemsize), per_step=False)
    if method == "sqrt_segments":  # the 0.1.0 scheme up to commit 284c1ce
        return qj.core.Checkpoint(segment=math.isqrt(qj.config.num_steps(base_config(horizon).sim)), per_step=False)
    raise ValueError(method)


def forward_mode_value_and_grad(cost):
    """Value and gradient by forward mode: one scan carrying P tangents."""
    import jax
    import jax.numpy as jnp

    def vg(theta):
        basis = jnp.eye(theta.shape[-1], dtype=theta.dtype)
        y, g = jax.vmap(lambda v: jax.jvp(cost, (theta,), (v,)), out_axes=(None, 0))(basis)
        return y, g

    return vg


def library_value_and_grad():
    try:
        from quadjax.studies import value_and_grad
    except ImportError:  # until quadjax/__init__.py exports it
        from quadjax.studies._gradients import value_and_grad
    return value_and_grad


def build(method: str, horizon: float, batch: int, dtype):
    """(jitted function of theta, x0) for ``method``."""
    import jax

    if method in ("vg_forward", "vg_reverse", "vg_auto"):
        cost, x0 = make_cost(horizon, dtype)
        fn = library_value_and_grad()(cost, method.removeprefix("vg_"), batch=batch)
    elif method == "forward":
        cost, x0 = make_cost(horizon, dtype)
        fn = cost
    elif method == "forward_mode":
        cost, x0 = make_cost(horizon, dtype)
        fn = forward_mode_value_and_grad(cost)
    else:
        cost, x0 = make_cost(horizon, dtype, checkpoint_for(method, horizon, dtype))
        fn = jax.grad(cost)
    if batch > 1:
        fn = jax.vmap(fn)
    return jax.jit(fn), x0


def compile_program(method, horizon, batch, dtype):
    prog, x0 = build(method, horizon, batch, dtype)
    arg = thetas(x0, batch, dtype)
    t0 = time.perf_counter()
    compiled = prog.lower(arg).compile()
    return compiled, arg, time.perf_counter() - t0


def grad_of(method, out):
    """The gradient array of a program's output."""
    if method in ("forward_mode", "vg_forward", "vg_reverse", "vg_auto"):
        return np.asarray(out[1], dtype=np.float64)
    return np.asarray(out, dtype=np.float64)


# -------------------------------------------------------------------------- workers


def worker_timing(dtype_name: str, horizon: float, repeats: int, methods, pin: bool = True) -> dict:
    cpu_pinned = pin_to_one_cpu() if pin else None  # before jax creates its threads
    jax = _setup_jax(dtype_name)
    import jax.numpy as jnp

    dtype = jnp.dtype(dtype_name)
    rows, grads = [], {}
    for batch in BATCHES:
        progs = {}
        for m in ("forward", *methods):
            compiled, arg, tc = compile_program(m, horizon, batch, dtype)
            progs[m] = (compiled, arg, tc)
            log(f"  [{dtype_name} B={batch}] compiled {m:15s} in {tc:6.1f} s")
        outs = {}
        for m, (c, a, _) in progs.items():  # warm-up
            outs[m] = jax.block_until_ready(c(a))
        rec = {m: dict(wall=[], cpu=[]) for m in progs}
        b0, c0, t0 = machine_busy_seconds(), time.process_time(), time.perf_counter()
        for _ in range(repeats):
            for m, (c, a, _) in progs.items():
                cs, ts = time.process_time(), time.perf_counter()
                jax.block_until_ready(c(a))
                rec[m]["wall"].append(time.perf_counter() - ts)
                rec[m]["cpu"].append(time.process_time() - cs)
        el = time.perf_counter() - t0
        others = max(0.0, (machine_busy_seconds() - b0 - (time.process_time() - c0)) / el)
        fw = rec["forward"]
        fw_wall, fw_cpu = float(np.median(fw["wall"])), float(np.median(fw["cpu"]))
        ref = grad_of("library", outs["library"]) if "library" in outs else None
        for m in progs:
            wall, cpu = float(np.median(rec[m]["wall"])), float(np.median(rec[m]["cpu"]))
            row = dict(
                dtype=dtype_name,
                batch=batch,
                horizon_s=horizon,
                steps=int(round(horizon / 1e-3)),
                method=m,
                compile_s=progs[m][2],
                wall_median_s=wall,
                cpu_median_s=cpu,
                wall_min_s=float(np.min(rec[m]["wall"])),
                cpu_min_s=float(np.min(rec[m]["cpu"])),
                ratio_wall=wall / fw_wall,
                ratio_cpu=cpu / fw_cpu,
                repeats=repeats,
                others_cpus=others,
                pinned_cpu=cpu_pinned,
            )
            if m != "forward" and ref is not None:
                g = grad_of(m, outs[m])
                row["grad_rel_diff_vs_library"] = float(np.max(np.abs(g - ref)) / max(np.max(np.abs(ref)), 1e-300))
                if batch == 1:
                    grads[m] = g.tolist()
            if m == "forward":
                row["cost_value"] = float(np.asarray(outs[m]).ravel()[0])
            rows.append(row)
    return dict(rows=rows, grads_b1=grads)


def worker_memory(dtype_name: str, method: str, horizon: float, batch: int) -> dict:
    jax = _setup_jax(dtype_name)
    import jax.numpy as jnp

    import quadjax as qj

    dtype = jnp.dtype(dtype_name)
    if method == "idle":  # import + one tiny simulation
        cfg = qj.apply_overrides(qj.paper(), {"sim.duration": 0.01})
        jax.block_until_ready(qj.simulate(cfg, log=False, dtype=dtype).metrics.l2_e)
        return dict(peak_rss_bytes=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)
    t0 = time.perf_counter()
    compiled, arg, tc = compile_program(method, horizon, batch, dtype)
    rss_compiled = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    out = jax.block_until_ready(compiled(arg))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    res = dict(
        peak_rss_bytes=peak,
        peak_rss_after_compile_bytes=rss_compiled,
        compile_s=tc,
        wall_s=time.perf_counter() - t0,
        finite=bool(np.all(np.isfinite(grad_of(method, out)))),
    )
    try:
        ma = compiled.memory_analysis()
        res["xla_temp_bytes"] = int(ma.temp_size_in_bytes)
        res["xla_argument_bytes"] = int(ma.argument_size_in_bytes)
        res["xla_output_bytes"] = int(ma.output_size_in_bytes)
    except Exception as exc:  # not every backend reports it
        res["xla_memory_analysis_error"] = repr(exc)
    return res


def run_worker(args: list[str], timeout: float = 1800.0) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", *args]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=str(ROOT))
    for line in p.stdout.splitlines():
        if line.startswith("  ["):
            log(line)
    if p.returncode != 0:
        raise RuntimeError(f"worker {args} failed ({p.returncode}):\n{p.stderr[-3000:]}")
    last = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    return json.loads(last[len("RESULT ") :])


def run_workers_parallel(jobs: list[list[str]], parallel: int) -> list[dict]:
    """Memory workers, ``parallel`` at a time (their RSS does not depend on each other)."""
    results: list[dict | None] = [None] * len(jobs)
    running: list[tuple[int, subprocess.Popen]] = []
    todo = list(enumerate(jobs))
    while todo or running:
        while todo and len(running) < parallel:
            i, a = todo.pop(0)
            cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", *a]
            running.append(
                (i, subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=str(ROOT)))
            )
        time.sleep(0.2)
        for i, p in list(running):
            if p.poll() is None:
                continue
            out, err = p.communicate()
            running.remove((i, p))
            if p.returncode != 0:
                results[i] = dict(error=err[-2000:], returncode=p.returncode)
            else:
                last = [ln for ln in out.splitlines() if ln.startswith("RESULT ")][-1]
                results[i] = json.loads(last[len("RESULT ") :])
            log(
                f"  memory {' '.join(jobs[i][1:]):38s} -> "
                + (
                    f"peak RSS {results[i]['peak_rss_bytes'] / 2**20:8.1f} MiB"
                    if "peak_rss_bytes" in results[i]
                    else "FAILED"
                )
            )
    return results  # type: ignore[return-value]


# ---------------------------------------------------------------------- environment


def environment() -> dict:
    import jax
    import jaxlib

    import quadjax as qj

    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=ROOT).stdout.strip()
        dirty = bool(
            subprocess.run(
                ["git", "status", "--porcelain", "quadjax"], capture_output=True, text=True, cwd=ROOT
            ).stdout.strip()
        )
    except OSError:
        head, dirty = "", None
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return dict(
        date=datetime.datetime.now().isoformat(timespec="seconds"),
        python=platform.python_version(),
        jax=jax.__version__,
        jaxlib=jaxlib.__version__,
        numpy=np.__version__,
        quadjax=qj.__version__,
        devices=[str(d) for d in jax.devices()],
        cpu=cpu,
        os_cpu_count=os.cpu_count(),
        xla_flags=os.environ.get("XLA_FLAGS", ""),
        git_head=head,
        quadjax_dirty=dirty,
    )


# --------------------------------------------------------------------------- report


def fit_exponent(h, y, floor: float = 0.0) -> float:
    """Slope of log y against log h (NaN when y stays below ``floor``: flat within noise)."""
    h, y = np.asarray(h, float), np.asarray(y, float)
    ok = (y > floor) & np.isfinite(y)
    if ok.sum() < 2 or ok.sum() < len(y):
        return float("nan")
    return float(np.polyfit(np.log(h[ok]), np.log(y[ok]), 1)[0])


def timing_table(rows) -> list[str]:
    out = [
        "| dtype | batch | method | compile [s] | wall median [ms] | "
        "CPU median [ms] | ratio (wall) | ratio (CPU) | others' CPUs |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r['dtype']} | {r['batch']} | {r['method']} | {r['compile_s']:.1f} | {r['wall_median_s'] * 1e3:.1f} | "
            f"{r['cpu_median_s'] * 1e3:.1f} | {r['ratio_wall']:.2f} | {r['ratio_cpu']:.2f} | {r['others_cpus']:.2f} |"
        )
    return out


def memory_table(mem, idle) -> list[str]:
    out = [
        "| dtype | method | horizon [s] | peak RSS [MiB] | above idle [MiB] "
        "| peak after compile, before run [MiB] | XLA temp buffers [MiB] |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in mem:
        if "peak_rss_bytes" not in r:
            out.append(f"| {r['dtype']} | {r['method']} | {r['horizon_s']:g} | failed | | | |")
            continue
        base = idle[r["dtype"]]
        out.append(
            f"| {r['dtype']} | {r['method']} | {r['horizon_s']:g} | {r['peak_rss_bytes'] / 2**20:.0f} | "
            f"{(r['peak_rss_bytes'] - base) / 2**20:.0f} | {r['peak_rss_after_compile_bytes'] / 2**20:.0f} | "
            f"{r.get('xla_temp_bytes', float('nan')) / 2**20:.1f} |"
        )
    return out


def goals(res: dict) -> list[dict]:
    """``gradient_cost``: ``qj.studies.value_and_grad(cost, "auto")`` (what ``qj.tune`` uses) at
    most ``GOAL_RATIO`` forward runs at every measured dtype and batch, and the
    reverse-mode (checkpointed) memory clearly sublinear in the horizon; the other
    entries are its parts and the 0.1.0 memory goal."""
    g = []
    auto = [r for r in res["timing"] if r["method"] == "vg_auto"]
    for r in auto:
        g.append(
            dict(
                id=f"grad_ratio_{r['dtype']}_B{r['batch']}",
                goal=f"value_and_grad(auto) <= {GOAL_RATIO:g}x forward",
                met=bool(r["ratio_wall"] <= GOAL_RATIO),
                others_cpus=r["others_cpus"],
                measured=f"{r['ratio_wall']:.2f}x wall, {r['ratio_cpu']:.2f}x CPU",
            )
        )
    mem = [r for r in res["memory"] if "peak_rss_bytes" in r]
    for dt in DTYPES:
        lib = sorted((r for r in mem if r["dtype"] == dt and r["method"] == "library"), key=lambda r: r["horizon_s"])
        if not lib:
            continue
        top = lib[-1]
        g.append(
            dict(
                id=f"memory_{dt}_B{MEM_BATCH}_{top['horizon_s']:g}s",
                goal="peak RSS < 2 GiB",
                met=bool(top["peak_rss_bytes"] < GOAL_MEM_BYTES),
                measured=f"{top['peak_rss_bytes'] / 2**20:.0f} MiB peak "
                f"({(top['peak_rss_bytes'] - res['idle'][dt]) / 2**20:.0f} MiB above idle)",
            )
        )
        hs = [r["horizon_s"] for r in lib]
        above = [r["peak_rss_bytes"] - res["idle"][dt] for r in lib]
        temp = [r.get("xla_temp_bytes", float("nan")) for r in lib]
        growth = above[-1] / above[0] if above[0] > 0 else float("nan")
        g.append(
            dict(
                id=f"memory_growth_{dt}",
                goal="clearly sublinear growth in the horizon",
                met=bool(growth < 0.5 * hs[-1] / hs[0]),
                measured=f"RSS above idle x{growth:.2f} for horizon x{hs[-1] / hs[0]:g}; "
                f"XLA temp bytes ~ T^{fit_exponent(hs, temp):.2f}",
            )
        )
    if auto:
        worst = max(auto, key=lambda r: r["ratio_wall"])
        growth = [x for x in g if x["id"].startswith("memory_growth_")]
        reached = all(r["ratio_wall"] <= GOAL_RATIO for r in auto) and bool(growth) and all(x["met"] for x in growth)
        others = max(r["others_cpus"] for r in auto)
        g.append(
            dict(
                id="gradient_cost",
                goal=f"gradient w.r.t. six leaves ≤ {GOAL_RATIO:g}× a forward run at batch 1 and 64, "
                "reverse-mode memory sublinear in the horizon",
                target=GOAL_RATIO,
                measured=worst["ratio_wall"],
                reached=reached,
                others_cpus=others,
                met=bool(reached and others <= 0.15 and not res.get("quick")),
                detail="value_and_grad(auto) / forward (wall, one pinned CPU): "
                + ", ".join(
                    f"{r['dtype']} B={r['batch']} {r['ratio_wall']:.2f}× "
                    f"(picks {'forward' if r['batch'] <= 8 else 'reverse'})"
                    for r in auto
                )
                + "; memory: "
                + ("; ".join(x["measured"] for x in growth) if growth else "not measured in this run"),
            )
        )
    return g


# ----------------------------------------------------------------------------- main


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: short horizons, few repeats")
    ap.add_argument("--repeats", type=int, default=None, help="timed rounds per program (default 7, quick 3)")
    ap.add_argument("--out", default=str(HERE / "results"))
    ap.add_argument("--skip-memory", action="store_true")
    ap.add_argument("--skip-timing", action="store_true")
    ap.add_argument("--parallel", type=int, default=2, help="memory subprocesses at a time")
    ap.add_argument("--no-pin", action="store_true", help="do not pin the timing subprocesses to one CPU")
    ap.add_argument(
        "--keep", action="store_true", help="keep the sections of the existing JSON that are skipped in this run"
    )
    ap.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)

    if args.worker:
        kind, rest = args.worker[0], args.worker[1:]
        if kind == "timing":
            dt, horizon, repeats, methods, pin = (
                rest[0],
                float(rest[1]),
                int(rest[2]),
                rest[3].split(","),
                rest[4] == "pin",
            )
            res = worker_timing(dt, horizon, repeats, methods, pin)
        elif kind == "memory":
            dt, method, horizon, batch = rest[0], rest[1], float(rest[2]), int(rest[3])
            res = worker_memory(dt, method, horizon, batch)
        else:
            raise SystemExit(f"unknown worker {kind}")
        print("RESULT " + json.dumps(res), flush=True)
        return 0

    quick = args.quick
    horizon = QUICK["timing_horizon"] if quick else TIMING_HORIZON
    repeats = args.repeats or (QUICK["repeats"] if quick else 7)
    mem_h = QUICK["mem_horizons"] if quick else MEM_HORIZONS
    mem_methods = QUICK["mem_methods"] if quick else MEM_METHODS
    methods = (
        "library",
        "plain",
        "short_segments",
        "sqrt_segments",
        "forward_mode",
        "vg_forward",
        "vg_reverse",
        "vg_auto",
    )
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = "gradients_quick" if quick else "gradients"

    env = environment()
    t_all = time.perf_counter()
    log("quadjax gradient benchmark" + (" (QUICK)" if quick else ""))
    for k in ("cpu", "os_cpu_count", "jax", "jaxlib", "devices", "xla_flags", "git_head", "quadjax_dirty"):
        log(f"  {k}: {env[k]}")
    log(
        f"  mechanism {MECHANISM}, cost qj.studies.tuning_cost(default CostWeights), smoothing.eps {SMOOTHING:g}, "
        f"d/d log of {', '.join(KEYS)}"
    )
    log(
        f"  timing: dtypes {DTYPES}, batches {BATCHES}, horizon {horizon:g} s at dt = 1 ms, {repeats} interleaved "
        "rounds after a warm-up"
    )
    log(
        f"  memory: batch {MEM_BATCH}, horizons {mem_h} s, methods {mem_methods}; other processes now use "
        f"{others_load():.2f} CPUs"
    )
    res: dict = dict(
        kind="quadjax-gradients",
        quick=quick,
        env=env,
        setup=dict(
            mechanism=MECHANISM,
            keys=list(KEYS),
            smoothing=SMOOTHING,
            spread=SPREAD,
            cost="qj.studies.tuning_cost, CostWeights()",
            timing_horizon_s=horizon,
            batches=list(BATCHES),
            repeats=repeats,
            dt_s=1e-3,
            short_segment_steps={dt: SHORT_SEGMENT_BYTES // (3 * np.dtype(dt).itemsize) for dt in DTYPES},
            sqrt_segment_steps=math.isqrt(int(round(horizon / 1e-3))),
            library_checkpoint="qj.core.Checkpoint() (segments of 40 steps in float32, 20 in float64, per-step "
            "remat; grouped isqrt(#segments) at a time beyond 512 segments)",
            mem_batch=MEM_BATCH,
            mem_horizons_s=list(mem_h),
            methods=list(methods),
            mem_methods=list(mem_methods),
        ),
        timing=[],
        grads_b1={},
        memory=[],
        idle={},
    )

    path = out_dir / f"{stem}.json"
    if args.keep and path.exists():
        old = json.loads(path.read_text())
        if args.skip_timing:
            for k in (
                "timing",
                "grads_b1",
                "grad_float32_vs_float64_rel_diff",
                "grad_float32_vs_float64_componentwise",
            ):
                if k in old:
                    res[k] = old[k]
            res["env_timing"] = old.get("env_timing", old["env"])
        if args.skip_memory:
            for k in ("memory", "idle", "memory_exponents"):
                if k in old:
                    res[k] = old[k]
            res["env_memory"] = old.get("env_memory", old["env"])
    if not args.skip_timing:
        res["env_timing"] = env
        for dt in DTYPES:
            log(f"timing {dt} ...")
            t0 = time.perf_counter()
            r = run_worker(
                ["timing", dt, str(horizon), str(repeats), ",".join(methods), "nopin" if args.no_pin else "pin"]
            )
            res["timing"] += r["rows"]
            res["grads_b1"][dt] = r["grads_b1"]
            log(f"  ({time.perf_counter() - t0:.0f} s)")
        g32, g64 = res["grads_b1"].get("float32", {}), res["grads_b1"].get("float64", {})
        if "library" in g32 and "library" in g64:
            a, b = np.asarray(g32["library"]), np.asarray(g64["library"])
            res["grad_float32_vs_float64_rel_diff"] = float(np.max(np.abs(a - b)) / np.max(np.abs(b)))
            res["grad_float32_vs_float64_componentwise"] = dict(zip(KEYS, (np.abs(a - b) / np.abs(b)).tolist()))
            log(
                "batch-1 gradient, float32 against float64, per leaf (relative): "
                + ", ".join(f"{k} {v:.1e}" for k, v in res["grad_float32_vs_float64_componentwise"].items())
            )
        log("")
        for line in timing_table(res["timing"]):
            log(line)

    if not args.skip_memory:
        res["env_memory"] = env
        log("memory ...")
        jobs = [["memory", dt, "idle", "0", "1"] for dt in DTYPES]
        jobs += [["memory", dt, m, str(h), str(MEM_BATCH)] for dt in DTYPES for m in mem_methods for h in mem_h]
        t0 = time.perf_counter()
        out = run_workers_parallel(jobs, args.parallel)
        for job, r in zip(jobs, out):
            _, dt, m, h, b = job
            if m == "idle":
                res["idle"][dt] = r["peak_rss_bytes"]
            else:
                res["memory"].append(dict(dtype=dt, method=m, horizon_s=float(h), batch=int(b), **r))
        log(f"  ({time.perf_counter() - t0:.0f} s)")

    if res["memory"]:
        log("")
        log(
            "idle baseline (import + one tiny simulation): "
            + ", ".join(f"{dt} {v / 2**20:.0f} MiB" for dt, v in res["idle"].items())
        )
        for line in memory_table(res["memory"], res["idle"]):
            log(line)
        res["memory_exponents"] = {}
        for dt in DTYPES:
            for m in sorted({r["method"] for r in res["memory"]}, key=list(MEM_METHODS).index):
                rs = sorted(
                    (r for r in res["memory"] if r["dtype"] == dt and r["method"] == m and "peak_rss_bytes" in r),
                    key=lambda r: r["horizon_s"],
                )
                if len(rs) >= 2:
                    hs = [r["horizon_s"] for r in rs]
                    res["memory_exponents"][f"{dt}/{m}"] = dict(
                        rss_above_idle=fit_exponent(
                            hs, [r["peak_rss_bytes"] - res["idle"][dt] for r in rs], floor=32 * 2**20
                        ),
                        xla_temp=fit_exponent(hs, [r.get("xla_temp_bytes", float("nan")) for r in rs]),
                    )
        for k, v in res["memory_exponents"].items():
            rss = (
                "flat (< 32 MiB above idle)"
                if not np.isfinite(v["rss_above_idle"])
                else f"~ T^{v['rss_above_idle']:.2f}"
            )
            log(f"  growth exponent {k:24s}: RSS above idle {rss}, XLA temp ~ T^{v['xla_temp']:.2f}")

    res["goals"] = goals(res)
    log("")
    for g in res["goals"]:
        log(
            f"goal {g['id']:28s} {'MET' if g['met'] else 'NOT MET':8s} {g['measured']}"
            + (f"  ({g['detail']})" if "detail" in g else "")
        )
    res["wall_s"] = time.perf_counter() - t_all
    write_json(path, res)
    log(f"wrote {path}  (total {res['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
