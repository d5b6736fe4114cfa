"""A plug-in controller is untrusted code: whatever it raises or returns, or however it
exits, in its import, its factory or any method, a run ends in a defined state (a summary
naming the axis, the time and the plug-in's error, status.json saying so, exit 1 or 2, no
traceback), the Python API gives the run up to it, and a sweep gives the case its row."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

from controllers import ControllersError
from gantry_sim.cli import main
from gantry_sim.design.kinds import PluginError, build_plugin
from gantry_sim.output.rundir import read_status

ROOT = Path(__file__).resolve().parents[2]
PLUGINS = ROOT / "tests" / "data" / "plugins"
M = "misbehaving_plugins"


@pytest.fixture(autouse=True)
def on_path(monkeypatch):
    monkeypatch.syspath_prepend(str(PLUGINS))


def _run(capsys, tmp_path, *options):
    out = tmp_path / "out"
    code = main(["run", "pick-and-place", "--cycles", "1", "--out", str(out), *options])
    err = capsys.readouterr().err
    summary = out / "summary.json"
    return code, err, (json.loads(summary.read_text()) if summary.exists() else None), out


@pytest.mark.parametrize(
    ("option", "needle", "at"),
    [
        (f"x={M}:step_raises", "step() raised OSError: [Errno 28] no space left", 0.49),
        (f"x={M}:internals_raises", "internals raised OSError", 0.49),
        (f"x={M}:step_exits", "step() called sys.exit(3)", 0.49),
        (f"x={M}:step_exits_0", "step() called sys.exit(0)", 0.49),
        (f"x={M}:step_keyboard", "step() raised KeyboardInterrupt (no signal was received)", 0.49),
        (f"x={M}:reports_five", "have applied = 5.0 but step() returned 0.0", 0.0),
    ],
)
def test_a_plugin_that_fails_in_a_method_ends_the_run_with_its_summary(
    capsys, tmp_path, option, needle, at
):
    code, err, summary, out = _run(capsys, tmp_path, "--controller", option)
    assert code == 1, err
    assert "Traceback" not in err and "interrupted" not in err
    kind = option.partition("=")[2]
    assert f"plug-in controller '{kind}' on axis x" in err and needle in err
    assert summary is not None and summary["complete"] is False
    assert needle in summary["stopped"] and f"at t = {at:.2f} s" in summary["stopped"]
    # What ran before the fault is kept: the summary's time and the series agree.
    assert summary["sim_time_s"] == pytest.approx(at)
    assert read_status(out)["state"] == "stopped"
    assert needle in read_status(out)["reason"]


def test_a_plugin_whose_track_or_reset_fails_ends_the_run(capsys, tmp_path):
    # Switched in at 1.5 s: it tracks the loop from the start, and fails at its 50th track().
    code, err, summary, out = _run(capsys, tmp_path, "--switch", f"x={M}:track_raises@1.5")
    assert code == 1 and "Traceback" not in err
    assert "track() raised OSError" in summary["stopped"] and "at t = 0.49 s" in summary["stopped"]
    # Its reset() fails when the run is built.
    code, err, summary, out = _run(capsys, tmp_path, "--controller", f"y={M}:reset_raises")
    assert code == 1 and "Traceback" not in err
    assert f"plug-in controller '{M}:reset_raises' on axis y: reset() raised OSError" in err
    assert summary["complete"] is False and "reset() raised OSError" in summary["stopped"]
    assert read_status(out)["state"] == "stopped"


@pytest.mark.parametrize(
    ("value", "needle"),
    [
        ("string", "returned '1.0' (a str)"),
        ("none", "returned None (a NoneType)"),
        ("complex", "returned (1+0j) (a complex)"),
        ("array", "returned array([1.]) (a ndarray)"),
        ("true", "returned True (a bool)"),
        ("nan", "returned nan; the command must be finite"),
    ],
)
def test_a_step_that_returns_no_command_ends_the_run_naming_the_plugin(
    capsys, tmp_path, value, needle
):
    scenario = tmp_path / "returns.toml"
    scenario.write_text(
        f'[scenario]\ncycles = 1\n[axes.z]\ncontroller = "{M}:returns"\n'
        f'params = {{ value = "{value}" }}\n'
    )
    out = tmp_path / "out"
    code = main(["run", str(scenario), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err
    assert f"plug-in controller '{M}:returns' on axis z: step() {needle}" in err
    summary = json.loads((out / "summary.json").read_text())
    assert needle in summary["stopped"] and "at t = 0.00 s" in summary["stopped"]


@pytest.mark.parametrize(
    ("option", "needle"),
    [
        (f"x={M}:factory_exits", f"controller '{M}:factory_exits' for axis x: the factory "),
        ("x=exits_at_import:factory", "importing module 'exits_at_import' failed: it called "),
        (f"x={M}:nan_dt", "with dt = nan; it must be the control period"),
    ],
)
def test_a_plugin_that_exits_at_import_or_in_its_factory_is_bad_input(
    capsys, tmp_path, option, needle
):
    sys.modules.pop("exits_at_import", None)
    code, err, _, _ = _run(capsys, tmp_path, "--controller", option)
    assert code == 2, err
    assert needle in err and "Traceback" not in err
    if "exits" in option:
        assert "sys.exit(" in err


def test_run_gantry_gives_the_run_up_to_a_plugins_fault():
    from gantry_sim.design.kinds import default_controllers
    from gantry_sim.rig.run import GantryRunError, run_gantry

    controllers = default_controllers()
    controllers["y"] = build_plugin(f"{M}:step_exits", "y")
    with pytest.raises(GantryRunError) as caught:
        run_gantry(controllers, cycles=1)
    assert "step() called sys.exit(3)" in str(caught.value)
    assert caught.value.partial.time.size == 49  # the periods before the failing one
    assert all(math.isfinite(v) for v in caught.value.partial.axes["x"].error)
    from gantry_sim.design.kinds import PluginFault

    c = build_plugin(f"{M}:internals_raises", "z")
    with pytest.raises(PluginFault) as fault:
        for _ in range(50):  # it fails at its 50th
            _ = c.internals
    assert isinstance(fault.value, ControllersError)
    with pytest.raises(PluginError, match=r"the factory called sys\.exit\(4\)"):
        build_plugin(f"{M}:factory_exits", "x")


SWEEP = """
[sweep]
scenario = "pick-and-place"
cycles = 1
seed = 7
[grid]
"axes.x.controller" = ["{kinds}"]
[monte_carlo]
samples = 1
"""


def test_a_plugin_that_exits_in_a_sweep_case_gets_an_error_row(capsys, tmp_path):
    kinds = '", "'.join(
        [f"{M}:step_exits", f"{M}:step_exits_0", "pid", f"{M}:factory_exits", f"{M}:step_keyboard"]
    )
    spec = tmp_path / "sweep.toml"
    spec.write_text(SWEEP.format(kinds=kinds))
    out = tmp_path / "sweep"
    code = main(["sweep", str(spec), "--out", str(out), "--no-plots", "--workers", "2"])
    err = capsys.readouterr().err
    assert code == 0, err
    from gantry_sim.sweep.results import read_results

    _, rows = read_results(out / "results.csv")
    assert [r["status"] for r in rows] == ["error", "error", "ok", "error", "error"]
    assert "step() called sys.exit(3)" in rows[0]["message"]
    assert "step() called sys.exit(0)" in rows[1]["message"]
    assert "the factory called sys.exit(4)" in rows[3]["message"]
    assert "KeyboardInterrupt (no signal was received)" in rows[4]["message"]
    assert read_status(out)["state"] == "complete"


def test_rrd_onto_a_plugins_source_file_is_refused(capsys, tmp_path, monkeypatch):
    source = tmp_path / "mine_plugin.py"
    text = "from duck_plugins import with_track as factory\n"
    source.write_text(text)
    monkeypatch.syspath_prepend(str(tmp_path))
    code, err, summary, _ = _run(
        capsys, tmp_path, "--controller", "y=mine_plugin:factory", "--rrd", str(source)
    )
    assert code == 2 and "is an input of the run; it would be overwritten" in err
    assert source.read_text() == text and summary is None


def test_a_run_onto_a_sweeps_directory_is_refused(capsys, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    status = json.dumps({"state": "complete", "kind": "sweep", "pid": 1})
    (out / "status.json").write_text(status)
    (out / "sweep.json").write_text("{}")
    (out / "results.csv").write_text("case,status\n")
    code = main(["run", "pick-and-place", "--cycles", "1", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and f"--out {out} holds a sweep (sweep.json, results.csv)" in err
    assert (out / "status.json").read_text() == status
    assert sorted(p.name for p in out.iterdir()) == ["results.csv", "status.json", "sweep.json"]
