"""Advice on settings that cannot act in a run: a disturbance outside the run's window
(``active_window()`` on its class), a vehicle parameter the chosen model does not read
(``reads``, ``force_reads`` on its class), sensor noise with every deviation zero, a
traced ``latency.delay`` without a delay line,
a swept, tuned or analysed key the chosen mechanism ignores, keys that act only through
their product (``products()`` on the mechanism), a sweep ranked by an index that is
degenerate for what it sweeps.

``advice(cfg, swept_keys, tuned_keys, perturbed_keys, analysed_keys)`` returns the
messages; ``warn_inert`` raises each as a ``QuadjaxInertSettingWarning`` (once per
distinct message and call).  ``simulate`` and ``run_paper`` give a config's own advice
(``advise_run``) unless a study that has said it already runs them (``advised()``).
Only concrete values are checked: a traced value is never inspected (only whether it is traced).  A vehicle field
counts as set when it differs from the nearest preset's vehicle (``paper``, ``os4`` and the vehicle
presets of ``quadjax.config.VEHICLES``).
``disturbance_text`` says in words when the disturbance acts (``"gust acts on [10, 12] s"``).
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import functools
import warnings
from collections.abc import Iterable, Sequence

import jax
import numpy as np

from ..core._controllers import AdaptivePD
from ..core._disturbance import NoDisturbance, NoNoise
from ..core._registry import FAMILIES, label_of, name_of
from ..core._vehicle import VEHICLE_FIELDS
from ._keys import parse

__all__ = [
    "QuadjaxInertSettingWarning",
    "advice",
    "warn_inert",
    "disturbance_window",
    "disturbance_text",
    "ignored_keys",
    "product_groups",
    "plant_field_acts",
    "index_advice",
    "advice_markdown",
    "default_index",
    "CONTROLLER_READS",
    "advised",
    "advise_run",
    "advice_of",
]

#: Nominal-vehicle (``quad``) fields the controller itself reads: C2 = (l b/Ix, l b/Iy,
#: d/Iz), C1 for the initial gains and g for the planner.
CONTROLLER_READS = ("arm", "b", "d", "ix", "iy", "iz", "g", "c1")
_VEHICLE = VEHICLE_FIELDS


class QuadjaxInertSettingWarning(UserWarning):
    """A setting cannot act in this run (it changes nothing, or costs compute for nothing)."""


def _concrete(x):
    try:
        return np.asarray(x, dtype=np.float64)
    except Exception:  # a tracer: not inspected
        return None


def _fmt(t: float) -> str:
    return f"{t:g}"


def _nonzero(dist) -> bool:
    """False only for a concrete zero amplitude (every force and torque entry 0)."""
    amps = [_concrete(getattr(dist, a)) for a in ("force", "torque", "force_std", "torque_std") if hasattr(dist, a)]
    return not amps or any(a is None for a in amps) or any(np.any(a != 0) for a in amps)


def _declared_window(dist):
    """``dist.active_window()`` (its class says when it acts), ``...`` when unknown (no such
    method, or it read a traced number)."""
    if not hasattr(dist, "active_window"):
        return ...
    try:
        return dist.active_window()
    except jax.errors.JAXTypeError:  # a traced number: not inspected
        return ...


def _zero(dist) -> bool:
    """A disturbance whose concrete numbers make it vanish: a zero amplitude, or its class
    says it never acts (``active_window() is None``)."""
    return not _nonzero(dist) or _declared_window(dist) is None


def disturbance_window(dist) -> tuple[float, float] | None:
    """When ``dist`` can be non-zero: ``(start, end)`` in seconds (``end`` may be
    ``inf``), from its class's ``active_window()``; ``None`` for no disturbance, a zero
    amplitude or an unknown window (no ``active_window``, or traced numbers)."""
    if isinstance(dist, NoDisturbance) or _zero(dist):
        return None
    w = _declared_window(dist)
    return None if w is None or w is ... else (float(w[0]), float(w[1]))


def disturbance_text(cfg) -> str:
    """When the disturbance acts, in words, clipped to the run: ``"gust acts on [10, 12]
    s"``, ``"step acts from 5 s"``, ``"turbulence acts throughout"``, ``"no disturbance"``."""
    dist = cfg.disturbance
    name = name_of(dist) if hasattr(dist, "name") else type(dist).__name__
    if isinstance(dist, NoDisturbance):
        return "no disturbance"
    w = disturbance_window(dist)
    if w is None:
        return (
            f"{name} does nothing (zero amplitude)" if _zero(dist) else f"{name} (when it acts is not known to quadjax)"
        )
    lo, hi, T = w[0], w[1], float(cfg.sim.duration)
    if lo >= T or hi < 0:
        return f"{name} never acts in the {_fmt(T)} s run (it would act on [{_fmt(lo)}, {_fmt(hi)}] s)"
    if lo <= 0 and hi >= T:
        return f"{name} acts throughout"
    if hi >= T:
        return f"{name} acts from {_fmt(lo)} s"
    return f"{name} acts on [{_fmt(lo)}, {_fmt(hi)}] s"


