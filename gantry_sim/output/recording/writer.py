"""The recording's file and its chunks: :class:`RecordingWriter` writes a run chunk by chunk
with ``send_columns`` (logging observes the run and never takes part in it), through
``NAME.rrd.partial``, renamed to ``NAME.rrd`` once closed and read back."""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
import rerun as rr

from ...rig.mjcf import AXES
from .blueprint import blueprint, tick_range
from .common import (
    APPLICATION_ID,
    BELT_MARKER,
    BELT_ORANGE,
    CYCLE,
    DESIGN,
    DRIVE,
    DRIVE_SERIES,
    EVENTS,
    FORCE_STYLE,
    MARKERS,
    PART_LEVELS,
    SCALE,
    STEADY_CYCLES,
    STEADY_FROM_CYCLE,
    SWITCH_MAGENTA,
    TIMELINE,
    Entry,
    as_entry,
    axis_limits,
    axis_units,
    entity,
    marker,
    style,
)
from .cycles import CycleLog, merge_extent
from .documents import (
    deferring,
    has_pending_margins,
    log_case,
    log_design,
    log_document,
    log_ratings,
    log_summary,
    resolve_margins,
)
from .files import (
    FLUSH_TIMEOUT_S,
    WRITER_FAILURES,
    RecordingError,
    disconnect,
    partial_path,
    verify_recording,
)
from .scene import SceneLog
from .series import SeriesLog

# Series whose style goes with their first row, not in a static chunk of their own: the
# error, whose rows are whole cycles (what a killed run's partial recording is checked by).
_ROW_STYLED = ("error",)


