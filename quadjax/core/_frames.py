"""Rotor layouts as data: where the four rotors sit and which way each spins (``docs/vehicles.md``).

A layout is a ``Frame``: per rotor, its position ``(x̂_i, ŷ_i)`` in the body frame (x forward,
y left, z up) in units of the arm length ``l`` (the rotor sits at ``l (x̂_i, ŷ_i)``), and its
spin ``s_i = +1`` when it turns counter-clockwise seen from above (angular momentum along +z),
``−1`` otherwise.  Thrust ``b w_i²`` acts along +z; the drag torque of a rotor on the body is
``−s_i d w_i²`` about z.  So, with squared speeds ``w_i²``::

    T  = b Σ w_i²
    τx = l b Σ ŷ_i w_i²
    τy = −l b Σ x̂_i w_i²
    τz = −d Σ s_i w_i²

and the rotors' angular momentum about z is ``Iw Σ s_i w_i = Iw Ω_r``.  In the units the
paper's inputs use (``S = T/b``, ``τ̃x = τx/(l b)``, ``τ̃y = τy/(l b)``, ``τ̃z = τz/d``) the
**allocation matrix** ``A`` has the rows ``1``, ``ŷ``, ``−x̂``, ``−s``.  The layout must be able to
produce thrust and the three torques independently: ``A`` invertible.

The **mixer** is ``A⁻¹``.  Its torque columns are rescaled so that each has an L1 norm of 1:
the paper-unit input ``u_k`` is the summed change of squared rotor speeds it asks for (for the
'+' layout exactly the paper's ``u_φ = w4² − w2²``, ``u_θ = w3² − w1²``,
``u_ψ = w2² + w4² − w1² − w3²``).  The rescaling factor is the layout's **effectiveness**
``e_k`` (torque per unit ``u_k``, in units of ``l b`` or ``d``): ``C2 = (e_φ l b/Ix,
e_θ l b/Iy, e_ψ d/Iz)``.  For '+' every ``e_k = 1``; for X, ``e_φ = e_θ = 1/√2`` (each of the
four rotors acts with the lever ``l/√2``) and ``e_ψ = 1``.

The sums are built before tracing from the layout's coefficients, skipping zeros and writing
``±1`` as an addition or a subtraction, in an order that reproduces the '+' formulas of the
paper bit for bit.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from ._errors import ConfigError

__all__ = ["Frame", "PLUS", "X", "FRAMES", "register_frame", "frame_of", "allocation", "mixer", "effectiveness"]


def _allocation(rotors) -> np.ndarray:
    r = np.asarray(rotors, dtype=np.float64)
    return np.stack([np.ones(4), r[:, 1], -r[:, 0], -r[:, 2]])


@dataclasses.dataclass(frozen=True)
class Frame:
    """A rotor layout (static: hashable, compared by value).

    Attributes:
      name: what ``quad.frame`` calls it.
      rotors: four ``(x̂, ŷ, s)``: position in units of the arm length (body x forward, y
        left) and spin (+1 counter-clockwise seen from above).
    """

    name: str
    rotors: tuple[tuple[float, float, int], ...]

    def __post_init__(self):
        if len(self.rotors) != 4 or any(len(r) != 3 for r in self.rotors):
            raise ConfigError("quad.frame", self.name, "a layout has four rotors, each (x, y, spin)")
        if any(r[2] not in (1, -1) for r in self.rotors):
            raise ConfigError("quad.frame", self.name, "each rotor's spin is +1 or -1")
        if not all(math.isfinite(c) for r in self.rotors for c in r[:2]):
            raise ConfigError("quad.frame", self.name, "rotor positions must be finite numbers")
        a = _allocation(self.rotors)
        if np.linalg.matrix_rank(a, tol=1e-9) < 4:
            raise ConfigError(
                "quad.frame",
                self.name,
                "this rotor layout cannot produce thrust, roll, pitch and yaw torque independently "
                "(its allocation matrix is singular)",
            )


_H = math.sqrt(0.5)

#: The paper's '+' layout: rotor 1 front (+x), 2 right (−y), 3 back (−x), 4 left (+y);
#: rotors 1 and 3 spin counter-clockwise seen from above, 2 and 4 clockwise.
PLUS = Frame("plus", ((1.0, 0.0, 1), (0.0, -1.0, -1), (-1.0, 0.0, 1), (0.0, 1.0, -1)))
#: The X layout, the '+' turned by −45°: rotor 1 front-right, 2 back-right, 3 back-left,
#: 4 front-left (clockwise seen from above, as on a Crazyflie); 1 and 3 counter-clockwise.
X = Frame("x", ((_H, -_H, 1), (-_H, -_H, -1), (-_H, _H, 1), (_H, _H, -1)))

#: Layout name -> ``Frame`` (what ``quad.frame`` accepts).
FRAMES: dict[str, Frame] = {"plus": PLUS, "x": X}


def register_frame(frame: Frame) -> Frame:
    """Make ``frame`` available as ``quad.frame = frame.name`` (checked when it was built)."""
    if not isinstance(frame, Frame):
        raise ConfigError("quad.frame", repr(frame), "must be a Frame")
    FRAMES[frame.name] = frame
    return frame


def frame_of(name: str) -> Frame:
    """The registered layout ``name`` (``ConfigError`` listing the valid names otherwise)."""
    if not isinstance(name, str) or name not in FRAMES:
        raise ConfigError("quad.frame", name, "must be one of " + ", ".join(map(repr, FRAMES)))
    return FRAMES[name]


def allocation(frame: Frame) -> np.ndarray:
    """(4, 4) ``A``: ``(S, τ̃x, τ̃y, τ̃z) = A w²`` (``S = T/b``, ``τ̃ = τ/(l b)``, ``τ̃z = τz/d``)."""
    return _allocation(frame.rotors)


def _inverse(a: np.ndarray) -> np.ndarray:
    # rows orthogonal (every symmetric '+' and X layout): A⁻¹ = Aᵀ diag(1/|a_k|²), exact for
    # the '+' layout's entries 0, ±1 (so its mixer is the paper's 1/4 and 1/2 exactly)
    gram = a @ a.T
    if np.allclose(gram - np.diag(np.diag(gram)), 0.0, atol=1e-12):
        return a.T / np.diag(gram)
    return np.linalg.inv(a)


@functools.cache
def _mixer(frame: Frame) -> tuple[np.ndarray, tuple[float, float, float]]:
    """The mixer and the effectiveness of ``frame``, from one inverse (``x · 1.0`` is exact,
    so the '+' layout's columns stay the paper's)."""
    m = _inverse(allocation(frame))
    e = tuple(float(1.0 / np.sum(np.abs(m[:, k]))) for k in (1, 2, 3))
    out = m.copy()
    for k in (1, 2, 3):
        out[:, k] = m[:, k] * e[k - 1]
    out.setflags(write=False)  # shared by every caller
    return out, e  # type: ignore[return-value]


def effectiveness(frame: Frame) -> tuple[float, float, float]:
    """``(e_φ, e_θ, e_ψ)``: torque per unit paper input (1 for '+'; X: 1/√2, 1/√2, 1)."""
    return _mixer(frame)[1]


def mixer(frame: Frame) -> np.ndarray:
    """(4, 4) ``M``: ``w² = M (S, u_φ, u_θ, u_ψ)``; its torque columns have an L1 norm of 1."""
    return _mixer(frame)[0]


def combine(coeffs, xs, positive_first: bool = False):
    """``Σ c_k x_k`` built before tracing: zero terms skipped, ``±1`` as ``+``/``−``.

    ``positive_first``: the positive terms first (each group in index order), as the paper
    writes its torque sums; otherwise index order, as it writes the mixer."""
    order = list(range(len(coeffs)))
    if positive_first:
        order = [k for k in order if coeffs[k] > 0] + [k for k in order if coeffs[k] < 0]
    out = None
    for k in order:
        c = float(coeffs[k])
        if c == 0.0:
            continue
        term = xs[k] if abs(c) == 1.0 else abs(c) * xs[k]
        if out is None:
            out = term if c > 0 else -term
        else:
            out = out + term if c > 0 else out - term
    if out is None:
        return 0.0 * xs[0]
    return out
