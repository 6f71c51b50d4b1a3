"""Sweeps: designs, errors before compile, resume after kill -9, divergence as data.
(On a Dask cluster: ``tests/test_dask.py``.)"""

import csv
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import quadjax as qj
from quadjax import ConfigError, SweepParam, SweepSpec, sweep
from quadjax.studies import design_points, load_sweep_spec

SHORT = {"sim.duration": 0.5}


def _cfg():
    return qj.apply_overrides(qj.paper(), SHORT)


def test_grid_is_cartesian_product():
    spec = SweepSpec(
        (SweepParam("mechanism.alpha_p", 1e-3, 1e-1, "log", 3), SweepParam("quad.mass", values=(0.9, 1.1)))
    )
    pts = design_points(spec)
    assert pts.shape == (6, 2)
    np.testing.assert_allclose(sorted(set(pts[:, 0])), [1e-3, 1e-2, 1e-1])
    assert {tuple(r) for r in pts} == {(a, m) for a in (1e-3, 1e-2, 1e-1) for m in (0.9, 1.1)}


@pytest.mark.parametrize("design", ["uniform", "loguniform", "lhs", "sobol", "halton"])
def test_random_designs_are_seeded_and_in_range(design):
    params = (SweepParam("mechanism.alpha_p", 1e-4, 1e-1, "log"), SweepParam("quad.c1", 0.1, 1.0))
    a = design_points(SweepSpec(params, design=design, samples=200, seed=3))
    b = design_points(SweepSpec(params, design=design, samples=200, seed=3))
    c = design_points(SweepSpec(params, design=design, samples=200, seed=4))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a.shape == (200, 2)
    assert np.all((a[:, 0] >= 1e-4) & (a[:, 0] <= 1e-1)) and np.all((a[:, 1] >= 0.1) & (a[:, 1] <= 1.0))
    # log-scaled keys are uniform in log10: the median of log10 sits mid-range
    assert abs(np.median(np.log10(a[:, 0])) - (-2.5)) < 0.3


def test_lhs_has_one_sample_per_stratum():
    n = 50
    pts = design_points(
        SweepSpec((SweepParam("quad.c1", 0.0, 1.0), SweepParam("quad.mass", 1.0, 2.0)), design="lhs", samples=n, seed=0)
    )
    for j, (lo, hi) in enumerate(((0.0, 1.0), (1.0, 2.0))):
        strata = np.floor((pts[:, j] - lo) / (hi - lo) * n).astype(int)
        assert sorted(strata) == list(range(n))


