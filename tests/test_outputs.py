"""Outputs are whole or absent: ``simulate``, ``paper`` and ``tune`` write into a staged
sibling directory that replaces ``--out`` only when complete.  A run never leaves files of
an older run beside its own, and an interrupt (simulated, or a real SIGINT at random
moments) leaves the previous complete directory or the new complete one, with no
temporary directory behind.

"Complete" is checked against the file list, independently of the marker: a simulate
directory holds exactly run.npz, metrics.json, config.toml (and the five figures unless
--no-plots) plus the marker ``.quadjax-output.json`` naming exactly those files.
"""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import quadjax.viz._plots as plots_module  # the figure writer, patched to fail mid-way
from quadjax.cli._cli import main

SHORT = ["--set", "sim.duration=0.3", "--set", "sim.log_every=5"]
DATA = {"config.toml", "command.json", "metrics.json", "run.npz"}
FIGURES = {"tracking.png", "top_view.png", "angles.png", "control.png", "gains.png"}
MARKER = ".quadjax-output.json"


def _files(d):
    return {str(p.relative_to(d)) for p in d.rglob("*") if p.is_file()}


def _complete_simulate(d, plots: bool) -> bool:
    want = DATA | (FIGURES if plots else set())
    if not d.is_dir() or _files(d) != want | {MARKER}:
        return False
    return set(json.loads((d / MARKER).read_text())["files"]) == want


def _snapshot(d):
    return {name: (d / name).read_bytes() for name in _files(d)}


def _siblings(parent, out):
    return sorted(p.name for p in parent.iterdir() if p.name != out.name)


def test_no_stale_figures_after_a_run_without_plots(tmp_path, capsys):
    """The 0.1.0 bug: ``simulate --no-plots`` into an older directory kept its figures."""
    out = tmp_path / "run"
    assert main(["simulate", *SHORT, "--out", str(out)]) == 0
    assert _complete_simulate(out, plots=True)
    first = json.loads((out / "metrics.json").read_text())
    assert main(["simulate", *SHORT, "--set", "reference.zeta=0.5", "--no-plots", "--out", str(out)]) == 0
    assert _complete_simulate(out, plots=False), _files(out)  # no figure of the first run
    assert json.loads((out / "metrics.json").read_text())["l2_e"] != first["l2_e"]
    assert _siblings(tmp_path, out) == []


def test_a_quadjax_010_directory_is_replaced_whole(tmp_path, capsys):
    """A 0.1.0 output directory (its own file names, no marker) is replaced as a whole."""
    out = tmp_path / "old"
    out.mkdir()
    for name in ("run.npz", "metrics.json", "config.toml", "tracking.png", "gains.png", ".metrics.json.tmp123"):
        (out / name).write_text("0.1.0")
    assert main(["simulate", *SHORT, "--no-plots", "--out", str(out)]) == 0
    assert _complete_simulate(out, plots=False)
    assert "0.1.0" not in (out / "config.toml").read_text()


@pytest.mark.parametrize("fail", [KeyboardInterrupt, OSError])
def test_interrupt_while_writing_keeps_the_old_directory(tmp_path, monkeypatch, capsys, fail):
    """Ctrl-C (or a failing disk) half-way through the figures: the previous complete
    directory is intact, nothing of the new run is anywhere."""
    out = tmp_path / "run"
    assert main(["simulate", *SHORT, "--no-plots", "--out", str(out)]) == 0
    old = _snapshot(out)
    capsys.readouterr()

    def half_written(log, where, title="", **kwargs):
        (where / "tracking.png").write_bytes(b"half a figure")
        raise fail(28, "No space left on device") if fail is OSError else fail()

    monkeypatch.setattr(plots_module, "plot_run", half_written)
    status = main(["simulate", *SHORT, "--set", "quad.c1=0.5", "--out", str(out)])
    err = capsys.readouterr().err
    if fail is KeyboardInterrupt:
        assert status == 130 and err == "quadjax: interrupted\n"
    else:
        assert status == 1 and err.startswith("quadjax: error: ") and err.count("\n") == 1
    assert _snapshot(out) == old
    assert _siblings(tmp_path, out) == []


def test_interrupt_of_a_new_directory_leaves_nothing(tmp_path, monkeypatch, capsys):
    """No output, no temporary directory, and not even the parents it created."""

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(plots_module, "plot_paper", interrupted)
    out = tmp_path / "a" / "b" / "paper"
    assert main(["paper", "--set", "sim.duration=0.1", "--set", "sim.log_every=5", "--out", str(out)]) == 130
    assert capsys.readouterr().err == "quadjax: interrupted\n"
    assert list(tmp_path.iterdir()) == []


def _start(out, env):
    argv = [sys.executable, "-m", "quadjax.cli._cli", "simulate", *SHORT, "--out", str(out)]
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    first = p.stdout.readline()  # printed once the input is checked, before the run starts
    assert first.startswith("quadjax simulate: "), first + p.stderr.read()
    return p, time.monotonic()


def test_sigint_at_random_moments_leaves_old_or_new_complete(tmp_path):
    """A real SIGINT sent to the console script at seeded random moments of a run: exit
    status 130 (or 0 if it came after the run), never a crash, and the directory is the
    previous complete one or the new complete one."""
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    out = tmp_path / "run"
    p, t0 = _start(out, env)
    assert p.wait(timeout=300) == 0, p.stderr.read()
    span = time.monotonic() - t0  # from the header to the end: compile, run, write
    assert _complete_simulate(out, plots=True)
    rng = np.random.default_rng(20240614)
    for delay in rng.uniform(0.0, 1.1 * span, 4):
        old = _snapshot(out)
        p, t0 = _start(out, env)
        time.sleep(max(0.0, t0 + delay - time.monotonic()))
        p.send_signal(signal.SIGINT)
        status = p.wait(timeout=300)
        err = p.stderr.read()
        assert status in (0, 130), (delay, status, err)
        assert "Traceback" not in err, err
        assert _complete_simulate(out, plots=True), (delay, _files(out))
        if status == 130 and _snapshot(out) != old:  # the interrupt came during the final swap
            assert err.endswith("quadjax: interrupted\n")
        assert _siblings(tmp_path, out) == [], (delay, _siblings(tmp_path, out))
