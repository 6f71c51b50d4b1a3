"""The public surface: about 50 names at the top level, the rest in the layers' own
namespaces (``quadjax.core``, ``.config``, ``.parallel``, ``.studies``, ``.viz``, ``.cli``),
each with an ``__all__`` whose every name resolves and imports."""

from __future__ import annotations

import importlib
import importlib.util
import types

import pytest

import quadjax as qj

NAMESPACES = ("core", "config", "parallel", "studies", "viz", "cli")
MAX_TOP_LEVEL = 60


def test_the_top_level_is_small():
    assert len(qj.__all__) <= MAX_TOP_LEVEL, len(qj.__all__)
    assert len(set(qj.__all__)) == len(qj.__all__), "a name listed twice"


def test_the_top_level_has_nothing_public_outside_all_but_the_namespaces():
    extra = {n for n in vars(qj) if not n.startswith("_")} - set(qj.__all__)
    assert extra == {*NAMESPACES, "plot"}, extra
    assert qj.plot is qj.viz
    for ns in NAMESPACES:
        assert isinstance(getattr(qj, ns), types.ModuleType), ns


@pytest.mark.parametrize("module", ["quadjax", *(f"quadjax.{ns}" for ns in NAMESPACES)])
def test_every_name_in_all_resolves_and_imports(module):
    mod = importlib.import_module(module)
    assert mod.__all__ and len(set(mod.__all__)) == len(mod.__all__), module
    for name in mod.__all__:
        assert getattr(mod, name, None) is not None, f"{module}.{name}"
        scope: dict = {}
        exec(f"from {module} import {name}", scope)  # noqa: S102  (the import statement a user writes)
        assert scope[name] is getattr(mod, name), f"from {module} import {name}"


def test_every_top_level_name_lives_in_a_layer():
    """The top level re-exports: each name (but ``__version__``) is the same object in a
    layer's namespace, so ``qj.X`` and ``qj.LAYER.X`` never differ."""
    homes = {}
    for ns in NAMESPACES:
        sub = getattr(qj, ns)
        for name in sub.__all__:
            homes.setdefault(name, []).append(getattr(sub, name))
    for name in qj.__all__:
        if name == "__version__":
            continue
        assert name in homes, name
        assert any(obj is getattr(qj, name) for obj in homes[name]), name


def test_the_star_import_gives_exactly_all():
    scope: dict = {}
    exec("from quadjax import *", scope)  # noqa: S102
    assert set(scope) - {"__builtins__"} == set(qj.__all__)


def test_plumbing_stays_in_its_layer():
    for ns, name in (
        ("parallel", "LANE"),
        ("parallel", "padded_size"),
        ("config", "dumps_strict"),
        ("config", "warn_inert"),
    ):
        assert not hasattr(qj, name) and hasattr(getattr(qj, ns), name), name


def test_the_claim_search_is_not_in_the_library():
    assert importlib.util.find_spec("quadjax.studies.claimsearch") is None
    assert not hasattr(qj, "claimsearch") and not hasattr(qj.studies, "claimsearch")
