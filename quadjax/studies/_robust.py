"""Monte Carlo robustness studies: every mechanism over the same seeded samples of
perturbed plants, disturbances and noise (one vmapped, chunked, resumable sweep each)."""

from __future__ import annotations

import dataclasses
import math
import re
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..config._advice import QuadjaxInertSettingWarning, disturbance_text, plant_field_acts, warn_inert
from ..config._config import Config
from ..config._keys import field_meta, fold_stream, scalar_value
from ..core._errors import ConfigError
from ..core._registry import label_of, names
from ..core._vehicle import VEHICLE_FIELDS
from ._designs import SweepParam, SweepSpec, check_mechanism_names, mechanism_configs, sweepable_meta
from ._sweep import sweep

__all__ = [
    "Perturbation",
    "parse_perturbation",
    "parse_perturbations",
    "published_perturbations",
    "sample_perturbations",
    "robustness",
    "RobustnessReport",
    "summarise",
    "report_markdown",
    "seeded_streams",
    "stream_keys",
    "default_perturbations",
]

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_REL = re.compile(rf"^(?:±|\+-|\+/-)\s*({_NUM})\s*%$")
_DIST = ("relative", "uniform", "loguniform", "normal")
_SHORT = frozenset(VEHICLE_FIELDS)  # bare vehicle fields mean the plant's


@dataclasses.dataclass(frozen=True)
class Perturbation:
    """One randomised key.

    ``relative``: nominal × (1 + U(−a, a)); ``uniform``: U(a, b); ``loguniform``:
    exp(U(log a, log b)); ``normal``: N(a, b²).
    """

    key: str
    dist: str
    a: float
    b: float = 0.0

    def text(self) -> str:
        if self.dist == "relative":
            return f"{self.key}=±{100 * self.a:g}%"
        return f"{self.key}={self.dist}:{self.a:g}:{self.b:g}"


def parse_perturbation(text: str) -> Perturbation:
    """Parse ``KEY=SPEC`` with SPEC one of ``±20%`` (or ``+-20%``), ``uniform:LO:HI``,
    ``loguniform:LO:HI``, ``normal:MEAN:STD``.  A bare vehicle field (``mass``,
    ``ix``, ``c1``, ...) means the plant's (``plant.mass``): the controller keeps the
    nominal value."""
    if "=" not in text:
        raise ConfigError("--perturb", text, "must look like KEY=SPEC, e.g. mass=±20% or plant.c1=uniform:0:1")
    key, spec = (x.strip() for x in text.split("=", 1))
    if key in _SHORT:
        key = f"plant.{key}"
    m = _REL.match(spec)
    if m:
        a = float(m.group(1)) / 100
        if not 0 < a < 1:
            raise ConfigError(f"--perturb {key}", spec, "a relative range must be between 0% and 100% (exclusive)")
        return Perturbation(key, "relative", a)
    parts = spec.split(":")
    if len(parts) != 3 or parts[0] not in _DIST[1:]:
        raise ConfigError(f"--perturb {key}", spec, "must be ±P%, uniform:LO:HI, loguniform:LO:HI or normal:MEAN:STD")
    try:
        a, b = float(parts[1]), float(parts[2])
    except ValueError:
        raise ConfigError(f"--perturb {key}", spec, "bounds must be numbers") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ConfigError(f"--perturb {key}", spec, "bounds must be finite")
    if parts[0] in ("uniform", "loguniform") and not b > a:
        raise ConfigError(f"--perturb {key}", spec, "empty range: HI must be > LO")
    if parts[0] == "loguniform" and not a > 0:
        raise ConfigError(f"--perturb {key}", spec, "loguniform needs LO > 0")
    if parts[0] == "normal" and not b > 0:
        raise ConfigError(f"--perturb {key}", spec, "normal needs STD > 0")
    return Perturbation(key, parts[0], a, b)


PUBLISHED = "vehicle=published"


def published_perturbations(cfg: Config, name: str | None = None) -> list[Perturbation]:
    """``vehicle=published[:NAME]``: one ``plant.X=uniform:LOW:HIGH`` per parameter of vehicle
    preset ``NAME`` with a published range (``quadjax.config.VEHICLES``, ``docs/vehicles.md``).
    Without ``NAME``, the preset the config's nominal vehicle is (every number equal)."""
    from ..config._vehicles import VEHICLES, vehicle_quad

    if name is None:

        def same(q) -> bool:
            return q.frame == cfg.quad.frame and all(
                np.array_equal(np.asarray(getattr(q, f)), np.asarray(getattr(cfg.quad, f))) for f in VEHICLE_FIELDS
            )

        found = [n for n, v in VEHICLES.items() if same(v.quad())]
        if not found:
            raise ConfigError(
                "--perturb vehicle",
                "published",
                "the nominal vehicle is not a preset: name one, vehicle=published:NAME with NAME one of "
                + ", ".join(map(repr, VEHICLES)),
            )
        name = found[0]
    vehicle_quad(name, "--perturb vehicle")
    ranges = VEHICLES[name].ranges()
    if not ranges:
        raise ConfigError("--perturb vehicle", f"published:{name}", "this preset has no published ranges")
    return [Perturbation(f"plant.{k}", "uniform", lo, hi) for k, (lo, hi) in ranges.items()]


