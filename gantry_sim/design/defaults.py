"""What the project designs the gantry's axis controllers with: the model an axis's
controllers are designed from (:func:`design_model`), its drive limits, the LQR and observer
weights (:func:`axis_weights`, :func:`minimal_weights`, :data:`OBSERVER_WEIGHTS`) and the
internal model of the task's cycle (:func:`default_internal_model`). Designs nothing.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np

from controllers import DiscretePlant, InternalModel, Limits, Weights

from ..identification.store import IDENTIFIED_DIR, load_identified
from ..rig.axis_models import reference_plant
from ..rig.mjcf import AXES, drive_range
from ..rig.task import DEFAULT_HARMONICS, TaskSpec
from .catalogue import DEFAULT_MODEL, MODELS

__all__ = [
    "CONTROL_DT",
    "DEFAULT_HARMONICS",
    "DEFAULT_HARMONIC_NUMBERS",
    "ERROR_WEIGHT",
    "OBSERVER_WEIGHTS",
    "SAMPLES_PER_CYCLE",
    "axis_weights",
    "default_internal_model",
    "design_model",
    "drive_limits",
    "minimal_weights",
    "observer_state_weight",
    "observer_weights",
]

DEFAULT_HARMONIC_NUMBERS = tuple(range(1, DEFAULT_HARMONICS + 1))  # default_internal_model's
SAMPLES_PER_CYCLE = TaskSpec().samples_per_cycle  # the rig's 2 s cycle at 100 Hz: 200
CONTROL_DT = TaskSpec().control_dt  # s: the rig's control period


@functools.cache
def drive_limits(axis: str) -> Limits:
    """The drive limits of ``axis`` (V): its actuator's ctrlrange in the MJCF."""
    return Limits(*drive_range(axis))


def design_model(axis: str, model: str = DEFAULT_MODEL, *, directory=None) -> DiscretePlant:
    """The model an axis's controllers are designed from.

    Parameters
    ----------
    axis : ``"x"``, ``"y"`` or ``"z"``.
    model : ``identified`` (the default, the shipped identified model, or the one in
        ``directory``) or ``reference`` (the rig's published model); the catalogue's
        :data:`~gantry_sim.design.catalogue.MODELS`.
    directory : where the identified models are (default: the shipped ones).

    Raises
    ------
    ValueError
        ``model`` is unknown.
    """
    if model == DEFAULT_MODEL:
        plant, _ = load_identified(axis, directory or IDENTIFIED_DIR)
        return plant
    if model == "reference":
        return reference_plant(axis)
    raise ValueError(f"model {model!r} is unknown; known: {', '.join(MODELS)}")


# LQR weights of the gantry's axis controllers (positions in m, drive in V). The paper's
# weights do not transfer: read in metres they give a loop of spectral radius 0.9992 on the
# X axis; read in millimetres (past errors weighted 1e6 per m^2) they make the Y loop lose its
# robustness near the Nyquist frequency and amplify the 10 um sensor noise about tenfold.
# These weigh past errors by 1e3 per m^2. The disturbance observer weighs its measurement by
# an axis's own weight r and each harmonic h of its internal model by h^-p (DC and the first
# harmonic by 1): X and Z r = 1e-4, p = 0 (every mode alike); Y's identified model, which
# holds its 37 Hz flexible mode, r = 1e-3, p = 2: learning the higher harmonics more slowly,
# as a repetitive controller's Q filter does, keeps the loop off the critical point there
# (models/README.md gives the trade, measured by python scripts/observer_weights.py).
ERROR_WEIGHT = 1e3
# model -> axis -> (r, p). The rig's published models keep X's weights on every axis.
OBSERVER_WEIGHTS = {
    DEFAULT_MODEL: {"x": (1e-4, 0.0), "y": (1e-3, 2.0), "z": (1e-4, 0.0)},
    "reference": {"x": (1e-4, 0.0), "y": (1e-4, 0.0), "z": (1e-4, 0.0)},
}


