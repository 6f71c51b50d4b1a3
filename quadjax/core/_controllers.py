"""Controllers: the top of the control step (``docs/model.md``, the loop).

A controller turns what the vehicle measures and where it should be into a command for
everything downstream (mixer, saturation, plant).  It is a record in the ``controller``
family (``cfg.controller``) with the protocol::

    init(cfg, zeros) -> state                       # its own state (any pytree)
    update(cfg, state, obs, ref, k, dt) -> (Command, state, ControlInfo)

``obs`` is the measured ``Observation`` (sensor noise applied), ``ref`` the desired
``TrajectoryPoint`` at ``t_k = k dt``.  A controller is designed with the nominal vehicle
``cfg.quad``; its numbers are its own leaves (``controller.*`` keys), except the paper's,
whose numbers keep their sections (``planner``, ``reference``, ``adapt``, ``mechanism``,
``smoothing``).

``AdaptivePD`` is the paper's controller (Fig. 3): the trajectory planner (Eqs 8–12), the
adaptive PD attitude law (Eq 13), the adjustment mechanism (Eqs 20–29: a variant inside
it, ``cfg.mechanism``), the MIT sensitivity filter and gain update (Eqs 16–21) and the
reference model (Eq 15).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax

from ._adaptive import AdaptiveState, adaptive_init, pd_law, sliding_variable, update_gains
from ._fields import pytree_dataclass
from ._planner import PlannerState, plan, planner_init
from ._reference import ReferenceState, reference_init, reference_step
from ._registry import register
from ._vehicle import c2

__all__ = ["Observation", "Command", "ControlInfo", "AdaptivePD", "AdaptivePDState", "info"]


class Observation(NamedTuple):
    """What the controller sees at ``t_k`` (measured: sensor noise applied)."""

    pos: jax.Array  # (3,) world position [m] (the reduced model reports z = z_d)
    vel: jax.Array  # (3,) world velocity [m/s]
    ang: jax.Array  # (3,) Euler angles roll, pitch, yaw [rad]
    rate: jax.Array  # (3,) the model's rates (full: body rates; reduced: Euler rates) [rad/s]
    angle_rates: jax.Array  # (3,) Euler-angle rates Θ̇ (the model's ``angle_rates``) [rad/s]


class Command(NamedTuple):
    """What the controller asks of the vehicle."""

    accel: jax.Array  # (3,) normalised angular-acceleration input a = C2 u (nominal C2) [rad/s²]
    # () collective thrust [N] for the full model's mixer; None: the model's own altitude loop
    # makes it (the paper's controller is an attitude controller). The reduced model has no
    # altitude and ignores it.
    thrust: Any = None


class ControlInfo(NamedTuple):
    """What the controller shows (logged in ``Record``, used by the metrics)."""

    angles_command: jax.Array  # (3,) Θc [rad]
    angles_reference: jax.Array  # (3,) the attitude it tracks, Θmc (= Θc without a reference model) [rad]
    kp: jax.Array  # (3,) its proportional gain, logged [paper units]
    kd: jax.Array  # (3,) its derivative gain, logged [paper units]
    sigma: jax.Array  # (3,) its sliding variable (zeros if none) [rad/s]
    gains: Any  # (κp, κd) of the next step, normalised (C2 k), for the gain-runaway check; None: no check


def info(angles_command, angles_reference=None, kp=None, kd=None, sigma=None, gains=None) -> ControlInfo:
    """A ``ControlInfo`` with zeros (and ``Θmc = Θc``) where a controller has nothing to show."""
    z = angles_command * 0.0
    return ControlInfo(
        angles_command,
        angles_command if angles_reference is None else angles_reference,
        z if kp is None else kp,
        z if kd is None else kd,
        z if sigma is None else sigma,
        gains,
    )


class AdaptivePDState(NamedTuple):
    planner: PlannerState  # previous command (for Θ̇c)
    reference: ReferenceState  # reference-model output Θmc, Θ̇mc
    adaptive: AdaptiveState  # sensitivity filter ξ, ξ̇ and the gains κp, κd
    mechanism: Any  # the mechanism's own state (differentiator, integrator)


@pytree_dataclass
class AdaptivePD:
    """The paper's adaptive PD/MRAC attitude controller with its planner and reference
    model (Fig. 3); its mechanism (``cfg.mechanism``) adjusts the two gains per axis."""

    name = "adaptive_pd"
    label = "adaptive PD (MRAC)"
    #: the config sections whose numbers are this controller's
    sections = ("planner", "reference", "adapt", "mechanism", "smoothing")

    def init(self, cfg, zeros) -> AdaptivePDState:
        return AdaptivePDState(
            planner_init(zeros),
            reference_init(cfg.init.angles, zeros),
            adaptive_init(cfg.adapt, cfg.reference, cfg.quad.c1, zeros),
            cfg.mechanism.init(zeros),
        )

    def update(self, cfg, s: AdaptivePDState, obs: Observation, tp, k, dt):
        (theta_c, dtheta_c), planner = plan(cfg.planner, s.planner, tp, obs.pos, obs.vel, cfg.quad.g, k, dt)
        a = pd_law(s.adaptive, theta_c, dtheta_c, obs.ang, obs.angle_rates)
        C2 = c2(cfg.quad)
        sigma, e_m = sliding_variable(cfg.adapt, s.reference.theta_mc, s.reference.dtheta_mc, obs.ang, obs.rate)
        (s_p, s_d), mechanism = cfg.mechanism.update(s.mechanism, sigma, e_m, dt, cfg.smoothing)
        r = cfg.adapt.regressor(obs.ang, s.reference.theta_mc, theta_c)
        adaptive = update_gains(cfg.adapt, cfg.reference, s.adaptive, r, s_p, s_d, dt)
        reference = reference_step(cfg.reference, s.reference, theta_c, dt)
        shown = ControlInfo(
            theta_c,
            s.reference.theta_mc,
            s.adaptive.kappa_p / C2,
            s.adaptive.kappa_d / C2,
            sigma,
            (adaptive.kappa_p, adaptive.kappa_d),
        )
        return Command(a), AdaptivePDState(planner, reference, adaptive, mechanism), shown


register("controller", AdaptivePD)
