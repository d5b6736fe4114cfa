"""What every part of the recording shares: timelines, entity paths, units, names, colours,
the text log's :class:`Entry`."""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
import rerun as rr

APPLICATION_ID = "gantry-sim"


def axis_limits(axes, limits) -> dict[str, tuple[float, float]]:
    """Per axis its drive limits (V): ``limits`` maps each axis to its ``(lower, upper)``,
    or is one pair for all of them. Raises ValueError naming an axis without limits."""
    if isinstance(limits, Mapping):
        missing = [a for a in axes if a not in limits]
        if missing:
            raise ValueError(f"drive limits are missing for the axes {', '.join(missing)}")
        return {a: (float(limits[a][0]), float(limits[a][1])) for a in axes}
    lo, hi = limits
    return dict.fromkeys(axes, (float(lo), float(hi)))


TIMELINE = "time"
PHASE = "phase"  # the time within the task's cycle (s)
CYCLE = "cycle"  # the task's cycle number (1-based): the per-cycle RMS and peak
EVENTS = "events"
SERIES = {
    "reference": "position/reference",
    "measurement": "position/measured",
    "error": "error",
    "command": "input/command",
    "applied": "input/applied",
    "disturbance_estimate": "disturbance_estimate",
}
# A gantry's series in m are logged in these units: value logged = value * SCALE[field].
SCALE = {
    "reference": 1e3,
    "measurement": 1e3,
    "error": 1e6,
    "command": 1.0,
    "applied": 1.0,
    "disturbance_estimate": 1.0,
}
UNITS = {
    "reference": "mm",
    "measurement": "mm",
    "error": "um",
    "command": "V",
    "applied": "V",
    "disturbance_estimate": "V at the drive",
}
SATURATED = "input/saturated"
DRIVE_LIMITS = "drive_limits"
ERROR_BY_CYCLE = "error_by_cycle"
BY_CYCLE = "by_cycle"  # per task cycle: by_cycle/rms and by_cycle/peak (um)
BY_CYCLE_RMS = f"{BY_CYCLE}/rms"
BY_CYCLE_PEAK = f"{BY_CYCLE}/peak"
# per task cycle, of a servo drive: drive/peak_force and drive/rms_force (N), drive/at_limit
# (the fraction of physics steps at the force limit) and drive/continuous_use (RMS force over
# the continuous rating), at each cycle's end on the time and cycle timelines
DRIVE = "drive"
DRIVE_SERIES = {
    "peak_force_n": "peak_force",
    "rms_force_n": "rms_force",
    "at_limit_fraction": "at_limit",
    "continuous_use": "continuous_use",
    "peak_rating_n": "peak_rating",
    "continuous_rating_n": "continuous_rating",
}
# The motor force view's series (per cycle, N): name, colour, width.
FORCE_STYLE = {
    "peak_force": ("peak |F| (N)", (214, 39, 40, 255), 2.0),
    "rms_force": ("RMS F (N)", (31, 119, 180, 255), 2.0),
    "peak_rating": ("peak rating (N)", (150, 150, 150, 255), 1.0),
    "continuous_rating": ("continuous rating (N)", (100, 100, 100, 255), 1.0),
}
# per task cycle, at its end: command_by_cycle/peak, the peak |u| (V), and
# command_by_cycle/limit, the drive limit it is held against (the larger |limit|, V)
COMMAND_BY_CYCLE = "command_by_cycle"
COMMAND_STYLE = {  # name: (label, colour, width)
    "peak": ("peak |u| (V)", (20, 90, 200, 255), 2.0),
    "limit": ("drive limit |u| max (V)", (150, 150, 150, 255), 1.0),
}
DESIGN = "design"
DRIVES_DOC = "drives"  # the servo drives' ratings and command limits, a document
MARKERS = "markers"
CYCLE_MARKER = f"{MARKERS}/cycle_start"
BELT_MARKER = f"{MARKERS}/belt"  # /markers/belt_NN: a change of the belt's speed
BELT_SERIES = {
    "speed": ("belt/speed", "belt speed (mm/s)", (150, 150, 150, 255), 2.0),
    "measured_speed": (
        "belt/measured_speed",
        "measured belt speed (mm/s)",
        (31, 119, 180, 255),
        1.5,
    ),
    "period": ("belt/period", "cycle period from the belt (samples)", (148, 103, 189, 255), 1.5),
}
SUMMARY = "run_summary"  # the run-summary document, at close
CASE = "sweep_case"  # a sweep case's document (its index, grid values and draws)
SCENE = "scene"
FRAME = f"{SCENE}/frame"
SCENE_EVERY = 2  # the 3D scene's poses every 2nd control period (50 Hz): smooth to the eye
STEADY_FROM_CYCLE = 3  # the steady views show the run from this cycle on (1-based)
STEADY_CYCLES = 5  # steady RMS: over the last 5 complete cycles
LEARNING_TAB = "learning across cycles"
PER_CYCLE_TAB = "per-cycle RMS and peak"