def observer_weights(axis: str, model: str) -> tuple[float, float]:
    """The observer's measurement weight r and harmonic roll-off p of ``axis``'s ``model``
    (:data:`OBSERVER_WEIGHTS`).

    Raises
    ------
    ValueError
        ``model`` or ``axis`` is unknown.
    """
    if model not in OBSERVER_WEIGHTS:
        raise ValueError(f"model {model!r} is unknown; known: {', '.join(OBSERVER_WEIGHTS)}")
    if axis not in OBSERVER_WEIGHTS[model]:
        raise ValueError(f"axis {axis!r} is unknown; known: {', '.join(AXES)}")
    return OBSERVER_WEIGHTS[model][axis]


def observer_state_weight(rolloff: float, harmonics: Sequence[int], dc: bool = True):
    """The disturbance observer's state weight for a modal internal model of ``harmonics``
    (DC first when ``dc``) and a roll-off p = ``rolloff``: 1 (the identity) when p is 0,
    else the diagonal of 1 for DC and h^-p for each of harmonic h's two states."""
    if rolloff == 0.0:
        return 1.0
    diagonal = [1.0] * bool(dc) + [float(h) ** -rolloff for h in harmonics for _ in (0, 1)]
    return np.diag(diagonal)


def axis_weights(
    plant: DiscretePlant,
    axis: str,
    harmonics: Sequence[int] = DEFAULT_HARMONIC_NUMBERS,
    *,
    model: str = DEFAULT_MODEL,
) -> Weights:
    """LQR weights for ``axis``'s ``model`` (``identified`` or ``reference``) and an internal
    model of DC and ``harmonics`` (modal): ``ERROR_WEIGHT`` on each past error, 1 on past
    inputs and on the command; the observer's :func:`observer_state_weight` and measurement
    weight, the axis's for that model (``OBSERVER_WEIGHTS``)."""
    r, rolloff = observer_weights(axis, model)
    n, m = plant.n, len(plant.delayed_b)
    q = np.diag(np.concatenate((np.full(n, ERROR_WEIGHT), np.ones(m - 1))))
    return Weights(
        state_weight=q,
        input_weight=1.0,
        observer_state_weight=observer_state_weight(rolloff, harmonics),
        observer_input_weight=r,
    )


def minimal_weights(
    plant: DiscretePlant,
    axis: str,
    harmonics: Sequence[int] = DEFAULT_HARMONIC_NUMBERS,
    *,
    model: str = DEFAULT_MODEL,
) -> Weights:
    """Weights of the minimal-realization design with the same meaning as :func:`axis_weights`:
    ``ERROR_WEIGHT`` on the output (Q = q C_p' C_p, plus 1e-12 I for definiteness), 1 on the
    command, and the observer as in :func:`axis_weights` (its plant states weighed by 1)."""
    _, _, C = plant.canonical_matrices()
    q = ERROR_WEIGHT * (C.T @ C) + 1e-12 * np.eye(C.shape[1])
    # The minimal observer's state: the plant's, weighed by 1, then the internal model's.
    r, rolloff = observer_weights(axis, model)
    shaped = observer_state_weight(rolloff, harmonics)
    if not np.isscalar(shaped):
        shaped = np.diag(np.concatenate((np.ones(C.shape[1]), np.diag(shaped))))
    return Weights(
        state_weight=q,
        input_weight=1.0,
        observer_state_weight=shaped,
        observer_input_weight=r,
    )


def default_internal_model(
    harmonics: int = DEFAULT_HARMONICS, period: int = SAMPLES_PER_CYCLE
) -> InternalModel:
    """DC and the first ``harmonics`` harmonics of the 2 s cycle, in the modal form."""
    return InternalModel(
        period=period, harmonics=tuple(range(1, harmonics + 1)), dc=True, realization="modal"
    )
