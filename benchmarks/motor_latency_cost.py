#!/usr/bin/env python
"""What motor dynamics and latency cost: the full model with the first-order motor lag
(``quad.tau_m``), the spin-up reaction torque (``model.spin_up``) and a 10-step control
delay (``latency.delay = 10 sim.dt``) against the plain full model, in one sitting.

Goal (issue "Real vehicles", item 8): the loaded configuration keeps at least 75 % of the
plain full model's throughput (member-steps per second), on a quiet machine.

Both arms are ``jit(vmap(simulate(cfg.set("mechanism.alpha_p", a), log=False).metrics))``
over the same members (float32, MIT-HOSM, the paper's circle), compiled once each (compile
time reported apart), then timed in interleaved rounds (plain, loaded, plain, loaded, ...)
so that drifting load hits both alike.  Beside every round the CPU used by *other*
processes is recorded (from /proc/stat minus this process); the goal counts as met only
when every round's figure is below 0.1 CPU.

Usage::

    python benchmarks/motor_latency_cost.py                  # batch 4096, 2 s, 5 rounds
    python benchmarks/motor_latency_cost.py --batch 256 --rounds 2 --out /tmp/x.json

Writes ``benchmarks/results/motor_latency_cost.json`` unless ``--out`` says otherwise.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _machine import log, timed, write_json  # noqa: E402

QUIET_CPU = 0.1  # other processes' CPUs allowed during a round for a "met"
GOAL = 0.75


def build(loaded: bool, batch: int, horizon: float):
    import jax
    import jax.numpy as jnp

    import quadjax as qj

    cfg = qj.paper("mit_hosm").set("model", "full").set("sim.duration", horizon)
    if loaded:
        cfg = cfg.set("quad.tau_m", 0.05).set("model.spin_up", True).set("latency.delay", 10 * cfg.sim.dt)
    alphas = jnp.asarray(np.linspace(0.5, 2.0, batch) * float(np.asarray(cfg.get("mechanism.alpha_p")).ravel()[0]))

    def one(a):
        return qj.simulate(cfg.set("mechanism.alpha_p", a), log=False, dtype=jnp.float32).metrics

    t0 = time.perf_counter()
    compiled = jax.jit(jax.vmap(one)).lower(alphas).compile()
    compile_s = time.perf_counter() - t0

    def call():
        return jax.block_until_ready(compiled(alphas))

    steps = qj.config.num_steps(cfg.sim)
    return call, compile_s, steps


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--horizon", type=float, default=2.0, help="seconds simulated per member")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--out", type=Path, default=HERE / "results" / "motor_latency_cost.json")
    args = ap.parse_args(argv)

    arms = {}
    for name, loaded in (("plain full model", False), ("lag + spin-up + 10-step delay", True)):
        call, compile_s, steps = build(loaded, args.batch, args.horizon)
        out = call()  # warm-up
        ok = float(np.mean(np.asarray(out.ok)))
        arms[name] = dict(call=call, compile_s=compile_s, steps=steps, ok_fraction=ok, rounds=[])
        log(f"{name}: compiled in {compile_s:.1f} s, {ok:.0%} of members healthy")
    for r in range(args.rounds):
        for name, arm in arms.items():
            wall, others, _ = timed(arm["call"])
            rate = args.batch * arm["steps"] / wall
            arm["rounds"].append(dict(wall_s=wall, member_steps_per_s=rate, others_cpu=others))
            log(f"round {r + 1} {name:32s} {rate / 1e6:6.2f} M member-steps/s  (others' CPU {others:.2f})")
    rates = {n: statistics.median(x["member_steps_per_s"] for x in a["rounds"]) for n, a in arms.items()}
    plain, loaded = rates["plain full model"], rates["lag + spin-up + 10-step delay"]
    ratio = loaded / plain
    worst_others = max(x["others_cpu"] for a in arms.values() for x in a["rounds"])
    quiet = worst_others < QUIET_CPU
    verdict = (
        ("met" if ratio >= GOAL else "NOT met") if quiet else f"not judged (loaded machine: {worst_others:.2f} CPU)"
    )
    log(f"ratio loaded/plain = {ratio:.3f} (goal >= {GOAL}); others' CPU at most {worst_others:.2f}: {verdict}")
    result = dict(
        when=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        machine=dict(cpus=os.cpu_count(), python=platform.python_version()),
        batch=args.batch,
        horizon_s=args.horizon,
        dtype="float32",
        mechanism="mit_hosm",
        arms={n: {k: v for k, v in a.items() if k != "call"} for n, a in arms.items()},
        median_member_steps_per_s=rates,
        ratio=ratio,
        goal=GOAL,
        others_cpu_max=worst_others,
        verdict=verdict,
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_json(args.out, result)
    log(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