def parse_perturbations(cfg: Config, texts: Sequence[str]) -> list[Perturbation]:
    """``parse_perturbation`` of each text, ``vehicle=published[:NAME]`` expanded to one
    uniform perturbation per published range of that vehicle preset."""
    out: list[Perturbation] = []
    for t in texts:
        key, _, spec = (x.strip() for x in t.partition("="))
        if key == "vehicle":
            head, _, name = spec.partition(":")
            if head != "published":
                raise ConfigError("--perturb vehicle", spec, "must be published or published:NAME")
            out += published_perturbations(cfg, name or None)
        else:
            out.append(parse_perturbation(t))
    return out


def _check(cfg: Config, perturbs: Sequence[Perturbation]):
    seen = set()
    for p in perturbs:
        meta = sweepable_meta(cfg, p.key)
        if meta.get("kind") == "key":
            raise ConfigError(f"--perturb {p.key}", p.dist, "random keys are varied per sample automatically")
        if p.key in seen:
            raise ConfigError(f"--perturb {p.key}", p.text(), "is perturbed twice")
        seen.add(p.key)
        check = meta.get("check")
        lo = (
            scalar_value(cfg, p.key) * (1 - p.a) if p.dist == "relative" else p.a
        )  # lowest value drawn (normal: unbounded)
        if p.dist == "normal" and check in ("positive", "nonneg"):
            raise ConfigError(
                f"--perturb {p.key}",
                p.text(),
                f"{p.key} must stay {'> 0' if check == 'positive' else '>= 0'}: "
                "use a bounded (relative, uniform or loguniform) range",
            )
        if check == "positive" and not lo > 0:
            raise ConfigError(f"--perturb {p.key}", p.text(), f"{p.key} must stay > 0 over the range")
        if check == "nonneg" and not lo >= 0:
            raise ConfigError(f"--perturb {p.key}", p.text(), f"{p.key} must stay >= 0 over the range")


def stream_keys(cfg: Config) -> list[str]:
    """The PRNG keys of ``cfg``'s random disturbance, noise and wind (``disturbance.key``, ...)."""
    out = []
    for sec in ("disturbance", "noise", "wind"):
        try:
            if field_meta(cfg, f"{sec}.key").get("kind") == "key":
                out.append(f"{sec}.key")
        except ConfigError:
            pass
    return out


def seeded_streams(cfg: Config, seed: int) -> Config:
    """Fold ``seed`` into the base PRNG key of every random disturbance and noise, so
    that different seeds give different streams for the same sample index."""
    for key in stream_keys(cfg):
        cfg = fold_stream(cfg, key, seed)
    return cfg


def sample_perturbations(cfg: Config, perturbs: Sequence[Perturbation], samples: int, seed: int = 0):
    """The (samples, keys) table of seeded draws, plus a per-sample stream index for
    every random disturbance or noise in ``cfg`` (so each sample sees its own gust of
    turbulence and its own noise, the same for every mechanism)."""
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
        raise ConfigError("--samples", samples, "must be an integer >= 1")
    if samples > 2**24:
        raise ConfigError("--samples", samples, "must be at most 2**24 (stream indices are exact in float32)")
    _check(cfg, perturbs)
    rng = np.random.default_rng(seed)
    keys, cols = [], []
    for p in perturbs:
        if p.dist == "relative":
            col = scalar_value(cfg, p.key) * (1 + rng.uniform(-p.a, p.a, samples))
        elif p.dist == "uniform":
            col = rng.uniform(p.a, p.b, samples)
        elif p.dist == "loguniform":
            col = np.exp(rng.uniform(math.log(p.a), math.log(p.b), samples))
        else:
            col = rng.normal(p.a, p.b, samples)
        keys.append(p.key)
        cols.append(col)
    for key in stream_keys(cfg):
        # stream index = sample index (exact in float32); the seed is folded into the
        # base key by seeded_streams()
        keys.append(key)
        cols.append(np.arange(samples, dtype=np.float64))
    if not keys:
        raise ConfigError(
            "--perturb", [], "nothing is random: give at least one --perturb or a random disturbance/noise"
        )
    return keys, np.stack(cols, axis=1)


