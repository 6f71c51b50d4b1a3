#!/usr/bin/env python
"""Throughput of quadjax: member-steps per second against batch size.

For every mechanism (mit, mit_sm, mit_twisting, mit_hosm), both models (reduced, full)
and float32/float64, at batches 1, 64, 1024, 4096 and 16384, the vmapped simulation
``jit(vmap(simulate(cfg.set(key, v), log=False).metrics))`` is compiled once (timed
separately: lower + compile), run once as a warm-up and then timed (median of the
repeats).  A *member-step* is one control step of one batch member, so the rate does not
depend on the horizon; the horizon is shortened for the big batches to keep the full run
within ~15 minutes (see ``PLAN`` and the JSON's ``plan``).

In the same process three baselines of ``benchmarks/baselines.py`` do the same math
(reduced model, MIT-HOSM, members differing by ``mechanism.alpha_p``): NumPy vectorised over
members, a plain per-member Python loop and numba ``parallel=True``.  Each timed baseline
run is checked against quadjax float64 on the same members and horizon (1e-9 relative on
every L2 index), plus a 40 s check at default XLA flags and one with XLA's FMA
contraction and algebraic rewrites switched off (a subprocess), where the match is exact.

Extras (each in a subprocess): the 100k-member sweep's peak resident memory, two CPU
devices with the batch sharded over a 1-D mesh, and one core only (affinity pinned).

Usage::

    python benchmarks/throughput.py            # full measurement (~15 min on 2 cores)
    python benchmarks/throughput.py --quick    # smoke run (~3 min)

Writes ``benchmarks/results/throughput[_quick].json`` and ``.png``; the full run also
rewrites the results section of ``benchmarks/README.md``.
"""

from __future__ import annotations

import argparse
import datetime
import hashlib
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

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

import baselines as bl  # noqa: E402
from _machine import machine_busy_seconds, write_json  # noqa: E402

MECHANISMS = ("mit", "mit_sm", "mit_twisting", "mit_hosm")
MODELS = ("reduced", "full")
DTYPES = ("float32", "float64")
GOAL_BATCH = 4096
#: The small-batch goal cell (quadjax float64 against NumPy at batch 64).
SMALL_BATCH, SMALL_HORIZON = 64, 4.0

#: batch -> horizon [s] of one timed call (full run).  Throughput is per member-step, so
#: the big batches use short horizons; 40 s is used for the equal-work checks.
PLAN = {1: 10.0, 64: 4.0, 1024: 2.0, 4096: 2.0, 16384: 0.5}
QUICK_PLAN = {1: 0.2, 256: 0.2}
REPEATS = 3

#: The member parameter varied across the batch, per mechanism (log-spaced around the
#: default, so members differ in a parameter the mechanism actually uses).
SWEEP_KEYS = {
    "mit": ("adapt.gamma_p", 2.5e4, 1e5),
    "mit_sm": ("mechanism.beta_p", 1.5e-3, 1.5e-2),
    "mit_twisting": ("mechanism.beta_x", 1.5e-3, 1.5e-2),
    "mit_hosm": ("mechanism.alpha_p", 10**-3.5, 10**-1.5),
}

# Settings for the two checks that need IEEE-faithful XLA: no FMA contraction (max ISA
# AVX has no FMA) and no algebraic simplifier (it turns x / c into x * (1/c)).
STRICT_XLA_FLAGS = "--xla_cpu_max_isa=AVX --xla_disable_hlo_passes=algsimp"


def log(msg=""):
    print(msg, flush=True)


def member_values(mech: str, batch: int) -> tuple[str, np.ndarray]:
    key, lo, hi = SWEEP_KEYS[mech]
    return key, np.geomspace(lo, hi, batch) if batch > 1 else np.asarray([math.sqrt(lo * hi)])