BAD_SPECS = [
    ('[params."quad.weight"]\nlow = 1\nhigh = 2\nnum = 2', "quad.weight"),
    ('[params."quad.mass"]\nlow = 2\nhigh = 1\nnum = 2', "empty range"),
    ('[params."quad.mass"]\nlow = 1\nhigh = 1\nnum = 2', "empty range"),
    ('[params."mechanism.alpha_p"]\nlow = 0\nhigh = 1\nscale = "log"\nnum = 2', "log scale needs low > 0"),
    ('design = "lhs"\nsamples = -5\n[params."quad.mass"]\nlow = 1\nhigh = 2', "samples"),
    ('design = "latin"\n[params."quad.mass"]\nlow = 1\nhigh = 2\nnum = 2', "'halton'"),
    ('mechanisms = ["pid"]\n[params."quad.mass"]\nlow = 1\nhigh = 2\nnum = 2', "'mit_hosm'"),
    ('[params."quad.mass"]\nlow = 1\nhigh = 2\nnum = 0', "num"),
    ('[params."quad.mass"]\nlow = -1\nhigh = 2\nnum = 3', "must be > 0"),
    ('[params."quad.mass"]\nvalues = []', "is empty"),
    ('[params."model"]\nlow = 1\nhigh = 2\nnum = 2', "not a numeric leaf"),
    ('[params."integrator.substeps"]\nlow = 1\nhigh = 2\nnum = 2', "not a numeric leaf"),
    ('[params."reference.zeta[5]"]\nlow = 1\nhigh = 2\nnum = 2', "no axis index"),
    ('sets = 1\n[params."quad.mass"]\nlow = 1\nhigh = 2\nnum = 2', "unknown sweep-spec key"),
    ("design = 'grid'", "at least one swept key"),
    ('[set]\n"quad.mass" = 0\n[params."quad.c1"]\nlow = 0.1\nhigh = 1\nnum = 2', "quad.mass"),
    # every swept or fixed key must exist for every mechanism of the spec
    (
        'mechanisms = ["mit", "mit_hosm"]\n[params."mechanism.alpha_p"]\nvalues = [0.01]',
        "mechanism 'mit' has no such key",
    ),
    (
        'mechanisms = ["mit_sm"]\n[set]\n"mechanism.alpha_p" = 0.1\n[params."quad.c1"]\nvalues = [0.5]',
        "valid keys of 'mit_sm': mechanism.beta_p, mechanism.beta_v",
    ),
    (
        'mechanisms = ["mit_twisting", "mit_hosm"]\n[params."mechanism.diff.lambda2"]\nvalues = [1.0]',
        "mechanism 'mit_twisting' has no such key",
    ),
    # a 0.1.0 mechanism key is only translated when every mechanism of the spec owns it
    ('mechanisms = ["mit", "mit_hosm"]\n[params."hosm.alpha_p"]\nvalues = [0.01]', "mechanism.alpha_p"),
    (
        'mechanisms = ["mit_sm"]\n[set]\n"hosm.alpha_p" = 0.1\n[params."quad.c1"]\nvalues = [0.5]',
        "mechanism.alpha_p of mechanism 'mit_hosm' only",
    ),
]


@pytest.mark.parametrize("text,words", BAD_SPECS, ids=[w for _, w in BAD_SPECS])
def test_bad_specs_fail_clearly(tmp_path, text, words):
    p = tmp_path / "spec.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_sweep_spec(p)
    assert words in str(info.value)


def test_bad_spec_cli_writes_nothing(tmp_path, capsys):
    from quadjax.cli._cli import main

    p = tmp_path / "spec.toml"
    p.write_text('[params."quad.mass"]\nlow = 2\nhigh = 1\nnum = 2')
    out = tmp_path / "out"
    assert main(["sweep", str(p), "--out", str(out)]) == 2
    assert "empty range" in capsys.readouterr().err
    assert not out.exists()


def test_sweep_matches_individual_runs_and_axis_index():
    cfg = _cfg()
    spec = SweepSpec(
        (SweepParam("reference.omega_n[1]", values=(3.0, 6.0)), SweepParam("quad.mass", values=(0.8, 1.2))),
        mechanisms=("mit_sm",),
    )
    res = sweep(cfg, spec, None, chunk=2, progress=False)
    assert len(res.rows) == 4
    for row in res.rows:
        wn, mass = row[2], row[3]
        c = qj.apply_overrides(cfg, {"reference.omega_n": [5.0, wn, 5.0], "quad.mass": mass, "mechanism": "mit_sm"})
        m = qj.simulate(c, log=False).metrics
        got = [res.column(f"l2_e_{a}")[row[1]] for a in ("roll", "pitch", "yaw")]
        np.testing.assert_allclose(got, np.asarray(m.l2_e), rtol=1e-9)


def test_nominal_and_plant_keys_sweep_independently_in_any_order():
    cfg = qj.apply_overrides(qj.paper("mit"), {"sim.duration": 0.3})
    spec = SweepSpec(
        (SweepParam("plant.mass", values=(0.8, 1.3)), SweepParam("quad.mass", values=(0.9, 1.1))), mechanisms=("mit",)
    )
    res = sweep(cfg, spec, None, chunk=4, progress=False)
    for i, (p, q) in enumerate(zip(res.column("plant.mass"), res.column("quad.mass"))):
        ref = cfg.set("quad.mass", float(q)).set("plant.mass", float(p))
        assert float(ref.plant.mass) == p and float(ref.quad.mass) == q
        np.testing.assert_allclose(
            res.column("l2_e_pitch")[i], float(qj.simulate(ref, log=False).metrics.l2_e[1]), rtol=1e-12
        )
    with pytest.raises(ConfigError, match=r"0\.1\.0 key \(now mechanism\.alpha_p\)"):
        sweep(cfg, SweepSpec((SweepParam("hosm.alpha_p", values=(0.01,)),)), progress=False)


