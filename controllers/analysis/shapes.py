"""The loop's frequency responses on a grid: L from the plant's and the controller's own
responses, S, T, PS and CS from the closed loop (:func:`loop_shapes`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..threads import single_threaded
from .loop import Analysable, PlantModel, closed_loop, controller_response, plant_response

__all__ = ["LoopShapes", "loop_shapes"]


@dataclass(frozen=True)
class LoopShapes:
    """The loop's frequency responses on a grid (complex arrays, one entry per frequency).

    Attributes
    ----------
    freq_hz : ndarray
        Frequencies, Hz.
    G, C : ndarray
        Plant and controller (u = C e, e = y - r).
    L : ndarray
        Loop transfer function -C G (negative-feedback form; -1 is the critical point);
        infinite at the controller's poles on the unit circle.
    S, T, PS, CS : ndarray
        Sensitivity (n to e), complementary sensitivity (-T: n to y), process sensitivity
        (d_i to e) and control sensitivity (n to u), from the closed loop
        (:meth:`ClosedLoop.responses`).
    """

    freq_hz: np.ndarray
    G: np.ndarray
    C: np.ndarray
    L: np.ndarray
    S: np.ndarray
    T: np.ndarray
    PS: np.ndarray
    CS: np.ndarray


@single_threaded(scipy=False)
def loop_shapes(plant: PlantModel, controller: Analysable, freq_hz: np.ndarray) -> LoopShapes:
    """The loop's frequency responses L, S, T, PS and CS.

    L is evaluated from the plant's and the controller's own responses, S, T, PS and CS
    from the closed loop's state space (:func:`closed_loop`): two routes, so that
    S (1 + L) = 1 checks one against the other.

    Parameters
    ----------
    plant, controller
        The loop's plant (a DiscretePlant or its matrices) and controller (a LinearController
        or PlugInRepetitiveController), as for :func:`closed_loop`.
    freq_hz : array_like
        Frequencies, Hz, from 0 to the Nyquist frequency 1 / (2 dt).

    Returns
    -------
    LoopShapes

    Raises
    ------
    ValueError
        A frequency outside [0, 1 / (2 dt)].
    """
    freq_hz = np.asarray(freq_hz, dtype=float)
    dt = float(controller.dt)
    if freq_hz.ndim != 1 or np.any(freq_hz < 0) or np.any(freq_hz > 0.5 / dt * (1 + 1e-12)):
        raise ValueError(
            f"frequencies must lie in [0, {0.5 / dt:g}] Hz (the Nyquist frequency); got "
            f"{freq_hz.min(initial=0.0):g} to {freq_hz.max(initial=0.0):g} Hz"
        )
    omega = 2 * math.pi * freq_hz * dt
    G = plant_response(plant, omega)
    C = controller_response(controller, omega)
    with np.errstate(invalid="ignore", over="ignore"):
        L = -C * G
    r = closed_loop(plant, controller).responses(omega)
    return LoopShapes(freq_hz, G, C, L, r["S"], r["T"], r["PS"], r["CS"])