def rel_err(a, b) -> np.ndarray:
    """Elementwise |a - b| / |b| (0 where both are 0, inf where only b is 0)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    d, s = np.abs(a - b), np.abs(b)
    return np.where(s > 0, d / np.where(s > 0, s, 1.0), np.where(d > 0, np.inf, 0.0))


def compare(out: dict, ref: dict, n: int | None = None) -> dict:
    """Largest relative difference over members and indices, and its distribution."""
    per_member = np.max(
        [rel_err(out[k][:n], ref[k][:n]).reshape(len(out[k][:n]), -1).max(axis=1) for k in bl.METRIC_NAMES],
        axis=0,
    )
    per_index = {k: float(rel_err(out[k][:n], ref[k][:n]).max()) for k in bl.METRIC_NAMES}
    return dict(
        members=int(per_member.size),
        max_rel=float(per_member.max()),
        median_rel=float(np.median(per_member)),
        members_over_1e9=int(np.sum(per_member > 1e-9)),
        per_index_max_rel=per_index,
        holds_1e9=bool(per_member.max() <= 1e-9),
    )


def cpu_seconds() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


#: Largest CPU load (in CPUs) seen from other processes during any timed call.
OTHERS = {"max": 0.0}


def others_load(seconds: float = 1.0) -> float:
    """CPUs used by other processes over ``seconds`` (this process idle)."""
    b0, c0, t0 = machine_busy_seconds(), cpu_seconds(), time.perf_counter()
    time.sleep(seconds)
    return max(0.0, (machine_busy_seconds() - b0 - (cpu_seconds() - c0)) / (time.perf_counter() - t0))


#: Total time the run may spend waiting for other processes to go quiet (--wait-quiet).
QUIET = {"budget_s": 0.0, "waited_s": 0.0, "threshold": 0.15}


def settle(cap_s: float = 45.0) -> None:
    """Before a timed cell: if other processes are busy, wait (at most ``cap_s`` here and
    while the run's budget lasts) for them to go quiet."""
    load = others_load(0.25)
    said, t_cell = False, time.perf_counter()
    while load > QUIET["threshold"] and QUIET["waited_s"] < QUIET["budget_s"] and time.perf_counter() - t_cell < cap_s:
        if not said:
            log(f"  machine busy (other processes use {load:.2f} CPUs): waiting")
            said = True
        t0 = time.perf_counter()
        time.sleep(2)
        load = others_load(0.5)
        QUIET["waited_s"] += time.perf_counter() - t0


def measure(fn, repeats: int = REPEATS, attempts: int = 3, cap_s: float = 45.0):
    """``timed`` after ``settle``; re-timed (up to ``attempts``) when other processes were
    busy during the timed calls, keeping the attempt with the least interference."""
    best = None
    for i in range(attempts):  # noqa: B007 (the attempts made are returned below)
        settle(cap_s)
        r = timed(fn, repeats)
        if best is None or r[3] < best[3]:
            best = r
        if r[3] <= QUIET["threshold"] or QUIET["waited_s"] >= QUIET["budget_s"]:
            break
    OTHERS["kept_max"] = max(OTHERS.get("kept_max", 0.0), best[3])
    return (*best, i + 1)


def timed(fn, repeats: int = REPEATS):
    """Warm-up once, then ``repeats`` timed calls.

    Returns (last output, times, this process's CPU/wall, CPUs used by other processes
    during the timed calls).  /proc/stat counts in 10 ms ticks, so for a block shorter
    than 1 s the other processes' load is probed for 0.5 s right after it instead.
    """
    out = fn()
    times, cpu = [], []
    b0 = machine_busy_seconds()
    for _ in range(repeats):
        c0, t0 = cpu_seconds(), time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
        cpu.append(cpu_seconds() - c0)
    busy = machine_busy_seconds() - b0
    if sum(times) >= 1.0:
        others = (busy - sum(cpu)) / sum(times)
    else:
        others = others_load(0.5)
    others = float(min(max(others, 0.0), os.cpu_count() or 1))
    OTHERS["max"] = max(OTHERS["max"], others)
    return out, times, float(sum(cpu) / sum(times)), others


# ------------------------------------------------------------------------------ jax


def _jax():
    import jax

    jax.config.update("jax_enable_x64", True)  # float64 must be available; dtype is explicit
    import jax.numpy as jnp

    import quadjax as qj

    return jax, jnp, qj


def quadjax_config(mech: str, model: str, horizon: float):
    _, _, qj = _jax()
    return qj.apply_overrides(qj.paper(), {"mechanism": mech, "model": model, "sim.duration": float(horizon)})


def check_params_match(p: bl.Params) -> list[str]:
    """The baselines hard-code the paper preset's numbers; confirm ``qj.paper()`` has the same."""
    _, _, qj = _jax()
    cfg = qj.paper()
    pairs = {
        "quad.mass": p.mass,
        "quad.arm": p.arm,
        "quad.ix": p.ix,
        "quad.iy": p.iy,
        "quad.iz": p.iz,
        "quad.b": p.b,
        "quad.d": p.d,
        "quad.g": p.g,
        "quad.c1": p.c1,
        "reference.zeta": p.zeta,
        "reference.omega_n": p.omega_n,
        "adapt.gamma_p": p.gamma_p,
        "adapt.gamma_d": p.gamma_d,
        "adapt.k_theta": p.k_theta,
        "adapt.kp0_scale": p.kp0_scale,
        "adapt.kd0_scale": p.kd0_scale,
        "mechanism.alpha_v": p.alpha_v,
        "mechanism.diff.lambda0": p.lambda0,
        "mechanism.diff.lambda1": p.lambda1,
        "mechanism.diff.lambda2": p.lambda2,
        "planner.kp_x": p.kp_x,
        "planner.kd_x": p.kd_x,
        "planner.kp_y": p.kp_y,
        "planner.kd_y": p.kd_y,
        "trajectory.radius": p.radius,
        "trajectory.omega": p.omega,
        "trajectory.altitude": p.altitude,
        "trajectory.yaw": p.yaw,
        "sim.t0": p.t0,
    }
    bad = [k for k, v in pairs.items() if not np.all(np.asarray(cfg.get(k), np.float64) == v)]
    if cfg.sim.dt != p.dt or cfg.get("integrator.kind") != "euler" or cfg.get("integrator.substeps") != 1:
        bad.append("sim.dt/integrator/integrator.substeps")
    kinds = {k: cfg.get(f"{k}.kind") for k in ("mechanism", "model", "smoothing", "trajectory")}
    if (
        kinds != dict(mechanism="mit_hosm", model="reduced", smoothing="exact", trajectory="circle")
        or cfg.get("mechanism.form") != "paper"
    ):
        bad.append(f"variants {kinds}")
    if cfg.get("adapt.regressor.kind") != "paper" or np.any(np.asarray(cfg.get("init.position")) != (0, 0, 1)):
        bad.append("adapt.regressor/init")
    return bad


#: Set by ``main``: time quadjax on its default batch path (every core, ``qj.parallel.batched``).
DEFAULT_PATH = {"on": False}


def make_runner(mech, model, dtype_name, batch, horizon, sharding=None):
    """Compile one cell; returns (call, compile_s, n_steps, vals).

    In the main process quadjax runs the way a sweep runs it (``DEFAULT_PATH``): one CPU
    device per core (``qj.parallel.use_all_cores``), the batch padded and split over them
    (``qj.parallel.shard_batch``) and each device's members in cache-sized blocks (``qj.parallel.batched``).
    Batches smaller than ``LANE`` members per device run as one ``jit(vmap)`` on one device.
    ``sharding`` (the sharded-extras worker) is an explicit ``jit(..., in_shardings)``."""
    jax, jnp, qj = _jax()
    dtype = jnp.dtype(dtype_name)
    cfg = quadjax_config(mech, model, horizon)
    key, vals = member_values(mech, batch)

    def one(v):
        return qj.simulate(cfg.set(key, v), log=False, dtype=dtype).metrics

    x = jnp.asarray(vals, dtype)
    n = len(vals)
    if sharding is not None:
        x = jax.device_put(x, sharding)
        fn = jax.jit(jax.vmap(one), in_shardings=sharding)
    elif DEFAULT_PATH["on"] and n >= qj.parallel.LANE * qj.parallel.device_count():
        x = qj.parallel.shard_batch(np.asarray(vals, dtype))[0]
        fn = qj.parallel.batched(one)
    else:
        fn = jax.jit(jax.vmap(one))
    t0 = time.perf_counter()
    compiled = fn.lower(x).compile()
    compile_s = time.perf_counter() - t0

    def call():
        return jax.tree_util.tree_map(lambda a: a[:n], jax.block_until_ready(compiled(x)))

    return call, compile_s, qj.config.num_steps(cfg.sim), vals


def metrics_np(m) -> dict:
    out = {k: np.asarray(getattr(m, k), np.float64) for k in bl.METRIC_NAMES}
    ok = getattr(m, "ok", getattr(m, "finite", None))
    out["ok"] = np.asarray(ok) if ok is not None else None
    return out


def bench_cell(mech, model, dtype_name, batch, horizon, repeats=REPEATS, sharding=None, cap_s=45.0, attempts=3):
    call, compile_s, n_steps, vals = make_runner(mech, model, dtype_name, batch, horizon, sharding)
    t0 = time.perf_counter()
    call()  # the first run of the compiled program (reported, not timed as throughput)
    first_s = time.perf_counter() - t0
    out, times, cpu_wall, others, attempts = measure(call, repeats, attempts, cap_s)
    run_s = float(np.median(times))
    m = metrics_np(out)
    row = dict(
        mechanism=mech,
        model=model,
        dtype=dtype_name,
        batch=batch,
        horizon_s=horizon,
        n_steps=n_steps,
        sweep_key=SWEEP_KEYS[mech][0],
        compile_s=compile_s,
        first_run_s=first_s,
        run_s=run_s,
        run_s_all=times,
        member_steps_per_s=batch * n_steps / run_s,
        member_steps_per_cpu_s=batch * n_steps / (run_s * cpu_wall) if cpu_wall > 0 else None,
        cpu_per_wall=cpu_wall,
        others_cpus=others,
        attempts=attempts,
        members_ok=None if m["ok"] is None else int(np.sum(m["ok"])),
    )
    return row, m, vals


# ------------------------------------------------------------------------ baselines


def bench_baseline(name, batch, horizon, alphas, repeats=REPEATS, cap_s=45.0, attempts=3):
    fn = {
        "numpy": bl.run_numpy,
        "python": bl.run_python,
        "numba": bl.run_numba,
        "numba_explog": bl.run_numba_explog,
        "numba_cbrt": bl.run_numba_cbrt,
    }[name]
    p = bl.paper_params(horizon)
    out, times, cpu_wall, others, attempts = measure(lambda: fn(p, alphas), repeats, attempts, cap_s)
    run_s = float(np.median(times))
    return dict(
        baseline=name,
        batch=batch,
        horizon_s=horizon,
        n_steps=p.n_steps,
        run_s=run_s,
        run_s_all=times,
        member_steps_per_s=batch * p.n_steps / run_s,
        cpu_per_wall=cpu_wall,
        others_cpus=others,
        member_steps_per_cpu_s=batch * p.n_steps / (run_s * cpu_wall) if cpu_wall > 0 else None,
        attempts=attempts,
    ), out


def equal_work_check_40s(n_numba=512, n_numpy=64, n_python=2, horizon=40.0, levels_at=(4.0, 10.0, 20.0)) -> dict:
    """quadjax float64 vs the three baselines over the paper's full horizon."""
    call, _, _, vals = make_runner("mit_hosm", "reduced", "float64", n_numba, horizon)
    ref = metrics_np(call())
    p = bl.paper_params(horizon)
    res = dict(horizon_s=horizon, xla_flags=os.environ.get("XLA_FLAGS", ""))
    res["numpy"] = compare(bl.run_numpy(p, vals[:n_numpy]), ref, n_numpy)
    # the per-member loop on the members the other baselines find hardest
    out_nb = bl.run_numba(p, vals)
    res["numba"] = compare(out_nb, ref)
    out_ne = bl.run_numba_explog(p, vals)  # quadjax's exp(p log x) powers
    res["numba_explog"] = compare(out_ne, ref)
    res["numba_explog_vs_numba"] = compare(out_ne, out_nb)
    worst = np.argsort(
        np.max([rel_err(out_nb[k], ref[k]).reshape(n_numba, -1).max(axis=1) for k in bl.METRIC_NAMES], axis=0)
    )[-n_python:]
    out_py = bl.run_python(p, vals[worst])
    res["python"] = compare(out_py, {k: ref[k][worst] for k in bl.METRIC_NAMES})
    res["python"]["member_indices"] = worst.tolist()
    res["python_vs_numba"] = compare(out_py, {k: out_nb[k][worst] for k in bl.METRIC_NAMES})
    # where does it hold?  (cheap: numba only)
    levels = {}
    for h in levels_at:
        c2, _, _, _ = make_runner("mit_hosm", "reduced", "float64", n_numba, h)
        levels[str(h)] = compare(bl.run_numba(bl.paper_params(h), vals), metrics_np(c2()))["max_rel"]
    levels[str(horizon)] = res["numba"]["max_rel"]
    res["numba_max_rel_by_horizon"] = levels
    return res


def f32_check_40s(n=512, horizon=40.0) -> dict:
    c64, _, _, _ = make_runner("mit_hosm", "reduced", "float64", n, horizon)
    c32, _, _, _ = make_runner("mit_hosm", "reduced", "float32", n, horizon)
    r = compare(metrics_np(c32()), metrics_np(c64()))
    r["horizon_s"] = horizon
    r["within_1pct"] = bool(r["max_rel"] <= 0.01)
    return r


def goal_rounds(bq: int, horizon: float, rounds: int, py_members: int, py_horizon: float, cap_s: float) -> dict:
    """The goal contenders timed in interleaved rounds (A B C ... A B C ...).

    On a shared machine the load from other processes changes from minute to minute;
    timing every contender once per round, after waiting (at most ``cap_s``) for a quiet
    moment, gives each the same conditions, and the ratios are medians of per-round
    ratios.  Each round also records the other processes' CPU use.
    """
    p = bl.paper_params(horizon)
    _, vals = member_values("mit_hosm", bq)
    pick = np.linspace(0, bq - 1, py_members).astype(int)
    p_py = bl.paper_params(py_horizon)
    t0 = time.perf_counter()
    bl.numba_compile()
    numba_compile_s = time.perf_counter() - t0
    cont = {}
    for key, (model, dt, b, h) in {
        "quadjax_f64": ("reduced", "float64", bq, horizon),
        "quadjax_f32": ("reduced", "float32", bq, horizon),
        "quadjax_full_f32": ("full", "float32", bq, horizon),
        "quadjax_f64_b64": ("reduced", "float64", SMALL_BATCH, SMALL_HORIZON),
    }.items():
        call, comp, n_steps, _ = make_runner("mit_hosm", model, dt, b, h)
        t1 = time.perf_counter()
        call()
        cont[key] = dict(
            fn=call,
            member_steps=b * n_steps,
            compile_s=comp,
            first_run_s=time.perf_counter() - t1,
            model=model,
            dtype=dt,
            batch=b,
        )
    cont["numba"] = dict(fn=lambda: bl.run_numba(p, vals), member_steps=bq * p.n_steps, compile_s=numba_compile_s)
    cont["numba_explog"] = dict(
        fn=lambda: bl.run_numba_explog(p, vals), member_steps=bq * p.n_steps, compile_s=numba_compile_s
    )
    cont["numba_cbrt"] = dict(
        fn=lambda: bl.run_numba_cbrt(p, vals), member_steps=bq * p.n_steps, compile_s=numba_compile_s
    )
    cont["numpy"] = dict(fn=lambda: bl.run_numpy(p, vals), member_steps=bq * p.n_steps)
    p64, (_, vals64) = bl.paper_params(SMALL_HORIZON), member_values("mit_hosm", SMALL_BATCH)
    cont["numpy_b64"] = dict(fn=lambda: bl.run_numpy(p64, vals64), member_steps=SMALL_BATCH * p64.n_steps)
    cont["python"] = dict(fn=lambda: bl.run_python(p_py, vals[pick]), member_steps=py_members * p_py.n_steps)
    outs = {k: c["fn"]() for k, c in cont.items()}  # warm-up (and the outputs for the checks)
    per_round = []
    for r in range(rounds):
        settle(cap_s)
        row = {}
        for k, c in cont.items():
            b0, c0, t1 = machine_busy_seconds(), cpu_seconds(), time.perf_counter()
            outs[k] = c["fn"]()
            if k.startswith("quadjax"):
                import jax

                jax.block_until_ready(outs[k])
            w = time.perf_counter() - t1
            cpu = cpu_seconds() - c0
            others = (machine_busy_seconds() - b0 - cpu) / w if w >= 0.5 else others_load(0.3)
            row[k] = dict(
                run_s=w,
                rate=c["member_steps"] / w,
                cpu_per_wall=cpu / w,
                others_cpus=float(min(max(others, 0.0), os.cpu_count() or 1)),
            )
        best = max(("numba", "numba_explog", "numba_cbrt"), key=lambda k: row[k]["rate"])
        row["numba_best"] = dict(row[best], kernel=best)  # the faster numba kernel of this round
        per_round.append(row)
        log(
            f"  round {r + 1}/{rounds}: "
            + ", ".join(f"{k} {v['rate'] / 1e6:.2f} M (others {v['others_cpus']:.1f})" for k, v in row.items())
        )
    summary = {}
    cont["numba_best"] = dict(member_steps=bq * p.n_steps, compile_s=numba_compile_s)
    for k, c in cont.items():
        rates = [row[k]["rate"] for row in per_round]
        summary[k] = dict(
            median_rate=float(np.median(rates)),
            rates=rates,
            run_s_all=[row[k]["run_s"] for row in per_round],
            cpu_per_wall=float(np.median([row[k]["cpu_per_wall"] for row in per_round])),
            others_cpus=float(np.median([row[k]["others_cpus"] for row in per_round])),
            member_steps=c["member_steps"],
            compile_s=c.get("compile_s"),
            first_run_s=c.get("first_run_s"),
        )
    ratios = {}
    for num, den in (
        ("quadjax_f64", "numba_best"),
        ("quadjax_f32", "numba_best"),
        ("quadjax_f64", "numba"),
        ("quadjax_f64", "numba_explog"),
        ("quadjax_f64", "numba_cbrt"),
        ("quadjax_f64", "numpy"),
        ("quadjax_f32", "numpy"),
        ("quadjax_f64", "python"),
        ("quadjax_f32", "python"),
        ("quadjax_f64_b64", "numpy_b64"),
    ):
        rr = [row[num]["rate"] / row[den]["rate"] for row in per_round]
        ratios[f"{num}/{den}"] = dict(median=float(np.median(rr)), min=float(min(rr)), max=float(max(rr)), per_round=rr)
    for row in per_round:
        for v in row.values():
            OTHERS["max"] = max(OTHERS["max"], v["others_cpus"])
    outs.pop("numba_best", None)
    outs["quadjax_f64_b64_vs_numpy_b64"] = compare(metrics_np(outs["quadjax_f64_b64"]), outs["numpy_b64"])
    return dict(
        batch=bq,
        horizon_s=horizon,
        python_members=pick.tolist(),
        python_horizon_s=py_horizon,
        small_batch=SMALL_BATCH,
        small_horizon_s=SMALL_HORIZON,
        devices=_jax()[2].parallel.device_count(),
        rounds=per_round,
        summary=summary,
        ratios=ratios,
        outs=outs,
        numba_explog_vs_numba=compare(outs["numba_explog"], outs["numba"]),
        numba_cbrt_vs_numba=compare(outs["numba_cbrt"], outs["numba"]),
        quadjax_f64_vs_numba_cbrt=compare(metrics_np(outs["quadjax_f64"]), outs["numba_cbrt"]),
    )


def compile_and_paper_run(bq: int, horizon: float, repeats: int = 7) -> dict:
    """Two goal cells outside the rounds: ``lower().compile()`` of the batch-``bq``
    default-path program for every mechanism (float32 and float64, reduced model), and the
    40 s paper run at batch 1 after compile (``qj.simulate(qj.paper())``, with and without
    its logs), median of ``repeats`` calls; each records the other processes' load."""
    jax, jnp, qj = _jax()
    comp = []
    for mech in MECHANISMS:
        for dt in DTYPES:
            settle(30.0)
            b0, c0, t0 = machine_busy_seconds(), cpu_seconds(), time.perf_counter()
            _, cs, _, _ = make_runner(mech, "reduced", dt, bq, horizon)
            w = time.perf_counter() - t0
            others = (machine_busy_seconds() - b0 - (cpu_seconds() - c0)) / w if w >= 0.5 else others_load(0.3)
            comp.append(dict(mechanism=mech, dtype=dt, batch=bq, compile_s=cs, others_cpus=max(0.0, others)))
            log(f"  compile {mech:12s} {dt}: {cs:.2f} s (others {others:.2f})")
    runs = []
    cfg = qj.paper()
    for dt in DTYPES:
        for lg in (True, False):
            t0 = time.perf_counter()
            jax.block_until_ready(qj.simulate(cfg, log=lg, dtype=dt))
            first = time.perf_counter() - t0
            settle(30.0)
            out, times, cpu_wall, others = timed(
                lambda lg=lg, dt=dt: jax.block_until_ready(qj.simulate(cfg, log=lg, dtype=dt)), repeats
            )
            runs.append(
                dict(
                    dtype=dt,
                    log=lg,
                    horizon_s=float(cfg.sim.duration),
                    first_call_s=first,
                    run_s=float(np.median(times)),
                    run_s_all=times,
                    others_cpus=others,
                )
            )
            log(f"  paper run 40 s, batch 1, {dt}, log={lg}: {np.median(times) * 1e3:.1f} ms (others {others:.2f})")
    return dict(compile=comp, paper_run=runs)


# -------------------------------------------------------------------- subprocesses


def run_worker(task: str, env_extra: dict | None = None, args=(), timeout=1800) -> dict:
    env = dict(os.environ)
    env.update(env_extra or {})
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", task, *map(str, args)]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        return dict(error=f"worker {task} failed (rc {p.returncode}): {p.stderr[-2000:]}", wall_s=wall)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    res = json.loads(lines[-1])
    res["wall_s"] = wall
    return res


def worker_memory(members: int, chunk: int, horizon: float, mode: str) -> dict:
    """Peak RSS of a sweep over ``members`` members (fresh process)."""
    jax, jnp, qj = _jax()
    rss_import = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2
    cfg = quadjax_config("mit_hosm", "reduced", horizon)
    vals = np.geomspace(10**-3.5, 10**-1.5, members)
    used = mode
    t0 = time.perf_counter()
    n_ok = None
    note = ""
    if mode == "sweep":
        if hasattr(qj, "sweep") and hasattr(qj, "SweepSpec") and hasattr(qj, "SweepParam"):
            try:
                spec = qj.SweepSpec(
                    params=(qj.SweepParam("mechanism.alpha_p", values=tuple(float(v) for v in vals)),),
                    design="grid",
                    mechanisms=("mit_hosm",),
                )
                res = qj.sweep(cfg, spec, None, chunk=chunk, dtype=jnp.float64, progress=False)
                st = res.column("status")
                n_ok = int(np.sum(st == "ok"))
                used = "quadjax.sweep"
            except Exception as exc:  # the API is young: fall back and say why
                note = f"quadjax.sweep failed ({type(exc).__name__}: {exc}); chunked by hand"
                mode = "chunks"
        else:
            note = "quadjax.sweep not available; chunked by hand"
            mode = "chunks"
    if mode == "chunks":
        used = "python loop over fixed-size chunks of jit(vmap)"
        fn = jax.jit(
            jax.vmap(lambda a: qj.simulate(cfg.set("mechanism.alpha_p", a), log=False, dtype=jnp.float64).metrics)
        )
        l2 = []
        for lo in range(0, members, chunk):
            blk = vals[lo : lo + chunk]
            if blk.size < chunk:  # same compiled shape: pad
                blk = np.concatenate([blk, np.repeat(blk[:1], chunk - blk.size)])
            l2.append(np.asarray(fn(jnp.asarray(blk)).l2_e))
        n_ok = int(np.sum(np.all(np.isfinite(np.concatenate(l2)[:members]), axis=1)))
    elif mode == "unchunked":
        used = "one jit(vmap) over all members"
        fn = jax.jit(
            jax.vmap(lambda a: qj.simulate(cfg.set("mechanism.alpha_p", a), log=False, dtype=jnp.float64).metrics)
        )
        out = fn(jnp.asarray(vals))
        n_ok = int(np.sum(np.all(np.isfinite(np.asarray(out.l2_e)), axis=1)))
    wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2  # KiB -> GiB
    return dict(
        members=members,
        chunk=chunk if mode != "unchunked" else members,
        horizon_s=horizon,
        dtype="float64",
        method=used,
        note=note,
        peak_rss_gib=peak,
        rss_after_import_gib=rss_import,
        run_s=wall,
        members_ok=n_ok,
        member_steps_per_s=members * round(horizon / 1e-3) / wall,
    )


def worker_sharded(batches, repeats=REPEATS) -> dict:
    jax, jnp, qj = _jax()
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    devs = jax.devices()
    mesh = Mesh(np.asarray(devs), ("batch",))
    sh = NamedSharding(mesh, PartitionSpec("batch"))
    rows = []
    for b in batches:
        h = PLAN.get(b, 0.2)
        for dt in DTYPES:
            r1, _, _ = bench_cell("mit_hosm", "reduced", dt, b, h, repeats, sharding=sh)
            r1["variant"] = f"sharded over {len(devs)} CPU devices"
            r0, _, _ = bench_cell("mit_hosm", "reduced", dt, b, h, repeats)
            r0["variant"] = "one device (of the 2 forced host devices)"
            rows += [r1, r0]
    return dict(devices=[str(d) for d in devs], xla_flags=os.environ.get("XLA_FLAGS", ""), rows=rows)


def worker_single_core(batch, repeats=REPEATS) -> dict:
    """Everything pinned to CPU 0 (affinity set before jax and numba start)."""
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    import numba

    numba.set_num_threads(1)
    h = PLAN.get(batch, 0.2)
    rows = []
    for dt in DTYPES:
        r, _, _ = bench_cell("mit_hosm", "reduced", dt, batch, h, repeats)
        rows.append(r)
    _, vals = member_values("mit_hosm", batch)
    bl.numba_compile()
    rb, _ = bench_baseline("numba", batch, h, vals, repeats)
    rb["numba_threads"] = numba.get_num_threads()
    return dict(affinity=sorted(os.sched_getaffinity(0)), rows=rows, numba=rb)


def worker_strict(n_numba, n_numpy, n_python, horizon) -> dict:
    bl.numba_compile()
    return equal_work_check_40s(int(n_numba), int(n_numpy), int(n_python), float(horizon), levels_at=())


# ------------------------------------------------------------------------ reporting


def environment() -> dict:
    jax, jnp, qj = _jax()
    import numba

    try:
        head = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(ROOT), "status", "--porcelain", "quadjax"], capture_output=True, text=True
        ).stdout.strip()
    except OSError:
        head, dirty = "", ""
    h = hashlib.sha256()
    for f in sorted((ROOT / "quadjax").glob("*.py")):
        h.update(f.name.encode() + f.read_bytes())
    cpu = ""
    try:
        cpu = next(ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return dict(
        date=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        host=platform.node(),
        cpu=cpu,
        os_cpu_count=os.cpu_count(),
        affinity=sorted(os.sched_getaffinity(0)),
        python=platform.python_version(),
        jax=jax.__version__,
        jaxlib=getattr(jax.lib, "__version__", jax.__version__),
        numpy=np.__version__,
        numba=numba.__version__,
        quadjax=qj.__version__,
        devices=[str(d) for d in jax.devices()],
        backend=jax.default_backend(),
        xla_flags=os.environ.get("XLA_FLAGS", ""),
        numba_threads=numba.get_num_threads(),
        git_head=head,
        quadjax_dirty=bool(dirty),
        quadjax_source_sha256=h.hexdigest()[:16],
    )


def fmt_rate(r):
    if r is None:
        return "—"
    if r >= 1e6:
        return f"{r / 1e6:.2f} M"
    return f"{r / 1e3:.1f} k"


def _gradient_goal() -> dict | None:
    """The gradient goal as ``benchmarks/gradients.py`` last measured it (its JSON)."""
    path = HERE / "results" / "gradients.json"
    try:
        g = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return next((x for x in g.get("goals", []) if x.get("id") == "gradient_cost"), None)


def goals(res: dict) -> list[dict]:
    """Issue 9's goals, from the interleaved goal rounds (``goal_rounds``: ratios are
    medians of per-round ratios), the float32 checks and ``compile_and_paper_run``.
    ``quiet``: the other processes' CPU use (median over the rounds of each contender
    involved) stayed at or below ``QUIET['threshold']``; only a quiet goal counts as met."""
    gr = res.get("goal_rounds", {})
    sm, rt = gr.get("summary", {}), gr.get("ratios", {})
    th = QUIET["threshold"]
    out = []

    def load(*keys):
        xs = [sm[k]["others_cpus"] for k in keys if k in sm]
        return max(xs) if xs else None

    def add(gid, text, target, unit, measured, ok, others, detail):
        quiet = others is not None and others <= th
        out.append(
            dict(
                id=gid,
                goal=text,
                target=target,
                unit=unit,
                measured=measured,
                met=bool(ok) and quiet,
                reached=bool(ok),
                quiet=quiet,
                others_cpus=others,
                detail=detail,
            )
        )

    def rate(k):
        return sm.get(k, {}).get("median_rate")

    def ratio(num, den):
        g = rt.get(f"{num}/{den}")
        return (g["median"], f" (per-round {g['min']:.2f}–{g['max']:.2f})") if g else (None, "")

    f32 = res["checks"].get("float32_vs_float64", {})
    f32_40 = res["checks"].get("float32_vs_float64_40s", {})
    worst = max([x.get("max_rel", math.inf) for x in (f32, f32_40) if x] or [math.inf])
    q32, nb = rate("quadjax_f32"), rate("numba_best")
    r, sp = ratio("quadjax_f32", "numba_best")
    ok = q32 is not None and r is not None and q32 >= 40e6 and r >= 4.5 and worst <= 1e-3
    add(
        "f32_rate",
        "float32 ≥ 40 M member-steps/s and ≥ 4.5× the faster numba kernel; every index within 1e-3 of float64",
        40e6,
        "rate",
        q32,
        ok,
        load("quadjax_f32", "numba_best"),
        f"{fmt_rate(q32)} member-steps/s, {r or float('nan'):.2f}× "
        f"numba ({fmt_rate(nb)}){sp}; float32 vs float64 max rel. "
        f"diff {f32.get('max_rel', float('nan')):.1e} (batch {f32.get('batch')}, {f32.get('horizon_s')} s)"
        + (
            f", {f32_40['max_rel']:.1e} over {f32_40['members']} members at {f32_40['horizon_s']:g} s" if f32_40 else ""
        ),
    )
    r, sp = ratio("quadjax_f64", "numba_best")
    add(
        "f64_vs_numba",
        "float64 ≥ 2× the faster numba kernel",
        2.0,
        "ratio",
        r,
        r is not None and r >= 2.0,
        load("quadjax_f64", "numba_best"),
        f"{fmt_rate(rate('quadjax_f64'))} vs {fmt_rate(nb)} member-steps/s{sp}",
    )
    r, sp = ratio("quadjax_f64", "numpy")
    add(
        "vs_numpy_4096",
        f"≥ 10× NumPy (float64) at batch {gr.get('batch')}",
        10.0,
        "ratio",
        r,
        r is not None and r >= 10.0,
        load("quadjax_f64", "numpy"),
        f"{fmt_rate(rate('quadjax_f64'))} vs {fmt_rate(rate('numpy'))}{sp}",
    )
    r, sp = ratio("quadjax_f64_b64", "numpy_b64")
    add(
        "vs_numpy_64",
        f"≥ 100× NumPy (float64) at batch {gr.get('small_batch')}",
        100.0,
        "ratio",
        r,
        r is not None and r >= 100.0,
        load("quadjax_f64_b64", "numpy_b64"),
        f"{fmt_rate(rate('quadjax_f64_b64'))} vs {fmt_rate(rate('numpy_b64'))} "
        f"({gr.get('small_horizon_s')} s horizon){sp}",
    )
    full = rate("quadjax_full_f32")
    add(
        "full_f32",
        "full model float32 ≥ 12 M member-steps/s",
        12e6,
        "rate",
        full,
        full is not None and full >= 12e6,
        load("quadjax_full_f32"),
        f"MIT-HOSM batch {gr.get('batch')}: {fmt_rate(full)}",
    )
    gg = _gradient_goal()
    if gg:
        add(
            "gradient_cost",
            gg["goal"],
            gg["target"],
            "ratio",
            gg["measured"],
            gg.get("reached", gg.get("met")),
            gg.get("others_cpus"),
            "from benchmarks/gradients.py (results/gradients.json): " + gg["detail"],
        )
    ex = res.get("goal_extras", {})
    comp = ex.get("compile", [])
    if comp:
        worst_c = max(comp, key=lambda c: c["compile_s"])
        add(
            "compile",
            "compile ≤ 2 s per mechanism",
            2.0,
            "s",
            worst_c["compile_s"],
            worst_c["compile_s"] <= 2.0,
            max(c["others_cpus"] for c in comp),
            f"slowest {worst_c['mechanism']} {worst_c['dtype']} (batch {worst_c['batch']}); all: "
            + ", ".join(f"{c['mechanism']}/{c['dtype'][-2:]} {c['compile_s']:.2f}" for c in comp),
        )
    runs = ex.get("paper_run", [])
    if runs:
        main_run = next(x for x in runs if x["log"] and x["dtype"] == "float64")
        add(
            "paper_run_b1",
            "a 40 s paper run at batch 1 ≤ 25 ms after compile",
            0.025,
            "s",
            main_run["run_s"],
            main_run["run_s"] <= 0.025,
            max(x["others_cpus"] for x in runs),
            "qj.simulate(qj.paper()) float64 with logs; all: "
            + ", ".join(f"{x['dtype']} log={x['log']} {x['run_s'] * 1e3:.1f} ms" for x in runs),
        )
    mem = res["extras"].get("memory", {}).get("chunked", {})
    pk = mem.get("peak_rss_gib")
    if pk is not None:
        add(
            "memory_100k",
            "100k-member sweep peak RSS < 2 GiB",
            2.0,
            "GiB",
            pk,
            pk < 2.0,
            0.0,
            f"{pk:.2f} GiB via {mem.get('method')} (chunk {mem.get('chunk')}, {mem.get('horizon_s')} s horizon)",
        )
    return out


def fmt_goal(g: dict, key: str) -> str:
    v, u = g[key], g["unit"]
    if v is None:
        return "—"
    if u == "rate":
        return fmt_rate(v)
    if u == "ratio":
        return f"{v:.2f}×"
    if u == "s":
        return f"{v * 1e3:.1f} ms" if v < 0.1 else f"{v:.2f} s"
    return f"{v:.2f} {u}"


def met_label(g: dict) -> str:
    if g["met"]:
        return "yes"
    if not g["quiet"]:
        return ("reached, but " if g["reached"] else "**NO**; ") + "machine loaded (not counted)"
    return "**NO**"


def markdown(res: dict) -> str:
    env, qrows = res["env"], res["quadjax"]
    batches = sorted({r["batch"] for r in qrows})
    L = []
    L.append(
        f"Run {env['date']} on {env['cpu']} ({env['os_cpu_count']} CPUs), JAX {env['jax']}, "
        f"numba {env['numba']} ({env['numba_threads']} threads), NumPy {env['numpy']}, quadjax "
        f"{env['quadjax']} at {env['git_head'][:10]}{' + uncommitted changes' if env['quadjax_dirty'] else ''}; "
        f"wall time {res['wall_time_s'] / 60:.1f} min{' (QUICK run)' if res['quick'] else ''}."
    )
    L.append("")
    L.append(
        "Horizon per batch (throughput is per member-step): "
        + ", ".join(f"{b}: {h:g} s" for b, h in res["plan"]["horizon_s"].items())
        + f"; median of {res['plan']['repeats']} runs after a warm-up."
    )
    L.append("")
    ml = res.get("machine_load", {})
    if ml.get("busy_cells"):
        L.append(
            f"**Shared machine:** other processes used up to {ml['others_cpus_max_in_timed_calls']:.2f} CPUs during "
            f"some timed calls ({len(ml['busy_cells'])} cells above {ml['threshold_cpus']} CPUs, after waiting "
            f"{ml['waited_for_quiet_s']:.0f} s for quiet); those cells are pessimistic: "
            + "; ".join(ml["busy_cells"][:12])
            + ("; ..." if len(ml["busy_cells"]) > 12 else "")
            + "."
        )
    else:
        L.append(
            f"Other processes stayed below {ml.get('threshold_cpus', 0.15)} CPUs during every timed call "
            f"(max {ml.get('others_cpus_max_in_timed_calls', float('nan')):.2f})."
        )
    L.append("")
    L.append("### Goals (batch 4096, paper preset, reduced model, MIT-HOSM, one run)")
    L.append("")
    L.append("| goal | target | measured | met | others' CPU | detail |")
    L.append("|---|---|---|---|---|---|")
    for g in res["goals"]:
        oth = "—" if g["others_cpus"] is None else f"{g['others_cpus']:.2f}"
        L.append(
            f"| {g['goal']} | {fmt_goal(g, 'target')} | {fmt_goal(g, 'measured')} "
            f"| {met_label(g)} | {oth} | {g['detail']} |"
        )
    L.append("")
    L.append("### quadjax, member-steps per second")
    L.append("")
    L.append(
        "| model | mechanism | dtype | "
        + " | ".join(f"B={b}" for b in batches)
        + f" | compile (B={GOAL_BATCH if GOAL_BATCH in batches else batches[-1]}) |"
    )
    L.append("|---|---|---|" + "---|" * len(batches) + "---|")
    cb = GOAL_BATCH if GOAL_BATCH in batches else batches[-1]
    for model in MODELS:
        for mech in MECHANISMS:
            for dt in DTYPES:
                cells, comp = [], "—"
                for b in batches:
                    r = next(
                        (
                            x
                            for x in qrows
                            if (x["model"], x["mechanism"], x["dtype"], x["batch"]) == (model, mech, dt, b)
                        ),
                        None,
                    )
                    cells.append(fmt_rate(r["member_steps_per_s"]) if r else "—")
                    if r and b == cb:
                        comp = f"{r['compile_s']:.1f} s"
                L.append(f"| {model} | {mech} | {dt} | " + " | ".join(cells) + f" | {comp} |")
    L.append("")
    L.append("### Baselines (reduced model, MIT-HOSM, float64), member-steps per second")
    L.append("")
    bb = sorted({r["batch"] for r in res["baselines"] if r["baseline"] != "python"})
    L.append("| baseline | " + " | ".join(f"B={b}" for b in bb) + " | same L2 as quadjax (max rel. diff) |")
    L.append("|---|" + "---|" * len(bb) + "---|")
    for name in ("numba", "numba_explog", "numpy"):
        cells, worst = [], 0.0
        for b in bb:
            r = next((x for x in res["baselines"] if x["baseline"] == name and x["batch"] == b), None)
            cells.append(fmt_rate(r["member_steps_per_s"]) if r else "—")
            if r and "check" in r:
                worst = max(worst, r["check"]["max_rel"])
        L.append(f"| {name} | " + " | ".join(cells) + f" | {worst:.1e} |")
    pr = next((x for x in res["baselines"] if x["baseline"] == "python"), None)
    if pr:
        L.append(
            f"| python (per member; {pr['batch']} members, {pr['horizon_s']:g} s) | "
            + " | ".join(fmt_rate(pr["member_steps_per_s"]) if i == 0 else "" for i in range(len(bb)))
            + f" | {pr.get('check', {}).get('max_rel', float('nan')):.1e} |"
        )
    L.append("")
    ch = res["checks"]
    d40, s40 = ch.get("equal_work_40s", {}), ch.get("equal_work_40s_strict", {})
    if d40:
        L.append("### Equal work: L2 indices against quadjax float64 at the full 40 s horizon")
        L.append("")
        L.append("| XLA flags | numba | NumPy | per-member Python |")
        L.append("|---|---|---|---|")
        for lbl, d in (("default", d40), (f"`{STRICT_XLA_FLAGS}`", s40)):
            if d and "numba" in d:
                L.append(
                    f"| {lbl} | "
                    + " | ".join(
                        f"max {d[k]['max_rel']:.1e} ({d[k]['members_over_1e9']}/{d[k]['members']} members > 1e-9)"
                        for k in ("numba", "numpy", "python")
                    )
                    + " |"
                )
        lv = d40.get("numba_max_rel_by_horizon", {})
        if lv:
            L.append("")
            L.append(
                "numba vs quadjax at default flags, max rel. diff by horizon: "
                + ", ".join(f"{h} s: {v:.1e}" for h, v in lv.items())
                + "."
            )
        L.append("")
    ex = res["extras"]
    L.append("### Extras")
    L.append("")
    L.append(
        f"* XLA threads: quadjax's CPU-time/wall-time ratio at B={cb} (reduced, MIT-HOSM) is "
        + ", ".join(
            f"{r['dtype']} {r['cpu_per_wall']:.2f}"
            for r in qrows
            if r["batch"] == cb and r["model"] == "reduced" and r["mechanism"] == "mit_hosm"
        )
        + "; numba's is "
        + ", ".join(
            f"{r['cpu_per_wall']:.2f}" for r in res["baselines"] if r["baseline"] == "numba" and r["batch"] == cb
        )
        + f" ({env['numba_threads']} threads)."
    )
    sc = ex.get("single_core", {})
    if "rows" in sc:
        L.append(
            "* One core (affinity pinned, numba 1 thread), B="
            + str(sc["rows"][0]["batch"])
            + ": "
            + ", ".join(f"quadjax {r['dtype']} {fmt_rate(r['member_steps_per_s'])}" for r in sc["rows"])
            + f", numba {fmt_rate(sc['numba']['member_steps_per_s'])} member-steps/s."
        )
    sh = ex.get("sharded", {})
    if "rows" in sh:
        for r in sh["rows"]:
            L.append(
                f"* `--xla_force_host_platform_device_count=2`, {r['variant']}, {r['dtype']}, B={r['batch']}: "
                f"{fmt_rate(r['member_steps_per_s'])} member-steps/s (cpu/wall {r['cpu_per_wall']:.2f})."
            )
    elif sh:
        L.append(f"* sharded run failed: {sh.get('error', '')[:300]}")
    mem = ex.get("memory", {})
    for k, m in mem.items():
        if "peak_rss_gib" in m:
            L.append(
                f"* Memory ({k}): {m['members']} members, {m['method']}, chunk {m['chunk']}, "
                f"{m['horizon_s']:g} s horizon: peak RSS {m['peak_rss_gib']:.2f} GiB "
                f"({m['rss_after_import_gib']:.2f} GiB after importing quadjax); {m['run_s']:.0f} s. {m['note']}"
            )
        elif m:
            L.append(f"* Memory ({k}) failed: {m.get('error', '')[:300]}")
    return "\n".join(L) + "\n"


def goals_markdown(res: dict) -> str:
    """The goals table and the per-round rates of a ``--goals-only`` run."""
    env, gr = res["env"], res["goal_rounds"]
    L = [
        f"Goals-only run {env['date']} (quadjax at {env['git_head'][:10]}"
        f"{' + uncommitted changes' if env['quadjax_dirty'] else ''}), batch {gr['batch']}, {gr['horizon_s']:g} s, "
        f"{len(gr['rounds'])} interleaved rounds; wall time {res['wall_time_s'] / 60:.1f} min.",
        "",
    ]
    L += ["| goal | target | measured | met | others' CPU | detail |", "|---|---|---|---|---|---|"]
    for g in res["goals"]:
        oth = "—" if g["others_cpus"] is None else f"{g['others_cpus']:.2f}"
        L.append(
            f"| {g['goal']} | {fmt_goal(g, 'target')} | {fmt_goal(g, 'measured')} "
            f"| {met_label(g)} | {oth} | {g['detail']} |"
        )
    names = list(gr["summary"])
    L += ["", "| round | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for i, rd in enumerate(gr["rounds"]):
        L.append(
            f"| {i + 1} | "
            + " | ".join(f"{fmt_rate(rd[k]['rate'])} (others {rd[k]['others_cpus']:.1f})" for k in names)
            + " |"
        )
    L.append("")
    L.append("Rates in member-steps/s; *others* is the CPU load of other processes during that call (2 = both CPUs).")
    return "\n".join(L) + "\n"


def update_readme(table: str, start: str = "<!-- results:start -->", end: str = "<!-- results:end -->") -> None:
    path = HERE / "README.md"
    text = path.read_text() if path.exists() else f"# Benchmarks\n\n{start}\n{end}\n"
    if start not in text:
        text += f"\n{start}\n{end}\n"
    a, b = text.index(start) + len(start), text.index(end)
    path.write_text(text[:a] + "\n" + table + text[b:])


def plot(res: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 5), sharey=True)
    colors = dict(zip(MECHANISMS, ("C0", "C1", "C2", "C3")))
    for ax, model in zip(axes, MODELS):
        for mech in MECHANISMS:
            for dt, ls in (("float32", "-"), ("float64", "--")):
                rows = sorted(
                    (r for r in res["quadjax"] if (r["model"], r["mechanism"], r["dtype"]) == (model, mech, dt)),
                    key=lambda r: r["batch"],
                )
                ax.plot(
                    [r["batch"] for r in rows],
                    [r["member_steps_per_s"] for r in rows],
                    ls,
                    marker="o",
                    color=colors[mech],
                    label=f"quadjax {mech} {dt}",
                    ms=4,
                )
        if model == "reduced":
            for name, c in (("numba", "k"), ("numpy", "0.5")):
                rows = sorted((r for r in res["baselines"] if r["baseline"] == name), key=lambda r: r["batch"])
                ax.plot(
                    [r["batch"] for r in rows],
                    [r["member_steps_per_s"] for r in rows],
                    ":",
                    marker="s",
                    color=c,
                    label=f"{name} (float64, MIT-HOSM)",
                    ms=4,
                )
            py = next((r for r in res["baselines"] if r["baseline"] == "python"), None)
            if py:
                ax.axhline(py["member_steps_per_s"], color="0.3", lw=1, ls="-.", label="per-member Python loop")
        if model == "full":
            ax.axhline(2.5e6, color="r", lw=0.8, ls=":", label="goal: 2.5 M (float32)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("batch (members)")
        ax.set_title(f"{model} model")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6, ncol=2)
    axes[0].set_ylabel("member-steps per second")
    env = res["env"]
    fig.suptitle(
        f"quadjax throughput — {env['cpu']}, {env['os_cpu_count']} CPUs, JAX {env['jax']}"
        f"{' (quick)' if res['quick'] else ''}",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ------------------------------------------------------------------------------ main


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: small batches, short horizons")
    ap.add_argument("--out", default=str(HERE / "results"), help="results directory")
    ap.add_argument("--no-readme", action="store_true", help="do not rewrite benchmarks/README.md")
    ap.add_argument("--skip-extras", action="store_true", help="skip the subprocess extras")
    ap.add_argument(
        "--goals-only",
        action="store_true",
        help="only the interleaved goal rounds at batch 4096 (writes <stem>_goals.json)",
    )
    ap.add_argument(
        "--wait-quiet",
        type=float,
        default=None,
        help="seconds the run may wait in total for other processes to go quiet before timed "
        "cells (default 900, quick 0)",
    )
    ap.add_argument(
        "--devices",
        type=int,
        default=None,
        help="CPU devices for quadjax's default path (default: one per core, as the command line)",
    )
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("worker_args", nargs="*", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)

    QUIET["budget_s"] = float(os.environ.get("QJ_BENCH_WAIT", "0"))
    if args.worker:
        w = args.worker
        a = args.worker_args
        if w == "memory":
            r = worker_memory(int(a[0]), int(a[1]), float(a[2]), a[3])
        elif w == "sharded":
            r = worker_sharded([int(x) for x in a[0].split(",")], int(a[1]))
        elif w == "single_core":
            r = worker_single_core(int(a[0]), int(a[1]))
        elif w == "strict":
            r = worker_strict(*a)
        else:
            raise SystemExit(f"unknown worker {w}")
        r["others_cpus_max"] = OTHERS.get("kept_max", 0.0)
        print(json.dumps(r))
        return 0

    import quadjax as qj

    qj.parallel.use_all_cores(args.devices)  # before JAX starts: the default path of the command line and the sweep
    DEFAULT_PATH["on"] = True
    t_start = time.perf_counter()
    quick = args.quick
    QUIET["budget_s"] = args.wait_quiet if args.wait_quiet is not None else (0.0 if quick else 900.0)
    os.environ["QJ_BENCH_WAIT"] = str(QUIET["budget_s"] / 4)  # each worker may wait too
    plan = QUICK_PLAN if quick else PLAN
    repeats = REPEATS
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = "throughput_quick" if quick else "throughput"

    env = environment()
    log("quadjax throughput benchmark" + (" (QUICK)" if quick else ""))
    for k in (
        "cpu",
        "os_cpu_count",
        "affinity",
        "jax",
        "jaxlib",
        "numpy",
        "numba",
        "numba_threads",
        "devices",
        "xla_flags",
        "git_head",
        "quadjax_dirty",
    ):
        log(f"  {k}: {env[k]}")
    log(f"  batches/horizons: {plan}; repeats {repeats} after a warm-up; dtypes {DTYPES}")
    p = bl.paper_params()
    bad = check_params_match(p)
    log(f"  baseline parameters match quadjax's paper preset: {not bad} {bad or ''}")

    res = dict(
        quick=quick,
        env=env,
        plan=dict(
            horizon_s={str(b): h for b, h in plan.items()},
            repeats=repeats,
            note="throughput is per member-step; the big batches use short "
            "horizons (the full 40 s is used only for the equal-work "
            "checks); compile_s is lower+compile, first_run_s the first "
            "call of the compiled program, run_s the median of the repeats",
            sweep_keys={m: list(v) for m, v in SWEEP_KEYS.items()},
        ),
        baseline_params_mismatch=bad,
        quadjax=[],
        baselines=[],
        checks={},
        extras={},
    )

    bq = GOAL_BATCH if GOAL_BATCH in plan else max(plan)
    ref64, ref32, qcells, bcells = {}, {}, {}, {}

    def q_cell(model, mech, dt, b, cap):
        if (model, mech, dt, b) in qcells:
            return
        row, m, _ = bench_cell(mech, model, dt, b, plan[b], repeats, cap_s=cap, attempts=5 if cap > 60 else 2)
        qcells[(model, mech, dt, b)] = row
        if model == "reduced" and mech == "mit_hosm":
            (ref64 if dt == "float64" else ref32)[b] = m
        log(
            f"quadjax {model:7s} {mech:12s} {dt} B={b:<5d} T={plan[b]:g}s  compile {row['compile_s']:5.2f}s  "
            f"run {row['run_s']:7.3f}s  {row['member_steps_per_s'] / 1e6:7.3f} M member-steps/s  "
            f"cpu/wall {row['cpu_per_wall']:.2f}  others {row['others_cpus']:.2f}"
        )

    numba_compile = {}

    def b_cell(name, b, cap):
        if (name, b) in bcells:
            return
        if name.startswith("numba") and not numba_compile:
            t0 = time.perf_counter()
            nb = bl.numba_compile()
            numba_compile["s"] = time.perf_counter() - t0
            log(f"numba compile {numba_compile['s']:.2f}s, {nb.get_num_threads()} threads")
        _, vals = member_values("mit_hosm", b)
        row, out = bench_baseline(name, b, plan[b], vals, repeats, cap_s=cap, attempts=5 if cap > 60 else 2)
        row["check"] = compare(out, ref64[b])
        if name.startswith("numba"):
            row["compile_s"] = numba_compile["s"]
        bcells[(name, b)] = row
        log(
            f"{name:6s} B={b:<5d} T={plan[b]:g}s  run {row['run_s']:7.3f}s  {row['member_steps_per_s'] / 1e6:7.3f} M "
            f"member-steps/s  max rel. diff vs quadjax {row['check']['max_rel']:.1e}  others {row['others_cpus']:.2f}"
        )

    def python_cell(cap):
        # a few members on a short horizon, reported per member-step
        nb_py, h_py = (4, 2.0) if not quick else (2, 0.2)
        _, vals = member_values("mit_hosm", bq)
        call, _, _, _ = make_runner("mit_hosm", "reduced", "float64", bq, h_py)
        ref_py = metrics_np(call())
        pick = np.linspace(0, bq - 1, nb_py).astype(int)
        row, out = bench_baseline("python", nb_py, h_py, vals[pick], repeats, cap_s=cap, attempts=5 if cap > 60 else 2)
        row["check"] = compare(out, {k: ref_py[k][pick] for k in bl.METRIC_NAMES})
        row["note"] = f"members {pick.tolist()} of the batch-{bq} sweep; rate per member-step"
        bcells[("python", nb_py)] = row
        log(
            f"python {nb_py} members T={h_py:g}s  run {row['run_s']:.3f}s  {row['member_steps_per_s'] / 1e3:.1f} k "
            f"member-steps/s  max rel. diff {row['check']['max_rel']:.1e}  others {row['others_cpus']:.2f}"
        )

    def finish_goals_only():
        res["goal_batch"] = bq
        res["quadjax"] = list(qcells.values())
        res["baselines"] = list(bcells.values())
        f = dict(batch=bq, horizon_s=plan[bq], **compare(ref32[bq], ref64[bq]))
        f["within_1pct"] = f["max_rel"] <= 0.01
        res["checks"]["float32_vs_float64"] = f
        res["wall_time_s"] = time.perf_counter() - t_start
        res["goals"] = [g for g in goals(res) if g["id"] != "memory_100k"]
        for g in res["goals"]:
            log(f"goal {g['id']:14s} {met_label(g)}: measured {fmt_goal(g, 'measured')}  ({g['detail']})")
        jp = out_dir / f"{stem}_goals.json"
        write_json(jp, res)
        md = goals_markdown(res)
        (out_dir / f"{stem}_goals.md").write_text(md)
        if not quick and not args.no_readme:
            update_readme(md, "<!-- goals:start -->", "<!-- goals:end -->")
        log(f"wrote {jp}")
        return 0

    def goal_phase(label):
        """Interleaved goal rounds; installs their medians as the goal cells."""
        n_rounds = 2 if quick else 5
        py_m, py_h = (2, 0.2) if quick else (4, 2.0)
        log(f"-- goal contenders{label} (batch {bq}, {plan[bq]:g} s), {n_rounds} interleaved rounds")
        gr = goal_rounds(bq, plan[bq], n_rounds, py_m, py_h, cap_s=60.0)
        outs = gr.pop("outs")
        log("-- compile per mechanism and the 40 s paper run at batch 1")
        res["goal_extras"] = compile_and_paper_run(bq, plan[bq], 3 if quick else 7)
        res["checks"]["float32_vs_float64_40s"] = f32_check_40s(64 if quick else 512, 4.0 if quick else 40.0)
        log(
            f"  float32 vs float64 at {res['checks']['float32_vs_float64_40s']['horizon_s']:g} s: "
            f"max rel. diff {res['checks']['float32_vs_float64_40s']['max_rel']:.2e}"
        )
        res.setdefault("goal_rounds_all", []).append(gr)
        res["goal_rounds"] = gr
        ref64[bq], ref32[bq] = metrics_np(outs["quadjax_f64"]), metrics_np(outs["quadjax_f32"])
        numba_compile["s"] = gr["summary"]["numba"]["compile_s"]
        for key, (model, dt) in {
            "quadjax_f64": ("reduced", "float64"),
            "quadjax_f32": ("reduced", "float32"),
            "quadjax_full_f32": ("full", "float32"),
        }.items():
            sm = gr["summary"][key]
            n_steps = sm["member_steps"] // bq
            qcells[(model, "mit_hosm", dt, bq)] = dict(
                mechanism="mit_hosm",
                model=model,
                dtype=dt,
                batch=bq,
                horizon_s=plan[bq],
                n_steps=n_steps,
                sweep_key=SWEEP_KEYS["mit_hosm"][0],
                compile_s=sm["compile_s"],
                first_run_s=sm["first_run_s"],
                run_s=float(np.median(sm["run_s_all"])),
                run_s_all=sm["run_s_all"],
                member_steps_per_s=sm["median_rate"],
                member_steps_per_cpu_s=sm["median_rate"] / sm["cpu_per_wall"] if sm["cpu_per_wall"] > 0 else None,
                cpu_per_wall=sm["cpu_per_wall"],
                others_cpus=sm["others_cpus"],
                attempts=n_rounds,
                method="interleaved goal rounds (median)",
            )
        for name in ("numba", "numba_explog", "numba_cbrt", "numpy"):
            sm = gr["summary"][name]
            bcells[(name, bq)] = dict(
                baseline=name,
                batch=bq,
                horizon_s=plan[bq],
                n_steps=sm["member_steps"] // bq,
                run_s=float(np.median(sm["run_s_all"])),
                run_s_all=sm["run_s_all"],
                member_steps_per_s=sm["median_rate"],
                cpu_per_wall=sm["cpu_per_wall"],
                others_cpus=sm["others_cpus"],
                member_steps_per_cpu_s=sm["median_rate"] / sm["cpu_per_wall"] if sm["cpu_per_wall"] > 0 else None,
                attempts=n_rounds,
                method="interleaved goal rounds (median)",
                check=compare(outs[name], ref64[bq]),
            )
            if name.startswith("numba"):
                bcells[(name, bq)]["compile_s"] = numba_compile["s"]
        sm = gr["summary"]["python"]
        call, _, _, _ = make_runner("mit_hosm", "reduced", "float64", bq, py_h)
        ref_py = metrics_np(call())
        pick = np.asarray(gr["python_members"])
        bcells[("python", py_m)] = dict(
            baseline="python",
            batch=py_m,
            horizon_s=py_h,
            n_steps=sm["member_steps"] // py_m,
            run_s=float(np.median(sm["run_s_all"])),
            run_s_all=sm["run_s_all"],
            member_steps_per_s=sm["median_rate"],
            cpu_per_wall=sm["cpu_per_wall"],
            others_cpus=sm["others_cpus"],
            attempts=n_rounds,
            member_steps_per_cpu_s=sm["median_rate"] / sm["cpu_per_wall"] if sm["cpu_per_wall"] > 0 else None,
            method="interleaved goal rounds (median)",
            note=f"members {pick.tolist()} of the batch-{bq} sweep; rate per member-step",
            check=compare(outs["python"], {k: ref_py[k][pick] for k in bl.METRIC_NAMES}),
        )
        for k, v in gr["ratios"].items():
            log(f"  ratio {k}: median {v['median']:.2f} (rounds {v['min']:.2f}-{v['max']:.2f})")
        return float(np.median([v["others_cpus"] for v in gr["summary"].values()]))

    # ---- 1. the goal contenders first, interleaved in rounds (see goal_rounds)
    busy_goal = goal_phase("")
    if args.goals_only:
        return finish_goals_only()
    # ---- 2. the quadjax matrix
    log("-- quadjax matrix")
    for model in MODELS:
        for mech in MECHANISMS:
            for dt in DTYPES:
                for b in plan:
                    q_cell(model, mech, dt, b, 15)
    # ---- 3. baselines at the other batches, checked against quadjax float64 on the same members
    log("-- baselines")
    for name in ("numba", "numba_explog", "numpy"):
        for b in plan:
            b_cell(name, b, 15)
    if busy_goal > QUIET["threshold"]:
        # the machine was busy during the goal rounds: try once more, keep the quieter set
        first = (
            res["goal_rounds"],
            {k: v for k, v in qcells.items()},
            {k: v for k, v in bcells.items()},
            dict(ref64),
            dict(ref32),
        )
        busy2 = goal_phase(" (again: the first rounds ran on a busy machine)")
        if busy2 >= busy_goal:
            res["goal_rounds"], qc, bc, r64, r32 = first
            qcells.update(qc)
            bcells.update(bc)
            ref64.update(r64)
            ref32.update(r32)
        log(
            f"  goal rounds kept: median other-process load {min(busy_goal, busy2):.2f} CPUs "
            f"(first {busy_goal:.2f}, second {busy2:.2f})"
        )
    res["quadjax"] = [
        qcells[(model, mech, dt, b)] for model in MODELS for mech in MECHANISMS for dt in DTYPES for b in plan
    ]
    res["baselines"] = [bcells[(n, b)] for n in ("numba", "numba_explog", "numpy") for b in plan] + [
        v for k, v in bcells.items() if k[0] == "python"
    ]

    res["goal_batch"] = bq
    # ---- checks
    res["checks"]["float32_vs_float64"] = dict(batch=bq, horizon_s=plan[bq], **compare(ref32[bq], ref64[bq]))
    res["checks"]["float32_vs_float64"]["within_1pct"] = res["checks"]["float32_vs_float64"]["max_rel"] <= 0.01
    log(f"float32 vs float64 (B={bq}): max rel. diff {res['checks']['float32_vs_float64']['max_rel']:.2e}")
    n40 = 64 if quick else 512
    h40 = 4.0 if quick else 40.0
    res["checks"]["float32_vs_float64_40s"] = f32_check_40s(n40, h40)
    log(
        f"float32 vs float64 ({n40} members, {h40:g} s): max rel. diff "
        f"{res['checks']['float32_vs_float64_40s']['max_rel']:.2e}"
    )
    res["checks"]["equal_work_40s"] = equal_work_check_40s(
        n40, 16 if quick else 64, 2, h40, levels_at=(1.0, 2.0) if quick else (4.0, 10.0, 20.0)
    )
    d = res["checks"]["equal_work_40s"]
    log(
        f"equal work at {h40:g} s (default XLA flags): numba {d['numba']['max_rel']:.1e}, "
        f"numba_explog {d['numba_explog']['max_rel']:.1e} (vs numba "
        f"{d['numba_explog_vs_numba']['max_rel']:.1e}), numpy {d['numpy']['max_rel']:.1e}, "
        f"python {d['python']['max_rel']:.1e}; numba by horizon {d['numba_max_rel_by_horizon']}"
    )
    if not args.skip_extras:
        s = run_worker("strict", {"XLA_FLAGS": STRICT_XLA_FLAGS}, (n40, 16 if quick else 64, 2, h40))
        res["checks"]["equal_work_40s_strict"] = s
        if "numba" in s:
            log(
                f"equal work at {h40:g} s ({STRICT_XLA_FLAGS}): numba {s['numba']['max_rel']:.1e}, "
                f"numpy {s['numpy']['max_rel']:.1e}, python {s['python']['max_rel']:.1e}"
            )
        else:
            log(f"strict check failed: {s.get('error')}")

        # ---- extras
        mem_members, mem_h, mem_chunk = (10_000, 0.1, 2048) if quick else (100_000, 0.5, 4096)
        res["extras"]["memory"] = {}
        for mode, key in (("sweep", "chunked"), ("unchunked", "unchunked")):
            r = run_worker("memory", None, (mem_members, mem_chunk, mem_h, mode))
            res["extras"]["memory"][key] = r
            log(
                f"memory {key}: {r.get('peak_rss_gib', float('nan')):.2f} "
                f"GiB peak RSS ({r.get('method', r.get('error'))})"
            )
        sb = [256] if quick else [4096, 16384]
        r = run_worker(
            "sharded",
            {"XLA_FLAGS": (os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2").strip()},
            (",".join(map(str, sb)), repeats),
        )
        res["extras"]["sharded"] = r
        for x in r.get("rows", []):
            log(
                f"2 devices: {x['variant']:42s} {x['dtype']} B={x['batch']}: "
                f"{x['member_steps_per_s'] / 1e6:.3f} M member-steps/s"
            )
        if "error" in r:
            log(r["error"][:500])
        r = run_worker("single_core", None, (bq, repeats))
        res["extras"]["single_core"] = r
        for x in r.get("rows", []):
            log(f"1 core: quadjax {x['dtype']} B={x['batch']}: {x['member_steps_per_s'] / 1e6:.3f} M member-steps/s")
        if "numba" in r:
            log(f"1 core: numba B={r['numba']['batch']}: {r['numba']['member_steps_per_s'] / 1e6:.3f} M member-steps/s")

    res["wall_time_s"] = time.perf_counter() - t_start
    res["machine_load"] = dict(
        others_cpus_max_in_timed_calls=OTHERS.get("kept_max", 0.0),
        others_cpus_max_in_any_attempt=OTHERS["max"],
        waited_for_quiet_s=QUIET["waited_s"],
        wait_budget_s=QUIET["budget_s"],
        threshold_cpus=QUIET["threshold"],
        note="CPU used by other processes (from /proc/stat minus this process) during the timed calls; "
        "the machine is shared, so cells with others_cpus > threshold are pessimistic",
        busy_cells=[
            f"{r.get('model', '')} {r.get('mechanism', r.get('baseline'))} "
            f"{r.get('dtype', 'float64')} B={r['batch']}: {r['others_cpus']:.2f}"
            for r in res["quadjax"] + res["baselines"]
            if r.get("others_cpus", 0) > QUIET["threshold"]
        ],
    )
    res["goals"] = goals(res)
    for g in res["goals"]:
        log(f"goal {g['id']:14s} {met_label(g)}: measured {fmt_goal(g, 'measured')}  ({g['detail']})")
    jpath = out_dir / f"{stem}.json"
    write_json(jpath, res)
    try:
        plot(res, out_dir / f"{stem}.png")
    except Exception as exc:  # the JSON is what counts
        log(f"plot failed: {exc}")
    table = markdown(res)
    (out_dir / f"{stem}.md").write_text(table)
    if not quick and not args.no_readme:
        update_readme(table)
    log(f"wrote {jpath} ({res['wall_time_s'] / 60:.1f} min)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
