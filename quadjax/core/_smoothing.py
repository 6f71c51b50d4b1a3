"""Smoothing of the switching laws: ``Exact()`` or ``Smooth(eps)`` (one concept, one place).

Every sliding-mode law is built from ``sign(x)`` and ``|x|^p``.  ``Exact()`` uses them as
they are (with gradient-safe powers, see ``_math``); ``Smooth(eps)`` replaces

.. math::
    \\operatorname{sign}(x) \\to \\tanh(x/\\varepsilon), \\qquad
    |x| \\to \\sqrt{x^2 + \\varepsilon^2}

where ``eps > 0`` (a traced leaf, so it can be annealed without recompiling; ``eps = 0``
at run time falls back to the exact law).  See ``docs/model.md`` (smoothing).
"""

from __future__ import annotations

from ._fields import Leaf, leaf, pytree_dataclass
from ._math import sabs, signed_pow, ssign
from ._registry import register

__all__ = ["Exact", "Smooth"]


@register("smoothing")
@pytree_dataclass
class Exact:
    """The exact switching laws (the default, and the fast path)."""

    name = "exact"

    def sign(self, x):
        return ssign(x, None)

    def abs(self, x):
        return sabs(x, None)

    def signed_pow(self, x, p: float):
        """Levant's ``⌈x⌋^p = |x|^p sign x``."""
        return signed_pow(x, p, None)


@register("smoothing")
@pytree_dataclass
class Smooth:
    """Smooth surrogates ``tanh(x/ε)`` and ``sqrt(x² + ε²)`` (for gradients)."""

    name = "smooth"
    eps: Leaf = leaf(1e-3, "ε of the smooth sign/abs surrogates (0 at run time: exact)", "-", check="nonneg")

    def sign(self, x):
        return ssign(x, self.eps)

    def abs(self, x):
        return sabs(x, self.eps)

    def signed_pow(self, x, p: float):
        return signed_pow(x, p, self.eps)