def _disturbance_advice(cfg, varied: set[str]) -> list[str]:
    dist = cfg.disturbance
    if (
        isinstance(dist, NoDisturbance)
        or not hasattr(dist, "name")
        or any(k.startswith("disturbance.") for k in varied)
    ):
        return []
    w, T, t0 = disturbance_window(dist), float(cfg.sim.duration), _concrete(cfg.sim.t0)
    name = name_of(dist)
    if w is None:
        return [f"disturbance: {name} has zero amplitude: it does nothing"] if _zero(dist) else []
    lo, hi = w
    if lo >= T:
        return [
            f"disturbance: {name} starts at {_fmt(lo)} s, at or after the end of the {_fmt(T)} s run: it never acts "
            f"(set disturbance.start below {_fmt(T)} or sim.duration above {_fmt(lo)})"
        ]
    if t0 is not None and hi < float(t0):
        return [
            f"disturbance: {name} acts on [{_fmt(lo)}, {_fmt(hi)}] s, before the L2 window [{_fmt(float(t0))}, "
            f"{_fmt(T)}] s "
            f"starts (sim.t0): the L2 indices do not see it"
        ]
    return []


def _force_acts(cfg, varied: set[str]) -> bool:
    """Does a horizontal disturbance force reach the plant (the reduced model drops z)?"""
    if any(k.startswith("disturbance.force") for k in varied):
        return True
    dist, w = cfg.disturbance, disturbance_window(cfg.disturbance)
    if w is None or w[0] >= float(cfg.sim.duration):  # none, or only after the run
        return False
    f = _concrete(getattr(dist, "force", getattr(dist, "force_std", 0.0)))
    return f is None or bool(np.any(np.atleast_1d(f)[:2] != 0))


def _reads(model) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(fields the model reads, fields it reads only through a disturbance force)."""
    reads = tuple(getattr(model, "reads", _VEHICLE))
    force_only = getattr(model, "force_reads", ())
    return reads, tuple(force_only)


def plant_field_acts(cfg, field: str, varied: Iterable[str] = ()) -> bool:
    """Whether the simulated vehicle's ``field`` can change this run: the model reads it
    (and, for a field read only through a disturbance force, such a force acts)."""
    reads, force_only = _reads(cfg.model)
    return field in reads and (field not in force_only or _force_acts(cfg, set(varied)))


def _readers(field: str) -> str:
    who = [n for n, cls in FAMILIES.get("model", {}).items() if field in getattr(cls, "reads", ())]
    return f" (read by the {' and '.join(who)} model{'s' if len(who) > 1 else ''})" if who else ""


def _vehicle_field(key: str) -> tuple[str, str] | None:
    parts = parse(key).parts
    if len(parts) == 2 and parts[0] in ("quad", "plant") and parts[1] in _VEHICLE:
        return parts[0], parts[1]
    return None


#: The roles a key can have in a study, as the verb a message uses.
_ROLES = ("perturbing", "tuning", "sweeping", "analysing")


def _verb(key: str, roles: dict[str, set[str]]) -> str:
    return next((v for v in _ROLES if key in roles[v]), "setting")


@functools.lru_cache(maxsize=1)
def _preset_vehicles() -> tuple[dict, ...]:
    """The presets' vehicles (each once), as float64 arrays per field."""
    from ._config import PRESETS
    from ._vehicles import VEHICLES

    out: list[dict] = []
    for q in [make().quad for make in PRESETS.values()] + [v.quad() for v in VEHICLES.values()]:
        v = {f: np.asarray(getattr(q, f), dtype=np.float64) for f in _VEHICLE}
        if not any(all(np.array_equal(v[f], o[f]) for f in _VEHICLE) for o in out):
            out.append(v)
    return tuple(out)


