"""Every relative link in README.md and docs/*.md points to a file that exists, and every
``#anchor`` into a markdown file names one of its headings (GitHub's heading slugs)."""

from __future__ import annotations

import re
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)


def _text(page: Path) -> str:
    """The page without its fenced code blocks (a link inside code is not a link)."""
    return FENCE.sub("", page.read_text(encoding="utf-8"))


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    h = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link in a heading keeps its text
    h = h.strip().lower().replace("`", "")
    h = "".join(c for c in h if c.isalnum() or c in " -_")
    return h.replace(" ", "-")


def anchors(page: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for line in _text(page).splitlines():
        m = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if m:
            s = slug(m.group(1))
            n = seen.get(s, 0)
            seen[s] = n + 1
            out.add(s if n == 0 else f"{s}-{n}")
    return out


def links(page: Path):
    for target in LINK.findall(_text(page)):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("//"):
            continue  # http:, https:, mailto:: not checked here
        yield target


def test_slug_rules():
    # the rules the anchors below rely on, on headings whose GitHub anchors are known
    assert slug("The Python API") == "the-python-api"
    assert slug("`quadjax rerun`") == "quadjax-rerun"
    assert slug("From 0.2 to 0.3") == "from-02-to-03"
    assert slug("Why JAX") == "why-jax"


def test_pages_have_links():
    # the checker sees links at all (a broken pattern would make every page pass)
    assert sum(1 for p in PAGES for _ in links(p)) > 20


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page: Path):
    bad = []
    for target in links(page):
        path, _, anchor = target.partition("#")
        dest = (page.parent / unquote(path)).resolve() if path else page
        if not dest.exists():
            bad.append(f"{target}: no file {dest.relative_to(ROOT) if dest.is_relative_to(ROOT) else dest}")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            bad.append(f"{target}: no heading #{anchor} in {dest.relative_to(ROOT)}")
    assert not bad, f"{page.relative_to(ROOT)}: " + "; ".join(bad)


# --- citations in the package's docstrings -------------------------------------------------

#: names that look like module paths but are not objects: the plugins' entry-point group
NOT_OBJECTS = {"quadjax.plugins"}


def _docstrings():
    """``(file, line, text)`` of every module, class and function docstring of the package."""
    import ast

    for path in sorted((ROOT / "quadjax").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
                doc = ast.get_docstring(node, clean=False)
                if doc:
                    line = node.body[0].lineno
                    yield path.relative_to(ROOT), line, doc


def _resolves(ref: str) -> bool:
    import importlib

    parts = ref.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for name in parts[i:]:
            if not hasattr(obj, name):
                return False
            obj = getattr(obj, name)
        return True
    return False


def test_docstring_citations_exist():
    """A docstring that cites ``tests/test_x.py`` or ``quadjax.x.y`` cites something that exists."""
    refs = list(_docstrings())
    assert len(refs) > 100  # the walk sees the package's docstrings
    bad = []
    for path, line, doc in refs:
        for t in re.findall(r"tests/test_\w+\.py", doc):
            if not (ROOT / t).exists():
                bad.append(f"{path}:{line}: {t}")
        for ref in re.findall(r"\bquadjax(?:\.\w+)+", doc):
            if ref not in NOT_OBJECTS and not _resolves(ref):
                bad.append(f"{path}:{line}: {ref}")
    assert not bad, "docstrings cite what does not exist: " + "; ".join(bad)
