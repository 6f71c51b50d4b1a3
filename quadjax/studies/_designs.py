"""What a sweep varies: the swept keys (``SweepParam``), the design over them
(``SweepSpec``, ``design_points``), the checks done before anything compiles
(``validate_spec``) and how one row of swept values becomes a config (``apply_row``).

Mechanisms are objects: a spec names them (``mechanisms = ["mit", "mit_hosm"]``) and each
name becomes a config with ``mechanism_config`` (the base config's own mechanism object
if it has that name, else the registered class's defaults).  A swept or fixed key must
exist for every mechanism of the spec.  Every key goes through ``quadjax.config._keys``.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..config._config import Config
from ..config._keys import field_meta, fold_stream, leaf_keys, set_value
from ..config._legacy import QuadjaxDeprecationWarning, converted, is_legacy
from ..config._legacy import translate as translate_legacy
from ..config._validate import validate
from ..core._errors import NO_VALUE, ConfigError
from ..core._registry import lookup, name_of, names

__all__ = [
    "DESIGNS",
    "SweepParam",
    "SweepSpec",
    "validate_spec",
    "design_points",
    "apply_row",
    "sweepable_meta",
    "mechanism_config",
    "mechanism_configs",
    "unit_design",
    "legacy_target",
    "translate_key",
    "check_mechanism_names",
    "check_design",
    "check_keys",
    "size_delay_lines",
]

#: Design names: a grid, i.i.d. uniform (or log-uniform) samples, and the scrambled,
#: seeded quasi-random designs of ``scipy.stats.qmc``: Latin hypercube (one sample per
#: stratum per key), Sobol' (balanced for a power-of-two sample count) and Halton.
DESIGNS = ("grid", "uniform", "loguniform", "lhs", "sobol", "halton")


def _default_mechanisms() -> tuple[str, ...]:
    return (name_of(Config().mechanism),)


@dataclasses.dataclass(frozen=True)
class SweepParam:
    """One swept key.

    ``key`` is a dotted config path to a numeric leaf, optionally with an axis index
    (``reference.omega_n[1]`` sweeps pitch only; without an index a per-axis field is set
    on all axes).  A PRNG key (``noise.key``) is swept as an integer stream index.  Give
    either ``values`` (explicit grid) or ``low``/``high`` with ``scale`` (``linear`` or
    ``log``) and, for grids, ``num`` points.
    """

    key: str
    low: float | None = None
    high: float | None = None
    scale: str = "linear"
    num: int | None = None
    values: tuple[float, ...] | None = None


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """What to sweep: a design over ``params`` for each of ``mechanisms`` (registered
    names; default: the default config's mechanism).  ``fixed`` holds ``(key, value)``
    overrides applied to every mechanism's config (a spec file's ``[set] mechanism.*``)."""

    params: tuple[SweepParam, ...]
    design: str = "grid"
    samples: int = 0
    seed: int = 0
    mechanisms: tuple[str, ...] = dataclasses.field(default_factory=_default_mechanisms)
    fixed: tuple[tuple[str, Any], ...] = ()

    def to_dict(self) -> dict:
        d = dict(
            design=self.design,
            samples=self.samples,
            seed=self.seed,
            mechanisms=list(self.mechanisms),
            params=[{k: v for k, v in dataclasses.asdict(p).items() if v is not None} for p in self.params],
        )
        if self.fixed:
            d["fixed"] = {k: v for k, v in self.fixed}
        return d


# ------------------------------------------------------------------- 0.1.0 keys


def legacy_target(key: str) -> tuple[str | None, str | None]:
    """``(current key, owning mechanism or None)`` of a 0.1.0 key, by ``_legacy``'s rules
    (``hosm.alpha_p`` -> ``("mechanism.alpha_p", "mit_hosm")``, ``sim.model`` ->
    ``("model", None)``); ``(None, None)`` if it has no single numeric equivalent."""
    others: dict = {}
    probe = [("mechanism", "<none>"), ("model", "full"), (key, 1.0)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", QuadjaxDeprecationWarning)
        out = translate_legacy(Config(), probe, others)
    got = [k for k, _ in out[2:] if not k.endswith(".kind")]
    if got:
        return got[-1], None
    if others:
        owner, pairs = next(iter(others.items()))
        return pairs[0][0], owner
    return None, None


def _unit_changed(key: str, where: str | None = None) -> ConfigError:
    """A 0.2 key in another unit, named where its values would be read in the old unit."""
    new, old_unit, unit, factor = converted(key)
    shown: tuple[str, Any] = (
        (where, key) if where and where.startswith("--") else (f"{where}.{key}" if where else key, NO_VALUE)
    )
    return ConfigError(
        *shown, f"is the quadjax 0.2 key in {old_unit}; name {new} [{unit}] instead (values times {factor:.6g})"
    )


def translate_key(key: str, mechanisms: Sequence[str], where: str = "params") -> str:
    """The current key for ``key`` (one ``QuadjaxDeprecationWarning`` if it is a 0.1.0
    key).  A 0.1.0 mechanism key (``hosm.alpha_p``) is translated only when every one of
    ``mechanisms`` is the mechanism owning it; otherwise a ``ConfigError`` names the new key."""
    if not is_legacy(key):
        return key
    if converted(key):
        raise _unit_changed(key, where)
    new, owner = legacy_target(key)
    if new is None:
        raise ConfigError(f"{where}.{key}", NO_VALUE, "is a quadjax 0.1.0 key with no single numeric equivalent now")
    lacking = [m for m in mechanisms if owner is not None and m != owner]
    if lacking and where.startswith("--"):
        raise ConfigError(
            where,
            key,
            f"the 0.1.0 key {key} is now {new} of mechanism {owner!r} only, not of {', '.join(map(repr, lacking))}",
        )
    if lacking:
        raise ConfigError(
            new,
            key,
            f"the 0.1.0 key {key} is now {new} of mechanism {owner!r} only, but this spec also "
            f"runs {', '.join(map(repr, lacking))}; use {new} with mechanisms = [{owner!r}]",
        )
    warnings.warn(f"quadjax 0.1.0 key: {where}.{key} is now {new}", QuadjaxDeprecationWarning, stacklevel=3)
    return new


# --------------------------------------------------------------------- mechanisms


def _is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def check_samples_seed(samples, seed) -> None:
    """``samples`` an integer >= 0 and ``seed`` an integer in [0, 2**32), else the ConfigError."""
    if not _is_int(samples) or samples < 0:
        raise ConfigError("samples", samples, "must be an integer >= 0")
    if not _is_int(seed) or not 0 <= seed < 2**32:
        raise ConfigError("seed", seed, "must be an integer in [0, 2**32)")


def check_mechanism_names(mechanisms: Sequence[str], key: str = "mechanisms") -> tuple[str, ...]:
    """The names as a tuple, each checked against the registry (at call time)."""
    allowed = "must be a non-empty list of distinct names from " + ", ".join(map(repr, names("mechanism")))
    if isinstance(mechanisms, str) or not isinstance(mechanisms, (list, tuple)) or not mechanisms:
        raise ConfigError(key, mechanisms if not isinstance(mechanisms, tuple) else list(mechanisms), allowed)
    for m in mechanisms:
        lookup("mechanism", m, key)
    if len(set(mechanisms)) != len(mechanisms):
        raise ConfigError(key, list(mechanisms), allowed)
    return tuple(mechanisms)


def mechanism_config(cfg: Config, name: str) -> Config:
    """``cfg`` running mechanism ``name``: its own mechanism object if it has that name,
    else the registered class with its defaults."""
    lookup("mechanism", name, "mechanisms")
    return cfg if name_of(cfg.mechanism) == name else cfg.with_mechanism(name)


def _lacking(key: str, name: str, mcfg: Config, value=NO_VALUE) -> ConfigError:
    valid = [k for k in leaf_keys(mcfg) if k.startswith("mechanism.")]
    return ConfigError(
        key,
        value,
        f"mechanism {name!r} has no such key (every mechanism of the spec needs it); "
        f"valid keys of {name!r}: " + (", ".join(valid) or "none"),
    )


def mechanism_configs(cfg: Config, spec: SweepSpec) -> dict[str, Config]:
    """One validated config per mechanism of ``spec``, with ``spec.fixed`` applied."""
    out = {}
    for name in check_mechanism_names(spec.mechanisms):
        mcfg = mechanism_config(cfg, name)
        for key, value in spec.fixed:
            try:
                mcfg = set_value(mcfg, key, value)
            except ConfigError as exc:
                if exc.key == key and key.startswith("mechanism.") and "unknown key" in exc.allowed:
                    raise _lacking(key, name, mcfg, value) from None
                raise
        validate(mcfg)
        out[name] = mcfg
    return out


# ----------------------------------------------------------------------- checks


def sweepable_meta(cfg: Config, key: str, mechanism: str | None = None) -> dict:
    """The metadata of a swept key: a numeric leaf (scalar, per-axis or one axis ``[i]``)
    or a PRNG key (swept as a stream index)."""
    if converted(key):
        raise _unit_changed(key)
    if is_legacy(key):
        new = legacy_target(key)[0]
        raise ConfigError(
            key, NO_VALUE, f"is a quadjax 0.1.0 key (now {new}); spec files are translated by load_sweep_spec"
        )
    try:
        meta = field_meta(cfg, key)
    except ConfigError as exc:
        if mechanism is not None and key.startswith("mechanism.") and "unknown key" in exc.allowed:
            raise _lacking(key, mechanism, cfg) from None
        raise
    shape = meta.get("shape", ())
    if meta.get("kind") == "key":
        return dict(meta, shape=())
    if meta.get("kind") != "leaf" or len(shape) > 1:
        sec = key.split(".")[0]
        ok = [k for k in leaf_keys(cfg) if k.startswith(sec + ".") and len(field_meta(cfg, k).get("shape", ())) <= 1]
        raise ConfigError(key, NO_VALUE, f"not a numeric leaf; sweepable keys in [{sec}]: " + (", ".join(ok) or "none"))
    return meta


def check_design(spec: SweepSpec) -> None:
    if spec.design not in DESIGNS:
        raise ConfigError("design", spec.design, "must be one of " + ", ".join(map(repr, DESIGNS)))
    if not spec.params:
        raise ConfigError("params", [], "a sweep needs at least one swept key")
    check_samples_seed(spec.samples, spec.seed)
    if spec.design != "grid" and spec.samples < 1:
        raise ConfigError("samples", spec.samples, f"design {spec.design!r} needs samples >= 1")
    if spec.design == "grid" and spec.samples > 0:
        raise ConfigError(
            "samples",
            spec.samples,
            "is not used by design = 'grid' (its members are the grid's points, "
            "params.*.num or values); remove it, or pick a random design: " + ", ".join(map(repr, DESIGNS[1:])),
        )
    keys = [p.key for p in spec.params]
    for k in keys:
        if keys.count(k) > 1:
            raise ConfigError(f"params.{k}", NO_VALUE, "is swept twice")
        base = k.split("[", 1)[0]
        if base != k and base in keys or any(o != k and o.split("[", 1)[0] == base and "[" not in o for o in keys):
            raise ConfigError(
                f"params.{k}",
                NO_VALUE,
                f"overlaps another swept key of {base}: sweep {base} or its axes {base}[i], not both",
            )
    _check_members(spec)


#: The most members one sweep may have (a larger design is refused before it is built).
MAX_MEMBERS = 10**8


def _check_members(spec: SweepSpec) -> None:
    allowed = f"at most {MAX_MEMBERS:.0e} members per sweep"
    if spec.design != "grid":
        if spec.samples > MAX_MEMBERS:
            raise ConfigError("samples", spec.samples, allowed)
        return
    n = 1
    for p in spec.params:
        m = len(p.values) if p.values is not None else (p.num if isinstance(p.num, int) and p.num > 0 else 1)
        if m > MAX_MEMBERS:
            raise ConfigError(f"params.{p.key}.num", m, allowed)
        n *= m
    if n > MAX_MEMBERS:
        raise ConfigError("params", n, f"the grid has {n:.3g} members; {allowed}")


def _param_values(spec: SweepSpec, p: SweepParam) -> np.ndarray:
    """The extreme values of ``p`` (checked), for the range check against the field."""
    k = f"params.{p.key}"
    if p.scale not in ("linear", "log"):
        raise ConfigError(f"{k}.scale", p.scale, "must be 'linear' or 'log'")
    if p.values is not None:
        vals = np.asarray(p.values, dtype=float)
        if vals.size == 0:
            raise ConfigError(f"{k}.values", list(p.values), "is empty")
        if not np.all(np.isfinite(vals)):
            raise ConfigError(f"{k}.values", list(p.values), "must be finite numbers")
        if spec.design != "grid":
            raise ConfigError(f"{k}.values", list(p.values), "explicit values need design = 'grid'")
        return vals
    if p.low is None or p.high is None:
        raise ConfigError(k, NO_VALUE, "needs low and high (or values)")
    vals = np.asarray([p.low, p.high], dtype=float)
    for name, v in (("low", p.low), ("high", p.high)):
        if not np.isfinite(v):
            raise ConfigError(f"{k}.{name}", v, "low and high must be finite")
    if not p.high > p.low:
        raise ConfigError(f"{k}.high", p.high, f"empty range: high must be > low = {p.low}")
    if (spec.design == "loguniform" or p.scale == "log") and not p.low > 0:
        raise ConfigError(f"{k}.low", p.low, "log scale needs low > 0")
    if spec.design == "grid" and (not isinstance(p.num, int) or p.num < 1):
        raise ConfigError(f"{k}.num", NO_VALUE if p.num is None else p.num, "grid design needs num >= 1 points")
    return vals


def check_keys(mcfgs: dict[str, Config], keys: Sequence[str]) -> list[dict]:
    """The metadata of every swept key, checked for every mechanism's config."""
    return [[sweepable_meta(mcfg, key, name) for name, mcfg in mcfgs.items()][0] for key in keys]


