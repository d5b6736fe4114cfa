"""Configuration: scenario files (:mod:`.scenario`) and controller-design model files
(:mod:`.model_file`), read with one schema (:mod:`.schema`; the tables both formats share,
``[plant]``, ``[internal_model]``, ``[design]``, declared once in :mod:`.shared`), and the
built-in ones (:mod:`.builtin`, ``scenarios/`` and ``designs/``). Names import on first use."""

from __future__ import annotations

import importlib

_EXPORTS = {
    "BUILTIN_SCENARIOS": "gantry_sim.config.scenario",
    "LoopScenario": "gantry_sim.config.scenario",
    "Scenario": "gantry_sim.config.scenario",
    "ScenarioError": "gantry_sim.config.scenario",
    "load_scenario": "gantry_sim.config.scenario",
    "BUILTIN_MODELS": "gantry_sim.config.model_file",
    "ModelFile": "gantry_sim.config.model_file",
    "ModelFileError": "gantry_sim.config.model_file",
    "load_model_file": "gantry_sim.config.model_file",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'gantry_sim.config' has no attribute {name!r}")
