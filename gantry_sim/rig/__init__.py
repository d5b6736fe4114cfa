"""The simulated rig: the MJCF gantry and its facts (:mod:`.mjcf`, :mod:`.physics`, the one
package that knows MuJoCo indices, and the rig parameters' catalogue, :mod:`.parameters`),
the rig's published axis models (:mod:`.axis_models`), the pick-and-place task
(:mod:`.task`), the steppable environment (:mod:`.env`) and the effects it composes
(:mod:`.effects`), the run engine (:mod:`.engine`) and runs in memory (:mod:`.run`). Names
import on first use, so that the catalogues (:mod:`.parameters`, :mod:`.mjcf`) load without
the rest of the rig."""

from __future__ import annotations

import importlib

_EXPORTS = {
    **dict.fromkeys(
        (
            "DEFAULT_NOISE_STD",
            "Effect",
            "InputDisturbance",
            "PayloadChange",
            "SensorNoise",
            "Switch",
            "SwitchRecord",
        ),
        "gantry_sim.rig.effects",
    ),
    **dict.fromkeys(("AxisSample", "Sample"), "gantry_sim.rig.samples"),
    "GantryEnv": "gantry_sim.rig.env",
    "AXES": "gantry_sim.rig.mjcf",
    **dict.fromkeys(("GantryPhysics", "PhysicsDivergence"), "gantry_sim.rig.physics"),
    **dict.fromkeys(
        ("AxisSeries", "GantryRun", "GantryRunError", "Scene", "run_gantry"), "gantry_sim.rig.run"
    ),
    **dict.fromkeys(
        ("CONTROL_DT", "TaskCounts", "TaskError", "TaskEvent", "TaskSpec"), "gantry_sim.rig.task"
    ),
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'gantry_sim.rig' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
