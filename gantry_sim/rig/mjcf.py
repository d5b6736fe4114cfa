"""Where the gantry's MJCF is, and the facts read from it without compiling it.

The MJCF ships in the package as ``gantry_sim.mjcf`` (the repository's top-level ``models/``
folder, mapped into the package by pyproject.toml) and is found with ``importlib.resources``,
so an installed wheel finds it as a checkout does. The axes and their drive limits are read
from the MJCF's actuators ``<axis>_drive`` and their ``ctrlrange``: defined there, once.
"""

from __future__ import annotations

import functools
import importlib.resources
import xml.etree.ElementTree as ET
from pathlib import Path

__all__ = ["AXES", "GANTRY", "MODEL_DIR", "SCENE", "SERVO_GANTRY", "SERVO_SCENE", "drive_range"]

MODEL_DIR = Path(str(importlib.resources.files("gantry_sim.mjcf")))
SCENE = MODEL_DIR / "scene.xml"  # the gantry (gantry.xml) with floor, light and keyframe
GANTRY = MODEL_DIR / "gantry.xml"
# The default servo drives ([rig] drive = "servo", gantry_sim.rig.servo): the same rig with each
# axis driven by a force-limited PI velocity loop, its mechanics fitted anew. SCENE and
# GANTRY are the earlier ideal-damper drives ([rig] drive = "ideal-damper").
SERVO_SCENE = MODEL_DIR / "scene-servo.xml"
SERVO_GANTRY = MODEL_DIR / "gantry-servo.xml"
_DRIVE_SUFFIX = "_drive"


@functools.cache
def _drives() -> dict[str, tuple[float, float]]:
    """Each ``<axis>_drive`` actuator of gantry.xml and its ctrlrange, in the MJCF's order."""
    out = {}
    for act in ET.parse(GANTRY).getroot().iterfind("actuator/*"):
        name = act.get("name", "")
        if name.endswith(_DRIVE_SUFFIX):
            lo, hi = (float(v) for v in act.get("ctrlrange", "").split())
            out[name[: -len(_DRIVE_SUFFIX)]] = (lo, hi)
    return out


AXES: tuple[str, ...] = tuple(_drives())  # ("x", "y", "z"): X along the conveyor, Y across, Z up


def drive_range(axis: str) -> tuple[float, float]:
    """The drive input range (V) of ``axis``: its actuator's ctrlrange in the MJCF."""
    drives = _drives()
    if axis not in drives:
        raise ValueError(f"axis {axis!r} is unknown; known: {', '.join(drives)}")
    return drives[axis]
