"""Config files (TOML), ``--set`` overrides and serialisation: the edge of the library.

Every value is checked before anything is compiled (``quadjax.keys``); errors are
``ConfigError`` with one message naming the key, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ._config import PRESETS, Config
from ._errors import NO_VALUE, ConfigError
from ._keys import set_many
from ._registry import FAMILIES, name_of
from ._validate import validate

__all__ = ["load_config", "load_paper_configs", "apply_overrides", "parse_set", "config_to_dict", "config_to_toml",
           "read_toml", "flatten"]


def flatten(d: Mapping, prefix: str = "") -> dict[str, Any]:
    """Nested tables to dotted keys."""
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def parse_set(item: str) -> tuple[str, Any]:
    """Parse one ``key=value`` override; the value is read as TOML, else as a string."""
    if not isinstance(item, str) or "=" not in item:
        raise ConfigError(str(item), NO_VALUE, "an override must look like key=value, e.g. sim.dt=0.002")
    if not item.split("=", 1)[0].strip():
        raise ConfigError("--set", item, "an override must look like key=value, e.g. sim.dt=0.002")
    key, raw = (x.strip() for x in item.split("=", 1))
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def read_toml(path, what: str = "CONFIG") -> dict:
    """A TOML file as a dict, or a ``ConfigError`` naming the file and the problem."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(what, str(path), "must be an existing TOML file")
    try:
        text = p.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(what, str(path), f"is not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise ConfigError(what, str(path), f"cannot be read ({exc.strerror})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(what, str(path), f"is not valid TOML ({exc})") from None


def apply_overrides(cfg: Config, items: Mapping[str, Any] | Iterable[tuple[str, Any]], *, others=None) -> Config:
    """``cfg`` with dotted-key overrides applied and the whole config validated."""
    new = set_many(cfg, items, others=others)
    validate(new)
    return new


def _base_and_items(path, sets: Sequence[str], preset: str | None):
    data = flatten(read_toml(path)) if path is not None else {}
    base = data.pop("preset", None)
    base = preset if preset is not None else (base or "paper")
    if not isinstance(base, str) or base not in PRESETS:
        raise ConfigError("preset", base, "must be one of " + ", ".join(map(repr, PRESETS)))
    items = dict(data)
    over = dict(parse_set(s) for s in sets)
    _drop_other_mechanism(items, over)
    items.update(over)
    return base, items


_PICKS = ("mechanism", "mechanism.kind", "adapt.mechanism")


def _drop_other_mechanism(items: dict, over: dict) -> None:
    """An override that picks another mechanism than the file's drops the file's
    ``mechanism.*`` numbers (they belong to the file's mechanism), with a warning."""
    import warnings

    picked = next((v for k, v in over.items() if k in _PICKS), None)
    own = next((v for k, v in items.items() if k in _PICKS), None)
    if picked is None or picked == own:
        return
    dropped = [k for k in items if k.startswith("mechanism.") and k != "mechanism.kind"]
    for k in dropped + [k for k in items if k in _PICKS]:
        items.pop(k)
    if dropped:
        warnings.warn(f"the file's {', '.join(dropped)} belong to its mechanism {own or 'the preset default'!r}; "
                      f"{picked!r} runs with its own defaults", UserWarning, stacklevel=4)


def load_config(path: str | Path | None = None, sets: Iterable[str] = (), preset: str | None = None) -> Config:
    """A validated ``Config`` from a preset, a TOML file and ``key=value`` overrides.

    The TOML file may name its base with a top-level ``preset = "paper"`` (default).
    """
    base, items = _base_and_items(path, list(sets), preset)
    mech = next((v for k, v in items.items() if k in ("mechanism", "mechanism.kind", "adapt.mechanism")), None)
    start = PRESETS[base](mech if isinstance(mech, str) and mech in FAMILIES["mechanism"] else None)
    return apply_overrides(start, items)


def load_paper_configs(path=None, sets: Iterable[str] = (), preset: str | None = None, mechanisms: Sequence[str] | None = None) -> dict[str, Config]:
    """One config per mechanism for ``quadjax paper``: the preset's numbers for each
    mechanism, the file's common keys for all, and its ``mechanism.*`` keys for the
    mechanism it names (0.1.0 files: each mechanism's own section)."""
    base, items = _base_and_items(path, list(sets), preset)
    own = next((v for k, v in items.items() if k in ("mechanism", "mechanism.kind", "adapt.mechanism")), None)
    own = own if isinstance(own, str) else name_of(PRESETS[base]().mechanism)
    common = {k: v for k, v in items.items() if not (k.startswith("mechanism") or k == "adapt.mechanism")}
    mine = {k: v for k, v in items.items() if k.startswith("mechanism.") and k != "mechanism.kind"}
    out = {}
    for m in mechanisms or tuple(FAMILIES["mechanism"]):
        FAMILIES["mechanism"].get(m) or set_many(Config(), {"mechanism": m})  # a clear error for a bad name
        others: dict = {}
        cfg = apply_overrides(PRESETS[base](m), {**common, "mechanism": m}, others=others)
        extra = dict(others.get(m, []))
        if m == own:
            extra.update(mine)
        out[m] = apply_overrides(cfg, extra) if extra else cfg
    return out


def _plain(x):
    if isinstance(x, np.ndarray) or hasattr(x, "shape"):
        a = np.asarray(x)
        if a.dtype == np.uint32:
            return [int(v) for v in a.ravel()]
        a = a.astype(np.float64)
        return a.tolist() if a.ndim else float(a)
    return x


def _record_dict(obj) -> dict:
    d: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        v, kind = getattr(obj, f.name), f.metadata.get("kind")
        if kind == "choice" and not dataclasses.fields(v):
            d[f.name] = name_of(v)
        elif kind == "choice":
            d[f.name] = {"kind": name_of(v), **_record_dict(v)}
        elif dataclasses.is_dataclass(v):
            d[f.name] = _record_dict(v)
        else:
            d[f.name] = _plain(v)
    return d


def config_to_dict(cfg: Config) -> dict[str, Any]:
    """Nested plain-Python dict of every field (what ``config.toml`` holds).  ``plant``
    holds only the fields where the simulated vehicle differs from the nominal one."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if f.name == "plant":
            q = _record_dict(cfg.quad)
            diff = {k: x for k, x in _record_dict(v).items() if x != q[k]}
            if diff:
                out["plant"] = diff
        elif f.metadata.get("kind") == "choice":
            out[f.name] = {"kind": name_of(v), **_record_dict(v)}
        else:
            out[f.name] = _record_dict(v)
    return out


def config_to_toml(cfg: Config) -> str:
    import tomli_w

    header = "# quadjax resolved configuration: run it again with `quadjax simulate config.toml`\n"
    return header + tomli_w.dumps(config_to_dict(cfg))
