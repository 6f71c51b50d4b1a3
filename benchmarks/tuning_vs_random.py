#!/usr/bin/env python
"""Gradient tuning (``qj.tune``) against random search (``qj.sweep``) at an equal budget
of simulations, for each mechanism, on the paper preset.

* Horizon: ``sim.duration = 10 s`` (instead of the preset's 40 s) for every method alike;
  everything else is the paper preset.
* Search space, the same for both methods: per mechanism the leaves below, each within
  ×/÷10 of its preset value (per-axis fields take one value on all axes).  ``qj.tune``
  gets these ranges as ``bounds``; the sweep draws them log-uniformly
  (``design = "loguniform"``).
* Cost, the same for both: ``qj.studies.tuning_cost`` with the default ``CostWeights`` (L2[e] and
  L2[e_c] in degrees summed over the axes + ``pos_rms_total``, + 1000 if the run diverged).
  For the sweep it is computed from the result table's metric columns; the script checks
  that this reproduces ``qj.studies.tuning_cost`` of a fresh ``qj.simulate`` of two members.
* ``qj.tune`` runs with the settings in ``TUNE`` (50 Adam steps, learning rate 0.05 in log
  space, one start at the preset, ε annealed 1e-2 → 1e-5, candidates every 5 steps
  re-evaluated in exact mode): the tuner's defaults when this benchmark was first run.
  Its defaults are now exact-mode gradients and learning rate 0.2 (commit 7f51bc2, from
  this benchmark), the last of ``ALTS``.  The returned cost is the exact-mode cost
  (ε = 0), re-checked here with a fresh ``qj.simulate`` of the returned config.
* Budget: one gradient step of ``tune`` costs ``r`` forward simulations, where ``r`` is
  measured in this run for this mechanism and dtype (median CPU time of the compiled
  ``vmap(value_and_grad(cost))`` over median CPU time of the compiled ``vmap(cost)``, at
  the tuner's batch, interleaved rounds after a warm-up).  The tuner's budget is
  ``steps · starts · r`` plus its exact-mode evaluations; the random search gets that many
  members.  Four disjoint random searches of that size are drawn (one i.i.d. log-uniform
  sample, split in four blocks) to show the spread; the verdict uses their median.
  The worker is pinned to one CPU (the machine is shared; see ``pin_to_one_cpu``).
* Context, not the verdict: the tuner with other settings (``ALTS``: learning rate 0.2;
  exact-mode gradients, ``smoothing = (0, 0)``), each against the random search at its
  own measured budget; and the random search at the smaller budget a forward-mode
  gradient would give (``r`` of ``jax.jvp`` over the P basis vectors, timed in the same
  rounds).

Usage::

    python benchmarks/tuning_vs_random.py                 # float32 and float64 (~8 min)
    python benchmarks/tuning_vs_random.py --dtype float32 --quick

Writes ``benchmarks/results/tuning_vs_random[_quick].json`` and prints the table.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from _machine import log, machine_busy_seconds, write_json  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

MECHANISMS = ("mit", "mit_sm", "mit_twisting", "mit_hosm")
#: ``qj.tune`` parameter names (aliases) per mechanism.
PARAMS = {
    "mit": ("gamma", "omega_n", "zeta"),
    "mit_sm": ("gamma", "beta", "omega_n", "zeta"),
    "mit_twisting": ("gamma", "beta", "alpha", "omega_n", "zeta"),
    "mit_hosm": ("gamma", "alpha", "omega_n", "zeta"),
}
HORIZON = 10.0
FACTOR = 10.0  # search range: preset value ×/÷ FACTOR
REPLICATES = 4
TUNE = dict(steps=50, starts=1, learning_rate=0.05, smoothing=(1e-2, 1e-5), eval_every=5)
#: Sensitivity checks only (the verdict is for the defaults above).
ALTS = (
    dict(learning_rate=0.2, smoothing=(1e-2, 1e-5)),
    dict(learning_rate=0.05, smoothing=(0.0, 0.0)),
    dict(learning_rate=0.2, smoothing=(0.0, 0.0)),
)
QUICK = dict(horizon=1.0, steps=6, mechanisms=("mit", "mit_hosm"))
RATIO_ROUNDS = 7
SEED = 1


def cost_from_columns(res, keys_u_weight, c2, weights) -> np.ndarray:
    """``qj.studies.tuning_cost`` from a ``SweepResult``'s metric columns (float64)."""
    ax = ("roll", "pitch", "yaw")

    def col(n):
        return np.asarray(res.column(n), dtype=np.float64)

    j = weights.e * sum(col(f"l2_e_{a}") for a in ax)
    j = j + weights.ec * sum(col(f"l2_ec_{a}") for a in ax)
    j = j + weights.pos * col("pos_rms_total")
    if weights.u:
        j = j + weights.u * sum(col(f"l2_u_{a}") * c2[i] for i, a in enumerate(ax))
    ok = np.asarray(res.column("status")) == "ok"
    return j + np.where(ok, 0.0, weights.diverged)


