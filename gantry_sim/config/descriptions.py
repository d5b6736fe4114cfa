"""What each key of the configuration files means, with its unit: one entry per key path of
:func:`gantry_sim.config.reference.keys`, for each kind of file. The configuration reference
of the documentation site is generated from these and the schema; the test suite refuses a
key without a description and a description without a key.
"""

from __future__ import annotations

from ..design.catalogue import (
    CATALOGUE,
    DEFAULT_KIND,
    HARMONICS_OPTION,
    joined,
    kinds_taking,
    kinds_text,
    models_text,
    options_text,
    quoted,
)
from ..design.names import IMPORT_PATH_FORM
from ..drives import drives_text
from ..rig.parameters import RIG_PARAMETER_CATALOGUE

# The drive kinds, from their catalogue (the reference's Markdown: each name quoted in code)
_STRING = '`"'  # a string value in the reference's Markdown: "name" in code
_DRIVES = drives_text(_STRING)


def _rig_parameters(servo_only: bool) -> str:
    """The rig parameters of the catalogue on either drives or on the servo drives only, as
    the reference names them (X's, in code)."""
    return ", ".join(f"`x.{p.name}`" for p in RIG_PARAMETER_CATALOGUE if p.servo_only == servo_only)


__all__ = ["DESCRIPTIONS"]

_DISTURBANCE = {
    "": "An input disturbance at the axis's drive, in V, added to the controller's command.",
    "{kind=step}.kind": '`"step"`: a constant from `start_s` on.',
    "{kind=step}.amplitude": "The step's size, V.",
    "{kind=step}.start_s": "When it starts, s.",
    "{kind=square}.kind": '`"square"`: a square wave of $\\pm$`amplitude` from `start_s` on.',
    "{kind=square}.amplitude": "Its amplitude, V.",
    "{kind=square}.period_s": "Its period, s.",
    "{kind=square}.start_s": "When it starts, s.",
    "{kind=sines}.kind": '`"sines"`: a sum of sinusoids from `start_s` on.',
    "{kind=sines}.amplitudes": "Each sinusoid's amplitude, V (as many as `frequencies_hz`).",
    "{kind=sines}.frequencies_hz": "Each sinusoid's frequency, Hz.",
    "{kind=sines}.phases_deg": "Each sinusoid's phase, degrees (default 0 for each).",
    "{kind=sines}.start_s": "When they start, s.",
}

_PLANT = {
    "": "The discrete plant of the paper's eq. (1), "
    "$y(k+1) = -a_1 y(k) - \\dots + b_1 u(k) + \\dots$: "
    "`a`, `b` and `dt`, or a model printed in the paper by name (`paper`).",
    ".a": "The denominator's coefficients $a_1 \\dots a_n$ (without the leading 1).",
    ".b": "The numerator's coefficients $b_1 \\dots b_m$; $b_1$ must not be 0.",
    ".dt": "The sample time, s.",
    ".input_delay": "Extra whole samples of input delay before $b_1$.",
    ".paper": "A model printed in the paper, instead of `a`, `b` and `dt`: "
    '`"case-study-1"` (sec. 4.1, b in mm/V) or `"case-study-2"` (sec. 5).',
    ".b_scale": "With `paper` only: each coefficient of b times this (1e-3 turns mm/V into m/V).",
}

_INTERNAL_MODEL = {
    "": "The periodic internal model $D(q^{-1})$ of the disturbance observer (eqs. (6)-(12)).",
    ".period": "Samples per period N (needed with `harmonics`).",
    ".harmonics": "The harmonic numbers $h$ embedded, each $1 \\le h < N/2$ (below Nyquist); "
    "with `frequencies`, at most `controllers.riccati.MAX_HARMONICS` modes besides DC (the "
    "design's limit: a larger internal model is refused, naming it).",
    ".dc": "Include the DC mode $(1 - q^{-1})$.",
    ".frequencies": "Further modes, rad/sample, each in $(0, \\pi)$.",
    ".realization": '`"companion"` (the paper\'s form (11)-(12)) or `"modal"` '
    "(block-diagonal rotations, well conditioned with many modes).",
}

_DESIGN = {
    "": "The LQR weights, scalars that multiply identity matrices (the paper's, by default).",
    ".state_weight": "Q of the state feedback (paper: 1).",
    ".input_weight": "R of the state feedback (paper: 1).",
    ".observer_state_weight": "Q of the disturbance observer (paper: 1).",
    ".observer_input_weight": "R of the disturbance observer (paper: 0.1).",
}


def _under(prefix: str, table: dict[str, str]) -> dict[str, str]:
    return {prefix + key: text for key, text in table.items()}


_AXIS = "axes.{x,y,z}"

