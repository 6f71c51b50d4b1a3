"""Studies on a Dask cluster (``--dask``, ``executor=``): the table is byte-identical to a
one-process run, also when a worker is killed mid-sweep (its tasks rerun elsewhere) and
when the client itself is killed and the sweep resumed; bad ``--dask`` values, an
unreachable scheduler and workers of another version are one error line before anything
runs; the table's columns and its CSV bytes."""

import json
import os
import random
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import jax
import numpy as np
import pytest

distributed = pytest.importorskip("distributed")
psutil = pytest.importorskip("psutil")  # a dependency of distributed

import quadjax as qj  # noqa: E402
from quadjax import ConfigError, sweep  # noqa: E402
from quadjax.studies import load_sweep_spec  # noqa: E402
from quadjax.studies._table import SweepResult  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

SPEC_TEXT = """
preset = "paper"
mechanisms = ["mit", "mit_hosm"]
design = "lhs"
samples = 24
seed = 7
[set]
"sim.duration" = 0.4
[params."adapt.gamma_p"]
low = 1e3
high = 1e5
scale = "log"
[params."quad.c1"]
low = 0.1
high = 1.0
"""
CHUNKS = 12  # 2 mechanisms x 24 members / chunk 4
THROTTLE = "0.4"  # seconds per chunk on the workers: a kill lands mid-sweep


def _env(**extra):
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "QUADJAX_DEVICES")}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return dict(env, **extra)