def measure_ratio(qj, jax, jnp, cfg, keys, x0, starts, dtype, weights, rounds, smooth: bool = True) -> dict:
    """CPU and wall time of the tuner's value-and-gradient against a forward run, same batch.

    ``smooth``: the tuner's gradients with ``smoothing[0] > 0`` use the smooth laws
    (``smoothing.kind = "smooth"``, ε = ``smoothing.eps``); with ``smoothing = (0, 0)``
    they use the exact laws (``smoothing.kind = "exact"``).
    """

    cfg = qj.apply_overrides(cfg, {"smoothing.kind": "smooth" if smooth else "exact"})

    def one_cost(theta, eps):
        c = cfg
        vals = jnp.exp(theta)
        for j, k in enumerate(keys):
            c = c.set(k, vals[j])
        if smooth:
            c = c.set("smoothing.eps", eps)
        m = qj.simulate(c, log=False, dtype=dtype).metrics
        return qj.studies.tuning_cost(m, c, weights)

    eps = jnp.asarray(TUNE["smoothing"][0] if smooth else 0.0, dtype)
    th = jnp.asarray(np.tile(x0, (starts, 1)), dtype)
    fwd = jax.jit(jax.vmap(lambda t: one_cost(t, eps)))
    vg = jax.jit(jax.vmap(jax.value_and_grad(lambda t: one_cost(t, eps))))

    def vg_forward_mode(t):  # the same value and gradient by forward mode (P tangents, one scan)
        basis = jnp.eye(t.shape[-1], dtype=t.dtype)
        return jax.vmap(lambda v: jax.jvp(lambda x: one_cost(x, eps), (t,), (v,)), out_axes=(None, 0))(basis)

    fm = jax.jit(jax.vmap(vg_forward_mode))
    t0 = time.perf_counter()
    fwd_c = fwd.lower(th).compile()
    t1 = time.perf_counter()
    vg_c = vg.lower(th).compile()
    t2 = time.perf_counter()
    fm_c = fm.lower(th).compile()
    jax.block_until_ready(fwd_c(th))
    jax.block_until_ready(vg_c(th))
    jax.block_until_ready(fm_c(th))
    rec = {"fwd": ([], []), "grad": ([], []), "fm": ([], [])}
    b0, c0, w0 = machine_busy_seconds(), time.process_time(), time.perf_counter()
    for _ in range(rounds):
        for name, f in (("fwd", fwd_c), ("grad", vg_c), ("fm", fm_c)):
            cs, ts = time.process_time(), time.perf_counter()
            jax.block_until_ready(f(th))
            rec[name][0].append(time.perf_counter() - ts)
            rec[name][1].append(time.process_time() - cs)
    others = max(0.0, (machine_busy_seconds() - b0 - (time.process_time() - c0)) / (time.perf_counter() - w0))
    med = {k: (float(np.median(v[0])), float(np.median(v[1]))) for k, v in rec.items()}
    return dict(
        batch=starts,
        forward_wall_s=med["fwd"][0],
        forward_cpu_s=med["fwd"][1],
        grad_wall_s=med["grad"][0],
        grad_cpu_s=med["grad"][1],
        ratio_cpu=med["grad"][1] / med["fwd"][1],
        ratio_wall=med["grad"][0] / med["fwd"][0],
        forward_mode_cpu_s=med["fm"][1],
        forward_mode_ratio_cpu=med["fm"][1] / med["fwd"][1],
        compile_forward_s=t1 - t0,
        compile_grad_s=t2 - t1,
        rounds=rounds,
        others_cpus=others,
    )