def test_diverging_member_is_flagged_and_others_unaffected():
    cfg = qj.apply_overrides(qj.paper(), {"sim.duration": 3.0})
    alphas = (0.005, 50.0, 0.01)  # α = 50 blows the HOSM gains up within a second
    spec = SweepSpec((SweepParam("mechanism.alpha_p", values=alphas),), mechanisms=("mit_hosm",))
    res = sweep(cfg, spec, None, chunk=3, progress=False)
    status = list(res.column("status"))
    assert status == ["ok", "diverged", "ok"]
    ft = res.column("fail_time").astype(float)
    assert np.isinf(ft[0]) and np.isinf(ft[2]) and 0 < ft[1] < 3.0
    for col in res.columns[3:-3]:  # every index but fail_time, fail_reason and status
        assert np.all(np.isfinite(res.column(col).astype(float)[[0, 2]])), col
    alone = sweep(
        cfg,
        SweepSpec((SweepParam("mechanism.alpha_p", values=(0.005, 0.01, 0.01)),), mechanisms=("mit_hosm",)),
        None,
        chunk=3,
        progress=False,
    )
    for col in ("l2_e_pitch", "l2_u_roll", "pos_rms_total"):
        v, w = res.column(col).astype(float), alone.column(col).astype(float)
        assert v[0] == w[0] and v[2] == w[1], col


def test_spec_file_keys_of_0_1_0_translate_with_one_warning_each(tmp_path):
    p = tmp_path / "old.toml"
    p.write_text(
        'mechanisms = ["mit_hosm"]\n[set]\n"sim.duration" = 0.3\n"hosm.alpha_v" = 0.007\n'
        '[params."hosm.alpha_p"]\nvalues = [0.004, 0.02]\n'
    )
    with pytest.warns(qj.QuadjaxDeprecationWarning) as rec:
        cfg, spec = load_sweep_spec(p)
    msgs = [str(w.message) for w in rec if issubclass(w.category, qj.QuadjaxDeprecationWarning)]
    assert (
        len(msgs) == 2 and any("mechanism.alpha_p" in m for m in msgs) and any("mechanism.alpha_v" in m for m in msgs)
    )
    assert [q.key for q in spec.params] == ["mechanism.alpha_p"] and spec.fixed == (("mechanism.alpha_v", 0.007),)
    res = sweep(cfg, spec, None, chunk=2, progress=False)
    for i, a in enumerate((0.004, 0.02)):
        ref = qj.simulate(cfg.set("mechanism.alpha_v", 0.007).set("mechanism.alpha_p", a), log=False).metrics
        np.testing.assert_allclose(
            res.column("l2_e_pitch")[i], float(ref.l2_e[1]), rtol=1e-12
        )  # vmap: last-bit rounding


def test_each_mechanism_runs_its_own_object_with_the_fixed_keys(tmp_path):
    """A spec name equal to the base config's mechanism runs that object (its numbers);
    another name runs the registered defaults; [set] mechanism.* keys apply to each."""
    p = tmp_path / "spec.toml"
    p.write_text(
        'preset = "paper"\nmechanisms = ["mit_twisting", "mit_hosm"]\n[set]\n"sim.duration" = 0.3\n'
        '"mechanism.diff.lambda0" = 2.5\n[params."quad.c1"]\nvalues = [0.2, 0.9]\n'
    )
    with pytest.raises(ConfigError, match="mechanism 'mit_twisting' has no such key"):
        load_sweep_spec(p, ["mechanism.alpha_v=0.02"])  # alpha_v is HOSM's only
    cfg, spec = load_sweep_spec(p)
    assert spec.mechanisms == ("mit_twisting", "mit_hosm") and spec.fixed == (("mechanism.diff.lambda0", 2.5),)
    base = cfg.set("mechanism.alpha_v", 0.02)  # the base config's own (HOSM) object
    res = sweep(base, spec, None, chunk=2, progress=False)
    refs = {"mit_hosm": base, "mit_twisting": qj.paper("mit_twisting").set("sim.duration", 0.3)}
    for row in res.rows:
        c = refs[row[0]].set("mechanism.diff.lambda0", 2.5).set("quad.c1", row[2])
        m = qj.simulate(c, log=False).metrics
        np.testing.assert_allclose(res.column("l2_e_pitch")[res.rows.index(row)], float(m.l2_e[1]), rtol=1e-12)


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


