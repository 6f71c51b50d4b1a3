"""Every core: ``use_all_cores`` / ``--devices`` and batches sharded over CPU devices,
with results bit-identical to one device."""

import json
import os
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

import quadjax as qj

try:
    from quadjax.parallel import padded_size, run_batch, shard_batch, use_all_cores
except ImportError:  # until quadjax/__init__.py exports them
    from quadjax.parallel import padded_size, run_batch, shard_batch, use_all_cores

SPEC = """
preset = "paper"
mechanisms = ["mit_sm", "mit_hosm"]
design = "lhs"
samples = 20
seed = 3
[set]
"sim.duration" = 0.3
[params."adapt.gamma_p"]
low = 1e3
high = 1e5
scale = "log"
[params."quad.c1"]
low = 0.1
high = 1.0
"""

WORKER = """
import json, sys
import numpy as np
import quadjax as qj
try:
    from quadjax.parallel import run_batch, use_all_cores
except ImportError:
    from quadjax.parallel import run_batch, use_all_cores
n = use_all_cores()  # from QUADJAX_DEVICES
import jax
jax.config.update("jax_enable_x64", True)
cfg, spec = qj.studies.load_sweep_spec(sys.argv[1])
res = qj.sweep(cfg, spec, sys.argv[2], chunk=6, dtype="float32", progress=False)
base = qj.paper().set("sim.duration", 0.3).with_mechanism("mit_hosm")
run = lambda a: qj.simulate(base.set("mechanism.alpha_p", a), log=False).final
alphas = np.geomspace(1e-3, 1e-1, 13)
fin = run_batch(run, alphas)
# the same 13 members padded to 48, in blocks of 8 per device (qj.parallel.batched: 3 blocks per device on 2)
xs, _ = qj.parallel.shard_batch(alphas, 48)
blk = qj.parallel.batched(run, block=8)(xs)
def flat(t, n):
    leaves = jax.tree_util.tree_leaves(t)
    return np.concatenate([np.asarray(x, dtype=np.float64).reshape(n, -1) for x in leaves], axis=1)
np.save(sys.argv[3], np.concatenate([flat(fin, 13), flat(blk, 48)[:13]], axis=1))
np.save(sys.argv[3] + ".blk.npy", flat(blk, 48))
print(json.dumps(dict(n=n, devices=len(jax.devices()), local=len(jax.local_devices()))))
"""


def _worker(tmp_path, devices: int, flags: str = ""):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    script = tmp_path / "worker.py"
    script.write_text(textwrap.dedent(WORKER))
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "QUADJAX_DEVICES")}
    env["QUADJAX_DEVICES"] = str(devices)
    out = tmp_path / f"sweep{devices}"
    arr = tmp_path / f"batch{devices}.npy"
    p = subprocess.run(
        [sys.executable, str(script), str(spec), str(out), str(arr)],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1]), (out / "results.csv").read_bytes(), np.load(arr)


def test_two_devices_bit_identical_to_one(tmp_path):
    info1, csv1, b1 = _worker(tmp_path, 1)
    info2, csv2, b2 = _worker(tmp_path, 2)
    assert info1 == dict(n=1, devices=1, local=1)
    assert info2 == dict(n=2, devices=2, local=2)
    assert csv1 == csv2  # the sweep table, byte for byte
    assert b1.shape[0] == 13 and b1.tobytes() == b2.tobytes()  # run_batch's final states, bit for bit
    blk1, blk2 = np.load(str(tmp_path / "batch1.npy") + ".blk.npy"), np.load(str(tmp_path / "batch2.npy") + ".blk.npy")
    assert blk1.shape[0] == 48 and blk1.tobytes() == blk2.tobytes()  # blocks of 8 per device: 6 on one, 3 + 3 on two
    half = b1.shape[1] // 2
    assert b1[:, :half].tobytes() == b1[:, half:].tobytes()  # blocked (48 padded) = run_batch (16 padded)
    # and they are the final states of each member's own simulate (this process, one device)
    base = qj.paper().set("sim.duration", 0.3).with_mechanism("mit_hosm")
    for i in (0, 6, 12):
        a = np.geomspace(1e-3, 1e-1, 13)[i]
        fin = qj.simulate(base.set("mechanism.alpha_p", a), log=False).final
        ref = np.concatenate([np.asarray(x, dtype=np.float64).ravel() for x in jax.tree_util.tree_leaves(fin)])
        np.testing.assert_allclose(b1[i, :half], ref, rtol=1e-12, atol=1e-300)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_blocks_bit_identical_to_one_vmap(dtype):
    # qj.parallel.batched runs each device's members in blocks (lax.map over vmapped blocks); every
    # block size that is a multiple of LANE gives the bits of one jit(vmap) over all members
    base = qj.paper().set("sim.duration", 0.2).with_mechanism("mit_twisting")

    def run(b):
        return qj.simulate(base.set("mechanism.beta_x", b), log=False, dtype=dtype).final

    x, _ = qj.parallel.shard_batch(np.geomspace(1e-3, 2e-2, 40))
    ref = jax.jit(jax.vmap(run))(x)
    for block in (0, 8, 16, 24, 512):
        out = qj.parallel.batched(run, block=block)(x)
        for a, b in zip(jax.tree_util.tree_leaves(out), jax.tree_util.tree_leaves(ref)):
            assert np.asarray(a).tobytes() == np.asarray(b).tobytes(), block
    for bad in (12, -8):
        with pytest.raises(ValueError, match="multiple of LANE"):
            qj.parallel.batched(run, block=bad)
    with pytest.raises(ValueError, match="shard_batch"):  # an unpadded batch is refused, not run
        qj.parallel.batched(run)(np.geomspace(1e-3, 2e-2, 13 * len(jax.local_devices())))


