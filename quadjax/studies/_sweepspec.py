"""Sweep spec files (TOML): the base config, the mechanisms, fixed overrides and the
swept keys, checked before anything compiles.  quadjax 0.1.0 spec files still load:
their keys are translated (``quadjax.config._legacy``) with a warning naming the new key."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..config._config import Config
from ..config._configfile import apply_overrides, flatten, load_config, parse_set, read_toml
from ..config._legacy import is_legacy
from ..core._errors import ConfigError
from ..core._registry import name_of
from ._designs import (
    SweepParam,
    SweepSpec,
    check_mechanism_names,
    check_samples_seed,
    legacy_target,
    translate_key,
    validate_spec,
)

__all__ = ["load_sweep_spec", "SPEC_KEYS"]

#: The top-level keys of a sweep spec file.
SPEC_KEYS = ("base", "preset", "mechanisms", "design", "samples", "seed", "set", "params")
_PARAM_KEYS = ("low", "high", "scale", "num", "values")


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _param(key: str, pd) -> SweepParam:
    """One ``[params."KEY"]`` table."""
    if not isinstance(pd, Mapping):
        raise ConfigError(f"params.{key}", pd, "must be a table with low/high/scale/num or values")
    extra = sorted(set(pd) - set(_PARAM_KEYS))
    if extra:
        raise ConfigError(f"params.{key}.{extra[0]}", pd[extra[0]], "unknown; valid: " + ", ".join(_PARAM_KEYS))
    for bound in ("low", "high"):
        if bound in pd and not _is_number(pd[bound]):
            raise ConfigError(f"params.{key}.{bound}", pd[bound], "must be a number")
    num = pd.get("num")
    if num is not None and (not isinstance(num, int) or isinstance(num, bool)):
        raise ConfigError(f"params.{key}.num", num, "must be an integer >= 1")
    vals = pd.get("values")
    if vals is not None:
        if not isinstance(vals, list) or not all(_is_number(v) for v in vals):
            raise ConfigError(f"params.{key}.values", vals, "must be a list of numbers")
        vals = tuple(float(v) for v in vals)
    low, high = (None if b not in pd else float(pd[b]) for b in ("low", "high"))
    return SweepParam(key=key, low=low, high=high, scale=pd.get("scale", "linear"), num=num, values=vals)


def _is_mechanism_key(key: str) -> bool:
    """A key of the mechanism's own numbers (``mechanism.alpha_p``, 0.1.0 ``hosm.alpha_p``)."""
    if is_legacy(key):
        return legacy_target(key)[1] is not None
    return key.startswith("mechanism.") and key != "mechanism.kind"


def _fixed_items(d: dict, sets: Sequence[str]) -> list[tuple[str, Any]]:
    fixed = d.get("set", {})
    if not isinstance(fixed, Mapping):
        raise ConfigError("set", fixed, "must be a table of key = value overrides")
    items = dict(flatten(fixed))
    for s in sets:
        k, v = parse_set(s)
        items[k] = v
    return list(items.items())


def read_study_spec(path, sets: Sequence[str], valid_keys: Sequence[str], kind: str, arms_need: str):
    """``(table, base config, arms)`` of a study spec TOML with ``[arms.NAME]`` tables
    (``compare``, ``boundaries``): its keys checked against ``valid_keys`` (``kind`` names the
    spec in the error), the base config from ``base``/``preset`` with ``[set]`` and ``sets``
    applied, and each arm's overrides flattened (``arms_need``: what the error says is needed)."""
    p = Path(path)
    d = read_toml(p, "SPEC")
    for k in d:
        if k not in valid_keys:
            raise ConfigError(k, d[k], f"unknown {kind}-spec key; valid keys: " + ", ".join(valid_keys))
    if "base" in d and not (isinstance(d["base"], str) and d["base"]):
        raise ConfigError("base", d["base"], "must be the path of a config file (a string), relative to the spec")
    if "preset" in d and not isinstance(d["preset"], str):
        raise ConfigError("preset", d["preset"], "must be a preset name (a string)")
    cfg = load_config((p.parent / d["base"]) if "base" in d else None, preset=d.get("preset"))
    cfg = apply_overrides(cfg, _fixed_items(d, sets))
    arms = d.get("arms")
    if not isinstance(arms, Mapping) or not all(isinstance(v, Mapping) for v in arms.values()):
        raise ConfigError("arms", arms, f"needs [arms.NAME] tables of key = value overrides ({arms_need})")
    return d, cfg, {name: flatten(over) for name, over in arms.items()}


