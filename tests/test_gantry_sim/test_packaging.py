"""The wheel's contents as pyproject.toml declares them: every package of the tree, the MJCF,
the built-in files (the wheel itself is built and run by .ci/run)."""

import tomllib
from pathlib import Path

import gantry_sim
from gantry_sim.rig import mjcf

ROOT = Path(__file__).resolve().parents[2]


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_every_package_of_the_tree_is_in_the_wheel():
    declared = set(_pyproject()["tool"]["setuptools"]["packages"])
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for top in ("controllers", "gantry_sim")
        for p in (ROOT / top).rglob("__init__.py")
    }
    found.add("gantry_sim.mjcf")  # models/, mapped into the package
    assert declared == found


def test_the_mjcf_is_found_as_package_data():
    setuptools = _pyproject()["tool"]["setuptools"]
    assert setuptools["package-dir"]["gantry_sim.mjcf"] == "models"
    assert mjcf.SCENE.is_file() and mjcf.GANTRY.is_file()
    assert mjcf.AXES == ("x", "y", "z")
    assert mjcf.drive_range("y") == (-10.0, 10.0)


def test_version_is_the_projects():
    assert gantry_sim.__version__ == _pyproject()["project"]["version"]
