"""What the command line loads: ``gantry-sim --version`` names the project's version and loads
neither MuJoCo nor the controllers; ``gantry-sim run`` without ``--rrd`` imports neither
python-control, matplotlib nor rerun (each in a fresh interpreter, its sys.modules read after
the command)."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("control", "matplotlib", "rerun", "mujoco", "controllers")


def _loaded_after(argv: list[str]) -> tuple[int, str, dict[str, bool]]:
    """Run ``gantry_sim.cli.main(argv)`` in a fresh interpreter: its exit code, what it printed
    and, for each of :data:`HEAVY`, whether it was imported."""
    code = textwrap.dedent(
        f"""
        import contextlib, io, json, sys
        from gantry_sim.cli import main
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            try:
                code = main({argv!r})
            except SystemExit as exc:
                code = exc.code
        print(json.dumps({{
            "code": code,
            "out": out.getvalue(),
            "loaded": {{m: m in sys.modules for m in {HEAVY!r}}},
        }}))
        """
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT
    )
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.splitlines()[-1])
    return result["code"], result["out"], result["loaded"]


def test_version_names_the_projects_version_and_loads_nothing_heavy():
    with open(ROOT / "pyproject.toml", "rb") as f:
        version = tomllib.load(f)["project"]["version"]
    code, out, loaded = _loaded_after(["--version"])
    assert code == 0
    assert out == f"gantry-sim {version}\n"
    assert not any(loaded.values()), loaded
    # And as a user types it.
    proc = subprocess.run(
        [sys.executable, "-m", "gantry_sim", "--version"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert proc.returncode == 0 and proc.stdout == f"gantry-sim {version}\n", proc.stderr


def test_a_run_without_a_recording_imports_neither_control_matplotlib_nor_rerun(tmp_path):
    code, _, loaded = _loaded_after(
        ["run", "pick-and-place", "--cycles", "1", "--out", str(tmp_path / "out")]
    )
    assert code == 0
    assert loaded["mujoco"] and loaded["controllers"]  # it did run the gantry
    assert not loaded["control"] and not loaded["matplotlib"] and not loaded["rerun"], loaded
    # The check sees an import when there is one: with a recording, rerun is loaded.
    rrd = ["--rrd", str(tmp_path / "run.rrd")]
    code, _, loaded = _loaded_after(
        ["run", "pick-and-place", "--cycles", "1", "--out", str(tmp_path / "rec"), *rrd]
    )
    assert code == 0 and loaded["rerun"]


def _modules_after(statement: str) -> list[str]:
    """The modules a fresh interpreter holds after ``statement``."""
    code = f"import json, sys\n{statement}\nprint(json.dumps(sorted(sys.modules)))"
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])


# The design stack: the controllers' designs run through scipy, the kinds' builders, the
# design cache and the plug-ins' loader.
DESIGN_STACK = (
    "scipy",
    "gantry_sim.design.kinds",
    "gantry_sim.design.cache",
    "gantry_sim.design.plugins",
)


def test_reading_a_scenario_imports_no_design_stack():
    # controllers.design stays: the package controllers imports it whole, and a [design]
    # table is read into its Weights.
    loaded = _modules_after(
        "import gantry_sim.config.scenario, gantry_sim.config.descriptions\n"
        "from gantry_sim.config.scenario import load_scenario\n"
        "load_scenario('pick-and-place'); load_scenario('case-study-1')"
    )
    assert not [m for m in loaded if m.startswith(DESIGN_STACK)], loaded


def test_the_catalogue_of_kinds_and_the_descriptions_import_nothing_of_the_controllers():
    loaded = _modules_after(
        "import gantry_sim.design.catalogue, gantry_sim.design.names\n"
        "import gantry_sim.config.descriptions, gantry_sim.cli.parser"
    )
    heavy = [m for m in loaded if m.startswith(("numpy", "controllers", "mujoco", *DESIGN_STACK))]
    assert not heavy, heavy
