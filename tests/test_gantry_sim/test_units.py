"""summary.json names the unit of every figure (issue 15 item 4)."""

import json

import pytest

from gantry_sim.cli import main

# Entries that are not figures of a unit: names, flags, identifiers, texts.
NOT_FIGURES = {"seed", "complete", "stopped", "scenario", "controllers", "notes", "recording"}


def _numbers(value, path=()):
    """(path, value) of every number in ``value``, list items and dict keys of per-axis
    tables collapsed to their table ("axes", "x", "rms_error" -> ("axes", "rms_error"))."""
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _numbers(v, (*path, k))
    elif isinstance(value, list):
        for v in value:
            yield from _numbers(v, path)
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        yield path, value


def _unit(units, path):
    top, *rest = path
    entry = units[top]
    if top == "axes":  # the per-axis table, the same for every axis
        return entry[rest[-1]]
    if isinstance(entry, dict):
        return entry[rest[-1]]
    return entry


def _check_units(summary):
    units = summary["units"]
    seen = 0
    for path, _ in _numbers(summary):
        if path[0] in NOT_FIGURES or path[0] == "units":
            continue
        unit = _unit(units, path)
        assert isinstance(unit, str) and unit, path
        seen += 1
    assert seen >= 10
    return units


def _run(tmp_path, *args):
    assert main(["run", *args, "--out", str(tmp_path)]) == 0
    return json.loads((tmp_path / "summary.json").read_text())


def test_a_gantry_summary_names_every_unit(tmp_path):
    summary = _run(tmp_path, "pick-and-place", "--cycles", "2", "--switch", "x=pid@1")
    units = _check_units(summary)
    assert units["axes"] == {
        "rms_error": "m",
        "rms_error_by_cycle": "m",
        "steady_rms_error": "m",
        "max_abs_error": "m",
        "max_abs_command": "V",
        "saturated_fraction": "1 (fraction of samples)",
    }
    assert units["switches"] == {"time_s": "s", "command_jump": "V"}
    assert units["sim_time_s"] == units["loop_s"] == "s" and units["task"] == "parts"


@pytest.mark.parametrize(
    ("scenario", "output", "command"),
    [("case-study-1", "mm", "V"), ("case-study-2", "plant units (output)", "plant units (input)")],
)
def test_a_transfer_function_summary_names_the_plants_units_or_says_plant_units(
    tmp_path, scenario, output, command
):
    units = _check_units(_run(tmp_path, scenario))
    assert units["axes"]["rms_error"] == units["axes"]["max_abs_error"] == output
    assert units["axes"]["max_abs_command"] == command
    assert units["spectral_radius"] == "1" and units["sim_time_s"] == "s"


def test_a_scenario_names_its_plants_units(tmp_path):
    from gantry_sim.config.scenario import ScenarioError, load_scenario

    text = (
        '[scenario]\nplant = "transfer-function"\nsteps = 10\n{units}\n'
        '[plant]\npaper = "case-study-2"\n'
    )
    path = tmp_path / "tf.toml"
    path.write_text(text.format(units='output_unit = "um"\ninput_unit = "A"'))
    sc = load_scenario(path)
    assert (sc.output_unit, sc.input_unit) == ("um", "A")
    path.write_text(text.format(units='output_unit = " "'))
    with pytest.raises(ScenarioError, match=r"scenario\.output_unit must be a unit"):
        load_scenario(path)
    path.write_text(text.format(units="input_unit = 3"))
    with pytest.raises(ScenarioError, match=r"scenario\.input_unit must be a string"):
        load_scenario(path)
