"""Progress bars: rate and time left without compile time, honest on resume and in exact
mode, silent with progress=False; and tuning with optimizers that need the value
(optax.lbfgs)."""

import io
import time

import numpy as np
import optax
import pytest

import quadjax as qj
from quadjax.studies import Progress


def test_rate_excludes_the_compiling_update_and_reused_units():
    out = io.StringIO()
    bar = Progress(10, unit="members", per_unit=1000, rate_unit="M member-steps/s", rate_scale=1e6, file=out)
    bar.update(4, computed=False)  # from disk: no rate
    assert bar.rate is None and "4 members from disk" in bar.status()
    time.sleep(0.3)
    bar.update(2, compiled=True)  # includes "compiling": no rate either
    assert bar.rate is None and "first (compiling) call" in bar.status()
    time.sleep(0.05)
    bar.update(2)
    assert 2 / 0.2 < bar.rate < 2 / 0.04  # ~40 members/s: the 0.3 s are not in it
    assert bar.eta == pytest.approx(2 / bar.rate)
    bar.update(2)
    assert bar.eta == 0.0 and bar.status() == "done"
    bar.close()
    text = out.getvalue()
    assert "10/10" in text and "nan" not in text and "M member-steps/s" in text


def test_disabled_bar_prints_nothing(capsys):
    bar = Progress(3, enabled=False)
    bar.note("hello")
    bar.update(3)
    bar.close()
    assert capsys.readouterr().err == ""


def _rows(res):
    return [r[:-1] for r in res.rows]


def test_sweep_resume_progress_is_sane(tmp_path, capsys):
    cfg = qj.paper("mit_sm").set("sim.duration", 0.1)
    spec = qj.SweepSpec(
        (qj.SweepParam("mechanism.beta_p", values=(0.001, 0.002, 0.004, 0.008)),), mechanisms=("mit_sm",)
    )
    out = tmp_path / "s"
    first = qj.sweep(cfg, spec, out, chunk=1, progress=False)
    assert capsys.readouterr().err == ""  # progress=False: silent
    (out / "chunks" / "mit_sm_000002.npy").unlink()
    again = qj.sweep(cfg, spec, out, chunk=1, resume=True)
    err = capsys.readouterr().err
    assert "resuming: 3 of 4 chunks done" in err and "members from disk" in err
    assert "nan" not in err and "0.00 M" not in err and "4/4" in err and "done" in err
    done = qj.sweep(cfg, spec, out, chunk=1, resume=True)
    err = capsys.readouterr().err
    assert "resuming: 4 of 4 chunks done" in err and "nan" not in err and "left" not in err
    assert _rows(first) == _rows(again) == _rows(done)


def test_lbfgs_reduces_the_cost_and_exact_mode_is_labelled_exact(capsys):
    cfg = qj.paper("mit").set("sim.duration", 0.3)
    res = qj.tune(cfg, ["gamma"], steps=3, optimizer=optax.lbfgs(), progress=True)
    err = capsys.readouterr().err
    assert res.tuned_cost < res.initial_cost
    smoothed = np.asarray(res.history["smoothed_cost"])[:, 0]
    assert smoothed[-1] < smoothed[0]
    assert res.history["compiles"] == 1  # the optimizer state keeps its types: no retrace at step 2
    assert "(exact)" in err and "smoothed" not in err and "ε=0.0e+00" not in err and "3/3" in err


def test_an_object_that_is_no_optimizer_is_a_config_error():
    with pytest.raises(qj.ConfigError, match="optimizer.*GradientTransformation"):
        qj.tune(qj.paper("mit").set("sim.duration", 0.1), ["gamma"], steps=1, optimizer="adam", progress=False)