def pin_to_one_cpu() -> int:
    """Pin this process (and XLA's threads, created later) to the quietest allowed CPU.

    Unpinned, XLA:CPU's worker threads wait actively on the second core and the process
    CPU time mixes work with waiting; pinned, CPU time is the work itself.
    """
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
        time.sleep(1.0)
        b = per_cpu()
        cpu = min(allowed, key=lambda c: b.get(c, 0) - a.get(c, 0))
    except (OSError, ValueError):
        cpu = allowed[0]
    os.sched_setaffinity(0, {cpu})
    return cpu


def worker(dtype_name: str, mechanisms, horizon: float, steps: int, pin: bool = True) -> dict:
    pinned = pin_to_one_cpu() if pin else None
    import jax

    if dtype_name == "float64":
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    import quadjax as qj

    dtype = jnp.dtype(dtype_name)
    weights = qj.studies.CostWeights()
    out = []
    for mech in mechanisms:
        t_mech = time.perf_counter()
        cfg = qj.apply_overrides(qj.paper(), {"sim.duration": horizon, "mechanism": mech})
        keys = qj.studies.expand_params(PARAMS[mech], mech)
        x0 = np.asarray([float(np.asarray(cfg.get(k)).ravel()[0]) for k in keys])
        bounds = {k: (v / FACTOR, v * FACTOR) for k, v in zip(keys, x0)}
        c2 = np.asarray(qj.core.c2(cfg.quad), dtype=np.float64)
        log(f"  [{dtype_name} {mech}] keys {', '.join(keys)}")

        # 1. the price of a gradient, in forward runs, at the tuner's batch
        ratio = measure_ratio(qj, jax, jnp, cfg, keys, np.log(x0), TUNE["starts"], dtype, weights, RATIO_ROUNDS)
        log(
            f"  [{dtype_name} {mech}] gradient = {ratio['ratio_cpu']:.2f} "
            f"forward runs (CPU time; wall {ratio['ratio_wall']:.2f})"
        )

        # 2. gradient tuning
        t0 = time.perf_counter()
        tr = qj.tune(
            cfg,
            list(PARAMS[mech]),
            steps=steps,
            starts=TUNE["starts"],
            learning_rate=TUNE["learning_rate"],
            smoothing=TUNE["smoothing"],
            eval_every=TUNE["eval_every"],
            bounds=bounds,
            weights=weights,
            dtype=dtype,
            progress=False,
        )
        tune_wall = time.perf_counter() - t0
        n_exact = len(tr.history["exact_candidates"])
        m_check = qj.simulate(tr.config, log=False, dtype=dtype).metrics
        tuned_check = float(qj.studies.tuning_cost(m_check, tr.config, weights))
        grads = steps * TUNE["starts"]
        budget = {k: grads * ratio[f"ratio_{k}"] + n_exact for k in ("cpu", "wall")}
        members = {k: int(math.ceil(v)) for k, v in budget.items()}
        log(
            f"  [{dtype_name} {mech}] tune: preset J {tr.initial_cost:.6f} -> "
            f"tuned J {tr.tuned_cost:.6f} (exact; re-simulated {tuned_check:.6f}) "
            f"in {tune_wall:.1f} s; budget {budget['cpu']:.0f} simulations "
            f"({grads} gradients + {n_exact} exact evaluations)"
        )

        # 2b. sensitivity checks (not the verdict): other tuner settings, each with its own
        #     measured budget (exact-mode gradients have their own cost ratio)
        ratio_exact = None
        alts = []
        for alt in ALTS:
            smooth = alt["smoothing"][0] > 0 or alt["smoothing"][1] > 0
            if not smooth and ratio_exact is None:
                ratio_exact = measure_ratio(
                    qj, jax, jnp, cfg, keys, np.log(x0), TUNE["starts"], dtype, weights, RATIO_ROUNDS, smooth=False
                )
            r_alt = ratio if smooth else ratio_exact
            t0 = time.perf_counter()
            ta = qj.tune(
                cfg,
                list(PARAMS[mech]),
                steps=steps,
                starts=TUNE["starts"],
                learning_rate=alt["learning_rate"],
                smoothing=alt["smoothing"],
                eval_every=TUNE["eval_every"],
                bounds=bounds,
                weights=weights,
                dtype=dtype,
                progress=False,
            )
            alts.append(
                dict(
                    **alt,
                    tuned_cost=ta.tuned_cost,
                    tuned_values=ta.tuned_values,
                    ratio_cpu=r_alt["ratio_cpu"],
                    budget=grads * r_alt["ratio_cpu"] + len(ta.history["exact_candidates"]),
                    exact_candidates=[c["cost"] for c in ta.history["exact_candidates"]],
                    wall_s=time.perf_counter() - t0,
                )
            )
            log(
                f"  [{dtype_name} {mech}] sensitivity: tune lr {alt['learning_rate']:g}, "
                f"smoothing {alt['smoothing']}: tuned J {ta.tuned_cost:.6f} "
                f"(gradient = {r_alt['ratio_cpu']:.1f} forward runs, budget {alts[-1]['budget']:.0f})"
            )
        budget_fm = grads * ratio["forward_mode_ratio_cpu"] + n_exact

        # 3. random search: REPLICATES disjoint searches of the same size
        m_rep = max(max(members.values()), *(int(math.ceil(a["budget"])) for a in alts))
        spec = qj.SweepSpec(
            params=tuple(qj.SweepParam(key=k, low=lo, high=hi, scale="log") for k, (lo, hi) in bounds.items()),
            design="loguniform",
            samples=m_rep * REPLICATES,
            seed=SEED,
            mechanisms=(mech,),
        )
        t0 = time.perf_counter()
        sw = qj.sweep(cfg, spec, None, dtype=dtype, progress=False)
        sweep_wall = time.perf_counter() - t0
        J = cost_from_columns(sw, keys, c2, weights)
        pts = np.stack([np.asarray(sw.column(k), dtype=np.float64) for k in keys], axis=1)

        # the column cost reproduces qj.studies.tuning_cost of a fresh simulation
        checks = []
        for i in sorted({0, int(np.argmin(J))}):
            c = cfg
            for j, k in enumerate(keys):
                c = c.set(k, np.asarray(pts[i, j]))
            m = qj.simulate(c, log=False, dtype=dtype).metrics
            jf = float(qj.studies.tuning_cost(m, c, weights))
            checks.append(
                dict(
                    member=i,
                    kind="fresh simulation",
                    column_cost=float(J[i]),
                    tuning_cost=jf,
                    abs_diff=abs(jf - float(J[i])),
                    rel_diff=abs(jf - float(J[i])) / abs(jf),
                )
            )

        # ... and, exactly, the formula: qj.studies.tuning_cost of the members' own table metrics
        ax = ("roll", "pitch", "yaw")
        rows_m = [int(np.argmin(J)), 0]

        def colv(n, i, sw=sw):
            return float(np.asarray(sw.column(n))[i])

        for i in rows_m:
            fields = dict(
                l2_e=np.asarray([colv(f"l2_e_{a}", i) for a in ax]),
                l2_ec=np.asarray([colv(f"l2_ec_{a}", i) for a in ax]),
                l2_u=np.asarray([colv(f"l2_u_{a}", i) for a in ax]),
                pos_rms=np.asarray([colv(f"pos_rms_{a}", i) for a in "xyz"]),
                pos_rms_total=np.asarray(colv("pos_rms_total", i)),
                max_angle=np.asarray(colv("max_angle_deg", i)),
                ok=np.asarray(np.asarray(sw.column("status"))[i] == "ok"),
                fail_time=np.asarray(colv("fail_time", i)),
                saturated_fraction=np.asarray(colv("saturated_fraction", i)),
            )
            # the table's indices are the partial ones of a healthy member (the cost reads partial)
            from quadjax.core._metrics import INDEX_FIELDS, Indices, Metrics, default_metrics

            idx = Indices({f: fields[f] for f in INDEX_FIELDS})
            # fail_reason is not read by the cost: a neutral value
            m = Metrics(idx, fields["ok"], fields["fail_time"], np.asarray(0), idx, default_metrics())
            jt = float(qj.studies.tuning_cost(m, cfg, weights))  # in the worker's dtype
            checks.append(
                dict(
                    member=i,
                    kind="formula",
                    column_cost=float(J[i]),
                    tuning_cost=jt,
                    abs_diff=abs(jt - float(J[i])),
                    rel_diff=abs(jt - float(J[i])) / abs(jt),
                )
            )

        reps = {}
        for basis, m_b in members.items():
            best = []
            for r in range(REPLICATES):
                blk = J[r * m_rep : r * m_rep + m_b]
                i = int(np.argmin(blk))
                best.append(
                    dict(
                        cost=float(blk[i]),
                        member=r * m_rep + i,
                        values=dict(zip(keys, pts[r * m_rep + i].tolist())),
                        diverged_fraction=float(np.mean(blk >= weights.diverged)),
                    )
                )
            reps[basis] = dict(
                members=m_b,
                best=best,
                median_best=float(np.median([b["cost"] for b in best])),
                min_best=float(min(b["cost"] for b in best)),
                max_best=float(max(b["cost"] for b in best)),
            )
        m_fm = int(math.ceil(budget_fm))
        fm_best = [float(np.min(J[r * m_rep : r * m_rep + m_fm])) for r in range(REPLICATES)]
        rnd = reps["cpu"]
        for a in alts:
            m_a = int(math.ceil(a["budget"]))
            best_a = [float(np.min(J[r * m_rep : r * m_rep + m_a])) for r in range(REPLICATES)]
            a.update(
                members=m_a,
                random_best=best_a,
                random_median_best=float(np.median(best_a)),
                winner="tune" if a["tuned_cost"] < float(np.median(best_a)) else "random",
                beats_all_replicates=bool(a["tuned_cost"] < min(best_a)),
            )
        tuned = tr.tuned_cost
        winner = "tune" if tuned < rnd["median_best"] else "random"
        margin = (rnd["median_best"] - tuned) / rnd["median_best"]
        log(
            f"  [{dtype_name} {mech}] random search ({rnd['members']} members x {REPLICATES}): best J median "
            f"{rnd['median_best']:.6f} "
            f"[{rnd['min_best']:.6f} .. {rnd['max_best']:.6f}] in {sweep_wall:.1f} s -> {winner} "
            f"({100 * margin:+.1f} % vs the median random best); column cost vs qj.studies.tuning_cost: formula max "
            "rel diff "
            f"{max(c['rel_diff'] for c in checks if c['kind'] == 'formula'):.1e}, fresh simulation "
            f"{max(c['rel_diff'] for c in checks if c['kind'] != 'formula'):.1e}"
        )
        # best-so-far of the whole i.i.d. sample against the number of members (for context)
        sizes = sorted({int(s) for s in np.unique(np.geomspace(1, J.size, 25).astype(int))})
        curve = [dict(members=s, best=float(np.min(J[:s]))) for s in sizes]
        out.append(
            dict(
                dtype=dtype_name,
                mechanism=mech,
                horizon_s=horizon,
                keys=keys,
                preset_values=dict(zip(keys, x0.tolist())),
                bounds={k: list(v) for k, v in bounds.items()},
                ratio=ratio,
                tune=dict(
                    settings={**TUNE, "steps": steps},
                    initial_cost=tr.initial_cost,
                    tuned_cost=tuned,
                    tuned_cost_resimulated=tuned_check,
                    tuned_values=tr.tuned_values,
                    kept_start=bool(tr.tuned_cost >= tr.initial_cost),
                    smoothed_cost_first_last=[tr.history["smoothed_cost"][0], tr.history["smoothed_cost"][-1]],
                    exact_candidates=[c["cost"] for c in tr.history["exact_candidates"]],
                    gradients=grads,
                    exact_evaluations=n_exact,
                    wall_s=tune_wall,
                    compiles=tr.history["compiles"],
                ),
                sensitivity=alts,
                ratio_exact_mode_gradients=ratio_exact,
                forward_mode_budget=dict(
                    simulations=budget_fm,
                    members=m_fm,
                    random_best=fm_best,
                    random_median_best=float(np.median(fm_best)),
                    tune_beats_median_random=bool(tuned < float(np.median(fm_best))),
                ),
                budget_simulations=budget,
                random=reps,
                random_sweep_members=int(J.size),
                random_sweep_wall_s=sweep_wall,
                random_all_best=float(np.min(J)),
                best_so_far_curve=curve,
                column_cost_checks=checks,
                winner=winner,
                margin_vs_median_random=margin,
                winner_wall_budget="tune" if tuned < reps["wall"]["median_best"] else "random",
                tune_beats_all_replicates=bool(tuned < rnd["min_best"]),
                wall_s=time.perf_counter() - t_mech,
            )
        )
    return dict(rows=out, pinned_cpu=pinned)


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
    return dict(
        date=datetime.datetime.now().isoformat(timespec="seconds"),
        python=platform.python_version(),
        jax=jax.__version__,
        jaxlib=jaxlib.__version__,
        quadjax=qj.__version__,
        devices=[str(d) for d in jax.devices()],
        os_cpu_count=os.cpu_count(),
        git_head=head,
        quadjax_dirty=dirty,
    )


