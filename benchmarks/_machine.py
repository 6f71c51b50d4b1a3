"""Helpers shared by the benchmark scripts."""

import os


def log(msg: str = "") -> None:
    print(msg, flush=True)


def machine_busy_seconds() -> float:
    """CPU-seconds spent by everything on the machine (all CPUs), from /proc/stat."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:9]]
    except OSError:
        return float("nan")
    return (sum(v) - v[3] - v[4]) / os.sysconf("SC_CLK_TCK")


def write_json(path, obj) -> None:
    """A results file in strict JSON (``quadjax.config.dumps_strict``: a non-finite number is
    written as ``null``), so that every JSON the project writes parses with a strict parser."""
    from quadjax.config import dumps_strict

    path.write_text(dumps_strict(obj, indent=1))


def own_cpu_seconds() -> float:
    """CPU-seconds spent by this process and its children."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def timed(call) -> tuple[float, float, object]:
    """``(wall seconds, other processes' CPUs during the call, call())``: the machine's busy
    time minus this process's, per wall second, clipped to ``[0, cpu_count]``."""
    import time

    b0, c0, t0 = machine_busy_seconds(), own_cpu_seconds(), time.perf_counter()
    out = call()
    wall = time.perf_counter() - t0
    others = (machine_busy_seconds() - b0 - (own_cpu_seconds() - c0)) / wall
    return wall, float(min(max(others, 0.0), os.cpu_count() or 1)), out
