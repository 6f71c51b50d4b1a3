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
from ._disturbance import DISTURBANCES, NOISES
from ._trajectory import TRAJECTORIES

#: Sections whose type is chosen by a ``kind`` key.
KINDS = {"trajectory": TRAJECTORIES, "disturbance": DISTURBANCES, "noise": NOISES}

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
    if choices is not None and all(isinstance(c, bool) for c in choices):
        if not isinstance(value, bool):
            raise ConfigError(key, value, "must be true or false")
        return value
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


def _kind_of(section: str, obj) -> str:
    for name, typ in KINDS[section].items():
        if type(obj) is typ:
            return name
    return "custom"


def _coerce_key(key: str, name: str, value):
    import jax

    if name == "seed":
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise ConfigError(key, value, "must be an integer seed >= 0")
        return np.asarray(jax.random.key_data(jax.random.key(value)))
    if not (isinstance(value, list) and len(value) == 2 and all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 2**32 for v in value)):
        raise ConfigError(key, value, "must be a list of 2 unsigned 32-bit integers (or set .seed instead)")
    return np.asarray(value, dtype=np.uint32)


def apply_overrides(cfg: Config, items: Mapping[str, Any] | Iterable[tuple[str, Any]]) -> Config:
    """Return ``cfg`` with dotted-key overrides applied and validated.

    ``trajectory.kind``, ``disturbance.kind`` and ``noise.kind`` are applied first and
    reset that section to the kind's defaults.  ``plant.*`` keys describe the simulated
    vehicle where it differs from the nominal ``quad.*`` (unset ``plant`` fields take
    the nominal values).  Random kinds take ``seed = N`` (or the raw ``key``).
    """
    items = dict(items.items() if isinstance(items, Mapping) else items)
    sections = {s: getattr(cfg, s) for s in SECTIONS}
    for sec, registry in KINDS.items():
        kk = f"{sec}.kind"
        if kk in items:
            kind = items.pop(kk)
            if kind not in registry:
                raise ConfigError(kk, kind, "must be one of " + ", ".join(map(repr, registry)))
            if type(sections[sec]) is not registry[kind]:
                sections[sec] = registry[kind]()
    changes: dict[str, dict[str, Any]] = {}
    plant_items = {}
    for key, value in items.items():
        parts = key.split(".")
        if parts[0] not in sections:
            raise ConfigError(key, value, "unknown section; valid sections: " + ", ".join(SECTIONS))
        if parts[0] == "plant":
            plant_items[key] = value
            continue
        obj = sections[parts[0]]
        fields = _fields(obj)
        names = list(fields) + (["seed"] if any(f.metadata.get("kind") == "key" for f in fields.values()) else [])
        if len(parts) != 2 or parts[1] not in names:
            extra = f" ({parts[0]}.kind selects the type)" if parts[0] in KINDS else ""
            valid = ", ".join(f"{parts[0]}.{n}" for n in names) or "none for this kind"
            raise ConfigError(key, value, "unknown key; valid keys: " + valid + extra)
        if parts[1] == "seed":
            changes.setdefault(parts[0], {})["key"] = _coerce_key(key, "seed", value)
            continue
        f = fields[parts[1]]
        meta = f.metadata
        if meta.get("kind") == "leaf":
            v = _coerce_leaf(key, value, meta, getattr(obj, f.name))
        elif meta.get("kind") == "key":
            v = _coerce_key(key, "key", value)
        else:
            v = _coerce_static(key, value, meta, getattr(obj, f.name))
        changes.setdefault(parts[0], {})[f.name] = v
    sim_ch = changes.get("sim", {})
    if "smoothing" in sim_ch and "smooth" not in sim_ch:
        # giving ε > 0 asks for the smooth surrogates; ε = 0 for the exact laws
        sim_ch["smooth"] = bool(np.asarray(sim_ch["smoothing"]) > 0)
    for sec, ch in changes.items():
        sections[sec] = dataclasses.replace(sections[sec], **ch)
    if plant_items:
        base = sections["plant"] if sections["plant"] is not None else sections["quad"]
        fields = _fields(base)
        ch = {}
        for key, value in plant_items.items():
            parts = key.split(".")
            if len(parts) != 2 or parts[1] not in fields:
                raise ConfigError(key, value, "unknown key; valid keys: " + ", ".join(f"plant.{n}" for n in fields))
            ch[parts[1]] = _coerce_leaf(key, value, fields[parts[1]].metadata, None)
        sections["plant"] = dataclasses.replace(base, **ch)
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
        if obj is None:  # plant identical to the nominal vehicle
            continue
        d: dict[str, Any] = {}
        if sec in KINDS:
            d["kind"] = _kind_of(sec, obj)
            if d["kind"] == "custom":
                out[sec] = d
                continue
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if f.metadata.get("kind") == "key":
                d[f.name] = [int(x) for x in np.asarray(v).ravel()]
            else:
                d[f.name] = _plain(v)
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
        "axes) or a list `[roll, pitch, yaw]`. A top-level `preset = \"paper\"|\"os4\"|\"paper-tuned\"` picks",
        "the base. Defaults are those of the `paper` preset.",
        "",
    ]
    for sec in SECTIONS:
        obj = getattr(cfg, sec)
        if sec in KINDS:
            reg = KINDS[sec]
            default = _kind_of(sec, obj)
            lines += [f"## `{sec}`", "", f"`{sec}.kind` selects the type: " + ", ".join(f"`{k}`" for k in reg) + f" (default `{default}`). Each kind has its own keys; random kinds also take `{sec}.seed` (an integer).", ""]
            for kind, typ in reg.items():
                lines += [f"### `{sec}.kind = \"{kind}\"`", "", (typ.__doc__ or "").strip().splitlines()[0], ""]
                inst = typ()
                if dataclasses.fields(inst):
                    lines += _rows(sec, inst)
            continue
        if sec == "plant":
            lines += ["## `plant`", "", "The simulated vehicle where it differs from the nominal `quad` (model mismatch). Same keys as `quad` (`plant.mass`, `plant.ix`, ...); unset ones take the nominal values. Default: no `plant` section, the plant is the nominal vehicle.", ""]
            continue
        lines += [f"## `{sec}`", "", (type(obj).__doc__ or "").strip().splitlines()[0], ""]
        lines += _rows(sec, obj)
    return "\n".join(lines) + "\n"


def _rows(sec, obj):
    rows = ["| key | default | unit | allowed | meaning |", "|---|---|---|---|---|"]
    for f in dataclasses.fields(obj):
        m = f.metadata
        if m.get("kind") == "key":
            rows.append(f"| `{sec}.seed` | - | - | integer >= 0 | seed of the PRNG key (or give the raw `{sec}.key` as 2 integers) |")
            continue
        val = _plain(getattr(obj, f.name))
        if isinstance(val, list) and len(set(map(str, val))) == 1 and not isinstance(val[0], list):
            val = f"{val[0]:g} (per axis)"
        elif isinstance(val, float):
            val = f"{val:g}"
        if m.get("choices"):
            allowed = " / ".join(f"`{str(c).lower() if isinstance(c, bool) else c}`" for c in m["choices"])
        else:
            allowed = {"positive": "> 0", "nonneg": ">= 0", "any": "finite", "ge1": "integer >= 1"}.get(m.get("check"), "")
        rows.append(f"| `{sec}.{f.name}` | {val} | {m.get('unit', '-')} | {allowed} | {m.get('doc', '')} |")
    return rows + [""]
