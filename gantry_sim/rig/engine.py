"""The run engine: the one loop over control periods.

:func:`run_env` resets a :class:`gantry_sim.rig.env.GantryEnv` and steps it through a run, a
chunk of samples at a time (a task cycle's worth), and hands each chunk to its sinks: the
in-memory arrays (:class:`ArraySink`), the series files, the recording and the statistics a
summary reports (:mod:`gantry_sim.output`). Every run of the project goes through it: the
command line's ``run``, a sweep's cases and its recorded ones, the studies and the benchmarks
(they time it with no sink).

A fault or an interrupt ends the run early, in a defined state: the samples completed (and the
period that failed, when every controller had stepped in it) are delivered to the sinks as the
last chunk, and every sink is closed; :class:`EngineRun` says why the run stopped.
"""

from __future__ import annotations

import contextlib
import functools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from .env import AxisSample, GantryEnv
from .mjcf import AXES
from .task import TaskCounts

__all__ = ["ArraySink", "Chunk", "EngineRun", "Sink", "run_env"]


@dataclass(frozen=True)
class Chunk:
    """The samples of a run from ``start`` (a sample index) on, and what happened in them.

    ``samples``: per axis its :class:`gantry_sim.rig.env.AxisSample` of each period;
    ``states``: the physics' ``qpos`` before each period (when a sink asked for it, else
    None); ``belt_speed``: the belt's measured speed (m/s) before each period, when a sink asked
    and the task follows the belt; ``events``, ``switches``, ``rig_events``: the task's events,
    the controller switches and the rig's events of the chunk; ``cycle_starts``: the task's
    cycle starts known at the chunk's end after ``start`` (a start at :attr:`end` closes a
    cycle); ``counts``: the task's counts at its end; ``drive_stats``: the servo drives'
    statistics over the chunk (:meth:`gantry_sim.rig.physics.GantryPhysics.take_drive_stats`)
    when a sink asked for them (else None, and the window stays open for the caller to take;
    None with the ideal-damper drives too); ``last``: the run's last chunk (complete or stopped)."""

    start: int
    samples: dict[str, list[AxisSample]]
    states: np.ndarray | None
    belt_speed: np.ndarray | None
    events: list
    switches: list
    rig_events: list
    cycle_starts: list[int]
    counts: TaskCounts
    drive_stats: dict | None
    last: bool

    @functools.cached_property
    def arrays(self) -> dict[str, np.ndarray]:
        """Per axis its samples as one (size, fields) float array, in
        :class:`gantry_sim.rig.env.AxisSample`'s field order: made once, for every sink that
        reads the chunk as numbers."""
        width = len(AxisSample._fields)
        return {
            a: np.array(rows, dtype=float).reshape(len(rows), width)
            for a, rows in self.samples.items()
        }

    @property
    def size(self) -> int:
        """The number of samples (control periods)."""
        return len(self.samples[AXES[0]])

    @property
    def end(self) -> int:
        """The index of the sample after the chunk."""
        return self.start + self.size


@dataclass(frozen=True)
class EngineRun:
    """How a run through :func:`run_env` went: ``samples`` control periods delivered to the
    sinks of ``steps`` asked; ``stopped``: why it ended early (None: complete); ``fault``: the
    exception that ended it (None: complete); ``reset_failed``: the fault came from the
    environment's reset, before any period; ``loop_s``: the wall time of the loop (s)."""

    samples: int
    steps: int
    stopped: str | None
    fault: BaseException | None
    reset_failed: bool
    loop_s: float


class Sink:
    """What :func:`run_env` feeds. A sink overrides what it needs: :meth:`chunk` takes each
    chunk as it is completed, :meth:`close` the run's end (called once, on every way the run
    ends); ``states`` and ``belt_speed`` ask the engine to keep the physics' state and the
    belt's measured speed before each period, ``drive_stats`` to take the servo drives'
    statistics chunk by chunk; ``every`` > 0 has :meth:`tick` called before each
    period whose index it divides (a sample index: what a sink checks as the run goes)."""

    states = False
    belt_speed = False
    drive_stats = False
    every = 0

    def chunk(self, chunk: Chunk) -> None:
        """A chunk of the run, in order."""

    def tick(self, k: int) -> None:
        """Before period ``k`` (``k % every == 0``)."""

    def close(self, run: EngineRun) -> None:
        """The run's end: complete, stopped by a fault, or interrupted."""


