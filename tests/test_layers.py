"""The package's layers, enforced: every import of every module (function-local ones
included) is resolved from the source and checked against the direction

    core < config < parallel < studies < viz < cli

(a layer imports only itself and the layers below it).  The core imports nothing but
itself, jax, numpy and the standard library; matplotlib is imported only in viz."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "quadjax"
ORDER = ("core", "config", "parallel", "studies", "viz", "cli")
STDLIB = set(sys.stdlib_module_names) | {"__future__"}


def layer_of(dotted: str) -> str | None:
    parts = dotted.split(".")
    if parts[0] != "quadjax" or len(parts) == 1:
        return None
    return parts[1] if parts[1] in ORDER else "top"


def module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imports(path: Path) -> list[tuple[int, str]]:
    """Every module ``path`` imports, absolute, with its line."""
    mod = module_name(path)
    pkg = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.append((node.lineno, target))
            if node.module is None or node.level:  # "from . import x": x may be a module
                out += [
                    (node.lineno, f"{target}.{a.name}")
                    for a in node.names
                    if (PKG.parent / (target + "." + a.name).replace(".", "/")).with_suffix(".py").exists()
                ]
    return out


MODULES = sorted(PKG.rglob("*.py"))


def violations(rule) -> list[str]:
    bad = []
    for path in MODULES:
        me = module_name(path)
        for line, target in imports(path):
            why = rule(me, layer_of(me), target)
            if why:
                bad.append(f"{path.relative_to(PKG.parent)}:{line} imports {target}: {why}")
    return bad


def test_the_layers_are_sub_packages():
    for layer in ORDER:
        assert (PKG / layer).is_dir() or (PKG / f"{layer}.py").is_file(), layer
    top = sorted(p.name for p in PKG.glob("*.py"))
    assert top == ["__init__.py", "_version.py", "parallel.py"], top


def test_the_core_imports_only_itself_jax_numpy_and_the_standard_library():
    def rule(me, layer, target):
        if layer != "core":
            return None
        root = target.split(".")[0]
        if root == "quadjax":
            return None if layer_of(target) == "core" else "the core imports only itself"
        if root in ("jax", "jaxlib", "numpy") or root in STDLIB:
            return None
        return "not jax, numpy or the standard library"

    assert violations(rule) == []


def test_matplotlib_is_imported_only_in_viz():
    def rule(me, layer, target):
        return "matplotlib outside viz" if target.split(".")[0] == "matplotlib" and layer != "viz" else None

    assert violations(rule) == []


@pytest.mark.parametrize("layer", ORDER)
def test_each_layer_imports_only_itself_and_the_layers_below(layer):
    def rule(me, my_layer, target):
        if my_layer != layer:
            return None
        other = layer_of(target)
        if other is None or other == "top" and target == "quadjax._version":
            return None
        if other == "top":
            return "a layer does not import the top-level package"
        if ORDER.index(other) > ORDER.index(layer):
            return f"{layer} may not import {other} (above it)"
        return None

    assert violations(rule) == []


def test_the_rule_sees_a_violation(tmp_path):
    """The resolver is not blind: a relative import from core into studies is found."""
    fake = PKG / "core" / "_layers_probe.py"
    assert not fake.exists()
    src = "def f():\n    from ..studies._sweep import sweep\n    import matplotlib\n"
    fake.write_text(src)
    try:
        found = imports(fake)
    finally:
        fake.unlink()
    assert (2, "quadjax.studies._sweep") in found and (3, "matplotlib") in found
