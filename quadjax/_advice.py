"""Advice on settings that cannot act in a run: a disturbance outside the run's window, a
vehicle parameter the chosen model does not read, a swept or tuned key the chosen
mechanism ignores, a sweep ranked by an index that is degenerate for what it sweeps.

``advice(cfg, swept_keys, tuned_keys)`` returns the messages; ``warn_inert`` raises each
as a ``QuadjaxInertSettingWarning`` (once per distinct message and call).  Only concrete
configs are checked: a traced value is never inspected.  ``disturbance_text`` says in
words when the disturbance acts (``"gust acts on [10, 12] s"``).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Iterable, Sequence

import numpy as np

from ._keys import parse
from ._registry import FAMILIES, label_of, name_of
from ._vehicle import Quad

__all__ = ["QuadjaxInertSettingWarning", "advice", "warn_inert", "disturbance_window", "disturbance_text",
           "ignored_keys", "plant_field_acts", "index_advice", "advice_markdown", "default_index", "CONTROLLER_READS"]

#: Nominal-vehicle (``quad``) fields the controller itself reads: C2 = (l b/Ix, l b/Iy,
#: d/Iz), C1 for the initial gains and g for the planner.
CONTROLLER_READS = ("arm", "b", "d", "ix", "iy", "iz", "g", "c1")
_VEHICLE = tuple(f.name for f in dataclasses.fields(Quad))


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


def _zero(dist) -> bool:
    """A known kind whose concrete numbers make it vanish."""
    if not _nonzero(dist):
        return True
    if getattr(dist, "name", None) == "sinusoid":
        f, ph = _concrete(dist.frequency), _concrete(dist.phase)
        return f is not None and ph is not None and f == 0 and math.sin(float(ph)) == 0
    return False


def disturbance_window(dist) -> tuple[float, float] | None:
    """When ``dist`` can be non-zero: ``(start, end)`` in seconds (``end`` may be
    ``inf``), ``None`` for no disturbance, a zero amplitude or an unknown kind (or
    traced numbers)."""
    name = getattr(dist, "name", None)
    if name == "none" or _zero(dist):
        return None
    if name == "gust":
        start, dur = _concrete(dist.start), _concrete(dist.duration)
        return None if start is None or dur is None else (float(start), float(start + dur))
    if name == "step":
        start = _concrete(dist.start)
        return None if start is None else (float(start), math.inf)
    if name in ("constant", "sinusoid", "turbulence"):
        return (0.0, math.inf)
    return None


def disturbance_text(cfg) -> str:
    """When the disturbance acts, in words, clipped to the run: ``"gust acts on [10, 12]
    s"``, ``"step acts from 5 s"``, ``"turbulence acts throughout"``, ``"no disturbance"``."""
    dist = cfg.disturbance
    name = name_of(dist) if hasattr(dist, "name") else type(dist).__name__
    if getattr(dist, "name", None) == "none":
        return "no disturbance"
    w = disturbance_window(dist)
    if w is None:
        return f"{name} does nothing (zero amplitude)" if _zero(dist) else f"{name} (when it acts is not known to quadjax)"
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
    if getattr(dist, "name", None) in (None, "none") or any(k.startswith("disturbance.") for k in varied):
        return []
    w, T, t0 = disturbance_window(dist), float(cfg.sim.duration), _concrete(cfg.sim.t0)
    name = name_of(dist)
    if w is None:
        return [f"disturbance: {name} has zero amplitude: it does nothing"] if _zero(dist) else []
    lo, hi = w
    if lo >= T:
        return [f"disturbance: {name} starts at {_fmt(lo)} s, at or after the end of the {_fmt(T)} s run: it never acts "
                f"(set disturbance.start below {_fmt(T)} or sim.duration above {_fmt(lo)})"]
    if t0 is not None and hi < float(t0):
        return [f"disturbance: {name} acts on [{_fmt(lo)}, {_fmt(hi)}] s, before the L2 window [{_fmt(float(t0))}, {_fmt(T)}] s "
                f"starts (sim.t0): the L2 indices do not see it"]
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


def _verb(key: str, swept: set[str], tuned: set[str], perturbed: set[str]) -> str:
    return "perturbing" if key in perturbed else "tuning" if key in tuned else "sweeping" if key in swept else "setting"