def _differs(a, b) -> bool:
    if a.ndim == 0 and b.ndim == 0:  # the usual case, without NumPy's reduction overhead
        return a.item() != b.item()
    return bool(np.any(a != b))


def _set_fields(vals: dict) -> list[str]:
    """The fields of a vehicle (its concrete ``vals``) that were set: those that differ
    from the nearest preset's vehicle, so that choosing a preset is not setting its fields."""
    diffs = [[f for f in _VEHICLE if vals[f] is not None and _differs(vals[f], b[f])] for b in _preset_vehicles()]
    return min(diffs, key=len)


def _vehicle_keys(cfg, varied: set[str]) -> dict[tuple[str, str], str]:
    """(section, field) -> key of every vehicle field varied or set: swept/tuned/perturbed
    keys, plant values that differ from the nominal ones, nominal values that were set
    (and that the plant follows)."""
    keys: dict[tuple[str, str], str] = {}
    for k in sorted(varied):
        vf = _vehicle_field(k)
        if vf is not None:
            keys.setdefault(vf, k)
    quad = {f: _concrete(getattr(cfg.quad, f)) for f in _VEHICLE}
    for f in _VEHICLE:
        a, b = _concrete(getattr(cfg.plant, f)), quad[f]
        if a is not None and b is not None and _differs(a, b):
            keys.setdefault(("plant", f), f"plant.{f}")
    for f in _set_fields(quad):
        if ("plant", f) not in keys:
            keys.setdefault(("quad", f), f"quad.{f}")
    return keys


def _vehicle_advice(cfg, roles: dict[str, set[str]]) -> list[str]:
    model, varied = cfg.model, set().union(*roles.values())
    reads, force_only = _reads(model)
    mname = name_of(model) if hasattr(model, "name") else type(model).__name__
    force = _force_acts(cfg, varied)
    out = []
    for (sec, f), k in _vehicle_keys(cfg, varied).items():
        verb = _verb(k, roles)
        if sec == "quad" and f in CONTROLLER_READS:
            continue
        if f not in reads:
            out.append(f"{k}: the {mname} model does not read {f}{_readers(f)}: {verb} it changes nothing")
        elif f in force_only and not force:
            out.append(
                f"{k}: the {mname} model uses {f} only to turn a disturbance force into an acceleration, and this "
                f"run has no horizontal disturbance force: {verb} it changes nothing"
            )
    return out


def _noise_advice(cfg, varied: set[str]) -> list[str]:
    """Sensor noise whose every deviation (its ``*_std`` fields) is a concrete zero."""
    noise = cfg.noise
    if isinstance(noise, NoNoise) or not hasattr(noise, "name") or any(k.startswith("noise.") for k in varied):
        return []
    stds = (
        [f.name for f in dataclasses.fields(noise) if f.name.endswith("_std")]
        if dataclasses.is_dataclass(noise)
        else []
    )
    vals = [_concrete(getattr(noise, n)) for n in stds]
    if not stds or any(v is None or np.any(v != 0) for v in vals):
        return []
    return [
        f"noise: {name_of(noise)} noise has every deviation zero ({', '.join('noise.' + n for n in stds)}): it adds "
        f'nothing (set one above 0, or noise.kind = "none")'
    ]


def _latency_advice(cfg) -> list[str]:
    """A traced ``latency.delay`` without a delay line (``latency.buffer = 0``): it cannot act."""
    lat = getattr(cfg, "latency", None)
    if lat is None or lat.buffer or _concrete(lat.delay) is not None:
        return []
    return [
        "latency.delay: traced (under jit, vmap or grad) with latency.buffer = 0: there is no delay line, so "
        "the delay does not act and its gradient is zero; set latency.buffer to the largest delay in steps "
        "plus 2 (docs/model.md), or vary it through quadjax.sweep or tune, which size the delay line"
    ]


def _fault_advice(cfg, varied) -> list[str]:
    """A fault at or after the end of the run: its rotor loss never acts (a payload is then
    carried throughout, which acts); a blowing wind is checked by ``validate``."""
    fault = getattr(cfg, "fault", None)
    if fault is None or getattr(fault, "name", "none") != "step" or {"fault.time", "fault.rotor_loss"} & set(varied):
        return []
    t, T = _concrete(fault.time), _concrete(cfg.sim.duration)
    loss = _concrete(fault.rotor_loss)
    if t is None or T is None or loss is None or float(np.max(t)) < float(np.min(T)) or not np.any(loss > 0):
        return []
    return [
        f"fault.rotor_loss: the fault happens at fault.time = {float(np.max(t)):g} s, at or after the end of the run "
        f"(sim.duration = {float(np.min(T)):g} s), so the rotor loss never acts"
    ]


