"""Config files (TOML), ``--set`` overrides, validation and serialisation.

This is the edge of the library: names (mechanisms, trajectories, presets) are mapped to
types here, and every value is checked *before* anything is compiled.  Errors are
``ConfigError`` with one message naming the key, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from ._config import PRESETS, SECTIONS, Config
from ._params import num_steps
from ._trajectory import TRAJECTORIES, Custom

__all__ = [
    "ConfigError",
    "load_config",
    "apply_overrides",
    "parse_set",
    "config_to_dict",
    "config_to_toml",
    "validate",
    "field_table",
]


class ConfigError(ValueError):
    """A bad configuration value: ``key``, ``value`` and what is allowed."""

    def __init__(self, key: str, value: Any, allowed: str):
        self.key, self.value, self.allowed = key, value, allowed
        super().__init__(f"{key} = {value!r}: {allowed}")


_CHECK_TEXT = {
    "positive": "must be a finite number > 0",
    "nonneg": "must be a finite number >= 0",
    "any": "must be a finite number",
    "ge1": "must be an integer >= 1",
}


def _flatten(d: Mapping, prefix: str = "") -> dict[str, Any]:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def parse_set(item: str) -> tuple[str, Any]:
    """Parse one ``key=value`` override; the value is read as TOML, else as a string."""
    if "=" not in item:
        raise ConfigError(item, None, "an override must look like key=value, e.g. sim.dt=0.002")
    key, raw = item.split("=", 1)
    key, raw = key.strip(), raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _coerce_leaf(key: str, value: Any, meta: dict, current) -> np.ndarray:
    check = meta["check"]
    shape = tuple(meta["shape"])
    allowed = _CHECK_TEXT[check]
    if len(shape) == 1:
        allowed += f" or a list of {shape[0]} such numbers (roll, pitch, yaw)" if shape == (3,) else f" or a list of {shape[0]}"
    elif len(shape) == 2:
        allowed = f"must be a list of rows of {shape[1]} finite numbers"
    if _is_number(value):
        if len(shape) == 2:
            raise ConfigError(key, value, allowed)
        arr = np.broadcast_to(np.asarray(float(value)), shape).copy()
    elif isinstance(value, list):
        if len(shape) == 0:
            raise ConfigError(key, value, allowed)
        flat = value if len(shape) == 1 else [x for row in value for x in (row if isinstance(row, list) else [row])]
        if not all(_is_number(x) for x in flat):
            raise ConfigError(key, value, allowed)
        if len(shape) == 2 and not all(isinstance(r, list) and len(r) == shape[1] for r in value):
            raise ConfigError(key, value, allowed)
        arr = np.asarray(value, dtype=np.float64)
        if len(shape) == 1 and arr.shape != shape and key.split(".")[0] != "trajectory":
            raise ConfigError(key, value, allowed)
    else:
        raise ConfigError(key, value, allowed)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(key, value, allowed)
    if check == "positive" and not np.all(arr > 0):
        raise ConfigError(key, value, allowed)
    if check == "nonneg" and not np.all(arr >= 0):
        raise ConfigError(key, value, allowed)
    return arr


def _coerce_static(key: str, value: Any, meta: dict, current):
    choices = meta.get("choices")
    if choices is not None:
        if not isinstance(value, str) or value not in choices:
            raise ConfigError(key, value, "must be one of " + ", ".join(repr(c) for c in choices))
        return value
    check = meta["check"]
    if check == "ge1":
        if not (isinstance(value, int) and not isinstance(value, bool)) or value < 1:
            raise ConfigError(key, value, _CHECK_TEXT["ge1"])
        return int(value)
    if not _is_number(value) or not math.isfinite(value):
        raise ConfigError(key, value, _CHECK_TEXT.get(check, "must be a finite number"))
    if check == "positive" and not value > 0:
        raise ConfigError(key, value, _CHECK_TEXT["positive"])
    return float(value)


def _fields(obj) -> dict[str, dataclasses.Field]:
    return {f.name: f for f in dataclasses.fields(obj)}


def _section_keys(section: str, obj) -> list[str]:
    return [f"{section}.{n}" for n in _fields(obj)]


def apply_overrides(cfg: Config, items: Mapping[str, Any] | Iterable[tuple[str, Any]]) -> Config:
    """Return ``cfg`` with dotted-key overrides applied and validated.

    ``trajectory.kind`` (one of ``circle``, ``hover``, ``lemniscate``, ``helix``,
    ``waypoints``) is applied first and resets the trajectory to that kind's defaults.
    """
    items = dict(items.items() if isinstance(items, Mapping) else items)
    sections = {s: getattr(cfg, s) for s in SECTIONS}
    if "trajectory.kind" in items:
        kind = items.pop("trajectory.kind")
        if kind not in TRAJECTORIES:
            raise ConfigError("trajectory.kind", kind, "must be one of " + ", ".join(map(repr, TRAJECTORIES)))
        if not isinstance(sections["trajectory"], TRAJECTORIES[kind]):
            sections["trajectory"] = TRAJECTORIES[kind]()
    changes: dict[str, dict[str, Any]] = {}
    for key, value in items.items():
        parts = key.split(".")
        if parts[0] not in sections:
            raise ConfigError(key, value, "unknown section; valid sections: " + ", ".join(SECTIONS))
        obj = sections[parts[0]]
        fields = _fields(obj)
        if len(parts) != 2 or parts[1] not in fields:
            extra = " (trajectory.kind selects the shape)" if parts[0] == "trajectory" else ""
            raise ConfigError(
                key, value, "unknown key; valid keys: " + ", ".join(_section_keys(parts[0], obj)) + extra
            )
        f = fields[parts[1]]
        meta = f.metadata
        if meta.get("kind") == "leaf":
            v = _coerce_leaf(key, value, meta, getattr(obj, f.name))
        else:
            v = _coerce_static(key, value, meta, getattr(obj, f.name))
        changes.setdefault(parts[0], {})[f.name] = v
    for sec, ch in changes.items():
        sections[sec] = dataclasses.replace(sections[sec], **ch)
    new = dataclasses.replace(cfg, **sections)
    validate(new)
    return new


def validate(cfg: Config) -> None:
    """Cross-field checks (single-field ranges are checked when values are set)."""
    sim = cfg.sim
    if sim.duration < sim.dt:
        raise ConfigError("sim.duration", sim.duration, f"must be >= sim.dt = {sim.dt}")
    if num_steps(sim) < sim.log_every:
        raise ConfigError("sim.log_every", sim.log_every, f"must be <= the number of steps ({num_steps(sim)})")
    if float(np.asarray(sim.t0)) >= sim.duration:
        raise ConfigError("sim.t0", float(np.asarray(sim.t0)), f"must be < sim.duration = {sim.duration}")
    tw = cfg.twisting
    if tw.form == "classic" and not np.all(np.asarray(tw.r1) > np.asarray(tw.r2)):
        raise ConfigError("twisting.r1", np.asarray(tw.r1).tolist(), "classic twisting needs r1 > r2 > 0 on every axis")
    traj = cfg.trajectory
    if isinstance(traj, TRAJECTORIES["waypoints"]):
        pts, times = np.asarray(traj.points), np.asarray(traj.times)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
            raise ConfigError("trajectory.points", pts.tolist(), "must be at least 2 rows of x, y, z")
        if times.shape != (pts.shape[0],):
            raise ConfigError("trajectory.times", times.tolist(), f"must have one time per point ({pts.shape[0]})")
        if not np.all(np.diff(times) > 0):
            raise ConfigError("trajectory.times", times.tolist(), "must be strictly increasing")
    q = cfg.quad
    if float(np.asarray(q.thrust_to_weight)) < 1.0 and sim.model == "full":
        raise ConfigError("quad.thrust_to_weight", float(np.asarray(q.thrust_to_weight)), "must be >= 1 (the vehicle must be able to hover)")


def load_config(path: str | Path | None = None, sets: Iterable[str] = (), preset: str | None = None) -> Config:
    """Build a validated ``Config`` from a preset, a TOML file and ``key=value`` overrides.

    The TOML file may name its base with a top-level ``preset = "paper"`` (default).
    """
    data: dict[str, Any] = {}
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise ConfigError("CONFIG", str(path), "must be an existing TOML file")
        try:
            data = _flatten(tomllib.loads(p.read_text()))
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError("CONFIG", str(path), f"is not valid TOML ({exc})") from None
    base = data.pop("preset", None)
    if preset is not None:
        base = preset
    base = base or "paper"
    if base not in PRESETS:
        raise ConfigError("preset", base, "must be one of " + ", ".join(map(repr, PRESETS)))
    items = dict(data)
    for s in sets:
        k, v = parse_set(s)
        items[k] = v
    return apply_overrides(PRESETS[base](), items)


def _plain(x):
    if isinstance(x, np.ndarray) or hasattr(x, "shape"):
        a = np.asarray(x, dtype=np.float64)
        return a.tolist() if a.ndim else float(a)
    return x


def config_to_dict(cfg: Config) -> dict[str, dict[str, Any]]:
    """Nested plain-Python dict of every field (what ``config.toml`` holds)."""
    out: dict[str, dict[str, Any]] = {}
    for sec in SECTIONS:
        obj = getattr(cfg, sec)
        d: dict[str, Any] = {}
        if sec == "trajectory":
            if isinstance(obj, Custom):
                d["kind"] = "custom"
                out[sec] = d
                continue
            kind = next(k for k, t in TRAJECTORIES.items() if isinstance(obj, t))
            d["kind"] = kind
        for f in dataclasses.fields(obj):
            d[f.name] = _plain(getattr(obj, f.name))
        out[sec] = d
    return out


def config_to_toml(cfg: Config) -> str:
    import tomli_w

    header = "# quadjax resolved configuration: run it again with `quadjax simulate config.toml`\n"
    return header + tomli_w.dumps(config_to_dict(cfg))


def field_table() -> str:
    """Markdown reference of every config key (generated into ``docs/config.md``)."""
    cfg = PRESETS["paper"]()
    lines = [
        "# Configuration reference",
        "",
        "Generated by `python -m quadjax.docs` from the field metadata; do not edit by hand.",
        "Keys are dotted paths (`section.field`), usable in a TOML file (as `[section]` tables",
        "or dotted keys) and with `--set key=value`. Per-axis fields take one number (all",
        "axes) or a list `[roll, pitch, yaw]`. A top-level `preset = \"paper\"|\"os4\"` picks",
        "the base. Defaults are those of the `paper` preset.",
        "",
    ]
    for sec in SECTIONS:
        obj = getattr(cfg, sec)
        if sec == "trajectory":
            lines += [f"## `{sec}`", "", "`trajectory.kind` selects the shape: " + ", ".join(f"`{k}`" for k in TRAJECTORIES) + " (default `circle`). Each kind has its own keys:", ""]
            for kind, typ in TRAJECTORIES.items():
                lines += [f"### `trajectory.kind = \"{kind}\"`", "", (typ.__doc__ or "").strip().splitlines()[0], ""]
                lines += _rows(sec, typ())
            continue
        lines += [f"## `{sec}`", "", (type(obj).__doc__ or "").strip().splitlines()[0], ""]
        lines += _rows(sec, obj)
    return "\n".join(lines) + "\n"


def _rows(sec, obj):
    rows = ["| key | default | unit | allowed | meaning |", "|---|---|---|---|---|"]
    for f in dataclasses.fields(obj):
        m = f.metadata
        val = _plain(getattr(obj, f.name))
        if isinstance(val, list) and len(set(map(str, val))) == 1 and not isinstance(val[0], list):
            val = f"{val[0]:g} (per axis)"
        elif isinstance(val, float):
            val = f"{val:g}"
        if m.get("choices"):
            allowed = " / ".join(f"`{c}`" for c in m["choices"])
        else:
            allowed = {"positive": "> 0", "nonneg": ">= 0", "any": "finite", "ge1": "integer >= 1"}.get(m.get("check"), "")
        rows.append(f"| `{sec}.{f.name}` | {val} | {m.get('unit', '-')} | {allowed} | {m.get('doc', '')} |")
    return rows + [""]