def _cli(*args, env=None):
    return subprocess.Popen(
        [sys.executable, "-m", "quadjax.cli._cli", *map(str, args)],
        env=env or _env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _done(p, timeout=400):
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
        pytest.fail(f"timed out:\n{err[-3000:]}")
    return p.returncode, out, err


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("spec") / "spec.toml"
    path.write_text(SPEC_TEXT)
    return path


@pytest.fixture(scope="module")
def reference(spec_file, tmp_path_factory):
    """The one-process table (float64: conftest enables x64), chunk 4."""
    cfg, spec = load_sweep_spec(spec_file)
    out = tmp_path_factory.mktemp("ref") / "one"
    sweep(cfg, spec, out, chunk=4, progress=False)
    return (out / "results.csv").read_bytes()


@pytest.fixture(scope="module")
def cluster():
    """Two worker processes, one thread each, chunks slowed down by THROTTLE."""
    old = os.environ.get("QUADJAX_SWEEP_THROTTLE")
    os.environ["QUADJAX_SWEEP_THROTTLE"] = THROTTLE  # inherited by the worker processes
    try:
        with (
            distributed.LocalCluster(
                n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=50
            ) as lc,
            distributed.Client(lc) as client,
        ):
            yield client
    finally:
        if old is None:
            os.environ.pop("QUADJAX_SWEEP_THROTTLE", None)
        else:
            os.environ["QUADJAX_SWEEP_THROTTLE"] = old


# ------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "value",
    [
        "local",
        "local:0",
        "local:x",
        "local:-1",
        "local:2000",
        "tcp://",
        "tcp://host:port",
        "http//x",
        "nosuchfile.json",
        "",
    ],
)
def test_malformed_dask_value_is_one_line_exit_2_nothing_written(tmp_path, capsys, spec_file, value):
    from quadjax.cli._cli import main
    from quadjax.studies._dask import parse_dask

    with pytest.raises(ConfigError, match="--dask"):
        parse_dask(value)
    out = tmp_path / "o"
    assert main(["sweep", str(spec_file), "--out", str(out), "--dask", value]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("quadjax: error: --dask") and "local:N" in err[0], err
    assert not out.exists()


def test_robustness_takes_the_same_option(tmp_path, capsys):
    from quadjax.cli._cli import main

    out = tmp_path / "r"
    assert main(["robustness", "--samples", "2", "--perturb", "ix=±10%", "--out", str(out), "--dask", "tcp://"]) == 2
    assert "--dask = 'tcp://'" in capsys.readouterr().err and not out.exists()


def test_well_formed_values_parse(tmp_path):
    from quadjax.studies._dask import parse_dask

    f = tmp_path / "scheduler.json"
    f.write_text("{}")
    assert parse_dask("local:3") == ("local", 3)
    assert parse_dask("tcp://10.0.0.1:8786") == ("address", "tcp://10.0.0.1:8786")
    assert parse_dask(str(f)) == ("file", str(f))


def test_unreachable_scheduler_is_one_line_before_anything_runs(tmp_path, spec_file):
    out = tmp_path / "o"
    t0 = time.monotonic()
    code, _, err = _done(
        _cli(
            "sweep",
            spec_file,
            "--out",
            out,
            "--dask",
            f"tcp://127.0.0.1:{_free_port()}",
            env=_env(QUADJAX_DASK_TIMEOUT="1"),
        ),
        timeout=120,
    )
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and "no scheduler answered within 1 s" in lines[0], err
    assert not out.exists() and time.monotonic() - t0 < 60


def test_workers_of_another_version_are_refused(cluster, monkeypatch):
    import quadjax._version as version
    from quadjax.studies._dask import check_workers, run_chunk, versions

    assert check_workers(cluster, "test") == 2
    monkeypatch.setattr(version, "__version__", "0.0.0+other")  # this process only; the workers keep theirs
    with pytest.raises(ConfigError, match=r"worker tcp://.* runs quadjax .*, this process quadjax 0\.0\.0\+other"):
        check_workers(cluster, "test")
    # a worker joining later is checked by each task, before it computes
    with pytest.raises(RuntimeError, match="the client quadjax 0.0.0"):
        cluster.submit(run_chunk, dict(versions=versions()), pure=False).result()


def test_executor_must_be_a_client(spec_file):
    cfg, spec = load_sweep_spec(spec_file)
    with pytest.raises(ConfigError, match="executor"):
        sweep(cfg, spec, None, chunk=4, progress=False, executor=object())


def test_a_jax_distributed_run_is_refused(spec_file, monkeypatch, tmp_path):
    cfg, spec = load_sweep_spec(spec_file)
    monkeypatch.setattr(jax, "process_count", lambda: 2)
    with pytest.raises(ConfigError, match="Dask cluster"):
        sweep(cfg, spec, tmp_path / "o", chunk=4, progress=False)
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------- byte-identical


def test_sweep_small_on_two_local_workers_is_byte_identical(tmp_path):
    """The Done-when command, literally: no --chunk.  The default chunk under --dask
    leaves 2 tasks per worker (256 members, 2 workers: chunk 64, 4 tasks), and a local
    --resume of the finished directory takes the manifest's chunk (not its own default)."""
    spec = ROOT / "examples" / "sweep_small.toml"
    a, b = tmp_path / "A", tmp_path / "B"
    pa = _cli("sweep", spec, "--out", a, "--dask", "local:2", "--quiet")
    pb = _cli("sweep", spec, "--out", b, "--quiet")
    for p in (pa, pb):
        code, _, err = _done(p)
        assert code == 0, err[-3000:]
    assert (a / "results.csv").read_bytes() == (b / "results.csv").read_bytes()
    assert len((a / "results.csv").read_text().splitlines()) == 257
    assert len(list((a / "chunks").glob("*.npy"))) == 4 and len(list((b / "chunks").glob("*.npy"))) == 1
    assert json.loads((a / "manifest.json").read_text())["chunk"] == 64
    code, _, err = _done(_cli("sweep", spec, "--out", a, "--resume", "--quiet"))
    assert code == 0, err[-3000:]
    assert (a / "results.csv").read_bytes() == (b / "results.csv").read_bytes()


def test_default_chunk_on_a_cluster_splits_the_work_for_every_worker(cluster):
    from quadjax.studies._dask import TASKS_PER_WORKER, cluster_chunk

    assert TASKS_PER_WORKER == 2
    assert cluster_chunk(4096, 256, cluster) == 64  # ceil(256 / (2 tasks x 2 workers))
    assert cluster_chunk(4096, 100, cluster) == 32  # ceil(100 / 4) = 25, up to a multiple of LANE = 8
    assert cluster_chunk(4096, 3, cluster) == 8  # at least one LANE
    assert cluster_chunk(16, 256, cluster) == 16  # the memory budget's chunk is an upper bound
    with pytest.raises(ConfigError, match="executor"):
        cluster_chunk(4096, 256, object())


def _kill_one_worker_when(client, out: Path, done: int, rng: random.Random, run: threading.Thread) -> int:
    """Once ``done`` chunk files exist, SIGKILL one worker process (chosen by ``rng``); its pid."""
    deadline = time.monotonic() + 300
    while len(list((out / "chunks").glob("*.npy"))) < done:
        assert time.monotonic() < deadline and run.is_alive(), "the sweep never got going"
        time.sleep(0.02)
    pids = sorted(client.run(os.getpid).values())
    victim = rng.choice(pids)
    os.kill(victim, signal.SIGKILL)
    return victim


def test_worker_killed_mid_sweep_table_byte_identical(cluster, spec_file, reference, tmp_path):
    rng = random.Random(20261221)
    cfg, spec = load_sweep_spec(spec_file)
    out, box = tmp_path / "dask", {}
    run = threading.Thread(
        target=lambda: box.update(res=sweep(cfg, spec, out, chunk=4, progress=False, executor=cluster))
    )
    run.start()
    victim = _kill_one_worker_when(cluster, out, rng.randint(1, 4), rng, run)
    at_kill = len(list((out / "chunks").glob("*.npy")))
    run.join(timeout=300)
    assert not run.is_alive() and "res" in box
    assert at_kill < CHUNKS  # the kill landed mid-sweep
    assert (out / "results.csv").read_bytes() == reference
    cluster.wait_for_workers(2, timeout=120)  # the nanny replaced the killed worker
    assert victim not in cluster.run(os.getpid).values()
    res = box["res"]
    assert isinstance(res.column("l2_e_pitch"), np.ndarray) and len(res) == 48
    # the robustness study goes through the same executor
    rep = qj.robustness(
        cfg,
        [qj.studies.parse_perturbation("ix=±20%")],
        4,
        mechanisms=["mit"],
        chunk=2,
        progress=False,
        executor=cluster,
        out=tmp_path / "rob",
    )
    one = qj.robustness(
        cfg,
        [qj.studies.parse_perturbation("ix=±20%")],
        4,
        mechanisms=["mit"],
        chunk=2,
        progress=False,
        out=tmp_path / "rob1",
    )
    assert (tmp_path / "rob" / "results.csv").read_bytes() == (tmp_path / "rob1" / "results.csv").read_bytes()
    assert rep.summary == one.summary


def test_client_killed_then_resume_gives_the_same_table(cluster, spec_file, reference, tmp_path):
    out = tmp_path / "part"
    args = ("sweep", spec_file, "--out", out, "--chunk", 4, "--x64", "--quiet")
    p = _cli(*args, "--dask", "local:2", env=_env(QUADJAX_SWEEP_THROTTLE="1.0"))
    deadline = time.monotonic() + 300
    while len(list((out / "chunks").glob("*.npy"))) < 2 and p.poll() is None:
        assert time.monotonic() < deadline, "the sweep never got going"
        time.sleep(0.02)
    family = psutil.Process(p.pid).children(recursive=True)
    p.send_signal(signal.SIGKILL)
    p.communicate(timeout=30)
    done = len(list((out / "chunks").glob("*.npy")))
    assert 2 <= done < CHUNKS, done
    assert not (out / "results.csv").exists() and not list(out.glob(".results.csv.tmp*"))
    _, alive = psutil.wait_procs(family, timeout=30)  # the workers notice their scheduler is gone ...
    for proc in alive:  # ... or are ended here, by pid
        proc.kill()
    # resumed on an existing cluster, by its address (its workers may have this work compiled)
    code, stdout, err = _done(_cli(*args, "--resume", "--dask", cluster.scheduler.address))
    assert code == 0, err[-3000:]
    assert f"2 workers at {cluster.scheduler.address}" in stdout
    assert (out / "results.csv").read_bytes() == reference


# -------------------------------------------------------------------- columns


def test_columns_and_csv_bytes_match_the_row_writer():
    """The column CSV writer gives the bytes of the former row writer (``repr`` of every
    float, ``str`` of the rest, through the csv module), for floats of every magnitude."""
    import csv
    import io

    rng = np.random.default_rng(3)
    n = 3000
    x = rng.standard_normal(n) * 10.0 ** rng.integers(-30, 30, n)
    x[:8] = [np.inf, -np.inf, 0.0, -0.0, 1e16, 1e-5, 5e-324, 0.1]
    data = {
        "mechanism": np.repeat(np.array(["mit", "mit_sm"]), n // 2),
        "member": np.arange(n),
        "k": x,
        "fail_reason": np.array(["none", "angle", "nan"])[np.arange(n) % 3],
        "y": np.round(rng.random(n), 3),
    }
    res = SweepResult.from_columns(data)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(data))
    for i in range(n):
        w.writerow([data["mechanism"][i], i, repr(float(x[i])), data["fail_reason"][i], repr(float(data["y"][i]))])
    assert res.to_csv() == buf.getvalue()
    assert res.rows[5] == ["mit", 5, float(x[5]), "nan", float(data["y"][5])]
    assert SweepResult(res.columns, res.rows).to_csv() == buf.getvalue()
    assert res.column("member").dtype == np.int64 and res.column("k") is res.data["k"]


# ----------------------------------------------------------------- sensitivity

SENS = [
    "sensitivity",
    "--mechanisms",
    "mit",
    "--params",
    "adapt.gamma_p,reference.omega_n",
    "--samples",
    "8",
    "--set",
    "sim.duration=0.4",
    "--quiet",
]


def _sobol_workers(dask_scheduler) -> list:
    """On the scheduler: the workers now running a Sobol' block."""
    return sorted(
        {
            ts.processing_on.address
            for ts in dask_scheduler.tasks.values()
            if str(ts.key).startswith("quadjax-sobol-") and ts.state == "processing" and ts.processing_on
        }
    )


def _kill_a_sobol_worker(client, sightings: int, box: dict, stop: threading.Event) -> None:
    """At the ``sightings``-th look that finds a worker running a Sobol' block, SIGKILL it."""
    seen = 0
    while not stop.is_set():
        busy = client.run_on_scheduler(_sobol_workers)
        seen += bool(busy)
        if busy and seen >= sightings:
            box["victim"] = client.run(os.getpid, workers=[busy[0]])[busy[0]]
            os.kill(box["victim"], signal.SIGKILL)
            return
        time.sleep(0.05)


def _study(path: Path) -> dict:
    """sensitivity.json without what says when and where it ran."""
    doc = json.loads((path / "sensitivity.json").read_text())
    doc.pop("provenance")
    return doc


def test_sensitivity_on_the_cluster_same_json_and_a_killed_worker_survived(cluster, tmp_path):
    """``quadjax sensitivity --dask`` (float32): its Sobol' blocks (4 tasks of 8 runs) run
    on the workers (one JAX device each), one of which is killed while it runs a block;
    sensitivity.json (and .md) match those of a one-process run on two JAX devices (whose
    indices were once computed in the sharded program and differed in their last bits)."""
    box, stop = {}, threading.Event()
    killer = threading.Thread(target=_kill_a_sobol_worker, args=(cluster, random.Random(19).randint(1, 3), box, stop))
    killer.start()
    try:
        pa = _cli(*SENS, "--out", tmp_path / "A", "--dask", cluster.scheduler.address)
        pb = _cli(*SENS, "--devices", 2, "--out", tmp_path / "B")
        (code_a, out_a, err_a), (code_b, _, err_b) = _done(pa), _done(pb)
    finally:
        stop.set()
        killer.join()
    assert code_a == 0 and code_b == 0, (err_a[-3000:], err_b[-3000:])
    assert "2 workers at" in out_a and "float32" in out_a
    assert "victim" in box, "no worker was seen running a Sobol' block"
    a, b = _study(tmp_path / "A"), _study(tmp_path / "B")
    assert a == b and a["mechanisms"]["mit"]["sobol"]["runs"] == 32
    assert (tmp_path / "A" / "sensitivity.md").read_bytes() == (tmp_path / "B" / "sensitivity.md").read_bytes()
    cluster.wait_for_workers(2, timeout=120)  # the nanny replaced the killed worker
    assert box["victim"] not in cluster.run(os.getpid).values()


def test_sensitivity_executor_must_be_a_client():
    cfg = qj.apply_overrides(qj.paper("mit"), {"sim.duration": 0.4})
    with pytest.raises(ConfigError, match="executor"):
        qj.sensitivity(cfg, ["mit"], ["adapt.gamma_p", "reference.omega_n"], samples=4, executor=object())
