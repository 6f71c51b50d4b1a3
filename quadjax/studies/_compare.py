"""``compare``: arms (named controller overrides of one base config) × scenarios × seeds
in one batched study, and the statistics of paired samples (``paired_difference``).

Every arm runs the same seeds: seed ``i`` is stream index ``i`` of every random
disturbance and noise (``_robust.seeded_streams``, ``_robust.sample_perturbations``) and,
with ``perturbs``, the ``i``-th seeded draw of the perturbed plant, the same for every
arm.  So the two arms of a pair see the same gusts, the same sensor noise and the same
plant, and their metrics are *paired* by seed.

The statistics (``paired_difference``, pure NumPy; see ``docs/compare.md``):

* the difference is ``d_i = b_i - a_i`` (arm B minus arm A, per seed);
* its mean, with a percentile bootstrap confidence interval (resampling the ``n``
  paired differences with replacement, ``resamples`` times, seeded);
* a two-sided paired sign-flip permutation test of "the differences are symmetric about
  zero" (statistic: the mean difference); exact (all ``2**n`` sign patterns) for
  ``n <= EXACT_MAX``, else Monte Carlo with ``resamples`` random sign patterns and
  ``p = (1 + #{|T*| >= |T|}) / (1 + resamples)``;
* the verdict: ``"A better"`` or ``"B better"`` only when the interval excludes zero
  *and* ``p <= 1 - confidence``; else ``"no difference"``.  Which arm is better follows
  the metric's direction (``better="lower"``: smaller is better).

Diverged runs are never averaged: ``paired_difference`` refuses non-finite values, and
``compare`` compares the metrics of a pair only when no run of either arm diverged in
that scenario; otherwise the metric rows read "not compared" with the count of diverged
runs per arm, and the pair's ``stable`` row (the per-seed indicator "did not diverge",
higher is better) carries the verdict.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from ..core._errors import NO_VALUE, ConfigError

__all__ = [
    "EXACT_MAX",
    "VERDICTS",
    "PairedDifference",
    "paired_difference",
    "sign_flip_pvalue",
    "bootstrap_interval",
    "Scenario",
    "SCENARIOS",
    "Comparison",
    "CompareResult",
    "compare",
    "load_compare_spec",
    "COMPARE_SPEC_KEYS",
]

#: Up to this many pairs the sign-flip test enumerates every sign pattern.
EXACT_MAX = 16
VERDICTS = ("A better", "B better", "no difference")
_BETTER = {"lower": "lower", "min": "lower", "higher": "higher", "max": "higher"}


class PairedDifference(NamedTuple):
    """The comparison of two paired samples ``a`` and ``b`` (same seeds).

    ``mean``: the mean of ``d = b - a`` (B minus A); ``low``, ``high``: its percentile
    bootstrap interval at ``confidence``; ``p``: the two-sided sign-flip permutation
    p-value (``exact`` says whether all sign patterns were enumerated); ``n``: the number of
    pairs; ``better``: the metric's direction; ``verdict``: one of ``VERDICTS``."""

    mean: float
    low: float
    high: float
    p: float
    n: int
    confidence: float
    better: str
    exact: bool
    verdict: str


def _check_samples(a, b) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.ndim != 1 or b.ndim != 1 or a.shape != b.shape:
        raise ConfigError(
            "paired samples",
            f"shapes {a.shape} and {b.shape}",
            "must be two 1-D arrays of the same length (one per seed)",
        )
    if a.size < 2:
        raise ConfigError("seeds", int(a.size), "an interval needs at least two paired samples (seeds)")
    for name, x in (("a", a), ("b", b)):
        bad = int((~np.isfinite(x)).sum())
        if bad:
            raise ConfigError(
                f"paired samples {name}",
                f"{bad} non-finite of {x.size}",
                "must all be finite: a diverged run (inf/NaN metric) is never averaged; "
                "compare the stable fraction instead (see quadjax.studies.compare)",
            )
    return a, b


def _tie_tol(t: float) -> float:
    """Tolerance for ``|T*| >= |T|`` under floating-point round-off (as SciPy's)."""
    eps = 1e-14
    return max(eps, abs(t) * eps)


def sign_flip_pvalue(d, *, resamples: int = 10000, seed: int = 0) -> tuple[float, bool]:
    """Two-sided p-value of the paired sign-flip permutation test on the differences
    ``d`` (statistic: their mean) and whether it is exact (``len(d) <= EXACT_MAX``: every
    one of the ``2**n`` sign patterns, the observed one included) or Monte Carlo
    (``resamples`` random patterns, ``p = (1 + hits) / (1 + resamples)``)."""
    d = np.asarray(d, dtype=np.float64)
    n = d.size
    t = abs(d.mean())
    tol = _tie_tol(t)
    if n <= EXACT_MAX:
        signs = 1.0 - 2.0 * ((np.arange(2**n)[:, None] >> np.arange(n)[None, :]) & 1)
        stats = np.abs(signs @ d) / n
        return float(np.mean(stats >= t - tol)), True
    rng = np.random.default_rng(seed)
    hits = 0
    for lo in range(0, resamples, 4096):
        k = min(4096, resamples - lo)
        signs = rng.choice(np.array([-1.0, 1.0]), size=(k, n))
        hits += int(np.sum(np.abs(signs @ d) / n >= t - tol))
    return (1 + hits) / (1 + resamples), False


