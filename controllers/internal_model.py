"""The periodic internal model D(q^-1) of the disturbance observer (paper eqs. (6)-(12)).

D(q^-1) is the product of (1 - q^-1) for a DC component and (1 - 2 cos(w) q^-1 + q^-2) for
each frequency w (rad/sample); a harmonic h of a period of N samples has w = 2 pi h / N.
Two realizations of the same disturbance model mu(k) = C_d p(k), p(k+1) = A_d p(k):

- ``companion``: the paper's form (11)-(12), p(k) = [mu(k), ..., mu(k-nd+1)], A_d with first
  row -d1..-dnd. Its conditioning degrades fast with the number of modes.
- ``modal``: block-diagonal, a 1x1 block [1] for DC and a 2x2 rotation per frequency. Same
  polynomial, well-conditioned at 20 harmonics and beyond.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import ModelError
from .riccati import MAX_HARMONICS, MAX_MODEL_ORDER, ORDER_RULE

__all__ = ["REALIZATIONS", "InternalModel"]

REALIZATIONS = ("companion", "modal")

# A root of a user-given D counts as on the unit circle within this distance.
_UNIT_CIRCLE_TOL = 1e-6


@dataclass(frozen=True)
class InternalModel:
    """Periodic modes embedded by the disturbance observer.

    Parameters
    ----------
    period : int or None
        Samples per period N (>= 2); needed when ``harmonics`` is not empty.
    harmonics : sequence of int
        Harmonic numbers h, each 1 <= h < N/2.
    dc : bool
        Include the DC mode (1 - q^-1).
    frequencies : sequence of float
        Further frequencies in rad/sample, each in (0, pi).
    realization : {"companion", "modal"}
        State-space form of (A_d, C_d).

    Raises
    ------
    ModelError
        When a rule is broken, including an order above
        :data:`controllers.riccati.MAX_MODEL_ORDER` (150 harmonics with DC): the design of
        a larger model's observer would take too long.
    """

    period: int | None = None
    harmonics: tuple[int, ...] = ()
    dc: bool = True
    frequencies: tuple[float, ...] = ()
    realization: str = "companion"

    def __post_init__(self) -> None:
        harmonics = tuple(self.harmonics)
        for h in harmonics:
            if isinstance(h, bool) or not float(h).is_integer():
                raise ModelError(f"harmonics must be whole numbers; got harmonic {h!r}")
        harmonics = tuple(int(h) for h in harmonics)
        object.__setattr__(self, "harmonics", harmonics)
        if self.period is not None:
            if isinstance(self.period, bool) or not float(self.period).is_integer():
                raise ModelError(f"period must be a whole number of samples; got {self.period!r}")
            if self.period < 2:
                raise ModelError(f"period must be at least 2 samples; got period = {self.period}")
            object.__setattr__(self, "period", int(self.period))
        if harmonics and self.period is None:
            raise ModelError(f"harmonics {list(harmonics)} need a period (samples per cycle)")
        for h in harmonics:
            if h < 1 or 2 * h >= self.period:
                raise ModelError(
                    f"harmonic {h} must satisfy 1 <= h < N/2 = {self.period / 2:g} "
                    f"(period N = {self.period}); at or above N/2 it is at or past Nyquist"
                )
        if len(set(harmonics)) != len(harmonics):
            raise ModelError(f"harmonics must not repeat; got {list(harmonics)}")
        freqs = tuple(float(w) for w in self.frequencies)
        for w in freqs:
            if not (math.isfinite(w) and 0.0 < w < math.pi):
                raise ModelError(
                    f"frequency {w} rad/sample must lie in (0, pi): DC is set by dc=True, "
                    "and pi or above is at or past Nyquist"
                )
        object.__setattr__(self, "frequencies", freqs)
        object.__setattr__(self, "dc", bool(self.dc))
        if self.realization not in REALIZATIONS:
            raise ModelError(
                f"realization {self.realization!r} is unknown; known: {', '.join(REALIZATIONS)}"
            )
        if not self.dc and not harmonics and not freqs:
            raise ModelError("the internal model has no mode: set dc, harmonics or frequencies")
        if self.order > MAX_MODEL_ORDER:
            raise ModelError(
                f"the internal model has order {self.order} ({'DC and ' if self.dc else ''}"
                f"{len(harmonics) + len(freqs)} frequencies); a design takes at most "
                f"{MAX_HARMONICS} harmonics with DC (observer order {MAX_MODEL_ORDER}): "
                f"{ORDER_RULE}"
            )
        omegas = self.omegas
        for i, w in enumerate(omegas):
            for v in omegas[i + 1 :]:
                if abs(w - v) < 1e-9:
                    raise ModelError(
                        f"frequency {w} rad/sample appears twice in the internal model"
                    )

    @classmethod
    def from_polynomial(
        cls, d: Sequence[float], *, realization: str = "companion"
    ) -> InternalModel:
        """Build the model from D's coefficients [1, d1, ..., dnd].

        Every root of D must lie on the unit circle, be simple, and not be -1 (Nyquist).
        """
        coeffs = np.asarray([float(c) for c in d])
        if coeffs.size < 2 or coeffs[0] != 1.0 or not np.all(np.isfinite(coeffs)):
            raise ModelError(
                f"D must be finite coefficients [1, d1, ..., dnd]; got {coeffs.tolist()}"
            )
        roots = np.roots(coeffs)
        off = [r for r in roots if abs(abs(r) - 1.0) > _UNIT_CIRCLE_TOL]
        if off:
            raise ModelError(
                f"every root of D must lie on the unit circle (|z| = 1 within {_UNIT_CIRCLE_TOL}); "
                f"roots {[complex(np.round(r, 6)) for r in off]} of D = {coeffs.tolist()} do not"
            )
        dc = False
        freqs: list[float] = []
        for r in roots:
            w = float(np.angle(r))
            if abs(w) < 1e-7:
                if dc:
                    raise ModelError(f"D = {coeffs.tolist()} has a repeated root at z = 1")
                dc = True
            elif abs(abs(w) - math.pi) < 1e-7:
                raise ModelError(
                    f"D = {coeffs.tolist()} has a root at z = -1 (Nyquist), not supported"
                )
            elif w > 0:
                freqs.append(w)
        return cls(dc=dc, frequencies=tuple(sorted(freqs)), realization=realization)

    @property
    def omegas(self) -> tuple[float, ...]:
        """Mode frequencies in rad/sample: 0 for DC first, then harmonics, then others."""
        out: list[float] = [0.0] if self.dc else []
        out += [2.0 * math.pi * h / self.period for h in self.harmonics]
        out += list(self.frequencies)
        return tuple(out)

    @property
    def order(self) -> int:
        """n_d, the degree of D(q^-1): 1 for DC plus 2 per frequency."""
        return (1 if self.dc else 0) + 2 * (len(self.omegas) - (1 if self.dc else 0))

    def polynomial(self) -> np.ndarray:
        """Coefficients [1, d1, ..., dnd] of D(q^-1), eq. (7)."""
        d = np.array([1.0])
        for w in self.omegas:
            factor = [1.0, -1.0] if w == 0.0 else [1.0, -2.0 * math.cos(w), 1.0]
            d = np.polymul(d, factor)
        return d

    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """(A_d, C_d) of eqs. (11)-(12) in the chosen realization; shapes (nd, nd), (1, nd)."""
        nd = self.order
        if self.realization == "companion":
            d = self.polynomial()
            A = np.zeros((nd, nd))
            A[0, :] = -d[1:]
            for i in range(1, nd):
                A[i, i - 1] = 1.0
            C = np.zeros((1, nd))
            C[0, 0] = 1.0
            return A, C
        A = np.zeros((nd, nd))
        C = np.zeros((1, nd))
        i = 0
        for w in self.omegas:
            if w == 0.0:
                A[i, i] = 1.0
                C[0, i] = 1.0
                i += 1
            else:
                c, s = math.cos(w), math.sin(w)
                A[i : i + 2, i : i + 2] = [[c, -s], [s, c]]
                C[0, i] = 1.0
                i += 2
        return A, C

    def check_roots(self, tol: float = _UNIT_CIRCLE_TOL) -> np.ndarray:
        """Eigenvalues of A_d, checked to lie on the unit circle within ``tol``.

        Raises ModelError naming the offending roots (a companion form with many harmonics
        can fail this purely through rounding).
        """
        A, _ = self.matrices()
        eig = np.linalg.eigvals(A)
        off = eig[np.abs(np.abs(eig) - 1.0) > tol]
        if off.size:
            shown = [complex(np.round(z, 6)) for z in off[np.argsort(-np.abs(off))][:3]]
            raise ModelError(
                f"the {self.realization} realization of D has {off.size} of its {eig.size} "
                f"eigenvalues off the unit circle (tolerance {tol}), e.g. {shown}: the "
                "companion form is too ill-conditioned for this many modes; use "
                "realization='modal'"
            )
        return eig
