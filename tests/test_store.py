"""The sweep store cannot lie: damaged, foreign or orphan chunks are never reused, one
writer at a time, kill -9 / SIGINT at random moments then --resume give the table of an
uninterrupted run, and a member's row does not depend on the batching."""

import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import quadjax as qj
from quadjax import ConfigError, SweepParam, SweepSpec, sweep
from quadjax.studies._store import chunk_header, read_chunk, write_chunk  # fault injection needs the file format

SPEC = """
preset = "paper"
mechanisms = ["mit_sm"]
[set]
"sim.duration" = 0.2
[params."adapt.gamma_p"]
low = 1e3
high = 1e5
scale = "log"
num = 8
"""


def _cfg(duration=0.2):
    return qj.apply_overrides(qj.paper("mit_sm"), {"sim.duration": duration})


def _spec(values, mech="mit_sm"):
    return SweepSpec((SweepParam("adapt.gamma_p", values=tuple(values)),), mechanisms=(mech,))


VALUES = tuple(np.geomspace(1e3, 1e5, 6))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    d = tmp_path_factory.mktemp("ref") / "full"
    sweep(_cfg(), _spec(VALUES), d, chunk=2, progress=False)
    return d


def _truncate(p, other):
    p.write_bytes(p.read_bytes()[:100])


def _garbage(p, other):
    p.write_bytes(os.urandom(len(p.read_bytes())))


def _swap(p, other):
    shutil.copy(other, p)


def _flip(p, other):
    raw = bytearray(p.read_bytes())
    raw[200] ^= 0x10  # inside the data block
    p.write_bytes(bytes(raw))


def _nan(p, other):  # right shape, a consistent header and checksum, but NaN metrics
    data, head = read_chunk(p)
    bad = np.full_like(data, np.nan)
    write_chunk(
        p, bad, chunk_header(head["work"], head["mechanism"], head["chunk"], head["lo"], head["hi"], head["dtype"], bad)
    )


@pytest.mark.parametrize("fault", [_truncate, _garbage, _swap, _flip, _nan], ids=lambda f: f.__name__[1:])
def test_damaged_chunk_is_named_and_recomputed(tmp_path, reference, fault, capsys):
    d = tmp_path / "run"
    shutil.copytree(reference, d)
    (d / "results.csv").unlink()
    target, other = d / "chunks" / "mit_sm_000001.npy", d / "chunks" / "mit_sm_000002.npy"
    fault(target, other)
    sweep(_cfg(), _spec(VALUES), d, chunk=2, progress=False, resume=True)
    err = capsys.readouterr().err
    assert err.count("warning: chunk") == 1 and str(target) in err
    assert (d / "results.csv").read_text() == (reference / "results.csv").read_text()
    assert read_chunk(target)[0].shape == (2, len(qj.studies.METRIC_COLUMNS))


def test_orphan_chunks_and_damaged_manifest_are_refused(tmp_path, reference):
    d = tmp_path / "run"
    shutil.copytree(reference, d)
    (d / "manifest.json").unlink()
    for resume in (False, True):
        with pytest.raises(ConfigError, match="chunk files but no manifest.json.*remove its chunks"):
            sweep(_cfg(), _spec(VALUES[:4]), d, chunk=2, progress=False, resume=resume)
    (d / "manifest.json").write_text('{"kind": "quadjax-sweep", "spec": ')
    with pytest.raises(ConfigError, match="manifest.json.*damaged or unreadable"):
        sweep(_cfg(), _spec(VALUES), d, chunk=2, progress=False, resume=True)


def test_rows_do_not_depend_on_batching(tmp_path):
    cfg = _cfg(0.3)
    vals = tuple(np.geomspace(1e3, 1e5, 13))
    tables = {}
    for chunk in (1, 3, 4, 7, 8, 13, 64):
        tables[chunk] = sweep(cfg, _spec(vals), tmp_path / f"c{chunk}", chunk=chunk, progress=False)
    texts = {c: (tmp_path / f"c{c}" / "results.csv").read_text() for c in tables}
    assert len(set(texts.values())) == 1, {c: t[-200:] for c, t in texts.items()}
    # a diverging member in the batch leaves the others' rows bit-identical
    hosm = qj.apply_overrides(qj.paper("mit_hosm"), {"sim.duration": 1.5})
    sp = lambda a: SweepSpec((SweepParam("mechanism.alpha_p", values=a),), mechanisms=("mit_hosm",))  # noqa: E731
    four = sweep(hosm, sp((0.005, 0.01, 0.02, 0.008)), None, chunk=8, progress=False)
    five = sweep(hosm, sp((0.005, 0.01, 0.02, 0.008, 50.0)), None, chunk=8, progress=False)
    assert list(five.column("status")) == ["ok"] * 4 + ["diverged"]
    assert five.rows[:4] == four.rows