def bootstrap_interval(d, *, confidence: float = 0.95, resamples: int = 10000, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``d``: the ``(1 - confidence)/2`` and
    ``(1 + confidence)/2`` quantiles of the means of ``resamples`` resamples of ``d``
    with replacement (seeded by ``seed``).  Differences all equal give ``(d0, d0)``."""
    d = np.asarray(d, dtype=np.float64)
    if np.all(d == d[0]):
        return float(d[0]), float(d[0])
    rng = np.random.default_rng(seed)
    means = np.empty(resamples)
    for lo in range(0, resamples, 4096):
        k = min(4096, resamples - lo)
        means[lo : lo + k] = d[rng.integers(0, d.size, size=(k, d.size))].mean(axis=1)
    alpha = 1.0 - confidence
    low, high = np.quantile(means, [alpha / 2, 1 - alpha / 2])
    return float(low), float(high)


def paired_difference(
    a, b, *, confidence: float = 0.95, resamples: int = 10000, seed: int = 0, better: str = "lower"
) -> PairedDifference:
    """Compare paired samples ``a`` (arm A) and ``b`` (arm B), one value per seed.

    The difference is ``b - a``.  The interval is the percentile bootstrap interval of its
    mean (``bootstrap_interval``), the p-value the two-sided sign-flip permutation test
    (``sign_flip_pvalue``).  ``better``: ``"lower"`` (or ``"min"``: smaller is better, the
    default, as every L2 index) or ``"higher"`` (``"max"``).  The verdict names the better
    arm only when the interval excludes zero and ``p <= 1 - confidence``; identical
    samples (every difference zero) read ``"no difference"``.

    Raises ``ConfigError`` for fewer than two pairs, arrays of different lengths, or any
    non-finite value (a diverged run is never averaged)."""
    if better not in _BETTER:
        raise ConfigError("better", better, "must be 'lower' (or 'min') or 'higher' (or 'max')")
    if not (isinstance(confidence, float | int) and 0 < confidence < 1):
        raise ConfigError("confidence", confidence, "must be a number strictly between 0 and 1")
    if not isinstance(resamples, int) or isinstance(resamples, bool) or resamples < 100:
        raise ConfigError("resamples", resamples, "must be an integer >= 100")
    a, b = _check_samples(a, b)
    d = b - a
    low, high = bootstrap_interval(d, confidence=confidence, resamples=resamples, seed=seed)
    p, exact = sign_flip_pvalue(d, resamples=resamples, seed=seed)
    verdict = "no difference"
    if (low > 0 or high < 0) and p <= 1 - confidence:
        b_lower = high < 0
        verdict = "B better" if b_lower == (_BETTER[better] == "lower") else "A better"
    direction = _BETTER[better]
    return PairedDifference(float(d.mean()), low, high, p, int(d.size), float(confidence), direction, exact, verdict)


# ----------------------------------------------------------------------- scenarios


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A named set of config overrides applied to the base config before the arms'
    (``overrides(cfg) -> {key: value}``; a function so that it can scale a base value)."""

    doc: str
    overrides: Callable[[Any], dict[str, Any]]


#: The turbulence scenarios' force standard deviation per unit of the vehicle's mass
#: (x, y; the turbulence default's 0.3 N on the paper's 1 kg vehicle): 0.3 m/s², so that a
#: 30 g Crazyflie gets the same gusts per kilogram as the paper vehicle.
TURBULENCE_ACCEL_STD = 0.3


def _turbulence(cfg) -> dict[str, Any]:
    a = TURBULENCE_ACCEL_STD * float(np.max(np.asarray(cfg.plant.mass)))
    return {"disturbance": "turbulence", "disturbance.force_std": [a, a, 0.0]}


#: The ``torque`` scenario's torque standard deviation per unit of inertia [rad/s²].
TURBULENCE_ANGULAR_STD = 1.0
#: The ``latency`` scenario's end-to-end loop delay [s].
LATENCY_DELAY = 0.02


def _torque(cfg) -> dict[str, Any]:
    inertia = [float(np.max(np.asarray(getattr(cfg.plant, k)))) for k in ("ix", "iy", "iz")]
    return {**_turbulence(cfg), "disturbance.torque_std": [TURBULENCE_ANGULAR_STD * i for i in inertia]}


def _latency(cfg) -> dict[str, Any]:
    return {**_turbulence(cfg), "latency.delay": LATENCY_DELAY}


def _payload(cfg) -> dict[str, Any]:
    return {**_turbulence(cfg), "plant.mass": float(np.max(np.asarray(cfg.plant.mass))) * 1.3}


#: The ``wind`` scenario's mean wind [m/s, world x] and gust standard deviations [m/s].
WIND_VELOCITY = (3.0, 0.0, 0.0)
WIND_GUST_STD = (1.0, 1.0, 0.5)
#: The ``rotor_fault`` scenario's lost fractions of each rotor's thrust (rotor 1 loses 30 %).
FAULT_ROTOR_LOSS = (0.3, 0.0, 0.0, 0.0)
#: The ``payload_drop`` scenario's payload, per unit of the vehicle's mass.
PAYLOAD_DROP_FRACTION = 0.3
#: The faults happen at this fraction of the run's duration.
FAULT_AT = 0.5


def _wind(cfg) -> dict[str, Any]:
    return {"wind": "wind", "wind.velocity": list(WIND_VELOCITY), "wind.gust_std": list(WIND_GUST_STD)}


def _fault_time(cfg) -> float:
    return FAULT_AT * float(np.max(np.asarray(cfg.sim.duration)))


def _rotor_fault(cfg) -> dict[str, Any]:
    return {
        **_turbulence(cfg),
        "fault": "step",
        "fault.time": _fault_time(cfg),
        "fault.rotor_loss": list(FAULT_ROTOR_LOSS),
    }


def _payload_drop(cfg) -> dict[str, Any]:
    m = float(np.max(np.asarray(cfg.plant.mass)))
    return {
        **_turbulence(cfg),
        "fault": "step",
        "fault.time": _fault_time(cfg),
        "fault.payload": PAYLOAD_DROP_FRACTION * m,
    }


#: The scenarios ``compare`` knows, by name.  A scenario without a random stream
#: (``nominal``) is deterministic: every seed would give the same run, so ``compare``
#: refuses it unless ``perturbs`` makes the plant random per seed.
SCENARIOS: dict[str, Scenario] = {
    "nominal": Scenario("the base config as it is (deterministic: needs perturbs=)", lambda cfg: {}),
    "turbulence": Scenario(
        "seeded band-limited turbulence (disturbance.kind = turbulence), force std 0.3 m/s² × the vehicle's mass "
        "in x and y (the default's 0.3 N on the paper vehicle)",
        _turbulence,
    ),
    "noise": Scenario(
        "seeded white Gaussian sensor noise: angles 0.002 rad, rates 0.02 rad/s, position 0.01 m",
        lambda cfg: {
            "noise": "gaussian",
            "noise.angle_std": 0.002,
            "noise.rate_std": 0.02,
            "noise.position_std": 0.01,
        },
    ),
    "torque": Scenario(
        "the turbulence plus body torque turbulence, std 1 rad/s² × the vehicle's inertia per axis",
        _torque,
    ),
    "latency": Scenario("the turbulence with a 20 ms end-to-end loop delay (latency.delay)", _latency),
    "payload": Scenario(
        "plant.mass × 1.3 (the controller keeps the nominal mass) under the turbulence (scaled to the nominal mass)",
        _payload,
    ),
    "wind": Scenario(
        "a 3 m/s wind in world x with seeded gusts of std 1, 1, 0.5 m/s, acting as air-relative velocity through the "
        "rotor drag (full model, a vehicle with plant.k_rd > 0)",
        _wind,
    ),
    "rotor_fault": Scenario(
        "the turbulence, and rotor 1 loses 30 % of its thrust and drag torque at half the run (fault.rotor_loss; "
        "full model)",
        _rotor_fault,
    ),
    "payload_drop": Scenario(
        "the turbulence, and a payload of 0.3 × the vehicle's mass carried from the start is released at half the run "
        "(fault.payload; full model)",
        _payload_drop,
    ),
}


def _arm_sections() -> tuple[str, ...]:
    """The config sections an arm may change by default: ``controller`` and a
    controller's (``quadjax.config._advice.CONTROLLER_SECTIONS``)."""
    from ..config._advice import CONTROLLER_SECTIONS

    return ("controller", *CONTROLLER_SECTIONS)


# ------------------------------------------------------------------------- results


@dataclasses.dataclass(frozen=True)
class Comparison:
    """One row: in ``scenario`` (on ``vehicle``, with ``vehicles=``), arm ``b`` against
    arm ``a`` on ``metric``.

    ``result`` is ``None`` when the metric was not compared because runs diverged
    (``failed_a``/``failed_b`` of ``n`` runs); the ``stable`` metric (1 per run that did
    not diverge, higher is better) is always compared."""

    scenario: str
    a: str
    b: str
    metric: str
    result: PairedDifference | None
    failed_a: int
    failed_b: int
    n: int
    vehicle: str | None = None  # the vehicle preset (None: the base config's vehicle)

    @property
    def verdict(self) -> str:
        if self.result is None:
            return f"not compared ({self.failed_a} of {self.n} diverged in {self.a}, {self.failed_b} in {self.b})"
        names = {"A better": f"{self.a} better", "B better": f"{self.b} better"}
        return names.get(self.result.verdict, "no difference")


@dataclasses.dataclass
class CompareResult:
    """``runs[(scenario, arm)]`` (``runs[(vehicle, scenario, arm)]`` with ``vehicles``):
    the ``SweepResult`` of that arm's seeds (one row per seed, in ``seeds`` order);
    ``comparisons``: every (vehicle, scenario, pair, metric) row; ``vehicles``: the
    vehicle presets (``()``: the base config's vehicle only); ``config_hash``: SHA-256 of
    the study's definition (base config, vehicles, arms, scenarios, seeds, perturbations,
    statistics options, float precision)."""

    arms: dict[str, dict[str, Any]]
    scenarios: tuple[str, ...]
    seeds: tuple[int, ...]
    metrics: tuple[str, ...]
    runs: dict[tuple[str, str], Any]
    comparisons: list[Comparison]
    config_hash: str
    confidence: float
    vehicles: tuple[str, ...] = ()

    def get(self, scenario: str, a: str, b: str, metric: str, vehicle: str | None = None) -> Comparison:
        """The row of ``scenario``, pair ``(a, b)``, ``metric`` (and ``vehicle``: required
        when the study has ``vehicles``)."""
        if vehicle is None and self.vehicles:
            raise KeyError(f"this study compares vehicles {list(self.vehicles)}: give vehicle=")
        for c in self.comparisons:
            if (c.vehicle, c.scenario, c.a, c.b, c.metric) == (vehicle, scenario, a, b, metric):
                return c
        raise KeyError((vehicle, scenario, a, b, metric))

    CSV_COLUMNS = (
        "vehicle",
        "scenario",
        "a",
        "b",
        "metric",
        "n",
        "failed_a",
        "failed_b",
        "mean_b_minus_a",
        "low",
        "high",
        "p",
        "exact",
        "verdict",
    )

    def to_csv(self) -> str:
        """Every comparison as a CSV row (``CSV_COLUMNS``; empty numbers where not compared)."""
        import csv
        import io

        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.CSV_COLUMNS)
        for c in self.comparisons:
            r = c.result
            nums = ["", "", "", "", ""] if r is None else [repr(r.mean), repr(r.low), repr(r.high), repr(r.p), r.exact]
            row = [c.vehicle or "", c.scenario, c.a, c.b, c.metric, c.n, c.failed_a, c.failed_b, *nums, c.verdict]
            w.writerow(row)
        return buf.getvalue()

    def table_markdown(self) -> str:
        """One table per scenario: each pair and metric (and vehicle, with ``vehicles``)
        with the mean difference B − A, its interval, the p-value and the verdict."""
        pct = f"{100 * self.confidence:g} %"
        lines = [
            f"Config hash: `{self.config_hash}`; {len(self.seeds)} seeds per arm, paired by seed. "
            f"Difference = B − A; {pct} percentile bootstrap interval of its mean; two-sided paired "
            "sign-flip permutation p-value; a verdict only when the interval excludes zero and "
            f"p ≤ {1 - self.confidence:.3g}. Metrics of a pair are not compared when a run diverged; "
            "`stable` (1 per run that did not diverge) always is.",
            "",
        ]
        if self.vehicles:
            lines[0] += " Vehicles: " + ", ".join(f"`{v}`" for v in self.vehicles) + "."
        vcol, vsep = ("| vehicle ", "|---") if self.vehicles else ("", "")
        for sc in self.scenarios:
            lines += [
                f"## {sc}",
                "",
                f"{vcol}| A | B | metric | mean B − A | {pct} interval | p | verdict |",
                f"{vsep}|---|---|---|---|---|---|---|",
            ]
            for c in self.comparisons:
                if c.scenario != sc:
                    continue
                r = c.result
                v = f"| {c.vehicle} " if self.vehicles else ""
                if r is None:
                    lines.append(f"{v}| {c.a} | {c.b} | {c.metric} | — | — | — | {c.verdict} |")
                else:
                    lines.append(
                        f"{v}| {c.a} | {c.b} | {c.metric} | {r.mean:.4g} | [{r.low:.4g}, {r.high:.4g}] | "
                        f"{r.p:.3g}{'' if r.exact else ' (MC)'} | {c.verdict} |"
                    )
            lines.append("")
        return "\n".join(lines)


