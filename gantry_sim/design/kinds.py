"""The controllers of the gantry's axes: the weights and internal model the project designs
them with, and the controller kinds any axis can take.

``build_controller(kind, axis)`` designs a controller of that kind for the axis, from its
identified model by default:

- ``nmss``: the NMSS disturbance-observer repetitive controller, exact realization (default).
- ``nmss-paper``: the same, literal realization as printed.
- ``minimal``: the minimal-realization observer repetitive controller (paper sec. 5.1).
- ``pid``: PID with back-calculation anti-windup, crossover about 3 Hz.
- ``plugin-rc``: a classic plug-in repetitive controller (period delay, low-pass Q) around
  that PID.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from controllers import (
    Controller,
    DiscretePlant,
    InternalModel,
    Limits,
    PIDController,
    PlugInRepetitiveController,
    Weights,
    minimal_controller,
    nmss_controller,
)

from ..identification.store import IDENTIFIED_DIR, load_identified
from ..rig.axis_models import reference_plant
from ..rig.mjcf import AXES, drive_range
from ..rig.task import TaskSpec
from .names import KIND_NAMES, MODEL_KIND_NAMES, MODELS

__all__ = [
    "DEFAULT_HARMONICS",
    "KINDS",
    "MODELS",
    "MODEL_KINDS",
    "axis_nmss_controller",
    "axis_weights",
    "build_controller",
    "build_model_controller",
    "default_controllers",
    "default_internal_model",
    "design_model",
    "drive_limits",
    "kind_options",
    "minimal_weights",
    "pid_for",
    "reference_nmss_controller",
]

DEFAULT_HARMONICS = 10  # harmonics of the cycle in the internal model, DC besides
SAMPLES_PER_CYCLE = TaskSpec().samples_per_cycle  # the rig's 2 s cycle at 100 Hz: 200


@functools.cache
def drive_limits(axis: str) -> Limits:
    """The drive limits of ``axis`` (V): its actuator's ctrlrange in the MJCF."""
    return Limits(*drive_range(axis))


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


def default_internal_model(
    harmonics: int = DEFAULT_HARMONICS, period: int = SAMPLES_PER_CYCLE
) -> InternalModel:
    """DC and the first ``harmonics`` harmonics of the 2 s cycle, in the modal form."""
    return InternalModel(
        period=period, harmonics=tuple(range(1, harmonics + 1)), dc=True, realization="modal"
    )


def axis_nmss_controller(
    plant: DiscretePlant, *, limits: Limits, harmonics: int = DEFAULT_HARMONICS, **options
):
    """The gantry's NMSS repetitive controller for an axis model: DC and ``harmonics``
    harmonics of the cycle (modal), :func:`axis_weights`, the drive's ``limits``."""
    return nmss_controller(
        plant,
        default_internal_model(harmonics),
        weights=axis_weights(plant),
        limits=limits,
        **options,
    )


def reference_nmss_controller(axis: str, **options):
    """An NMSS repetitive controller for ``axis`` designed from its reference model."""
    return axis_nmss_controller(reference_plant(axis), limits=drive_limits(axis), **options)


def default_controllers(**options) -> dict[str, Controller]:
    """One NMSS repetitive controller per axis, from the identified models (the default):
    the controllers never see the simulator's parameters."""
    return {
        a: axis_nmss_controller(design_model(a), limits=drive_limits(a), **options) for a in AXES
    }


PID_CROSSOVER_HZ = 3.0


def pid_for(plant: DiscretePlant, *, limits: Limits, **options) -> PIDController:
    """A PID for an integrating axis: by default kp = wc / Kv (velocity constant Kv from the
    model), ki = kp wc / 4, no derivative, wc = 2 pi 3 Hz; ``options`` override any gain."""
    w = 1e-4  # rad/sample: low enough that the integrator dominates
    kv = abs(plant.frequency_response(np.array([w]))[0]) * w / plant.dt
    wc = 2 * math.pi * PID_CROSSOVER_HZ
    kp = wc / kv
    gains = {"kp": kp, "ki": kp * wc / 4, **options}
    return PIDController(dt=plant.dt, limits=limits, **gains)


def _nmss(plant, limits, variant, options):
    return axis_nmss_controller(plant, limits=limits, variant=variant, **options)


