#!/usr/bin/env python
"""Profile of one scan iteration: the optimised HLO and the per-iteration cost.

For the goal cell (paper preset, reduced model, MIT-HOSM) in float32 and float64:

* the optimised HLO of ``jit(vmap(simulate(..., log=False).metrics))``
  (``lower().compile().as_text()``): the number of fused computations, of ``while`` loops
  and of loop-carried buffers (the elements of each while loop's state tuple);
* the time of N and 2N steps at small N for batches 1 and 4096: ``(t(2N) - t(N)) / N`` is
  the cost of one iteration without the fixed per-call overhead;
* the same for the scan variants ``simulate`` offers: the default ``Checkpoint()`` (which
  in a forward-only run is a scan of segments, each a scan of 20/40 steps), a plain scan
  (``checkpoint=None``), and a plain scan of ``step_state`` with ``unroll=k`` (built from the
  public stepping API: ``simulate`` has no unroll option), each checked bit for bit against
  the default.

Quick measurements only (medians of a few calls); the machine load (``os.getloadavg()``)
is printed with every block.  Usage: ``python benchmarks/profile_scan.py [--batches 1,4096]
[--steps 500] [--repeats 5] [--json out.json]``.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time

import numpy as np


def load() -> str:
    return "load avg " + " ".join(f"{x:.2f}" for x in os.getloadavg()) + f" on {os.cpu_count()} CPUs"


def config(steps: int):
    import quadjax as qj

    return qj.apply_overrides(qj.paper(), {"mechanism": "mit_hosm", "sim.duration": steps * 1e-3})


def runner(batch: int, steps: int, dtype, variant: str):
    """A compiled ``alphas -> metrics`` for one scan variant."""
    import jax
    import jax.numpy as jnp

    import quadjax as qj

    cfg = config(steps)

    def one(a):
        c = cfg.set("mechanism.alpha_p", a)
        if variant == "default":
            return qj.simulate(c, log=False, dtype=dtype).metrics
        if variant == "plain":
            return qj.simulate(c, log=False, dtype=dtype, checkpoint=None).metrics
        k = int(variant.removeprefix("unroll"))
        s0 = qj.config.init_state(c, dtype)
        cc = jax.tree_util.tree_map(lambda x: x.astype(dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x, c)
        fin = jax.lax.scan(lambda s, _: (qj.core.step_state(cc, s)[0], None), s0, None, length=steps, unroll=k)[0]
        from quadjax.core._metrics import finalize  # the last step of simulate (benchmark only)

        return finalize(fin.acc)

    a = jnp.asarray(np.geomspace(10**-3.5, 10**-1.5, batch), dtype)
    compiled = jax.jit(jax.vmap(one)).lower(a).compile()
    return compiled, a


def hlo_summary(text: str) -> dict:
    fusions = len(re.findall(r"^%?fused_computation[\w.\-]* ", text, flags=re.M)) or text.count("fused_computation")
    whiles = re.findall(r"= \(([^\n]*?)\) while\(", text)
    carried = [len(re.findall(r"\b(?:f32|f64|s32|u32|pred)\[", w)) for w in whiles]
    return dict(
        fusion_computations=fusions,
        fusion_calls=len(re.findall(r" fusion\(", text)),
        while_loops=len(whiles),
        while_tuple_elements=carried,
        hlo_lines=text.count("\n"),
    )


def timed(compiled, a, repeats: int) -> float:
    import jax

    jax.block_until_ready(compiled(a))
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(a))
        ts.append(time.perf_counter() - t0)
    return float(np.min(ts))  # the least disturbed call (the machine may be shared)


def per_iteration(batch: int, steps: int, dtype, variant: str, repeats: int) -> dict:
    import jax

    c1, a = runner(batch, steps, dtype, variant)
    c2, _ = runner(batch, 2 * steps, dtype, variant)
    t1, t2 = timed(c1, a, repeats), timed(c2, a, repeats)
    out1 = jax.tree_util.tree_map(np.asarray, c2(a))
    it = (t2 - t1) / steps
    return dict(
        batch=batch,
        dtype=str(np.dtype(dtype)),
        variant=variant,
        steps=steps,
        t_n=t1,
        t_2n=t2,
        per_iteration_us=it * 1e6,
        per_call_overhead_ms=(t1 - it * steps) * 1e3,
        member_steps_per_s=batch / it if it > 0 else None,
        load=os.getloadavg(),
        out=out1,
        hlo=hlo_summary(c1.as_text()),
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", default="1,4096")
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--dtypes", default="float32,float64")
    ap.add_argument("--variants", default="default,plain,unroll2,unroll4")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    rows = []
    print(f"start: {load()}", flush=True)
    for dt in args.dtypes.split(","):
        for b in map(int, args.batches.split(",")):
            ref = None
            for v in args.variants.split(","):
                r = per_iteration(b, args.steps, np.dtype(dt), v, args.repeats)
                out = r.pop("out")
                ref = out if ref is None else ref
                same = all(
                    np.asarray(x).tobytes() == np.asarray(y).tobytes()
                    for x, y in zip(jax.tree_util.tree_leaves(out), jax.tree_util.tree_leaves(ref))
                )
                r["bit_identical_to_default"] = bool(same)
                base = next((x for x in rows if (x["batch"], x["dtype"], x["variant"]) == (b, dt, "default")), r)
                ok = r["per_iteration_us"] > 0 and base["per_iteration_us"] > 0
                r["ratio_vs_default"] = base["per_iteration_us"] / r["per_iteration_us"] if ok else float("nan")
                rows.append(r)
                h = r["hlo"]
                print(
                    f"{dt} B={b:<5d} {v:8s} {r['per_iteration_us']:9.2f} "
                    f"us/iter  overhead {r['per_call_overhead_ms']:7.2f} ms  "
                    f"{(r['member_steps_per_s'] or 0) / 1e6:7.2f} M member-steps/s "
                    f" speed vs default {r['ratio_vs_default']:.2f}  "
                    f"bit-identical {same}  fusions {h['fusion_computations']} while {h['while_loops']} "
                    f"carried {h['while_tuple_elements']}  [{load()}]",
                    flush=True,
                )
    if args.json:
        from pathlib import Path

        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from _machine import write_json

        write_json(Path(args.json), rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