# --------------------------------------------------------------------------- checks


def _check_seeds(seeds) -> tuple[int, ...]:
    allowed = (
        "must be an integer >= 2 or a list of at least two distinct integers in [0, 2**24): an interval needs two seeds"
    )
    if isinstance(seeds, bool):
        raise ConfigError("seeds", seeds, allowed)
    if isinstance(seeds, int | np.integer):
        if seeds < 2 or seeds > 2**24:
            raise ConfigError("seeds", int(seeds), allowed)
        return tuple(range(int(seeds)))
    if isinstance(seeds, str) or not isinstance(seeds, Sequence | np.ndarray):
        raise ConfigError("seeds", seeds, allowed)
    out = list(seeds)
    ok = all(isinstance(s, int | np.integer) and not isinstance(s, bool) and 0 <= s < 2**24 for s in out)
    if not ok or len(out) < 2 or len(set(out)) != len(out):
        raise ConfigError("seeds", out, allowed)
    return tuple(int(s) for s in out)


def _check_arms(arms, allow_other: bool) -> dict[str, dict[str, Any]]:
    if isinstance(arms, Mapping):
        out = {str(k): dict(v) if isinstance(v, Mapping) else v for k, v in arms.items()}
    elif isinstance(arms, Sequence) and not isinstance(arms, str):
        if not all(isinstance(m, str) for m in arms):
            raise ConfigError("arms", list(arms), "a list of arms is a list of mechanism names")
        out = {m: {"mechanism": m} for m in arms}
        if len(out) != len(arms):
            raise ConfigError("arms", list(arms), "must name distinct mechanisms")
    else:
        raise ConfigError("arms", arms, "must be {name: {key: value}} or a list of mechanism names")
    if len(out) < 2:
        raise ConfigError("arms", list(out), "a comparison needs at least two arms")
    sections = _arm_sections()
    for name, over in out.items():
        if not isinstance(over, dict):
            raise ConfigError(f"arms.{name}", over, "must be a table {key: value} of config overrides")
        for key in over:
            root = str(key).split(".", 1)[0].split("[", 1)[0]
            if root not in sections and not allow_other:
                raise ConfigError(
                    f"arms.{name}.{key}",
                    over[key],
                    "an arm may change only the controller (keys of "
                    + ", ".join(sections)
                    + "); set allow_other_differences (True) to compare other differences",
                )
    return out


