"""Checks of a whole ``Config`` before anything is compiled: every concrete leaf in its
range and shape, every variant an object of its family, and the cross-field rules.
Traced values are skipped (their static shape was checked when they were set).

A variant's own cross-field rules live on its class: ``check(cfg, key)`` raises
``ConfigError`` (``key`` is where the object sits, e.g. ``"mechanism"``), and ``validate``
calls it on every variant object of the config (classic twisting's ``r1 > r2``,
``Waypoints``' rows and times, the full model's ``thrust_to_weight >= 1``).  A check that
meets a traced value (a JAX type error when it reads it) is skipped."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator

import jax
import numpy as np

from ..core._errors import ConfigError
from ..core._registry import FAMILIES, PROTOCOLS
from ._keys import MAX_INT, check_frame, check_range, is_traced

__all__ = ["validate", "check_representable", "variants"]


def _check_object(prefix: str, obj) -> None:
    for f in dataclasses.fields(obj):
        key, v, meta = f"{prefix}{f.name}", getattr(obj, f.name), f.metadata
        kind = meta.get("kind")
        if kind == "choice":
            family = meta["family"]
            if isinstance(v, (str, type)) or any(not hasattr(v, m) for m in PROTOCOLS[family]):
                raise ConfigError(
                    key,
                    v if isinstance(v, str) else repr(v),
                    f"must be a {family} object, e.g. one of "
                    + ", ".join(map(repr, FAMILIES[family]))
                    + " (set names with Config.set)",
                )
        if kind == "static" and meta.get("check") == "frame":  # a registered rotor layout
            check_frame(key, v)
        if dataclasses.is_dataclass(v):
            _check_object(key + ".", v)
        elif kind == "leaf" and v is not None and not is_traced(v):
            arr = np.asarray(v, dtype=np.float64)
            shape = tuple(meta.get("shape", ()))
            if (
                arr.shape != shape
                and not (len(shape) == 2 and arr.ndim == 2 and arr.shape[1:] == shape[1:])
                and not (len(shape) == 1 and arr.ndim == 1 and prefix.startswith("trajectory"))
            ):
                if arr.ndim <= len(shape):  # a batch axis (vmap in_axes) is allowed on top
                    raise ConfigError(key, arr.tolist(), f"must have shape {shape}")
            check_range(key, arr, meta)


def _whole_steps(sim) -> None:
    """``sim.duration`` a whole number of steps of ``sim.dt`` (to floating-point rounding):
    ``N = round(T/dt)`` would otherwise run a horizon other than the one asked for."""
    ratio = sim.duration / sim.dt
    n = round(ratio)
    if abs(ratio - n) < 1e-9 * ratio:
        return
    near = [k * sim.dt for k in (math.floor(ratio), math.ceil(ratio)) if k >= 1]
    raise ConfigError(
        "sim.duration",
        sim.duration,
        f"is {ratio:.6g} steps of sim.dt = {sim.dt:g}, not a whole number; "
        "nearest valid durations: " + " or ".join(f"{t:.12g}" for t in near),
    )


def _sim(cfg) -> None:
    sim = cfg.sim
    from ._config import num_steps

    if sim.duration < sim.dt:
        raise ConfigError("sim.duration", sim.duration, f"must be >= sim.dt = {sim.dt}")
    _whole_steps(sim)
    if num_steps(sim) < sim.log_every:
        raise ConfigError("sim.log_every", sim.log_every, f"must be <= the number of steps ({num_steps(sim)})")
    if not is_traced(sim.t0) and np.ndim(sim.t0) == 0 and float(np.asarray(sim.t0)) >= sim.duration:
        raise ConfigError("sim.t0", float(np.asarray(sim.t0)), f"must be < sim.duration = {sim.duration}")


def _latency(cfg) -> None:
    """``latency.buffer`` an integer >= 0 and at most the run's steps; a concrete
    ``latency.delay`` shorter than the run and, with a set ``buffer``, inside it."""
    from ._config import num_steps

    lat, sim = getattr(cfg, "latency", None), cfg.sim
    if lat is None:
        return
    n = num_steps(sim)
    b = lat.buffer
    if not isinstance(b, (int, np.integer)) or isinstance(b, bool) or not 0 <= b <= n:
        raise ConfigError(
            "latency.buffer",
            b,
            f"must be an integer >= 0 and <= the number of steps ({n}); 0 sizes it from latency.delay",
        )
    if is_traced(lat.delay):
        return
    d = np.asarray(lat.delay, dtype=np.float64)
    shown = d.tolist()
    if not np.all(np.isfinite(d)) or not np.all(d >= 0):
        raise ConfigError("latency.delay", shown, "must be a finite number >= 0 (seconds)")
    worst = float(np.max(d)) if d.size else 0.0
    if worst >= sim.duration:
        raise ConfigError(
            "latency.delay", shown, f"is longer than the run: must be < sim.duration = {sim.duration:g} s"
        )
    if b and worst / sim.dt > b * (1 + 1e-9):
        need = math.ceil(worst / sim.dt - 1e-9)
        raise ConfigError(
            "latency.buffer",
            b,
            f"holds delays up to {b} steps ({b * sim.dt:g} s) but latency.delay = {worst:g} s needs "
            f"at least {need}; set latency.buffer >= {need}, or 0 to size it automatically",
        )


def variants(obj, prefix: str = "") -> Iterator[tuple[str, object]]:
    """``(key, object)`` of every variant of ``obj`` (its choice fields, nested ones too,
    and each object of a tuple of named objects, such as a tuple of metrics), in field
    order."""
    for f in dataclasses.fields(obj):
        key, v = f"{prefix}{f.name}", getattr(obj, f.name)
        named = (
            isinstance(v, (tuple, list)) and len(v) > 0 and all(isinstance(getattr(x, "name", None), str) for x in v)
        )
        if f.metadata.get("kind") == "choice" or named:
            for i, x in enumerate(v) if isinstance(v, (tuple, list)) else ((None, v),):
                yield (key if i is None else f"{key}[{i}]"), x
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            yield from variants(v, key + ".")


def _cross_field(cfg) -> None:
    """Every variant's own ``check(cfg, key)``; one that reads a traced value is skipped."""
    for key, obj in variants(cfg):
        check = getattr(obj, "check", None)
        if check is None or isinstance(obj, type):
            continue
        try:
            check(cfg, key)
        except jax.errors.JAXTypeError:  # a traced value: not inspected
            pass


