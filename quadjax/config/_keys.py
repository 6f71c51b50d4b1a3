"""Dotted key paths: parse, get, set and describe any field of a ``Config``, in one place.

A key is ``section.field`` or deeper (``mechanism.diff.lambda0``), optionally with an axis
index (``reference.omega_n[1]``).  ``set_value`` validates like the command line when the
value is concrete (unknown key, type, shape, range, unknown name: one ``ConfigError``
naming key, value and what is allowed) and checks what is static under tracing (the key
exists, the shape fits).  Configs, sweeps, tuning and robustness studies all use it.

``quad.X`` is the nominal vehicle; the simulated ``plant.X`` follows it where the two are
equal (no mismatch on ``X``), so a config without a ``plant`` section simulates the
nominal vehicle.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Iterable, Mapping
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..core._errors import NO_VALUE, ConfigError
from ..core._frames import frame_of
from ..core._registry import FAMILIES, PROTOCOLS, lookup, name_of
from . import _legacy

__all__ = [
    "KeyPath",
    "parse",
    "get_value",
    "set_value",
    "set_many",
    "field_meta",
    "leaf_keys",
    "scalar_value",
    "is_traced",
    "fold_stream",
    "VEHICLE_KEY",
]

_KEY = re.compile(r"^([a-z_][a-z0-9_]*(?:\.[a-z_][a-z0-9_]*)*)(?:\[(\d+)\])?$")
MAX_INT = 2**31 - 1  # static sizes are int32 under jit
#: The pseudo-key of a vehicle preset: ``vehicle=NAME`` sets ``quad`` and ``plant`` to
#: ``quadjax.config.VEHICLES[NAME]`` before any other key of the same call applies.
VEHICLE_KEY = "vehicle"
_CHECK_TEXT = {
    "positive": "must be a finite number > 0",
    "nonneg": "must be a finite number >= 0",
    "any": "must be a finite number",
    "ge1": "must be an integer >= 1",
    "ge0": "must be an integer >= 0",
}


class KeyPath(NamedTuple):
    text: str
    parts: tuple[str, ...]
    index: int | None  # type: ignore[assignment]  # the field shadows tuple.index; a public name since 0.2


def parse(key: str, value=NO_VALUE) -> KeyPath:
    """Check the syntax of ``key`` and split it (``value``: what the user gave, for the message)."""
    m = _KEY.match(key) if isinstance(key, str) else None
    if not m:
        raise ConfigError(str(key), value, "keys look like section.field, section.field.sub or section.field[i]")
    idx = m.group(2)
    return KeyPath(key, tuple(m.group(1).split(".")), None if idx is None else int(idx))


def is_traced(x) -> bool:
    return any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(x))


def _fields(obj) -> dict[str, dataclasses.Field]:
    return {f.name: f for f in dataclasses.fields(obj)} if dataclasses.is_dataclass(obj) else {}


def _valid_here(prefix: str, obj) -> str:
    names = [f"{prefix}{n}" for n in _fields(obj)]
    if prefix == "" and hasattr(obj, "with_vehicle"):  # the top level of a Config
        names.append(VEHICLE_KEY)
    if any(f.metadata.get("kind") == "key" for f in _fields(obj).values()):
        names.append(f"{prefix}seed")
    return ", ".join(names) or "none (this variant has no numbers)"


class _Target(NamedTuple):
    chain: list  # [(owner, field name)] from the config down to the field
    field: dataclasses.Field  # for the pseudo fields kind and seed: the choice field, the key field
    pseudo: str | None  # "kind" or "seed"


def _walk(cfg, path: KeyPath, value=NO_VALUE) -> _Target:
    obj, chain = cfg, []
    for i, part in enumerate(path.parts):
        fields = _fields(obj)
        last = i == len(path.parts) - 1
        prefix = ".".join(path.parts[:i]) + ("." if i else "")
        if part in fields:
            chain.append((obj, part))
            if last:
                return _Target(chain, fields[part], None)
            obj = getattr(obj, part)
            continue
        parent_f = _fields(chain[-1][0]).get(chain[-1][1]) if chain else None
        if last and part == "kind" and parent_f is not None and parent_f.metadata.get("kind") == "choice":
            return _Target(chain, parent_f, "kind")
        if last and part == "seed" and any(f.metadata.get("kind") == "key" for f in fields.values()):
            chain.append((obj, "key"))
            return _Target(chain, fields["key"], "seed")
        hint = ""
        if parent_f is not None and parent_f.metadata.get("kind") == "choice":
            hint = f" (the {name_of(obj)!r} {parent_f.metadata['family']} has these; {prefix}kind selects another)"
        raise ConfigError(path.text, value, "unknown key; valid keys: " + _valid_here(prefix, obj) + hint)
    raise ConfigError(path.text, value, "is a section, not a value")  # pragma: no cover


def get_value(cfg, key: str):
    """The value at ``key`` (an element for ``key[i]``; the name for ``X.kind``)."""
    path = parse(key)
    t = _walk(cfg, path)
    owner, name = t.chain[-1]
    if t.pseudo == "kind":
        return name_of(getattr(owner, name))
    v = getattr(owner, name)
    return v if path.index is None else v[path.index]


def field_meta(cfg, key: str) -> dict:
    """The field metadata at ``key`` (kind, doc, unit, shape, check, choices, family)."""
    path = parse(key)
    t = _walk(cfg, path)
    meta = dict(t.field.metadata) if t.field is not None else {}
    if t.pseudo == "kind":
        meta = dict(kind="choice", family=meta["family"], doc=meta.get("doc", ""))
    if path.index is not None:
        shape = meta.get("shape", ())
        if meta.get("kind") != "leaf" or len(shape) != 1 or path.index >= shape[0]:
            raise ConfigError(key, NO_VALUE, f"has no axis index {path.index} (only per-axis numbers take [i])")
    return meta


def _rebuild(chain, new):
    for owner, name in reversed(chain):
        new = dataclasses.replace(owner, **{name: new})
    return new


def _is_number(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_))


def _allowed_leaf(meta) -> str:
    shape = tuple(meta.get("shape", ()))
    allowed = _CHECK_TEXT[meta.get("check", "any")]
    if len(shape) == 1:
        axes = " (roll, pitch, yaw)" if shape == (3,) else ""
        allowed += f" or a list of {shape[0]} such numbers{axes}"
    elif len(shape) == 2:
        allowed = f"must be a list of rows of {shape[1]} finite numbers"
    return allowed


def _as_array(key, value, meta) -> np.ndarray:
    """A concrete value as a float64 array of the field's shape (no range check yet)."""
    shape, allowed = tuple(meta.get("shape", ())), _allowed_leaf(meta)
    if _is_number(value) or (isinstance(value, (np.ndarray, jax.Array)) and np.ndim(value) == 0):
        if np.asarray(value).dtype == bool or len(shape) == 2:
            raise ConfigError(key, value, allowed)
        return np.broadcast_to(np.asarray(value, dtype=np.float64), shape).copy()
    if isinstance(value, (list, tuple, np.ndarray, jax.Array)):
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ConfigError(key, value, allowed) from None
        if isinstance(value, (list, tuple)) and not all(_is_number(x) for x in np.asarray(value, dtype=object).ravel()):
            raise ConfigError(key, value, allowed)
        variable = meta.get("variable_rows", False)
        if (
            len(shape) == 0
            or arr.ndim != len(shape)
            or (arr.shape != shape and not (variable and arr.shape[1:] == shape[1:]))
        ):
            raise ConfigError(key, _plain(value), allowed)
        return arr
    raise ConfigError(key, value, allowed)