def validate_spec(cfg: Config, spec: SweepSpec) -> None:
    """Reject bad specs (design, mechanisms, keys, ranges) before anything is compiled."""
    check_design(spec)
    metas = check_keys(mechanism_configs(cfg, spec), [p.key for p in spec.params])
    for p, meta in zip(spec.params, metas):
        vals, check, k = _param_values(spec, p), meta.get("check"), f"params.{p.key}"
        if check == "positive" and not np.all(vals > 0):
            raise ConfigError(k, vals.tolist(), f"{p.key} must be > 0: the range must stay positive")
        if check == "nonneg" and not np.all(vals >= 0):
            raise ConfigError(k, vals.tolist(), f"{p.key} must be >= 0: the range must stay non-negative")
        if meta.get("kind") == "key" and not (
            np.all(vals >= 0) and np.all(vals < 2**32) and np.all(vals == np.round(vals))
        ):
            raise ConfigError(k, f"{float(vals.max()):g}", "a swept PRNG key is a stream index: integers in [0, 2**32)")
        if p.key.split("[", 1)[0] == "sim.t0" and not np.all(vals < cfg.sim.duration):
            raise ConfigError(
                k, float(vals.max()), f"must stay < sim.duration = {cfg.sim.duration} (the L2 window would be empty)"
            )


