"""A gantry run streamed to its directory as it is simulated, one chunk (a cycle) at a time.

- ``series.f64``: every sample's values as rows of little-endian float64, appended chunk by
  chunk; ``series.json`` names the columns (``time``, then per axis ``<axis>.<field>`` for
  each field of :class:`gantry_sim.rig.env.AxisSample`). A reader takes the whole rows there
  are (:func:`read_series`); a run killed mid-write leaves at most a part of one row.
- ``events.jsonl``: one line per task event (time, kind, ``part``: the part's number, 1 for
  the first to arrive; ``body``: the body slot that carries it), per change of the belt's
  speed (kind ``belt_speed``), per controller switch and per end stop.
- ``cycles.jsonl``: one line per completed task cycle, written when it ends: its index, its
  first sample, its start and end time and its length (``samples``: the task's cycle, which
  follows the belt when its speed varies), per axis the RMS and peak tracking error over
  the cycle (m), and the task's counts at the end of the chunk it ended in.

Each chunk is flushed to the operating system when written, so what a killed run completed
is on disk.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..rig.env import AxisSample
from ..rig.mjcf import AXES
from ..rig.run import AxisSeries
from .rundir import atomic_write_json
from .statistics import CycleFigures

__all__ = [
    "SeriesWriter",
    "read_series",
    "series_columns",
]

FIELDS = AxisSample._fields


def series_columns() -> list[str]:
    """The columns of ``series.f64``, in order."""
    return ["time", *(f"{a}.{f}" for a in AXES for f in FIELDS)]


class SeriesWriter:
    """Appends a run's chunks to ``series.f64``, ``events.jsonl`` and ``cycles.jsonl`` in
    ``directory``. ``samples_per_cycle`` (the task's nominal cycle) and ``dt`` (the control
    period, s) are written to ``series.json``."""

    def __init__(self, directory: Path, *, samples_per_cycle: int, dt: float) -> None:
        self.directory = Path(directory)
        self.samples_per_cycle = samples_per_cycle
        self.columns = series_columns()
        atomic_write_json(
            self.directory / "series.json",
            {
                "columns": self.columns,
                "dtype": "<f8",
                "samples_per_cycle": samples_per_cycle,
                "control_dt": dt,
                "units": {
                    "time": "s",
                    **{f"{a}.{f}": _UNITS[f] for a in AXES for f in FIELDS},
                },
            },
        )
        self._series = open(self.directory / "series.f64", "ab")
        self._events = open(self.directory / "events.jsonl", "a", encoding="utf-8")
        self._cycles = open(self.directory / "cycles.jsonl", "a", encoding="utf-8")
        self.samples = 0
        self.cycles = 0
        self._dt = dt

    def append(
        self,
        time: np.ndarray,
        axes: dict[str, list[AxisSample]],
        events,
        counts,
        *,
        cycles: Sequence[CycleFigures] = (),
        belt: dict | None = None,
        drives: dict | None = None,
        controllers=None,
    ) -> None:
        """Append one chunk: its sample times, each axis's samples (AxisSample tuples, or their
        (samples, fields) float array), the task's events and switches of the chunk (objects
        with ``time``), the task's counts at its end, and the cycles it completed (their
        figures, :class:`gantry_sim.output.statistics.CycleFigures`); when the task follows
        the belt its measured speed (m/s) and the cycle's period (samples) at the chunk's
        end; with servo drives, each axis's motor force figures of the chunk
        (:func:`gantry_sim.rig.servo.drive_figures`); ``controllers(t)``, what drives each
        axis in a cycle that ends at ``t`` s (axis -> its ``kind`` and ``feedforward``),
        written with each cycle."""
        n = time.size
        block = np.empty((n, len(self.columns)))
        block[:, 0] = time
        j = 1
        for a in AXES:
            rows = np.asarray(axes[a], dtype=float).reshape(n, len(FIELDS))
            block[:, j : j + len(FIELDS)] = rows
            j += len(FIELDS)
        self._series.write(block.astype("<f8", copy=False).tobytes())
        self._series.flush()
        for e in events:
            self._events.write(json.dumps(_event(e)) + "\n")
        self._events.flush()
        self.samples += n
        for c in cycles:
            self.cycles += 1
            line = {
                "cycle": self.cycles,
                "start_sample": c.start,
                "start_s": c.start * self._dt,
                "end_s": c.end * self._dt,
                "samples": c.end - c.start,
                "rms_error_m": c.rms_error,
                "max_abs_error_m": c.max_abs_error,
                "parts": {
                    "arrived": counts.arrived,
                    "picked": counts.picked,
                    "placed": counts.placed,
                    "missed": counts.missed,
                },
            }
            if belt is not None:
                line["belt"] = belt
            if drives is not None:
                line["drives"] = drives
            if controllers is not None:
                line["controllers"] = controllers(c.end * self._dt)
            self._cycles.write(json.dumps(line) + "\n")
        if cycles:
            self._cycles.flush()

    def close(self) -> None:
        for f in (self._series, self._events, self._cycles):
            if not f.closed:
                f.flush()
                os.fsync(f.fileno())
                f.close()


_UNITS = {
    "reference": "m",
    "measurement": "m",
    "position": "m",
    "disturbance": "V",
    "controller_error": "m",
    "command": "V",
    "applied": "V",
    "u_tilde": "V",
    "disturbance_estimate": "V",
    "saturated": "1",
    "fault": "1",
    "predicted_error": "m",
}


def _event(e) -> dict:
    if hasattr(e, "part"):  # a task event: the part by number, and its body slot
        return {"time_s": e.time, "kind": e.kind, "part": e.number or e.part, "body": e.part}
    if hasattr(e, "speed_to"):  # a change of the belt's speed
        return {
            "time_s": e.time,
            "kind": e.kind,
            "speed_from_m_s": e.speed_from,
            "speed_to_m_s": e.speed_to,
            "text": e.text,
        }
    if hasattr(e, "kind"):  # a rig event: an end stop
        return {"time_s": e.time, "kind": e.kind, "axis": e.axis}
    return {
        "time_s": e.time,
        "kind": "switch",
        "axis": e.axis,
        "change": e.name,
        "command_jump_v": e.command_jump,
    }


def read_series(directory: Path) -> tuple[np.ndarray, dict[str, AxisSeries]]:
    """The streamed series of a run directory: its sample times and per axis an
    :class:`AxisSeries` (memory-mapped where it can be), the whole rows only."""
    directory = Path(directory)
    header = json.loads((directory / "series.json").read_text(encoding="utf-8"))
    width = len(header["columns"])
    path = directory / "series.f64"
    rows = path.stat().st_size // (8 * width)
    if rows:
        data = np.memmap(path, dtype="<f8", mode="r", shape=(rows, width))
    else:
        data = np.empty((0, width))
    cols = {name: j for j, name in enumerate(header["columns"])}
    axes = {}
    for a in AXES:
        c = {f: data[:, cols[f"{a}.{f}"]] for f in FIELDS}
        axes[a] = AxisSeries(
            reference=np.asarray(c["reference"]),
            measurement=np.asarray(c["measurement"]),
            error=np.asarray(c["position"]) - np.asarray(c["reference"]),
            command=np.asarray(c["command"]),
            applied=np.asarray(c["applied"]),
            disturbance_estimate=np.asarray(c["disturbance_estimate"]),
            u_tilde=np.asarray(c["u_tilde"]),
            saturated=np.asarray(c["saturated"]) != 0.0,
            fault=np.asarray(c["fault"]) != 0.0,
            disturbance=np.asarray(c["disturbance"]),
        )
    return np.asarray(data[:, 0]), axes
