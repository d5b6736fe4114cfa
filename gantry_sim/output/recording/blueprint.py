"""The recording's blueprint: its tabs and views.

Every time-series view of the ``axes`` tab opens on the whole run, from 0 to its end, the
rows aligned (the view from cycle 3 on too: its data start there, its axis at 0): rerun
0.41 ignores a view's ``view_range`` under ``TimeAxis(link="LinkToGlobal")`` and shows the
shared range, about 60 s around the time cursor, so each view's time axis is independent,
set to the run's span. The price: zooming one view does not zoom the others (a view's zoom
is reset by double-clicking it). Legends are hidden, but on the learning tab (which colour
is which cycle): each view's title names its series, their colours and units, and hovering
a line names it, so that no legend covers the data."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import rerun.blueprint as rrb
from rerun.encodings import TimeRange, TimeRangeBoundary

from ...rig.mjcf import AXES
from .common import (
    BELT_SERIES,
    BY_CYCLE,
    COMMAND_BY_CYCLE,
    CYCLE,
    DESIGN,
    DRIVE,
    DRIVES_DOC,
    ERROR_BY_CYCLE,
    EVENTS,
    FORCE_STYLE,
    LEARNING_TAB,
    MARKERS,
    PER_CYCLE_TAB,
    PHASE,
    SCENE,
    STEADY_FROM_CYCLE,
    SUMMARY,
    TIMELINE,
    axis_limits,
    axis_units,
    entity,
)
from .cycles import CYCLE_LENGTH

# common.cycle_logged (every 50th past 100), and CycleLog.log_around's (a belt step's)
LOGGED_CYCLES = "cycles 1-5, every 5th, those at a belt step"


LEGEND_ROOM = 1.4  # the learning views' phase axis, in cycle periods: the legend beyond 1


def _ts(
    name: str,
    contents: list[str],
    *,
    span: float | None = None,
    start: float = 0.0,
    legend: bool = False,
    **options,
):
    """A time-series view, its legend hidden (``legend``: shown at the top right), its time
    axis from ``start`` to ``span`` s (``span`` None: rerun's default, the data's range)."""
    axis = (
        rrb.TimeAxis(
            link="Independent",
            view_range=TimeRange(
                TimeRangeBoundary.absolute(seconds=start), TimeRangeBoundary.absolute(seconds=span)
            ),
        )
        if span
        else rrb.TimeAxis(link="Independent")
    )
    return rrb.TimeSeriesView(
        origin="/",
        contents=contents,
        name=name,
        axis_x=axis,
        plot_legend=rrb.PlotLegend("RightTop", visible=True)
        if legend
        else rrb.PlotLegend(visible=False),
        **options,
    )


def tick_range(low: float, high: float) -> tuple[float, float]:
    """A y range around [low, high] whose powers-of-10 ticks (rerun's) label at least three
    values and at most seven: a step's worth of margin on each side."""
    span = max(high - low, abs(high) * 0.02, 1e-12)  # a flat line: +-1 % around it
    step = 10 ** math.floor(math.log10(span))
    while True:
        lo, hi = (math.floor(low / step) - 1) * step, (math.ceil(high / step) + 1) * step
        if (hi - lo) / step <= 6:
            return lo, hi
        step *= 10


def readable_range(low: float, high: float, most: float = math.inf) -> tuple[float, float] | None:
    """A y range around [low, high] (which holds 0, where the markers are) on which rerun's
    powers-of-10 ticks label three values at least, or None when its own range does: data
    whose span holds fewer than three multiples of its power of ten (0 to 10 mm, +-60 um)
    get the next multiples, and 5 % of margin so that no label sits on an edge. rerun labels
    a step only some 15 px apart: where the span holds more than ``most`` steps of its power
    of ten (+-4900 um on a view of 140 px), it labels the next power's, and the range is
    widened to three of those."""
    if not (math.isfinite(low) and math.isfinite(high)) or high <= low:
        return None
    s = 10 ** math.floor(math.log10(high - low))
    if (high - low) / s > most:
        s *= 10
    a, b = math.ceil(low / s), math.floor(high / s)
    if b - a + 1 >= 3:
        return None
    while b - a + 1 < 3:
        if low - (a - 1) * s <= (b + 1) * s - high:
            a -= 1
        else:
            b += 1
    lo, hi = min(low, a * s), max(high, b * s)
    pad = 0.05 * (hi - lo)
    return lo - pad, hi + pad


ERROR_STEPS = 8  # the steps of its power of ten rerun labels on the tracking error's view


def force_range(peak: float) -> tuple[float, float] | None:
    """The motor force view's y range: 0 to the smallest 1 or 2 times a power of ten at or
    above ``peak`` (N), with 5 % of margin; None without a positive finite peak. On the short
    view (about 60 px at 1080p) rerun labels two steps of its powers-of-ten ticks at most."""
    if not (math.isfinite(peak) and peak > 0):
        return None
    top = one_or_two_powers(peak)
    return -0.05 * top, 1.05 * top


def one_or_two_powers(x: float) -> float:
    """The smallest 1 or 2 times a power of ten at or above ``x`` (> 0): a range's end that
    rerun labels on a short view."""
    k = math.floor(math.log10(x))
    return next(m * 10.0**j for j in (k, k + 1) for m in (1, 2) if m * 10.0**j >= x)


# The steady band may leave the steady view by this much of its peak (its peaks clipped)
# for a scale of +-2 steps instead of +-1 of the next power of ten.
STEADY_CLIP = 0.8


def steady_range(low: float, high: float) -> tuple[float, float] | None:
    """The steady error's y range around [low, high]: +-s or +-2 s (s a power of ten), the
    smallest at or above :data:`STEADY_CLIP` of the larger |bound|, with 5 % of margin. On
    the short steady view (about 125 px at 1080p) rerun labels its powers-of-10 ticks only
    some 30 px apart or more: four steps at most, so +-2.5 steps (+-25 um) would be
    labelled at the next power of ten alone (0); +-2 or +-1 steps label five or three values
    (-20 to 20 um, -100 to 100 um). None when the bounds are not finite or both 0."""
    if not (math.isfinite(low) and math.isfinite(high)):
        return None
    peak = max(abs(low), abs(high))
    if peak <= 0:
        return None
    half = one_or_two_powers(STEADY_CLIP * peak)
    return -1.05 * half, 1.05 * half


def padded_range(low: float, high: float) -> tuple[float, float] | None:
    """[low, high] with 5 % of margin on each side (None when it is empty or not finite)."""
    if not (math.isfinite(low) and math.isfinite(high)) or high <= low:
        return None
    pad = 0.05 * (high - low)
    return low - pad, high + pad


VIEW_FIELDS = {  # the series each view of an axis shows (for its extent)
    "position": ("reference", "measurement"),
    "error": ("error",),
    "input": ("command", "applied", "disturbance_estimate"),
}


def _y_range(r) -> dict:
    return {} if r is None else {"axis_y": rrb.ScalarAxis(range=r, zoom_lock=False)}


# The levels of the events that change a run's course (belt speed changes, controller
# switches, end stops, drive limits, missed parts), which the axes tab lists; the parts'
# routine arrivals, picks and places (INFO) are in the 3D tab's log and on the markers.
NOTABLE_LEVELS = ("CRITICAL", "ERROR", "WARN")


def _events(notable: bool = False) -> rrb.TextLogView:  # a view appears once: one per tab
    return rrb.TextLogView(
        origin=f"/{EVENTS}",
        name="events: belt, switches, limits, missed parts" if notable else "events",
        rows=rrb.TextLogRows(filter_by_log_level=list(NOTABLE_LEVELS)) if notable else None,
        columns=rrb.TextLogColumns(
            timeline_columns=[
                rrb.encodings.TimelineColumn(TIMELINE, visible=False),  # in the text
                rrb.encodings.TimelineColumn(PHASE, visible=False),
                rrb.encodings.TimelineColumn(CYCLE, visible=False),
            ],
            text_log_columns=[
                rrb.encodings.TextLogColumn("LogLevel"),
                rrb.encodings.TextLogColumn("Body"),
                rrb.encodings.TextLogColumn("EntityPath", visible=False),
            ],
        ),
    )


def blueprint(
    axes=AXES,
    *,
    with_scene: bool = True,
    cycle_period: float | None = None,
    limits: Mapping[str, tuple[float, float]] | tuple[float, float] = (-math.inf, math.inf),
    scaled: bool = True,
    active_tab: str | None = None,
    timeline: str = TIMELINE,
    duration: float | None = None,
    steady_from_s: float | None = None,
    with_belt: bool = False,
    with_drives: bool = False,
    drive_ratings: Mapping[str, tuple[float, float]] | None = None,
    command_limits: Mapping[str, float | None] | None = None,
    belt_ranges: dict | None = None,
    extents: dict | None = None,
) -> rrb.Blueprint:
    """The recording's blueprint: tabs ``axes`` (the default: per axis position, error, the
    error from cycle :data:`STEADY_FROM_CYCLE` on, command, applied and disturbance estimate,
    and with ``with_drives`` the motor force by cycle, ``drive_ratings`` (axis -> peak and
    continuous rating, N) in its title;
    with ``with_belt`` the belt's speed and the cycle's period; the event log),
    ``learning across cycles`` (the error against the phase), ``per-cycle RMS and peak``
    (um, whole run and from cycle 3 on; with ``with_drives`` each axis's motor force per cycle
    against its drive's ratings; with ``command_limits`` (axis -> the drive limit |u| V, or
    None) each cycle's peak |u| against it; the run summary), ``gantry 3D`` (with the event
    log) and ``controllers`` (each axis's design document; with ``with_drives`` the drives'
    ratings). ``duration``: the run's length (s),
    what every time-series view opens on; ``steady_from_s``: where cycle 3 starts (default
    two cycle periods); ``belt_ranges``: the belt views' y ranges (``speed``, ``period``:
    (low, high), :func:`tick_range`); ``extents``: ``(axis, view) -> (low, high)`` of the
    data of the views ``position``, ``error``, ``steady``, ``input``, ``per_cycle`` (the
    per-cycle figures from cycle 3 on), which get a y range of
    three labelled ticks where rerun's own would not (:func:`readable_range`).
    ``active_tab`` and ``timeline`` select the tab and the timeline shown on opening (the
    screenshots' variants)."""
    u = axis_units(scaled)
    per_axis = axis_limits(axes, limits)

    def lim(a: str) -> str:
        lo, hi = per_axis[a]
        return f"; drive limits {lo:g} to {hi:g} V" if np.isfinite(lo) or np.isfinite(hi) else ""

    marks = [f"/{MARKERS}/**"]
    columns, learning, per_cycle, docs = [], [], [], []
    if steady_from_s is None and cycle_period:
        steady_from_s = (STEADY_FROM_CYCLE - 1) * cycle_period

    def y(a: str, view: str) -> dict:
        e = (extents or {}).get((a, view))
        if e and view == "steady":  # always its own range: rerun's would fit the transient
            return _y_range(steady_range(*e))
        if e and view == "force":  # from 0 to a round value (a short view: two labels)
            return _y_range(force_range(e[1]))
        # the tall error view (about 140 px at 1080p) labels 8 steps at most
        return _y_range(
            readable_range(*e, most=ERROR_STEPS if view == "error" else math.inf) if e else None
        )

    for a in axes:
        own = [*marks, f"/axes/{a}/{MARKERS}/**"]
        error = [f"/{entity(a, 'error')}", *own]
        views = [
            _ts(
                f"{a}: position ({u['reference']}): reference r grey, measured y blue",
                [f"/axes/{a}/position/**", *own],
                span=duration,
                **y(a, "position"),
            ),
            _ts(
                f"{a}: tracking error e = y - r ({u['error']})",
                error,
                span=duration,
                **y(a, "error"),
            ),
        ]
        # The full error's scale is the start-up transient's (thousands of um): it needs the
        # height for rerun's powers-of-10 ticks to show more than one label.
        shares = [2, 3.5]
        if steady_from_s is not None:
            ranges = rrb.VisibleTimeRange(
                TIMELINE,
                start=TimeRangeBoundary.absolute(seconds=steady_from_s),
                end=TimeRangeBoundary.infinite(),
            )
            views.append(
                _ts(  # its axis from 0, as the rows above: the same times at the same place
                    f"{a}: error ({u['error']}) from cycle {STEADY_FROM_CYCLE} on",
                    error,
                    span=duration,
                    time_ranges=ranges,
                    **y(a, "steady"),
                )
            )
            shares.append(2.0)
        views.append(
            _ts(  # the estimate mu^ is in V at the drive, as the command: one view for both
                f"{a}: u blue, u_act orange, estimate mu^ green (V{lim(a)})",
                [f"/axes/{a}/input/**", f"/{entity(a, 'disturbance_estimate')}", *own],
                span=duration,
                **y(a, "input"),
            )
        )
        shares.append(2.0)
        if with_drives:  # the motor force at each cycle's end, its scale the force's own
            peak, continuous = (drive_ratings or {}).get(a, (None, None))
            rated = f"; rated {peak:g} peak, {continuous:g} continuous" if peak else ""
            views.append(
                _ts(
                    f"{a}: motor force by cycle (N{rated}): peak red, RMS blue",
                    [f"/axes/{a}/{DRIVE}/peak_force", f"/axes/{a}/{DRIVE}/rms_force", *own],
                    span=duration,
                    **y(a, "force"),
                )
            )
            shares.append(1.5)
        columns.append(rrb.Vertical(*views, row_shares=shares, name=f"axis {a}"))
        by_cycle = f"/{entity(a, ERROR_BY_CYCLE)}"
        # the phase axis wider than the cycle (0, 1 and 2 s labelled): the legend at its right
        # end, past the cycle's end, covers no data
        phase = {"span": cycle_period * LEGEND_ROOM, "start": -0.05} if cycle_period else {}
        learning.append(
            rrb.Vertical(
                _ts(
                    f"{a}: error ({u['error']}) by phase (s; timeline phase), {LOGGED_CYCLES}",
                    [f"{by_cycle}/**"],
                    legend=True,
                    **phase,
                ),
                _ts(
                    f"{a}: error ({u['error']}) against the phase (s), from cycle "
                    f"{STEADY_FROM_CYCLE} on",
                    [f"{by_cycle}/**"]
                    + [f"- {by_cycle}/cycle_{c:03d}" for c in range(1, STEADY_FROM_CYCLE)],
                    legend=True,
                    **phase,
                ),
                name=f"axis {a}",
            )
        )
        rms = [f"/axes/{a}/{BY_CYCLE}/**"]
        # every cycle on the x axis; the second view's y axis on the cycles from 3 on (a time
        # range would draw cycle 2 too: a range query takes the value at its start)
        steady = (extents or {}).get((a, "per_cycle"))
        scale = {}
        if steady:
            lo, hi = steady
            scale = _y_range(readable_range(lo, hi) or (lo - 0.05 * hi, 1.05 * hi))
        force = []
        if with_drives:  # the servo drives' motor force against their ratings
            force.append(
                _ts(
                    f"{a}: motor force (N) by cycle: peak red, RMS blue, ratings grey",
                    [f"/axes/{a}/{DRIVE}/{name}" for name in FORCE_STYLE],
                )
            )
        limit = (command_limits or {}).get(a)
        if limit:  # each cycle's peak |u| against the drive limit, from 0 to the limit
            force.append(
                _ts(
                    f"{a}: peak |u| by cycle blue, drive limit grey (V)",
                    [f"/axes/{a}/{COMMAND_BY_CYCLE}/**"],
                    **_y_range(padded_range(0.0, limit)),
                )
            )
        per_cycle.append(
            rrb.Vertical(
                _ts(f"{a}: per-cycle RMS blue and peak |error| red ({u['error']})", rms),
                _ts(
                    f"{a}: RMS and peak ({u['error']}), the last cycles' scale",
                    rms,
                    **scale,
                ),
                *force,
                name=f"axis {a}",
            )
        )
        docs.append(rrb.TextDocumentView(origin=f"/{entity(a, DESIGN)}", name=f"{a}: controller"))

    bottom: list = []
    if with_belt:
        speed = [f"/{BELT_SERIES['speed'][0]}", f"/{BELT_SERIES['measured_speed'][0]}"]
        bottom += [
            # no markers here: at 0 they would squash the speed's and the period's lines
            _ts(
                "belt speed (mm/s): set grey, measured blue",
                speed,
                span=duration,
                **_y_range((belt_ranges or {}).get("speed")),
            ),
            _ts(
                "cycle period from the belt purple, cycle lengths green (samples)",
                [f"/{BELT_SERIES['period'][0]}", f"/{CYCLE_LENGTH}"],
                span=duration,
                **_y_range((belt_ranges or {}).get("period")),
            ),
        ]
    bottom.append(_events(notable=True))
    lower = rrb.Horizontal(*bottom, column_shares=[2, 2, 3][-len(bottom) :])
    tabs = [
        rrb.Vertical(rrb.Horizontal(*columns), lower, row_shares=[6, 1.5], name="axes"),
        rrb.Horizontal(*learning, name=LEARNING_TAB),
        rrb.Horizontal(
            *per_cycle,
            rrb.TextDocumentView(origin=f"/{SUMMARY}", name="run summary"),
            column_shares=[3] * len(per_cycle) + [2.2],
            name=PER_CYCLE_TAB,
        ),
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
                _events(),
                column_shares=[3, 2],
                name="gantry 3D",
            )
        )
    if with_drives:  # the drives' ratings under the controllers
        tabs.append(
            rrb.Vertical(
                rrb.Horizontal(*docs),
                rrb.TextDocumentView(origin=f"/{DRIVES_DOC}", name="drives: limits and ratings"),
                row_shares=[5, 1.2],
                name="controllers",
            )
        )
    else:
        tabs.append(rrb.Horizontal(*docs, name="controllers"))
    names = [t.name for t in tabs]
    return rrb.Blueprint(
        rrb.Tabs(*tabs, active_tab=names.index(active_tab) if active_tab else 0),
        rrb.BlueprintPanel(state="hidden"),
        rrb.SelectionPanel(state="hidden"),
        rrb.TimePanel(state="collapsed", timeline=timeline, play_state="Following"),
    )
