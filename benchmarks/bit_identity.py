"""Bit-identity fingerprint of a set of float64 runs, to compare two versions of quadjax.

Every mechanism x model x switching form x regressor, three runs that diverge (each by
another test) and one with the full model, turbulence, sensor noise of zero standard
deviation and RK4: the exact bits (``float.hex``) of every index, every partial index,
the failure fields and the sum of every logged signal.  It uses only what 0.2 and 0.3
share (``quadjax.Config``, ``Config.set``, ``quadjax.simulate``), so one script
fingerprints both trees::

    PYTHONPATH=<tree A> python benchmarks/bit_identity.py --out a.json
    PYTHONPATH=<tree B> python benchmarks/bit_identity.py --out b.json
    python benchmarks/bit_identity.py --compare a.json b.json

The runs are pinned to one CPU core: on the CPU backend a compiled program can return
other last bits from call to call when it has more than one intra-op thread
(jax-ml/jax#39741), and the exact switching laws amplify one bit into visibly different
indices within seconds, so a multi-threaded fingerprint differs from itself under load.

``--compare`` prints one line per run (values compared, mismatches) and exits 1 when a
single bit differs or the two files do not hold the same runs and values.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

MECHANISMS = ("mit", "mit_sm", "mit_twisting", "mit_hosm")


def cases(duration: float):
    """(label, {key: value}) for every run of the fingerprint."""
    out = []
    for mech in MECHANISMS:
        for model in ("reduced", "full"):
            for smoothing in ("exact", "smooth"):
                for reg in ("paper", "textbook"):
                    out.append(
                        (
                            f"{mech}/{model}/{smoothing}/{reg}",
                            {"mechanism": mech, "model": model, "smoothing": smoothing, "adapt.regressor": reg},
                        )
                    )
    out += [
        ("diverge/tilt", {"mechanism": "mit", "sim.tilt_limit": 0.02}),
        ("diverge/gain", {"mechanism": "mit_sm", "adapt.gamma_p": 5e9, "adapt.gamma_d": 5e9}),
        ("diverge/position", {"mechanism": "mit_hosm", "model": "full", "sim.position_limit": 0.05}),
        (
            "full/turbulence/noise0/rk4",
            {
                "mechanism": "mit_twisting",
                "model": "full",
                "integrator": "rk4",
                "disturbance": "turbulence",
                "noise": "gaussian",
            },
        ),
    ]
    for _, sets in out:
        sets["sim.duration"] = duration
    return out


def _hex(x) -> list[str]:
    import numpy as np

    return [float(v).hex() for v in np.asarray(x, dtype=np.float64).ravel()]


def _indices(obj) -> dict:
    """name -> value of a Metrics / partial-indices object of either version."""
    if hasattr(obj, "indices"):  # 0.3 Metrics
        return dict(obj.indices.items())
    if hasattr(obj, "items"):  # 0.3 Indices
        return dict(obj.items())
    return {k: v for k, v in obj._asdict().items() if k not in ("ok", "fail_time", "fail_reason", "partial")}


def fingerprint(duration: float) -> dict:
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    import quadjax as qj

    runs = {}
    for label, sets in cases(duration):
        cfg = qj.Config()
        for k, v in sets.items():
            cfg = cfg.set(k, v)
        r = qj.simulate(cfg)
        m = r.metrics
        vals = {f"index.{k}": _hex(v) for k, v in _indices(m).items()}
        vals.update({f"partial.{k}": _hex(v) for k, v in _indices(m.partial).items()})
        vals["ok"] = [str(bool(np.asarray(m.ok)))]
        vals["fail_time"] = _hex(m.fail_time)
        vals["fail_reason"] = [str(int(np.asarray(m.fail_reason)))]
        for path, leaf in jax.tree_util.tree_leaves_with_path(r.log):
            vals["logsum" + jax.tree_util.keystr(path)] = _hex(np.sum(np.asarray(leaf, dtype=np.float64), axis=0))
        runs[label] = vals
        print(f"{label:32s} ok={vals['ok'][0]:5s} {len(vals)} values", flush=True)
    return dict(quadjax=qj.__version__, jax=jax.__version__, duration=duration, runs=runs)


def compare(a: dict, b: dict) -> int:
    bad = 0
    total = 0
    for label in sorted(set(a["runs"]) | set(b["runs"])):
        ra, rb = a["runs"].get(label), b["runs"].get(label)
        if ra is None or rb is None:
            print(f"{label}: only in {'B' if ra is None else 'A'}")
            bad += 1
            continue
        keys = set(ra) | set(rb)
        diff = sorted(k for k in keys if ra.get(k) != rb.get(k))
        n = sum(len(ra.get(k, ())) for k in keys)
        total += n
        bad += len(diff)
        print(f"{label:32s} {n:4d} values  {'identical' if not diff else 'DIFFER: ' + ', '.join(diff)}")
    print(f"{total} values compared ({a.get('quadjax')} vs {b.get('quadjax')}), {bad} mismatching entries")
    return 1 if bad else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", help="write the fingerprint JSON here")
    ap.add_argument("--duration", type=float, default=3.0, help="horizon of every run, s (default 3)")
    ap.add_argument("--compare", nargs=2, metavar=("A", "B"), help="compare two fingerprint files")
    args = ap.parse_args(argv)
    if args.compare:
        with open(args.compare[0]) as fa, open(args.compare[1]) as fb:
            return compare(json.load(fa), json.load(fb))
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    if hasattr(os, "sched_setaffinity"):  # one intra-op thread: see the module docstring
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    fp = fingerprint(args.duration)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(fp, f, indent=1)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
