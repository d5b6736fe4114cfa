"""Scenario files: built-ins, validation, and the disturbance-rejection scenario."""

import json

import numpy as np
import pytest

from gantry_sim.cli import main
from gantry_sim.config.scenario import BUILTIN_SCENARIOS, ScenarioError, load_scenario


def test_builtin_scenarios_load():
    assert {"pick-and-place", "disturbance-rejection", "case-study-1", "case-study-2"} <= set(
        BUILTIN_SCENARIOS
    )
    for name in BUILTIN_SCENARIOS:
        scenario = load_scenario(name)
        assert scenario.name == name and scenario.description


def test_disturbances_are_the_described_signals():
    d = load_scenario("disturbance-rejection").disturbances
    assert d["x"](9.99) == 0.0 and d["x"](10.0) == 0.5
    assert d["y"](20.5) == 0.3 and d["y"](21.5) == -0.3
    assert d["z"](0.25) == pytest.approx(0.2 * np.sin(np.pi / 4) + 0.1 * np.sin(3 * np.pi / 4))


GOOD = """
[scenario]
description = "test"
cycles = 2
[axes.x]
controller = "nmss"
"""


@pytest.mark.parametrize(
    "text,needle",
    [
        (
            GOOD + "[extra]\n",
            "unknown table [extra]; known: axes, belt, noise, payload, rig, scenario, switch, task",
        ),
        (GOOD.replace("cycles = 2", "cycles = 2\nspeed = 3"), "unknown key scenario.speed"),
        (
            GOOD.replace('"nmss"', '"lqg"'),
            "axes.x.controller must be one of nmss, nmss-paper, minimal, pid, plugin-rc, pid-ff; "
            'got "lqg"',
        ),
        (GOOD.replace("cycles = 2", "cycles = 0"), "scenario.cycles must be positive"),
        (GOOD.replace("cycles = 2", "cycles = 2.5"), "scenario.cycles must be a whole number"),
        (GOOD + "[axes.w]\n", "unknown key axes.w"),
        (GOOD + 'disturbance = { kind = "ramp" }\n', "kind must be one of step, square, sines"),
        (GOOD + 'disturbance = { kind = "step", amp = 1 }\n', "unknown key axes.x.disturbance.amp"),
        (GOOD + "[task]\ncycle_period = 2.005\n", "whole number (>= 4) of control periods"),
        (
            GOOD + '[[switch]]\naxis = "x"\nat_s = -1\ncontroller = "pid"\n',
            "switch[0].at_s must be >= 0",
        ),
        ("[scenario\n", "not valid TOML"),
    ],
)
def test_bad_scenarios_name_the_file_and_the_key(tmp_path, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(path) in str(info.value) and needle in str(info.value)


def test_unknown_scenario_name_lists_the_builtins():
    with pytest.raises(
        ScenarioError,
        match=(
            "built-in: belt-speed-step, belt-speed-wobble, case-study-1, case-study-2, "
            "disturbance-rejection, pick-and-place, pick-and-place-ideal"
        ),
    ):
        load_scenario("pick-n-place")


def test_a_scenario_file_runs_with_its_switch(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(GOOD + '[[switch]]\naxis = "x"\nat_s = 3.0\ncontroller = "pid"\n')
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["scenario"] == "mine" and summary["sim_time_s"] == pytest.approx(4.0)
    assert summary["switches"][0]["change"] == "nmss -> pid"


@pytest.mark.slow
def test_disturbance_rejection_recovers_on_every_axis(tmp_path):
    assert main(["run", "disturbance-rejection", "--out", str(tmp_path)]) == 0
    axes = json.loads((tmp_path / "summary.json").read_text())["axes"]
    x = np.array(axes["x"]["rms_error_by_cycle"])
    assert x[5] > 1e-3 and np.all(x[8:] < 20e-6)  # the step at 10 s, rejected in 3 cycles
    z = np.array(axes["z"]["rms_error_by_cycle"])
    assert np.all(z[4:15] < 30e-6)  # harmonics 1 and 3, in the internal model
    # The 50 g payload at 30 s (cycle 16): 66 um in its cycle, then back to 19 to 22 um within
    # two cycles (measured on the servo drives; 13.6 um before it).
    assert max(z[15:17]) > 1.15 * z[13] and np.all(z[17:] < 25e-6)
    y = np.array(axes["y"]["rms_error_by_cycle"])
    # The square wave from 20 s: its harmonics above the model's tenth remain (about 0.17 mm).
    assert y[10] > 4 * y[13] and np.all(y[13:] < 250e-6)


def test_case_study_2_scenario_runs_the_papers_loop(tmp_path):
    from gantry_sim.paper.case_studies import case_study_2

    for kind in ("nmss", "minimal"):
        out = tmp_path / kind
        assert (
            main(
                [
                    "run",
                    "case-study-2",
                    "--controller",
                    f"plant={kind}",
                    "--out",
                    str(out),
                    "--rrd",
                    str(out / "run.rrd"),
                ]
            )
            == 0
        )
        summary = json.loads((out / "summary.json").read_text())
        assert summary["controllers"] == {"plant": kind} and summary["task"] is None
    _, series = case_study_2(seed=0)
    # The scenario is the reproduction's noisy run: same loop, same noise, same numbers.
    nmss = json.loads((tmp_path / "nmss" / "summary.json").read_text())["axes"]["plant"]
    assert nmss["max_abs_error"] == pytest.approx(np.max(np.abs(series[("noisy", "nmss")].error)))
    minimal = json.loads((tmp_path / "minimal" / "summary.json").read_text())["axes"]["plant"]
    assert minimal["max_abs_error"] > 2 * nmss["max_abs_error"]


def test_case_study_1_scenario_tracks_the_x_trajectory(tmp_path):
    assert main(["run", "case-study-1", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    x = summary["axes"]["x"]
    assert summary["spectral_radius"] == pytest.approx(0.7318, abs=1e-4)
    assert len(x["rms_error_by_cycle"]) == 20
    # mm: the loop (radius 0.73) learns within the first cycle; with the 0.01 mm noise and the
    # trajectory's harmonics beyond the fundamental, every cycle stays near 0.05 mm.
    assert max(x["rms_error_by_cycle"]) < 0.08


def test_transfer_function_scenario_refuses_gantry_options(capsys):
    assert main(["run", "case-study-2", "--controller", "x=pid"]) == 2
    assert "must be plant=KIND" in capsys.readouterr().err


def test_an_axis_can_be_designed_from_its_reference_model(tmp_path):
    path = tmp_path / "ref.toml"
    path.write_text(GOOD.replace('controller = "nmss"', 'controller = "nmss"\nmodel = "reference"'))
    assert load_scenario(path).models == {"x": "reference"}
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 0
    bad = tmp_path / "bad.toml"
    bad.write_text(GOOD.replace('controller = "nmss"', 'controller = "nmss"\nmodel = "true"'))
    with pytest.raises(
        ScenarioError, match=r'axes\.x\.model must be one of identified, reference; got "true"'
    ):
        load_scenario(bad)


def test_controller_params_reach_the_controller(tmp_path):
    path = tmp_path / "pid.toml"
    path.write_text(
        GOOD.replace('controller = "nmss"', 'controller = "pid"\nparams = { kp = 50.0, ki = 0.0 }')
    )
    assert load_scenario(path).params == {"x": {"kp": 50.0, "ki": 0.0}}
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 0
    bad = tmp_path / "bad.toml"
    bad.write_text(
        GOOD.replace('controller = "nmss"', 'controller = "pid"\nparams = { gain = 1.0 }')
    )
    assert main(["run", str(bad), "--out", str(tmp_path / "out2")]) == 2


def test_kind_options_override_the_defaults():
    from gantry_sim.design.kinds import build_controller

    assert build_controller("pid", "x", kp=50.0).gains["kp"] == 50.0
    rc = build_controller("plugin-rc", "x", gain=0.7, lead=1)
    assert rc.gain == 0.7 and rc.lead == 1
    with pytest.raises(ValueError, match="option lead of 'plugin-rc' must be a whole number"):
        build_controller("plugin-rc", "x", lead=4.0)
    with pytest.raises(ValueError, match="takes no option 'kp'"):
        build_controller("nmss", "x", kp=1.0)
    with pytest.raises(
        ValueError, match="known: nmss, nmss-paper, minimal, pid, plugin-rc, pid-ff"
    ):
        build_controller("lqg", "x")
