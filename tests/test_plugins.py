"""Plugins reach the command line: a module named by ``--plugin`` (any command, repeatable)
or an entry point of group ``quadjax.plugins`` is loaded before the command reads its
config, so the variants it registers are names the command accepts; a plugin that fails
to load is one error line naming it.  The plugin here is a module written to ``tmp_path``
that registers MIT-SM under a new name."""

from __future__ import annotations

import importlib.metadata
import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import quadjax as qj
from quadjax.cli._cli import PLUGIN_GROUP, main

NEW = "mit_sm_plugin"
MODULE = "quadjax_test_plugin"
SHORT = ["--set", "sim.duration=0.5", "--set", "sim.log_every=5"]
SOURCE = f'''
import quadjax as qj


@qj.pytree_dataclass
class Plugged(qj.MITSM):
    """MIT-SM under another name: a mechanism only this plugin registers."""

    name = {NEW!r}
    label = "MIT-SM (plugin)"


def setup():
    qj.register("mechanism", Plugged)
'''


def _forget():
    sys.modules.pop(MODULE, None)
    if NEW in qj.FAMILIES["mechanism"]:
        qj.unregister("mechanism", NEW)


@pytest.fixture
def plugin_dir(tmp_path, monkeypatch):
    """A directory on ``sys.path`` holding ``MODULE``: ``setup()`` registers ``NEW``;
    imported as a ``--plugin``, the module registers on import (the last line)."""
    d = tmp_path / "plugins"
    d.mkdir()
    (d / f"{MODULE}.py").write_text(SOURCE + "\n\nsetup()\n")
    (d / f"{MODULE}_fn.py").write_text(SOURCE)  # for the entry point naming a function
    monkeypatch.syspath_prepend(str(d))
    _forget()
    yield d
    _forget()
    sys.modules.pop(f"{MODULE}_fn", None)


def _entry_points(monkeypatch, *eps):
    """``importlib.metadata.entry_points`` answering ``eps`` for the quadjax group."""
    real = importlib.metadata.entry_points

    def fake(**kw):
        return importlib.metadata.EntryPoints(eps) if kw.get("group") == PLUGIN_GROUP else real(**kw)

    monkeypatch.setattr(importlib.metadata, "entry_points", fake)


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.startswith("quadjax: error: ") and err.count("\n") == 1, err
    return err


def test_without_the_plugin_the_name_is_unknown(plugin_dir, capsys):
    assert main(["config", "--set", f"mechanism={NEW}"]) == 2
    assert NEW in _one_error_line(capsys)


def test_plugin_option_registers_a_mechanism_for_simulate(plugin_dir, tmp_path, capsys):
    """``--plugin`` is imported before the config is read; the run is MIT-SM's, bit for bit."""
    out, ref = tmp_path / "plugged", tmp_path / "mit_sm"
    assert (
        main(["simulate", "--plugin", MODULE, "--set", f"mechanism={NEW}", *SHORT, "--out", str(out), "--no-plots"])
        == 0
    )
    assert main(["simulate", "--mechanism", "mit_sm", *SHORT, "--out", str(ref), "--no-plots"]) == 0
    got, want = (json.loads((d / "metrics.json").read_text()) for d in (out, ref))
    assert got["mechanism"] == NEW and want["mechanism"] == "mit_sm" and got["ok"] is True
    assert tomllib.loads((out / "config.toml").read_text())["mechanism"]["kind"] == NEW
    for k in ("l2_e", "l2_u"):
        assert got[k] == want[k], k
    # the rerun imports the recorded --plugin again (here: after the process forgot it)
    _forget()
    again = tmp_path / "again"
    assert main(["rerun", str(out), "--out", str(again)]) == 0
    assert json.loads((again / "metrics.json").read_text())["l2_e"] == got["l2_e"]


def test_a_plugin_that_cannot_be_imported_is_one_line(plugin_dir, capsys):
    assert main(["config", "--plugin", "no_such_quadjax_plugin"]) == 2
    err = _one_error_line(capsys)
    assert "--plugin = 'no_such_quadjax_plugin'" in err and "ModuleNotFoundError" in err
    (plugin_dir / "quadjax_broken_plugin.py").write_text("raise RuntimeError('half installed')\n")
    assert main(["config", "--plugin", "quadjax_broken_plugin"]) == 2
    assert "quadjax_broken_plugin" in (err := _one_error_line(capsys)) and "half installed" in err
    sys.modules.pop("quadjax_broken_plugin", None)


@pytest.mark.parametrize("value", [MODULE, f"{MODULE}_fn:setup"], ids=["module", "function"])
def test_entry_points_are_loaded(plugin_dir, monkeypatch, capsys, value):
    """An entry point naming a module (registering on import) or a function (called)."""
    _entry_points(monkeypatch, importlib.metadata.EntryPoint("toy", value, PLUGIN_GROUP))
    assert main(["config", "--set", f"mechanism={NEW}"]) == 0
    assert f'kind = "{NEW}"' in capsys.readouterr().out


def test_an_entry_point_that_fails_is_one_line_naming_it(plugin_dir, monkeypatch, capsys):
    _entry_points(monkeypatch, importlib.metadata.EntryPoint("broken_pkg", "no_such_quadjax_plugin", PLUGIN_GROUP))
    assert main(["config"]) == 1  # the environment (an installed package), not the command line
    err = _one_error_line(capsys)
    assert "broken_pkg = no_such_quadjax_plugin" in err and PLUGIN_GROUP in err and "ModuleNotFoundError" in err


def test_the_console_script_takes_a_plugin_from_pythonpath(plugin_dir, tmp_path):
    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(plugin_dir), str(root), os.environ.get("PYTHONPATH", "")])}
    p = subprocess.run(
        [sys.executable, "-m", "quadjax.cli._cli", "config", "--plugin", MODULE, "--set", f"mechanism={NEW}"],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        cwd=tmp_path,
    )
    assert p.returncode == 0, p.stderr
    assert f'kind = "{NEW}"' in p.stdout


def test_the_help_documents_plugin(capsys):
    for argv in (["--help"], ["simulate", "--help"]):
        with pytest.raises(SystemExit):
            main(argv)
        text = " ".join(capsys.readouterr().out.split())
        assert PLUGIN_GROUP in text and ("--plugin MODULE" in text or argv == ["--help"]), text