def ignored_keys(mechanism) -> dict[str, str]:
    """Keys the mechanism never reads, with the reason.  A mechanism may declare its own
    with an ``ignores()`` method returning ``{key: reason}``."""
    return dict(mechanism.ignores()) if hasattr(mechanism, "ignores") else {}


def product_groups(mechanism) -> tuple[tuple[tuple[str, ...], tuple[str, ...]], ...]:
    """Groups ``(A, B)`` of keys that act only through a product: scaling every key of
    ``A`` by ``c`` and every key of ``B`` by ``1/c`` changes nothing.  A mechanism
    declares its own with a ``products()`` method."""
    return tuple((tuple(a), tuple(b)) for a, b in mechanism.products()) if hasattr(mechanism, "products") else ()


def _label(mechanism) -> str:
    return label_of(mechanism) if hasattr(mechanism, "name") else type(mechanism).__name__


_COST = {
    "sweeping": "costs compute for nothing",
    "perturbing": "costs compute for nothing",
    "analysing": "costs compute for nothing (its sensitivities are zero)",
}


#: The config sections that belong to a controller (the paper's reads them all).
CONTROLLER_SECTIONS = AdaptivePD.sections


def controller_reads(cfg, section: str) -> bool:
    """Whether ``cfg.controller`` reads the config section ``section`` (one of
    ``CONTROLLER_SECTIONS``).  A controller declares the sections it reads in its class
    attribute ``sections``; one without it is assumed to read them all."""
    sections = getattr(cfg.controller, "sections", None)
    return section not in CONTROLLER_SECTIONS or sections is None or section in sections


def _controller_advice(cfg, roles: dict[str, set[str]]) -> list[str]:
    """Varied keys of a controller section the config's controller does not read."""
    out = []
    label = label_of(cfg.controller)
    for k in sorted(set().union(*roles.values())):
        section = k.split(".", 1)[0].split("[", 1)[0]
        if not controller_reads(cfg, section):
            verb = _verb(k, roles)
            out.append(
                f"{k}: the controller {label} does not read {section}.* (it reads "
                f"{', '.join(cfg.controller.sections) or 'only its own controller.* numbers'}): "
                f"{verb} it {_COST.get(verb, 'changes nothing (zero gradient)')}"
            )
    return out


def _mechanism_advice(cfg, roles: dict[str, set[str]]) -> list[str]:
    if not controller_reads(cfg, "mechanism"):
        return []  # said once for the section (_controller_advice)
    ign, label = ignored_keys(cfg.mechanism), _label(cfg.mechanism)
    out = []
    for k in sorted(set().union(*roles.values())):
        base = k.split("[", 1)[0]
        if base in ign:
            verb = _verb(k, roles)
            out.append(
                f"{k}: {label} ignores it ({ign[base]}): {verb} it {_COST.get(verb, 'changes nothing (zero gradient)')}"
            )
    return out


_RIDGE = {
    "tuning": "tuning {all} moves along a ridge of equal cost",
    "sweeping": "sweeping {all} repeats the same runs along that ridge",
    "analysing": "their sensitivities are tied (the elasticities of the first group sum to those of the second)",
}


def _product_advice(cfg, roles: dict[str, set[str]]) -> list[str]:
    """Every declared product group whose keys are all tuned (or all swept, or all
    analysed), with the same axis index (or none)."""
    if not controller_reads(cfg, "mechanism"):
        return []
    label, out = _label(cfg.mechanism), []
    for a, b in product_groups(cfg.mechanism):
        for verb in ("tuning", "sweeping", "analysing"):
            keys = roles[verb]
            for sfx in sorted({k[k.index("[") :] if "[" in k else "" for k in keys}):
                ka, kb = [k + sfx for k in a], [k + sfx for k in b]
                if all(k in keys for k in ka + kb):
                    ridge = _RIDGE[verb].format(all="both" if len(ka + kb) == 2 else "all of them")
                    out.append(
                        f"{', '.join(ka + kb)}: {label} uses them only through their product (scaling "
                        f"{', '.join(ka)} by c and {', '.join(kb)} by 1/c changes nothing): {ridge}; "
                        f"fix one of them (e.g. leave {kb[-1]} out)"
                    )
    return out


