"""The on-disk sweep store: one writer at a time, the manifest first, and chunk files
that describe themselves and are verified before they are reused (``docs/reliability.md``).

Layout of an output directory::

    .lock            held (``fcntl.flock``) by the running sweep; pid, host, start time
    manifest.json    written first, atomically: the work (base config, spec, chunk,
                     dtype, members, points sha256) and the versions
    chunks/<mech>_<index>.npy
                     a standard ``.npy`` of the chunk's metric matrix (float64), followed
                     by a JSON header and a trailer (length + ``QJXCHNK1``): work hash,
                     chunk index, mechanism, member range [lo, hi), dtype, shape, sha256
    results.csv      the table, written last
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import io
import json
import math
import os
import re
import signal
import socket
import struct
import sys
import threading
import time
from pathlib import Path

import numpy as np

from ..config._jsonio import dumps_strict
from ..core._errors import ConfigError

__all__ = [
    "WORK_KEYS",
    "work_hash",
    "atomic_write",
    "locked",
    "open_store",
    "chunk_header",
    "encode_chunk",
    "write_chunk",
    "read_chunk",
    "decode_chunk",
    "read_manifest",
    "same_work",
    "verify_chunk",
    "load_or_none",
    "chunk_files",
    "deferred_sigint",
]

#: Manifest fields that determine the results.
WORK_KEYS = ("base_config", "spec", "chunk", "dtype", "members", "points_sha256")
MAGIC = b"QJXCHNK1"
_CHUNK_NAME = re.compile(r"^.+_\d{6}\.npy$")


def work_hash(manifest: dict) -> str:
    """sha256 of the canonical JSON of the manifest's work fields."""
    work = {k: manifest.get(k) for k in WORK_KEYS}
    return hashlib.sha256(json.dumps(work, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def atomic_write(path: Path, data: bytes | str) -> None:
    """Write ``path`` whole or not at all: a temporary file, fsync-ed, renamed over ``path``
    (the parent directory is created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(data.encode() if isinstance(data, str) else data)
        f.flush()
        os.fsync(f.fileno())
    tmp.replace(path)


# ---------------------------------------------------------------------------- lock


@contextlib.contextmanager
def locked(outp: Path | None):
    """Hold an exclusive, non-blocking ``flock`` on ``outp/.lock`` for the block; a second
    writer gets a ConfigError naming the holder.  ``None``: no directory, no lock."""
    if outp is None:
        yield
        return
    outp.mkdir(parents=True, exist_ok=True)
    fd = os.open(outp / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 4096, 0).decode(errors="replace").strip() or "unknown process"
            raise ConfigError(
                "--out",
                str(outp),
                f"is in use by another sweep ({holder}); wait for it to finish or choose another directory",
            ) from None
        stamp = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} on host {socket.gethostname()} since {stamp}\n".encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the lock


class deferred_sigint:  # noqa: N801 - a context manager used like a function
    """Within the block, SIGINT sets a flag instead of raising inside XLA (an exception
    unwinding through a running compile or computation can crash the interpreter later);
    ``check()`` raises KeyboardInterrupt at a safe point between chunks, and leaving the
    block raises it if one arrived."""

    def __init__(self):
        self.hit, self.old = False, None

    def _handler(self, signum, frame):
        if self.hit:  # a second Ctrl-C: interrupt now
            raise KeyboardInterrupt
        self.hit = True

    def check(self) -> None:
        if self.hit:
            raise KeyboardInterrupt

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self.old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc):
        if self.old is not None:
            signal.signal(signal.SIGINT, self.old)
        if exc[0] is None:
            self.check()
        return False


# ------------------------------------------------------------------------ manifest


def chunk_files(outp: Path) -> list[Path]:
    d = outp / "chunks"
    return sorted(p for p in d.iterdir() if _CHUNK_NAME.match(p.name)) if d.is_dir() else []


def read_manifest(mpath: Path) -> dict:
    try:
        m = json.loads(mpath.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ConfigError(
            "manifest",
            str(mpath),
            f"is damaged or unreadable ({type(exc).__name__}); remove the directory or choose another",
        ) from None
    if not isinstance(m, dict) or m.get("kind") != "quadjax-sweep" or not all(k in m for k in WORK_KEYS):
        raise ConfigError(
            "manifest", str(mpath), "is not a quadjax sweep manifest (damaged?); remove the directory or choose another"
        )
    return m


def open_store(outp: Path, manifest: dict, resume: bool) -> None:
    """Check an existing manifest, or write a new one first (refusing orphan chunks)."""
    mpath = outp / "manifest.json"
    if mpath.exists():
        old = read_manifest(mpath)
        if not resume:
            raise ConfigError(
                "--out", str(outp), "holds a sweep already: pass --resume to continue it, or choose another directory"
            )
        same_work(old, manifest, outp)
    else:
        orphans = chunk_files(outp)
        if orphans:
            raise ConfigError(
                "--out",
                str(outp),
                f"holds {len(orphans)} chunk files but no manifest.json: they cannot "
                "be checked against this sweep; choose another directory or remove its chunks/",
            )
        atomic_write(mpath, dumps_strict(manifest).encode())
    (outp / "chunks").mkdir(parents=True, exist_ok=True)


def same_work(old: dict, manifest: dict, outp: Path) -> None:
    diff = [k for k in WORK_KEYS if old.get(k) != manifest.get(k)]
    if diff:
        raise ConfigError(
            "--resume",
            str(outp),
            "the existing sweep differs in "
            + ", ".join(diff)
            + "; resume needs the identical spec, base config, chunk and dtype",
        )


# -------------------------------------------------------------------------- chunks


def chunk_header(work: str, mechanism: str, index: int, lo: int, hi: int, dtype: str, data: np.ndarray) -> dict:
    data = np.ascontiguousarray(data, dtype="<f8")
    return dict(
        kind="quadjax-chunk",
        work=work,
        mechanism=mechanism,
        chunk=int(index),
        lo=int(lo),
        hi=int(hi),
        dtype=str(dtype),
        shape=list(data.shape),
        sha256=hashlib.sha256(data.tobytes()).hexdigest(),
    )


def encode_chunk(data: np.ndarray, header: dict) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(data, dtype="<f8"), allow_pickle=False)
    head = json.dumps(header, sort_keys=True).encode()
    return buf.getvalue() + head + struct.pack("<Q", len(head)) + MAGIC


def write_chunk(path: Path, data: np.ndarray, header: dict) -> None:
    atomic_write(path, encode_chunk(data, header))


def read_chunk(path: Path) -> tuple[np.ndarray, dict]:
    """(data, header); raises ValueError with the reason for a damaged file."""
    return decode_chunk(Path(path).read_bytes())


def decode_chunk(raw: bytes) -> tuple[np.ndarray, dict]:
    """(data, header) of a chunk file's bytes (``encode_chunk``); raises ValueError with
    the reason for damaged bytes."""
    if len(raw) < 16 or raw[-8:] != MAGIC:
        raise ValueError("no chunk trailer (truncated, or not a quadjax chunk file)")
    (n,) = struct.unpack("<Q", raw[-16:-8])
    if n > len(raw) - 16:
        raise ValueError("bad header length")
    try:
        header = json.loads(raw[-16 - n : -16])
        data = np.load(io.BytesIO(raw[: -16 - n]), allow_pickle=False)
    except Exception as exc:  # noqa: BLE001 - any decoding failure is a damaged file
        raise ValueError(f"unreadable ({type(exc).__name__})") from None
    if not isinstance(header, dict) or not isinstance(data, np.ndarray):
        raise ValueError("unreadable header or data")
    return data, header


def verify_chunk(data: np.ndarray, header: dict, expect: dict, fail_col: int) -> str | None:
    """The reason ``data``/``header`` is not the chunk ``expect`` describes, or None."""
    for k in ("kind", "work", "mechanism", "chunk", "lo", "hi", "dtype", "shape"):
        if header.get(k) != expect[k]:
            return f"header {k} is {header.get(k)!r}, this sweep needs {expect[k]!r}"
    if list(data.shape) != expect["shape"] or data.dtype != np.dtype("<f8"):
        return f"data shape {list(data.shape)} {data.dtype}, expected {expect['shape']} float64"
    if hashlib.sha256(np.ascontiguousarray(data).tobytes()).hexdigest() != header.get("sha256"):
        return "checksum mismatch"
    ft = data[:, fail_col]
    if np.any(np.isnan(ft) | (ft == -math.inf)):
        return "fail_time is NaN"
    ok = np.isposinf(ft)
    others = np.delete(data, fail_col, axis=1)
    if not np.all(np.isfinite(others[ok])):
        return "non-finite metrics in a member whose status is ok"
    return None


def load_or_none(path: Path, expect: dict, fail_col: int) -> np.ndarray | None:
    """The verified chunk at ``path``; a missing file is None, a bad one is named in one
    warning line, deleted and None (to be recomputed)."""
    if not path.exists():
        return None
    try:
        data, header = read_chunk(path)
        reason = verify_chunk(data, header, expect, fail_col)
    except (OSError, ValueError) as exc:
        reason = str(exc)
    if reason is None:
        return data
    print(f"quadjax: warning: chunk {path}: {reason}; recomputing it", file=sys.stderr, flush=True)
    with contextlib.suppress(FileNotFoundError):
        path.unlink()
    return None
