"""``gantry-sim export``: each axis's controller as the scenario designs it, written as C
that compiles alone and steps with the Python controller's bits; what cannot be exported is
refused by axis and kind, with nothing written."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from controllers.export import CExport
from gantry_sim.cli import main
from gantry_sim.config.scenario import load_scenario
from gantry_sim.runs.gantry import design_controller, plan_gantry
from tests.test_controllers.test_export import _c_run, _compiled, _previewed_run, needs_cc

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@needs_cc
def test_the_exported_axes_step_as_the_scenarios_controllers(tmp_path, capsys):
    out = tmp_path / "c"
    code = main(["export", "pick-and-place", "--controller", "x=nmss+zpetc", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    listing = json.loads((out / "export.json").read_text())
    assert set(listing["controllers"]) == {"gantry_x", "gantry_y", "gantry_z"}
    assert listing["controllers"]["gantry_x"]["preview"] > 0
    plan = plan_gantry(load_scenario("pick-and-place"), controllers=["x=nmss+zpetc"])
    for axis in ("x", "z"):
        name = f"gantry_{axis}"
        files = listing["controllers"][name]
        export = CExport(
            name,
            (out / files["header"]).read_text(),
            (out / files["source"]).read_text(),
            files["preview"],
        )
        assert "designed from: the axis's identified model" in export.header
        assert "margins on the design model" in export.header
        lib = _compiled(export, tmp_path / axis)
        controller = design_controller(plan, axis, plan.kinds[axis])
        controller.on_nonfinite = "hold"
        if hasattr(controller, "inner"):
            controller.inner.on_nonfinite = "hold"
        n, p = 400, export.preview
        t = np.arange(n + p) * 0.01
        reference = 0.02 * (1 - np.cos(2 * np.pi * t / 2.0))
        y = reference[:n] + np.random.default_rng(3).normal(0.0, 2e-5, n)
        y[120] = math.nan
        expected, r_arg = _previewed_run(controller, y, reference, p)
        inner = getattr(controller, "inner", controller)
        applied, state, _ = _c_run(lib, y, r_arg, n, len(inner.state))
        assert applied.tobytes() == expected.tobytes(), axis
        assert state[: len(inner.state)].tobytes() == np.array(inner.state).tobytes()


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (
            ["pick-and-place", "--controller", "y=lead_lag:factory"],
            "axis y (lead_lag:factory): a PluginController cannot be written as C",
        ),
        (["belt-speed-step"], "follows the task's period at run time"),
        (["case-study-2", "--axis", "x"], "has one loop"),
        (["case-study-1-mm", "--axis", "y"], "a model file has one loop"),
        (["nosuch"], "no such file, built-in scenario or built-in model"),
        (["pick-and-place", "--controller", "x=bogus"], "bogus"),
    ],
)
def test_what_cannot_be_exported_exits_2_and_writes_nothing(
    args, needle, tmp_path, capsys, monkeypatch
):
    monkeypatch.syspath_prepend(str(EXAMPLES))  # the lead-lag plug-in's module
    out = tmp_path / "c"
    assert main(["export", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not list(out.glob("*.c")) and not (out / "export.json").exists()


@needs_cc
@pytest.mark.slow
@pytest.mark.parametrize(
    "kind",
    [
        "nmss",
        "nmss-paper",
        "minimal",
        "pid",
        "pid-ff",
        "nmss+zpetc",
        "plugin-rc",
        "plugin-rc+zpetc",
    ],
)
def test_the_exported_drivers_replay_a_pick_and_place_run_to_the_bit(kind, tmp_path):
    """Each exportable kind on every axis: the controllers exported, compiled with their
    drivers and fed the measurements and references (with the preview the run gave, where the
    kind has feedforward) of a pick-and-place run of 30 cycles, print the commands the run
    applied, bit for bit."""
    import subprocess

    from gantry_sim.rig.mjcf import AXES
    from gantry_sim.rig.run import run_gantry
    from tests.test_controllers.test_export import CC

    chosen = [f"{a}={kind}" for a in AXES]
    plan = plan_gantry(load_scenario("pick-and-place"), controllers=chosen)
    controllers = {a: design_controller(plan, a, plan.kinds[a]) for a in AXES}
    run = run_gantry(controllers, cycles=30, seed=0)
    out = tmp_path / "c"
    args = ["export", "pick-and-place", "--out", str(out)]
    assert main(args + [x for c in chosen for x in ("--controller", c)]) == 0
    listing = json.loads((out / "export.json").read_text())["controllers"]
    flags = ["-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror", "-pedantic"]
    n_cycle = 200
    for axis in AXES:
        name = f"gantry_{axis}"
        exe = out / f"{name}_driver"
        built = subprocess.run(
            [CC, *flags, f"{name}.c", f"{name}_driver.c", "-o", str(exe)],
            cwd=out,
            capture_output=True,
            text=True,
        )
        assert built.returncode == 0, built.stderr
        series = run.axes[axis]
        y, r = series.measurement.tolist(), series.reference.tolist()
        p = listing[name]["preview"]

        # the preview the run gave: the periodic task's samples ahead (a steady belt)
        def ahead(k, j, r=r):
            return r[k + j] if k + j < len(r) else r[k + j - n_cycle]

        rows = "".join(
            ",".join(repr(v) for v in (y[k], *(ahead(k, j) for j in range(p + 1)))) + "\n"
            for k in range(len(y))
        )
        done = subprocess.run([str(exe)], input=rows, capture_output=True, text=True, check=True)
        printed = np.array([float(v) for v in done.stdout.split()])
        assert printed.size == 30 * n_cycle
        assert printed.tobytes() == series.applied.tobytes(), (kind, axis)
