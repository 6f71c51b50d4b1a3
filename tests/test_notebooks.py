"""Execute every notebook under notebooks/ (fast mode) and fail on any cell error.

The kernel is pinned to the interpreter running the tests: a throw-away kernelspec named
``python3`` pointing at ``sys.executable`` is written to a temporary directory and handed to
the kernel manager, so no installed kernelspec (user-level or system-wide) is consulted.
Each notebook runs with ``QUADJAX_NOTEBOOK_FAST=1`` and its working directory in
``tmp_path``, and the executed notebook stays in memory, so nothing is written into the
repository.  The stored notebooks (executed by ``notebooks/run_all.py``) must open with
what they show and close with a conclusion, and stay small.
"""

from __future__ import annotations

import ast
import json
import os
import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")
from jupyter_client.kernelspec import KernelSpecManager  # noqa: E402  (a dependency of nbclient)
from jupyter_client.manager import KernelManager  # noqa: E402

NOTEBOOK_DIR = Path(__file__).resolve().parent.parent / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
CELL_TIMEOUT = 600  # [s] per cell
MAX_TOTAL_BYTES = 5_000_000  # the stored notebooks with their outputs
KERNEL_NAME = "python3"

# Appended (in memory only) to every notebook: report which interpreter and cwd the kernel has.
_PROBE = "import os, sys\nprint(repr((os.path.realpath(sys.executable), os.path.realpath(os.getcwd()))))"


def _kernel_manager(tmp_path: Path) -> KernelManager:
    spec_dir = tmp_path / "kernels" / KERNEL_NAME
    spec_dir.mkdir(parents=True)
    spec = {
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": f"Python 3 ({sys.executable})",
        "language": "python",
        "metadata": {"debugger": False},
    }
    (spec_dir / "kernel.json").write_text(json.dumps(spec, indent=1))
    ksm = KernelSpecManager(kernel_dirs=[str(spec_dir.parent)], ensure_native_kernel=False)
    return KernelManager(kernel_name=KERNEL_NAME, kernel_spec_manager=ksm)


@pytest.mark.skipif(not NOTEBOOKS, reason="no notebooks under notebooks/")
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("QUADJAX_NOTEBOOK_FAST", "1")
    monkeypatch.setenv("IPYTHONDIR", str(tmp_path / "ipython"))  # no user profile or startup files
    monkeypatch.setenv("MPLCONFIGDIR", str(tmp_path / "mpl"))
    monkeypatch.delenv("MPLBACKEND", raising=False)  # let the kernel use its inline backend
    # a notebook's own helper (notebooks/claimsearch.py for 03) is found as when opened in notebooks/
    monkeypatch.setenv(
        "PYTHONPATH", os.pathsep.join([str(NOTEBOOK_DIR), *filter(None, [os.environ.get("PYTHONPATH")])])
    )
    work = tmp_path / "cwd"
    work.mkdir()

    nb = nbformat.read(path, as_version=4)
    nb.cells.append(nbformat.v4.new_code_cell(_PROBE))
    client = nbclient.NotebookClient(
        nb,
        km=_kernel_manager(tmp_path),
        timeout=CELL_TIMEOUT,
        allow_errors=False,
        resources={"metadata": {"path": str(work)}},
    )
    client.execute()  # raises CellExecutionError on the first failing cell

    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors, errors
    probe = "".join(o.get("text", "") for o in nb.cells[-1].outputs if o.output_type == "stream")
    exe, cwd = ast.literal_eval(probe.strip())
    assert exe == os.path.realpath(sys.executable), (exe, sys.executable)
    assert cwd == os.path.realpath(work), (cwd, work)


@pytest.mark.skipif(not NOTEBOOKS, reason="no notebooks under notebooks/")
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_opens_and_closes_in_words(path: Path):
    nb = nbformat.read(path, as_version=4)
    first, last = nb.cells[0], nb.cells[-1]
    assert first.cell_type == "markdown" and first.source.lstrip().startswith("#"), "opens with a titled description"
    assert last.cell_type == "markdown" and "conclusion" in last.source.lower(), "closes with a conclusion in words"


def test_stored_notebooks_are_small():
    total = sum(p.stat().st_size for p in NOTEBOOKS)
    assert total < MAX_TOTAL_BYTES, f"{total / 1e6:.1f} MB of notebooks"
