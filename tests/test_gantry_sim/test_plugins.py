"""Controllers by import path and by plug-in (issue 15 item 1): the example lead-lag of
examples/lead_lag.py from a scenario file, an import path and an entry point; the interface
check's errors; bumpless and cold switches."""

import json
import math
import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from controllers import Controller, DiscretePlant, Limits
from gantry_sim.config.scenario import ScenarioError, load_scenario
from gantry_sim.design.kinds import (
    ColdSwitchWarning,
    PluginController,
    PluginError,
    build_controller,
    check_kind,
    design_model,
    drive_limits,
)
from gantry_sim.design.names import ENTRY_POINT_GROUP, plugin_names
from gantry_sim.runs.gantry import gantry_summary, plan_gantry, run_plan

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
PLUGINS = ROOT / "tests" / "data" / "plugins"


@pytest.fixture
def on_path(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLES))
    monkeypatch.syspath_prepend(str(PLUGINS))


def _entry_point_dir(root: Path, name: str = "lead-lag", value: str = "lead_lag:factory") -> Path:
    """A distribution as installed on a sys.path entry: NAME.dist-info with METADATA and the
    entry_points.txt that registers ``name`` under gantry_sim.controllers."""
    info = root / "gantry_lead_lag_test-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: gantry-lead-lag-test\nVersion: 0.1\n"
    )
    (info / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\n{name} = {value}\n")
    return root


def _scenario(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "plugin.toml"
    path.write_text(text)
    return path


def _run(scenario, **overrides):
    plan = plan_gantry(scenario, **overrides)
    result = run_plan(plan)
    assert result.stopped is None
    return gantry_summary(plan, result, wall_s=1.0)


def _cli(tmp_path, *args, pythonpath=()):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([*map(str, pythonpath), env.get("PYTHONPATH", "")])
    out = tmp_path / "out"
    run = subprocess.run(
        [sys.executable, "-m", "gantry_sim", "run", *args, "--out", str(out)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
    )
    summary = out / "summary.json"
    return run, (json.loads(summary.read_text()) if summary.exists() else None)


def _tracks_x(summary, rms_bound=0.01):
    """The lead-lag holds X on the pick-and-place trajectory: a few mm, not growing."""
    x = summary["axes"]["x"]
    by_cycle = x["rms_error_by_cycle"]
    assert all(math.isfinite(v) for v in by_cycle)
    assert x["rms_error"] < rms_bound and x["max_abs_error"] < 2 * rms_bound
    assert by_cycle[-1] <= 1.5 * by_cycle[0]
    assert x["saturated_fraction"] < 0.05


# --- The example, three ways ------------------------------------------------------------------


def test_the_example_is_a_controller_with_track(on_path):
    from lead_lag import LeadLagController, factory

    c = factory(axis="x", plant=design_model("x"), limits=drive_limits("x"), params={})
    assert isinstance(c, LeadLagController) and isinstance(c, Controller)
    assert c.dt == pytest.approx(0.01) and c.limits == drive_limits("x")
    # Gain 1 at the 3 Hz crossover on the design model, the loop as designed.
    plant = design_model("x")
    w = 2 * math.pi * 3.0
    s = 1j * w
    shape = c.kp * (1 + c.wi / s) * (1 + s / c.wz) / (1 + s / c.wp)
    assert abs(plant.frequency_response([w * plant.dt])[0] * shape) == pytest.approx(1.0)
    # track() makes the next command continue the applied one (bumpless).
    c.reset()
    for _ in range(50):
        c.track(0.001, 0.0, 1.5)
    assert abs(c.step(0.001, 0.0) - 1.5) < 0.05
    # Snapshot and restore give the same next command.
    snap = c.snapshot()
    u1 = c.step(0.002, 0.0)
    c.restore(snap)
    assert c.step(0.002, 0.0) == u1
    with pytest.raises(ValueError, match="takes no option 'gain'"):
        factory(axis="x", plant=plant, limits=drive_limits("x"), params={"gain": 2.0})


def test_the_lead_lag_from_a_scenario_file_drives_x(on_path):
    scenario = load_scenario(EXAMPLES / "lead_lag_x.toml")
    assert scenario.controllers["x"] == "lead_lag:factory"
    assert scenario.params["x"] == {"crossover_hz": 3.0, "lead_ratio": 4}
    assert scenario.switches == (("y", 2.0, "lead_lag:factory"),)
    summary = _run(scenario)
    assert summary["controllers"] == {"x": "lead_lag:factory", "y": "nmss", "z": "nmss"}
    _tracks_x(summary)
    (switch,) = summary["switches"]
    assert switch["change"] == "nmss -> lead_lag:factory" and switch["bumpless"] is True


def test_an_import_path_on_the_command_line_and_a_bumpless_switch_to_it(tmp_path):
    run, summary = _cli(
        tmp_path,
        "pick-and-place",
        "--cycles",
        "3",
        "--controller",
        "x=lead_lag:factory",
        "--switch",
        "y=lead_lag:factory@2",
        pythonpath=[EXAMPLES],
    )
    assert run.returncode == 0, run.stderr
    assert summary["controllers"]["x"] == "lead_lag:factory"
    _tracks_x(summary)
    (switch,) = summary["switches"]
    assert switch["change"] == "nmss -> lead_lag:factory" and switch["axis"] == "y"
    assert switch["bumpless"] is True
    assert switch["command_jump"] < 0.05  # V: the lead-lag tracked the loop until then


def test_an_entry_point_by_name(tmp_path, monkeypatch, on_path):
    site = _entry_point_dir(tmp_path / "site")
    assert "lead-lag" not in plugin_names()
    with pytest.raises(PluginError, match="unknown kind 'lead-lag'; known: nmss,"):
        check_kind("lead-lag")
    monkeypatch.syspath_prepend(str(site))
    assert "lead-lag" in plugin_names()
    assert check_kind("lead-lag") == "lead-lag"
    from lead_lag import LeadLagController

    # Every plug-in is wrapped (its faults named), a Controller subclass too.
    built = build_controller("lead-lag", "x")
    assert isinstance(built, PluginController) and isinstance(built.inner, LeadLagController)
    summary = _run(load_scenario("pick-and-place"), cycles=3, controllers=["x=lead-lag"])
    assert summary["controllers"]["x"] == "lead-lag"
    _tracks_x(summary)


def test_an_entry_point_from_a_scenario_file_and_the_command_line(tmp_path):
    site = _entry_point_dir(tmp_path / "site")
    path = _scenario(
        tmp_path,
        """
[scenario]
cycles = 2
[axes.x]
controller = "lead-lag"
params = { crossover_hz = 3.0 }
[[switch]]
axis = "z"
at_s = 1.0
controller = "lead-lag"
""",
    )
    run, summary = _cli(tmp_path, str(path), pythonpath=[site, EXAMPLES])
    assert run.returncode == 0, run.stderr
    assert summary["controllers"]["x"] == "lead-lag"
    assert summary["switches"][0]["change"] == "nmss -> lead-lag"
    assert summary["switches"][0]["bumpless"] is True
    # Without the distribution on the path the name is unknown: the scenario is bad input.
    run, _ = _cli(tmp_path, str(path), pythonpath=[EXAMPLES])
    assert run.returncode == 2
    assert "axes.x.controller must be one of" in run.stderr and '"lead-lag"' in run.stderr
    assert ENTRY_POINT_GROUP in run.stderr


def test_a_broken_entry_point_names_its_value(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(_entry_point_dir(tmp_path, "broken", "no_such_mod:factory")))
    with pytest.raises(PluginError, match=r"'broken' \(entry point no_such_mod:factory\): cannot "
                       r"import module 'no_such_mod'"):  # fmt: skip
        build_controller("broken", "x")


# --- The factory's arguments and the interface ------------------------------------------------


def test_the_factory_gets_the_axis_its_design_model_the_limits_and_the_params(tmp_path, on_path):
    import duck_plugins

    duck_plugins.SEEN.clear()
    path = _scenario(
        tmp_path,
        """
[scenario]
cycles = 1
[axes.y]
controller = "duck_plugins:seen"
model = "reference"
params = { gain = 2.5, taps = [1, 2, 3], name = "a", on = true, nested_ok = 3 }
""",
    )
    plan = plan_gantry(load_scenario(path))
    from gantry_sim.runs.gantry import build_env

    env = build_env(plan)
    (call,) = duck_plugins.SEEN
    assert call["axis"] == "y"
    assert isinstance(call["plant"], DiscretePlant) and call["plant"] == design_model(
        "y", "reference"
    )
    assert call["limits"] == drive_limits("y") and isinstance(call["limits"], Limits)
    assert call["params"] == {
        "gain": 2.5,
        "taps": (1, 2, 3),
        "name": "a",
        "on": True,
        "nested_ok": 3,
    }
    assert isinstance(env.controllers["y"], PluginController)


@pytest.mark.parametrize(
    ("params", "needle"),
    [
        (
            "{ t = { a = 1 } }",
            "axes.x.params.t must be a number, true or false, a string or a list",
        ),
        ("{ g = nan }", "axes.x.params.g must be a finite number"),
        (
            "{ g = [1, { a = 1 }] }",
            "axes.x.params.g[1] must be a number, true or false, or a string",
        ),
        ("3", "axes.x.params must be a table"),
    ],
)
def test_a_plugins_params_are_a_table_of_scalars_and_lists(tmp_path, params, needle):
    path = _scenario(tmp_path, f'[axes.x]\ncontroller = "duck_plugins:seen"\nparams = {params}\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert needle in str(info.value) and str(path) in str(info.value)


@pytest.mark.parametrize(
    ("kind", "needle"),
    [
        ("duck_plugins:missing_step", "is not a controllers.Controller and lacks step, internals"),
        ("duck_plugins:wrong_dt", "with dt = 0.02; it must be the control period, 0.01 s"),
        ("duck_plugins:wrong_limits", "whose limits is a tuple, not a controllers.Limits"),
        ("duck_plugins:raises", "the factory raised ValueError: no design for x with {}"),
        ("duck_plugins:not_callable", "duck_plugins:not_callable is a int, not a callable factory"),
        ("duck_plugins:nothere", "module 'duck_plugins' has no attribute 'nothere'"),
        (
            "duck_plugins:SEEN.append.x",
            "has no attribute 'SEEN.append.x' (duck_plugins.SEEN.append",
        ),
        ("no_such_package.mod:factory", "cannot import module 'no_such_package.mod'"),
    ],
)
def test_interface_errors_name_the_kind_and_what_is_wrong(on_path, kind, needle):
    with pytest.raises(PluginError) as info:
        build_controller(kind, "x")
    assert needle in str(info.value) and kind in str(info.value)


@pytest.mark.parametrize(
    ("flag", "item", "needle"),
    [
        (
            "--controller",
            "x=no_such_package.mod:factory",
            "cannot import module 'no_such_package.mod'",
        ),
        (
            "--switch",
            "x=duck_plugins:nothere@1",
            "module 'duck_plugins' has no attribute 'nothere'",
        ),
        ("--controller", "x=lqg", "'x=lqg': unknown kind 'lqg'; known: nmss, nmss-paper"),
        ("--switch", "x=not a path@1", "'x=not a path': unknown kind 'not a path'; known: nmss"),
        (
            "--switch",
            "x=lead_lag:factory",
            "KIND one of nmss, nmss-paper, minimal, pid, plugin-rc or a plug-in",
        ),
    ],
)
def test_a_bad_plugin_on_the_command_line_exits_2_naming_the_path(tmp_path, flag, item, needle):
    run, summary = _cli(
        tmp_path, "pick-and-place", "--cycles", "1", flag, item, pythonpath=[PLUGINS]
    )
    assert run.returncode == 2 and summary is None
    assert needle in run.stderr


def test_an_interface_error_when_the_run_is_built_exits_2(tmp_path):
    run, summary = _cli(
        tmp_path, "pick-and-place", "--cycles", "1", "--controller", "x=duck_plugins:missing_step",
        pythonpath=[PLUGINS],
    )  # fmt: skip
    assert run.returncode == 2
    assert "lacks step, internals" in run.stderr and "duck_plugins:missing_step" in run.stderr
    assert summary["stopped"] and "lacks step, internals" in summary["stopped"]


# --- Switches: bumpless with track(), cold without -------------------------------------------


def test_a_plugin_without_track_is_switched_in_cold_and_says_so(on_path):
    sc = load_scenario("pick-and-place")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        summary = _run(sc, cycles=2, switches=["x=duck_plugins:no_track@1.5"])
    cold = [w for w in caught if issubclass(w.category, ColdSwitchWarning)]
    assert len(cold) == 1
    assert "axis x: controller 'duck_plugins:no_track' has no track()" in str(cold[0].message)
    assert "at t = 1.50 s" in str(cold[0].message)
    (switch,) = summary["switches"]
    assert switch["bumpless"] is False and switch["change"] == "nmss -> duck_plugins:no_track"
    # Cold: the PID starts from zero state, so its first command is kp e alone; with track
    # the same PID continues the applied command (integrator loaded): a much smaller jump.
    summary2 = _run(sc, cycles=2, switches=["x=duck_plugins:with_track@1.5"])
    (tracked,) = summary2["switches"]
    assert tracked["bumpless"] is True
    assert tracked["command_jump"] < switch["command_jump"]


def test_a_cold_switch_warns_on_the_command_line(tmp_path):
    run, summary = _cli(
        tmp_path, "pick-and-place", "--cycles", "2", "--switch", "x=duck_plugins:no_track@1.5",
        pythonpath=[PLUGINS],
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "ColdSwitchWarning" in run.stderr and "switched in cold" in run.stderr
    assert summary["switches"][0]["bumpless"] is False


def test_built_in_switches_are_bumpless_in_the_summary():
    summary = _run(load_scenario("pick-and-place"), cycles=1, switches=["x=pid@1"])
    assert [s["bumpless"] for s in summary["switches"]] == [True]
