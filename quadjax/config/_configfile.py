"""Config files (TOML), ``--set`` overrides and serialisation: the edge of the library.

Every value is checked before anything is compiled (``quadjax.config._keys``); errors are
``ConfigError`` with one message naming the key, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core._errors import NO_VALUE, ConfigError
from ..core._registry import FAMILIES, name_of
from ._config import PRESETS, Config
from ._keys import set_many
from ._validate import validate

__all__ = [
    "load_config",
    "load_paper_configs",
    "load_precision",
    "spec_precision",
    "resolved_preset",
    "paper_table",
    "META_TABLES",
    "PRECISIONS",
    "apply_overrides",
    "parse_set",
    "config_to_dict",
    "config_to_toml",
    "read_toml",
    "flatten",
]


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


#: Top-level tables of a config file that describe the run rather than the Config:
#: ``[run]`` (``precision``: the float dtype, honoured by the command line),
#: ``[provenance]`` (what wrote the file: read by nobody) and ``[paper]`` (the other
#: mechanisms' numbers of a ``quadjax paper`` comparison, read by ``load_paper_configs``).
META_TABLES = ("run", "provenance", "paper")
PRECISIONS = ("float32", "float64")


def _split_meta(items: dict) -> dict:
    """Remove the ``META_TABLES`` keys from ``items``; return them (checked)."""
    meta = {k: items.pop(k) for k in [k for k in items if k.split(".", 1)[0] in META_TABLES]}
    for k, v in meta.items():
        if k.startswith("run.") and k != "run.precision":
            raise ConfigError(k, v, "unknown key of [run]; valid: precision")
        if k == "run.precision" and v not in PRECISIONS:
            raise ConfigError(k, v, "must be one of " + ", ".join(map(repr, PRECISIONS)))
    return meta


def _base_and_items(path, sets: Sequence[str], preset: str | None):
    data = flatten(read_toml(path)) if path is not None else {}
    base = data.pop("preset", None)
    base = preset if preset is not None else (base or "paper")
    if not isinstance(base, str) or base not in PRESETS:
        raise ConfigError("preset", base, "must be one of " + ", ".join(map(repr, PRESETS)))
    items = dict(data)
    meta = _split_meta(items)
    over = dict(parse_set(s) for s in sets)
    meta.update(_split_meta(over))
    _drop_other_mechanism(items, over)
    items.update(over)
    return base, items, meta


def resolved_preset(path: str | Path | None = None, preset: str | None = None) -> str:
    """The base preset of a config file (its ``preset``, else ``paper``) unless ``preset``."""
    return _base_and_items(path, [], preset)[0]


def spec_precision(path) -> str | None:
    """The ``[run] precision`` of a sweep spec's ``base`` config file, or ``None``."""
    base = read_toml(path, "SPEC").get("base")
    return load_precision(Path(path).parent / base) if isinstance(base, str) and base else None


def load_precision(path: str | Path | None = None, sets: Iterable[str] = ()) -> str | None:
    """The float dtype a config file (its ``[run] precision``) or a ``run.precision=``
    override asks for (the override wins), or ``None`` if neither says."""
    return _base_and_items(path, list(sets), "paper")[2].get("run.precision")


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
        warnings.warn(
            f"the file's {', '.join(dropped)} belong to its mechanism {own or 'the preset default'!r}; "
            f"{picked!r} runs with its own defaults",
            UserWarning,
            stacklevel=4,
        )


def load_config(path: str | Path | None = None, sets: Iterable[str] = (), preset: str | None = None) -> Config:
    """A validated ``Config`` from a preset, a TOML file and ``key=value`` overrides.

    The TOML file may name its base with a top-level ``preset = "paper"`` (default).
    """
    base, items, _ = _base_and_items(path, list(sets), preset)
    mech = next((v for k, v in items.items() if k in ("mechanism", "mechanism.kind", "adapt.mechanism")), None)
    start = PRESETS[base](mech if isinstance(mech, str) and mech in FAMILIES["mechanism"] else None)
    return apply_overrides(start, items)


def _paper_tables(meta: dict) -> tuple[list[str] | None, dict[str, dict]]:
    """A paper config's ``[paper]`` table: the mechanisms compared and, per mechanism,
    its own ``mechanism.*`` numbers (``paper.mit_sm.beta_p`` -> ``mechanism.beta_p``)."""
    listed = meta.get("paper.mechanisms")
    if listed is not None and (
        not isinstance(listed, list) or not listed or not all(isinstance(m, str) for m in listed)
    ):
        raise ConfigError("paper.mechanisms", listed, "must be a non-empty list of mechanism names")
    own: dict[str, dict] = {}
    for k, v in meta.items():
        parts = k.split(".", 2)
        if parts[0] == "paper" and k != "paper.mechanisms":
            if len(parts) < 3:
                raise ConfigError(k, v, "must be a table [paper.<mechanism>] of that mechanism's numbers")
            own.setdefault(parts[1], {})[f"mechanism.{parts[2]}"] = v
    return listed, own