NAMES = {
    "reference": "reference r",
    "measurement": "measured y",
    "error": "error e = y - r",
    "command": "command u",
    "applied": "applied u_act",
    "disturbance_estimate": "estimate mu^",
}
STYLE = {  # (colour RGBA, width): the measured line is drawn over a thin reference
    "reference": ((170, 170, 170, 255), 1.0),
    "measurement": ((31, 119, 180, 255), 2.0),
    "error": ((214, 39, 40, 255), 1.2),
    # u drawn over u_act (rerun draws input/command after input/applied): a blue line inside
    # a wide light-orange band, so that both read where they agree and where the limits cut
    "command": ((20, 90, 200, 255), 2.0),
    "applied": ((255, 170, 90, 255), 6.0),
    "disturbance_estimate": ((44, 160, 44, 255), 1.2),
}
MARKER_GREY = (120, 120, 120, 255)
SWITCH_MAGENTA = (200, 0, 200, 255)
BELT_ORANGE = (230, 120, 0, 255)
PART_LEVELS = {"arrived": "INFO", "picked": "INFO", "placed": "INFO", "missed": "WARN"}
# First cycle to last: viridis at 0, 0.25, 0.5, 0.75, 1.
_VIRIDIS = np.array(
    [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], dtype=float
)


def entity(axis: str, name: str) -> str:
    """Entity path of an axis's series, e.g. ``entity("x", "error") == "axes/x/error"``."""
    return f"axes/{axis}/{name}"


def cycle_entity(axis: str, cycle: int) -> str:
    """The entity of cycle ``cycle``'s (1-based) error of ``axis``."""
    return entity(axis, f"{ERROR_BY_CYCLE}/cycle_{cycle:03d}")


def cycle_logged(cycle: int) -> bool:
    """Whether cycle ``cycle`` (1-based) has its own error series on the phase timeline: the
    first five (the learning), then every 5th to 100, every 50th to 1000, every 500th (a long
    run's recording stays a few hundred series; the per-cycle RMS and peak have every cycle)."""
    return (
        cycle <= 5
        or (cycle <= 100 and cycle % 5 == 0)
        or (cycle <= 1000 and cycle % 50 == 0)
        or cycle % 500 == 0
    )


def cycle_color(cycle: int, cycles: int) -> tuple[int, int, int, int]:
    """Cycle ``cycle`` (1-based) of ``cycles``: viridis from the first (dark) to the last."""
    f = 0.0 if cycles <= 1 else min(max((cycle - 1) / (cycles - 1), 0.0), 1.0)
    x = f * (len(_VIRIDIS) - 1)
    i = min(int(x), len(_VIRIDIS) - 2)
    rgb = _VIRIDIS[i] + (x - i) * (_VIRIDIS[i + 1] - _VIRIDIS[i])
    return (*(int(c + 0.5) for c in rgb), 255)


def axis_units(scaled: bool) -> dict[str, str]:
    """The series' units: a gantry's (``scaled``), or a plant's own."""
    if scaled:
        return UNITS
    return {
        **UNITS,
        "reference": "plant units",
        "measurement": "plant units",
        "error": "plant units",
    }


class Entry(NamedTuple):
    """A text log entry: its time (s), its text, its level, and what it reports (``kind``:
    a task event's kind with its ``part`` (the part's number, 1 for the first to arrive),
    ``"switch"`` with its ``axis``, ``change`` ("nmss -> pid"), command ``jump`` (V) and the
    kind ``switched_in`` ("pid"),
    ``"end_stop"`` with its ``axis``, ``"belt"`` (a change of the belt's speed, ``change``
    its description), or ``""``)."""

    time: float
    text: str
    level: str = "INFO"
    kind: str = ""
    part: int | None = None
    axis: str | None = None
    change: str | None = None
    jump: float | None = None
    switched_in: str | None = None


def as_entry(item) -> Entry:
    if isinstance(item, Entry):
        return item
    t, text = item
    return Entry(float(t), str(text))


def packed(rgba) -> np.ndarray:
    """An RGBA colour as rerun's packed 0xRRGGBBAA (converted ~3x faster than a tuple)."""
    r, g, b, a = (int(v) for v in rgba)
    return np.array([(r << 24) | (g << 16) | (b << 8) | a], dtype=np.uint32)


def style(rec, path: str, name: str, color, width: float, **options) -> None:
    """A series' static line style (its name, colour, width)."""
    rec.log(
        path,
        rr.SeriesLines(names=name, colors=packed(color), widths=width, **options),
        static=True,
    )


def marker(rec, path: str, name: str, color, shape: str, size: float) -> None:
    """A marker series' static point style."""
    rec.log(
        path,
        rr.SeriesPoints(names=name, colors=[color], markers=shape, marker_sizes=size),
        static=True,
    )
