"""A gantry run streamed to its directory and its recording as it is simulated: the run
engine (:func:`gantry_sim.rig.engine.run_env`) with the series files, the recording and the
summary's statistics as its sinks, a cycle at a time, holding no more than
:data:`RECORDING_CYCLES` cycles in memory whatever the run's length."""

from __future__ import annotations

import bisect
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..output.rundir import signals_deferred
from ..output.statistics import RunStatistics
from ..output.stream import SeriesWriter
from ..rig.belt import speed_changes
from ..rig.engine import Chunk, EngineRun, Sink, run_env
from ..rig.env import PERIOD_UPDATE_PERIODS, GantryEnv
from ..rig.mjcf import AXES
from ..rig.run import RUN_FAULTS, fault_message, series_of
from ..rig.servo import combine_stats, drive_figures
from .gantry import (
    GantryPlan,
    GantryResult,
    build_env,
    controllers_as_run,
    finite_drives,
    result_of,
)

if TYPE_CHECKING:  # rerun is imported only by a run that records
    from ..output.recording import RecordingWriter

__all__ = ["DESIGN_SETTLED_S", "RECORDING_CYCLES", "stream_plan"]

# Cycles logged to the recording at a time: rerun keeps an entry of about 1.5 kB per chunk
# for the file's footer, and each entity takes a chunk each time; logging every cycle made a
# 3000-cycle recording hold about 190 MB more than a 30-cycle one
# (scripts/bench_memory.py). A killed run's recording lacks at most these last cycles (its
# series and per-cycle files have them all).
RECORDING_CYCLES = 25
DESIGN_SETTLED_S = 1.0  # a belt-following design documented once it has held this long


class _Drives(Sink):
    """The servo drives' statistics chunk by chunk: each chunk's figures (for the per-cycle
    file and the recording) and the run's, combined as the run goes."""

    drive_stats = True

    def __init__(self, env: GantryEnv) -> None:
        self._physics = env.physics
        self.total: dict = {}  # the windows so far, combined (servo.combine_stats)
        self.chunks = 0
        self.last: dict | None = None  # the last chunk's figures

    def chunk(self, chunk: Chunk) -> None:
        window = chunk.drive_stats
        if window is None:
            return
        self.chunks += 1
        self.total = combine_stats([self.total, window]) if self.total else combine_stats([window])
        self.last = finite_drives(drive_figures(window, ratings=self._physics.drive_ratings()))


class _Series(Sink):
    """``series.f64``, ``events.jsonl`` and ``cycles.jsonl`` (:class:`SeriesWriter`), with the
    belt's speed changes as they come and what drove each axis in each cycle. Its
    ``statistics`` (the summary's figures) give each completed cycle's line."""

    def __init__(self, plan: GantryPlan, env: GantryEnv, directory: Path, drives: _Drives):
        task = env.task
        self._writer = SeriesWriter(
            directory, samples_per_cycle=task.samples_per_cycle, dt=task.control_dt
        )
        self._env, self._drives, self._dt = env, drives, task.control_dt
        self.statistics = RunStatistics()
        self.belt_changes = list(speed_changes(plan.scenario.belt))  # events, when they come
        self.chunk_belt_changes: list = []  # the last chunk's
        as_run = controllers_as_run(plan)
        switch_times = [at for _, at, _ in plan.switches]

        def driving(t: float) -> dict:
            """Each axis's kind and feedforward in a cycle that ends at ``t``: the last switch
            before ``t`` counts (it drove the cycle's end)."""
            return as_run[bisect.bisect_left(switch_times, t)]

        self._driving = driving

    def chunk(self, chunk: Chunk) -> None:
        self.statistics.chunk(chunk)
        m = chunk.size
        t = (chunk.start + np.arange(m)) * self._dt
        belt = [c for c in self.belt_changes if c.time < chunk.end * self._dt]
        del self.belt_changes[: len(belt)]
        self.chunk_belt_changes = belt
        env = self._env
        measured = None
        if env.belt is not None:
            measured = {
                "speed_m_s": env.belt.measured_speed,
                "period_samples": env.cycle_period_samples,
            }
        self._writer.append(
            t,
            chunk.arrays,
            sorted(
                [*chunk.events, *belt, *chunk.switches, *chunk.rig_events], key=lambda e: e.time
            ),
            chunk.counts,
            belt=measured,
            drives=self._drives.last if chunk.drive_stats is not None else None,
            cycles=self.statistics.closed,
            controllers=self._driving,
        )

    def close(self, run: EngineRun) -> None:
        self._writer.close()


class _Held(NamedTuple):
    """A chunk waiting for the recording: its times (s), samples per axis, text entries,
    states, the belt's speeds (or None) and its drive figures' entry (or None)."""

    time: np.ndarray
    samples: dict
    entries: list
    states: np.ndarray
    belt: dict | None
    drives: tuple | None