SCENARIO = {
    "scenario": "The run: its length, its seed, a description.",
    "scenario.description": "A line saying what the scenario is for (shown in the summary).",
    "scenario.plant": '`"gantry"`: the MuJoCo gantry (a transfer-function scenario says '
    '`"transfer-function"`).',
    "scenario.cycles": "The run's length in task cycles (2 s each by default); default 30 "
    "when neither this nor `duration_s` is given.",
    "scenario.duration_s": "The run's length in seconds, instead of `cycles`.",
    "scenario.seed": "The seed of the sensor noise (numpy's default_rng): the same seed, the "
    "same bits.",
    "noise": "The position sensors' electrical noise, added after the encoder.",
    "noise.std": "Standard deviation of each position sensor's white noise, m: by default "
    "the drives' own (`rig.drive`; on the servo drives none, the encoder's count being the "
    "measurement).",
    "task": "The pick-and-place cycle (gantry_sim.rig.task.TaskSpec; defaults are the rig's).",
    "task.conveyor_speed": "The belt's nominal speed, m/s (0.0575).",
    "task.cycle_period": "The task's cycle, s (2.0).",
    "task.control_dt": "The control period, s (0.01: every axis at 100 Hz).",
    "task.pick_x": "Where along X the part is picked, m from home (0.02875).",
    "task.pick_y": "Where across (Y) the part is picked, m from home (0.15).",
    "task.lift": "How far Z lifts between pick and place, m (0.01).",
    "task.pick_time": "When in the cycle the gripper meets the part, s (1.0).",
    "task.match_window": "How long X moves with the belt around the pick, s (0.1).",
    "task.capture_radius": "How near the gripper must come to a part to take it, m (0.004).",
    "axes": "Each axis's controller, model, rig effects and disturbance.",
    _AXIS: "One axis: x along the conveyor, y across it, z vertical.",
    f"{_AXIS}.controller": f"Its controller kind: {kinds_text()}, an installed plug-in's "
    f"name or an import path `{IMPORT_PATH_FORM}`.",
    f"{_AXIS}.rig": "Its effects (defaults: the rig's, models/README.md); with `[rig] ideal "
    "= true` none.",
    f"{_AXIS}.rig.coulomb_n": "Coulomb friction of the carriage, N (MuJoCo frictionloss).",
    f"{_AXIS}.rig.viscous_ns_per_m": "Viscous friction of the carriage, N s/m (joint damping).",
    f"{_AXIS}.rig.stribeck_n": "Static friction's excess over Coulomb, N.",
    f"{_AXIS}.rig.stribeck_velocity_m_s": "The Stribeck velocity, m/s.",
    f"{_AXIS}.rig.ripple_n": "The motor's force ripple (cogging) amplitude, N.",
    f"{_AXIS}.rig.ripple_pitch_m": "The ripple's period in the carriage's position, m.",
    f"{_AXIS}.rig.encoder_resolution_m": "The encoder's count, m: each reading is rounded to "
    "it before the noise (0: no rounding).",
    f"{_AXIS}.model": f"What its controller is designed from: {models_text(_STRING)}.",
    f"{_AXIS}.harmonics": f"For {joined(quoted(kinds_taking(HARMONICS_OPTION)), 'and')}: the "
    "harmonics of the cycle in the internal model, with DC (default 10).",
    f"{_AXIS}.params": f"Options of the kind: {options_text()}; a plug-in's own.",
    f"{_AXIS}.disturbance": _DISTURBANCE[""],
    **_under(f"{_AXIS}.disturbance", {k: v for k, v in _DISTURBANCE.items() if k}),
    "switch": "Controller switches: each hands an axis over to another kind at a time, "
    "bumpless (the incoming controller tracks the loop until then).",
    "switch[].axis": "The axis handed over.",
    "switch[].at_s": "When, s (within the run).",
    "switch[].controller": "The kind it is handed to.",
    "payload": "A payload change: a mass added to the gripper, unbalanced.",
    "payload.mass_kg": "The mass added, kg.",
    "payload.at_s": "When, s.",
    "rig": "The whole rig's effects.",
    "rig.ideal": "`true`: no friction, ripple or encoder resolution on any axis (the models' "
    "linear plant within the drives' force limit and DAC, which stay).",
    "rig.drive": f"The axes' drives: {_DRIVES} (models/README.md).",
    "belt": "The conveyor's speed over time; its nominal speed is `task.conveyor_speed`.",
    "belt.kind": '`"constant"`, `"step"` (by `change` at `at_s`), `"ramp"` (by `change` '
    'over `duration_s` from `at_s`) or `"wobble"` ($\\pm$`change`, period `period_s`).',
    "belt.change": "The relative change: the step's or ramp's size, the wobble's amplitude "
    "(-1 < change < 1).",
    "belt.at_s": "When the change starts, s.",
    "belt.duration_s": "The ramp's duration, s.",
    "belt.period_s": "The wobble's period, s.",
    "belt.encoder_resolution_m": "The belt encoder's count, m (at most 1 mm).",
}