def size_delay_lines(mcfgs: dict[str, Config], keys: Sequence[str], points: np.ndarray) -> dict[str, Config]:
    """Each config with a delay line for the largest ``latency.delay`` it will run (its own
    or a swept value: ``core._latency.sized``); a swept delay longer than the run, or than a
    set ``latency.buffer`` holds, is refused (the ``ConfigError`` of ``validate``)."""
    from ..core._latency import sized

    cols = [j for j, k in enumerate(keys) if k == "latency.delay"]
    if not cols:
        return {m: sized(c) for m, c in mcfgs.items()}
    worst = float(np.max(points[:, cols[0]])) if points.shape[0] else 0.0
    out = {}
    for m, c in mcfgs.items():
        d = max(worst, float(np.max(np.asarray(c.latency.delay, dtype=np.float64))))
        try:
            validate(set_value(c, "latency.delay", d))  # the range, the run's length, a set buffer
        except ConfigError as exc:
            raise ConfigError(
                "params.latency.delay" if exc.key == "latency.delay" else exc.key, exc.value, exc.allowed
            ) from None
        out[m] = sized(c, d)
    return out


# ---------------------------------------------------------------------- designs


def _grid_axis(spec: SweepSpec, p: SweepParam) -> np.ndarray:
    if p.values is not None:
        return np.asarray(p.values, dtype=float)
    if p.num == 1:
        return np.asarray([p.low], dtype=float)
    assert p.low is not None and p.high is not None and p.num is not None  # validate_spec: a grid range has all three
    if spec.design == "loguniform" or p.scale == "log":
        return np.geomspace(p.low, p.high, p.num)
    return np.linspace(p.low, p.high, p.num)


