"""The Python API refuses what the command line refuses, with errors naming the value; a
run's length in seconds rounds up to whole control periods; a signal that breaks an import
is still an interrupt."""

from __future__ import annotations

import json
import math
import os
import signal

import pytest

from gantry_sim.cli import main
from gantry_sim.config.scenario import ScenarioError, load_scenario
from gantry_sim.design.kinds import default_controllers
from gantry_sim.rig.effects import Switch
from gantry_sim.rig.run import run_gantry


@pytest.fixture(scope="module")
def controllers():
    return default_controllers()


def test_durations_round_up_to_whole_control_periods():
    from gantry_sim.rig.task import duration_samples

    assert duration_samples(0.005, 0.01) == 1
    assert duration_samples(0.0049, 0.01) == 1
    assert duration_samples(0.3, 0.01) == 30  # 0.3 / 0.01 = 30.000000000000004
    assert duration_samples(0.011, 0.01) == 2
    assert duration_samples(0.0, 0.01) == 0


@pytest.mark.parametrize("duration", ["0.005", "0.0049"])
def test_a_scenario_of_less_than_a_period_runs_one(tmp_path, capsys, duration):
    path = tmp_path / "short.toml"
    path.write_text(f"[scenario]\nduration_s = {duration}\n")
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sim_time_s"] == pytest.approx(0.01)
    assert (out / "series.f64").stat().st_size == 8 * 37


def test_a_scenario_beyond_the_longest_run_is_refused(tmp_path):
    path = tmp_path / "long.toml"
    path.write_text("[scenario]\nduration_s = 1e9\n")
    with pytest.raises(ScenarioError, match="must be > 0 and at most 100000000 control periods"):
        load_scenario(path)


@pytest.mark.parametrize(
    ("kwargs", "error", "needle"),
    [
        ({"cycles": 1.5}, TypeError, "cycles must be a whole number (an int); got 1.5"),
        ({"cycles": "2"}, TypeError, "cycles must be a whole number (an int); got '2'"),
        ({"cycles": True}, TypeError, "got True"),
        ({"cycles": 0}, ValueError, "at least one control period; got 0 cycles"),
        ({"duration": "1"}, TypeError, "duration must be a number of seconds; got '1'"),
        ({"duration": math.nan}, ValueError, "duration must be finite"),
    ],
)
def test_run_gantry_refuses_a_length_of_the_wrong_type(controllers, kwargs, error, needle):
    with pytest.raises(error) as caught:
        run_gantry(controllers, **kwargs)
    assert needle in str(caught.value)


@pytest.mark.parametrize("at", [math.nan, -1.0, 2.0, 5.0])
def test_run_gantry_refuses_a_switch_outside_the_run(at):
    from gantry_sim.design.kinds import build_controller

    with pytest.raises(ValueError, match=r"is not inside the run, which lasts 2 s"):
        run_gantry(
            default_controllers(),
            cycles=1,
            switches=[Switch("x", at, build_controller("pid", "x"))],
        )


def test_one_controller_instance_for_two_axes_is_refused(controllers):
    shared = dict(controllers, y=controllers["x"])
    with pytest.raises(ValueError, match="axes x and y are given the same controller instance"):
        run_gantry(shared, cycles=1)


def test_a_signal_that_breaks_an_import_is_an_interrupt(tmp_path, capsys, monkeypatch):
    # MuJoCo's import, interrupted by Ctrl-C, fails with "ImportError: initialization failed".
    from gantry_sim.cli import run as run_command

    def interrupted_import(args, scenario, t0):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(10**6):  # the handler runs at the next bytecode
                pass
        except KeyboardInterrupt:
            raise ImportError("initialization failed") from None
        raise AssertionError("no interrupt")

    monkeypatch.setattr(run_command, "_gantry", interrupted_import)
    code = main(["run", "pick-and-place", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 130 and "interrupted by SIGINT" in err
    assert "Traceback" not in err and "ImportError" not in err


def test_a_plugin_designed_for_another_axis_is_refused(controllers):
    import sys
    from pathlib import Path

    from gantry_sim.design.kinds import build_plugin

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "data" / "plugins"))
    try:
        for_y = build_plugin("duck_plugins:with_track", "y")
    finally:
        sys.path.pop(0)
    with pytest.raises(ValueError, match="the x controller was designed for axis y"):
        run_gantry(dict(controllers, x=for_y), cycles=1)
    with pytest.raises(ValueError, match="the x controller was designed for axis y"):
        run_gantry(controllers, cycles=1, switches=[Switch("x", 1.0, for_y)])


def test_an_unforeseen_error_is_one_line_and_debug_shows_its_traceback(
    tmp_path, capsys, monkeypatch
):
    from gantry_sim.cli import run as run_command

    def broken(args, scenario, t0):
        raise RuntimeError("a bug of the project's own")

    monkeypatch.setattr(run_command, "_gantry", broken)
    argv = ["run", "pick-and-place", "--out", str(tmp_path / "out")]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "internal error: RuntimeError: a bug of the project's own" in err
    assert "--debug shows the traceback" in err and "Traceback" not in err
    with pytest.raises(RuntimeError, match="a bug of the project's own"):
        main([*argv, "--debug"])


def test_a_builtin_controller_designed_for_another_axis_is_refused():
    # Its model and drive limits are X's: on Y it would drive Y with X's design.
    from gantry_sim import build_controller, default_controllers, run_gantry
    from gantry_sim.rig import Switch

    controllers = default_controllers()
    with pytest.raises(ValueError, match="designed for axis x"):
        run_gantry({**controllers, "y": build_controller("pid", "x")}, cycles=1)
    with pytest.raises(ValueError, match="designed for axis x"):
        run_gantry(controllers, cycles=1, switches=[Switch("y", 0.5, build_controller("pid", "x"))])
    with pytest.raises(ValueError, match="designed for axis z"):
        run_gantry({**default_controllers(), "x": default_controllers()["z"]}, cycles=1)