def _scenario_names(scenarios) -> tuple[str, ...]:
    if scenarios is None:
        return ("turbulence",)
    if isinstance(scenarios, str):
        scenarios = [scenarios]
    out = tuple(scenarios)
    allowed = "must name scenarios from " + ", ".join(map(repr, SCENARIOS))
    if not out or len(set(out)) != len(out):
        raise ConfigError("scenarios", list(out), allowed + " (at least one, each once)")
    for s in out:
        if s not in SCENARIOS:
            raise ConfigError("scenarios", s, allowed)
    return out


def _vehicle_names(vehicles) -> tuple[str, ...]:
    """``config._vehicles.vehicle_names``: the checked preset names (``()`` for None)."""
    from ..config._vehicles import vehicle_names

    return vehicle_names(vehicles)


def _metric_names(cfg, metrics) -> tuple[tuple[str, ...], dict[str, str]]:
    from ..core._metrics import FAILURE_COLUMNS, metric_columns
    from ._table import index_directions

    directions = index_directions(cfg.metrics)
    valid = [c for c in metric_columns(cfg.metrics) if c not in FAILURE_COLUMNS]
    if metrics is None:
        return tuple(valid), directions
    out = (metrics,) if isinstance(metrics, str) else tuple(metrics)
    for m in out:
        if m not in valid:
            raise ConfigError("metrics", m, "must be metric columns of the config: " + ", ".join(valid))
    if not out:
        raise ConfigError("metrics", [], "must be metric columns of the config: " + ", ".join(valid))
    return out, directions


