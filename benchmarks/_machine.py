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
