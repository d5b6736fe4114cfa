"""Rerun recordings of gantry runs: the one module that knows rerun.

A :class:`RecordingWriter` writes a recording chunk by chunk while a run is simulated (or a
whole run at once, :func:`write_recording`), with ``send_columns`` on the ``time`` timeline
(and, for the per-cycle error, the ``phase`` timeline: the time within the cycle, s): logging
observes the run and never takes part in it. The file is written as ``NAME.rrd.partial`` and
renamed to ``NAME.rrd`` once closed and read back; a recording that fails to write or to
verify stays at ``NAME.rrd.partial``. A run killed outright leaves ``NAME.rrd.partial`` with
every chunk it flushed: a file without rerun's footer, which ``rerun.chunk.RrdReader`` and the
viewer read (``rerun rrd verify`` reports the missing footer).

What is logged, per axis ``a`` (entity paths below ``axes/a``; a gantry's positions logged in
mm and its errors in um, :data:`SCALE`; commands in V):

- ``position/reference``, ``position/measured`` (mm), ``error`` (um, the true position less
  the reference), ``input/command`` (u, V), ``input/applied`` (u_act after the drive limits,
  V, drawn as a zero-order hold), ``input/saturated`` (the applied value of the samples
  where the limits cut the command), ``disturbance_estimate`` (mu^, V at the drive; absent at
  the samples of a controller that has none: mu^ = 0 and u~ = u), each series named with its
  unit (static ``SeriesLines``/``SeriesPoints``);
- ``drive_limits``: the drive's limits, static, once;
- ``error_by_cycle/cycle_NNN`` (um): cycle NNN's error on the ``phase`` timeline, coloured
  from the first cycle (dark violet) to the last (yellow), for the cycles :func:`cycle_logged`
  picks; ``by_cycle/log10_error``: each cycle's RMS and peak |error| (two series) as log10 of
  um, at the cycle's end (rerun 0.41 has no log axis);
- ``design``: a markdown document of the controller driving the axis, logged at the start and
  at each switch;
- ``/markers/cycle_start`` and ``/markers/switch_NN``: points at 0 on every time-series view
  at each cycle's start and at each controller switch (named with the change and its jump);
- ``/events``: the text log (task events with a running part number, switches, end stops);
- ``/scene``: the rig in 3D (MuJoCo world frame, z up): every body's static geometry, the
  frame's legs and rails (drawn from the X carriage's geometry and travel), the parts'
  geometry only while a part is in use (logged at its arrival, cleared when it is parked).
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import NamedTuple

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..rig.mjcf import AXES, GANTRY
from ..rig.run import GantryRun, rms_by_cycle

__all__ = [
    "APPLICATION_ID",
    "Entry",
    "RecordingError",
    "RecordingWriter",
    "blueprint",
    "cycle_color",
    "cycle_entity",
    "cycle_logged",
    "describe_controller",
    "entity",
    "gantry_entries",
    "partial_path",
    "write_loop_recording",
    "write_recording",
    "writer_failed",
]

APPLICATION_ID = "gantry-sim"
TIMELINE = "time"
PHASE = "phase"  # the second timeline: the time within the cycle (s)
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
BY_CYCLE = "by_cycle/log10_error"  # per cycle [RMS, peak |error|] as log10 of um: two series
DESIGN = "design"
MARKERS = "markers"
CYCLE_MARKER = f"{MARKERS}/cycle_start"
FLUSH_TIMEOUT_S = 15.0  # a flush that takes longer stops the recording (its writer is stuck)
# Set once a recording's writer failed (a full disk) in this process: rerun's own shutdown
# may then wait on its dead file writer, so the command line ends the process without it
# (gantry_sim.cli.entry), once every file of the run is closed.
_WRITER_FAILED: list[bool] = []


def writer_failed() -> bool:
    """Whether a recording's writer failed in this process (see :data:`_WRITER_FAILED`)."""
    return bool(_WRITER_FAILED)


def _disconnect(rec) -> bool:
    """``rec.disconnect()``, given at most :data:`FLUSH_TIMEOUT_S`: after its file writer
    died (a full disk) a disconnect was seen to wait for ever. Returns whether it finished."""
    import threading

    done = threading.Event()

    def run() -> None:
        with contextlib.suppress(Exception):
            rec.disconnect()
        done.set()

    threading.Thread(target=run, name="rerun-disconnect", daemon=True).start()
    return done.wait(FLUSH_TIMEOUT_S)


SCENE = "scene"
FRAME = f"{SCENE}/frame"
SCENE_EVERY = 2  # the 3D scene's poses every 2nd control period (50 Hz): smooth to the eye
STEADY_FROM_CYCLE = 3  # the steady error view shows the run from this cycle on (1-based)
LEARNING_TAB = "learning across cycles"
PER_CYCLE_TAB = "per-cycle RMS and peak"

_NAMES = {
    "reference": "reference r",
    "measurement": "measured y",
    "error": "error e = y - r",
    "command": "command u",
    "applied": "applied u_act",
    "disturbance_estimate": "estimate mu^",
}
_STYLE = {  # (colour RGBA, width)
    "reference": ((150, 150, 150, 255), 3.0),
    "measurement": ((31, 119, 180, 255), 1.2),
    "error": ((214, 39, 40, 255), 1.2),
    "command": ((20, 90, 200, 255), 1.2),
    "applied": ((255, 170, 90, 255), 4.0),  # a wide light-orange step under the command
    "disturbance_estimate": ((44, 160, 44, 255), 1.2),
}
# Series whose style goes with their first row, not in a static chunk of their own: the
# error, whose rows are whole cycles (what a killed run's partial recording is checked by).
_ROW_STYLED = ("error",)
_MARKER_GREY = (120, 120, 120, 255)
_SWITCH_MAGENTA = (200, 0, 200, 255)
# First cycle to last: viridis at 0, 0.25, 0.5, 0.75, 1.
_VIRIDIS = np.array(
    [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], dtype=float
)
_PART_LEVELS = {"arrived": "INFO", "picked": "INFO", "placed": "INFO", "missed": "WARN"}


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