def run_env(
    env: GantryEnv,
    steps: int,
    sinks: Sequence[Sink] = (),
    *,
    chunk_samples: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    faults: tuple[type[BaseException], ...] = (),
    fault_text: Callable[[BaseException, float], str] = lambda exc, t: str(exc),
    deliver: Callable[[], contextlib.AbstractContextManager] = contextlib.nullcontext,
) -> EngineRun:
    """Reset ``env`` and step it ``steps`` control periods, feeding ``sinks`` a chunk of
    ``chunk_samples`` periods at a time (default the task's samples per cycle).

    ``progress(done, total)`` is called after each whole chunk. An exception of ``faults``
    (raised by the reset or a period) ends the run early: its text is
    ``fault_text(exc, t)`` at the time ``t`` (s) of the period that failed; the completed
    periods, and the one that failed when every controller stepped in it
    (:attr:`GantryEnv.partial_sample`), are the last chunk. Any other exception propagates
    after the sinks are closed. ``deliver()`` is entered around each chunk's delivery and the
    sinks' closing (the command line defers signals there, so that a chunk is written as a
    whole)."""
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"the run must last at least one control period; got {steps!r} samples")
    task = env.task
    dt = task.control_dt
    N = chunk_samples or task.samples_per_cycle
    ph = env.physics
    want_states = any(s.states for s in sinks)
    want_speed = env.belt is not None and any(s.belt_speed for s in sinks)
    tickers = [s for s in sinks if s.every > 0]
    windows = ph.servo and any(s.drive_stats for s in sinks)
    qpos = memoryview(ph.qpos)  # a live view of the state
    width = len(qpos)
    x, y, z = AXES
    k = 0  # samples delivered
    seen = {"events": 0, "switches": 0, "rig": 0}
    stopped = fault = None
    reset_failed = False
    t0 = time.perf_counter()

    def deliver_chunk(rows, states, speeds, last: bool) -> None:
        nonlocal k
        m = len(rows[x])
        events = env.events_since(seen["events"])
        switches = env.switches_since(seen["switches"])
        rig = env.rig_events_since(seen["rig"])
        seen["events"] += len(events)
        seen["switches"] += len(switches)
        seen["rig"] += len(rig)
        chunk = Chunk(
            start=k,
            samples=rows,
            states=None if states is None else states[:m],
            belt_speed=None if speeds is None else speeds[:m],
            events=events,
            switches=switches,
            rig_events=rig,
            cycle_starts=[s for s in env.cycle_starts if s > k],
            counts=env.counts,
            drive_stats=ph.take_drive_stats() if windows else None,
            last=last,
        )
        for s in sinks:
            s.chunk(chunk)
        k += m

    try:
        try:
            env.reset()
        except faults as exc:
            stopped, fault, reset_failed = fault_text(exc, 0.0), exc, True
        while k < steps and fault is None:
            n = min(N, steps - k)
            # Per axis, its samples: tuples of floats, which the garbage collector stops
            # tracking (a list of each period's dict would keep it scanning them).
            rows: dict[str, list[AxisSample]] = {a: [] for a in AXES}
            keep_x, keep_y, keep_z = (rows[a].append for a in AXES)
            states = np.empty((n, width)) if want_states else None
            flat = memoryview(states.reshape(-1)) if want_states else None
            speeds = np.empty(n) if want_speed else None
            belt = env.belt
            step = env.step
            try:
                if not (want_states or want_speed or tickers):  # the bare loop
                    for _ in range(n):
                        axes = step().axes
                        keep_x(axes[x])
                        keep_y(axes[y])
                        keep_z(axes[z])
                else:
                    for i in range(n):
                        if flat is not None:  # rows written as slices: twice as fast
                            flat[i * width : (i + 1) * width] = qpos
                        if speeds is not None:
                            speeds[i] = belt.measured_speed
                        for s in tickers:
                            if (k + i) % s.every == 0:
                                s.tick(k + i)
                        axes = step().axes
                        keep_x(axes[x])
                        keep_y(axes[y])
                        keep_z(axes[z])
            except faults as exc:
                fault = exc
                stopped = fault_text(exc, (k + len(rows[x])) * dt)
                if env.partial_sample is not None:  # the controllers completed the period
                    for a in AXES:
                        rows[a].append(env.partial_sample.axes[a])
                m = min(len(r) for r in rows.values())  # whole samples only (an interrupt
                for r in rows.values():  # may come between two axes' appends)
                    del r[m:]
            last = fault is not None or k + len(rows[x]) >= steps
            with deliver():
                deliver_chunk(rows, states, speeds, last)
            if progress is not None and len(rows[x]) == N:
                progress(k, steps)
    except faults as exc:  # between two chunks (each delivered whole)
        if fault is None and k < steps:
            fault, stopped = exc, fault_text(exc, k * dt)
    finally:
        outcome = EngineRun(k, steps, stopped, fault, reset_failed, time.perf_counter() - t0)
        try:
            with deliver():
                for s in sinks:
                    s.close(outcome)
        except faults as exc:  # an interrupt kept while the sinks closed
            if outcome.fault is None and k < steps:
                outcome = replace(outcome, stopped=fault_text(exc, k * dt), fault=exc)
    return outcome


class ArraySink(Sink):
    """Keeps every sample of a run in memory (and, with ``states``, the physics' state before
    each period, for a recording's 3D scene): what :func:`gantry_sim.rig.run.drive_env`
    returns as arrays."""

    def __init__(self, *, states: bool = True) -> None:
        self.states = states
        self.rows: dict[str, list[AxisSample]] = {a: [] for a in AXES}
        self._states: list[np.ndarray] = []

    def chunk(self, chunk: Chunk) -> None:
        for a in AXES:
            self.rows[a].extend(chunk.samples[a])
        if chunk.states is not None:
            self._states.append(chunk.states)

    def scene_states(self, width: int) -> np.ndarray:
        """The states kept, one row of ``width`` per sample."""
        if not self._states:
            return np.empty((0, width))
        return np.concatenate(self._states)
