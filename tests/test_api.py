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
    """Each layer's namespace exports what it holds (its ``__all__``), and the top level the
    everyday names: a broken import would silently drop them."""
    top = (
        "simulate",
        "paper",
        "paper_tuned",
        "Config",
        "load_config",
        "config_to_toml",
        "register",
        "unregister",
        "FAMILIES",
        "run_paper",
        "AdaptivePD",
        "Field",
    )
    for name in top:
        assert name in qj.__all__, name
    layered = dict(
        config=("simulate", "load_paper_configs", "init_state", "advice", "validate"),
        studies=("run_paper", "tables_markdown", "ordering_claims", "PAPER_TABLES", "CLAIMS", "elasticities"),
        viz=("plot_run", "plot_paper", "plot_sweep", "plot_tune", "plot_robustness"),
        core=("AdaptivePD", "Observation", "Command", "Field", "Sample", "run"),
    )
    for layer, names in layered.items():
        ns = getattr(qj, layer)
        for name in names:
            assert name in ns.__all__ and hasattr(ns, name), f"quadjax.{layer}.{name}"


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