class RecordingWriter:
    """A recording written chunk by chunk.

    Parameters
    ----------
    path : the ``.rrd`` file to write (through ``path.rrd.partial``).
    axes : the axes recorded (gantry axes, or a transfer-function plant's one axis).
    limits : the drive limits (V), per axis (axis -> (lower, upper)) or one pair for every
        axis, logged once (static) and named in the command views.
    samples_per_cycle : for the phase timeline and the per-cycle series, if the run has cycles
        (the task's nominal cycle: the cycles are cut where :meth:`append`'s ``cycle_starts``
        say, else every ``samples_per_cycle`` samples).
    scene : (bodies, geometry) of the 3D scene, or None for a run without one.
    cycles : the run's planned number of cycles: the per-cycle colours go from the first to
        this one (default 30; later cycles take the last colour); with the cycle's period it
        gives the planned length the views open on until the run's own is known.
    kinds : axis -> the controller kind that drives it from the start, for the design
        documents (none are written without it) and the cycle series' names.
    describe : ``describe(axis, kind)`` -> markdown of that axis's controller of that kind
        (e.g. :func:`describe_controller` of it), called when a design takes effect;
        without it a document names the kind only.
    output_unit : ``"m"`` (a gantry: positions logged in mm, errors in um) or None (a plant
        in its own units, logged as they are).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        axes=AXES,
        limits: Mapping[str, tuple[float, float]] | tuple[float, float],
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
        self.limits = axis_limits(self.axes, limits)
        self.samples_per_cycle = samples_per_cycle
        self.cycles = cycles or 30
        self._kinds = dict(kinds) if kinds else None
        self._describe = describe
        self._scaled = output_unit == "m"
        self._units = axis_units(self._scaled)
        self._scale = SCALE if self._scaled else dict.fromkeys(SCALE, 1.0)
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
        self._scene = SceneLog(rec, *scene) if scene is not None else None
        self._cycles = (
            CycleLog(
                rec,
                self.axes,
                samples_per_cycle=samples_per_cycle,
                cycles=self.cycles,
                unit=self._units["error"],
                kinds=self._kinds,
                limits=self.limits,
            )
            if samples_per_cycle
            else None
        )
        self._series = SeriesLog(rec, self.axes, self.limits, self._scaled)
        self._k = 0  # samples logged so far
        self._dt = 0.0
        self._parts_seen = 0
        self._part_number: dict[int, int] = {}  # body slot -> the part's number
        self._parts: dict[str, int] = {}  # task events by kind
        self._switch_texts: list[str] = []
        self._drive_run: dict = {}  # the run's motor force figures (drive_summary)
        self._force_styled: set[str] = set()  # axes whose motor force series are styled
        self._ratings: dict[str, tuple[float, float]] = {}  # axis -> (peak, continuous) N
        self._force_extents: dict[tuple[str, str], tuple[float, float]] = {}  # (a, "force")
        self._ratings_logged = False  # the drives' document (their ratings), once
        self._switches = 0
        self._belts = 0
        self._docs_started = False
        self._blueprint_sent = False
        self._pending_docs: list[tuple[str, float, str]] = []  # documents awaiting margins
        deferring(self, True)
        self.error: str | None = None  # why the recording stopped being written, if it did

    # -- static styles, the documents --------------------------------------------------------
    def _document(self, axis: str, kind: str, t: float, after: str = "") -> None:
        body = ""
        if self._describe is not None:
            try:
                body = self._describe(axis, kind)
            except Exception as exc:  # a description never stops the recording
                body = f"(no description: {type(exc).__name__}: {exc})"
        text = log_design(self._rec, axis, kind, t, body, after=after)
        if has_pending_margins(text):  # completed with the margins at close
            self._pending_docs.append((axis, t, text))

    def document_designs(self, t: float, axes=None, *, after: str = "") -> None:
        """Each axis's (or ``axes``') controller document as its design is now, stamped
        ``t``, the time it took effect (the run's start, or ``after`` a design update such
        as a belt-following controller's new period)."""
        if self.error is not None or not self._kinds:
            return
        self._docs_started = True
        for a in axes or self.axes:
            if a in self._kinds:
                self._document(a, self._kinds[a], t, after)

    def document_case(self, case: Mapping) -> None:
        """A sweep case's document (its index, grid values, Monte Carlo draws, seed)."""
        log_case(self._rec, case)

    # -- chunks -----------------------------------------------------------------------------
    def append(
        self,
        t,
        series_by_axis,
        *,
        entries=(),
        poses=None,
        cycle_starts=None,
        belt=None,
        drives=(),
    ) -> None:
        """Log one chunk: sample times ``t`` (s), per axis its series (objects with the
        fields of :data:`SERIES`, in m and V), the text log's entries (:class:`Entry`, or
        ``(time, text)``), the scene's ``poses`` (positions (K, n, 3), quaternions (K, n, 4;
        w first)) at those times, the task's ``cycle_starts`` known at the chunk's end (sample
        indices of the whole run; None: every ``samples_per_cycle``) and, when the task
        follows the belt, ``belt``: arrays ``speed`` and ``measured_speed`` (m/s) and
        ``period`` (samples) at those times. ``drives``: on servo drives, per chunk of the run
        that the held samples end (``cycles.jsonl``'s lines), (its end time s, its number from
        1, axis -> its motor force figures, :func:`gantry_sim.rig.servo.drive_figures`).

        A chunk that cannot be written (a full disk) stops the recording, not the run: later
        chunks are dropped and :meth:`close` raises RecordingError with the reason."""
        if self.error is not None:
            return
        try:
            if drives:  # first: the blueprint the first chunk sends has the force views
                self._drives(drives)
            self._append(
                np.asarray(t, dtype=float), series_by_axis, entries, poses, cycle_starts, belt
            )
        except Exception as exc:  # rerun reports a failed file writer as RuntimeError
            self.error = f"{type(exc).__name__}: {exc}"
            WRITER_FAILURES.append(True)
            self.abandon()

    def _send_blueprint(self, *, final: bool = False) -> None:
        if self._blueprint_sent and not final:
            return
        N, dt = self.samples_per_cycle, self._dt
        period = N * dt if N and dt else None
        if final and self._k:
            duration = round(self._k * dt, 6)  # 8000 samples of 0.01 s: 80 s, not 79.999999999
        else:
            duration = self.cycles * period if period else None
        steady = None
        if self._cycles is not None and len(self._cycles.starts) >= STEADY_FROM_CYCLE and dt:
            steady = self._cycles.starts[STEADY_FROM_CYCLE - 1] * dt
        self._rec.send_blueprint(
            blueprint(
                self.axes,
                with_scene=self._scene is not None,
                cycle_period=period,
                limits=self.limits,
                scaled=self._scaled,
                duration=duration,
                steady_from_s=steady,
                with_belt=self._series.belt_styled,
                with_drives=bool(self._force_styled),
                drive_ratings=self._ratings,
                command_limits=(
                    {a: self._cycles.command_limit(a) for a in self.axes}
                    if self._cycles is not None
                    else None
                ),
                belt_ranges=self._belt_ranges(),
                extents={
                    **self._series.extents,
                    **self._force_extents,
                    **(self._cycles.extents() if self._cycles is not None else {}),
                },
            )
        )
        self._blueprint_sent = True

    def _belt_ranges(self) -> dict:
        """The belt views' y ranges: the speeds', the period's with the cycles' lengths."""
        extent = {k: list(v) for k, v in self._series.belt_extent.items()}
        if "period" in extent and self._cycles is not None and self._cycles.lengths:
            lengths = self._cycles.lengths
            extent["period"] = [
                min(extent["period"][0], *lengths),
                max(extent["period"][1], *lengths),
            ]
        return {k: tick_range(*v) for k, v in extent.items()}

    def _append(self, t, series_by_axis, entries, poses, cycle_starts, belt) -> None:
        rec = self._rec
        n = t.size
        if not n:
            return
        if n > 1:
            self._dt = float(t[1] - t[0])
        if belt is not None:
            if not self._series.belt_styled:
                self._blueprint_sent = False  # the blueprint gains the belt's views
            self._series.belt(t, belt)
        self._send_blueprint()
        if not self._docs_started:
            self.document_designs(float(t[0]))
        if poses is not None and self._scene is not None:
            self._scene.poses(self._k, t, *poses)
        errors = self._series.append(t, series_by_axis)
        entries = sorted((as_entry(e) for e in entries), key=lambda e: e.time)
        if self._cycles is not None:
            self._cycles.add_starts(self._k, n, cycle_starts)
            for e in entries:  # the cycles are named with the switches they hold
                if e.kind == "switch" and e.axis is not None and self._dt:
                    k = round(e.time / self._dt)
                    self._cycles.switch(e.axis, k, e.time, e.change, e.jump, e.switched_in or "?")
                elif e.kind == "belt" and self._dt:  # the step's cycle and the next logged
                    self._cycles.log_around(round(e.time / self._dt))
            commands = {a: getattr(s, "command", None) for a, s in series_by_axis.items()}
            commands = {a: u for a, u in commands.items() if u is not None}
            self._cycles.append(self._k, t, errors, self._dt, commands)
        self._entries(entries)
        self._k += n
        rec.flush(timeout_sec=FLUSH_TIMEOUT_S)

    def _drives(self, drives) -> None:
        """Each chunk's motor force figures per axis at the chunk's end: ``drives`` holds
        (end time s, the chunk's number from 1, axis -> figures), as ``cycles.jsonl``'s lines."""
        index = [
            rr.TimeColumn(TIMELINE, duration=[float(t) for t, _, _ in drives]),
            rr.TimeColumn(CYCLE, sequence=[int(c) for _, c, _ in drives]),
        ]
        for a in self.axes:
            if not all(a in d for _, _, d in drives):
                continue
            if a not in self._force_styled:
                if not self._force_styled:  # the blueprint gains the force views
                    self._blueprint_sent = False
                self._force_styled.add(a)
                _, _, first = drives[0]
                self._ratings[a] = (first[a]["peak_rating_n"], first[a]["continuous_rating_n"])
                for name, (label, color, width) in FORCE_STYLE.items():
                    style(self._rec, entity(a, f"{DRIVE}/{name}"), label, color, width)
            merge_extent(
                self._force_extents, (a, "force"), [d[a]["peak_force_n"] for *_, d in drives]
            )
            for key, name in DRIVE_SERIES.items():
                self._rec.send_columns(
                    entity(a, f"{DRIVE}/{name}"),
                    indexes=index,
                    columns=rr.Scalars.columns(scalars=[float(d[a][key]) for _, _, d in drives]),
                )

        if not self._ratings_logged:
            self._ratings_logged = True
            _, _, first = drives[0]
            log_ratings(self._rec, {a: first[a] for a in self.axes if a in first}, self.limits)

    def drive_summary(self, figures: Mapping) -> None:
        """The run's motor force figures per axis (``summary.json``'s ``drives``), for the
        run-summary document."""
        self._drive_run = dict(figures)

    def _entries(self, entries: list[Entry]) -> None:
        if not entries:
            return
        texts, levels, times = [], [], []
        changes: list[tuple[int, float, bool]] = []
        for e in entries:
            text = e.text
            if e.part is not None and e.kind in PART_LEVELS:
                if e.kind == "arrived" or e.part not in self._part_number:
                    self._parts_seen += 1
                    self._part_number[e.part] = self._parts_seen
                text = f"part {self._part_number[e.part]} {e.kind}"
                self._parts[e.kind] = self._parts.get(e.kind, 0) + 1
                if e.kind != "picked":  # shown from its arrival until it is parked
                    changes.append((e.part, e.time, e.kind == "arrived"))
            elif e.kind == "switch" and e.axis is not None:
                self._switch(e)
            elif e.kind == "belt":
                self._belt_marker(e)
            texts.append(f"{e.time:7.2f} s  {text}")
            levels.append(e.level)
            times.append(e.time)
        self._rec.send_columns(
            EVENTS,
            indexes=[rr.TimeColumn(TIMELINE, duration=times)],
            columns=rr.TextLog.columns(text=texts, level=levels),
        )
        if changes and self._scene is not None:
            self._scene.show_parts(changes)

    def _marker_at(self, path: str, name: str, color, shape: str, t: float) -> None:
        marker(self._rec, path, name, color, shape, 6.0)
        self._rec.send_columns(
            path,
            indexes=[rr.TimeColumn(TIMELINE, duration=[t])],
            columns=rr.Scalars.columns(scalars=[0.0]),
        )

    def _switch(self, e: Entry) -> None:
        """A switch's marker on its axis's views and the axis's new design document."""
        self._switches += 1
        self._switch_texts.append(f"axis {e.axis}: {e.change} at {e.time:.2f} s")
        path = entity(e.axis, f"{MARKERS}/switch_{self._switches:02d}")
        name = f"switch {e.change} at {e.time:.2f} s, jump {e.jump:.3g} V"
        self._marker_at(path, name, SWITCH_MAGENTA, "Asterisk", e.time)
        new = e.switched_in or "?"  # a switch that names no kind
        if self._kinds is not None:
            self._kinds[e.axis] = new
        after = f"after the switch {e.change} (command jump {e.jump:.4g} V)"
        self._document(e.axis, new, e.time, after)

    def _belt_marker(self, e: Entry) -> None:
        """A change of the belt's speed: a marker on every time-series view."""
        self._belts += 1
        path = f"{BELT_MARKER}_{self._belts:02d}"
        self._marker_at(path, e.change or e.text, BELT_ORANGE, "Plus", e.time)

    # -- closing ----------------------------------------------------------------------------
    def _summary(self, note: str) -> None:
        c = self._cycles
        figures = {"axes": {}, "cycles": 0, "stopped": note or None}
        if c is not None:
            figures["axes"] = c.figures()
            figures["cycles"] = c.closed
            figures["steady_cycles"] = min(STEADY_CYCLES, c.closed)
        figures["parts"] = dict(self._parts)
        figures["switches"] = self._switch_texts
        if self._drive_run:
            figures["drives"] = self._drive_run
        log_summary(self._rec, figures)

    def close(self, note: str = "") -> Path:
        """Finish the file (the run-summary document, the blueprint on the whole run), read
        it back, and rename it to its final path. Raises RecordingError (the file left at
        its partial path) when any of it fails."""
        try:
            if self.error is not None:
                raise OSError(f"writing stopped: {self.error}")
            self._summary(note)
            for axis, t, text in self._pending_docs:  # the same document, with its margins
                log_document(self._rec, entity(axis, DESIGN), t, resolve_margins(text, 60.0))
            self._send_blueprint(final=True)
            if note:
                self._rec.log(EVENTS, rr.TextLog(note, level="WARN"), static=True)
            self._rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
            if not disconnect(self._rec):
                raise OSError(f"its writer did not stop within {FLUSH_TIMEOUT_S:g} s")
            verify_recording(self.partial)
            os.replace(self.partial, self.path)
        except Exception as exc:  # rerun reports a full disk as its own error type
            WRITER_FAILURES.append(True)
            raise RecordingError(
                f"cannot write the recording {self.path} (kept as {self.partial.name}): {exc}"
            ) from exc
        finally:
            self._release()
        return self.path

    def abandon(self) -> None:
        """Stop writing, leaving what was flushed at the partial path."""
        disconnect(self._rec)
        self._release()

    def _release(self) -> None:
        deferring(self, False)
        if self._lock is not None:
            with contextlib.suppress(OSError):
                os.unlink(self._lock_path)
            os.close(self._lock)
            self._lock = None