def default_perturbations(cfg: Config) -> list[Perturbation]:
    """What a robustness study perturbs by default: what the model reads of the vehicle.

    Inertias ±30 %, arm length, thrust and drag coefficients ±10 % (together with the
    inertias they set C2), C1 ~ U(0, 1), and the mass ±20 % where it acts (the full
    model; the reduced model only through a disturbance force)."""
    out = [Perturbation(f"plant.{k}", "relative", 0.3) for k in ("ix", "iy", "iz")]
    out += [Perturbation(f"plant.{k}", "relative", 0.1) for k in ("arm", "b", "d")]
    out.append(Perturbation("plant.c1", "uniform", 0.0, 1.0))
    if plant_field_acts(cfg, "mass"):
        out.insert(0, Perturbation("plant.mass", "relative", 0.2))
    return [p for p in out if plant_field_acts(cfg, p.key.split(".", 1)[1])]


@dataclasses.dataclass
class RobustnessReport:
    result: object  # SweepResult
    summary: dict
    keys: list[str]
    advice: list[str] = dataclasses.field(default_factory=list)  # settings that cannot act (quadjax.config.advice)
    disturbance: str = ""  # when the disturbance acts, in words ("gust acts on [10, 12] s")


def _indices(result) -> list[str]:
    """The result's metric columns (every registered metric's, in table order), not ``fail_time``."""
    from ._table import index_directions

    known = index_directions()
    return [c for c in result.columns if c in known and c != "fail_time"]


def _index_summary(v: np.ndarray, ok: np.ndarray) -> dict:
    """Quantiles of one index over every sample, a diverged run counted as +inf whatever
    its stored (truncated) value (conservative: +inf once more than ``1 - q`` of the runs
    diverged; ``null`` in JSON), and the same over the stable runs only (``stable``)."""
    from ._table import quantile

    allv = np.where(ok, v, np.inf)
    s: dict[str, Any] = dict(
        median=quantile(allv, 0.5),
        p90=quantile(allv, 0.9),
        max=float(allv.max()) if allv.size else float("nan"),
        stable_fraction=float(ok.mean()) if ok.size else float("nan"),
    )
    good = v[ok]
    s["stable"] = dict(
        n=int(good.size),
        median=quantile(good, 0.5),
        p90=quantile(good, 0.9),
        max=float(good.max()) if good.size else float("nan"),
        mean=float(good.mean()) if good.size else float("nan"),
    )
    return s


def _worst(result, sel, ok, keys, worst: int) -> list[dict]:
    """The ``worst`` samples of ``sel``: diverged ones first (earliest failure), then the
    largest position error; a diverged run's position RMS is +inf (``null``: not comparable)."""
    pos, ft = result.column("pos_rms_total").astype(float), result.column("fail_time").astype(float)
    rows = np.nonzero(sel)[0]
    order = np.lexsort((np.where(ok[rows], -pos[rows], 0.0), np.where(ok[rows], np.inf, ft[rows]), ok[rows]))
    return [
        dict(
            member=int(result.rows[i][1]),
            status="ok" if ok[i] else "diverged",
            fail_time=float(ft[i]),
            fail_reason=str(result.column("fail_reason")[i]),
            pos_rms_total=float(pos[i]) if ok[i] else float("inf"),
            params={k: float(result.column(k)[i]) for k in keys},
        )
        for i in rows[order[:worst]]
    ]


def summarise(result, mechanisms, keys, bound: float, worst: int = 5) -> dict:
    """Per mechanism: stability and within-bound fractions, quantiles of each index (a
    diverged run counts as +inf: see ``_index_summary``), worst cases."""
    mech = np.asarray([r[0] for r in result.rows])
    ok = result.column("status") == "ok"
    pos = result.column("pos_rms_total").astype(float)
    out = {}
    for m in mechanisms:
        sel = mech == m
        n = int(sel.sum())
        s: dict[str, Any] = dict(
            samples=n,
            stable=float(ok[sel].mean()),
            diverged=int((sel & ~ok).sum()),
            within_bound=float((ok[sel] & (pos[sel] <= bound)).mean()),
            bound_m=bound,
            indices={},
        )
        for idx in _indices(result):
            s["indices"][idx] = _index_summary(result.column(idx).astype(float)[sel], ok[sel])
        s["worst"] = _worst(result, sel, ok, keys, worst)
        out[m] = s
    return out


