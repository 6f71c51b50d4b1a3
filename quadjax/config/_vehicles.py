"""Vehicle presets with their provenance and uncertainty (``docs/vehicles.md``).

``VEHICLES`` maps a name to a ``Vehicle``: per parameter its value, unit, source and, where
the sources disagree, the published range ``(low, high)``.  ``Vehicle.quad()`` is the
nominal ``Quad``; ``cfg.with_vehicle(name)`` (``--set vehicle=NAME``, ``vehicle = "NAME"`` in
a config file) sets the nominal and the simulated vehicle to it.

Parameters a source gives that the model does not have are recorded too, under names that
are not ``Quad`` fields (``used`` is ``False``); a ``Quad`` field no source gives is an
explicit, documented choice (its ``source`` starts with ``"choice:"``).  A range is the span
of the values the cited sources give, nothing wider.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ..core._errors import ConfigError
from ..core._vehicle import VEHICLE_FIELDS, Quad

__all__ = ["Param", "Vehicle", "VEHICLES", "vehicle_quad", "vehicle_names", "published_ranges"]


class Param(NamedTuple):
    """One published parameter."""

    value: float  # the nominal value (the preset's)
    unit: str  # its unit (SI)
    source: str  # where it comes from: a paper (with table) or a public file (repository + path)
    low: float | None = None  # the published range, where sources disagree
    high: float | None = None

    @property
    def has_range(self) -> bool:
        return self.low is not None and self.high is not None and self.low != self.high


@dataclasses.dataclass(frozen=True)
class Vehicle:
    """A sourced vehicle preset.

    Attributes:
      name: the registry name (``--set vehicle=NAME``).
      title: what it is.
      frame: the rotor layout (``quad.frame``).
      params: parameter name -> ``Param``; the ``Quad`` fields are mapped, the others only
        recorded.
      notes: how the sources were mapped onto the model.
      controller: config keys a vehicle needs besides its physics for the default controller
        to fly the default circle (``with_vehicle(name)`` applies them after the vehicle, so
        explicit keys still win); empty for most presets (``docs/vehicles.md``).
    """

    name: str
    title: str
    frame: str
    params: dict
    notes: str = ""
    controller: dict = dataclasses.field(default_factory=dict)

    def quad(self) -> Quad:
        """The nominal vehicle: every ``Quad`` number from ``params`` (float64 arrays)."""
        missing = [f for f in VEHICLE_FIELDS if f not in self.params]
        if missing:  # pragma: no cover - a registry entry must be complete
            raise ConfigError("vehicle", self.name, "preset lacks " + ", ".join(missing))
        vals: dict[str, Any] = {f: np.asarray(self.params[f].value, dtype=np.float64) for f in VEHICLE_FIELDS}
        return Quad(**vals, frame=self.frame)

    def used(self, name: str) -> bool:
        """Whether parameter ``name`` acts in the model (a ``Quad`` field)."""
        return name in VEHICLE_FIELDS

    def ranges(self) -> dict[str, tuple[float, float]]:
        """``Quad`` field -> published ``(low, high)``, for the fields with a range."""
        return {k: (p.low, p.high) for k, p in self.params.items() if self.used(k) and p.has_range}


def _p(value, unit, source, low=None, high=None) -> Param:
    return Param(float(value), unit, source, None if low is None else float(low), None if high is None else float(high))


_G = _p(9.81, "m/s^2", "choice: standard gravity as in the paper preset (SPEC.md §10)")
_NO_DRAG = _p(0.0, "N s^2/m", "choice: 0 (the source models no rotor drag proportional to rotor speed)")


def _motor(**given: Param) -> dict[str, Param]:
    """The motor fields a source does not give: quadratic thrust and torque curves (b w^2,
    d w^2 alone), no lower speed limit and no upper one beyond ``thrust_to_weight``;
    ``given`` overrides them."""
    out = {
        "rotor_speed_min": _p(0.0, "rad/s", "choice: 0 (the source gives no idle speed)"),
        "rotor_speed_max": _p(0.0, "rad/s", "choice: none beyond thrust_to_weight"),
        "b0": _p(0.0, "N", "choice: 0 (the source's thrust is b w^2)"),
        "b1": _p(0.0, "N s", "choice: 0 (the source's thrust is b w^2)"),
        "d0": _p(0.0, "N m", "choice: 0 (the source's torque is d w^2)"),
        "d1": _p(0.0, "N m s", "choice: 0 (the source's torque is d w^2)"),
    }
    out.update(given)
    return out


# -- sources ------------------------------------------------------------------------------------
_BRESCIANI = "T. Bresciani, Modelling, Identification and Control of a Quadrotor Helicopter, MSc thesis, Lund 2008"
_OS4 = (
    "S. Bouabdallah, R. Siegwart, Backstepping and sliding-mode techniques applied to an indoor micro quadrotor, "
    "ICRA 2005"
)
_ROTORPY_CF = "rotorpy: spencerfolk/rotorpy, rotorpy/vehicles/crazyflie_params.py"
_GPD_CF = "gym-pybullet-drones: utiasDSL/gym-pybullet-drones, gym_pybullet_drones/assets/cf2x.urdf"
_ROTORPY_HB = "rotorpy: spencerfolk/rotorpy, rotorpy/vehicles/hummingbird_params.py"
_ROTORS_HB = "RotorS: ethz-asl/rotors_simulator, rotors_description/urdf/hummingbird.xacro"
_SIH = "PX4: PX4/PX4-Autopilot, src/modules/simulation/simulator_sih/sih_params.yaml"
_SIH_AIRFRAME = "PX4: PX4/PX4-Autopilot, ROMFS/px4fmu_common/init.d-posix/airframes/10040_sihsim_quadx"
_ROTORPY_SIH = "rotorpy: spencerfolk/rotorpy, rotorpy/vehicles/px4_params/sihsim_quadx.py"

_RPM = 2.0 * math.pi / 60.0  # rad/s per rpm: a coefficient per rpm^2 is one per (rad/s)^2 times 1/_RPM^2


def _ttw(b, w_max, mass, g=9.81) -> float:
    """Thrust-to-weight ratio of four rotors at ``w_max``: ``4 b w_max² / (m g)``."""
    return 4.0 * b * w_max**2 / (mass * g)


# Crazyflie 2.x: rotorpy's numbers are the nominal ones (they carry a motor time constant),
# gym-pybullet-drones' cf2x the other end of every range.
_CF_B_GPD = 3.16e-10 / _RPM**2  # kf = 3.16e-10 N/rpm^2
_CF_D_GPD = 7.94e-12 / _RPM**2  # km = 7.94e-12 N m/rpm^2
_CF_TTW = _ttw(2.3e-8, 2500.0, 0.03)

# AscTec Hummingbird: RotorS (the '+' layout of the real vehicle) nominal, rotorpy the other end.
_HB_MASS = 0.68 + 4 * 0.009  # RotorS: body 0.68 kg and four rotors of 0.009 kg
_HB_D = 0.016 * 8.54858e-06  # RotorS: moment_constant [m] x motor_constant [N s^2]
_HB_TTW = _ttw(8.54858e-06, 838.0, _HB_MASS)
_HB_TTW_RP = _ttw(5.57e-06, 1500.0, 0.5)
_HB_IW = 0.009 * (0.1**2 + 0.015**2) / 12.0  # RotorS' rotor box (radius 0.1 x 0.015 m, 9 g) about z

# PX4 SIH quadrotor X: SIH's parameters; its thrust is linear in the command (T_MAX per rotor),
# so b and d follow rotorpy's mapping onto a rotor speed of 1000 rad/s at full command.
_SIH_WMAX = 1000.0
_SIH_B = 5.0 / _SIH_WMAX**2  # SIH_T_MAX / w_max^2
_SIH_D = 0.1 / _SIH_WMAX**2  # SIH_Q_MAX / w_max^2
_SIH_ARM = 0.2 * math.sqrt(2.0)  # SIH_L_ROLL = SIH_L_PITCH = 0.2 m is the lever l/sqrt(2) of an X frame
_SIH_ARM_RP = 0.17 * math.sqrt(2.0)  # rotorpy places the rotors at 0.17 (±1, ±1) m


VEHICLES: dict[str, Vehicle] = {
    v.name: v
    for v in (
        Vehicle(
            "bresciani2008",
            "the paper preset's vehicle (Bresciani 2008), '+' frame",
            "plus",
            {
                "mass": _p(1.0, "kg", _BRESCIANI + " (SPEC.md §10)"),
                "arm": _p(0.24, "m", _BRESCIANI),
                "ix": _p(8.1e-3, "kg m^2", _BRESCIANI),
                "iy": _p(8.1e-3, "kg m^2", _BRESCIANI),
                "iz": _p(14.2e-3, "kg m^2", _BRESCIANI),
                "iw": _p(104e-6, "kg m^2", _BRESCIANI),
                "b": _p(54.2e-6, "N s^2", _BRESCIANI),
                "d": _p(1.1e-6, "N m s^2", _BRESCIANI),
                "g": _G,
                "c1": _p(0.5, "1/s", "choice: 0.5, inside the paper's Appendix range c1 in [0, 1]", 0.0, 1.0),
                "k_rd": _p(0.0, "N s^2/m", "choice: 0 (rotor drag off, SPEC.md §2)"),
                "thrust_to_weight": _p(2.0, "-", "choice: 2 (SPEC.md §2)"),
                "tau_m": _p(0.0, "s", "choice: 0, no motor lag (SPEC.md §2)"),
                **_motor(),
            },
        ),
        Vehicle(
            "os4",
            "OS4 (Bouabdallah & Siegwart 2005), '+' frame",
            "plus",
            {
                "mass": _p(0.65, "kg", _OS4 + " (SPEC.md §10)"),
                "arm": _p(0.23, "m", _OS4),
                "ix": _p(7.5e-3, "kg m^2", _OS4),
                "iy": _p(7.5e-3, "kg m^2", _OS4),
                "iz": _p(1.3e-2, "kg m^2", _OS4),
                "iw": _p(6e-5, "kg m^2", _OS4),
                "b": _p(3.13e-5, "N s^2", _OS4),
                "d": _p(7.5e-7, "N m s^2", _OS4),
                "g": _G,
                "c1": _p(0.5, "1/s", "choice: the paper preset's 0.5 (no source for OS4)"),
                "k_rd": _p(0.0, "N s^2/m", "choice: 0 (rotor drag off, as the paper preset)"),
                "thrust_to_weight": _p(2.0, "-", "choice: 2, as the paper preset (no source for OS4)"),
                "tau_m": _p(0.0, "s", "choice: 0, as the paper preset (no source for OS4)"),
                **_motor(),
            },
        ),
        Vehicle(
            "crazyflie2",
            "Bitcraze Crazyflie 2.x, X frame",
            "x",
            {
                "mass": _p(0.03, "kg", f"{_ROTORPY_CF}; {_GPD_CF}: 0.027", 0.027, 0.03),
                "arm": _p(0.043, "m", f"{_ROTORPY_CF}; {_GPD_CF}: 0.0397", 0.0397, 0.043),
                "ix": _p(1.43e-5, "kg m^2", f"{_ROTORPY_CF}; {_GPD_CF}: 1.4e-5", 1.4e-5, 1.43e-5),
                "iy": _p(1.43e-5, "kg m^2", f"{_ROTORPY_CF}; {_GPD_CF}: 1.4e-5", 1.4e-5, 1.43e-5),
                "iz": _p(2.89e-5, "kg m^2", f"{_ROTORPY_CF}; {_GPD_CF}: 2.17e-5", 2.17e-5, 2.89e-5),
                "iw": _p(0.0, "kg m^2", "choice: 0 (neither source gives a rotor inertia)"),
                "b": _p(
                    2.3e-8,
                    "N s^2",
                    f"{_ROTORPY_CF} (14.5 g at 2500 rad/s); {_GPD_CF}: kf 3.16e-10 N/rpm^2",
                    2.3e-8,
                    _CF_B_GPD,
                ),
                "d": _p(7.8e-10, "N m s^2", f"{_ROTORPY_CF}; {_GPD_CF}: km 7.94e-12 N m/rpm^2", _CF_D_GPD, 7.8e-10),
                "g": _G,
                "c1": _p(0.0, "1/s", "choice: 0 (neither source models rotational damping)"),
                "k_rd": _p(1.02506e-6, "N s^2/m", f"{_ROTORPY_CF}: k_d (per rotor, times its speed)"),
                "thrust_to_weight": _p(
                    _CF_TTW,
                    "-",
                    f"{_ROTORPY_CF}: 4 b w_max^2/(m g) with w_max 2500 rad/s; {_GPD_CF}: thrust2weight 2.25",
                    _CF_TTW,
                    2.25,
                ),
                "tau_m": _p(0.072, "s", f"{_ROTORPY_CF}; {_GPD_CF}: none (0)", 0.0, 0.072),
                **_motor(
                    rotor_speed_min=_p(0.0, "rad/s", _ROTORPY_CF),
                    rotor_speed_max=_p(2500.0, "rad/s", _ROTORPY_CF),
                ),
                "k_z": _p(7.553e-7, "N s^2/m", _ROTORPY_CF + ": induced inflow (not modelled)"),
            },
            notes="Förster 2015 (System Identification of the Crazyflie 2.0, ETH) is what rotorpy cites; "
            "its thrust map is in PWM units and was not used directly. With its 72 ms motor lag the default "
            "adaptation rate diverges on the 40 s circle (full model, MIT-HOSM, at 19.5 s); the preset sets "
            "a ten times slower one.",
            controller={"adapt.gamma_p": 5e3, "adapt.gamma_d": 5e3},
        ),
        Vehicle(
            "hummingbird",
            "AscTec Hummingbird, '+' frame",
            "plus",
            {
                "mass": _p(
                    _HB_MASS, "kg", f"{_ROTORS_HB}: body 0.68 + 4 rotors 0.009; {_ROTORPY_HB}: 0.5", 0.5, _HB_MASS
                ),
                "arm": _p(0.17, "m", f"{_ROTORS_HB}; {_ROTORPY_HB}: 0.17 (X)"),
                "ix": _p(0.007, "kg m^2", f"{_ROTORS_HB}; {_ROTORPY_HB}: 3.65e-3", 3.65e-3, 0.007),
                "iy": _p(0.007, "kg m^2", f"{_ROTORS_HB}; {_ROTORPY_HB}: 3.68e-3", 3.68e-3, 0.007),
                "iz": _p(0.012, "kg m^2", f"{_ROTORS_HB}; {_ROTORPY_HB}: 7.03e-3", 7.03e-3, 0.012),
                "iw": _p(_HB_IW, "kg m^2", f"{_ROTORS_HB}: its rotor box (9 g, 0.1 x 0.015 m) about z, m(x^2+y^2)/12"),
                "b": _p(
                    8.54858e-6, "N s^2", f"{_ROTORS_HB}: motor_constant; {_ROTORPY_HB}: 5.57e-6", 5.57e-6, 8.54858e-6
                ),
                "d": _p(
                    _HB_D,
                    "N m s^2",
                    f"{_ROTORS_HB}: moment_constant x motor_constant; {_ROTORPY_HB}: 1.36e-7",
                    1.36e-7,
                    _HB_D,
                ),
                "g": _G,
                "c1": _p(0.0, "1/s", "choice: 0 (neither source models rotational damping)"),
                "k_rd": _p(
                    8.06428e-5,
                    "N s^2/m",
                    f"{_ROTORS_HB}: rotor_drag_coefficient; {_ROTORPY_HB}: k_d 1.19e-4",
                    8.06428e-5,
                    1.19e-4,
                ),
                "thrust_to_weight": _p(
                    _HB_TTW,
                    "-",
                    f"{_ROTORS_HB}: 4 b w_max^2/(m g), max_rot_velocity 838 rad/s; {_ROTORPY_HB}: 1500 rad/s",
                    _HB_TTW,
                    _HB_TTW_RP,
                ),
                "tau_m": _p(
                    0.0125, "s", f"{_ROTORS_HB}: time_constant_up (down: 0.025); {_ROTORPY_HB}: 0.005", 0.005, 0.025
                ),
                **_motor(
                    rotor_speed_min=_p(0.0, "rad/s", f"{_ROTORS_HB}; {_ROTORPY_HB}"),
                    rotor_speed_max=_p(838.0, "rad/s", f"{_ROTORS_HB}; {_ROTORPY_HB}: 1500", 838.0, 1500.0),
                ),
                "rotor_radius": _p(0.1, "m", f"{_ROTORS_HB}; {_ROTORPY_HB}"),
            },
            notes="RotorS models the real vehicle's '+' layout; rotorpy models it as an X frame with the same arm.",
        ),
        Vehicle(
            "px4_sih_quadx",
            "PX4 SIH quadrotor X (airframe 10040_sihsim_quadx, SIH defaults), X frame",
            "x",
            {
                "mass": _p(1.0, "kg", _SIH + ": SIH_MASS"),
                "arm": _p(
                    _SIH_ARM,
                    "m",
                    f"{_SIH}: SIH_L_ROLL = SIH_L_PITCH = 0.2 m lever, l = 0.2 sqrt(2); {_ROTORPY_SIH}: 0.17 lever",
                    _SIH_ARM_RP,
                    _SIH_ARM,
                ),
                "ix": _p(0.025, "kg m^2", _SIH + ": SIH_IXX"),
                "iy": _p(0.025, "kg m^2", _SIH + ": SIH_IYY"),
                "iz": _p(0.030, "kg m^2", _SIH + ": SIH_IZZ"),
                "iw": _p(0.0, "kg m^2", "choice: 0 (SIH has no rotor inertia)"),
                "b": _p(_SIH_B, "N s^2", f"{_SIH}: SIH_T_MAX 5 N over ({_ROTORPY_SIH}'s) 1000 rad/s squared"),
                "d": _p(_SIH_D, "N m s^2", f"{_SIH}: SIH_Q_MAX 0.1 N m over 1000 rad/s squared"),
                "g": _G,
                "c1": _p(
                    0.025 / 0.025,
                    "1/s",
                    f"{_SIH}: SIH_KDW 0.025 N m s / SIH_IXX (yaw: / SIH_IZZ = 0.833)",
                    0.025 / 0.030,
                    0.025 / 0.025,
                ),
                "k_rd": _NO_DRAG,
                "thrust_to_weight": _p(_ttw(_SIH_B, _SIH_WMAX, 1.0), "-", f"{_SIH}: 4 SIH_T_MAX / (SIH_MASS g)"),
                "tau_m": _p(0.05, "s", f"{_SIH}: SIH_T_TAU (SIH lags the thrust command, quadjax the rotor speed)"),
                "kdv": _p(1.0, "N s/m", f"{_SIH}: SIH_KDV, linear body drag (not modelled)"),
                **_motor(rotor_speed_max=_p(_SIH_WMAX, "rad/s", f"choice of {_ROTORPY_SIH} (SIH has no rotor speed)")),
            },
            notes=f"{_SIH_AIRFRAME} sets the control allocator's geometry (CA_ROTORn_PX/PY = ±1, KM ±0.05), "
            "not the simulated vehicle's.",
        ),
    )
}


def vehicle_quad(name: str, key: str = "vehicle") -> Quad:
    """The nominal ``Quad`` of preset ``name`` (one ``ConfigError`` listing the valid names)."""
    if not isinstance(name, str) or name not in VEHICLES:
        raise ConfigError(key, name if isinstance(name, (str, int, float)) else repr(name), _valid())
    return VEHICLES[name].quad()


def _valid() -> str:
    return "must be a vehicle preset, one of " + ", ".join(map(repr, VEHICLES)) + " (or a Quad object in Python)"


def published_ranges(name: str) -> dict[str, tuple[float, float]]:
    """``Quad`` field -> published ``(low, high)`` of preset ``name``."""
    vehicle_quad(name)
    return VEHICLES[name].ranges()


def vehicle_names(vehicles) -> tuple[str, ...]:
    """``()`` for None (the base config's vehicle), else the distinct preset names, each
    checked (one ``ConfigError`` line listing the valid ones)."""
    if vehicles is None:
        return ()
    if isinstance(vehicles, str):
        vehicles = [vehicles]
    allowed = "must name vehicle presets, one of " + ", ".join(map(repr, VEHICLES)) + " (at least one, each once)"
    if not isinstance(vehicles, Sequence) or not vehicles or not all(isinstance(v, str) for v in vehicles):
        raise ConfigError("vehicles", vehicles if isinstance(vehicles, list | tuple) else repr(vehicles), allowed)
    out = tuple(vehicles)
    if len(set(out)) != len(out):
        raise ConfigError("vehicles", list(out), allowed)
    for v in out:
        if v not in VEHICLES:
            raise ConfigError("vehicles", v, allowed)
        vehicle_quad(v, key="vehicles")
    return out