def _plain(value):
    if is_traced(value):  # shown in messages only: never convert a tracer
        return f"<traced {jnp.shape(value)}>"
    return np.asarray(value).tolist() if isinstance(value, (np.ndarray, jax.Array)) else value


def check_range(key, arr: np.ndarray, meta, shown=None) -> None:
    """Finite, and inside the field's range."""
    check, allowed = meta.get("check", "any"), _allowed_leaf(meta)
    shown = _plain(arr) if shown is None else shown
    if not np.all(np.isfinite(arr)):
        raise ConfigError(key, shown, allowed)
    if (check == "positive" and not np.all(arr > 0)) or (check == "nonneg" and not np.all(arr >= 0)):
        raise ConfigError(key, shown, allowed)


def _coerce_leaf(path: KeyPath, value, meta, current):
    shape = tuple(meta.get("shape", ()))
    if path.index is not None:
        if len(shape) != 1 or path.index >= shape[0]:
            raise ConfigError(
                path.text, _plain(value), f"has no axis index {path.index} (only per-axis numbers take [i])"
            )
        elem_meta = dict(meta, shape=())
        elem = _coerce_leaf(path._replace(index=None), value, elem_meta, None)
        if is_traced(elem) or is_traced(current):
            return jnp.asarray(current).at[path.index].set(elem)
        out = np.array(current, dtype=np.float64)
        out[path.index] = elem
        return out
    if is_traced(value):
        if jnp.shape(value) == shape:
            return value
        if jnp.ndim(value) == 0 and len(shape) == 1:
            return jnp.broadcast_to(value, shape)
        raise ConfigError(
            path.text, f"<traced {jnp.shape(value)}>", f"needs shape {shape} (or a scalar for a per-axis field)"
        )
    arr = _as_array(path.text, value, meta)
    check_range(path.text, arr, meta, shown=_plain(value))
    return arr