MAX_STEPS = MAX_INT  # the step counter is int32


def check_representable(key: str, value, dtype) -> None:
    """``ConfigError`` unless every number of ``value`` survives the cast to ``dtype`` (no
    overflow to inf, no underflow of a non-zero value to 0)."""
    info = np.finfo(dtype)
    a = np.abs(np.asarray(value, dtype=np.float64))
    if np.any(a > info.max) or np.any((a > 0) & (a < info.tiny)):
        big = bool(np.any(a > info.max))
        bound = f"|x| > {info.max:.3g}" if big else f"0 < |x| < {info.tiny:.3g}"
        raise ConfigError(
            key,
            np.asarray(value).tolist(),
            f"is not representable in {np.dtype(dtype).name}, the run's dtype "
            f"({bound}); use float64 (--x64) or another value",
        )


def _representable(prefix: str, obj, dtype) -> None:
    """Every concrete float leaf of ``obj`` survives the cast to ``dtype``."""
    for f in dataclasses.fields(obj):
        key, v = f"{prefix}{f.name}", getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            _representable(key + ".", v, dtype)
        elif (
            f.metadata.get("kind") in ("leaf", "static")
            and v is not None
            and not is_traced(v)
            and not isinstance(v, (bool, str))
        ):
            try:
                np.asarray(v, dtype=np.float64)
            except (TypeError, ValueError):
                continue
            check_representable(key, v, dtype)


def validate(cfg, dtype=None) -> None:
    """Raise ``ConfigError`` for the first bad concrete value of ``cfg`` (and, given the
    run's ``dtype``, for values that do not survive the cast to it)."""
    _check_object("", cfg)
    from ._config import num_steps

    ratio = cfg.sim.duration / cfg.sim.dt
    if not ratio <= MAX_STEPS:
        key, val = ("sim.dt", cfg.sim.dt) if cfg.sim.dt < 1e-6 else ("sim.duration", cfg.sim.duration)
        raise ConfigError(key, val, f"gives {ratio:.3g} steps of sim.dt = {cfg.sim.dt:g}; at most {MAX_STEPS} steps")
    if num_steps(cfg.sim) < 1:
        raise ConfigError("sim.duration", cfg.sim.duration, f"must be >= sim.dt = {cfg.sim.dt}")
    if dtype is not None:
        _representable("", cfg, dtype)
    _sim(cfg)
    _latency(cfg)
    _cross_field(cfg)