def _study_hash(cfg, arms, scenarios, seeds, perturbs, stats_opts, vehicle_cfgs=None) -> str:
    from ..config._configfile import _plain, config_to_dict
    from ..config._jsonio import strict_sha256

    d = dict(
        kind="quadjax-compare",
        base_config=config_to_dict(cfg),
        arms={k: {kk: _plain(vv) for kk, vv in v.items()} for k, v in arms.items()},
        scenarios=list(scenarios),
        # what each scenario sets on this base (so a changed scenario definition changes the hash)
        scenario_overrides={
            n: {k: _plain(v) for k, v in SCENARIOS[n].overrides(cfg).items()} for n in scenarios if n in SCENARIOS
        },
        seeds=list(seeds),
        perturbs=[p.text() for p in perturbs],
        stats=stats_opts,
    )
    if vehicle_cfgs:  # each vehicle's whole base config and what each scenario sets on it
        d["vehicles"] = {
            v: dict(
                config=config_to_dict(vc),
                scenario_overrides={
                    n: {k: _plain(x) for k, x in SCENARIOS[n].overrides(vc).items()}
                    for n in scenarios
                    if n in SCENARIOS
                },
            )
            for v, vc in vehicle_cfgs.items()
        }
    return strict_sha256(d)


# ---------------------------------------------------------------------------- study


#: The numbers a built-in scenario may set and still share its arm's compiled program.
_SHARED_LEAVES = (
    "disturbance.force_std",
    "disturbance.torque_std",
    "noise.angle_std",
    "noise.rate_std",
    "noise.position_std",
    "latency.delay",
    "plant.mass",
    "wind.velocity",
    "wind.gust_std",
    "fault.time",
    "fault.rotor_loss",
    "fault.payload",
)
#: The variants a scenario may switch on, with the numbers that make them act as absent.
_SHARED_VARIANTS: dict[tuple[str, str], dict[str, Any]] = {
    ("disturbance", "turbulence"): {
        "disturbance.force_std": [0.0, 0.0, 0.0],
        "disturbance.torque_std": [0.0, 0.0, 0.0],
    },
    ("noise", "gaussian"): {"noise.angle_std": 0.0, "noise.rate_std": 0.0, "noise.position_std": 0.0},
    ("wind", "wind"): {"wind.velocity": [0.0, 0.0, 0.0], "wind.gust_std": [0.0, 0.0, 0.0]},
    ("fault", "step"): {"fault.rotor_loss": [0.0, 0.0, 0.0, 0.0], "fault.payload": 0.0},
}


#: A study's scenarios run in more than one program per arm (``_shared_layout``) when that
#: spares at least this many cosine evaluations of turbulence channels per program added
#: (a compile costs seconds; ~10 ns a cosine on a CPU core).  The numbers do not depend on it.
SPLIT_MIN_COSINES = 5e8


def _channels(over) -> tuple[int, ...]:
    """The turbulence channels (0-2 force, 3-5 torque) a scenario's overrides make act."""
    if over.get("disturbance") != "turbulence":
        return ()
    sig = np.concatenate([np.broadcast_to(np.asarray(over.get(k, 0.0), dtype=np.float64), 3) for k in _TURBULENCE_STD])
    return tuple(int(i) for i in np.flatnonzero(sig != 0))


_TURBULENCE_STD = ("disturbance.force_std", "disturbance.torque_std")


def _groups(vbase, scen, overrides, seeds: int) -> list[list[int]]:
    """The scenarios (indices) of each program: one group, or one per set of acting
    turbulence channels when the channels spared (``Turbulence.pruned``: a channel zero in
    every scenario of a program is not computed) outweigh the compiles added
    (``SPLIT_MIN_COSINES``)."""
    from ..config._config import num_steps

    by: dict[tuple[int, ...], list[int]] = {}
    for i, over in enumerate(overrides):
        by.setdefault(_channels(over), []).append(i)
    if len(by) < 2:
        return [list(range(len(scen)))]
    every = set().union(*by)
    from ..core._disturbance import Turbulence

    modes = Turbulence().modes  # the union's turbulence (the base has none of its own)
    spared = sum(len(ix) * (len(every) - len(ch)) for ch, ix in by.items()) * seeds * num_steps(vbase.sim) * modes
    if spared < SPLIT_MIN_COSINES * (len(by) - 1):
        return [list(range(len(scen)))]
    return list(by.values())


