"""The built wheel installs only the ``quadjax`` package: no tests, benchmarks, notebooks
nor a ``quadjax-paper/`` output directory left in the source tree."""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _source_copy(dst: Path) -> Path:
    """The source tree as a user has it after running things: tests, outputs and all."""
    src = dst / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "*.pyc", ".ipynb_checkpoints")
    for name in ("quadjax", "tests", "benchmarks", "examples"):
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        if (ROOT / name).is_file():
            shutil.copy2(ROOT / name, src / name)
    paper = src / "quadjax-paper"  # what `quadjax paper` leaves behind
    paper.mkdir()
    (paper / "tables.json").write_text("{}")
    (paper / "__init__.py").write_text("")
    (src / "tests" / "__init__.py").write_text("")  # even a package-shaped tests/ must stay out
    return src


def _build_wheel(src: Path, out: Path) -> Path:
    cmd = [sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "--no-cache-dir", "-w", str(out), "-q"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=src)
    except (OSError, subprocess.TimeoutExpired) as exc:
        pytest.skip(f"cannot build a wheel here: {exc}")
    wheels = list(out.glob("quadjax-*.whl"))
    if proc.returncode != 0 or not wheels:
        text = proc.stderr + proc.stdout
        if any(
            s in text
            for s in (
                "NewConnectionError",
                "No matching distribution",
                "Could not find a version",
                "Temporary failure in name resolution",
                "Network is unreachable",
            )
        ):
            pytest.skip("cannot fetch the build backend (offline)")
        pytest.fail(f"pip wheel failed:\n{text[-3000:]}")
    return wheels[0]


def test_wheel_contains_only_quadjax(tmp_path):
    wheel = _build_wheel(_source_copy(tmp_path), tmp_path / "dist")
    with zipfile.ZipFile(wheel) as z:
        files = z.namelist()
        info = next(f for f in files if f.endswith(".dist-info/WHEEL")).rsplit("/", 1)[0]
        top = z.read(f"{info}/top_level.txt").decode().split() if f"{info}/top_level.txt" in files else None
    roots = {f.split("/", 1)[0] for f in files}
    assert roots == {"quadjax", info}, sorted(roots)
    if top is not None:
        assert top == ["quadjax"]
    assert not any("quadjax-paper" in f or f.startswith("tests/") for f in files)
    # every module of the package is in it (and nothing was left out by the include pattern)
    modules = {
        f"quadjax/{p.relative_to(ROOT / 'quadjax').as_posix()}"
        for p in (ROOT / "quadjax").rglob("*.py")
        if "__pycache__" not in p.parts
    }
    assert modules <= set(files), sorted(modules - set(files))
    assert "quadjax/studies/_table.py" in files and "quadjax/config/_jsonio.py" in files