class Entry(NamedTuple):
    """A text log entry: its time (s), its text, its level, and what it reports (``kind``:
    a task event's kind with its ``part`` (the MuJoCo body index, recycled), ``"switch"``
    with its ``axis``, ``change`` ("nmss -> pid") and command ``jump`` (V), ``"end_stop"``
    with its ``axis``, or ``""``)."""

    time: float
    text: str
    level: str = "INFO"
    kind: str = ""
    part: int | None = None
    axis: str | None = None
    change: str | None = None
    jump: float | None = None


def _entry(item) -> Entry:
    if isinstance(item, Entry):
        return item
    t, text = item
    return Entry(float(t), str(text))


# -- blueprint ------------------------------------------------------------------------------
def _ts(name: str, contents: list[str], *, legend: str | None = None, **options):
    """A time-series view whose time axis is linked to every other one (rerun's global link:
    zooming or panning one moves them all). ``legend``: ``"hidden"`` (the title names the
    unit, hovering a line its series), a corner (``"RightTop"``), or None (rerun's default)."""
    if legend == "hidden":
        options["plot_legend"] = rrb.PlotLegend(visible=False)
    elif legend is not None:
        options["plot_legend"] = rrb.PlotLegend(legend, visible=True)
    return rrb.TimeSeriesView(
        origin="/",
        contents=contents,
        name=name,
        axis_x=rrb.TimeAxis(link="LinkToGlobal"),
        **options,
    )


def _axis_units(scaled: bool) -> dict[str, str]:
    return (
        UNITS
        if scaled
        else {
            **UNITS,
            "reference": "plant units",
            "measurement": "plant units",
            "error": "plant units",
        }
    )


def blueprint(
    axes=AXES,
    *,
    with_scene: bool = True,
    cycle_period: float | None = None,
    limits: tuple[float, float] = (-math.inf, math.inf),
    scaled: bool = True,
    active_tab: str | None = None,
    timeline: str = TIMELINE,
) -> rrb.Blueprint:
    """The recording's blueprint: tabs ``axes`` (the default: per axis position, error, the
    error from cycle :data:`STEADY_FROM_CYCLE` on, command and applied, disturbance estimate;
    the event log), ``learning across cycles`` (the error against the phase, one line per
    cycle; the per-cycle RMS and peak), ``gantry 3D`` (with the event log) and
    ``controllers`` (each axis's design document). ``active_tab`` and ``timeline`` select the
    tab and the timeline shown on opening (the screenshots' variants)."""
    u = _axis_units(scaled)
    lo, hi = limits
    lim = f"; drive limits {lo:g} to {hi:g} V" if np.isfinite(lo) or np.isfinite(hi) else ""
    columns, learning, per_cycle, docs = [], [], [], []
    for a in axes:
        marks = [f"/{CYCLE_MARKER}", f"/axes/{a}/{MARKERS}/**"]
        error = [f"/{entity(a, 'error')}", *marks]
        errors = [_ts(f"{a}: tracking error ({u['error']})", error, legend="hidden")]
        if cycle_period:
            start = rrb.TimeRangeBoundary.absolute(seconds=(STEADY_FROM_CYCLE - 1) * cycle_period)
            errors.append(
                _ts(
                    f"{a}: error ({u['error']}) from cycle {STEADY_FROM_CYCLE} on",
                    error,
                    legend="hidden",
                    time_ranges=rrb.VisibleTimeRange(
                        TIMELINE, start=start, end=rrb.TimeRangeBoundary.infinite()
                    ),
                )
            )
        views = [
            _ts(
                f"{a}: position ({u['reference']}), reference and measured",
                [f"/axes/{a}/position/**", *marks],
                legend="RightTop",
            ),
            rrb.Horizontal(*errors) if len(errors) > 1 else errors[0],
            _ts(
                f"{a}: command and applied (V{lim})",
                [f"/axes/{a}/input/**", *marks],
                legend="RightTop",
            ),
            _ts(
                f"{a}: disturbance estimate (V at the drive)",
                [f"/{entity(a, 'disturbance_estimate')}", *marks],
                legend="hidden",
            ),
        ]
        columns.append(rrb.Vertical(*views, name=f"axis {a}"))
        by_cycle = f"/{entity(a, ERROR_BY_CYCLE)}"
        learning.append(
            rrb.Vertical(
                _ts(
                    f"{a}: error ({u['error']}) against the phase (s), every cycle, first dark to "
                    "last yellow",
                    [f"{by_cycle}/**"],
                    legend="hidden",
                ),
                _ts(
                    f"{a}: error ({u['error']}) against the phase (s), from cycle "
                    f"{STEADY_FROM_CYCLE} on",
                    [f"{by_cycle}/**"]
                    + [f"- {by_cycle}/cycle_{c:03d}" for c in range(1, STEADY_FROM_CYCLE)],
                    legend="hidden",
                ),
                name=f"axis {a}",
            )
        )
        per_cycle.append(
            _ts(
                f"{a}: per-cycle RMS and peak error, log10 of {u['error']}",
                [f"/axes/{a}/by_cycle/**"],
            )
        )
        docs.append(rrb.TextDocumentView(origin=f"/{entity(a, DESIGN)}", name=f"{a}: controller"))

    def events() -> rrb.TextLogView:  # a view appears once in a blueprint: one per tab
        return rrb.TextLogView(
            origin=f"/{EVENTS}",
            name="events",
            columns=rrb.TextLogColumns(
                timeline_columns=[
                    rrb.encodings.TimelineColumn(TIMELINE, visible=False),  # in the text
                    rrb.encodings.TimelineColumn(PHASE, visible=False),
                ],
                text_log_columns=[
                    rrb.encodings.TextLogColumn("LogLevel"),
                    rrb.encodings.TextLogColumn("Body"),
                    rrb.encodings.TextLogColumn("EntityPath", visible=False),
                ],
            ),
        )

    tabs = [
        rrb.Vertical(rrb.Horizontal(*columns), events(), row_shares=[6, 1], name="axes"),
        rrb.Horizontal(*learning, name=LEARNING_TAB),
        rrb.Horizontal(*per_cycle, name=PER_CYCLE_TAB),
    ]
    if with_scene:
        tabs.append(
            rrb.Horizontal(
                rrb.Spatial3DView(
                    origin=f"/{SCENE}",
                    name="gantry",
                    eye_controls=rrb.EyeControls3D(
                        kind="Orbital",
                        position=(1.0, -0.75, 0.8),
                        look_target=(0.1, 0.2, 0.2),
                        eye_up=(0.0, 0.0, 1.0),
                    ),
                ),
                events(),
                column_shares=[3, 2],
                name="gantry 3D",
            )
        )
    tabs.append(rrb.Horizontal(*docs, name="controllers"))
    names = [t.name for t in tabs]
    return rrb.Blueprint(
        rrb.Tabs(*tabs, active_tab=names.index(active_tab) if active_tab else 0),
        rrb.BlueprintPanel(state="hidden"),
        rrb.SelectionPanel(state="hidden"),
        rrb.TimePanel(state="collapsed", timeline=timeline, play_state="Following"),
    )