def study_spec_toml(command: str, items: Mapping[str, Any], arms: Mapping[str, Mapping], base: str) -> str:
    """The spec file of a study with arms on top of the config file ``base``: ``items`` (None
    left out, tuples as lists), then ``[arms.NAME]``, headed by how to run it again."""
    import tomli_w

    from ..config._configfile import _plain

    d: dict[str, Any] = dict(base=base)
    d.update({k: list(v) if isinstance(v, tuple) else v for k, v in items.items() if v is not None})
    d["arms"] = {name: {k: _plain(v) for k, v in over.items()} for name, over in arms.items()}
    return f"# quadjax {command}: run it again with `quadjax {command} spec.toml --out NEW`\n" + tomli_w.dumps(d)


def _mechanisms(d: dict, cfg: Config) -> tuple[str, ...]:
    mechs = d.get("mechanisms")
    if mechs is None:
        return (name_of(cfg.mechanism),)
    return check_mechanism_names([mechs] if isinstance(mechs, str) else mechs)


def _check_top(d: dict) -> None:
    for k in d:
        if k not in SPEC_KEYS:
            raise ConfigError(k, d[k], "unknown sweep-spec key; valid keys: " + ", ".join(sorted(SPEC_KEYS)))
    check_samples_seed(d.get("samples", 0), d.get("seed", 0))
    if "base" in d and not (isinstance(d["base"], str) and d["base"]):
        raise ConfigError("base", d["base"], "must be the path of a config file (a string), relative to the spec")
    if "preset" in d and not isinstance(d["preset"], str):
        raise ConfigError("preset", d["preset"], "must be a preset name (a string)")
    params = d.get("params", {})
    if not isinstance(params, Mapping) or not params:
        raise ConfigError(
            "params", params, 'needs at least one swept key, e.g. [params."mechanism.alpha_p"] low = 1e-4, high = 1e-1'
        )


def load_sweep_spec(path: str | Path, sets: Sequence[str] = ()) -> tuple[Config, SweepSpec]:
    """Read a sweep spec TOML: the base config, the mechanisms and the swept keys.

    Layout::

        base = "experiment.toml"   # optional config file (relative to this file)
        preset = "paper"           # optional base preset
        mechanisms = ["mit", "mit_hosm"]   # default: the base config's mechanism
        design = "grid"            # grid | uniform | loguniform | lhs
        samples = 0                # members for the random designs
        seed = 0
        [set]                      # fixed overrides of the base config
        "sim.duration" = 10.0      # (mechanism.* ones apply to every mechanism's config)
        [params."mechanism.alpha_p"]
        low = 1e-4
        high = 1e-1
        scale = "log"
        num = 16                   # grid points

    ``sets`` are ``key=value`` overrides added to ``[set]``.  Every swept or fixed key
    must exist for every mechanism of the spec.
    """
    p = Path(path)
    d = read_toml(p, "SPEC")
    _check_top(d)
    base = d.get("base")
    cfg = load_config((p.parent / base) if base else None, preset=d.get("preset"))
    items = _fixed_items(d, sets)
    cfg = apply_overrides(cfg, [(k, v) for k, v in items if not _is_mechanism_key(k)])
    mechs = _mechanisms(d, cfg)
    fixed = tuple((translate_key(k, mechs, "set"), v) for k, v in items if _is_mechanism_key(k))
    params = tuple(_param(translate_key(key, mechs, "params"), pd) for key, pd in d["params"].items())
    spec = SweepSpec(
        params,
        design=d.get("design", "grid"),
        samples=d.get("samples", 0),
        seed=d.get("seed", 0),
        mechanisms=mechs,
        fixed=fixed,
    )
    validate_spec(cfg, spec)
    return cfg, spec
