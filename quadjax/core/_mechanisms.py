"""The four adjustment mechanisms (paper Eqs 20–29): what multiplies the MIT regressors.

Every mechanism is a record that carries its own numbers and follows one protocol::

    init(zeros) -> state
    update(state, sigma, e, dt, smoothing) -> ((s_p, s_d), new_state)

and the gains move as ``κ̇p = −γp ξ s_p``, ``κ̇d = −γd ξ̇ s_d`` (``_adaptive``).  Class
attributes ``name`` (the config name), ``label`` and ``color`` (tables and figures) make
a class ready for the registry: a new mechanism is one class with
``@register("mechanism")`` (or a ``quadjax.register("mechanism", cls)`` call).

The other facts about a mechanism live on its class too, all optional:

* ``aliases``: short names for ``tune --params`` (``{"beta": ("mechanism.beta_p",
  "mechanism.beta_v")}``), next to the controller's own (``gamma``, ``zeta``, ...);
* ``check(cfg, key)``: cross-field rules on concrete values, raising ``ConfigError``
  (``quadjax.config.validate`` calls it with ``key = "mechanism"``);
* ``ignores()``: keys it never reads, with the reason (``quadjax.config._advice``);
* ``products()``: groups of keys that act only through a product, so that tuning,
  sweeping or analysing all of them cannot tell them apart (``quadjax.config._advice``).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._differentiator import Levant1, Levant1State, Levant2, Levant2State, hosm_bracket
from ._errors import ConfigError
from ._fields import Leaf, child, leaf, pytree_dataclass, static
from ._registry import register

__all__ = ["MIT", "MITSM", "MITTwisting", "MITHOSM", "TwistingState"]


@register("mechanism")
@pytree_dataclass
class MIT:
    """a1, Eqs 20–21: the plain MIT rule, ``s_p = s_d = e``."""

    name = "mit"
    label = "MIT"
    color = "tab:blue"

    def init(self, zeros):
        return ()

    def update(self, state, sigma, e, dt, smoothing):
        return (e, e), state

    def ignores(self) -> dict[str, str]:
        """Keys this mechanism never reads, with the reason (``quadjax.config._advice``)."""
        return {"adapt.k_theta": "it never uses the sliding variable σ, s = e"}


@register("mechanism")
@pytree_dataclass
class MITSM:
    """a2, Eqs 22–23: MIT with first-order sliding mode, ``s_p = βp sign σ``, ``s_d = βv sign σ``."""

    name = "mit_sm"
    label = "MIT-SM"
    color = "tab:orange"
    aliases = {"beta": ("mechanism.beta_p", "mechanism.beta_v")}
    beta_p: Leaf = leaf(0.005, "βp (plays the role of e in the MIT rule)", "rad", shape=(3,), check="positive")
    beta_v: Leaf = leaf(0.005, "βv", "rad", shape=(3,), check="positive")

    def init(self, zeros):
        return ()

    def update(self, state, sigma, e, dt, smoothing):
        sg = smoothing.sign(sigma)
        return (self.beta_p * sg, self.beta_v * sg), state

    def products(self) -> tuple[tuple[tuple[str, ...], tuple[str, ...]], ...]:
        """Key groups ``(A, B)`` that act only through a product: ``κ̇p = −γp ξ βp sign σ``
        and ``κ̇d = −γd ξ̇ βv sign σ`` (Eqs 22–23), so scaling ``A`` by ``c`` and ``B`` by
        ``1/c`` changes nothing (``quadjax.config._advice``)."""
        return ((("adapt.gamma_p",), ("mechanism.beta_p",)), (("adapt.gamma_d",), ("mechanism.beta_v",)))


class TwistingState(NamedTuple):
    diff: Levant1State  # differentiator estimates of σ and σ̇
    delta_x: jax.Array  # (3,) the bounded integrator δx of Eq 27


@register("mechanism")
@pytree_dataclass
class MITTwisting:
    """a3, Eqs 24–27: MIT with twisting, ``s_p = s_d = δ`` on the differentiator's estimates.

    ``form = "paper"`` (Eq 27): ``δ = βx sign x0 + δx`` with ``δ̇x = −δ`` if ``|x0| > Sx``,
    else ``αx sign x0``.  ``form = "classic"``: ``δ = r1 sign x0 + r2 sign x1``.
    """

    name = "mit_twisting"
    label = "MIT-Twisting"
    color = "tab:green"
    aliases = {
        "beta": ("mechanism.beta_x",),
        "alpha": ("mechanism.alpha_x",),
        "lambda": ("mechanism.diff.lambda0", "mechanism.diff.lambda1"),
    }
    form: str = static(
        "paper",
        "'paper': δ = βx sign σ + δx with the bounded integrator of Eq 27; 'classic': δ = r1 sign σ + r2 sign σ̇",
        choices=("paper", "classic"),
    )
    beta_x: Leaf = leaf(0.005, "βx", "rad", shape=(3,), check="positive")
    alpha_x: Leaf = leaf(0.01, "αx (integrator rate inside |σ| ≤ Sx)", "rad/s", shape=(3,), check="positive")
    s_x: Leaf = leaf(0.1, "Sx (integrator boundary on |σ|)", "rad/s", shape=(3,), check="positive")
    r1: Leaf = leaf(0.005, "r1 (classic form, r1 > r2 > 0)", "rad", shape=(3,), check="positive")
    r2: Leaf = leaf(0.0025, "r2 (classic form)", "rad", shape=(3,), check="positive")
    diff: Any = child(Levant1, "first-order Levant differentiator of σ (Eq 24)")

    def init(self, zeros):
        return TwistingState(self.diff.init(zeros), zeros)

    def check(self, cfg, key: str) -> None:
        """Cross-field rule (``quadjax.config.validate``): classic twisting needs ``r1 > r2`` on
        every axis (concrete values; a traced one raises a JAX type error, and is skipped)."""
        if self.form == "classic":
            r1, r2 = np.asarray(self.r1), np.asarray(self.r2)
            if not np.all(r1 > r2):
                raise ConfigError(f"{key}.r1", r1.tolist(), "classic twisting needs r1 > r2 > 0 on every axis")

    def ignores(self) -> dict[str, str]:
        """Keys the chosen ``form`` never reads, with the reason (``quadjax.config._advice``)."""
        if self.form == "classic":
            return {f"mechanism.{f}": "the classic form uses r1, r2 only" for f in ("beta_x", "alpha_x", "s_x")}
        return {f"mechanism.{f}": "the paper form (Eq 27) uses beta_x, alpha_x, s_x only" for f in ("r1", "r2")}

    def products(self) -> tuple[tuple[tuple[str, ...], tuple[str, ...]], ...]:
        """Key groups ``(A, B)`` that act only through a product: both gain updates
        multiply ``δ`` (``s_p = s_d = δ``, Eq 24) and ``δ`` is homogeneous of degree 1 in
        ``(βx, αx)`` (Eq 27; ``(r1, r2)`` in the classic form), so scaling
        ``(γp, γd)`` by ``c`` and those by ``1/c`` changes nothing (``quadjax.config._advice``)."""
        own = ("mechanism.r1", "mechanism.r2") if self.form == "classic" else ("mechanism.beta_x", "mechanism.alpha_x")
        return ((("adapt.gamma_p", "adapt.gamma_d"), own),)

    def update(self, state, sigma, e, dt, smoothing):
        x0, x1 = state.diff
        sg = smoothing.sign(x0)
        if self.form == "paper":  # static: resolved when the program is built
            delta = self.beta_x * sg + state.delta_x
            outside = smoothing.abs(x0) > self.s_x
            ddx = jnp.where(outside, -delta, self.alpha_x * sg)
            delta_x = state.delta_x + dt * ddx
        else:
            delta = self.r1 * sg + self.r2 * smoothing.sign(x1)
            delta_x = state.delta_x
        diff = self.diff.step(state.diff, sigma, dt, smoothing)
        return (delta, delta), TwistingState(diff, delta_x)


@register("mechanism")
@pytree_dataclass
class MITHOSM:
    """a4, Eqs 28–29: MIT with high-order sliding mode, ``s_p = αp H``, ``s_d = αv H``.

    ``form = "nested"`` uses ``sign(H)`` instead of ``H`` (Levant's nested 3-sliding
    controller).
    """

    name = "mit_hosm"
    label = "MIT-HOSM"
    color = "tab:red"
    aliases = {
        "alpha": ("mechanism.alpha_p", "mechanism.alpha_v"),
        "lambda": ("mechanism.diff.lambda0", "mechanism.diff.lambda1", "mechanism.diff.lambda2"),
    }
    form: str = static(
        "paper",
        "'paper': s = α H; 'nested': s = α sign(H) (Levant's 3-sliding controller)",
        choices=("paper", "nested"),
    )
    alpha_p: Leaf = leaf(0.005, "αp (H is in rad/s^3)", "s^3", shape=(3,), check="positive")
    alpha_v: Leaf = leaf(0.005, "αv", "s^3", shape=(3,), check="positive")
    diff: Any = child(Levant2, "second-order Levant differentiator of σ (Eq 28)")

    def init(self, zeros) -> Levant2State:
        return self.diff.init(zeros)

    def update(self, state, sigma, e, dt, smoothing):
        h = hosm_bracket(state.x0, state.x1, state.x2, smoothing)
        if self.form == "nested":  # static
            h = smoothing.sign(h)
        return (self.alpha_p * h, self.alpha_v * h), self.diff.step(state, sigma, dt, smoothing)

    def products(self) -> tuple[tuple[tuple[str, ...], tuple[str, ...]], ...]:
        """Key groups ``(A, B)`` that act only through a product: ``κ̇p = −γp ξ αp H`` and
        ``κ̇d = −γd ξ̇ αv H`` (Eqs 28–29; ``H`` does not depend on α), so scaling ``A`` by
        ``c`` and ``B`` by ``1/c`` changes nothing (``quadjax.config._advice``)."""
        return ((("adapt.gamma_p",), ("mechanism.alpha_p",)), (("adapt.gamma_d",), ("mechanism.alpha_v",)))
