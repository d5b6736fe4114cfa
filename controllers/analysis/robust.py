"""Robust stability against another model of the plant: its multiplicative error and the
small-gain margin of the nominal loop (:func:`robust_stability`)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .shapes import LoopShapes

__all__ = ["RobustStability", "multiplicative_error", "robust_stability"]


@dataclass(frozen=True)
class RobustStability:
    """Robust stability of the loop designed on a nominal plant G against another plant G'.

    With the multiplicative error Delta = (G' - G) / G, the loop stays stable with G' if
    |Delta T| < 1 at every frequency (T the nominal complementary sensitivity, small gain).

    Attributes
    ----------
    margin : float
        min over the grid of 1 / |Delta T|: above 1, the small-gain test guarantees stability
        with G'; it is the factor by which the error could grow before the test fails.
    margin_hz : float
        Where that minimum is.
    max_relative_error : float
        max |Delta| on the grid.
    max_relative_error_hz : float
        Where.
    uniform_tolerance : float
        1 / max |T|: the largest |Delta|, the same at every frequency, the test accepts.
    peak_t_hz : float
        Where |T| peaks.
    """

    margin: float
    margin_hz: float
    max_relative_error: float
    max_relative_error_hz: float
    uniform_tolerance: float
    peak_t_hz: float

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


def multiplicative_error(nominal: np.ndarray, other: np.ndarray) -> np.ndarray:
    """The multiplicative error of a plant against the nominal one.

    Parameters
    ----------
    nominal, other : array_like of complex
        G and G' on one grid.

    Returns
    -------
    ndarray of complex
        Delta = (G' - G) / G.
    """
    nominal, other = np.asarray(nominal), np.asarray(other)
    return (other - nominal) / nominal


def robust_stability(shapes: LoopShapes, other: np.ndarray) -> RobustStability:
    """Robust stability of a loop against another model of its plant (small gain).

    Parameters
    ----------
    shapes : LoopShapes
        The nominal loop (its G and T) on a grid.
    other : array_like of complex
        The other plant's response G' on the same grid.

    Returns
    -------
    RobustStability
    """
    delta = multiplicative_error(shapes.G, other)
    dT = np.abs(delta * shapes.T)
    i = int(np.argmax(dT))
    j = int(np.argmax(np.abs(delta)))
    t = int(np.argmax(np.abs(shapes.T)))
    f = shapes.freq_hz
    return RobustStability(
        margin=float(1.0 / dT[i]) if dT[i] > 0 else math.inf,
        margin_hz=float(f[i]),
        max_relative_error=float(abs(delta[j])),
        max_relative_error_hz=float(f[j]),
        uniform_tolerance=float(1.0 / abs(shapes.T[t])),
        peak_t_hz=float(f[t]),
    )