def check_frame(key: str, value) -> None:
    """A static ``check = "frame"`` field: a registered rotor layout
    (``quadjax.core._frames.FRAMES``); the error names ``key``."""
    try:
        frame_of(value if isinstance(value, str) else repr(value))
    except ConfigError as e:
        raise ConfigError(key, e.value, e.allowed) from None


def _coerce_static(key, value, meta):
    if is_traced(value):
        raise ConfigError(key, "<traced>", "is static (a choice or a size): it cannot be traced; give a Python value")
    choices = meta.get("choices")
    if choices is not None:
        if isinstance(value, bool) != isinstance(choices[0], bool) or value not in choices:
            raise ConfigError(key, value, "must be one of " + ", ".join(repr(c) for c in choices))
        return value
    check = meta.get("check", "any")
    if check == "frame":
        check_frame(key, value)
        return value
    if check in ("ge1", "ge0"):
        top, bottom = meta.get("maximum") or MAX_INT, int(check == "ge1")
        if not (isinstance(value, (int, np.integer)) and not isinstance(value, bool)) or not bottom <= value <= top:
            raise ConfigError(
                key, value, _CHECK_TEXT[check] + f" and <= {top}" + (" (int32)" if top == MAX_INT else "")
            )
        return int(value)
    if not _is_number(value) or not np.isfinite(value) or (check == "positive" and not value > 0):
        raise ConfigError(key, value, _CHECK_TEXT.get(check, "must be a finite number"))
    return float(value)


def _coerce_choice(key, value, meta, current):
    family = meta["family"]
    if isinstance(value, str):
        cls = lookup(family, value, key)
        return current if type(current) is cls else cls()
    missing = [m for m in PROTOCOLS[family] if not hasattr(value, m)]
    if missing or isinstance(value, type):
        raise ConfigError(
            key,
            value if isinstance(value, (int, float, list)) else repr(value),
            f"must be one of {', '.join(map(repr, FAMILIES[family]))} or "
            f"a {family} object (with {', '.join(PROTOCOLS[family])})",
        )
    return value


def _coerce_seed(key, value):
    if is_traced(value):
        raise ConfigError(key, "<traced>", "a seed is static; sweep a stream index instead (see quadjax.sweep)")
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or not 0 <= value < 2**32:
        raise ConfigError(key, value, "must be an integer seed in [0, 2**32)")
    return np.asarray(jax.random.key_data(jax.random.key(int(value))))


def _coerce_key(key, value):
    if is_traced(value):
        if jnp.shape(value) != (2,):
            raise ConfigError(key, "<traced>", "PRNG key data has shape (2,)")
        return value
    ok = isinstance(value, (list, tuple, np.ndarray)) and len(value) == 2
    ok = ok and all(
        isinstance(v, (int, np.integer)) and not isinstance(v, bool) and 0 <= v < 2**32 for v in list(value)
    )
    if not ok:
        raise ConfigError(key, _plain(value), "must be a list of 2 unsigned 32-bit integers (or set .seed instead)")
    return np.asarray(value, dtype=np.uint32)


def _new_value(path: KeyPath, t: _Target, value):
    owner, name = t.chain[-1]
    current = getattr(owner, name)
    meta = t.field.metadata
    kind = meta.get("kind")
    if t.pseudo == "seed":
        return _coerce_seed(path.text, value)
    if t.pseudo == "kind" or kind == "choice":
        if t.pseudo == "kind" and not isinstance(value, str):
            raise ConfigError(path.text, value, "must be one of " + ", ".join(map(repr, FAMILIES[meta["family"]])))
        return _coerce_choice(path.text, value, meta, current)
    if kind == "leaf":
        return _coerce_leaf(path, value, meta, current)
    if kind == "key":
        return _coerce_key(path.text, value)
    if kind == "static":
        return _coerce_static(path.text, value, meta)
    if kind == "metrics":
        return coerce_metrics(path.text, value)
    if path.index is not None:
        raise ConfigError(path.text, _plain(value), f"has no axis index {path.index}")
    if not isinstance(value, type(current)):  # a whole record (quad, planner, ...)
        raise ConfigError(path.text, repr(value), f"must be a {type(current).__name__}")
    return value


def coerce_metrics(key: str, value) -> tuple:
    """``metrics``: registered names (a list, or one comma-separated string) or metric objects."""
    items = [v.strip() for v in value.split(",") if v.strip()] if isinstance(value, str) else list(value)
    out, table = [], FAMILIES["metric"]
    for v in items:
        if isinstance(v, str):
            if v not in table:
                raise ConfigError(key, v, "must be a list of metric names, each one of " + ", ".join(map(repr, table)))
            out.append(table[v]())
        elif all(hasattr(v, m) for m in ("init", "update", "finalize", "fields")):
            out.append(v)
        else:
            raise ConfigError(key, repr(v), "must be a metric name or a metric object (init, update, finalize, fields)")
    names = [m.name for m in out]
    if len(set(names)) != len(names):
        raise ConfigError(key, names, "names a metric twice")
    return tuple(out)


