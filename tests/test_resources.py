"""Compiled-program housekeeping (``quadjax.core._resources``): past the kernel's limit on
memory mappings XLA's next compile segfaults, so the compiling entry points drop the
compiled programs before that."""

import jax
import jax.numpy as jnp
import pytest

from quadjax.core import _resources

pytestmark = pytest.mark.skipif(_resources.map_limit() is None, reason="needs Linux /proc")


def _compile_distinct(n):
    fns = [jax.jit(lambda x, i=i: jnp.sin(x) * i + jnp.cos(x * (i + 1))) for i in range(n)]
    for f in fns:
        f(jnp.ones(3)).block_until_ready()
    return fns


def test_counts_are_read_from_proc():
    with open("/proc/self/maps") as f:
        lines = len(f.readlines())
    count = _resources.map_count()
    assert abs(count - lines) < 50  # the two reads are a few allocations apart
    assert _resources.map_limit() > 0


def test_below_the_limit_nothing_is_released():
    before = _resources.releases()
    assert not _resources.release_if_near_limit(1.0, force=True)  # count <= limit always
    assert _resources.releases() == before


def test_near_the_limit_the_compiled_programs_are_dropped_and_recompile():
    fns = _compile_distinct(60)  # alive: their programs stay mapped until released
    held = _resources.map_count()
    before = _resources.releases()
    assert _resources.release_if_near_limit(0.0, force=True)
    assert _resources.releases() == before + 1
    assert _resources.map_count() <= held - 60  # at least one mapping per program went
    assert float(fns[7](jnp.ones(3))[0]) == pytest.approx(float(jnp.sin(1.0) * 7 + jnp.cos(8.0)))


def test_unforced_looks_at_most_once_per_interval(monkeypatch):
    monkeypatch.setattr(_resources, "INTERVAL", 1e9)
    _resources.release_if_near_limit(1.0, force=True)  # now: just looked
    assert not _resources.release_if_near_limit(0.0)  # within INTERVAL: does not look


def test_a_worker_thread_never_drops_the_programs(monkeypatch):
    """Only the main thread drops compiled programs: a compare worker thread must not clear
    the caches while another thread compiles."""
    import threading

    from quadjax.core import _resources

    monkeypatch.setattr(_resources, "map_limit", lambda: 100)
    monkeypatch.setattr(_resources, "map_count", lambda: 99)
    cleared = []
    monkeypatch.setattr(_resources.jax, "clear_caches", lambda: cleared.append(1))
    got = []
    t = threading.Thread(target=lambda: got.append(_resources.release_if_near_limit(force=True)))
    t.start()
    t.join()
    assert got == [False] and cleared == []
    assert _resources.release_if_near_limit(force=True) is True and cleared == [1]
