"""Disturbances and sensor noise: pytrees whose numbers can be swept.

A disturbance is called as ``dist(t) -> (force (3,) world [N], torque (3,) body [N m])``;
``NoDisturbance`` (the default) is skipped when the program is built, so it costs
nothing.  Random ones carry a PRNG ``key`` leaf (integer; never cast to float) and are
pure functions of ``t``: the same key gives the same signal.

In the reduced model a torque enters as ``τ / I`` per axis (rad/s²) and a force as
``f / m`` in x and y (the z component is ignored: altitude is not simulated).

A disturbance says when it can act: ``active_window() -> (start, end)`` in seconds
(``end`` may be ``inf``), or ``None`` when its numbers make it vanish identically.  It is
read on concrete numbers by ``quadjax.config.advice`` (a disturbance outside the run's window
changes nothing); reading a traced number raises a JAX type error, and the window is then
unknown.  A disturbance without the method has an unknown window.  Every class registers
itself (``@register("disturbance")``, ``@register("noise")``).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from ._fields import Leaf, key_leaf, leaf, pytree_dataclass, static
from ._registry import register

__all__ = [
    "NoDisturbance",
    "ConstantDisturbance",
    "StepDisturbance",
    "SinusoidDisturbance",
    "GustDisturbance",
    "Turbulence",
    "NoNoise",
    "SensorNoise",
    "turbulence_psd",
]


@register("disturbance")
@pytree_dataclass
class NoDisturbance:
    """No disturbance (the default; compiled away)."""

    name = "none"

    def __call__(self, t):
        return None

    def active_window(self) -> None:
        """Never acts."""
        return None


@pytree_dataclass
class _ForceTorque:
    """A force (world) and a torque (body) scaled by a scalar time profile ``shape(t)``."""

    force: Leaf = leaf(0.0, "force, world x, y, z (times the profile)", "N", shape=(3,))
    torque: Leaf = leaf(0.0, "torque, body x, y, z (times the profile)", "N m", shape=(3,))

    def __call__(self, t):
        s = self.shape(t)
        return s * self.force, s * self.torque


@register("disturbance")
@pytree_dataclass
class ConstantDisturbance(_ForceTorque):
    """A constant force (world) and torque (body)."""

    name = "constant"

    def shape(self, t):
        return 1.0 + 0.0 * t

    def active_window(self) -> tuple[float, float]:
        """Acts throughout."""
        return (0.0, math.inf)


@register("disturbance")
@pytree_dataclass
class StepDisturbance(_ForceTorque):
    """Force and torque switched on at ``start``."""

    name = "step"
    start: Leaf = leaf(5.0, "switch-on time", "s", check="nonneg")

    def shape(self, t):
        return (t >= self.start).astype(jnp.result_type(t))

    def active_window(self) -> tuple[float, float]:
        """From ``start`` on."""
        return (float(self.start), math.inf)


@register("disturbance")
@pytree_dataclass
class SinusoidDisturbance(_ForceTorque):
    """``amplitude · sin(2π f t + phase)`` on force and torque (``force``, ``torque`` are
    the amplitudes)."""

    name = "sinusoid"
    frequency: Leaf = leaf(0.5, "frequency f", "Hz", check="nonneg")
    phase: Leaf = leaf(0.0, "phase", "rad")

    def shape(self, t):
        return jnp.sin(2 * math.pi * self.frequency * t + self.phase)

    def active_window(self) -> tuple[float, float] | None:
        """Throughout; ``None`` when ``f = 0`` and ``sin(phase) = 0`` (the profile is
        identically zero).  Traced numbers: throughout (it may act)."""
        try:
            f, ph = float(self.frequency), float(self.phase)
        except jax.errors.JAXTypeError:
            return (0.0, math.inf)
        return None if f == 0 and math.sin(ph) == 0 else (0.0, math.inf)


@register("disturbance")
@pytree_dataclass
class GustDisturbance(_ForceTorque):
    """A (1 − cos) gust: ``peak · (1 − cos(2π (t − start)/duration)) / 2`` on
    ``[start, start + duration]``, zero elsewhere (``force``, ``torque`` are the peaks)."""

    name = "gust"
    force: Leaf = leaf((1.0, 0.0, 0.0), "peak force, world x, y, z", "N", shape=(3,))
    start: Leaf = leaf(10.0, "gust start", "s", check="nonneg")
    duration: Leaf = leaf(2.0, "gust length", "s", check="positive")

    def shape(self, t):
        tau = (t - self.start) / self.duration
        inside = ((tau >= 0) & (tau <= 1)).astype(jnp.result_type(t))
        return inside * 0.5 * (1 - jnp.cos(2 * math.pi * tau))

    def active_window(self) -> tuple[float, float]:
        """``[start, start + duration]``."""
        start = float(self.start)
        return (start, start + float(self.duration))


def turbulence_psd(f, sigma, tau):
    """One-sided design PSD of each turbulence channel: a first-order (Dryden-like)
    spectrum ``4 τ σ² / (1 + (2π f τ)²)`` [unit²/Hz]; its integral over ``f ≥ 0`` is σ²."""
    return 4 * tau * sigma**2 / (1 + (2 * math.pi * f * tau) ** 2)


def spectral_sum(phases, std, time_constant, f_max, modes: int, t):
    """Shinozuka's spectral representation at ``t``: per channel ``c``, ``Σ_j a_cj
    cos(2π f_j t + φ_cj)`` with ``f_j = (j + ½) f_max / modes`` and ``a_cj = sqrt(2
    S_c(f_j) Δf)`` for the first-order spectrum ``S_c`` of ``turbulence_psd`` with standard
    deviation ``std[c]`` (``phases``: (channels, modes) in [0, 2π))."""
    dtype = jnp.result_type(t)
    df = f_max / modes
    f = (jnp.arange(modes, dtype=dtype) + 0.5) * df
    amp = jnp.sqrt(2 * turbulence_psd(f[None, :], std[:, None], time_constant) * df)
    return jnp.sum(amp * jnp.cos(2 * math.pi * f[None, :] * t + phases.astype(dtype)), axis=1)


@register("disturbance")
@pytree_dataclass
class Turbulence:
    """Seeded band-limited random turbulence on force and torque.

    Each of the six channels is a sum of ``modes`` sinusoids at ``f_j = (j + ½) f_max /
    modes`` with random phases (Shinozuka's spectral representation) and amplitudes
    ``sqrt(2 S(f_j) Δf)`` for the first-order spectrum ``S`` of ``turbulence_psd``: a
    stationary Gaussian-like process whose power spectrum is the design one up to
    ``f_max``.  A pure function of ``t`` and ``key``: no state in the scan.
    """

    name = "turbulence"

    force_std: Leaf = leaf((0.3, 0.3, 0.0), "force standard deviation per world axis", "N", shape=(3,), check="nonneg")
    torque_std: Leaf = leaf(0.0, "torque standard deviation per body axis", "N m", shape=(3,), check="nonneg")
    time_constant: Leaf = leaf(0.5, "correlation time τ of the spectrum", "s", check="positive")
    f_max: Leaf = leaf(5.0, "highest represented frequency", "Hz", check="positive")
    modes: int = static(128, "number of sinusoids per channel", check="ge1", maximum=65536)
    key: Leaf = key_leaf(0)

    def _phases(self):
        k = jax.random.wrap_key_data(jnp.asarray(self.key, dtype=jnp.uint32))
        return jax.random.uniform(k, (6, self.modes), minval=0.0, maxval=2 * math.pi)

    def __call__(self, t):
        sig = jnp.concatenate([self.force_std, self.torque_std])
        x = spectral_sum(self._phases(), sig, self.time_constant, self.f_max, self.modes, t)
        return x[:3], x[3:]

    def active_window(self) -> tuple[float, float]:
        """Acts throughout."""
        return (0.0, math.inf)

    def pruned(self):
        """``self``, or a ``PrunedTurbulence`` computing only the channels whose standard
        deviation is not a concrete zero (for every member of a batch).  A zero channel is
        a sum of ``0 · cos(...)`` terms, i.e. zero: the others get the same numbers, and
        the zero ones are not computed.  A traced ``force_std`` (``torque_std``), or one of
        another shape than ``(..., 3)``: its three channels are computed.  At least two
        channels are computed when any is (XLA compiles the sum over one channel's modes
        otherwise, which rounds differently)."""
        live: list[int] = []
        for first, x in ((0, self.force_std), (3, self.torque_std)):
            try:
                a = np.asarray(x, dtype=np.float64)
            except (TypeError, ValueError, jax.errors.JAXTypeError):  # traced: every channel may act
                a = None
            if a is not None and a.ndim == 0:
                on = np.full(3, bool(a != 0))
            elif a is not None and a.shape[-1] == 3:
                on = np.any(a.reshape(-1, 3) != 0, axis=0)
            else:
                on = np.ones(3, bool)
            live += [first + int(i) for i in np.flatnonzero(on)]
        if len(live) == 1:  # one channel's sum compiles to other bits: compute a zero one beside it
            live = sorted([*live, next(i for i in range(6) if i not in live)])
        return self if len(live) == 6 else PrunedTurbulence(self, tuple(live))


@pytree_dataclass
class PrunedTurbulence:
    """A ``Turbulence`` of which only the channels ``live`` (0-2 force, 3-5 torque) are
    computed; the others are zero (``Turbulence.pruned``).  Not a config choice: what
    ``core._simulate.run`` runs in its place."""

    name = "turbulence"

    turbulence: Turbulence
    live: tuple = static((), "the channels computed")

    def __call__(self, t):
        tb, idx = self.turbulence, np.asarray(self.live, dtype=np.int64)
        sig = jnp.concatenate([tb.force_std, tb.torque_std])
        dtype = jnp.result_type(t)
        x = jnp.zeros(6, dtype)
        if idx.size:
            part = spectral_sum(tb._phases()[idx], sig[idx], tb.time_constant, tb.f_max, tb.modes, t)
            x = x.at[idx].set(part)
        return x[:3], x[3:]

    def active_window(self) -> tuple[float, float]:
        """Acts throughout."""
        return (0.0, math.inf)


@register("noise")
@pytree_dataclass
class NoNoise:
    """Perfect sensors (the default; compiled away)."""

    name = "none"

    def measure(self, k, pos, vel, ang, rate):
        return pos, vel, ang, rate


@register("noise")
@pytree_dataclass
class SensorNoise:
    """Seeded white Gaussian noise on the measured angles, rates and position.

    Sample ``k`` is ``N(0, std²)`` drawn from ``fold_in(key, k)``: a pure function of the
    step index, the same for the same key.  The controller and planner see the noisy
    values; the metrics use the true ones.
    """

    angle_std: Leaf = leaf(0.0, "angle noise", "rad", shape=(3,), check="nonneg")
    rate_std: Leaf = leaf(0.0, "body-rate noise", "rad/s", shape=(3,), check="nonneg")
    position_std: Leaf = leaf(0.0, "position noise", "m", shape=(3,), check="nonneg")
    velocity_std: Leaf = leaf(0.0, "velocity noise", "m/s", shape=(3,), check="nonneg")
    name = "gaussian"
    key: Leaf = key_leaf(1)

    def measure(self, k, pos, vel, ang, rate):
        """What the controller sees: the true values plus sample ``k`` of the noise."""
        n_ang, n_rate, n_pos, n_vel = self.sample(k, pos.dtype)
        return pos + n_pos, vel + n_vel, ang + n_ang, rate + n_rate

    def sample(self, k, dtype):
        kk = jax.random.fold_in(jax.random.wrap_key_data(jnp.asarray(self.key, dtype=jnp.uint32)), k)
        z = jax.random.normal(kk, (4, 3), dtype=dtype)
        return (
            z[0] * self.angle_std,
            z[1] * self.rate_std,
            z[2] * self.position_std,
            z[3] * self.velocity_std,
        )