def advice(
    cfg,
    swept_keys: Iterable[str] = (),
    tuned_keys: Iterable[str] = (),
    perturbed_keys: Iterable[str] = (),
    analysed_keys: Iterable[str] = (),
) -> list[str]:
    """Every setting of ``cfg`` that cannot act in this run, one message each.

    ``swept_keys``, ``tuned_keys``, ``perturbed_keys`` and ``analysed_keys`` are the
    dotted keys a sweep, tuning, robustness or sensitivity study varies (they are checked
    even where their nominal value looks harmless; keys that act only through a product
    are named when all of them are varied).  Only concrete values are inspected."""
    roles = dict(
        sweeping=set(swept_keys), tuning=set(tuned_keys), perturbing=set(perturbed_keys), analysing=set(analysed_keys)
    )
    varied = set().union(*roles.values())
    msgs = (
        _disturbance_advice(cfg, varied)
        + _vehicle_advice(cfg, roles)
        + _noise_advice(cfg, varied)
        + _latency_advice(cfg)
        + _fault_advice(cfg, varied)
        + _controller_advice(cfg, roles)
        + _mechanism_advice(cfg, roles)
        + _product_advice(cfg, roles)
    )
    return list(dict.fromkeys(msgs))


def advice_of(configs: Iterable) -> list[str]:
    """The ``advice`` of several configs (a paper run's, one per mechanism), each message once."""
    return list(dict.fromkeys(m for c in configs for m in advice(c)))


def default_index(swept_keys: Sequence[str]) -> str:
    """The sweep command's default ranking index: ``pos_rms_total`` when the reference
    model is swept (L2[e] rewards a slow reference model), else ``l2_e_pitch``."""
    return "pos_rms_total" if any(k.startswith("reference.") for k in swept_keys) else "l2_e_pitch"


def index_advice(swept_keys: Sequence[str], index: str) -> list[str]:
    """A warning when a sweep of the reference model is ranked by ``l2_e_*``."""
    ref = [k for k in swept_keys if k.startswith("reference.")]
    if ref and index.startswith("l2_e_"):
        return [
            f"--index {index}: ranking a sweep of {', '.join(ref)} by {index} is degenerate (the error to the "
            "reference "
            f"model is small when the reference model is slow); rank by l2_ec_{index[5:]} or pos_rms_total"
        ]
    return []


def advice_markdown(notes: Sequence[str]) -> str:
    """An "Advice" section for a report (empty without notes)."""
    if not notes:
        return ""
    return "\n## Advice: settings that cannot act in this run\n\n" + "".join(f"- {m}\n" for m in notes)


def warn_inert(
    cfg,
    swept_keys: Iterable[str] = (),
    tuned_keys: Iterable[str] = (),
    perturbed_keys: Iterable[str] = (),
    *,
    analysed_keys: Iterable[str] = (),
    extra: Sequence[str] = (),
    stacklevel: int = 3,
) -> list[str]:
    """Raise every ``advice`` message of ``cfg`` (a config, or a list of configs such as
    a sweep's one per mechanism) and ``extra`` once each as a
    ``QuadjaxInertSettingWarning``; returns the messages."""
    sw, tu, pe, an = list(swept_keys), list(tuned_keys), list(perturbed_keys), list(analysed_keys)
    msgs = [m for c in (cfg if isinstance(cfg, (list, tuple)) else [cfg]) for m in advice(c, sw, tu, pe, an)]
    msgs = list(dict.fromkeys([*msgs, *extra]))
    for m in msgs:
        warnings.warn(m, QuadjaxInertSettingWarning, stacklevel=stacklevel)
    return msgs


_ADVISED = contextvars.ContextVar("quadjax_advised", default=False)


@contextlib.contextmanager
def advised():
    """Inside this block ``simulate`` gives no advice of its own: the study that runs
    it (a sweep, tuning, robustness or sensitivity study, ``run_paper``) has given the
    advice of its configs already, with the keys it varies."""
    token = _ADVISED.set(True)
    try:
        yield
    finally:
        _ADVISED.reset(token)


def advise_run(cfg, stacklevel: int = 2) -> list[str]:
    """``simulate``'s advice: ``warn_inert(cfg)`` attributed to ``stacklevel`` frames
    above the caller (the user's line, so that Python's default filter says each
    message once however often a loop calls it); nothing inside ``advised()``."""
    if _ADVISED.get():
        return []
    return warn_inert(cfg, stacklevel=stacklevel + 2)