class _Recording(Sink):
    """The recording, :data:`RECORDING_CYCLES` chunks at a time, and its controller
    documents as a belt-following controller's design moves (:class:`_DesignUpdates`)."""

    states = True
    belt_speed = True
    every = PERIOD_UPDATE_PERIODS

    def __init__(self, plan, env, recording: RecordingWriter, series: _Series, drives: _Drives):
        from ..output.recording import gantry_entries

        self._entries = gantry_entries
        self._plan, self._env, self._recording = plan, env, recording
        self._series, self._drives = series, drives
        self._held: list[_Held] = []
        self._designs: _DesignUpdates | None = None

    def tick(self, k: int) -> None:
        if self._designs is None:  # the designs as they start
            self._recording.document_designs(0.0)
            self._designs = _DesignUpdates(self._env, self._recording)
        self._designs.check(k * self._env.task.control_dt)

    def chunk(self, chunk: Chunk) -> None:
        m = chunk.size
        if m:
            dt = self._env.task.control_dt
            t = (chunk.start + np.arange(m)) * dt
            entries = self._entries(
                chunk.events, chunk.switches, chunk.rig_events, self._series.chunk_belt_changes
            )
            speed = None
            if chunk.belt_speed is not None:
                v = chunk.belt_speed
                profile = self._plan.scenario.belt
                speed = {
                    "speed": np.array([profile.speed(x) for x in t]),
                    "measured_speed": v,
                    "period": self._env.task.part_spacing / (v * dt),
                }
            d = self._drives
            end = None if chunk.drive_stats is None else (chunk.end * dt, d.chunks, d.last)
            self._held.append(_Held(t, chunk.samples, entries, chunk.states, speed, end))
        if self._held and (len(self._held) >= RECORDING_CYCLES or chunk.last):
            self._flush()

    def close(self, run: EngineRun) -> None:
        if self._held and run.stopped is not None:
            self._flush()

    def _flush(self) -> None:
        """Log the held chunks to the recording as one chunk per entity, and forget them."""
        held = self._held
        belt = None
        if held[0].belt is not None:
            belt = {key: np.concatenate([h.belt[key] for h in held]) for key in held[0].belt}
        self._recording.append(
            np.concatenate([h.time for h in held]),
            {a: series_of([s for h in held for s in h.samples[a]]) for a in AXES},
            entries=[e for h in held for e in h.entries],
            poses=self._env.physics.scene_poses(np.concatenate([h.states for h in held])),
            cycle_starts=list(self._env.cycle_starts),
            belt=belt,
            drives=[h.drives for h in held if h.drives is not None],
        )
        held.clear()


class _DesignUpdates:
    """The recording's controller documents as a belt-following controller's design moves
    with the belt's period (its grid point, ``grid_index``): the measured period jitters
    by a grid step (0.1 %), so a document is written once the design has left the
    documented one by more than a step and held within a step of where it went for
    :data:`DESIGN_SETTLED_S`, stamped with the time it got there."""

    def __init__(self, env: GantryEnv, recording: RecordingWriter) -> None:
        self._env, self._recording = env, recording
        self._documented: dict[str, tuple[int, int]] = {}  # axis -> (id(controller), grid)
        self._anchor: dict[str, tuple[int, int, float]] = {}  # axis -> (id, grid, since)

    def check(self, t: float) -> None:
        for a, c in self._env.controllers.items():
            g = getattr(c, "grid_index", None)
            if g is None:
                continue
            doc = self._documented.get(a)
            if doc is None or doc[0] != id(c):  # the start, or a switch: documented with it
                self._documented[a] = (id(c), g)
                self._anchor[a] = (id(c), g, t)
                continue
            _, g_a, since = self._anchor[a]
            if abs(g - g_a) > 1:
                self._anchor[a] = (id(c), g, t)
            elif abs(g_a - doc[1]) > 1 and t - since >= DESIGN_SETTLED_S:
                self._documented[a] = (id(c), g_a)
                period = getattr(c, "period", None)
                after = "after a new design for the belt's period" + (
                    f", now {period:.5g} samples" if isinstance(period, float) else ""
                )
                self._recording.document_designs(since, [a], after=after)


def stream_plan(
    plan: GantryPlan,
    directory: Path,
    *,
    recording: RecordingWriter | None = None,
    progress: Callable[[int, int], None] | None = None,
    env: GantryEnv | None = None,
) -> GantryResult:
    """Run the plan through the run engine streaming to ``directory`` one cycle at a time
    (:mod:`gantry_sim.output.stream`) and to ``recording`` :data:`RECORDING_CYCLES` cycles at
    a time; the result's figures are computed as the run goes
    (:class:`gantry_sim.output.statistics.RunStatistics`), nothing is read back. ``env`` is
    the plan's environment if already built (:func:`gantry_sim.runs.gantry.build_env`); its
    set-up time then counts as zero here. Each chunk is written as a whole: a signal meanwhile
    waits for its end. Raises OSError when the series cannot be written (a full disk)."""
    t0 = time.perf_counter()
    env = env or build_env(plan)
    t1 = time.perf_counter()
    drives = _Drives(env)
    series = _Series(plan, env, directory, drives)
    sinks: list[Sink] = [drives, series]
    if recording is not None:
        sinks.append(_Recording(plan, env, recording, series, drives))
    run = run_env(
        env,
        plan.steps,
        sinks,
        progress=progress,
        faults=RUN_FAULTS,
        fault_text=fault_message,
        deliver=signals_deferred,
    )
    windows = [drives.total] if drives.total else []
    return result_of(env, run, series.statistics, setup_s=t1 - t0, windows=windows)