LOOP_SCENARIO = {
    "scenario": "The run of a transfer-function plant (the paper's case studies).",
    "scenario.description": "A line saying what the scenario is for.",
    "scenario.plant": '`"transfer-function"`.',
    "scenario.steps": "The run's length in samples.",
    "scenario.output_unit": "The plant output's unit, for the summary's `units` (e.g. `mm`).",
    "scenario.input_unit": "The plant input's unit, for the summary's `units` (e.g. `V`).",
    "scenario.seed": "The seed of the output noise.",
    "scenario.axis": "The name the summary gives the loop.",
    "scenario.cycle_samples": "Samples per cycle, for the per-cycle figures.",
    "noise": "The output noise.",
    "noise.std": "Standard deviation of the white noise added to the output, in the output's unit.",
    **_under("plant", _PLANT),
    "controller": "The controller of the loop.",
    "controller.kind": joined(
        f'`"{k.name}"` ({"default: " if k.name == DEFAULT_KIND else ""}{k.summary})'
        for k in CATALOGUE.values()
        if k.model
    )
    + ".",
    "controller.lower": "The actuator's lower limit, in the input's unit.",
    "controller.upper": "The actuator's upper limit, in the input's unit.",
    **_under("controller.internal_model", _INTERNAL_MODEL),
    **_under("controller.design", _DESIGN),
    "reference": "The reference the loop tracks.",
    "reference{kind=constant}.kind": '`"constant"`.',
    "reference{kind=constant}.value": "Its value, in the output's unit.",
    "reference{kind=task}.kind": '`"task"`: the pick-and-place trajectory of an axis, sampled '
    "every `plant.dt`.",
    "reference{kind=task}.axis": "Which axis's trajectory.",
    "reference{kind=task}.scale": "The trajectory times this (1000 turns m into mm).",
    "disturbance": "An input disturbance, in the input's unit, added to the command.",
    **_under("disturbance", {k: v for k, v in _DISTURBANCE.items() if k}),
}
# The loop's disturbances are in the plant input's unit, not volts.
for _key in list(LOOP_SCENARIO):
    if _key.startswith("disturbance"):
        LOOP_SCENARIO[_key] = LOOP_SCENARIO[_key].replace(", V", ", in the input's unit")

MODEL_FILE = {
    **_under("plant", _PLANT),
    **_under("internal_model", _INTERNAL_MODEL),
    **_under("design", _DESIGN),
}

SWEEP = {
    "sweep": "What is swept: the scenario, its length, the seed.",
    "sweep.scenario": "A built-in scenario's name or a scenario file (relative to the spec's "
    "folder).",
    "sweep.description": "A line saying what the sweep is for.",
    "sweep.cycles": "Each case's length in cycles, instead of the scenario's.",
    "sweep.seed": "The sweep's seed: case i's random numbers come from "
    "`SeedSequence(seed).spawn(cases)[i]`.",
    "sweep.design": '`"nominal"` (the controllers designed from the nominal identified '
    'models) or `"reidentified"` (each perturbed rig identified first).',
    "grid": "The grid: each key a scenario key path (`axes.x.controller`, `noise.std`, "
    "`axes.*.controller` for every axis in step) and a list of values; the cartesian product "
    "is run.",
    "monte_carlo": "Random rigs for each grid point.",
    "monte_carlo.samples": "How many rigs each grid point runs.",
    # The rig's from its catalogue; the sweep's own (gantry_sim.sweep.parameters, a layer
    # above) named here, checked against the sweep's PARAMETERS by the test suite.
    "monte_carlo.parameters": "Each perturbed parameter ("
    + _rig_parameters(servo_only=False)
    + ", `x.friction`, `x.ripple` for each axis, and on the servo drives only "
    + _rig_parameters(servo_only=True)
    + "; `payload.mass_kg`, `belt.speed`, `noise.std`) and its distribution: `uniform` (`low`, "
    "`high`), `normal` "
    "(`mean`, `std`, optionally `low`, `high`), `lognormal` (`median`, `sigma`) or `choice` "
    "(`values`); `relative = true` makes a draw a factor of the nominal value.",
}

DESCRIPTIONS: dict[str, dict[str, str]] = {
    "scenario": SCENARIO,
    "loop-scenario": LOOP_SCENARIO,
    "model-file": MODEL_FILE,
    "sweep": SWEEP,
}
