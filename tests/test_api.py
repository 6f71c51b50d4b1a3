"""The public API: every export exists; nothing changes global JAX config on import."""

import os
import subprocess
import sys

import pytest

import quadjax as qj


def test_exports_exist():
    for name in qj.__all__:
        assert hasattr(qj, name), name
    assert len(set(qj.__all__)) == len(qj.__all__), "a name is exported twice"


def test_layers_above_the_core_are_exported():
    """``quadjax/__init__`` imports these layers inside ImportError guards: a broken import
    would silently drop them."""
    for name in (
        "simulate",
        "paper",
        "paper_tuned",
        "Config",
        "load_config",
        "load_paper_configs",
        "config_to_toml",
        "register",
        "unregister",
        "FAMILIES",
        "run_paper",
        "tables_markdown",
        "ordering_claims",
        "PAPER_TABLES",
        "CLAIMS",
        "plot_run",
        "plot_paper",
        "plot_sweep",
        "plot_tune",
        "plot_robustness",
    ):
        assert name in qj.__all__, name


def test_mechanisms_are_registered_with_labels():
    for name, cls in qj.FAMILIES["mechanism"].items():
        assert cls.name == name and isinstance(cls.label, str) and cls.label
    assert [qj.FAMILIES["mechanism"][n].label for n in ("mit", "mit_sm", "mit_twisting", "mit_hosm")] == [
        "MIT",
        "MIT-SM",
        "MIT-Twisting",
        "MIT-HOSM",
    ]


@pytest.mark.parametrize("x64", ["0", "1"])
def test_import_leaves_x64_alone(x64):
    code = "import jax, quadjax, quadjax.cli._cli; print(jax.config.jax_enable_x64)"
    env = dict(os.environ, JAX_ENABLE_X64=x64)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == str(x64 == "1"), out.stderr