def table(rows) -> list[str]:
    out = [
        "| dtype | mechanism | P | preset J | tuned J (exact) | gradient = r forward runs | budget [simulations] | "
        "random best J, median of 4 [min, max] | winner | tune vs median random | tune wall [s] | sweep wall [s] | "
        "forward-mode r, budget, random best (median) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        rnd = r["random"]["cpu"]
        out.append(
            f"| {r['dtype']} | {r['mechanism']} | {len(r['keys'])} | "
            f"{r['tune']['initial_cost']:.4f} | {r['tune']['tuned_cost']:.4f} | "
            f"{r['ratio']['ratio_cpu']:.1f} (wall {r['ratio']['ratio_wall']:.1f}) "
            f"| {r['budget_simulations']['cpu']:.0f} | "
            f"{rnd['median_best']:.4f} [{rnd['min_best']:.4f}, {rnd['max_best']:.4f}] | {r['winner']} | "
            f"{100 * r['margin_vs_median_random']:+.1f} % | "
            f"{r['tune']['wall_s']:.0f} | {r['random_sweep_wall_s']:.0f} | "
            f"{r['ratio']['forward_mode_ratio_cpu']:.1f}, {r['forward_mode_budget']['simulations']:.0f}, "
            f"{r['forward_mode_budget']['random_median_best']:.4f} |"
        )
    return out


def sensitivity_table(rows) -> list[str]:
    out = [
        "| dtype | mechanism | learning rate | smoothing (start, end) | tuned J (exact) | gradient = r forward runs | "
        "budget [simulations] | random best J at that budget, median of 4 [min] | winner |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        for a in r["sensitivity"]:
            out.append(
                f"| {r['dtype']} | {r['mechanism']} | {a['learning_rate']:g} "
                f"| {tuple(a['smoothing'])} | {a['tuned_cost']:.4f} | "
                f"{a['ratio_cpu']:.1f} | {a['budget']:.0f} | {a['random_median_best']:.4f} "
                f"[{min(a['random_best']):.4f}] | {a['winner']} |"
            )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dtype", choices=("float32", "float64", "both"), default="both")
    ap.add_argument("--quick", action="store_true", help="smoke run: 1 s horizon, 6 steps, two mechanisms")
    ap.add_argument("--out", default=str(HERE / "results"))
    ap.add_argument("--no-pin", action="store_true", help="do not pin the worker to one CPU")
    ap.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        dt, mechs, horizon, steps = (
            args.worker[0],
            args.worker[1].split(","),
            float(args.worker[2]),
            int(args.worker[3]),
        )
        print(
            "RESULT " + json.dumps(worker(dt, mechs, horizon, steps, args.worker[4] == "pin"), default=float),
            flush=True,
        )
        return 0

    quick = args.quick
    horizon = QUICK["horizon"] if quick else HORIZON
    steps = QUICK["steps"] if quick else TUNE["steps"]
    mechs = QUICK["mechanisms"] if quick else MECHANISMS
    dtypes = ("float32", "float64") if args.dtype == "both" else (args.dtype,)
    env = environment()
    log("quadjax: gradient tuning vs random search at an equal simulation budget" + (" (QUICK)" if quick else ""))
    for k in ("jax", "jaxlib", "devices", "os_cpu_count", "git_head", "quadjax_dirty"):
        log(f"  {k}: {env[k]}")
    log(
        f"  paper preset, sim.duration = {horizon:g} s (dt = 1 ms) for every method; ranges x/÷{FACTOR:g} around "
        "the preset; "
        f"cost qj.studies.tuning_cost(CostWeights()); tune {dict(TUNE, steps=steps)}; dtypes {dtypes}"
    )
    t_all = time.perf_counter()
    rows = []
    for dt in dtypes:
        cmd = [
            sys.executable,
            str(Path(__file__).resolve()),
            "--worker",
            dt,
            ",".join(mechs),
            str(horizon),
            str(steps),
            "nopin" if args.no_pin else "pin",
        ]
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=str(ROOT))
        result = None
        for line in p.stdout:
            if line.startswith("RESULT "):
                result = json.loads(line[len("RESULT ") :])
            else:
                log(line.rstrip())
        err = p.stderr.read()
        if p.wait() != 0 or result is None:
            log(err[-3000:])
            return 1
        rows += result["rows"]
        log(f"  ({dt}: worker pinned to CPU {result.get('pinned_cpu')})")
    log("")
    for line in table(rows):
        log(line)
    log("")
    log("Sensitivity checks (not the verdict):")
    for line in sensitivity_table(rows):
        log(line)
    res = dict(
        kind="quadjax-tuning-vs-random",
        quick=quick,
        env=env,
        setup=dict(
            horizon_s=horizon,
            factor=FACTOR,
            params=PARAMS,
            tune={**TUNE, "steps": steps},
            replicates=REPLICATES,
            seed=SEED,
            design="loguniform",
            cost="qj.studies.tuning_cost(CostWeights())",
            budget="steps*starts*r + exact evaluations, r = median CPU time of value_and_grad / forward at the "
            "tuner's batch",
        ),
        rows=rows,
        wall_s=time.perf_counter() - t_all,
    )
    res["summary"] = {
        f"{r['dtype']}/{r['mechanism']}": dict(
            winner=r["winner"],
            tuned=r["tune"]["tuned_cost"],
            random_median_best=r["random"]["cpu"]["median_best"],
            margin=r["margin_vs_median_random"],
        )
        for r in rows
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / ("tuning_vs_random_quick.json" if quick else "tuning_vs_random.json")
    write_json(path, res)
    log(f"wrote {path}  (total {res['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
