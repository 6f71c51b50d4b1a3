"""Strict JSON for every file quadjax writes: no ``NaN``/``Infinity`` tokens (which
``json.dumps`` emits by default and strict parsers — JavaScript, jq, most JSON libraries —
reject).

Every non-finite float becomes ``null``.  Its meaning in quadjax's outputs:
``fail_time: null`` means the run never diverged (the in-memory value is ``inf``); any
other ``null`` number means not defined or not finite (e.g. an index of a run that
diverged, a quantile of no samples).  NumPy and JAX scalars and arrays are written as
plain numbers and lists.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

__all__ = ["dumps_strict", "to_strict"]


def to_strict(obj: Any) -> Any:
    """``obj`` with containers copied, arrays as lists and non-finite floats as ``None``."""
    if isinstance(obj, dict):
        return {str(k) if not isinstance(k, str) else k: to_strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_strict(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        return x if math.isfinite(x) else None
    if isinstance(obj, np.ndarray) or hasattr(obj, "__array__") and not isinstance(obj, str):
        arr = np.asarray(obj)
        return to_strict(arr.tolist()) if arr.ndim else to_strict(arr.item())
    return obj


def dumps_strict(obj: Any, indent: int | None = 2) -> str:
    """``json.dumps`` of ``to_strict(obj)`` with ``allow_nan=False`` (so nothing
    non-standard can slip through)."""
    return json.dumps(to_strict(obj), indent=indent, allow_nan=False)


def strict_sha256(obj: Any) -> str:
    """SHA-256 (hex) of ``dumps_strict(obj)``: the digest a study's hash is made of."""
    import hashlib

    return hashlib.sha256(dumps_strict(obj).encode()).hexdigest()
