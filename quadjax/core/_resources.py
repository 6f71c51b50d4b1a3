"""Compiled-program housekeeping.

XLA's CPU backend maps memory for every compiled program it keeps (about three
mappings each: code, read-only data, data), and JAX keeps every program it compiled
while the function that compiled it lives (a module-level ``jax.jit`` lives for the whole
process).  A process that compiles many thousands of distinct programs (a long notebook
session of studies over static choices, a test suite) therefore reaches the kernel's
limit on a process's memory mappings (Linux ``vm.max_map_count``, 65530 by default).
Past it the next compile does not fail cleanly: ``mmap`` fails inside LLVM and the
process dies with a segmentation fault.

``release_if_near_limit`` prevents that: when this process holds more than ``FRACTION``
of the limit, it drops every compiled program (``jax.clear_caches()``; a program is
compiled again when next used, so only time is lost, never a number) and logs once that
it did.  The entry points that compile (``core._simulate.run``, ``parallel.run_batch``)
call it; it reads ``/proc/self/maps`` at most once every ``INTERVAL`` seconds, and does
nothing where there is no ``/proc`` (not Linux)."""

from __future__ import annotations

import gc
import logging
import threading
import time

import jax

__all__ = ["FRACTION", "INTERVAL", "map_count", "map_limit", "release_if_near_limit", "releases"]

#: Release when the mappings exceed this fraction of ``vm.max_map_count``.
FRACTION = 0.5
#: Look at most this often [s].
INTERVAL = 1.0

_log = logging.getLogger("quadjax")
_state: dict[str, float] = {"last": -float("inf")}
_releases = [0]


def map_limit() -> int | None:
    """The kernel's per-process limit on memory mappings, or None where unknown."""
    try:
        with open("/proc/sys/vm/max_map_count") as f:
            return int(f.read().split()[0])
    except (OSError, ValueError, IndexError):
        return None


def map_count() -> int | None:
    """How many memory mappings this process holds, or None where unknown."""
    try:
        with open("/proc/self/maps", "rb") as f:
            return sum(1 for _ in f)
    except OSError:
        return None


def releases() -> int:
    """How many times this process dropped its compiled programs."""
    return _releases[0]


def release_if_near_limit(fraction: float = FRACTION, *, force: bool = False) -> bool:
    """Drop every compiled program if this process's memory mappings exceed ``fraction``
    of the kernel's limit; True if it did.  Looks at most once every ``INTERVAL`` seconds
    unless ``force``.  Only in the main thread: another thread may be compiling while one
    of ``compare``'s worker threads runs, and its programs must not vanish under it."""
    if threading.current_thread() is not threading.main_thread():
        return False
    now = time.monotonic()
    if not force and now - _state["last"] < INTERVAL:
        return False
    _state["last"] = now
    limit, count = map_limit(), map_count()
    if limit is None or count is None or count <= fraction * limit:
        return False
    jax.clear_caches()
    gc.collect()
    _releases[0] += 1
    after = map_count()
    (_log.warning if _releases[0] == 1 else _log.info)(
        "quadjax: this process held %d memory mappings of the kernel's %d (vm.max_map_count), "
        "mostly compiled programs; past the limit XLA crashes, so every compiled program was "
        "dropped (%s mappings now) and will be compiled again when used",
        count,
        limit,
        after,
    )
    return True
