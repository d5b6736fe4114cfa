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

from ..drives import drive_kind

__all__ = [
    "AXES",
    "GANTRY",
    "MODEL_DIR",
    "SCENE",
    "SERVO_GANTRY",
    "SERVO_SCENE",
    "drive_range",
    "drive_scene",
]

MODEL_DIR = Path(str(importlib.resources.files("gantry_sim.mjcf")))


def drive_scene(drive: str) -> Path:
    """The MJCF scene (the gantry with floor, light and ``home`` keyframe) whose axes have
    drive kind ``drive`` (:data:`gantry_sim.drives.DRIVE_CATALOGUE`)."""
    return MODEL_DIR / drive_kind(drive).scene


# The default servo drives ([rig] drive = "servo", gantry_sim.rig.servo): each axis driven by a
# force-limited PI velocity loop. SCENE and GANTRY have the ideal-damper drives.
SERVO_SCENE = drive_scene("servo")
SCENE = drive_scene("ideal-damper")
SERVO_GANTRY = MODEL_DIR / "gantry-servo.xml"  # the gantry alone, as the scenes include it
GANTRY = MODEL_DIR / "gantry.xml"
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
