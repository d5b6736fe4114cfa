"""The rig's axis models and the controllers designed from them.

The reference models (reference README secs. 2-3) are continuous transfer functions from the
drive input (V) to the measured position (m). Discretized by zero-order hold at the control
period they give the plant of eq. (1) that the controllers are designed from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers import (
    DiscretePlant,
    InternalModel,
    Limits,
    Weights,
    nmss_controller,
)

__all__ = [
    "AXES",
    "AXIS_MODELS",
    "CONTROL_DT",
    "DRIVE_LIMITS",
    "AxisModel",
    "axis_nmss_controller",
    "axis_weights",
    "reference_nmss_controller",
    "reference_plant",
]

AXES = ("x", "y", "z")
CONTROL_DT = 0.01  # s, the rig's control period (paper sec. 4.1)
DRIVE_LIMITS = Limits(-10.0, 10.0)  # V, the ctrlrange of models/gantry.xml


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
    # G_x: the model behind the paper's discrete coefficients (reference README sec. 2).
    "x": AxisModel(
        zeros=(-113.43, *_pair(-15.14, 145.17)),
        poles=(0.0, *_pair(-30.78, 101.49), *_pair(-113.95, 208.53), *_pair(-233.04, 748.27)),
        gain=1.3077e7,
    ),
    # Y and Z: shapes from reference README sec. 3, gains not published; velocity constants
    # chosen so that the rig's trajectories use well under half of the +-10 V drive.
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


def reference_plant(axis: str, dt: float = CONTROL_DT) -> DiscretePlant:
    """The axis model discretized by zero-order hold at ``dt``, as eq. (1), b in m/V.

    A delay shorter than a sample is folded in with a first-order Pade approximant.
    """
    import control

    model = _model(axis)
    G = control.zpk(list(model.zeros), list(model.poles), model.gain)
    if model.delay:
        num, den = control.pade(model.delay, 1)
        G = G * control.tf(num, den)
    Gd = control.c2d(control.tf(G), dt, method="zoh")
    num = np.atleast_1d(np.squeeze(Gd.num[0][0]))
    den = np.atleast_1d(np.squeeze(Gd.den[0][0]))
    num, den = num / den[0], den / den[0]
    a = den[1:]
    # num has degree len(den) - 2 or less (strictly proper): b1 multiplies z^(n-1).
    b = np.concatenate((np.zeros(len(den) - 1 - len(num)), num))
    lead = np.flatnonzero(np.abs(b) > 1e-14 * np.max(np.abs(b)))[0]
    return DiscretePlant(a=a, b=b[lead:], dt=dt, input_delay=int(lead))


# LQR weights of the gantry's axis controllers (positions in m, drive in V). The paper's
# weights do not transfer: read in metres they give a loop of spectral radius 0.9992 on the
# X axis; read in millimetres (past errors weighted 1e6 per m^2) they make the Y loop lose its
# robustness near the Nyquist frequency and amplify the 10 um sensor noise about tenfold.
# These weigh past errors by 1e3 per m^2 and the observer's measurement by 1e-4: per-cycle
# RMS errors of about 8, 21 and 14 um on X, Y, Z in pick-and-place with 10 um sensor noise
# (tests/test_gantry_sim/test_pick_and_place.py).
ERROR_WEIGHT = 1e3
OBSERVER_MEASUREMENT_WEIGHT = 1e-4


def axis_weights(plant: DiscretePlant) -> Weights:
    """LQR weights for an axis: ``ERROR_WEIGHT`` on each past error, 1 on past inputs and on
    the command, identity and ``OBSERVER_MEASUREMENT_WEIGHT`` for the observer."""
    n, m = plant.n, len(plant.delayed_b)
    q = np.diag(np.concatenate((np.full(n, ERROR_WEIGHT), np.ones(m - 1))))
    return Weights(
        state_weight=q,
        input_weight=1.0,
        observer_state_weight=1.0,
        observer_input_weight=OBSERVER_MEASUREMENT_WEIGHT,
    )


def minimal_weights(plant: DiscretePlant) -> Weights:
    """Weights of the minimal-realization design with the same meaning as :func:`axis_weights`:
    ``ERROR_WEIGHT`` on the output (Q = q C_p' C_p, plus 1e-12 I for definiteness), 1 on the
    command, and the observer as in :func:`axis_weights`."""
    _, _, C = plant.canonical_matrices()
    q = ERROR_WEIGHT * (C.T @ C) + 1e-12 * np.eye(C.shape[1])
    return Weights(
        state_weight=q,
        input_weight=1.0,
        observer_state_weight=1.0,
        observer_input_weight=OBSERVER_MEASUREMENT_WEIGHT,
    )


def default_internal_model(harmonics: int = 10, period: int = 200) -> InternalModel:
    """DC and the first ``harmonics`` harmonics of the 2 s cycle, in the modal form."""
    return InternalModel(
        period=period, harmonics=tuple(range(1, harmonics + 1)), dc=True, realization="modal"
    )


def axis_nmss_controller(plant: DiscretePlant, *, harmonics: int = 10, **options):
    """The gantry's NMSS repetitive controller for an axis model: DC and ``harmonics``
    harmonics of the cycle (modal), :func:`axis_weights`, the drive's limits."""
    return nmss_controller(
        plant,
        default_internal_model(harmonics),
        weights=axis_weights(plant),
        limits=DRIVE_LIMITS,
        **options,
    )


def reference_nmss_controller(axis: str, **options):
    """An NMSS repetitive controller for ``axis`` designed from its reference model."""
    return axis_nmss_controller(reference_plant(axis), **options)


def identified_nmss_controller(axis: str, *, directory=None, **options):
    """An NMSS repetitive controller for ``axis`` designed from its identified model.

    The models ship in ``gantry_sim/identified/<axis>/model.json`` (``gantry-sim identify``
    writes them); the controller never sees the simulator's true parameters.
    """
    from .identify import IDENTIFIED_DIR, load_identified

    plant, _ = load_identified(axis, directory or IDENTIFIED_DIR)
    return axis_nmss_controller(plant, **options)


def default_controllers(**options) -> dict:
    """One NMSS repetitive controller per axis, from the identified models (the default)."""
    return {a: identified_nmss_controller(a, **options) for a in AXES}


def _model(axis: str) -> AxisModel:
    if axis not in AXIS_MODELS:
        raise ValueError(f"axis {axis!r} is unknown; known: {', '.join(AXES)}")
    return AXIS_MODELS[axis]
