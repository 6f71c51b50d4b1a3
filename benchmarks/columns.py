"""Memory and time to assemble a sweep table of 10**6 rows x all columns, and to write it
as CSV and Parquet: the column table (``quadjax.studies._sweep._table`` -> ``SweepResult`` of NumPy
columns) against the former list-of-rows assembly (reproduced below), same chunk matrices.

Not a test: it prints and writes ``results/columns.json``.  Each step runs in a fresh
process; its memory is the growth of the peak resident set over the resident set before
the step (the chunk matrices, or the table being written, are already there).  Linux only
(``/proc/self/status``).

    python benchmarks/columns.py [--rows 1000000] [--no-old]
"""

from __future__ import annotations

import argparse
import importlib.util
import math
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
COLUMNS = 2 + 2 + 17 + 1  # mechanism, member, two swept keys, the 17 METRIC_COLUMNS, status


def chunks(rows: int, chunk: int = 4096, seed: int = 0):
    """A sweep's per-chunk metric matrices (one mechanism), 1 % of the members diverged."""
    from quadjax.core._metrics import METRIC_COLUMNS

    rng = np.random.default_rng(seed)
    out, fi, fr = [], METRIC_COLUMNS.index("fail_time"), METRIC_COLUMNS.index("fail_reason")
    for lo in range(0, rows, chunk):
        m = rng.random((min(chunk, rows - lo), len(METRIC_COLUMNS)))
        bad = rng.random(m.shape[0]) < 0.01
        m[:, fi], m[:, fr] = np.where(bad, 3.0, np.inf), np.where(bad, 1.0, 0.0)
        out.append(m)
    return out


def old_table(results: dict, points: np.ndarray, keys) -> tuple[list, list]:
    """The former assembly: a Python list per row (quadjax 0.2's ``_sweep._table``)."""
    from quadjax.core._metrics import FAIL_REASONS, METRIC_COLUMNS

    columns = ["mechanism", "member", *keys, *METRIC_COLUMNS, "status"]
    fi, fr = METRIC_COLUMNS.index("fail_time"), METRIC_COLUMNS.index("fail_reason")
    rows = []
    for mech, parts in results.items():
        mat = np.concatenate(parts, axis=0)
        for i in range(points.shape[0]):
            status = "ok" if math.isinf(mat[i, fi]) else "diverged"
            metrics = mat[i].tolist()
            metrics[fr] = FAIL_REASONS[int(metrics[fr])]
            rows.append([mech, i, *points[i].tolist(), *metrics, status])
    return columns, rows


def _status(field: str) -> float:
    """A /proc/self/status field in MB (VmRSS, VmHWM)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1e3
    return float("nan")


def old_csv(columns, rowlist, path: Path) -> None:
    """The former writer: ``repr`` of each float of each row list, through the csv module."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rowlist:
        w.writerow([repr(float(x)) if isinstance(x, (float, np.floating)) else x for x in r])
    path.write_text(buf.getvalue())


def step(name: str, rows: int, tmp: Path) -> dict:
    """One measured step, in this (fresh) process: seconds, and the growth of the peak
    resident memory over the resident memory before the step (MB)."""
    from quadjax.studies._sweep import _Plan, _table

    keys = ["mechanism.alpha_p", "reference.omega_n"]
    points = np.random.default_rng(1).random((rows, 2))
    results = {"mit_hosm": chunks(rows)}
    plan = _Plan(keys, points, 4096, np.dtype("float32"), None)
    if name == "new_assemble":
        fn = lambda: _table(results, plan)  # noqa: E731
    elif name.startswith("new_"):
        res = _table(results, plan)
        fn = (
            (lambda: res.write_csv(tmp / "new.csv"))
            if name == "new_csv"
            else (lambda: res.to_parquet(tmp / "new.parquet"))
        )
    elif name == "old_assemble":
        fn = lambda: old_table(results, points, keys)  # noqa: E731
    else:
        columns, rowlist = old_table(results, points, keys)
        fn = lambda: old_csv(columns, rowlist, tmp / "old.csv")  # noqa: E731
    before = _status("VmRSS")
    t0, c0 = time.perf_counter(), time.process_time()
    fn()
    return dict(
        step=name,
        rows=rows,
        seconds=time.perf_counter() - t0,
        cpu_seconds=time.process_time() - c0,
        peak_growth_mb=_status("VmHWM") - before,
    )


def run_step(name: str, rows: int) -> dict:
    import json
    import subprocess

    p = subprocess.run(
        [sys.executable, __file__, "--step", name, "--rows", str(rows)],
        capture_output=True,
        text=True,
        env=dict(os.environ, PYTHONPATH=os.pathsep.join([str(HERE.parent), os.environ.get("PYTHONPATH", "")])),
    )
    if p.returncode:
        raise RuntimeError(p.stderr[-2000:])
    return json.loads(p.stdout.strip().splitlines()[-1])


def main() -> None:
    import json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=10**6)
    ap.add_argument(
        "--old", action=argparse.BooleanOptionalAction, default=True, help="also the former list-of-rows assembly"
    )
    ap.add_argument("--step", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--json", default=str(HERE / "results" / "columns.json"))
    a = ap.parse_args()
    if a.step:
        with tempfile.TemporaryDirectory() as d:
            print(json.dumps(step(a.step, a.rows, Path(d))))
        return
    busy0, wall0 = machine_busy_seconds(), time.monotonic()
    names = ["new_assemble", "new_csv"] + (["new_parquet"] if importlib.util.find_spec("pyarrow") else [])
    names += ["old_assemble", "old_csv"] if a.old else []
    out = {}
    for name in names:
        out[name] = run_step(name, a.rows)
        log(
            f"{name:<13} {a.rows} rows x {COLUMNS} columns: {out[name]['seconds']:7.2f} "
            f"s wall, {out[name]['cpu_seconds']:7.2f} s CPU, "
            f"peak memory +{out[name]['peak_growth_mb']:.0f} MB"
        )
    load = (machine_busy_seconds() - busy0) / (time.monotonic() - wall0)
    log(f"machine: {os.cpu_count()} CPUs, busy {load:.2f} CPUs on average during the run (this benchmark ~1)")
    write_json(
        Path(a.json),
        dict(
            steps=out,
            rows=a.rows,
            columns=COLUMNS,
            machine_busy_cpus=load,
            cpus=os.cpu_count(),
            python=platform.python_version(),
            numpy=np.__version__,
            note="each step in a fresh process; peak growth = VmHWM after - VmRSS before; single runs",
        ),
    )


if __name__ == "__main__":
    main()