# -- the 3D scene ---------------------------------------------------------------------------
def _xyzw(quat_wxyz) -> np.ndarray:
    return np.asarray(quat_wxyz)[..., [1, 2, 3, 0]]


def _colors(geoms) -> list:
    return [(np.asarray(g["rgba"]) * 255).astype(np.uint8) for g in geoms]


def _shapes(geoms: list[dict]) -> list[tuple[str, object]]:
    """A body's boxes and cylinders as rerun archetypes, by sub-entity name."""
    out = []
    boxes = [g for g in geoms if g["kind"] == "box"]
    cylinders = [g for g in geoms if g["kind"] == "cylinder"]
    if boxes:
        out.append(
            (
                "boxes",
                rr.Boxes3D(
                    half_sizes=[g["size"] for g in boxes],
                    centers=[g["pos"] for g in boxes],
                    quaternions=[_xyzw(g["quat"]) for g in boxes],
                    colors=_colors(boxes),
                    fill_mode="solid",
                ),
            )
        )
    if cylinders:
        out.append(
            (
                "cylinders",
                rr.Cylinders3D(
                    lengths=[2 * g["size"][1] for g in cylinders],
                    radii=[g["size"][0] for g in cylinders],
                    centers=[g["pos"] for g in cylinders],
                    quaternions=[_xyzw(g["quat"]) for g in cylinders],
                    colors=_colors(cylinders),
                    fill_mode="solid",
                ),
            )
        )
    return out


def _is_part(body: str) -> bool:
    return body.startswith("part_") and body[5:].isdigit()


def _x_travel() -> tuple[float, float] | None:
    """The X carriage's travel (m) from the MJCF (its joint's range), or None."""
    try:
        for joint in ET.parse(GANTRY).iter("joint"):
            if joint.get("name") == "x_carriage" and joint.get("range"):
                lo, hi = (float(v) for v in joint.get("range").split())
                return lo, hi
    except (OSError, ET.ParseError, ValueError):
        return None
    return None


def frame_boxes(carriage: dict, position, travel: tuple[float, float] | None) -> rr.Boxes3D:
    """The gantry's frame, which the MJCF leaves out (it touches nothing): two rails along X
    under the ends of the X carriage (a bridge across Y) over its travel, and four legs from
    the floor to the rails. ``carriage`` is the X carriage's box geometry, ``position`` its
    body's world position at home (axis at 0)."""
    hx, hy, hz = (float(v) for v in carriage["size"])
    cx, cy, cz = (float(v) for v in np.asarray(position) + np.asarray(carriage["pos"]))
    lo, hi = travel if travel is not None else (-0.3, 0.3)
    rail = (0.5 * (hi - lo) + hx + 0.03, 0.012, 0.01)
    rail_x = cx + 0.5 * (lo + hi)
    rail_z = cz - hz - rail[2]
    leg_h = 0.5 * (rail_z - rail[2])
    centers, halves = [], []
    for y in (cy - hy, cy + hy):
        centers.append((rail_x, y, rail_z))
        halves.append(rail)
        for x in (rail_x - rail[0] + 0.015, rail_x + rail[0] - 0.015):
            centers.append((x, y, leg_h))
            halves.append((0.015, 0.015, leg_h))
    return rr.Boxes3D(
        centers=centers, half_sizes=halves, colors=[(115, 120, 128, 255)], fill_mode="solid"
    )


# -- controllers' documents -----------------------------------------------------------------
def _fmt(values, digits: int = 4) -> str:
    arr = np.atleast_1d(np.asarray(values))
    if np.iscomplexobj(arr):
        return ", ".join(f"{v.real:.{digits}g}{v.imag:+.{digits}g}j" for v in arr.ravel())
    return ", ".join(f"{v:.{digits}g}" for v in arr.ravel())


