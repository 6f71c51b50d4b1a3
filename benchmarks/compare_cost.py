#!/usr/bin/env python
"""What a controller comparison costs: ``quadjax.compare`` of six controllers × five
scenarios × 64 seeds × 20 s on the Crazyflie preset (full model), wall time from the call
to the finished table, compile included.

Goal (issue "The comparison the field asks for", item 6): under 2 minutes on this 2-core
machine.  The six arms are the paper's adaptive PD with its four mechanisms, the same
controller with adaptation off (fixed-gain PD: ``adapt.gamma_p = adapt.gamma_d = 0``) and
the geometric SE(3) controller; the five scenarios are ``turbulence``, ``torque``,
``noise``, ``latency`` and ``payload`` (``quadjax.studies.SCENARIOS``).  Beside the figure,
the CPU used by other processes over the run (from /proc/stat minus this process); the
goal counts as met only when it is below 0.1 CPU.

Usage::

    python benchmarks/compare_cost.py                       # 64 seeds, 20 s
    python benchmarks/compare_cost.py --seeds 8 --horizon 2 --out /tmp/x.json   # a smoke run

Writes ``benchmarks/results/compare_cost.json`` unless ``--out`` says otherwise, and the
comparison's table beside it (``compare_cost.md``).
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _machine import log, machine_busy_seconds, write_json  # noqa: E402

GOAL_S = 120.0
QUIET_CPU = 0.1
SCENARIOS = ("turbulence", "torque", "noise", "latency", "payload")


def _cpu() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _cache_dir():
    """Whether JAX's persistent compilation cache is on (a warm run would skip compiles)."""
    import jax

    return bool(jax.config.jax_compilation_cache_dir)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=64)
    ap.add_argument("--horizon", type=float, default=20.0)
    ap.add_argument("--out", type=Path, default=HERE / "results" / "compare_cost.json")
    ap.add_argument("--devices", type=int, default=0, help="JAX CPU devices (default: one per core, as the CLI)")
    ap.add_argument("--threads", type=int, default=None, help="sweeps at once (compare's threads=; default its own)")
    args = ap.parse_args(argv)

    import quadjax as qj

    devices = qj.parallel.use_all_cores(args.devices or None)  # before JAX starts (the CLI does the same)

    base = qj.paper().with_vehicle("crazyflie2").set("model", "full").set("sim.duration", args.horizon)
    arms = {m: {"mechanism": m} for m in ("mit", "mit_sm", "mit_twisting", "mit_hosm")}
    arms["fixed_pd"] = {"adapt.gamma_p": 0.0, "adapt.gamma_d": 0.0}
    arms["geometric"] = {"controller": "geometric"}
    b0, c0, t0 = machine_busy_seconds(), _cpu(), time.perf_counter()
    res = qj.compare(base, arms, seeds=args.seeds, scenarios=list(SCENARIOS), progress=False, threads=args.threads)
    table = res.table_markdown()
    wall = time.perf_counter() - t0
    others = max(0.0, (machine_busy_seconds() - b0 - (_cpu() - c0)) / wall)
    quiet = others < QUIET_CPU
    verdict = ("met" if wall < GOAL_S else "NOT met") if quiet else f"not judged (loaded machine: {others:.2f} CPU)"
    runs = len(arms) * len(SCENARIOS) * args.seeds
    log(f"{len(arms)} arms x {len(SCENARIOS)} scenarios x {args.seeds} seeds x {args.horizon:g} s = {runs} runs")
    log(f"wall {wall:.1f} s (goal < {GOAL_S:.0f} s); others' CPU {others:.2f}: {verdict}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_json(
        args.out,
        dict(
            when=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            machine=dict(cpus=os.cpu_count(), python=platform.python_version()),
            devices=devices,
            threads=args.threads,
            compilation_cache=_cache_dir(),
            vehicle="crazyflie2",
            model="full",
            arms=list(arms),
            scenarios=list(SCENARIOS),
            seeds=args.seeds,
            horizon_s=args.horizon,
            runs=runs,
            wall_s=wall,
            goal_s=GOAL_S,
            others_cpu=others,
            verdict=verdict,
            config_hash=res.config_hash,
        ),
    )
    args.out.with_suffix(".md").write_text(table + "\n")
    log(f"wrote {args.out} and {args.out.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