def load_paper_configs(
    path=None, sets: Iterable[str] = (), preset: str | None = None, mechanisms: Sequence[str] | None = None
) -> dict[str, Config]:
    """One config per mechanism for ``quadjax paper``: the preset's numbers for each
    mechanism, the file's common keys for all, its ``mechanism.*`` keys for the mechanism
    it names, and each other mechanism's numbers from its ``[paper.<mechanism>]`` table
    (0.1.0 files: each mechanism's own section).  The file's ``paper.mechanisms`` list
    (what a ``quadjax paper`` output's ``config.toml`` records) is the default of
    ``mechanisms``; so that file replays the whole comparison."""
    base, items, meta = _base_and_items(path, list(sets), preset)
    listed, tables = _paper_tables(meta)
    own = next((v for k, v in items.items() if k in ("mechanism", "mechanism.kind", "adapt.mechanism")), None)
    own = own if isinstance(own, str) else name_of(PRESETS[base]().mechanism)
    common = {k: v for k, v in items.items() if not (k.startswith("mechanism") or k == "adapt.mechanism")}
    mine = {k: v for k, v in items.items() if k.startswith("mechanism.") and k != "mechanism.kind"}
    out = {}
    for m in mechanisms or listed or tuple(FAMILIES["mechanism"]):
        FAMILIES["mechanism"].get(m) or set_many(Config(), {"mechanism": m})  # a clear error for a bad name
        others: dict = {}
        cfg = apply_overrides(PRESETS[base](m), {**common, "mechanism": m}, others=others)
        extra = {**dict(others.get(m, [])), **tables.get(m, {})}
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


def _unwritable(path: str, obj, name: str, value) -> ConfigError:
    section = path.split(".", 1)[0]
    return ConfigError(
        section,
        f"{type(obj).__name__}({name}={getattr(value, '__name__', type(value).__name__)})",
        f"cannot be written to a config file: {path}.{name} is a Python function, not data, so the file "
        "would not load back; run it from Python (qj.simulate, qj.sweep without an output directory), "
        "or register a trajectory class whose numbers are leaves",
    )


def _record_dict(obj, path: str = "") -> dict:
    d: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        v, kind, where = getattr(obj, f.name), f.metadata.get("kind"), f"{path}.{f.name}".lstrip(".")
        if kind == "choice" and not dataclasses.fields(v):
            d[f.name] = name_of(v)
        elif kind == "choice":
            d[f.name] = {"kind": name_of(v), **_record_dict(v, where)}
        elif dataclasses.is_dataclass(v):
            d[f.name] = _record_dict(v, where)
        elif callable(v):
            raise _unwritable(path, obj, f.name, v)
        else:
            d[f.name] = _plain(v)
    return d


def _metric_names(metrics) -> list[str]:
    """``metrics`` as the registered names a file holds (refused where a name would not
    load back as the same object)."""
    table = FAMILIES["metric"]
    for m in metrics:
        own = dataclasses.fields(m) if dataclasses.is_dataclass(m) else tuple(vars(m))
        if table.get(m.name) is not type(m) or own:
            raise ConfigError(
                "metrics",
                m.name,
                "cannot be written to a config file: only registered metrics without "
                "parameters can (register the class with qj.register('metric', cls))",
            )
    return [m.name for m in metrics]


def config_to_dict(cfg: Config) -> dict[str, Any]:
    """Nested plain-Python dict of every field (what ``config.toml`` holds).  ``plant``
    holds only the fields where the simulated vehicle differs from the nominal one.

    Raises ``ConfigError`` (naming the section, e.g. ``trajectory``) for a config that
    holds a Python function (``Custom(fn)``): it cannot be written and loaded back."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if f.name == "plant":
            q = _record_dict(cfg.quad, "quad")
            diff = {k: x for k, x in _record_dict(v, "plant").items() if x != q[k]}
            if diff:
                out["plant"] = diff
        elif f.metadata.get("kind") == "choice":
            out[f.name] = {"kind": name_of(v), **_record_dict(v, f.name)}
        elif f.metadata.get("kind") == "metrics":
            out[f.name] = _metric_names(v)
        else:
            out[f.name] = _record_dict(v, f.name)
    return out


def paper_table(configs: Mapping[str, Config], main: str) -> dict[str, Any]:
    """The ``[paper]`` table of a comparison's ``config.toml``: the mechanisms compared and
    every mechanism's own numbers but ``main``'s (which are its ``[mechanism]`` table)."""
    table: dict[str, Any] = {"mechanisms": list(configs)}
    for m, c in configs.items():
        if m != main:
            table[m] = {k: v for k, v in config_to_dict(c)["mechanism"].items() if k != "kind"}
    return table


def config_to_toml(
    cfg: Config,
    *,
    precision: str | None = None,
    provenance: Mapping | None = None,
    preset: str | None = None,
    paper: Mapping | None = None,
) -> str:
    """``config_to_dict(cfg)`` as TOML; with the optional run description a command
    writes: ``preset``, ``[run] precision`` (the float dtype, honoured on reload by the
    command line), ``[provenance]`` (``quadjax.config._provenance``; ignored on reload) and a
    comparison's ``[paper]`` table (``paper_table``)."""
    import tomli_w

    body = config_to_dict(cfg)
    head: dict[str, Any] = {"preset": preset} if preset is not None else {}
    if precision is not None:
        if precision not in PRECISIONS:
            raise ConfigError("precision", precision, "must be one of " + ", ".join(map(repr, PRECISIONS)))
        head["run"] = {"precision": precision}
    tail = {k: dict(v) for k, v in (("paper", paper), ("provenance", provenance)) if v is not None}
    header = (
        "# quadjax comparison: run it again with `quadjax paper config.toml`\n"
        if paper is not None
        else "# quadjax resolved configuration: run it again with `quadjax simulate config.toml`\n"
    )
    return header + tomli_w.dumps({**head, **body, **tail})
