"""Every core of the machine: CPU devices and batches sharded over them.

XLA's CPU client runs one program on one *device*, and a vmapped batch on one device
uses roughly one core.  ``use_all_cores()`` asks JAX for one CPU device per core (the
``jax_num_cpu_devices`` option, which must be set before JAX starts its backend: call it
first thing, right after ``import quadjax``; the command line does it for you, see
``--devices``), and ``run_batch`` / ``shard_batch`` split a batch over the devices with a
``NamedSharding`` on a 1-D mesh.  Nothing here assumes a CPU: on a GPU or TPU the batch is
split over ``jax.local_devices()`` the same way.

The numbers do not depend on the device count: every device gets a batch that is a
multiple of ``LANE`` members (padded with copies of the first member and cut off again),
and XLA's CPU code then rounds every member identically (``docs/reliability.md``).  One
trap: XLA compiles a sharded program through other passes than a one-device one; the scan
comes out the same, but after it ``x / n`` (the metrics' means) is rewritten as
``x * (1/n)`` in one and not in the other.  So the sweep runs the scan sharded and the
metrics (``finalize``) in a one-device program (``run_batch(..., finish=...)`` does the
same); ``tests/test_devices.py`` compares one and two devices byte for byte.
"""

from __future__ import annotations

import functools
import os
import re

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .core._resources import release_if_near_limit

__all__ = [
    "LANE",
    "BLOCK",
    "batched",
    "use_all_cores",
    "setup_devices",
    "available_cores",
    "device_count",
    "padded_size",
    "batch_sharding",
    "shard_batch",
    "run_batch",
]

#: Every compiled call's per-device batch is a multiple of this many members: XLA's CPU
#: code then rounds each member identically whatever the batch (docs/reliability.md).
LANE = 8

#: On a CPU each device runs its members in blocks of this many (a multiple of ``LANE``),
#: one block after the other: a block's per-step working set stays in the core's cache.
#: Measured +7-15 % at batch 4096 (``benchmarks/README.md``), bit-identical (tested).
BLOCK = 512

_ENV = "QUADJAX_DEVICES"


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity, e.g. a SLURM allocation;
    ``os.cpu_count()`` where affinity is unknown)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _accelerator_requested() -> bool:
    plats = jax.config.jax_platforms or os.environ.get("JAX_PLATFORMS", "")  # type: ignore[attr-defined]  # jax declares its options at run time
    first = plats.split(",")[0].strip().lower() if plats else ""
    return first not in ("", "cpu")


def _forced_by_flags() -> int:
    """The device count an explicit ``--xla_force_host_platform_device_count`` asks for (0: none)."""
    m = re.search(r"xla_force_host_platform_device_count=(\d+)", os.environ.get("XLA_FLAGS", ""))
    return int(m.group(1)) if m else 0


def use_all_cores(n: int | None = None) -> int:
    """One JAX CPU device per core (or ``n`` devices); returns the CPU device count asked for.

    ``n=None`` takes ``$QUADJAX_DEVICES`` if set, else the available cores; it leaves an
    explicit ``XLA_FLAGS=--xla_force_host_platform_device_count=...`` or an earlier
    ``jax_num_cpu_devices`` setting alone (and returns that count).  When the platform is
    a GPU/TPU (``JAX_PLATFORMS``) it does nothing and returns 0.  It never starts JAX's
    backend itself.  JAX fixes the device count when its backend starts (the first array
    or ``jax.devices()``): after that, asking for a different count raises
    ``RuntimeError``; asking for the current one is fine.
    """
    if n is None and os.environ.get(_ENV, "").strip():
        n = _env_devices()
    if _accelerator_requested():
        return 0
    if n is None:
        preset = _forced_by_flags() or max(0, int(jax.config.jax_num_cpu_devices))  # type: ignore[attr-defined]  # jax declares its options at run time
        if preset:
            return preset
        n = available_cores()
    if int(n) < 1:
        raise ValueError(f"use_all_cores: n = {n!r}, must be an integer >= 1")
    n = int(n)
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:
        have = len(jax.devices("cpu"))
        if have != n:
            raise RuntimeError(
                f"use_all_cores({n}): JAX has already started with {have} CPU device(s); "
                "call quadjax.parallel.use_all_cores() before any JAX computation "
                f"(or set {_ENV}={n} / XLA_FLAGS=--xla_force_host_platform_device_count={n})"
            ) from None
    return n


def setup_devices(n: int | None = None) -> int:
    """What the command line does first (``--devices N``): ``use_all_cores(n)``.  Without
    an explicit ``n``, a JAX backend that has already started (``quadjax.cli._cli.main`` called
    from a program that computed something) is left as it is."""
    if n is not None:
        return use_all_cores(n)
    try:
        return use_all_cores()
    except RuntimeError:
        return len(jax.devices("cpu"))


