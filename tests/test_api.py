"""The public API: every export exists; nothing changes global JAX config on import."""

import subprocess
import sys

import quadjax as qj


def test_exports_exist():
    for name in qj.__all__:
        assert hasattr(qj, name), name
    for name in ("simulate", "paper", "Config", "load_config", "run_paper", "MECHANISMS"):
        assert name in qj.__all__


def test_import_leaves_x64_alone():
    code = "import jax, quadjax; print(jax.config.jax_enable_x64)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.strip() == "False", out.stderr