def set_value(cfg, key: str, value, *, legacy: bool = True):
    """A copy of ``cfg`` with ``key`` set to ``value`` (checked; see the module docstring)."""
    if legacy and _legacy.is_legacy(key):
        return set_many(cfg, {key: value})
    if key == VEHICLE_KEY:  # a pseudo-key: a vehicle preset for quad and plant (docs/vehicles.md)
        if is_traced(value):
            raise ConfigError(key, "<traced>", "is a preset name: give a Python string")
        return cfg.with_vehicle(value if isinstance(value, str) else _plain(value))
    path = parse(key, _plain(value))
    t = _walk(cfg, path, _plain(value))
    new = _new_value(path, t, value)
    if t.pseudo == "kind":
        t = t._replace(pseudo=None)
    out = _rebuild(t.chain, new)
    if path.parts[0] == "quad" and len(path.parts) <= 2:
        out = _plant_follows(cfg, out, path)
    return out


def _plant_follows(old, new, path: KeyPath):
    """Where the plant equals the old nominal vehicle, it takes the new nominal value."""
    names = [f.name for f in dataclasses.fields(old.quad)] if len(path.parts) == 1 else [path.parts[1]]
    changes = {}
    for n in names:
        a, b = getattr(old.quad, n), getattr(old.plant, n)
        if a is b:
            changes[n] = getattr(new.quad, n)
            continue
        if is_traced(a) or is_traced(b):
            raise ConfigError(
                f"quad.{n}",
                "<traced>",
                f"cannot tell under tracing whether plant.{n} follows quad.{n}; set plant.{n} explicitly",
            )
        if np.array_equal(np.asarray(a), np.asarray(b)):
            changes[n] = getattr(new.quad, n)
    return dataclasses.replace(new, plant=dataclasses.replace(new.plant, **changes)) if changes else new


def set_many(cfg, items: Mapping[str, Any] | Iterable[tuple[str, Any]], *, others: dict | None = None):
    """Apply several keys: a vehicle preset first (``vehicle``), then variant choices
    (``X.kind``, ``mechanism``, ...), then the numbers, ``quad.*`` before ``plant.*``.
    0.1.0 keys are translated with one warning each (``others`` collects 0.1.0 numbers of
    mechanisms this config does not run)."""
    items = list(items.items() if isinstance(items, Mapping) else items)
    items = _legacy.translate(cfg, items, others)

    def order(kv) -> int:
        if kv[0] == VEHICLE_KEY:  # the preset first: then quad.* and plant.* change it
            return -1
        return 0 if _legacy.selects_variant(kv[0]) else 1 + kv[0].startswith("plant.")

    for key, value in sorted(items, key=order):
        cfg = set_value(cfg, key, value, legacy=False)
    return cfg


def leaf_keys(cfg, prefix: str = "", obj=None) -> list[str]:
    """Every numeric leaf key of ``cfg`` (what a sweep or a tuner can vary)."""
    obj = cfg if obj is None else obj
    out = []
    for name, f in _fields(obj).items():
        kind, v = f.metadata.get("kind"), getattr(obj, name)
        if kind == "leaf":
            out.append(prefix + name)
        elif dataclasses.is_dataclass(v):
            out += leaf_keys(cfg, f"{prefix}{name}.", v)
    return out


def scalar_value(cfg, key: str) -> float:
    """One number for ``key``: its element for ``key[i]``, or the common value of a
    per-axis field (refused if the axes differ)."""
    path = parse(key)
    v = np.asarray(get_value(cfg, path.text.split("[")[0]), dtype=np.float64)
    if path.index is not None:
        return float(v[path.index])
    if v.ndim and not np.all(v == v.flat[0]):
        raise ConfigError(key, v.tolist(), f"has different values per axis; name one axis, e.g. {key}[0]")
    return float(v.flat[0])


def fold_stream(cfg, key: str, index):
    """``cfg`` with the PRNG key at ``key`` (``noise.key``) replaced by stream ``index``
    of it (``fold_in``): how a sweep gives each member its own random stream."""
    base = jax.random.wrap_key_data(jnp.asarray(get_value(cfg, key), dtype=jnp.uint32))
    new = jax.random.key_data(jax.random.fold_in(base, jnp.asarray(index).astype(jnp.uint32)))
    path = parse(key)
    return _rebuild(_walk(cfg, path).chain, new)