def test_robustness_resume_recomputes_a_corrupted_chunk(tmp_path, capsys):
    cfg = _cfg(0.2)
    perturbs = [qj.studies.parse_perturbation("mass=±20%")]
    a = qj.robustness(cfg, perturbs, 4, mechanisms=["mit_sm"], out=tmp_path / "r", chunk=2, progress=False)
    first = (tmp_path / "r" / "results.csv").read_text()
    target = tmp_path / "r" / "chunks" / "mit_sm_000000.npy"
    _flip(target, None)
    b = qj.robustness(cfg, perturbs, 4, mechanisms=["mit_sm"], out=tmp_path / "r", chunk=2, progress=False, resume=True)
    assert str(target) in capsys.readouterr().err
    assert (tmp_path / "r" / "results.csv").read_text() == first and a.result.rows == b.result.rows


# ---------------------------------------------------------------- processes


def _cli(spec, out, *extra, throttle=None):
    env = dict(os.environ)
    if throttle:
        env["QUADJAX_SWEEP_THROTTLE"] = str(throttle)
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "quadjax.cli._cli",
            "sweep",
            str(spec),
            "--out",
            str(out),
            "--chunk",
            "1",
            "--quiet",
            *extra,
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_locked(out, p, timeout=120):
    """Until ``p`` holds the lock of ``out`` (it is inside ``sweep``)."""
    deadline = time.time() + timeout
    while time.time() < deadline and p.poll() is None:
        lock = out / ".lock"
        if lock.exists() and f"pid {p.pid} " in lock.read_text():
            return
        time.sleep(0.02)
    raise AssertionError(f"process {p.pid} never locked {out}: {p.poll()}")


@pytest.fixture(scope="module")
def cli_reference(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    (d / "spec.toml").write_text(SPEC)
    p = _cli(d / "spec.toml", d / "full")
    assert p.wait(timeout=300) == 0, p.stderr.read()
    return d / "spec.toml", (d / "full" / "results.csv").read_text()


def test_second_writer_is_refused_naming_the_holder(tmp_path, cli_reference):
    spec, _ = cli_reference
    out = tmp_path / "o"
    p = _cli(spec, out, throttle=5.0)
    try:
        _wait_locked(out, p)
        cfg, sp = qj.studies.load_sweep_spec(spec)
        with pytest.raises(ConfigError, match=rf"in use by another sweep \(pid {p.pid} on host .* since "):
            sweep(cfg, sp, out, chunk=1, progress=False, resume=True)
    finally:
        p.kill()
        p.wait()


def test_kill_9_at_random_moments_then_resume(tmp_path, cli_reference):
    spec, full = cli_reference
    out, rng = tmp_path / "k", np.random.default_rng(20261216)
    early = 0
    for i in range(10):  # each run resumes the previous one's store and is killed at a random moment
        p = _cli(spec, out, *(["--resume"] if i else []), throttle=1.0)
        time.sleep(rng.uniform(0.5, 4.0))
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=30)
        if (out / "results.csv").exists():  # it finished before the kill: the table is already right
            assert (out / "results.csv").read_text() == full
        else:
            early += 1
    assert early >= 3, early  # kills landed before the end (a quiet machine finishes sooner)
    p = _cli(spec, out, "--resume")
    assert p.wait(timeout=300) == 0, p.stderr.read()
    assert (out / "results.csv").read_text() == full


def test_sigint_exits_130_and_resume_completes(tmp_path, cli_reference):
    spec, full = cli_reference
    out, rng = tmp_path / "i", np.random.default_rng(7)
    for i in range(3):
        p = _cli(spec, out, *(["--resume"] if i else []), throttle=0.5)
        _wait_locked(out, p)
        time.sleep(rng.uniform(0.0, 2.0))  # the first compile takes a few seconds
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
        assert p.returncode == 130, (p.returncode, err[-2000:])
        assert "Traceback" not in err and "interrupted" in err
    p = _cli(spec, out, "--resume")
    assert p.wait(timeout=300) == 0, p.stderr.read()
    assert (out / "results.csv").read_text() == full


def test_sigint_at_20_random_moments_never_crashes(tmp_path, cli_reference):
    """SIGINT at 20 seeded random moments of a sweep (0–4 s after it took its directory's
    lock: the first compile and the chunks; four processes at a time): every one ends with
    exit 130 (or 0 if it had finished), never a crash (a negative exit code: a signal such
    as SIGSEGV) and never a traceback; whatever it left is a store a resume accepts.
    (Before the sweep starts — while Python imports JAX — an interrupt is Python's own.)"""
    spec, full = cli_reference
    rng = np.random.default_rng(20)
    moments = rng.uniform(0.0, 4.0, 20)
    for batch in range(5):
        procs = []
        for j in range(4):
            out = tmp_path / f"s{batch}_{j}"
            procs.append((out, _cli(spec, out, throttle=0.3), moments[4 * batch + j]))
        for out, p, _at in procs:
            _wait_locked(out, p)
        t0 = time.time()
        for _out, p, at in sorted(procs, key=lambda x: x[2]):
            time.sleep(max(0.0, at - (time.time() - t0)))
            p.send_signal(signal.SIGINT)
        for _out, p, at in procs:
            _, err = p.communicate(timeout=120)
            assert p.returncode in (0, 130), (at, p.returncode, err[-2000:])
            assert "Traceback" not in err, (at, err[-2000:])
    p = _cli(spec, tmp_path / "s4_3", "--resume")  # the last interrupted store resumes to the right table
    assert p.wait(timeout=300) == 0, p.stderr.read()
    assert (tmp_path / "s4_3" / "results.csv").read_text() == full
