#!/usr/bin/env python
"""Where the time of ``compare_cost.py`` goes: for one arm, the compile time and the
execution time of the sweep's compiled program, per member-step, for the union program
``compare`` builds (every scenario's variant switched on, ``_shared_layout``) and for
programs with one variant only (turbulence, sensor noise, delay line) or none (plain).

Every program is the one the sweep compiles (``_sweep._scan_fn`` under
``parallel.batched``, padded like ``_Plan.batch``), compiled ahead of time
(``jit(...).lower(...).compile()``) so that compiling and running are timed apart.  The
members are the arm's 5 scenarios × ``--seeds`` seeds (the union and each variant run that
many members).  Beside every figure, the CPU of other processes during it (``timed``);
a figure with others' CPU above 0.1 is a loaded one.

Usage::

    python benchmarks/compare_cost_breakdown.py                    # 64 seeds, 2 s
    python benchmarks/compare_cost_breakdown.py --horizon 20 --only union
    python benchmarks/compare_cost_breakdown.py --devices 2        # one JAX CPU device per core

Writes ``benchmarks/results/compare_cost_breakdown.json`` unless ``--out`` says otherwise.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _machine import log, timed, write_json  # noqa: E402

SCENARIOS = ("turbulence", "torque", "noise", "latency", "payload")
VARIANTS = ("plain", "turbulence", "noise", "delay", "union", "groups")


def _one_program(base):
    """``compare``'s single program of an arm before its scenarios were grouped: the union of
    every scenario's variants, its numbers swept (``_shared_layout`` with one group)."""
    from quadjax.studies import _compare

    keep = _compare.SPLIT_MIN_COSINES
    _compare.SPLIT_MIN_COSINES = float("inf")
    try:
        ((_, union, keys, rows),) = _compare._shared_layout(base, list(SCENARIOS), {"a": {}, "b": {}}, [])
    finally:
        _compare.SPLIT_MIN_COSINES = keep
    return union, keys, rows


def _variant_cfg(base, name: str, union):
    """The arm's config with only variant ``name`` on (the union's numbers for it)."""
    from quadjax.config._keys import set_many

    if name == "union":
        return union
    if name == "plain":
        return base
    if name == "turbulence":
        return set_many(base, [("disturbance", "turbulence"), ("disturbance.force_std", [0.009, 0.009, 0.0])])
    if name == "noise":
        return set_many(base, [("noise", "gaussian"), ("noise.angle_std", 0.002), ("noise.rate_std", 0.02)])
    if name == "delay":
        return set_many(base, [("latency.delay", 0.02)])
    raise ValueError(name)


def _program(cfg, points_keys, points, seed: int = 0):
    """``(compiled-later jit, args, padded batch)`` of the sweep's program for ``points``."""
    import numpy as np

    from quadjax.core._simulate import float_dtype
    from quadjax.parallel import batched, padded_size, shard_batch
    from quadjax.studies._designs import size_delay_lines
    from quadjax.studies._sweep import _scan_fn

    dtype = np.dtype(float_dtype())
    cfg = size_delay_lines({"m": cfg}, points_keys, points)["m"]
    fn = _scan_fn(cfg, points_keys, dtype)
    size = padded_size(points.shape[0])
    (args,), _ = shard_batch((np.asarray(points, dtype=dtype),), size)
    return batched(fn), args, size