def _env_devices() -> int:
    raw = os.environ[_ENV].strip()
    try:
        n = int(raw)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"{_ENV}={raw!r}: must be an integer >= 1")
    return n


def _devices():
    return jax.local_devices()


def device_count() -> int:
    """The devices a batch is split over (``jax.local_devices()``)."""
    return len(_devices())


def padded_size(n: int, devices: int | None = None) -> int:
    """``n`` rounded up to a multiple of ``LANE`` members per device."""
    step = LANE * (devices or device_count())
    return max(step, (n + step - 1) // step * step)


def _pad(x, size: int):
    x = np.asarray(x)
    if x.shape[0] == size:
        return x
    return np.concatenate([x, np.repeat(x[:1], size - x.shape[0], axis=0)])


def batch_sharding():
    """The ``NamedSharding`` of a batch over this process's devices (1-D mesh
    ``("batch",)``), or ``None`` with one device.  On a Dask cluster each worker
    process shards its own chunks over its own local devices (no collectives)."""
    devs = _devices()
    if len(devs) < 2:
        return None
    return NamedSharding(Mesh(np.asarray(devs), ("batch",)), PartitionSpec("batch"))


def shard_batch(x, size: int | None = None):
    """A batched pytree (leading axis = members) padded to ``size`` (default
    ``padded_size``) with copies of its first member and placed across the devices.
    Returns ``(sharded pytree, number of real members)``."""
    leaves = jax.tree_util.tree_leaves(x)
    if not leaves:
        raise ValueError("shard_batch: empty pytree")
    n = int(np.shape(leaves[0])[0])
    size = size or padded_size(n)
    padded = jax.tree_util.tree_map(lambda a: _pad(a, size), x)
    sharding = batch_sharding()
    if sharding is None:
        return jax.tree_util.tree_map(jax.numpy.asarray, padded), n
    return jax.device_put(padded, sharding), n


def _per_device(fn, block: int, on_cpu: bool):
    """``vmap(fn)`` over one device's members; on a CPU in blocks of ``block``."""

    def local(*xs):
        n = int(np.shape(jax.tree_util.tree_leaves(xs)[0])[0])
        if n % LANE:
            raise ValueError(
                f"batched: {n} members on a device, not a multiple of LANE = {LANE}; "
                "pad the batch with quadjax.parallel.shard_batch (run_batch does)"
            )
        if on_cpu and block and n > block:
            return jax.lax.map(lambda a: fn(*a), xs, batch_size=block)
        return jax.vmap(fn)(*xs)

    return local


@functools.lru_cache(maxsize=64)
def batched(fn, block: int | None = None):
    """``jit(vmap(fn))`` split over this process's devices (``shard_map`` over the 1-D
    ``("batch",)`` mesh of ``batch_sharding``), each device running its members in
    blocks of ``block`` (default ``BLOCK``; 0: one vmap) on a CPU.  The arguments' leading axis is the
    members, a multiple of ``LANE`` per device (``shard_batch`` pads it); every output
    leaf has the members first.  The numbers are those of ``jax.jit(jax.vmap(fn))``, bit
    for bit (``tests/test_devices.py``)."""
    block = BLOCK if block is None else int(block)
    if block < 0 or block % LANE:
        raise ValueError(f"batched: block = {block}, must be a multiple of LANE = {LANE} (0: no blocks)")
    devs = _devices()
    local = _per_device(fn, block, devs[0].platform == "cpu")
    sharding = batch_sharding()
    if sharding is None:
        return jax.jit(local)
    spec = sharding.spec
    return jax.jit(jax.shard_map(local, mesh=sharding.mesh, in_specs=spec, out_specs=spec, check_vma=False))


@functools.lru_cache(maxsize=64)
def _compiled(fn):
    return jax.jit(jax.vmap(fn))


def run_batch(fn, *batched_args, finish=None, size: int | None = None):
    """``jax.vmap(fn)(*batched_args)``, compiled once per ``fn`` and split over every
    device.  Every leaf of the arguments has the members on its leading axis (pass NumPy
    arrays: they are padded on the host).

    ``finish``: an optional per-member function applied to ``fn``'s output in a second,
    one-device program.  The scan itself gives the same bits on any number of devices,
    but XLA compiles a sharded program through other passes, and an operation after the
    scan (``x / n`` in the metrics) may then round differently; so let ``fn`` return
    ``simulate(...).final`` (or ``.final.acc``) and ``finish`` compute what follows, as the
    sweep does (``_sweep``).  ``size``: the padded batch (default ``padded_size``), e.g.
    one size for every chunk of a sweep so that all chunks share one compiled program."""
    args, n = shard_batch(batched_args, size)
    release_if_near_limit()
    out = batched(fn)(*args)
    if finish is not None:
        out = _compiled(finish)(jax.device_put(out, _devices()[0]))
    return jax.tree_util.tree_map(lambda a: a[:n], out)
