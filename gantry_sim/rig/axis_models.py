"""The rig's published axis models, and their zero-order-hold discretization.

The reference models (the rig's X model and the student project's Y and Z models:
models/README.md, "Where the numbers come from") are continuous transfer functions from the
drive input (V) to the measured position (m); the MJCF's mechanics are fitted to them
(models/README.md). Discretized by zero-order hold at the control period they give the plant
of eq. (1). The controllers of :mod:`gantry_sim.design` are designed from them, or from the
models identified on the simulated rig (:mod:`gantry_sim.identification`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers import DiscretePlant

from .mjcf import AXES
from .task import CONTROL_DT

__all__ = ["AXIS_MODELS", "AxisModel", "reference_plant", "zoh"]


def _pair(re: float, im: float) -> tuple[complex, complex]:
    return complex(re, im), complex(re, -im)


@dataclass(frozen=True)
class AxisModel:
    """A continuous axis model G(s) = gain * prod(s - z) / prod(s - p) * exp(-s delay), m/V."""

    zeros: tuple[complex, ...]
    poles: tuple[complex, ...]
    gain: float
    delay: float = 0.0

    def response(self, freq_hz: np.ndarray) -> np.ndarray:
        s = 2j * math.pi * np.asarray(freq_hz, dtype=float)
        num = np.prod([s - z for z in self.zeros], axis=0) if self.zeros else np.ones_like(s)
        den = np.prod([s - p for p in self.poles], axis=0)
        return self.gain * num / den * np.exp(-s * self.delay)

    @property
    def velocity_constant(self) -> float:
        """lim s->0 of s G(s), (m/s)/V."""
        num = np.prod([-z for z in self.zeros]) if self.zeros else 1.0
        den = np.prod([-p for p in self.poles if p != 0])
        return float(abs(self.gain * num / den))


def _scaled(zeros, poles, velocity_constant, delay) -> AxisModel:
    unit = AxisModel(tuple(zeros), tuple(poles), 1.0, delay)
    return AxisModel(unit.zeros, unit.poles, velocity_constant / unit.velocity_constant, delay)


AXIS_MODELS = {
    # G_x: the model behind the paper's discrete coefficients (the rig's X model, models/README.md).
    "x": AxisModel(
        zeros=(-113.43, *_pair(-15.14, 145.17)),
        poles=(0.0, *_pair(-30.78, 101.49), *_pair(-113.95, 208.53), *_pair(-233.04, 748.27)),
        gain=1.3077e7,
    ),
    # Y and Z: shapes from the student project on the rig (models/README.md), gains not
    # published; velocity constants chosen so that the rig's trajectories use well under half
    # of the +-10 V drive.
    "y": _scaled(
        (-148.20, *_pair(-49.24, 526.52), *_pair(-42.06, 87.01)),
        (0.0, *_pair(-78.54, 533.34), *_pair(-213.42, 151.47), *_pair(-43.31, 87.19)),
        velocity_constant=0.15,
        delay=0.726e-3,
    ),
    "z": _scaled(
        (-473.51, -119.02),
        (0.0, -989.06, *_pair(-266.22, 157.81)),
        velocity_constant=0.02,
        delay=0.746e-3,
    ),
}


def zoh(zeros, poles, gain: float, dt: float, *, delay: float = 0.0) -> DiscretePlant:
    """G(s) = gain prod(s - z) / prod(s - p) exp(-s delay) discretized by zero-order hold at
    ``dt`` (python-control ``c2d``), as eq. (1); leading zeros of the numerator become whole
    samples of input delay. A delay shorter than a sample is folded in with a first-order
    Pade approximant."""
    import control

    G = control.zpk(list(zeros), list(poles), gain)
    if delay:
        num, den = control.pade(delay, 1)
        G = G * control.tf(num, den)
    Gd = control.c2d(control.tf(G), dt, method="zoh")
    num = np.real(np.atleast_1d(np.squeeze(Gd.num[0][0])))
    den = np.real(np.atleast_1d(np.squeeze(Gd.den[0][0])))
    num, den = num / den[0], den / den[0]
    # num has degree len(den) - 2 or less (strictly proper): b1 multiplies z^(n-1).
    b = np.concatenate((np.zeros(len(den) - 1 - len(num)), num))
    lead = int(np.flatnonzero(np.abs(b) > 1e-14 * np.max(np.abs(b)))[0])
    return DiscretePlant(a=den[1:], b=b[lead:], dt=dt, input_delay=lead)


def reference_plant(axis: str, dt: float = CONTROL_DT) -> DiscretePlant:
    """The axis's reference model discretized by zero-order hold at ``dt``, b in m/V."""
    if axis not in AXIS_MODELS:
        raise ValueError(f"axis {axis!r} is unknown; known: {', '.join(AXES)}")
    model = AXIS_MODELS[axis]
    return zoh(model.zeros, model.poles, model.gain, dt, delay=model.delay)