def measure(variant: str, base, union, leaf_keys, leaf_rows, seeds: int, steps: int) -> dict:
    import numpy as np

    from quadjax.studies._robust import sample_perturbations, seeded_streams, stream_keys

    label = variant
    if variant.startswith("group"):  # a program of compare's: its own union, keys and rows
        variant = "union"
    cfg = seeded_streams(_variant_cfg(base, variant, union), 0)
    if stream_keys(cfg):
        keys, table = sample_perturbations(cfg, [], seeds, 0)
    else:
        keys, table = [], np.zeros((seeds, 0))
    if variant == "union":
        points = np.concatenate([np.hstack([np.tile(r, (seeds, 1)), table]) for r in leaf_rows])
        keys = [*leaf_keys, *keys]
    else:
        points = np.concatenate([table] * len(leaf_rows)) if keys else np.zeros((seeds * len(leaf_rows), 0))
    if not keys:  # no stream: sweep the plant's own mass (a column that changes nothing)
        keys, points = ["plant.mass"], np.full((points.shape[0], 1), float(np.max(np.asarray(base.plant.mass))))
    jitted, args, size = _program(cfg, keys, points)
    t_lower, o_lower, lowered = timed(lambda: jitted.lower(args))
    t_comp, o_comp, compiled = timed(lambda: lowered.compile())
    t_first, o_first, _ = timed(lambda: jax_block(compiled(args)))
    t_run, o_run, _ = timed(lambda: jax_block(compiled(args)))
    members = int(points.shape[0])
    out = dict(
        variant=label,
        members=members,
        batch=size,
        steps=steps,
        trace_lower_s=t_lower,
        compile_s=t_comp,
        first_run_s=t_first,
        run_s=t_run,
        ns_per_member_step=1e9 * t_run / (size * steps),
        others_cpu=max(o_lower, o_comp, o_run),
    )
    log(
        f"{label:>10}: {members} members (batch {size}) x {steps} steps: trace+lower {t_lower:.2f} s, "
        f"compile {t_comp:.2f} s, run {t_run:.2f} s = {out['ns_per_member_step']:.0f} ns/member-step "
        f"(others' CPU {out['others_cpu']:.2f})"
    )
    return out


def jax_block(x):
    import jax

    return jax.block_until_ready(x)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=64)
    ap.add_argument("--horizon", type=float, default=2.0)
    ap.add_argument("--arm", default="mit", help="the mechanism of the arm measured")
    ap.add_argument("--only", nargs="*", choices=VARIANTS, default=list(VARIANTS))
    ap.add_argument("--devices", type=int, default=0, help="JAX CPU devices (0: JAX's default, one)")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "compare_cost_breakdown.json")
    args = ap.parse_args(argv)

    import quadjax as qj

    if args.devices:
        qj.parallel.use_all_cores(args.devices)
    import jax
    import numpy as np

    from quadjax.config._config import num_steps
    from quadjax.config._keys import set_many
    from quadjax.core._simulate import float_dtype
    from quadjax.studies import _compare

    base = qj.paper().with_vehicle("crazyflie2").set("model", "full").set("sim.duration", args.horizon)
    base = set_many(base, [("mechanism", args.arm)])
    union, leaf_keys, leaf_rows = _one_program(base)
    steps = num_steps(base.sim)
    log(
        f"arm {args.arm}, {len(SCENARIOS)} scenarios x {args.seeds} seeds, {args.horizon:g} s ({steps} steps), "
        f"{len(jax.devices())} device(s), {os.cpu_count()} cpus"
    )
    rows = []
    for v in args.only:
        if v != "groups":
            rows.append(measure(v, base, union, leaf_keys, leaf_rows, args.seeds, steps))
            continue
        # the programs compare runs for the 20 s study: the scenarios grouped by their acting
        # turbulence channels (forced at any horizon: SPLIT_MIN_COSINES = 0)
        _compare.SPLIT_MIN_COSINES, keep = 0.0, _compare.SPLIT_MIN_COSINES
        try:
            layout = _compare._shared_layout(base, list(SCENARIOS), {"a": {}, "b": {}}, [], args.seeds)
        finally:
            _compare.SPLIT_MIN_COSINES = keep
        for idx, gu, gk, gr in layout:
            row = measure("group", base, gu, gk, gr, args.seeds, steps)
            row["variant"] = "group " + "+".join(SCENARIOS[i] for i in idx)
            rows.append(row)
    total = {
        k: sum(r[k] for r in rows if r["variant"].startswith("group")) for k in ("trace_lower_s", "compile_s", "run_s")
    }
    if any(r["variant"].startswith("group") for r in rows):
        log(
            f"    groups: trace+lower {total['trace_lower_s']:.2f} s, compile {total['compile_s']:.2f} s, "
            f"run {total['run_s']:.2f} s"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_json(
        args.out,
        dict(
            when=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            machine=dict(cpus=os.cpu_count(), python=platform.python_version()),
            devices=len(jax.devices()),
            arm=args.arm,
            scenarios=list(SCENARIOS),
            seeds=args.seeds,
            horizon_s=args.horizon,
            dtype=np.dtype(float_dtype()).name,
            rows=rows,
            groups_total=total,
        ),
    )
    log(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