def _value(v) -> str:
    """A design value in a line of markdown: numbers to 4 digits, a diagonal matrix as its
    diagonal, a dataclass or dict as its fields."""
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return "; ".join(f"{f.name} {_value(getattr(v, f.name))}" for f in dataclasses.fields(v))
    if isinstance(v, Mapping):
        return ", ".join(f"{k} = {_value(x)}" for k, x in v.items())
    if isinstance(v, str):
        return v
    if isinstance(v, bool | np.bool_):
        return "on" if v else "off"
    arr = np.asarray(v)
    if arr.dtype == object:
        return str(v)
    if (
        arr.ndim == 2
        and arr.shape[0] == arr.shape[1]
        and np.count_nonzero(arr - np.diag(np.diag(arr))) == 0
    ):
        return f"diag [{_fmt(np.diag(arr))}]"
    if arr.ndim == 0:
        return _fmt(arr)
    return f"[{_fmt(arr)}]"


def describe_controller(controller, *, kind: str = "", model: str = "") -> str:
    """A markdown description of ``controller`` (any of the project's kinds): its kind, its
    design (gains, poles, the implemented loop's spectral radius, harmonics, the plant model
    it was designed from) and settings, as far as the controller exposes them."""
    lines = [f"**kind**: `{kind or type(controller).__name__}` ({type(controller).__name__})"]
    if model:
        lines.append(f"**designed from**: the axis's {model} model")
    limits = getattr(controller, "limits", None)
    if limits is not None:
        lines.append(f"**command limits**: {limits.lower:g} to {limits.upper:g} V")
    dt = getattr(controller, "dt", None)
    if dt:
        lines.append(f"**control period**: {dt:g} s")
    design = getattr(controller, "design", None)
    if design is not None:
        plant = getattr(design, "plant", None)
        if plant is not None:
            a, b = getattr(plant, "a", None), getattr(plant, "b", None)
            if a is not None and b is not None:
                lines.append(f"**plant** (q^-1): a = [{_fmt(a, 6)}], b = [{_fmt(b, 6)}]")
        im = getattr(design, "internal_model", None)
        if im is not None:
            h = getattr(im, "harmonics", None)
            period = getattr(im, "period", None)
            harmonics = "" if h is None else f"DC and harmonics {_value(h).strip('[]')}"
            lines.append(
                f"**internal model**: {harmonics}"
                f"{'' if period is None else f', period {period} samples'}"
            )
        for name, label in (
            ("variant", "realization"),
            ("weights", "LQR weights"),
        ):
            v = getattr(design, name, None)
            if v is not None:
                lines.append(f"**{label}**: {_value(v)}")
        for name, label in (
            ("state_feedback_gain", "state feedback gain K"),
            ("state_feedback_poles", "state feedback poles"),
            ("observer_gain", "observer gain K_ob"),
            ("observer_poles", "observer poles"),
        ):
            v = getattr(design, name, None)
            if v is not None:
                lines.append(f"**{label}**: {_value(v)}")
    analysis = getattr(controller, "analysis", None)
    if analysis is not None:
        lines.append(f"**implemented closed loop**: spectral radius {analysis.spectral_radius:.6f}")
    gains = getattr(controller, "gains", None)
    if gains is not None:
        lines.append(f"**gains**: {_value(gains)}")
    for name, label in (
        ("period", "period (samples)"),
        ("gain", "gain"),
        ("lead", "lead (samples)"),
        ("q", "low-pass Q taps"),
    ):
        v = getattr(controller, name, None)
        if isinstance(v, int | float | list | tuple):
            lines.append(f"**{label}**: {_value(v)}")
    inner = getattr(controller, "inner", None)
    if inner is not None and getattr(inner, "gains", None) is not None:
        lines.append(f"**inner PID gains**: {_value(inner.gains)}")
    anti_windup = getattr(controller, "anti_windup", None)
    if anti_windup is not None:
        lines.append(f"**anti-windup**: {_value(anti_windup)}")
    return "\n\n".join(lines)


def partial_path(path: str | Path) -> Path:
    """Where the recording of ``path`` is written until it is complete and verified."""
    path = Path(path)
    return path.with_name(path.name + ".partial")


class RecordingError(OSError):
    """A recording could not be written, closed or verified; it stays at its partial path."""


def _packed(rgba) -> np.ndarray:
    """An RGBA colour as rerun's packed 0xRRGGBBAA (converted ~3x faster than a tuple)."""
    r, g, b, a = (int(v) for v in rgba)
    return np.array([(r << 24) | (g << 16) | (b << 8) | a], dtype=np.uint32)


def _style(rec, path: str, name: str, color, width: float, **options) -> None:
    rec.log(
        path,
        rr.SeriesLines(names=name, colors=_packed(color), widths=width, **options),
        static=True,
    )