def _minimal(plant, limits, options):
    return minimal_controller(
        plant,
        default_internal_model(options.pop("harmonics", DEFAULT_HARMONICS)),
        weights=minimal_weights(plant),
        limits=limits,
        **options,
    )


def _plugin(plant, limits, options):
    inner = pid_for(plant, limits=limits)
    return PlugInRepetitiveController(
        inner,
        period=options.pop("period", SAMPLES_PER_CYCLE),
        gain=options.pop("gain", 0.5 * inner.gains["kp"]),
        lead=options.pop("lead", 2),
        limits=limits,
        **options,
    )


# Each kind: (builder(plant, limits, options), the options it takes, which are whole numbers).
KINDS = {
    "nmss": (lambda p, lim, o: _nmss(p, lim, "exact", o), {"harmonics"}, {"harmonics"}),
    "nmss-paper": (lambda p, lim, o: _nmss(p, lim, "paper", o), {"harmonics"}, {"harmonics"}),
    "minimal": (_minimal, {"harmonics"}, {"harmonics"}),
    "pid": (
        lambda p, lim, o: pid_for(p, limits=lim, **o),
        {"kp", "ki", "kd", "derivative_filter", "tracking_gain"},
        set(),
    ),
    "plugin-rc": (_plugin, {"gain", "lead", "period"}, {"lead", "period"}),
}
if tuple(KINDS) != KIND_NAMES:
    raise RuntimeError(f"KINDS {tuple(KINDS)} must be named in design.names: {KIND_NAMES}")


MODEL_KINDS = MODEL_KIND_NAMES


def build_model_controller(
    kind: str,
    plant: DiscretePlant,
    internal_model: InternalModel,
    *,
    weights: Weights = Weights(),
    limits: Limits = Limits(),
    allow_unstable: bool = False,
) -> Controller:
    """A controller of one of :data:`MODEL_KINDS` designed from ``plant``, ``internal_model``
    and ``weights`` as given (no gantry defaults)."""
    if kind not in MODEL_KINDS:
        raise ValueError(
            f"controller kind {kind!r} is unknown for a model; known: {', '.join(MODEL_KINDS)}"
        )
    if kind == "minimal":
        return minimal_controller(
            plant, internal_model, weights=weights, limits=limits, allow_unstable=allow_unstable
        )
    return nmss_controller(
        plant,
        internal_model,
        weights=weights,
        limits=limits,
        variant="paper" if kind == "nmss-paper" else "exact",
        allow_unstable=allow_unstable,
    )


def kind_options(kind: str) -> tuple[set[str], set[str]]:
    """The options a kind takes, and those of them that are whole numbers."""
    if kind not in KINDS:
        raise ValueError(f"controller kind {kind!r} is unknown; known: {', '.join(KINDS)}")
    return KINDS[kind][1], KINDS[kind][2]


def design_model(axis: str, model: str = "identified", *, directory=None) -> DiscretePlant:
    """The model an axis's controllers are designed from: ``identified`` (the default, the
    shipped identified model) or ``reference`` (the rig's published model)."""
    if model == "identified":
        plant, _ = load_identified(axis, directory or IDENTIFIED_DIR)
        return plant
    if model == "reference":
        return reference_plant(axis)
    raise ValueError(f"model {model!r} is unknown; known: {', '.join(MODELS)}")


def build_controller(
    kind: str, axis: str, *, model: str = "identified", directory=None, **options
) -> Controller:
    """A controller of ``kind`` for ``axis``, designed from the axis's ``identified`` model
    (:mod:`gantry_sim.identification.store`, the default) or its ``reference`` model (the
    rig's published model, :data:`gantry_sim.rig.axis_models.AXIS_MODELS`), with the axis's
    drive limits (the MJCF's ctrlrange). ``options`` are the kind's (:func:`kind_options`)."""
    known, integers = kind_options(kind)
    for key, value in options.items():
        if key not in known:
            raise ValueError(
                f"controller kind {kind!r} takes no option {key!r}; it takes: "
                f"{', '.join(sorted(known)) or 'none'}"
            )
        if key in integers and (isinstance(value, bool) or not isinstance(value, int)):
            raise ValueError(f"option {key} of {kind!r} must be a whole number; got {value!r}")
    plant = design_model(axis, model, directory=directory)
    return KINDS[kind][0](plant, drive_limits(axis), dict(options))
