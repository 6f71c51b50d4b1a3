"""Execute the notebooks and store their outputs (the figures and tables seen on GitHub).

    .venv/bin/python notebooks/run_all.py                 # every notebook, in place
    .venv/bin/python notebooks/run_all.py 01_paper 03     # names (or prefixes) to run
    .venv/bin/python notebooks/run_all.py --fast --out /tmp/nb   # the test suite's fast mode, elsewhere
    .venv/bin/python notebooks/run_all.py --mode full 03  # 03's whole study (the stored outputs are "moderate")

Each notebook runs in a fresh kernel on this interpreter (a throw-away kernelspec pointing at
``sys.executable``), with its working directory in a temporary directory, so nothing but the
notebook file itself is written; this folder is on the kernel's ``PYTHONPATH``, so a
notebook imports its helper (``claimsearch.py`` for 03) as it does when opened here.
Needs ``nbclient``, ``nbformat`` and ``ipykernel``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def kernel_manager(tmp: Path):
    """A kernel manager whose only kernelspec runs ``sys.executable``."""
    from jupyter_client.kernelspec import KernelSpecManager
    from jupyter_client.manager import KernelManager

    spec_dir = tmp / "kernels" / "python3"
    spec_dir.mkdir(parents=True)
    spec = {
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "Python 3",
        "language": "python",
        "metadata": {"debugger": False},
    }
    (spec_dir / "kernel.json").write_text(json.dumps(spec, indent=1))
    ksm = KernelSpecManager(kernel_dirs=[str(spec_dir.parent)], ensure_native_kernel=False)
    return KernelManager(kernel_name="python3", kernel_spec_manager=ksm)


#: Machine paths a kernel prints in warnings and tracebacks: a cell's temporary file, and
#: the directory the project or an interpreter lives in.
_CELL_FILE = re.compile(r"/[^\s:'\"]*/ipykernel_\d+/\d+\.py")
_PROJECT = re.compile(r"/[^\s:'\"]*?/((?:quadjax|site-packages)/)")


def scrub(text: str) -> str:
    """``text`` without this machine's paths (``<cell>`` for a cell, paths from the package)."""
    return _PROJECT.sub(r"\1", _CELL_FILE.sub("<cell>", text))


def _scrub_outputs(nb) -> None:
    for cell in nb.cells:
        for o in cell.get("outputs", []):
            if "text" in o:
                o["text"] = scrub(o["text"] if isinstance(o["text"], str) else "".join(o["text"]))
            if o.get("output_type") == "error":
                o["traceback"] = [scrub(t) for t in o.get("traceback", [])]


def execute(path: Path, out: Path, fast: bool, timeout: int, mode: str = "moderate") -> float:
    """Run ``path`` and write the executed notebook to ``out``; the wall time in seconds."""
    import nbclient
    import nbformat

    nb = nbformat.read(path, as_version=4)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        os.environ["QUADJAX_NOTEBOOK_FAST"] = "1" if fast else "0"
        os.environ["QUADJAX_NOTEBOOK_MODE"] = mode
        os.environ["MPLCONFIGDIR"] = str(tmp / "mpl")
        paths = os.environ.get("PYTHONPATH", "").split(os.pathsep)
        os.environ["PYTHONPATH"] = os.pathsep.join([str(HERE), *(p for p in paths if p and p != str(HERE))])
        os.environ.pop("MPLBACKEND", None)
        (tmp / "cwd").mkdir()
        t = time.perf_counter()
        client = nbclient.NotebookClient(
            nb,
            km=kernel_manager(tmp),
            timeout=timeout,
            allow_errors=False,
            resources={"metadata": {"path": str(tmp / "cwd")}},
        )
        client.execute()
        wall = time.perf_counter() - t
    _scrub_outputs(nb)
    nb.metadata.pop("widgets", None)
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp_out = out.with_suffix(".tmp.ipynb")
    nbformat.write(nb, tmp_out)
    tmp_out.replace(out)
    return wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="notebook names or prefixes (default: all)")
    ap.add_argument("--fast", action="store_true", help="QUADJAX_NOTEBOOK_FAST=1 (short horizons: a smoke test)")
    ap.add_argument(
        "--mode",
        choices=("moderate", "full"),
        default="moderate",
        help="QUADJAX_NOTEBOOK_MODE: a notebook with a long study (03) runs it whole only in full mode",
    )
    ap.add_argument("--out", help="directory for the executed notebooks (default: in place)")
    ap.add_argument("--timeout", type=int, default=3600, help="per cell [s]")
    args = ap.parse_args(argv)
    paths = sorted(HERE.glob("*.ipynb"))
    if args.names:
        paths = [p for p in paths if any(p.stem.startswith(n) or p.name == n for n in args.names)]
    for p in paths:
        out = Path(args.out) / p.name if args.out else p
        wall = execute(p, out, args.fast, args.timeout, args.mode)
        print(f"{p.name}: {wall:.0f} s, {out.stat().st_size / 1e6:.2f} MB -> {out}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
