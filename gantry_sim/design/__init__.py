"""The controllers of the gantry's axes: the catalogue of the controller kinds and design
models (:mod:`.catalogue`), the weights and internal model they are designed with and the
models they are designed from (:mod:`.defaults`), the kinds built (:mod:`.kinds`), plug-in
kinds named (:mod:`.names`) and loaded (:mod:`.plugins`), and the cache of their designs
(:mod:`.cache`). Names import on first use."""

from __future__ import annotations

import importlib

_KINDS = (
    "DEFAULT_HARMONICS",
    "KINDS",
    "MODEL_KINDS",
    "axis_nmss_controller",
    "OBSERVER_WEIGHTS",
    "axis_weights",
    "observer_state_weight",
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
)
_EXPORTS = {name: "gantry_sim.design.kinds" for name in _KINDS} | {
    name: "gantry_sim.design.catalogue" for name in ("KIND_NAMES", "MODEL_KIND_NAMES", "MODELS")
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'gantry_sim.design' has no attribute {name!r}")