def test_use_all_cores_after_start():
    have = len(jax.devices("cpu"))  # the backend is running in this process
    assert use_all_cores(have) == have  # the current count is fine
    with pytest.raises(RuntimeError, match="already started with"):
        use_all_cores(have + 1)
    with pytest.raises(ValueError):
        use_all_cores(0)


def test_padding_rule_and_shard_batch():
    ndev = len(jax.local_devices())
    assert padded_size(1) == 8 * ndev and padded_size(8 * ndev + 1) == 16 * ndev
    assert padded_size(13, devices=2) == 16 and padded_size(17, devices=2) == 32
    x = {"a": np.arange(5.0), "b": np.arange(10.0).reshape(5, 2)}
    xs, n = shard_batch(x)
    assert n == 5 and xs["a"].shape == (8 * ndev,) and xs["b"].shape == (8 * ndev, 2)
    np.testing.assert_array_equal(np.asarray(xs["a"]), np.r_[np.arange(5.0), np.zeros(8 * ndev - 5)])
    np.testing.assert_array_equal(np.asarray(xs["b"])[5:], np.tile([0.0, 1.0], (8 * ndev - 5, 1)))


def test_run_batch_finish():
    out = run_batch(lambda x: {"a": x * 2.0, "b": x + 1.0}, np.arange(5.0), finish=lambda d: d["a"] / d["b"])
    np.testing.assert_array_equal(np.asarray(out), np.arange(5.0) * 2.0 / (np.arange(5.0) + 1.0))


def test_run_batch_matches_vmap():
    def f(x, y):
        return {"s": jax.numpy.sin(x) * y, "p": x * y}

    x, y = np.linspace(0, 1, 11), np.linspace(2, 3, 11)
    out = run_batch(f, x, y)
    assert out["s"].shape == (11,)
    np.testing.assert_array_equal(np.asarray(out["p"]), x * y)
    np.testing.assert_allclose(np.asarray(out["s"]), np.sin(x) * y, rtol=1e-15)


def test_devices_env_checked(monkeypatch):
    monkeypatch.setenv("QUADJAX_DEVICES", "zero")
    with pytest.raises(ValueError, match="QUADJAX_DEVICES"):
        use_all_cores()


def _cli(args, env_extra=None, **kw):
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "QUADJAX_DEVICES")}
    env.update(env_extra or {})
    return subprocess.run([sys.executable, *args], env=env, capture_output=True, text=True, timeout=600, **kw)


def test_cli_devices_option(tmp_path):
    # --devices N takes effect before anything runs (any subcommand), also from the environment
    code = (
        "import sys, jax, quadjax.cli._cli as c; s = "
        "c.main(); print('DEVICES', len(jax.devices()), s)"
    )  # as the program
    p = _cli(["-c", code, "config", "--devices", "3"])
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.strip().splitlines()[-1] == "DEVICES 3 0"
    p = _cli(["-c", code, "config"], {"QUADJAX_DEVICES": "2"})
    assert p.stdout.strip().splitlines()[-1] == "DEVICES 2 0"
    # a caller's main(argv) leaves JAX alone unless --devices is given
    p = _cli(["-c", code.replace("c.main()", "c.main(sys.argv[1:])"), "config"], {"QUADJAX_DEVICES": "2"})
    assert p.stdout.strip().splitlines()[-1] == "DEVICES 1 0"
    bad = _cli(["-m", "quadjax.cli._cli", "config", "--devices", "0"])
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "--devices" in bad.stderr
    # and a sweep through the CLI writes the same table on 1 and 2 devices
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    tables = []
    for n in (1, 2):
        out = tmp_path / f"o{n}"
        p = _cli(
            [
                "-m",
                "quadjax.cli._cli",
                "sweep",
                str(spec),
                "--out",
                str(out),
                "--chunk",
                "6",
                "--quiet",
                "--devices",
                str(n),
            ]
        )
        assert p.returncode == 0, p.stderr[-2000:]
        tables.append((out / "results.csv").read_bytes())
    assert tables[0] == tables[1]