class RecordingWriter:
    """A recording written chunk by chunk.

    Parameters
    ----------
    path : the ``.rrd`` file to write (through ``path.rrd.partial``).
    axes : the axes recorded (gantry axes, or a transfer-function plant's one axis).
    limits : the drive limits (V), logged once (static) and named in the command views.
    samples_per_cycle : for the phase timeline and the per-cycle series, if the run has cycles.
    scene : (bodies, geometry) of the 3D scene, or None for a run without one.
    cycles : the run's planned number of cycles: the per-cycle colours go from the first to
        this one (default 30; later cycles take the last colour).
    kinds : axis -> the controller kind that drives it from the start, for the design
        documents (none are written without it).
    describe : ``describe(axis, kind)`` -> markdown of that axis's controller of that kind
        (e.g. :func:`describe_controller` of it), called at the start and at each switch;
        without it a document names the kind only.
    output_unit : ``"m"`` (a gantry: positions logged in mm, errors in um) or None (a plant
        in its own units, logged as they are).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        axes=AXES,
        limits: tuple[float, float],
        samples_per_cycle: int | None = None,
        scene: tuple[list[str], list[dict]] | None = None,
        cycles: int | None = None,
        kinds: Mapping[str, str] | None = None,
        describe: Callable[[str, str], str] | None = None,
        output_unit: str | None = "m",
    ) -> None:
        self.path = Path(path)
        self.partial = partial_path(self.path)
        self.axes = tuple(axes)
        self.limits = limits
        self.samples_per_cycle = samples_per_cycle
        self.cycles = cycles or 30
        self._kinds = dict(kinds) if kinds else None
        self._describe = describe
        self._scaled = output_unit == "m"
        self._scale = SCALE if self._scaled else dict.fromkeys(SCALE, 1.0)
        self._bodies = scene[0] if scene is not None else None
        self._geometry = scene[1] if scene is not None else []
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock_path = self.path.with_name(self.path.name + ".lock")
        self._lock = os.open(self._lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(self._lock)
            raise RecordingError(
                f"{self.path} is being written by another live run; choose another --rrd"
            ) from None
        rec = self._rec = rr.RecordingStream(APPLICATION_ID)
        rec.save(str(self.partial))
        self._blueprint_sent = False
        self._part_shapes: dict[int, list[dict]] = {}  # a part's boxes, by body index
        if scene is not None:
            rec.log(SCENE, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            by_body: dict[str, list[dict]] = {}
            for g in self._geometry:
                by_body.setdefault(g["body"], []).append(g)
            for body, geoms in by_body.items():
                if _is_part(body):  # shown only while in use (logged at arrival)
                    self._part_shapes[int(body[5:])] = [g for g in geoms if g["kind"] == "box"]
                    continue
                for sub, shape in _shapes(geoms):
                    rec.log(f"{SCENE}/{body}/{sub}", shape, static=True)
        self._log_styles()
        self._pending_error = {a: np.array([]) for a in self.axes}
        self._k = 0  # samples logged so far
        self._cycles = 0  # complete cycles in the per-cycle RMS so far
        self._dt = 0.0
        self._styled_cycles: set[int] = set()
        self._frame_logged = False
        self._row_styled: set[tuple[str, str]] = set()
        self._saturated_styled: set[str] = set()
        self._parked: dict[int, np.ndarray] = {}  # body index -> a part's parked position
        self._parts_seen = 0  # running part number
        self._part_number: dict[int, int] = {}
        self._switches = 0
        self._docs_started = False
        self.error: str | None = None  # why the recording stopped being written, if it did

    # -- static styles, the limits, the documents --------------------------------------------
    def _log_styles(self) -> None:
        rec = self._rec
        units = _axis_units(self._scaled)
        for a in self.axes:
            for field, name in SERIES.items():
                if field in _ROW_STYLED:
                    continue
                color, width = _STYLE[field]
                options = {"interpolation_mode": "StepAfter"} if field == "applied" else {}
                _style(
                    rec,
                    entity(a, name),
                    f"{_NAMES[field]} ({units[field]})",
                    color,
                    width,
                    **options,
                )
            lo, hi = self.limits
            if np.isfinite(lo) or np.isfinite(hi):
                rec.log(
                    entity(a, DRIVE_LIMITS),
                    rr.Scalars([lo, hi]),
                    rr.SeriesLines(
                        names=["lower drive limit (V)", "upper drive limit (V)"],
                        colors=[(120, 120, 120, 255)] * 2,
                    ),
                    static=True,
                )
            if self.samples_per_cycle:
                err = units["error"]
                rec.log(
                    entity(a, BY_CYCLE),
                    rr.SeriesLines(
                        names=[f"RMS error, log10 of {err}", f"peak |error|, log10 of {err}"],
                        colors=np.array([0x1F77B4FF, 0xD62728FF], dtype=np.uint32),
                        widths=[2.0, 2.0],
                    ),
                    rr.SeriesPoints(
                        names=[f"RMS error, log10 of {err}", f"peak |error|, log10 of {err}"],
                        colors=np.array([0x1F77B4FF, 0xD62728FF], dtype=np.uint32),
                        markers=["Circle", "Circle"],
                        marker_sizes=[3.0, 3.0],
                    ),
                    static=True,
                )
        if self.samples_per_cycle:
            rec.log(
                CYCLE_MARKER,
                rr.SeriesPoints(
                    names="cycle start",
                    colors=[_MARKER_GREY],
                    markers="Diamond",
                    marker_sizes=2.5,
                ),
                static=True,
            )

    def _document(self, axis: str, kind: str, t: float, switch: Entry | None = None) -> None:
        head = f"# axis {axis}: `{kind}`\n\ndriving from t = {t:.2f} s"
        if switch is not None:
            head += f", after the switch {switch.change} (command jump {switch.jump:.4g} V)"
        body = ""
        if self._describe is not None:
            try:
                body = self._describe(axis, kind)
            except Exception as exc:  # a description never stops the recording
                body = f"(no description: {type(exc).__name__}: {exc})"
        self._rec.set_time(TIMELINE, duration=t)
        self._rec.log(
            entity(axis, DESIGN),
            rr.TextDocument(f"{head}\n\n{body}".rstrip() + "\n", media_type="text/markdown"),
        )
        self._rec.reset_time()

    # -- chunks -----------------------------------------------------------------------------
    def append(self, t: np.ndarray, series_by_axis, *, entries=(), poses=None) -> None:
        """Log one chunk: sample times ``t`` (s), per axis its series (objects with the
        fields of :data:`SERIES`, in m and V), the text log's entries (:class:`Entry`, or
        ``(time, text)``) and the scene's ``poses`` (positions (K, n, 3), quaternions
        (K, n, 4; w first)) at those times.

        A chunk that cannot be written (a full disk) stops the recording, not the run: later
        chunks are dropped and :meth:`close` raises RecordingError with the reason."""
        if self.error is not None:
            return
        try:
            self._append(np.asarray(t, dtype=float), series_by_axis, entries, poses)
        except Exception as exc:  # rerun reports a failed file writer as RuntimeError
            self.error = f"{type(exc).__name__}: {exc}"
            _WRITER_FAILED.append(True)
            self.abandon()

    def _send_blueprint(self) -> None:
        if self._blueprint_sent:
            return
        N = self.samples_per_cycle
        self._rec.send_blueprint(
            blueprint(
                self.axes,
                with_scene=self._bodies is not None,
                cycle_period=N * self._dt if N and self._dt else None,
                limits=self.limits,
                scaled=self._scaled,
            )
        )
        self._blueprint_sent = True

    def _append(self, t, series_by_axis, entries, poses) -> None:
        rec = self._rec
        n = t.size
        if not n:
            return
        if n > 1:
            self._dt = float(t[1] - t[0])
        self._send_blueprint()
        if not self._docs_started and self._kinds:
            for a in self.axes:
                if a in self._kinds:
                    self._document(a, self._kinds[a], float(t[0]))
        self._docs_started = True
        time = rr.TimeColumn(TIMELINE, duration=t)
        if poses is not None and self._bodies:
            self._log_poses(t, *poses)
        scale = self._scale
        for a, series in series_by_axis.items():
            for field, name in SERIES.items():
                values = np.asarray(getattr(series, field), dtype=float)
                if scale[field] != 1.0:
                    values = values * scale[field]
                if field == "disturbance_estimate":
                    present = self._estimated(series, values)
                    if not present.all():
                        if present.any():
                            rec.send_columns(
                                entity(a, name),
                                indexes=[rr.TimeColumn(TIMELINE, duration=t[present])],
                                columns=rr.Scalars.columns(scalars=values[present]),
                            )
                        continue
                if field in _ROW_STYLED and (a, field) not in self._row_styled:
                    # The style with the first row only: the viewer carries it forward.
                    self._row_styled.add((a, field))
                    rec.send_columns(
                        entity(a, name),
                        indexes=[rr.TimeColumn(TIMELINE, duration=t[:1])],
                        columns=[
                            *rr.Scalars.columns(scalars=values[:1]),
                            *self._row_style(field),
                        ],
                    )
                    if n > 1:
                        rec.send_columns(
                            entity(a, name),
                            indexes=[rr.TimeColumn(TIMELINE, duration=t[1:])],
                            columns=rr.Scalars.columns(scalars=values[1:]),
                        )
                    continue
                rec.send_columns(
                    entity(a, name), indexes=[time], columns=rr.Scalars.columns(scalars=values)
                )
            saturated = np.asarray(getattr(series, "saturated", np.zeros(n, bool)), dtype=bool)
            if saturated.any():
                if a not in self._saturated_styled:  # styled once, when the first one comes
                    self._saturated_styled.add(a)
                    rec.log(
                        entity(a, SATURATED),
                        rr.SeriesPoints(
                            names="saturated sample (V)",
                            colors=_packed((214, 39, 40, 255)),
                            markers="Cross",
                            marker_sizes=3.0,
                        ),
                        static=True,
                    )
                rec.send_columns(
                    entity(a, SATURATED),
                    indexes=[rr.TimeColumn(TIMELINE, duration=t[saturated])],
                    columns=rr.Scalars.columns(
                        scalars=np.asarray(series.applied, dtype=float)[saturated]
                    ),
                )
        self._by_cycle(t, series_by_axis)
        self._entries(sorted((_entry(e) for e in entries), key=lambda e: e.time))
        self._k += n
        rec.flush(timeout_sec=FLUSH_TIMEOUT_S)

    def _log_poses(self, t: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> None:
        """The bodies' poses every :data:`SCENE_EVERY`-th sample (of the whole run); a parked
        part's not at all (it is not shown)."""
        self._log_frame(pos)
        k = self._k + np.arange(t.size)
        kept = np.flatnonzero(k % SCENE_EVERY == 0)
        if not kept.size:
            return
        t, pos, quat = t[kept], pos[kept], quat[kept]
        time = rr.TimeColumn(TIMELINE, duration=t)
        for i, body in enumerate(self._bodies):
            if _is_part(body):
                parked = self._parked.setdefault(i, pos[0, i].copy())
                rows = np.flatnonzero(np.any(pos[:, i] != parked, axis=1))
                if not rows.size:
                    continue
                index = rr.TimeColumn(TIMELINE, duration=t[rows])
            else:
                rows, index = slice(None), time
            self._rec.send_columns(
                f"{SCENE}/{body}",
                indexes=[index],
                columns=rr.Transform3D.columns(
                    translation=pos[rows, i], quaternion=_xyzw(quat[rows, i])
                ),
            )

    def _row_style(self, field: str) -> list:
        """The style of a series, as the columns of one row."""
        color, width = _STYLE[field]
        name = f"{_NAMES[field]} ({_axis_units(self._scaled)[field]})"
        return list(rr.SeriesLines.columns(names=[name], colors=_packed(color), widths=[width]))

    @staticmethod
    def _estimated(series, estimate: np.ndarray) -> np.ndarray:
        """The samples whose controller has a disturbance estimate: not those with mu^ = 0
        and u~ = u (a controller without one, e.g. a PID)."""
        u_tilde = getattr(series, "u_tilde", None)
        if u_tilde is None:
            return np.ones(estimate.size, dtype=bool)
        none = (estimate == 0.0) & (np.asarray(u_tilde) == np.asarray(series.command))
        return ~none

    def _log_frame(self, pos) -> None:
        if self._frame_logged:
            return
        self._frame_logged = True
        if "x_carriage" not in self._bodies:
            return
        i = self._bodies.index("x_carriage")
        boxes = [g for g in self._geometry if g["body"] == "x_carriage" and g["kind"] == "box"]
        if boxes:
            self._rec.log(
                f"{FRAME}/boxes", frame_boxes(boxes[0], pos[0, i], _x_travel()), static=True
            )

    def _by_cycle(self, t: np.ndarray, series_by_axis) -> None:
        """The phase timeline's per-cycle error, the cycle markers, the per-cycle RMS, peak."""
        N = self.samples_per_cycle
        if not N:
            return
        rec = self._rec
        k = self._k + np.arange(t.size)
        cycle = k // N + 1
        phase = (k % N) * (self._dt or 0.0)
        starts = (k % N) == 0
        if starts.any():
            rec.send_columns(
                CYCLE_MARKER,
                indexes=[rr.TimeColumn(TIMELINE, duration=t[starts])],
                columns=rr.Scalars.columns(scalars=np.zeros(int(starts.sum()))),
            )
        bounds = np.flatnonzero(np.diff(cycle)) + 1
        pieces = np.split(np.arange(t.size), bounds)
        scale = self._scale["error"]
        units = _axis_units(self._scaled)
        done = 0
        for a, series in series_by_axis.items():
            error = np.asarray(series.error, dtype=float) * scale
            for rows in pieces:
                c = int(cycle[rows[0]])
                if not cycle_logged(c):
                    continue
                path = cycle_entity(a, c)
                if (a, c) not in self._styled_cycles:
                    self._styled_cycles.add((a, c))
                    _style(
                        rec, path, f"cycle {c} ({units['error']})", cycle_color(c, self.cycles), 1.0
                    )
                rec.send_columns(  # on the phase timeline only: the learning tab's
                    path,
                    indexes=[rr.TimeColumn(PHASE, duration=phase[rows])],
                    columns=rr.Scalars.columns(scalars=error[rows]),
                )
            e = np.concatenate((self._pending_error[a], error))
            whole = e.size // N
            self._pending_error[a] = e[whole * N :]
            if whole:
                per = e[: whole * N].reshape(whole, N)
                rms = rms_by_cycle(per.ravel(), N)
                peak = np.max(np.abs(per), axis=1)
                ends = rr.TimeColumn(
                    TIMELINE, duration=(self._cycles + np.arange(whole) + 1) * N * self._dt
                )
                with np.errstate(divide="ignore", invalid="ignore"):
                    logged = np.log10(np.maximum(np.column_stack((rms, peak)), 1e-12))
                rec.send_columns(
                    entity(a, BY_CYCLE),
                    indexes=[ends],
                    columns=rr.Scalars.columns(scalars=logged.ravel()).partition([2] * whole),
                )
            done = whole
        self._cycles += done

    def _entries(self, entries: list[Entry]) -> None:
        if not entries:
            return
        rec = self._rec
        texts, levels, times = [], [], []
        changes: list[tuple[int, float, bool]] = []
        for e in entries:
            text = e.text
            if e.part is not None and e.kind in _PART_LEVELS:
                if e.kind == "arrived" or e.part not in self._part_number:
                    self._parts_seen += 1
                    self._part_number[e.part] = self._parts_seen
                number = self._part_number[e.part]
                text = f"part {number} (body {e.part}) {e.kind}"
                if e.kind != "picked":  # shown from its arrival until it is parked
                    changes.append((e.part, e.time, e.kind == "arrived"))
            elif e.kind == "switch" and e.axis is not None:
                self._switch(e)
            texts.append(f"{e.time:7.2f} s  {text}")
            levels.append(e.level)
            times.append(e.time)
        rec.send_columns(
            EVENTS,
            indexes=[rr.TimeColumn(TIMELINE, duration=times)],
            columns=rr.TextLog.columns(text=texts, level=levels),
        )
        if changes:
            self._show_parts(changes)

    def _show_parts(self, changes: list[tuple[int, float, bool]]) -> None:
        """Each part's boxes from its arrival (logged at that time), cleared when it is parked
        (placed, missed): one call per part and kind of change."""
        for part in sorted({p for p, _, _ in changes}):
            geoms = self._part_shapes.get(part)
            if not geoms:
                continue
            path = f"{SCENE}/part_{part}/boxes"
            shows = [t for p, t, shown in changes if p == part and shown]
            hides = [t for p, t, shown in changes if p == part and not shown]
            k, m = len(geoms), len(shows)
            if m:
                columns = rr.Boxes3D.columns(
                    half_sizes=np.tile([g["size"] for g in geoms], (m, 1)),
                    centers=np.tile([g["pos"] for g in geoms], (m, 1)),
                    quaternions=np.tile([_xyzw(g["quat"]) for g in geoms], (m, 1)),
                    colors=np.tile(_colors(geoms), (m, 1)),
                ).partition([k] * m)
                self._rec.send_columns(
                    path,
                    indexes=[rr.TimeColumn(TIMELINE, duration=shows)],
                    columns=[*columns, *rr.Boxes3D.columns(fill_mode=["solid"] * m)],
                )
            if hides:
                self._rec.send_columns(
                    path,
                    indexes=[rr.TimeColumn(TIMELINE, duration=hides)],
                    columns=rr.Clear.columns(is_recursive=[False] * len(hides)),
                )

    def _switch(self, e: Entry) -> None:
        """A switch's marker on its axis's views and the axis's new design document."""
        rec = self._rec
        self._switches += 1
        path = entity(e.axis, f"{MARKERS}/switch_{self._switches:02d}")
        rec.log(
            path,
            rr.SeriesPoints(
                names=f"switch {e.change} at {e.time:.2f} s, jump {e.jump:.3g} V",
                colors=[_SWITCH_MAGENTA],
                markers="Asterisk",
                marker_sizes=6.0,
            ),
            static=True,
        )
        rec.send_columns(
            path,
            indexes=[rr.TimeColumn(TIMELINE, duration=[e.time])],
            columns=rr.Scalars.columns(scalars=[0.0]),
        )
        new = (e.change or "").split("->")[-1].strip() or "?"
        self._document(e.axis, new, e.time, switch=e)

    def close(self, note: str = "") -> Path:
        """Finish the file, read it back, and rename it to its final path. Raises
        RecordingError (the file left at its partial path) when any of it fails."""
        try:
            if self.error is not None:
                raise OSError(f"writing stopped: {self.error}")
            self._send_blueprint()
            if note:
                self._rec.log(EVENTS, rr.TextLog(note, level="WARN"), static=True)
            self._rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
            if not _disconnect(self._rec):
                raise OSError(f"its writer did not stop within {FLUSH_TIMEOUT_S:g} s")
            _verify(self.partial)
            os.replace(self.partial, self.path)
        except Exception as exc:  # rerun reports a full disk as its own error type
            _WRITER_FAILED.append(True)
            raise RecordingError(
                f"cannot write the recording {self.path} (kept as {self.partial.name}): {exc}"
            ) from exc
        finally:
            self._release()
        return self.path

    def abandon(self) -> None:
        """Stop writing, leaving what was flushed at the partial path."""
        _disconnect(self._rec)
        self._release()

    def _release(self) -> None:
        if self._lock is not None:
            with contextlib.suppress(OSError):
                os.unlink(self._lock_path)
            os.close(self._lock)
            self._lock = None