def _shared_layout(vbase, scen, arm_map, plist, seeds: int = 1):
    """``[(scenario indices, union config, leaf keys, one row of leaf values per scenario of
    the group)]``: the programs of an arm, when the scenarios ``scen`` of ``vbase`` differ only
    in numbers once their variants are on for all of a program's scenarios, else ``None``.

    The union config of a group switches on every variant a scenario of the group switches on
    (turbulence, sensor noise) with zero standard deviations (``_SHARED_VARIANTS``); a scenario
    then sets only numbers (``_SHARED_LEAVES``, per component), zero or the base's where it
    sets none.  A number the same for every scenario of a group is set on its union config,
    not swept (so a turbulence channel zero throughout is pruned, ``Turbulence.pruned``).  The
    scenarios share one group unless splitting them by their acting turbulence channels pays
    (``_groups``; ``seeds`` per scenario).  Refused (``None``) when the base config already has
    a disturbance or noise of its own, two scenarios switch a family to different kinds, a
    scenario sets another key, or an arm or a perturbation sets a key a scenario sets (its
    value must win as before)."""
    from ..config._keys import get_value, set_many
    from ..core._registry import name_of

    overrides = [SCENARIOS[sc].overrides(vbase) for sc in scen]
    switches: dict[str, str] = {}
    for over in overrides:
        for k, v in over.items():
            if "." in k:
                if k not in _SHARED_LEAVES:
                    return None
            elif (k, v) not in _SHARED_VARIANTS or switches.setdefault(k, v) != v:
                return None
    for fam in switches:
        if name_of(getattr(vbase, fam)) not in ("none",):
            return None
    touched = {k for over in overrides for k in over} | set(switches)
    for over in arm_map.values():
        if any(k == t or k.startswith(t + ".") or t.startswith(k + ".") for k in over for t in touched):
            return None
    if any(p.key.split("[")[0] in touched or p.key.split(".")[0] in switches for p in plist):
        return None
    out = []
    for idx in _groups(vbase, scen, overrides, seeds):
        over_g = [overrides[i] for i in idx]
        sw: dict[str, str] = {k: v for over in over_g for k, v in over.items() if "." not in k}
        union = set_many(vbase, list(sw.items()))
        union = set_many(union, [kv for fam, kind in sw.items() for kv in _SHARED_VARIANTS[(fam, kind)].items()])
        leaves = sorted({k for over in over_g for k in over if "." in k})
        keys: list[str] = []
        columns: list[list[float]] = []
        fixed: list[tuple[str, Any]] = []
        for k in leaves:
            base = np.atleast_1d(np.asarray(get_value(union, k), dtype=np.float64))
            vals = [np.broadcast_to(np.asarray(over.get(k, base), dtype=np.float64), base.shape) for over in over_g]
            if all(np.array_equal(v, vals[0]) for v in vals):  # the same in every scenario: not swept
                fixed.append((k, vals[0].tolist() if np.ndim(get_value(union, k)) else float(vals[0][0])))
                continue
            comps = [k] if np.ndim(get_value(union, k)) == 0 else [f"{k}[{i}]" for i in range(base.size)]
            for i, ck in enumerate(comps):
                keys.append(ck)
                columns.append([float(v[i]) for v in vals])
        union = set_many(union, fixed)
        rows = np.array(columns, dtype=np.float64).T.reshape(len(idx), len(keys))
        out.append((idx, union, keys, rows))
    return out


def _workers(threads: int | None, jobs: int) -> int:
    """The threads ``compare`` runs its sweeps in (``threads``, default one per available
    core), at most one per sweep."""
    if threads is None:
        from ..parallel import available_cores

        threads = available_cores()
    if not isinstance(threads, int) or isinstance(threads, bool) or threads < 1:
        raise ConfigError("threads", threads, "must be an integer >= 1 (or None: one per available core)")
    return max(1, min(threads, jobs))


def _job_text(run_keys: list[tuple]) -> str:
    """``"arm mit: turbulence, noise"`` (``"... on crazyflie2"``) for a sweep's run keys."""
    first = run_keys[0]
    veh = f" on {first[0]}" if len(first) == 3 else ""
    return f"arm {first[-1]}{veh}: " + ", ".join(rk[-2] for rk in run_keys)