def robustness(
    cfg: Config,
    perturbs: Sequence[Perturbation] | None,
    samples: int,
    *,
    mechanisms: Sequence[str] | None = None,
    seed: int = 0,
    bound: float = 1.0,
    out: str | Path | None = None,
    resume: bool = False,
    chunk: int | None = None,
    progress: bool = True,
    executor=None,
) -> RobustnessReport:
    """Run every mechanism (default: every registered one) over the same ``samples``
    seeded draws of ``perturbs`` (``None``: ``default_perturbations(cfg)``).  Settings
    that cannot act (``quadjax.config.advice``) are warned about once and kept in the report.

    A run counts as *stable* if it never diverged (non-finite state, angle or position
    limits of ``cfg.sim``), and *within bound* if it is stable with an RMS position error
    of at most ``bound`` metres.

    ``executor``: a ``dask.distributed.Client`` to run the chunks on (as in ``sweep``).
    """
    mechanisms = check_mechanism_names(names("mechanism") if mechanisms is None else tuple(mechanisms), "--mechanisms")
    if not (bound > 0 and math.isfinite(bound)):
        raise ConfigError("--bound", bound, "must be a finite number > 0")
    perturbs = default_perturbations(cfg) if perturbs is None else perturbs
    keys, points = sample_perturbations(cfg, perturbs, samples, seed)
    cfg = seeded_streams(cfg, seed)
    spec = SweepSpec(tuple(SweepParam(k, values=(0.0,)) for k in keys), design="grid", seed=seed, mechanisms=mechanisms)
    notes = warn_inert(list(mechanism_configs(cfg, spec).values()), perturbed_keys=[p.key for p in perturbs])
    with warnings.catch_warnings():  # said once above, as perturbations
        warnings.simplefilter("ignore", QuadjaxInertSettingWarning)
        res = sweep(cfg, spec, out, resume=resume, chunk=chunk, progress=progress, points=points, executor=executor)
    return RobustnessReport(res, summarise(res, mechanisms, keys, bound), keys, notes, disturbance_text(cfg))


def _q(d: dict, what: str) -> str:
    """A quantile for the report: ``∞`` when diverged runs reach it, ``—`` when undefined."""
    v = d.get(what, float("nan"))
    return "∞" if v == math.inf else ("—" if not math.isfinite(v) else f"{v:.4f}")


def _worst_md(report: RobustnessReport, s: dict) -> list[str]:
    lines = [
        "| member | status | fail time [s] | fail reason | position RMS [m] | " + " | ".join(report.keys) + " |",
        "|---" * (5 + len(report.keys)) + "|",
    ]
    for w in s["worst"]:
        bad = w["status"] != "ok"
        lines.append(
            f"| {w['member']} | {'**DIVERGED**' if bad else 'ok'} | "
            f"{format(w['fail_time'], '.4g') if bad else 'never'} | "
            f"{w['fail_reason']} | "
            f"{'— (diverged)' if bad else format(w['pos_rms_total'], '.4g')} | "
            + " | ".join(f"{w['params'][k]:.4g}" for k in report.keys)
            + " |"
        )
    return lines + [""]


def report_markdown(report: RobustnessReport, perturbs, header: str = "") -> str:
    """The report: one summary row per mechanism, then each one's worst cases.  Quantiles
    count a diverged run as +inf (``∞`` once diverged runs reach the quantile), beside the
    stable fraction; ``report.json`` also has them over the stable runs only."""
    lines = [header] if header else []
    lines += [
        "| mechanism | samples | stable | diverged | within bound | "
        "median pitch L2[e] [deg] | p90 | median position RMS [m] | p90 |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for m, s in report.summary.items():
        pe, pp = s["indices"].get("l2_e_pitch", {}), s["indices"].get("pos_rms_total", {})
        lines.append(
            f"| {label_of(m)} | {s['samples']} | {100 * s['stable']:.1f}% "
            f"| {s['diverged']} | {100 * s['within_bound']:.1f}% | "
            f"{_q(pe, 'median')} | {_q(pe, 'p90')} | {_q(pp, 'median')} | {_q(pp, 'p90')} |"
        )
    bound = next(iter(report.summary.values()))["bound_m"]
    lines += [
        "",
        f"Within bound: stable and RMS position error ≤ {bound} m. Quantiles are over every sample, a diverged "
        "run counted as +∞ (its indices cover only the time before it failed, so they are never mixed with a stable "
        "run's): ∞ where the diverged runs reach the quantile (p90: roughly more than 10 % "
        "of the runs diverged; median: 50 %). `report.json` gives the quantiles over the "
        "stable runs only as well (`stable`).",
    ]
    if report.disturbance:
        lines += ["", f"Disturbance: {report.disturbance}."]
    if report.advice:
        lines += ["", "## Advice: settings that cannot act in this run", ""] + [f"- {a}" for a in report.advice]
    lines += [
        "",
        "## Worst cases",
        "",
        "Diverged runs first (earliest failure first), then the largest position error.",
        "",
    ]
    for m, s in report.summary.items():
        lines += [f"### {label_of(m)} ({s['diverged']} of {s['samples']} diverged)", ""] + _worst_md(report, s)
    return "\n".join(lines)
