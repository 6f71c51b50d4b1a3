"""Output directories of the commands: checked before anything runs, written whole or
not at all.

``check_out`` refuses a bad ``--out`` with one ``ConfigError`` (empty, an existing file,
a parent that is a file, too long, not creatable or not writable) before anything is
computed.  ``staged_output`` writes a command's files into a temporary sibling
(``.<name>.partial-<pid>``) and renames it into place only when it is complete; an
existing output directory is replaced at that moment (moved aside, the new one renamed
in, the old one deleted), with Ctrl-C held back during the swap.  So an interrupt leaves
the old complete directory or the new complete one, never a mix and never stale files of
an older run.  Only a directory that is empty or holds quadjax outputs is ever replaced.
"""

from __future__ import annotations

import contextlib
import fnmatch
import os
import shutil
import signal
import sys
import threading
from pathlib import Path

from ..config._jsonio import dumps_strict
from ..core._errors import ConfigError

__all__ = [
    "MARKER",
    "OUTPUT_PATTERNS",
    "check_out",
    "staged_output",
    "deferred_interrupts",
    "interrupt_guard",
    "check_interrupt",
]

#: Written last into every complete simulate/paper/tune/sensitivity output directory: the
#: command, its files and the provenance record (``quadjax.config._provenance``).
MARKER = ".quadjax-output.json"
_FIGURES = ("tracking", "top_view", "angles", "control", "gains", "convergence", "before_after", "fig[0-9][0-9]_*")
#: The files a quadjax simulate, paper or tune directory holds (0.1.0 ones included): a
#: directory of only these may be replaced even without the marker.
OUTPUT_PATTERNS = (
    "config.toml",
    "config_*.toml",
    "command.json",
    "run.npz",
    "run_*.npz",
    "metrics.json",
    "history.json",
    "tables.json",
    "tables.md",
    ".*.tmp[0-9]*",
    "*.tmp.png",
    "*.tmp.svg",
    "*.tmp.pdf",
    MARKER,
    *(f"{stem}.{ext}" for stem in _FIGURES for ext in ("png", "svg", "pdf")),
)


def _nearest_existing(p: Path) -> Path:
    while not os.path.lexists(p):
        p = p.parent
    return p


def _limits(text: str, p: Path, option: str) -> None:
    name_max = os.pathconf(_nearest_existing(p), "PC_NAME_MAX")
    path_max = os.pathconf(_nearest_existing(p), "PC_PATH_MAX")
    if len(os.fsencode(str(p))) >= path_max:
        raise ConfigError(option, text, f"is too long (at most {path_max - 1} bytes)")
    for part in p.parts:
        if len(os.fsencode(part)) > name_max:
            raise ConfigError(option, text, f"has a path component longer than {name_max} bytes ({part[:24]}...)")


def _probe(where: Path, text: str, option: str) -> None:
    """A directory can be made in ``where``.  ``os.access`` sees permissions and read-only
    file systems; for root, whom permission bits do not stop, a probe directory is made
    and removed at once (it finds e.g. /sys or /proc, where even root cannot)."""
    if not os.access(where, os.W_OK | os.X_OK):
        raise ConfigError(option, text, f"cannot be written: no write permission in {str(where)!r}")
    if getattr(os, "geteuid", lambda: -1)() != 0:
        return
    probe = where / f".quadjax-probe-{os.getpid()}"
    try:
        os.mkdir(probe)
    except OSError as exc:
        raise ConfigError(option, text, f"cannot be created in {str(where)!r} ({exc.strerror})") from None
    os.rmdir(probe)


def _replaceable(p: Path, text: str, option: str) -> None:
    others = [
        e
        for e in sorted(os.listdir(p))
        if not any(fnmatch.fnmatch(e, pat) for pat in OUTPUT_PATTERNS) or not (p / e).is_file()
    ]
    if others and not (p / MARKER).is_file():
        raise ConfigError(
            option,
            text,
            f"exists and holds other files (e.g. {others[0]!r}); quadjax replaces only "
            "an empty directory or one of its own outputs: choose a new directory",
        )


