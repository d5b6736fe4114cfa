"""Controller kinds any axis can take, built from the axis's identified model.

``build_controller(kind, axis)`` designs a controller of that kind for the axis:

- ``nmss``: the NMSS disturbance-observer repetitive controller, exact realization (default).
- ``nmss-paper``: the same, literal realization as printed.
- ``minimal``: the minimal-realization observer repetitive controller (paper sec. 5.1).
- ``pid``: PID with back-calculation anti-windup, crossover about 3 Hz.
- ``plugin-rc``: a classic plug-in repetitive controller (period delay, low-pass Q) around
  that PID.
"""

from __future__ import annotations

import math

import numpy as np

from controllers import (
    Controller,
    DiscretePlant,
    PIDController,
    PlugInRepetitiveController,
    minimal_controller,
)

from .axes import (
    DRIVE_LIMITS,
    axis_nmss_controller,
    default_internal_model,
    minimal_weights,
    reference_plant,
)
from .identify import IDENTIFIED_DIR, load_identified

__all__ = ["KINDS", "MODELS", "build_controller", "pid_for"]

PID_CROSSOVER_HZ = 3.0


def pid_for(plant: DiscretePlant, **options) -> PIDController:
    """A PID for an integrating axis: by default kp = wc / Kv (velocity constant Kv from the
    model), ki = kp wc / 4, no derivative, wc = 2 pi 3 Hz; ``options`` override any gain."""
    w = 1e-4  # rad/sample: low enough that the integrator dominates
    kv = abs(plant.frequency_response(np.array([w]))[0]) * w / plant.dt
    wc = 2 * math.pi * PID_CROSSOVER_HZ
    kp = wc / kv
    gains = {"kp": kp, "ki": kp * wc / 4, **options}
    return PIDController(dt=plant.dt, limits=DRIVE_LIMITS, **gains)


def _nmss(plant, variant, options):
    return axis_nmss_controller(plant, variant=variant, **options)


def _minimal(plant, options):
    return minimal_controller(
        plant,
        default_internal_model(options.pop("harmonics", 10)),
        weights=minimal_weights(plant),
        limits=DRIVE_LIMITS,
        **options,
    )


def _plugin(plant, options):
    inner = pid_for(plant)
    return PlugInRepetitiveController(
        inner,
        period=options.pop("period", 200),
        gain=options.pop("gain", 0.5 * inner.gains["kp"]),
        lead=options.pop("lead", 2),
        limits=DRIVE_LIMITS,
        **options,
    )


KINDS = {
    "nmss": lambda plant, options: _nmss(plant, "exact", options),
    "nmss-paper": lambda plant, options: _nmss(plant, "paper", options),
    "minimal": _minimal,
    "pid": lambda plant, options: pid_for(plant, **options),
    "plugin-rc": _plugin,
}


MODELS = ("identified", "reference")


def build_controller(
    kind: str, axis: str, *, model: str = "identified", directory=IDENTIFIED_DIR, **options
) -> Controller:
    """A controller of ``kind`` for ``axis``, designed from the axis's ``identified`` model
    (``gantry_sim/identified``, the default) or its ``reference`` model (the rig's published
    model, gantry_sim.axes.AXIS_MODELS)."""
    if kind not in KINDS:
        raise ValueError(f"controller kind {kind!r} is unknown; known: {', '.join(KINDS)}")
    if kind == "plugin-rc" and "lead" in options:
        options["lead"] = int(options["lead"])
    if kind == "plugin-rc" and "period" in options:
        options["period"] = int(options["period"])
    if model == "identified":
        plant, _ = load_identified(axis, directory)
    elif model == "reference":
        plant = reference_plant(axis)
    else:
        raise ValueError(f"model {model!r} is unknown; known: {', '.join(MODELS)}")
    return KINDS[kind](plant, dict(options))
