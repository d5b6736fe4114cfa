"""Whole runs written at once: a gantry run (:func:`write_recording`), a transfer-function
loop (:func:`write_loop_recording`), and the text log's entries of a run's events."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from ...rig.run import GantryRun
from .common import PART_LEVELS, Entry
from .writer import RecordingWriter

_RIG_TEXT = {
    "end_stop": "axis {} reached an end stop",
    "force_limit": "axis {} drive reached its force limit",
    "fold_back": "axis {} drive folded back to its continuous rating (I2t)",
}


def gantry_entries(events, switches, rig_events=(), belt_events=()) -> list[Entry]:
    """The text log's entries of a run's task events (their parts named by number), belt
    speed changes, controller switches, end stops and the servo drives' limits."""
    out = [
        Entry(
            e.time,
            f"part {getattr(e, 'number', 0) or e.part} {e.kind}",
            PART_LEVELS.get(e.kind, "INFO"),
            e.kind,
            e.part,
        )
        for e in events
    ]
    out += [
        Entry(e.time, _RIG_TEXT.get(e.kind, e.kind).format(e.axis), "WARN", e.kind, axis=e.axis)
        for e in rig_events
    ]
    out += [Entry(e.time, e.text, "WARN", "belt", change=e.text) for e in belt_events]
    out += [
        Entry(
            s.time,
            f"axis {s.axis} controller switch {s.name}: command jump {s.command_jump:.4g} V",
            "WARN",
            "switch",
            axis=s.axis,
            change=s.name,
            jump=s.command_jump,
            switched_in=s.kind or None,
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
        writer.append(
            run.time,
            run.axes,
            entries=entries,
            poses=poses,
            cycle_starts=getattr(run, "cycle_starts", None) or None,
        )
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
