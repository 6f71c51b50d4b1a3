"""The style is backed by tools: ruff (lint and format) and mypy (basic mode) are configured
in ``pyproject.toml``, installed by the extras CI uses, and run by ``.ci/run`` before the
tests.  Text checks only: the tools themselves run in CI, not inside pytest."""

import re
import shlex
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PATHS = ("quadjax", "tests", "benchmarks")


@pytest.fixture(scope="module")
def pyproject():
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


@pytest.fixture(scope="module")
def ci_commands():
    """The commands of ``.ci/run``, one per non-comment line, split like the shell does."""
    text = (ROOT / ".ci" / "run").read_text()
    lines = [ln.strip() for ln in text.splitlines()]
    return [shlex.split(ln) for ln in lines if ln and not ln.startswith("#")]


def _requirement_names(reqs):
    return {re.split(r"[\s<>=!~\[;]", r, maxsplit=1)[0].lower() for r in reqs}


def test_ruff_is_configured(pyproject):
    ruff = pyproject["tool"]["ruff"]
    assert ruff["line-length"] <= 120
    requires = pyproject["project"]["requires-python"]
    minimum = re.search(r">=\s*3\.(\d+)", requires).group(1)
    assert ruff["target-version"] == f"py3{minimum}", "ruff must target the oldest supported Python"
    select = set(ruff["lint"]["select"])
    assert {"E", "F", "W", "I"} <= select, select  # errors, pyflakes, warnings, import order
    assert "E501" not in ruff["lint"].get("ignore", []), "the line length is enforced"
    assert "format" in ruff


def test_mypy_is_configured(pyproject):
    mypy = pyproject["tool"]["mypy"]
    assert "quadjax" in mypy["files"]
    assert mypy["python_version"] == re.search(r">=\s*(3\.\d+)", pyproject["project"]["requires-python"]).group(1)
    assert mypy.get("check_untyped_defs", False) is False  # basic mode
    assert mypy.get("strict", False) is False


@pytest.mark.parametrize("extra", ["test", "lint"])
def test_extras_install_the_tools(pyproject, extra):
    names = _requirement_names(pyproject["project"]["optional-dependencies"][extra])
    assert {"ruff", "mypy"} <= names, names


def test_ci_fails_on_any_error(ci_commands):
    assert ["set", "-euo", "pipefail"] in ci_commands


def test_ci_installs_the_test_extra(ci_commands):
    installs = [c for c in ci_commands if c[:2] == [".venv/bin/pip", "install"] and any("[test]" in a for a in c)]
    assert installs, ci_commands


def _index(ci_commands, head):
    found = [i for i, c in enumerate(ci_commands) if c[: len(head)] == head]
    assert found, f"{' '.join(head)} is not run by .ci/run"
    return found[0]


def test_ci_runs_lint_format_and_types_before_the_tests(ci_commands):
    install = max(i for i, c in enumerate(ci_commands) if c[:2] == [".venv/bin/pip", "install"])
    lint = _index(ci_commands, [".venv/bin/ruff", "check"])
    fmt = _index(ci_commands, [".venv/bin/ruff", "format", "--check"])
    types = _index(ci_commands, [".venv/bin/mypy"])
    tests = _index(ci_commands, [".venv/bin/python", "-m", "pytest"])
    assert install < lint < tests and install < fmt < tests and install < types < tests
    for i in (lint, fmt):
        assert set(PATHS) <= set(ci_commands[i]), ci_commands[i]
    assert tests == len(ci_commands) - 1, "the test command stays the last step"


def test_ci_ends_with_the_documented_test_command(ci_commands):
    docs = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    documented = {
        tuple(shlex.split(ln.strip()))
        for p in docs
        if p.is_file()
        for ln in p.read_text().splitlines()
        if ln.strip().startswith(".venv/bin/python -m pytest")
    }
    assert tuple(ci_commands[-1]) in documented, (ci_commands[-1], documented)