def compare(
    base_cfg,
    arms: Mapping[str, Mapping[str, Any]] | Sequence[str],
    seeds: int | Sequence[int],
    *,
    metrics: Sequence[str] | None = None,
    scenarios: Sequence[str] | None = None,
    vehicles: Sequence[str] | None = None,
    perturbs: Sequence[Any] | None = None,
    seed: int = 0,
    allow_other_differences: bool = False,
    confidence: float = 0.95,
    resamples: int = 10000,
    progress: bool = True,
    share_compiles: bool = True,
    threads: int | None = None,
) -> CompareResult:
    """Compare arms (named overrides of ``base_cfg``) over the same seeds in every scenario.

    Args:
      base_cfg: the base configuration.
      arms: ``{name: {key: value}}`` overrides (``{"fixed": {"adapt.gamma_p": 0.0}}``), or
        a list of mechanism names (each arm sets ``mechanism``).  By default an arm may
        change only controller keys (``controller``, ``mechanism``, ``adapt``,
        ``reference``, ``planner``, ``smoothing``); ``allow_other_differences=True``
        lifts that.
      seeds: how many seeds (``N``: stream indices ``0 .. N-1``) or which (distinct
        integers); at least two.  Seed ``i`` is stream index ``i`` of every random
        disturbance and noise (the base key folded with ``seed``, as in ``robustness``) and
        the ``i``-th seeded draw of ``perturbs``: the same for every arm.
      metrics: metric columns to compare (default: all of the config's).
      scenarios: names from ``SCENARIOS`` (default ``["turbulence"]``).
      vehicles: vehicle preset names (``quadjax.config.VEHICLES``), each set on the base
        config with ``Config.with_vehicle`` before the scenarios and arms; the study runs
        per vehicle and every comparison row names its vehicle.  Default: the base
        config's own vehicle.
      perturbs: perturbed plants (``Perturbation`` objects or ``"KEY=SPEC"`` texts, as
        ``robustness``'s ``--perturb``), drawn per seed.
      confidence, resamples: of ``paired_difference`` (its ``seed`` is ``seed``).
      progress: show the sweeps' progress bars.
      share_compiles: run every scenario of an arm in one compiled program where the
        scenarios differ only in numbers (``_shared_layout``); ``False``: one program per
        scenario and arm.
      threads: how many sweeps run at once, each in a thread (one compiles while another
        runs); default: one per available core.  With more than one, ``progress`` prints a
        line per finished sweep instead of the sweeps' bars (which would interleave).  The
        numbers do not depend on it.

    Each arm (per vehicle) is one vmapped sweep over scenarios × seeds (``quadjax.sweep``
    with the scenarios' numbers, the seeds' stream indices and plant draws as its points):
    the built-in scenarios switch on the turbulence, the sensor noise and the delay line
    for every scenario of the study, with zero standard deviations and zero delay where a
    scenario does not use them, which adds exact zeros (the same numbers as a config
    without them, up to the compiled program's rounding).  A study whose scenarios or arms
    do not fit that (a base config with its own disturbance or noise, an arm or a
    perturbation setting a scenario's key) runs one sweep per scenario and arm.  When the
    study is long enough that it pays (``SPLIT_MIN_COSINES``), an arm's scenarios are
    grouped by the turbulence channels that act in them, one sweep per group, so that a
    channel zero in a whole group is not computed (``Turbulence.pruned``).  Every input is
    checked before anything compiles.
    """
    from ..config._config import Config
    from ..config._keys import set_many
    from ..config._validate import validate
    from ..core._registry import name_of
    from ._designs import SweepParam, SweepSpec
    from ._robust import Perturbation, parse_perturbations, sample_perturbations, seeded_streams, stream_keys
    from ._sweep import sweep

    if not isinstance(base_cfg, Config):
        raise ConfigError("base_cfg", type(base_cfg).__name__, "must be a quadjax Config")
    seed_list = _check_seeds(seeds)
    arm_map = _check_arms(arms, allow_other_differences)
    scen = _scenario_names(scenarios)
    vehicle_list = _vehicle_names(vehicles)
    metric_list, directions = _metric_names(base_cfg, metrics)
    # the base config per vehicle (None: the base config's own vehicle)
    bases: dict[str | None, Any] = (
        {v: base_cfg.with_vehicle(v) for v in vehicle_list} if vehicle_list else {None: base_cfg}
    )

    def _perturbations(cfg) -> list[Perturbation]:  # relative ranges are of each vehicle's values
        if perturbs is None:
            return []
        texts = [p for p in perturbs if isinstance(p, str)]
        return [p for p in perturbs if isinstance(p, Perturbation)] + parse_perturbations(cfg, texts)

    plists = {v: _perturbations(b) for v, b in bases.items()}
    plist = plists[next(iter(bases))]
    perturbed = {p.key for p in plist}
    for name, over in arm_map.items():
        clash = perturbed.intersection(over)
        if clash:
            key = sorted(clash)[0]
            raise ConfigError(
                f"arms.{name}.{key}", over[key], "is perturbed per seed (perturbs=): an arm cannot set it"
            )
    paired_difference([0.0, 0.0], [0.0, 0.0], confidence=confidence, resamples=resamples)  # checks the options

    # every config of the study, checked before anything compiles
    plans: dict[tuple, tuple[Any, list[str], np.ndarray]] = {}
    for veh, vbase in bases.items():
        for sc in scen:
            scfg = set_many(vbase, SCENARIOS[sc].overrides(vbase))
            if not stream_keys(scfg) and not plists[veh]:
                raise ConfigError(
                    "scenarios",
                    sc,
                    "has nothing random: every seed would be the same run; give perturbs= (perturbed plants) "
                    "or a random scenario (" + ", ".join(s for s in SCENARIOS if s != "nominal") + ")",
                )
            for name, over in arm_map.items():
                acfg = set_many(scfg, over)
                validate(acfg)
                acfg = seeded_streams(acfg, seed)
                keys, table = sample_perturbations(acfg, plists[veh], max(seed_list) + 1, seed)
                run_key = (sc, name) if veh is None else (veh, sc, name)
                plans[run_key] = (acfg, keys, table[list(seed_list)])

    from ..core._simulate import float_dtype

    # the precision too: the same study in float32 and float64 gives different numbers
    stats_opts = dict(confidence=confidence, resamples=resamples, seed=seed, precision=np.dtype(float_dtype()).name)
    vehicle_cfgs = {v: b for v, b in bases.items() if v is not None}
    # refuses a Custom(fn) config first
    digest = _study_hash(base_cfg, arm_map, scen, seed_list, plist, stats_opts, vehicle_cfgs)

    # every sweep of the study: (the run keys of its scenarios, its config, keys, points)
    jobs: list[tuple[list[tuple], Any, list[str], np.ndarray]] = []
    n = len(seed_list)
    for veh, vbase in bases.items():
        pre = () if veh is None else (veh,)
        layout = _shared_layout(vbase, scen, arm_map, plists[veh], n) if share_compiles else None
        for name, over in arm_map.items():
            if layout is None:  # one program per scenario
                jobs += [([(*pre, sc, name)], *plans[(*pre, sc, name)]) for sc in scen]
                continue
            # one program for every group of scenarios: the scenarios are points of one sweep
            for idx, union, leaf_keys, leaf_rows in layout:
                acfg = seeded_streams(set_many(union, over), seed)
                keys, table = sample_perturbations(acfg, plists[veh], max(seed_list) + 1, seed)
                table = table[list(seed_list)]
                points = np.concatenate([np.hstack([np.tile(row, (n, 1)), table]) for row in leaf_rows])
                jobs.append(([(*pre, scen[si], name) for si in idx], acfg, [*leaf_keys, *keys], points))

    workers = _workers(threads, len(jobs))
    bars = progress and workers == 1  # the sweeps' own bars only when they run one at a time

    def job(j) -> list[tuple[tuple, Any]]:
        run_keys, acfg, keys, points = j
        params = tuple(SweepParam(k, values=(0.0,)) for k in keys)
        spec = SweepSpec(params, design="grid", seed=seed, mechanisms=(name_of(acfg.mechanism),))
        whole = sweep(acfg, spec, progress=bars, points=points)
        if len(run_keys) == 1:
            return [(run_keys[0], whole)]
        out = []
        for i, rk in enumerate(run_keys):
            part = {c: whole.data[c][i * n : (i + 1) * n] for c in whole.columns}
            if "member" in part:  # numbered within the scenario, as a sweep of its own
                part["member"] = part["member"] - part["member"][0]
            out.append((rk, type(whole).from_columns(part)))
        return out

    if workers > 1:  # one sweep compiles while another runs (XLA releases the GIL in both)
        import time
        from concurrent.futures import ThreadPoolExecutor, as_completed

        t0 = time.perf_counter()
        pool = ThreadPoolExecutor(workers)
        futures = {pool.submit(job, j): i for i, j in enumerate(jobs)}
        done_by: dict[int, list] = {}
        try:
            for k, f in enumerate(as_completed(futures), 1):
                i = futures[f]
                done_by[i] = f.result()
                if progress:
                    what = _job_text(jobs[i][0])
                    print(f"compare: [{k}/{len(jobs)}] {what} ({time.perf_counter() - t0:.0f} s)", flush=True)
        except BaseException:  # Ctrl-C or a failing sweep: the queued sweeps do not start
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown()
        done = [done_by[i] for i in range(len(jobs))]
    else:
        done = [job(j) for j in jobs]
    runs: dict[tuple, Any] = {rk: r for parts in done for rk, r in parts}

    comparisons: list[Comparison] = []
    n = len(seed_list)
    for veh, sc in itertools.product(bases, scen):
        pre = () if veh is None else (veh,)
        for a, b in itertools.combinations(arm_map, 2):
            ra, rb = runs[(*pre, sc, a)], runs[(*pre, sc, b)]
            ok_a = np.asarray(ra.column("status")) == "ok"
            ok_b = np.asarray(rb.column("status")) == "ok"
            fa, fb = int((~ok_a).sum()), int((~ok_b).sum())
            stable = paired_difference(
                ok_a.astype(float),
                ok_b.astype(float),
                confidence=confidence,
                resamples=resamples,
                seed=seed,
                better="higher",
            )
            comparisons.append(Comparison(sc, a, b, "stable", stable, fa, fb, n, veh))
            for m in metric_list:
                res = None
                if fa == 0 and fb == 0:
                    res = paired_difference(
                        ra.column(m).astype(float),
                        rb.column(m).astype(float),
                        confidence=confidence,
                        resamples=resamples,
                        seed=seed,
                        better=directions.get(m, "min"),
                    )
                comparisons.append(Comparison(sc, a, b, m, res, fa, fb, n, veh))
    return CompareResult(
        arm_map, scen, seed_list, metric_list, runs, comparisons, digest, float(confidence), vehicle_list
    )