def _run_cli(args, env=None, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "quadjax.cli._cli", *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def test_kill_and_resume_gives_identical_table(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC_TEXT)
    full = tmp_path / "full"
    p = _run_cli(["sweep", str(spec), "--out", str(full), "--chunk", "4", "--quiet"])
    assert p.wait(timeout=300) == 0, p.stderr.read()

    part = tmp_path / "part"
    env = dict(os.environ, QUADJAX_SWEEP_THROTTLE="1.0")
    p = _run_cli(["sweep", str(spec), "--out", str(part), "--chunk", "4", "--quiet"], env=env)
    chunks = part / "chunks"
    deadline = time.time() + 240
    while time.time() < deadline and len(list(chunks.glob("*.npy"))) < 2:
        time.sleep(0.05)
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    done = len(list(chunks.glob("*.npy")))
    assert 2 <= done < 12, done  # killed mid-run: 12 chunks in all (2 mechanisms x 6)
    assert not (part / "results.csv").exists()

    again = _run_cli(["sweep", str(spec), "--out", str(part), "--chunk", "4", "--quiet"])
    again.wait(timeout=60)
    assert again.returncode == 2 and "--resume" in again.stderr.read()

    p = _run_cli(["sweep", str(spec), "--out", str(part), "--chunk", "4", "--resume", "--quiet"])
    assert p.wait(timeout=300) == 0, p.stderr.read()
    assert (part / "results.csv").read_text() == (full / "results.csv").read_text()
    rows = list(csv.DictReader((full / "results.csv").open()))
    assert len(rows) == 48 and {r["mechanism"] for r in rows} == {"mit", "mit_hosm"}
    m = json.loads((part / "manifest.json").read_text())
    assert m["seed"] == 7 and m["spec"]["samples"] == 24 and "jax" in m["versions"]

    changed = tmp_path / "changed.toml"
    changed.write_text(SPEC_TEXT.replace("seed = 7", "seed = 8"))
    p = _run_cli(["sweep", str(changed), "--out", str(part), "--chunk", "4", "--resume", "--quiet"])
    assert p.wait(timeout=60) == 2
    assert "differs in spec" in p.stderr.read()


def test_table_reads_with_csv_and_plots(tmp_path):
    from quadjax.cli._cli import main

    spec = tmp_path / "spec.toml"
    spec.write_text(
        'mechanisms = ["mit_sm", "mit_hosm"]\n[set]\n"sim.duration" = 0.3\n'
        '[params."adapt.gamma_p"]\nlow = 1e3\nhigh = 1e5\nscale = "log"\nnum = 3\n'
        '[params."adapt.k_theta"]\nvalues = [1.0, 2.0]\n'
    )
    out = tmp_path / "o"
    assert main(["sweep", str(spec), "--out", str(out), "--quiet"]) == 0
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert len(rows) == 12 and float(rows[0]["adapt.gamma_p"]) == pytest.approx(1e3)
    assert (out / "heatmap_mit_sm_l2_e_pitch.png").is_file() and (out / "heatmap_mit_hosm_l2_e_pitch.png").is_file()
    assert "Best members" in (out / "best.md").read_text()


# Several processes or hosts: a Dask cluster (tests/test_dask.py); a sweep under
# jax.distributed is refused (test_dask.py::test_a_jax_distributed_run_is_refused).
