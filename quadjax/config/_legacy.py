"""Configs written by quadjax 0.1.0 and 0.2 still load: their keys are translated to the
current ones with one warning per old section, naming the new keys.

0.2 kept one angle in degrees, ``sim.angle_limit``; every angle is now in radians, and
that key is ``sim.tilt_limit`` [rad] (the value converted, the warning giving it).  A
sweep, a perturbation or a tuned parameter naming the old key is refused instead: its
values would be read in the wrong unit.

0.1.0 kept every mechanism's numbers in every config (``sm.*``, ``twisting.*``,
``hosm.*``, ``diff1.*``, ``diff2.*``) and the variant choices as strings in ``adapt`` and
``sim``.  Now a config holds the one mechanism it runs (``mechanism.*``, with its
differentiator as ``mechanism.diff.*``) and each choice is its own section.  The numbers
of a mechanism the config does not run are dropped (with a warning when they differ from
that mechanism's defaults), or collected for the caller (``quadjax paper``).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import jax
import numpy as np

from ..core._errors import ConfigError
from ..core._registry import FAMILIES, name_of

__all__ = ["QuadjaxDeprecationWarning", "is_legacy", "translate", "selects_variant", "converted"]


class QuadjaxDeprecationWarning(UserWarning):
    """A 0.1.0 or 0.2 key or setting was translated (shown by default, unlike DeprecationWarning)."""


#: old mechanism section -> (the mechanism it belongs to, new key prefix)
_MECH_SECTIONS = {
    "sm": ("mit_sm", "mechanism."),
    "twisting": ("mit_twisting", "mechanism."),
    "hosm": ("mit_hosm", "mechanism."),
    "diff1": ("mit_twisting", "mechanism.diff."),
    "diff2": ("mit_hosm", "mechanism.diff."),
}
_RENAMES = {
    "adapt.mechanism": "mechanism",
    "sim.model": "model",
    "sim.integrator": "integrator",
    "sim.substeps": "integrator.substeps",
}
_ALTITUDE = {"planner.kp_z": "model.kp_z", "planner.kd_z": "model.kd_z"}
_SMOOTH = ("sim.smoothing", "sim.smooth")
_VARIANTS = ("mechanism", "model", "integrator", "smoothing", "trajectory", "disturbance", "noise", "adapt.regressor")
#: 0.2 keys in other units: old key -> (new key, old unit, new unit, factor old -> new).
_CONVERTED = {"sim.angle_limit": ("sim.tilt_limit", "deg", "rad", math.pi / 180.0)}
#: The translation tables, read-only, for the generated docs/config.md (quadjax.cli._docgen).
TABLES: dict[str, Any] = dict(
    renames=_RENAMES, altitude=_ALTITUDE, smoothing=_SMOOTH, mechanism_sections=_MECH_SECTIONS, converted=_CONVERTED
)


def _base(key: str) -> str:
    return key.split("[", 1)[0]


def is_legacy(key: str) -> bool:
    b = _base(key) if isinstance(key, str) else ""
    return b.split(".")[0] in _MECH_SECTIONS or b in _RENAMES or b in _ALTITUDE or b in _SMOOTH or b in _CONVERTED


def converted(key: str):
    """``(new key, old unit, new unit, factor)`` if ``key`` is a 0.2 key in another unit, else None."""
    return _CONVERTED.get(_base(key)) if isinstance(key, str) else None


def _convert(key: str, value):
    """A 0.2 value in the current unit, and the warning's text (a bad value keeps its old key)."""
    new, old_unit, unit, factor = _CONVERTED[_base(key)]
    if _traced(value):
        return new, value * factor, f"{key} [{old_unit}] is now {new} [{unit}] (the value times {factor:.6g})"
    try:
        ok = (
            not isinstance(value, (bool, str, np.bool_))
            and np.ndim(value) == 0
            and bool(np.isfinite(value) & (np.asarray(value) > 0))
        )
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ConfigError(
            key, value, f"must be a finite number > 0 [{old_unit}] (quadjax 0.2 key; now {new} in {unit})"
        )
    conv = float(value) * factor
    return new, conv, f"{key} = {float(value):g} [{old_unit}] is now {new} = {conv:.6g} [{unit}]"


def selects_variant(key: str) -> bool:
    return key in _VARIANTS or (key.endswith(".kind") and key[: -len(".kind")] in _VARIANTS)


