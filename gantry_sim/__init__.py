"""The simulated gantry rig around the ``controllers`` package: the MJCF gantry, its
pick-and-place task and steppable environment (:mod:`gantry_sim.rig`), the axes' controllers
(:mod:`gantry_sim.design`), identification (:mod:`gantry_sim.identification`), scenario and
model files (:mod:`gantry_sim.config`), the paper's case studies (:mod:`gantry_sim.paper`),
recordings and summaries (:mod:`gantry_sim.output`) and the ``gantry-sim`` command
(:mod:`gantry_sim.cli`).

The names below import on first use, so that ``import gantry_sim`` (and ``gantry-sim
--help``) does not load MuJoCo.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "GantryEnv": "gantry_sim.rig.env",
    "Sample": "gantry_sim.rig.env",
    "AxisSample": "gantry_sim.rig.env",
    "Switch": "gantry_sim.rig.effects",
    "run_gantry": "gantry_sim.rig.run",
    "GantryRun": "gantry_sim.rig.run",
    "GantryRunError": "gantry_sim.rig.run",
    "TaskSpec": "gantry_sim.rig.task",
    "GantryPhysics": "gantry_sim.rig.physics",
    "AXES": "gantry_sim.rig.mjcf",
    "build_controller": "gantry_sim.design.kinds",
    "default_controllers": "gantry_sim.design.kinds",
    "load_scenario": "gantry_sim.config.scenario",
}

__all__ = ["__version__", *sorted(_EXPORTS)]


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("gantry-rc")
    except PackageNotFoundError:  # a checkout that is not installed
        return "0+unknown"


def __getattr__(name: str):
    # The version, too, is read on first use: the metadata's import and the search of the
    # installed distributions would otherwise come before the command line's first signal
    # handlers (gantry_sim.interrupts), in the window where a signal ends in a traceback.
    if name == "__version__":
        value = _version()
        globals()[name] = value
        return value
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'gantry_sim' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS) | {"__version__"})