def _vehicle_advice(cfg, swept: set[str], tuned: set[str], perturbed: set[str]) -> list[str]:
    model, varied = cfg.model, swept | tuned | perturbed
    reads, force_only = _reads(model)
    mname = name_of(model) if hasattr(model, "name") else type(model).__name__
    force = _force_acts(cfg, varied)
    out, keys = [], {}
    for k in sorted(varied):  # swept, tuned or perturbed vehicle fields
        vf = _vehicle_field(k)
        if vf is not None:
            keys.setdefault(vf, k)
    for f in _VEHICLE:  # plant values that differ from the nominal ones
        a, b = _concrete(getattr(cfg.plant, f)), _concrete(getattr(cfg.quad, f))
        if a is not None and b is not None and np.any(a != b):
            keys.setdefault(("plant", f), f"plant.{f}")
    for (sec, f), k in keys.items():
        verb = _verb(k, swept, tuned, perturbed)
        if sec == "quad" and f in CONTROLLER_READS:
            continue
        if f not in reads:
            out.append(f"{k}: the {mname} model does not read {f}{_readers(f)}: {verb} it changes nothing")
        elif f in force_only and not force:
            out.append(f"{k}: the {mname} model uses {f} only to turn a disturbance force into an acceleration, and this "
                       f"run has no horizontal disturbance force: {verb} it changes nothing")
    return out


def ignored_keys(mechanism) -> dict[str, str]:
    """Keys the mechanism never reads, with the reason.  A mechanism may declare its own
    with an ``ignores()`` method returning ``{key: reason}``."""
    return dict(mechanism.ignores()) if hasattr(mechanism, "ignores") else {}


def _mechanism_advice(cfg, swept: set[str], tuned: set[str], perturbed: set[str]) -> list[str]:
    ign = ignored_keys(cfg.mechanism)
    label = label_of(cfg.mechanism) if hasattr(cfg.mechanism, "name") else type(cfg.mechanism).__name__
    out = []
    for k in sorted(swept | tuned | perturbed):
        base = k.split("[", 1)[0]
        if base in ign:
            verb = _verb(k, swept, tuned, perturbed)
            cost = "costs compute for nothing" if verb in ("sweeping", "perturbing") else "changes nothing (zero gradient)"
            out.append(f"{k}: {label} ignores it ({ign[base]}): {verb} it {cost}")
    return out


def advice(cfg, swept_keys: Iterable[str] = (), tuned_keys: Iterable[str] = (),
           perturbed_keys: Iterable[str] = ()) -> list[str]:
    """Every setting of ``cfg`` that cannot act in this run, one message each.

    ``swept_keys``, ``tuned_keys`` and ``perturbed_keys`` are the dotted keys a sweep,
    tuning or robustness study varies (they are checked even where their nominal
    value looks harmless).  Only concrete values are inspected."""
    sw, tu, pe = set(swept_keys), set(tuned_keys), set(perturbed_keys)
    msgs = _disturbance_advice(cfg, sw | tu | pe) + _vehicle_advice(cfg, sw, tu, pe) + _mechanism_advice(cfg, sw, tu, pe)
    return list(dict.fromkeys(msgs))


def default_index(swept_keys: Sequence[str]) -> str:
    """The sweep command's default ranking index: ``pos_rms_total`` when the reference
    model is swept (L2[e] rewards a slow reference model), else ``l2_e_pitch``."""
    return "pos_rms_total" if any(k.startswith("reference.") for k in swept_keys) else "l2_e_pitch"


def index_advice(swept_keys: Sequence[str], index: str) -> list[str]:
    """A warning when a sweep of the reference model is ranked by ``l2_e_*``."""
    ref = [k for k in swept_keys if k.startswith("reference.")]
    if ref and index.startswith("l2_e_"):
        return [f"--index {index}: ranking a sweep of {', '.join(ref)} by {index} is degenerate (the error to the reference "
                f"model is small when the reference model is slow); rank by l2_ec_{index[5:]} or pos_rms_total"]
    return []


def advice_markdown(notes: Sequence[str]) -> str:
    """An "Advice" section for a report (empty without notes)."""
    if not notes:
        return ""
    return "\n## Advice: settings that cannot act in this run\n\n" + "".join(f"- {m}\n" for m in notes)


def warn_inert(cfg, swept_keys: Iterable[str] = (), tuned_keys: Iterable[str] = (), perturbed_keys: Iterable[str] = (),
               *, extra: Sequence[str] = (), stacklevel: int = 3) -> list[str]:
    """Raise every ``advice`` message of ``cfg`` (a config, or a list of configs such as
    a sweep's one per mechanism) and ``extra`` once each as a
    ``QuadjaxInertSettingWarning``; returns the messages."""
    sw, tu, pe = list(swept_keys), list(tuned_keys), list(perturbed_keys)
    msgs = [m for c in (cfg if isinstance(cfg, (list, tuple)) else [cfg]) for m in advice(c, sw, tu, pe)]
    msgs = list(dict.fromkeys([*msgs, *extra]))
    for m in msgs:
        warnings.warn(m, QuadjaxInertSettingWarning, stacklevel=stacklevel)
    return msgs