def _selected(items, cfg, family: str, old: str) -> str:
    for k, v in items:
        if k in (family, f"{family}.kind", old) and isinstance(v, str):
            return v
    return name_of(getattr(cfg, family))


def _is_default(mech: str, new_key: str, value) -> bool:
    cls = FAMILIES["mechanism"].get(mech)
    if cls is None:
        return False
    obj = cls()
    for part in _base(new_key).split(".")[1:]:
        obj = getattr(obj, part, None)
    try:
        return obj is not None and np.allclose(
            np.asarray(value, dtype=float), np.asarray(obj, dtype=float), rtol=1e-12, atol=0
        )
    except (TypeError, ValueError):
        return False


def _check_smoothing(eps, smooth) -> None:
    """The 0.1.0 values: ``sim.smooth`` a bool, ``sim.smoothing`` a finite number >= 0."""
    if smooth is not None and not isinstance(smooth, (bool, np.bool_)):
        raise ConfigError("sim.smooth", smooth, "must be true or false (0.1.0 key; now smoothing.kind)")
    if eps is None or _traced(eps):
        return
    try:
        a = np.asarray(eps, dtype=np.float64)
        ok = not isinstance(eps, (bool, str, np.bool_)) and bool(np.all(np.isfinite(a) & (a >= 0)))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ConfigError(
            "sim.smoothing", eps, "must be a finite number >= 0 (0.1.0 key; now smoothing.eps, 0 = exact)"
        )


def _smoothing_items(items):
    d = dict(items)
    eps, smooth = d.get("sim.smoothing"), d.get("sim.smooth")
    _check_smoothing(eps, smooth)
    if smooth is False or (smooth is None and eps is not None and not _traced(eps) and not np.all(np.asarray(eps) > 0)):
        return [("smoothing.kind", "exact")]
    if eps is None:
        return [("smoothing.kind", "smooth"), ("smoothing.eps", 0.0)] if smooth is True else []
    return ([] if _traced(eps) else [("smoothing.kind", "smooth")]) + [("smoothing.eps", eps)]


def _traced(x) -> bool:
    return isinstance(x, jax.core.Tracer)


def translate(cfg, items, others=None):
    """The items with 0.1.0 keys replaced by current ones (see the module docstring)."""
    if not any(is_legacy(k) for k, _ in items):
        return items
    mech = _selected(items, cfg, "mechanism", "adapt.mechanism")
    model = _selected(items, cfg, "model", "sim.model")
    out, notes = [], {}
    for k, v in items:
        b = _base(k)
        sec = b.split(".")[0]
        if b in _RENAMES:
            new = _RENAMES[b] + k[len(b) :]
            out.append((new, v))
            notes.setdefault(b, []).append(f"{k} is now {new}")
        elif sec in _MECH_SECTIONS:
            owner, prefix = _MECH_SECTIONS[sec]
            new = prefix + k[len(sec) + 1 :]
            if owner == mech:
                out.append((new, v))
                notes.setdefault(sec, []).append(f"{k} is now {new}")
            elif others is not None:
                others.setdefault(owner, []).append((new, v))
            elif not _is_default(owner, new, v):
                notes.setdefault(sec, []).append(
                    f"{k} (now {new} of mechanism {owner!r}) is ignored: this config runs {mech!r}"
                )
        elif b in _ALTITUDE:
            if model == "full":
                out.append((_ALTITUDE[b] + k[len(b) :], v))
                notes.setdefault("planner", []).append(f"{k} is now {_ALTITUDE[b]}")
            elif not np.allclose(np.asarray(v, dtype=float), 4.0):
                notes.setdefault("planner", []).append(
                    f"{k} (now {_ALTITUDE[b]} of the full model) is ignored: this config runs the {model!r} model"
                )
        elif b in _CONVERTED:
            new, conv, note = _convert(k, v)
            out.append((new, conv))
            notes.setdefault(b, []).append(note)
        elif b not in _SMOOTH:
            out.append((k, v))
    if any(_base(k) in _SMOOTH for k, _ in items):
        new = _smoothing_items(items)
        out += new
        notes.setdefault("sim", []).append(
            "sim.smoothing/sim.smooth are now smoothing.kind = 'exact' | 'smooth' and smoothing.eps"
        )
    for sec, msgs in notes.items():
        version = "0.2 key" if sec in _CONVERTED else "0.1.0 keys"
        warnings.warn(f"quadjax {version}: " + "; ".join(msgs), QuadjaxDeprecationWarning, stacklevel=4)
    return out
