"""Failure boundaries of several arms on several vehicles: one ``failure_boundary`` per
(vehicle, arm) in the same key and range, e.g. the delay margin of every controller on
every vehicle preset (``docs/compare.md``, "Failure boundaries").

``boundaries(base, arms, key, low, high, vehicles=...)`` checks every (vehicle, arm) config
and the key at both ends of the range before anything compiles, then bisects each in turn
(``failure_boundary``: a bracket narrower than ``tol`` and a confirming batch around it).
With ``journal=PATH`` each finished row is written there as it completes, and a rerun of
the same study reads the rows it finds instead of computing them again, so an interrupted
study loses at most the row it was on.  A row whose range has no boundary (the run fails
at ``low`` or still succeeds at ``high``) says so; it is never given a number.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..config._jsonio import dumps_strict, strict_sha256
from ..core._errors import NO_VALUE, ConfigError
from ._boundary import Boundary, check_search, failure_boundary
from ._store import atomic_write

__all__ = [
    "BoundaryRow",
    "BoundaryStudy",
    "boundaries",
    "load_boundary_spec",
    "boundary_spec_to_toml",
    "BOUNDARY_SPEC_KEYS",
]

#: The keys of a boundaries spec file (``load_boundary_spec``).
BOUNDARY_SPEC_KEYS = ("base", "preset", "vehicles", "key", "low", "high", "tol", "confirm", "set", "arms")


@dataclasses.dataclass(frozen=True)
class BoundaryRow:
    """One (vehicle, arm): its config's hash and its ``Boundary``; ``seconds``: wall time of
    its search (0 when read from a journal, ``resumed`` True)."""

    vehicle: str | None
    arm: str
    config_hash: str
    boundary: Boundary
    seconds: float = 0.0
    resumed: bool = False

    def lowest_failure(self) -> float:
        """The smallest value of every probe and confirming run that failed (``nan`` if none
        did): the bracket's upper end when the outcome is monotone around it, lower when a
        confirming run below the bracket failed."""
        b = self.boundary
        bad = [v for v, ok in b.probes if not ok] + [
            float(v) for v, ok in zip(b.confirm_values, b.confirm_success) if not ok
        ]
        return min(bad) if bad else math.nan

    def outcome(self) -> str:
        """``"boundary"``, ``"fails at low"`` or ``"no failure up to high"``."""
        b = self.boundary
        if b.found:
            return "boundary"
        ok_low = b.probes[0][1] if b.probes else True
        return "no failure up to high" if ok_low else "fails at low"


@dataclasses.dataclass(frozen=True)
class BoundaryStudy:
    """The rows of ``boundaries``, in (vehicle, arm) order.  ``study_hash``: SHA-256 of every
    row's config hash and the search's settings."""

    key: str
    low: float
    high: float
    tol: float
    confirm: int
    arms: dict
    vehicles: tuple[str, ...]
    rows: tuple[BoundaryRow, ...]
    study_hash: str
    dtype: str

    def get(self, arm: str, vehicle: str | None = None) -> Boundary:
        """The ``Boundary`` of ``arm`` (on ``vehicle``, required when the study has vehicles)."""
        if vehicle is None and self.vehicles:
            raise KeyError(f"this study has vehicles {list(self.vehicles)}: give vehicle=")
        for r in self.rows:
            if r.arm == arm and r.vehicle == vehicle:
                return r.boundary
        raise KeyError(f"no row for arm {arm!r}" + ("" if vehicle is None else f" on {vehicle!r}"))

    def markdown(self) -> str:
        """``boundaries.md``: one table row per (vehicle, arm)."""
        head = [
            f"# Failure boundaries in `{self.key}`",
            "",
            f"Study hash `{self.study_hash}`; range [{self.low:g}, {self.high:g}], bracket width < {self.tol:g}, "
            f"{self.confirm} confirming runs around each bracket; {self.dtype}. Success: the run did not diverge "
            "(`Metrics.ok`). *consistent*: every confirming run below the bracket succeeded and every one above it "
            "failed; where not, the outcome is not monotone there and *lowest failure* (the smallest value of any run "
            "that failed) may lie below the bracket.",
            "",
        ]
        vcol, vsep = ("| vehicle ", "|---") if self.vehicles else ("", "")
        lines = [
            f"{vcol}| arm | succeeds up to | fails from | boundary ≈ | consistent | lowest failure | runs |",
            f"{vsep}|---|---|---|---|---|---|---|",
        ]
        for r in self.rows:
            b = r.boundary
            v = f"| {r.vehicle} " if self.vehicles else ""
            runs = len(b.probes) + len(b.confirm_values)
            if b.found:
                lo, hi = b.bracket
                low_fail = r.lowest_failure()
                lines.append(
                    f"{v}| {r.arm} | {lo:.4g} | {hi:.4g} | {b.value:.4g} | {b.consistent} | {low_fail:.4g} | {runs} |"
                )
            elif r.outcome() == "fails at low":
                lines.append(
                    f"{v}| {r.arm} | — | {self.low:g} (fails at the low end) | < {self.low:g} | — "
                    f"| {self.low:g} | {runs} |"
                )
            else:
                lines.append(
                    f"{v}| {r.arm} | {self.high:g} (no failure in the range) | — | > {self.high:g} | — | — | {runs} |"
                )
        return "\n".join(head + lines) + "\n"

    def to_dict(self) -> dict:
        """Strict-JSON-ready: the settings and every row with its probes and confirming batch."""
        return dict(
            key=self.key,
            low=self.low,
            high=self.high,
            tol=self.tol,
            confirm=self.confirm,
            dtype=self.dtype,
            study_hash=self.study_hash,
            vehicles=list(self.vehicles),
            arms=self.arms,
            rows=[
                dict(
                    _row_dict(r),
                    outcome=r.outcome(),
                    lowest_failure=None if math.isnan(r.lowest_failure()) else r.lowest_failure(),
                    seconds=r.seconds,
                    resumed=r.resumed,
                )
                for r in self.rows
            ],
        )


def _boundary_dict(b: Boundary) -> dict:
    return dict(
        key=b.key,
        value=None if math.isnan(b.value) else b.value,
        bracket=list(b.bracket),
        found=b.found,
        probes=[[v, ok] for v, ok in b.probes],
        confirm_values=[float(x) for x in b.confirm_values],
        confirm_success=[bool(x) for x in b.confirm_success],
        consistent=b.consistent,
    )


def _boundary_from(d: Mapping) -> Boundary:
    return Boundary(
        d["key"],
        math.nan if d["value"] is None else float(d["value"]),
        (float(d["bracket"][0]), float(d["bracket"][1])),
        bool(d["found"]),
        tuple((float(v), bool(ok)) for v, ok in d["probes"]),
        np.asarray(d["confirm_values"], dtype=np.float64),
        np.asarray(d["confirm_success"], dtype=bool),
        bool(d["consistent"]),
    )


def _row_dict(r: BoundaryRow) -> dict:
    return dict(vehicle=r.vehicle, arm=r.arm, config_hash=r.config_hash, boundary=_boundary_dict(r.boundary))


def _read_journal(path: Path | None) -> dict[str, dict]:
    if path is None or not path.exists():
        return {}
    try:
        d = json.loads(path.read_text())
        return {k: v for k, v in d.items() if isinstance(v, dict)}
    except (OSError, ValueError):  # a damaged journal is recomputed, never trusted
        return {}


def _write_journal(path: Path, rows: dict[str, dict]) -> None:
    atomic_write(path, dumps_strict(rows))


def _check_arms(arms) -> dict[str, dict]:
    if not isinstance(arms, Mapping) or not arms:
        raise ConfigError(
            "arms",
            arms if arms is None else dict(arms) if isinstance(arms, Mapping) else repr(arms),
            "needs at least one NAME = {key: value, ...} of overrides",
        )
    for name, over in arms.items():
        if not isinstance(name, str) or not name:
            raise ConfigError("arms", name, "arm names must be non-empty strings")
        if not isinstance(over, Mapping):
            raise ConfigError(f"arms.{name}", over, "must be a table of key = value overrides")
    return {n: dict(o) for n, o in arms.items()}


def boundaries(
    base,
    arms: Mapping[str, Mapping[str, Any]],
    key: str,
    low: float,
    high: float,
    *,
    vehicles: Sequence[str] | None = None,
    tol: float | None = None,
    confirm: int = 17,
    dtype=None,
    progress: bool = True,
    journal: str | Path | None = None,
) -> BoundaryStudy:
    """``failure_boundary(cfg, key, low, high, tol=tol, confirm=confirm)`` for every arm (a
    name and its overrides of ``base``) on every vehicle preset of ``vehicles`` (default:
    the base's own vehicle), in that order.

    Every (vehicle, arm) config and ``key`` at ``low`` and ``high`` are checked first (one
    ``ConfigError`` line before anything compiles).  ``progress``: one line per row.
    ``journal``: a JSON file the finished rows are written to as they finish and read from
    on a rerun (a row is reused only when its config, key, range, tolerance, confirming
    runs, precision and the quadjax and JAX versions are the same)."""
    from ..config._configfile import config_to_dict
    from ..config._keys import set_many
    from ..config._validate import validate
    from ..config._vehicles import vehicle_names
    from ..core._simulate import float_dtype

    arm_map = _check_arms(arms)
    vehicle_list = vehicle_names(vehicles)
    lo, hi, tol = check_search(low, high, tol, confirm, prefix="")
    dt_name = str(np.dtype(dtype or float_dtype()))
    import jax

    from .._version import __version__

    versions = dict(quadjax=__version__, jax=jax.__version__)
    plans: list[tuple[str | None, str, Any, str]] = []
    for veh in vehicle_list or (None,):
        vbase = base if veh is None else base.with_vehicle(veh)
        for name, over in arm_map.items():
            if key in over or key.split("[")[0] in over:
                raise ConfigError(
                    f"arms.{name}.{key}",
                    over.get(key, over.get(key.split("[")[0])),
                    "is the key the study searches over: an arm cannot set it",
                )
            try:
                cfg = set_many(vbase, list(over.items()))
                cfg.set(key, lo), cfg.set(key, hi)
                validate(cfg)
            except ConfigError as e:
                where = f"arm {name}" + ("" if veh is None else f" on {veh}")
                raise ConfigError(f"{e.key} ({where})", e.value, e.allowed) from None
            row_hash = strict_sha256(
                dict(
                    config=config_to_dict(cfg),
                    key=key,
                    low=lo,
                    high=hi,
                    tol=tol,
                    confirm=confirm,
                    dtype=dt_name,
                    versions=versions,  # a journal of another version is not reused
                )
            )
            plans.append((veh, name, cfg, row_hash))
    study_hash = strict_sha256([p[3] for p in plans])
    path = None if journal is None else Path(journal)
    done = _read_journal(path)
    rows: list[BoundaryRow] = []
    for i, (veh, name, cfg, row_hash) in enumerate(plans):
        where = name if veh is None else f"{veh} {name}"
        rec = done.get(row_hash)
        if rec is not None:
            try:
                row = BoundaryRow(veh, name, row_hash, _boundary_from(rec["boundary"]), 0.0, True)
            except (KeyError, TypeError, ValueError, IndexError):
                rec = None
        if rec is None:
            t0 = time.perf_counter()
            b = failure_boundary(cfg, key, lo, hi, tol=tol, confirm=confirm, dtype=dtype)
            row = BoundaryRow(veh, name, row_hash, b, time.perf_counter() - t0)
            if path is not None:
                done[row_hash] = _row_dict(row)
                _write_journal(path, done)
        rows.append(row)
        if progress:
            tail = (
                "from the journal" if row.resumed else f"{len(row.boundary.probes) + confirm} runs, {row.seconds:.1f} s"
            )
            print(f"[{i + 1}/{len(plans)}] {where}: {row.boundary.summary()} ({tail})", flush=True)
    return BoundaryStudy(key, lo, hi, tol, confirm, arm_map, vehicle_list, tuple(rows), study_hash, dt_name)


def load_boundary_spec(path, sets: Sequence[str] = ()) -> tuple[Any, dict[str, Any]]:
    """Read a boundaries spec TOML: ``(base config, keyword arguments of boundaries)``.

    Layout::

        preset = "paper"                 # optional base preset (or base = "config.toml")
        vehicles = ["crazyflie2", "os4"] # optional: every arm on each preset
        key = "latency.delay"            # the parameter (one number per probe)
        low = 0.0
        high = 0.3
        tol = 0.002                      # optional: bracket width (default (high - low) / 1000)
        confirm = 17                     # optional: confirming runs around each bracket
        [set]
        "sim.duration" = 4.0
        [arms.pid]
        controller = "pid"

    ``sets`` are ``key=value`` overrides added to ``[set]``."""
    from ._sweepspec import read_study_spec

    d, cfg, arms = read_study_spec(path, sets, BOUNDARY_SPEC_KEYS, "boundaries", "at least one")
    for k in ("key", "low", "high"):
        if k not in d:
            raise ConfigError(k, NO_VALUE, "required (key: the parameter; low, high: its range)")
    if not isinstance(d["key"], str):
        raise ConfigError("key", d["key"], "must be a config key, e.g. 'latency.delay'")
    for k in ("low", "high", "tol"):
        if k in d and (isinstance(d[k], bool) or not isinstance(d[k], int | float)):
            raise ConfigError(k, d[k], "must be a number")
    kwargs: dict[str, Any] = dict(
        arms=arms,
        key=d["key"],
        low=d["low"],
        high=d["high"],
        vehicles=d.get("vehicles"),
        tol=d.get("tol"),
        confirm=d.get("confirm", 17),
    )
    return cfg, kwargs


def boundary_spec_to_toml(kwargs: Mapping[str, Any], base: str = "base.toml") -> str:
    """The boundaries spec of ``kwargs`` (``load_boundary_spec``'s) on top of the config file ``base``."""
    from ._sweepspec import study_spec_toml

    items = {k: kwargs.get(k) for k in ("vehicles", "key", "low", "high", "tol", "confirm")}
    return study_spec_toml("boundaries", items, kwargs["arms"], base)