# ------------------------------------------------------------------------ spec files

#: The top-level keys of a compare spec file.
COMPARE_SPEC_KEYS = (
    "base",
    "preset",
    "set",
    "arms",
    "scenarios",
    "vehicles",
    "seeds",
    "metrics",
    "perturb",
    "seed",
    "confidence",
    "resamples",
    "allow_other_differences",
)


def load_compare_spec(path, sets: Sequence[str] = ()) -> tuple[Any, dict[str, Any]]:
    """Read a compare spec TOML: ``(base config, keyword arguments of compare)``.

    Layout::

        base = "experiment.toml"   # optional config file (relative to this file)
        preset = "paper"           # optional base preset
        seeds = 16                 # or a list of seeds
        scenarios = ["turbulence", "noise"]
        vehicles = ["crazyflie2", "px4_sih_quadx"]   # optional: the study per vehicle preset
        metrics = ["pos_rms_total", "l2_e_pitch"]   # default: every metric column
        perturb = ["ix=±30%"]      # optional perturbed plants, drawn per seed
        seed = 0                   # folded into the streams; seeds the plant draws and the bootstrap
        confidence = 0.95
        resamples = 10000
        allow_other_differences = false
        [set]                      # overrides of the base config
        "sim.duration" = 10.0
        [arms.adaptive]            # an arm: its overrides (may be empty)
        [arms.fixed_pd]
        "adapt.gamma_p" = 0.0
        "adapt.gamma_d" = 0.0

    ``sets`` are ``key=value`` overrides added to ``[set]``.  The values are checked by
    ``compare`` (before anything compiles)."""
    from ._sweepspec import read_study_spec

    d, cfg, arms = read_study_spec(path, sets, COMPARE_SPEC_KEYS, "compare", "at least two")
    if "seeds" not in d:
        raise ConfigError("seeds", NO_VALUE, "required: how many seeds (>= 2) or a list of them")
    allow = d.get("allow_other_differences", False)
    if not isinstance(allow, bool):
        raise ConfigError("allow_other_differences", allow, "must be true or false")
    kwargs: dict[str, Any] = dict(
        arms=arms,
        seeds=d["seeds"],
        scenarios=d.get("scenarios"),
        vehicles=d.get("vehicles"),
        metrics=d.get("metrics"),
        perturbs=d.get("perturb"),
        seed=d.get("seed", 0),
        allow_other_differences=allow,
        confidence=d.get("confidence", 0.95),
        resamples=d.get("resamples", 10000),
    )
    if kwargs["perturbs"] is not None and (
        not isinstance(kwargs["perturbs"], list) or not all(isinstance(x, str) for x in kwargs["perturbs"])
    ):
        raise ConfigError("perturb", kwargs["perturbs"], 'must be a list of "KEY=SPEC" texts, e.g. ["ix=±30%"]')
    s = kwargs["seed"]
    if not isinstance(s, int) or isinstance(s, bool) or not 0 <= s < 2**32:
        raise ConfigError("seed", s, "must be an integer in [0, 2**32)")
    _check_seeds(kwargs["seeds"])  # the cheap checks now (compare() repeats them and checks the rest)
    _check_arms(kwargs["arms"], allow)
    _scenario_names(kwargs["scenarios"])
    _vehicle_names(kwargs["vehicles"])
    return cfg, kwargs


def spec_to_toml(kwargs: Mapping[str, Any], base: str = "base.toml") -> str:
    """The compare spec of ``kwargs`` (``load_compare_spec``'s) on top of the config file ``base``."""
    from ._sweepspec import study_spec_toml

    keys = ("seeds", "scenarios", "vehicles", "metrics", "seed", "confidence", "resamples", "allow_other_differences")
    items = {k: kwargs.get(k) for k in keys}
    items["perturb"] = list(kwargs["perturbs"]) if kwargs.get("perturbs") else None
    return study_spec_toml("compare", items, kwargs["arms"], base)
