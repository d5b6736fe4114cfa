"""Sensor noise through the loop: the RMS gain to the plant's true output, the H2 norm of T
(:func:`noise_gain`), and the share of its square that noise in a band brings
(:func:`band_power`, :func:`band_powers`)."""

from __future__ import annotations

import math

import numpy as np

from ..threads import single_threaded
from .loop import Analysable, PlantModel, closed_loop

__all__ = ["band_power", "band_powers", "noise_gain"]


@single_threaded(scipy=False)
def noise_gain(plant: PlantModel, controller: Analysable) -> float:
    """The RMS gain from white sensor noise to the plant's true output.

    The H2 norm of T, sqrt(C_y P C_y'), with P solving the discrete Lyapunov equation
    P = A P A' + B_n B_n' of the closed loop (:func:`closed_loop`): white sensor noise of
    RMS sigma moves the true output by sigma times this, RMS.

    Parameters
    ----------
    plant, controller
        The loop's plant (a DiscretePlant or its matrices) and controller (a LinearController
        or PlugInRepetitiveController), as for :func:`closed_loop`.

    Returns
    -------
    float

    Raises
    ------
    ValueError
        The closed loop is not asymptotically stable (the norm is infinite).
    """
    from scipy.linalg import solve_discrete_lyapunov

    cl = closed_loop(plant, controller)
    radius = float(np.max(np.abs(np.linalg.eigvals(cl.A))))
    if radius >= 1.0:
        raise ValueError(
            f"the closed loop is not stable (spectral radius {radius:.6g} >= 1): its noise "
            "gain is infinite"
        )
    P = solve_discrete_lyapunov(cl.A, cl.B_n @ cl.B_n.T)
    return math.sqrt(max(float((cl.C_y @ P @ cl.C_y.T)[0, 0]), 0.0))


def band_power(
    plant: PlantModel, controller: Analysable, lo: float, hi: float, *, points: int = 513
) -> float:
    """The part of the squared noise gain that sensor noise in a band brings.

    (1 / pi) times the integral of |T|^2 over lo <= omega <= hi: by Parseval's theorem the
    whole of [0, pi] gives :func:`noise_gain` squared.

    Parameters
    ----------
    plant, controller
        The loop's plant (a DiscretePlant or its matrices) and controller (a LinearController
        or PlugInRepetitiveController), as for :func:`closed_loop`.
    lo, hi : float
        The band, rad/sample, 0 <= lo < hi <= pi.
    points : int
        Frequencies of Simpson's rule (made odd).

    Returns
    -------
    float
    """
    return band_powers(plant, controller, [(lo, hi)], points=points)[0]


def band_powers(
    plant: PlantModel, controller: Analysable, bands, *, points: int = 513
) -> list[float]:
    """:func:`band_power` of each band ``(lo, hi)`` in ``bands``, the closed loop formed once."""
    from scipy.integrate import simpson

    bands = [(float(lo), float(hi)) for lo, hi in bands]
    for lo, hi in bands:
        if not 0.0 <= lo < hi <= math.pi:
            raise ValueError(f"the band must satisfy 0 <= lo < hi <= pi; got lo = {lo}, hi = {hi}")
    if not bands:
        return []
    loop = closed_loop(plant, controller)
    w = np.concatenate([np.linspace(lo, hi, points | 1) for lo, hi in bands])
    T2 = np.abs(loop.responses(w)["T"]) ** 2
    n = points | 1
    return [
        float(simpson(T2[i * n : (i + 1) * n], x=w[i * n : (i + 1) * n])) / math.pi
        for i in range(len(bands))
    ]