def check_out(text, option: str = "--out", replace: bool = True) -> Path:
    """The absolute output directory named by ``text``, checked without writing anything.

    ``replace``: the command writes the whole directory (``staged_output``), so an
    existing one must be empty or a quadjax output, and its parent writable; otherwise
    (sweeps, robustness studies: resumable in place) an existing directory must be
    writable itself."""
    if not isinstance(text, str) or not text.strip():
        raise ConfigError(option, text, "must name a directory, e.g. --out runs/first")
    p = Path(os.path.realpath(os.path.expanduser(text)))
    _limits(text, p, option)
    if p == p.parent:
        raise ConfigError(option, text, "must name a directory below the file-system root")
    if os.path.lexists(p) and not p.is_dir():
        raise ConfigError(option, text, "is an existing file, not a directory")
    top = _nearest_existing(p)
    if not top.is_dir():
        raise ConfigError(option, text, f"cannot be created: {str(top)!r} is a file, not a directory")
    if replace and p.is_dir():
        cwd = Path.cwd().resolve()
        if cwd == p or p in cwd.parents:
            raise ConfigError(
                option, text, "is (or contains) the current directory, which would be replaced; name another directory"
            )
        _replaceable(p, text, option)
        if not os.access(p, os.W_OK | os.X_OK):
            raise ConfigError(option, text, "cannot be replaced: no write permission in it")
        top = p.parent
    _probe(top, text, option)
    return p


@contextlib.contextmanager
def deferred_interrupts():
    """Hold back Ctrl-C (SIGINT) inside the block; raise it at the end if one came."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    old = signal.signal(signal.SIGINT, lambda signum, frame: got.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
        if got and callable(old):
            old(signal.SIGINT, None)


_PENDING: list[int] = []  # interrupts seen by interrupt_guard's handler, not yet acted on


def _raise_interrupt(signum, frame):
    _PENDING.append(signum)
    raise KeyboardInterrupt


def _quiet_interrupts(original):
    def hook(unraisable):
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            return  # remembered in _PENDING: check_interrupt raises it where it can act
        original(unraisable)

    return hook


@contextlib.contextmanager
def interrupt_guard():
    """For a whole program run: a Ctrl-C is never lost.  Python raises it in whatever code
    runs when it comes; where that code cannot pass it on (a garbage-collector callback, a
    ``__del__``), it is remembered, silently, and raised by the next ``check_interrupt``."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _PENDING.clear()
    old_handler, old_hook = signal.signal(signal.SIGINT, _raise_interrupt), sys.unraisablehook
    sys.unraisablehook = _quiet_interrupts(old_hook)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old_handler)
        sys.unraisablehook = old_hook


def check_interrupt() -> None:
    """Raise ``KeyboardInterrupt`` if a Ctrl-C came that no code has acted on yet."""
    if _PENDING:
        _PENDING.clear()
        raise KeyboardInterrupt


def _short(name: str) -> str:
    return os.fsencode(name)[:160].decode("utf-8", errors="ignore")


def _mkdirs(p: Path, made: list[Path]) -> None:
    """Create ``p`` and its missing parents, adding each one made to ``made`` (deepest first)."""
    missing = []
    while not os.path.lexists(p):
        missing.append(p)
        p = p.parent
    for d in reversed(missing):
        os.mkdir(d)
        made.insert(0, d)


def _commit(tmp: Path, out: Path, command: str, provenance: dict | None) -> None:
    files = sorted(str(f.relative_to(tmp)) for f in tmp.rglob("*") if f.is_file())
    record = dict(command=command, files=files, **({} if provenance is None else dict(provenance=provenance)))
    (tmp / MARKER).write_text(dumps_strict(record, indent=2))  # strict, as every JSON quadjax writes
    if os.path.lexists(out):
        old = out.parent / f".{_short(out.name)}.old-{os.getpid()}"
        os.rename(out, old)
        os.rename(tmp, out)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.rename(tmp, out)


@contextlib.contextmanager
def staged_output(out: Path, command: str, provenance: dict | None = None):
    """Yield a temporary sibling directory of ``out`` to write into; on success it becomes
    ``out`` (replacing an old one), on any exception (Ctrl-C included) it is removed
    with the parents this created, and ``out`` is left as it was.  ``provenance`` goes
    into the marker file."""
    out = Path(out)
    made: list[Path] = []
    tmp = out.parent / f".{_short(out.name)}.partial-{os.getpid()}"
    try:
        with deferred_interrupts():
            _mkdirs(out.parent, made)
            shutil.rmtree(tmp, ignore_errors=True)
            os.mkdir(tmp)
        yield tmp
        check_interrupt()  # a Ctrl-C that was swallowed on the way: do not commit
        with deferred_interrupts():
            _commit(tmp, out, command, provenance)
    except BaseException:
        with deferred_interrupts():
            shutil.rmtree(tmp, ignore_errors=True)
            for d in made:
                with contextlib.suppress(OSError):
                    os.rmdir(d)
        raise
