"""Scenario files (TOML): what a `gantry-sim run` simulates.

A scenario names the run's length, noise, task and, per axis, the controller kind and an
optional input disturbance (volts at the drive), and may schedule controller switches.
Built-in scenarios ship in ``gantry_sim/config/scenarios`` and run by name. The file is read
with the configuration schema (:mod:`.schema`): every error names the file, the key path and
the rule; an unknown table or key is an error, and no value is coerced.

    [scenario]   description, cycles | duration_s, seed
    [noise]      std (m)
    [task]       any field of gantry_sim.rig.task.TaskSpec
<axes>
    [[switch]]   axis, at_s, controller
    [payload]    mass_kg, at_s: mass added to the gripper, unbalanced
    [rig]        ideal = true: no friction, ripple or encoder resolution on any axis (the
                 models' linear plant within the drives' force limit and DAC, which stay);
                 otherwise the rig's (models/README.md);
                 drive = "servo" (default: gantry-servo.xml, force-limited PI velocity
                 loops, 16-bit DAC, I2t fold-back; [noise] std defaults to 0, the encoder's
                 count alone) or "ideal-damper" (gantry.xml's earlier velocity servos,
                 unlimited; [noise] std defaults to 10 um)
    [axes.x.rig] coulomb_n, viscous_ns_per_m, stribeck_n, stribeck_velocity_m_s, ripple_n,
                 ripple_pitch_m, encoder_resolution_m: the axis's own, over [rig]'s
    [belt]       kind = "constant" | "step" | "ramp" | "wobble", change, at_s, duration_s,
                 period_s, encoder_resolution_m (gantry_sim.rig.belt.BeltProfile; its
                 nominal speed is task.conveyor_speed)

<transfer-function>

This module reads both (:func:`load_scenario`); each kind's schema and reader are
:mod:`.gantry_scenario`'s and :mod:`.loop_scenario`'s, the gantry's controller rule
:mod:`.controller_rule`'s, what they share :mod:`.scenario_parts`'. The controller kinds and
their options listed above are the catalogue's (:mod:`gantry_sim.design.catalogue`).
"""

from __future__ import annotations

import textwrap
from pathlib import Path

from ..design.catalogue import kinds_text, models_text, options_text
from ..design.names import IMPORT_PATH_FORM
from .builtin import SCENARIO_DIR, builtin_names, resolve
from .controller_rule import MAX_AXIS_HARMONICS, MAX_OPTION
from .gantry_scenario import (
    GANTRY_SCENARIO,
    MAX_RUN_SAMPLES,
    Scenario,
    cycles_problem,
    gantry_from,
)
from .loop_scenario import MAX_LOOP_STEPS, TRANSFER_FUNCTION_SCENARIO, LoopScenario, loop_from
from .scenario_parts import MAX_CYCLE_SAMPLES, MIN_PERIOD_S, Disturbance
from .schema import Choice, SchemaError, read_document

__all__ = [
    "BUILTIN_SCENARIOS",
    "GANTRY_SCENARIO",
    "MAX_AXIS_HARMONICS",
    "MAX_CYCLE_SAMPLES",
    "MAX_LOOP_STEPS",
    "MAX_OPTION",
    "MAX_RUN_SAMPLES",
    "MIN_PERIOD_S",
    "PLANT_KINDS",
    "TRANSFER_FUNCTION_SCENARIO",
    "Disturbance",
    "LoopScenario",
    "Scenario",
    "ScenarioError",
    "cycles_problem",
    "load_scenario",
    "scenario_from_document",
]


def _axes_keys() -> str:
    """The ``[axes.x]`` row of the module's table of keys, from the catalogue."""
    text = (
        f"controller (a built-in kind: {kinds_text('')}; or a plug-in: an import path "
        f'"{IMPORT_PATH_FORM}" or an installed plug-in\'s name), model ({models_text(chr(34))}: '
        "what the controller is designed from), harmonics, params = {...} (options of the "
        f"kind: {options_text('')}; a plug-in's own, scalars and lists), "
        'disturbance = {kind = "step" | "square" | "sines", ...}'
    )
    return textwrap.fill(
        text,
        width=95,
        initial_indent="    [axes.x]     ",
        subsequent_indent=" " * 17,
        break_on_hyphens=False,
    )


def _transfer_function_keys() -> str:
    """The module's paragraph on transfer-function scenarios, from the catalogue."""
    text = (
        'A transfer-function scenario (``scenario.plant = "transfer-function"``) has '
        "``steps``, ``axis``, ``cycle_samples``, ``output_unit`` and ``input_unit`` (the "
        'plant\'s units, for the summary; "plant units" when not given) under ``[scenario]``, '
        "a ``[plant]`` table (shared with model files, :mod:`.shared`), ``[controller]`` "
        f"(kind: {kinds_text('', model=True)}; lower, upper, internal_model, design), "
        "``[reference]`` and ``[disturbance]``."
    )
    return textwrap.fill(text, width=95, break_on_hyphens=False)


if __doc__:  # None under python -OO
    __doc__ = __doc__.replace("<axes>", _axes_keys()).replace(
        "<transfer-function>", _transfer_function_keys()
    )

BUILTIN_SCENARIOS = builtin_names(SCENARIO_DIR)
PLANT_KINDS = ("gantry", "transfer-function")  # what scenario.plant says


class ScenarioError(ValueError):
    """A scenario file breaks a rule; the message names the file and the key."""


def load_scenario(name_or_path: str | Path) -> Scenario | LoopScenario:
    """A built-in scenario by name, or a scenario file; every error names the file and key."""
    path = resolve(name_or_path, SCENARIO_DIR, "scenario", ScenarioError)
    try:
        data = read_document(path, "scenario")
        sc = data.get("scenario")
        plant = sc.get("plant", "gantry") if isinstance(sc, dict) else "gantry"
        Choice(PLANT_KINDS).check(plant, ("scenario", "plant"))
        if plant == "transfer-function":
            return loop_from(path, TRANSFER_FUNCTION_SCENARIO.check(data, ()))
        return gantry_from(path, GANTRY_SCENARIO.check(data, ()), data)
    except SchemaError as exc:
        raise ScenarioError(f"{path}: {exc}") from None


def scenario_from_document(document: dict, name: str) -> Scenario:
    """The gantry scenario ``name`` from a parsed TOML ``document`` (a scenario file's
    contents, changed by a sweep): the same schema and rules as :func:`load_scenario`.
    Raises SchemaError naming the key path and the rule (the caller names the source)."""
    return gantry_from(Path(f"{name}.toml"), GANTRY_SCENARIO.check(document, ()), document)