def _from_unit(spec: SweepSpec, p: SweepParam, u: np.ndarray) -> np.ndarray:
    assert p.low is not None and p.high is not None  # validate_spec: a random design's range has both ends
    if spec.design == "loguniform" or p.scale == "log":
        return np.exp(np.log(p.low) + u * (np.log(p.high) - np.log(p.low)))
    return p.low + u * (p.high - p.low)


def unit_design(design: str, n: int, d: int, seed: int) -> np.ndarray:
    """``n`` points of ``design`` in the unit cube ``[0, 1)^d``, seeded: ``uniform`` /
    ``loguniform`` are i.i.d. (NumPy's generator), ``lhs``, ``sobol`` and ``halton`` the
    scrambled ``scipy.stats.qmc`` designs."""
    from scipy.stats import qmc

    if design in ("uniform", "loguniform"):
        return np.random.default_rng(seed).random((n, d))
    engine = {"lhs": qmc.LatinHypercube, "sobol": qmc.Sobol, "halton": qmc.Halton}[design](d, scramble=True, rng=seed)
    with warnings.catch_warnings():  # Sobol': a sample count that is not a power of 2 only loses the balance
        warnings.filterwarnings("ignore", message=".*balance properties.*", category=UserWarning)
        return engine.random(n)


def design_points(spec: SweepSpec) -> np.ndarray:
    """The (members, params) table of swept values in float64, seeded and reproducible."""
    if spec.design == "grid":
        mesh = np.meshgrid(*[_grid_axis(spec, p) for p in spec.params], indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)
    u = unit_design(spec.design, spec.samples, len(spec.params), spec.seed)
    return np.stack([_from_unit(spec, p, u[:, j]) for j, p in enumerate(spec.params)], axis=1)


def apply_row(cfg: Config, keys: Sequence[str], row) -> Config:
    """``cfg`` with ``row[j]`` at ``keys[j]`` (traced values welcome): a PRNG key takes
    stream ``row[j]`` of itself (``fold_stream``), every other key ``set_value``.
    ``quad.*`` keys are applied before ``plant.*`` ones (the plant follows the nominal
    vehicle only where it is not swept itself)."""
    order = sorted(range(len(keys)), key=lambda j: keys[j].startswith("plant."))
    for j in order:
        key = keys[j]
        if field_meta(cfg, key).get("kind") == "key":
            cfg = fold_stream(cfg, key, row[j])
        else:
            cfg = set_value(cfg, key, row[j])
    return cfg