_RIG_TEXT = {
    "end_stop": "axis {} reached an end stop",
    "force_limit": "axis {} drive reached its force limit",
    "fold_back": "axis {} drive folded back to its continuous rating (I2t)",
}


def gantry_entries(events, switches, rig_events=()) -> list[Entry]:
    """The text log's entries of a run's task events (their parts numbered as they arrive
    by the writer), controller switches and end stops."""
    out = [
        Entry(e.time, f"part {e.part} {e.kind}", _PART_LEVELS.get(e.kind, "INFO"), e.kind, e.part)
        for e in events
    ]
    out += [
        Entry(e.time, _RIG_TEXT.get(e.kind, e.kind).format(e.axis), "WARN", e.kind, axis=e.axis)
        for e in rig_events
    ]
    out += [
        Entry(
            s.time,
            f"axis {s.axis} controller switch {s.name}: command jump {s.command_jump:.4g} V",
            "WARN",
            "switch",
            axis=s.axis,
            change=s.name,
            jump=s.command_jump,
        )
        for s in switches
    ]
    return out


def write_recording(
    run: GantryRun,
    path: str | Path,
    *,
    drive_limits: tuple[float, float],
    note: str = "",
    kinds: Mapping[str, str] | None = None,
    describe: Callable[[str, str], str] | None = None,
) -> Path:
    """Write a whole gantry run to the ``.rrd`` file ``path``; read back before returning.
    Raises RecordingError (an OSError) when it cannot be written or does not read back."""
    scene = run.scene
    N = run.task.samples_per_cycle
    writer = RecordingWriter(
        path,
        limits=drive_limits,
        samples_per_cycle=N,
        scene=(scene["bodies"], scene["geometry"]),
        cycles=max(1, -(-run.time.size // N)),
        kinds=kinds,
        describe=describe,
    )
    try:
        poses = (scene["position"], scene["quaternion"]) if run.time.size else None
        entries = gantry_entries(run.events, run.switches, run.rig_events)
        writer.append(run.time, run.axes, entries=entries, poses=poses)
    except BaseException:
        writer.abandon()
        raise
    return writer.close(note)


def write_loop_recording(
    result,
    path: str | Path,
    *,
    axis: str,
    dt: float,
    limits: tuple[float, float],
    samples_per_cycle: int | None = None,
    note: str = "",
) -> Path:
    """Write a transfer-function loop (:class:`controllers.LoopResult`) as one axis ``axis``,
    in the plant's own units."""
    steps = result.output.size
    writer = RecordingWriter(
        path,
        axes=(axis,),
        limits=limits,
        samples_per_cycle=samples_per_cycle,
        cycles=-(-steps // samples_per_cycle) if samples_per_cycle else None,
        output_unit=None,
    )
    try:
        writer.append(np.arange(steps) * dt, {axis: result})
    except BaseException:
        writer.abandon()
        raise
    return writer.close(note)


def _verify(path: Path) -> None:
    """Read the file back: a full disk can leave a short file without any error on writing."""
    import rerun.chunk

    try:
        reader = rerun.chunk.RrdReader(str(path))
        ok = any(s.application_id == APPLICATION_ID for s in reader.recordings())
    except (RuntimeError, OSError) as exc:
        raise OSError(f"{path} does not read back as a recording: {exc}") from exc
    if not ok:
        raise OSError(f"{path} holds no {APPLICATION_ID} recording after writing")
