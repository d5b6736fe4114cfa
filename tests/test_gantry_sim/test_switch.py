"""Scheduled controller switches are bumpless."""

import json

import numpy as np
import pytest

from gantry_sim.cli import main
from gantry_sim.design.kinds import build_controller
from gantry_sim.rig import Switch, run_gantry
from gantry_sim.rig.mjcf import AXES


def _run(kind, bumpless):
    controllers = {a: build_controller("nmss", a) for a in AXES}
    switch = Switch("x", 11.0, build_controller(kind, "x"), name=kind, bumpless=bumpless)
    return run_gantry(controllers, cycles=7, switches=[switch])


@pytest.mark.parametrize("kind", ["pid", "plugin-rc", "minimal", "nmss-paper"])
def test_switch_is_bumpless(kind):
    run = _run(kind, bumpless=True)
    (record,) = run.switches
    assert record.axis == "x" and record.time == pytest.approx(11.0)
    applied = run.axes["x"].applied
    # The bound: a quarter of the largest sample-to-sample change of the command in the run
    # before the switch (after the first cycle), about 0.08 V here.
    normal = np.max(np.abs(np.diff(applied[200:1100])))
    assert record.command_jump < 0.25 * normal and record.bumpless
    # The same switch to a controller that starts cold jumps by about 0.7 V, and says so.
    (cold,) = _run(kind, bumpless=False).switches
    assert cold.command_jump > 50 * record.command_jump and cold.command_jump > normal
    assert not cold.bumpless
    assert run.counts.picked == 7


def test_switch_option_reports_the_jump(tmp_path):
    assert (
        main(
            [
                "run",
                "pick-and-place",
                "--cycles",
                "6",
                "--switch",
                "x=pid@11",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    (switch,) = json.loads((tmp_path / "summary.json").read_text())["switches"]
    assert switch["axis"] == "x" and switch["change"] == "nmss -> pid"
    assert switch["command_jump"] < 0.02


def test_bad_switch_option_is_refused(capsys):
    assert main(["run", "pick-and-place", "--switch", "x=pid"]) == 2
    assert "must be AXIS=KIND@SECONDS" in capsys.readouterr().err
