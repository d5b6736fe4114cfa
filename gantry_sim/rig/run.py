"""Batch runs of the gantry: :func:`run_gantry` steps a :class:`gantry_sim.rig.env.GantryEnv`
through a whole run and gathers its samples into arrays (:class:`GantryRun`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from itertools import chain, pairwise
from numbers import Real

import numpy as np

from controllers import Controller, ControllersError
from controllers.threads import single_threaded

from .axis_rig import AxisRig
from .belt import BeltProfile
from .effects import Effect, InputDisturbance, PayloadChange, Switch
from .effects import SwitchRecord as SwitchRecord
from .engine import ArraySink, run_env
from .env import AxisSample, DriveInputError, GantryEnv
from .mjcf import AXES
from .physics import GantryPhysics, PhysicsDivergence
from .task import TaskCounts, TaskError, TaskEvent, TaskSpec, duration_samples

__all__ = [
    "RUN_FAULTS",
    "AxisSeries",
    "GantryRun",
    "GantryRunError",
    "Scene",
    "cycle_bounds",
    "drive_env",
    "fault_message",
    "rms_by_cycle",
    "rms_by_task_cycle",
    "run_gantry",
    "series_of",
]


def rms_by_cycle(error, samples_per_cycle: int) -> np.ndarray:
    """RMS of ``error`` over each complete cycle of ``samples_per_cycle`` samples."""
    error = np.asarray(error, dtype=float)
    k = error.size // samples_per_cycle
    if not k:
        return np.array([])
    return np.sqrt(
        np.mean(error[: k * samples_per_cycle].reshape(k, samples_per_cycle) ** 2, axis=1)
    )


def cycle_bounds(starts, samples: int) -> list[tuple[int, int]]:
    """The complete cycles, ``(first sample, end)``, of a run of ``samples`` samples whose
    cycles start at the sample indices ``starts`` (increasing; a start at ``samples`` closes
    the last cycle)."""
    s = [int(k) for k in starts if 0 <= k <= samples]
    return list(pairwise(s))


def rms_by_task_cycle(error, starts) -> np.ndarray:
    """RMS of ``error`` over each complete cycle, the cycles starting at ``starts``
    (:func:`cycle_bounds`)."""
    error = np.asarray(error, dtype=float)
    bounds = cycle_bounds(starts, error.size)
    return np.array([np.sqrt(np.mean(error[a:b] ** 2)) for a, b in bounds])


@dataclass(frozen=True)
class AxisSeries:
    """One axis's time series, one entry per control sample (arrays)."""

    reference: np.ndarray
    measurement: np.ndarray
    error: np.ndarray  # true position - reference (the measurement less its noise)
    command: np.ndarray
    applied: np.ndarray
    disturbance_estimate: np.ndarray
    u_tilde: np.ndarray
    saturated: np.ndarray
    fault: np.ndarray  # the controller held its command on a non-finite measurement
    disturbance: np.ndarray

    def rms_by_cycle(self, samples_per_cycle: int) -> np.ndarray:
        """RMS of the error over each complete cycle."""
        return rms_by_cycle(self.error, samples_per_cycle)


@dataclass(frozen=True)
class GantryRun:
    """A run's series per axis, its task events and counts."""

    time: np.ndarray
    axes: dict[str, AxisSeries]
    events: list[TaskEvent]
    counts: TaskCounts
    task: TaskSpec
    switches: list[SwitchRecord]
    scene: Scene
    rig_events: list = field(default_factory=list)  # RigEvent: end stops reached
    # Where each of the task's cycles starts (sample indices; :attr:`GantryEnv.cycle_starts`)
    cycle_starts: list[int] = field(default_factory=list)


class Scene(Mapping):
    """A run's 3D scene: ``"bodies"`` (names), ``"geometry"`` (their boxes and cylinders),
    ``"position"`` (K, n, 3) and ``"quaternion"`` (K, n, 4; w first) of each body at each
    sample. The poses are computed from the recorded states on first use, so that runs
    without a recording do not pay for them."""

    _KEYS = ("bodies", "geometry", "position", "quaternion")

    def __init__(self, physics: GantryPhysics, states: np.ndarray) -> None:
        self._items = {"bodies": physics.scene_bodies(), "geometry": physics.scene_geometry()}
        self._physics, self._states = physics, states

    def __getitem__(self, key: str):
        if key not in self._KEYS:
            raise KeyError(key)
        if key not in self._items:  # the poses, on first use
            pos, quat = self._physics.scene_poses(self._states)
            self._items.update(position=pos, quaternion=quat)
        return self._items[key]

    def __iter__(self):
        return iter(self._KEYS)

    def __len__(self) -> int:
        return len(self._KEYS)


class GantryRunError(RuntimeError):
    """A run stopped on a fault; ``partial`` holds everything up to it."""

    def __init__(self, message: str, partial: GantryRun) -> None:
        super().__init__(message)
        self.partial = partial


def run_gantry(
    controllers: Mapping[str, Controller],
    *,
    cycles: int | None = None,
    duration: float | None = None,
    task: TaskSpec = TaskSpec(),
    noise_std: float | Mapping[str, float] | None = None,
    disturbances: Mapping[str, Callable[[float], float]] | None = None,
    seed: int = 0,
    physics: GantryPhysics | None = None,
    progress: Callable[[int, int], None] | None = None,
    switches: Sequence[Switch] = (),
    payload: tuple[float, float] | None = None,
    references: Mapping[str, np.ndarray] | None = None,
    effects: Sequence[Effect] = (),
    rig: Mapping[str, AxisRig] | None = None,
    belt: BeltProfile | None = None,
) -> GantryRun:
    """Run the pick-and-place task for ``cycles`` cycles (or ``duration`` seconds).

    A thin driver over :class:`gantry_sim.rig.env.GantryEnv`, which it builds with the
    effects these arguments name, in this order: the sensor noise, the input ``disturbances``
    (axis to volts as a function of time), the ``payload = (time, mass)`` change, the
    ``switches`` (by time), then ``effects``. ``controllers`` maps each axis to a controller
    designed for the task's control period; the environment resets them. Noise is
    ``numpy.random.default_rng(seed)``: the same seed, the same bits. ``references`` replaces
    the task's one-cycle reference of some axes. ``progress(done, total)`` is called at the end
    of each cycle. ``rig`` and ``belt`` are the environment's: each axis's friction, ripple
    and encoder (default the rig's), the conveyor's speed over time. A fault (a controller's,
    diverging physics, the task's) or an interrupt
    (KeyboardInterrupt) ends the run with ``GantryRunError``, whose ``partial`` holds the run up
    to it.
    """
    N = task.samples_per_cycle
    if (cycles is None) == (duration is None):
        raise ValueError("give exactly one of cycles and duration")
    if cycles is not None and (isinstance(cycles, bool) or not isinstance(cycles, int)):
        raise TypeError(f"cycles must be a whole number (an int); got {cycles!r}")
    if duration is not None and (isinstance(duration, bool) or not isinstance(duration, Real)):
        raise TypeError(f"duration must be a number of seconds; got {duration!r}")
    if duration is not None and not math.isfinite(duration):
        raise ValueError(f"duration must be finite; got {duration!r}")
    steps = cycles * N if cycles is not None else duration_samples(duration, task.control_dt)
    if steps < 1:
        raise ValueError(
            f"the run must last at least one control period; got {cycles} cycles"
            if cycles is not None
            else f"the run must last more than 0 s; got duration {duration!r}"
        )
    length = steps * task.control_dt
    for sw in switches:
        at = getattr(sw, "time", None)
        if isinstance(at, bool) or not isinstance(at, Real) or not 0 <= at < length:
            raise ValueError(
                f"the switch of axis {getattr(sw, 'axis', '?')} at {at!r} s is not inside the "
                f"run, which lasts {length:g} s (a switch time is a finite number >= 0 before "
                "its end)"
            )
    composed: list[Effect] = [InputDisturbance(a, f) for a, f in (disturbances or {}).items()]
    if payload is not None:
        composed.append(PayloadChange(*payload))
    composed += sorted(switches, key=lambda sw: sw.time)
    composed += effects
    env = GantryEnv(
        controllers,
        task=task,
        noise_std=noise_std,
        effects=composed,
        references=references,
        rig=rig,
        belt=belt,
        physics=physics,
        seed=seed,
    )
    with single_threaded(scipy=False):
        return drive_env(env, steps, progress=progress)


# What ends a run early, with its partial results kept: a fault or an interrupt.
RUN_FAULTS = (PhysicsDivergence, TaskError, DriveInputError, ControllersError, KeyboardInterrupt)


def fault_message(exc: BaseException, t: float) -> str:
    """Why a run stopped at time ``t`` (s) on ``exc``, one of :data:`RUN_FAULTS`."""
    if isinstance(exc, ControllersError):
        return f"controller fault at t = {t:.2f} s: {exc}"
    if isinstance(exc, KeyboardInterrupt):
        return f"interrupted at t = {t:.2f} s"
    return str(exc)


def drive_env(
    env: GantryEnv, steps: int, *, progress: Callable[[int, int], None] | None = None
) -> GantryRun:
    """Reset ``env`` and step it ``steps`` control periods through the run engine
    (:func:`gantry_sim.rig.engine.run_env`), gathering the run's arrays.

    ``progress(done, total)`` is called at the end of each cycle. A fault (a controller's,
    diverging physics, the task's) or an interrupt (KeyboardInterrupt) ends the run with
    ``GantryRunError``, whose ``partial`` holds the run up to it.
    """
    sink = ArraySink(states=True)
    task = env.task
    outcome = run_env(
        env,
        steps,
        [sink],
        progress=progress,
        faults=RUN_FAULTS,
        fault_text=fault_message,
    )
    done = outcome.samples
    run = GantryRun(
        time=np.arange(done) * task.control_dt,
        axes={a: series_of(sink.rows[a]) for a in AXES},
        events=env.events,
        counts=env.counts,
        task=task,
        switches=env.switches,
        scene=Scene(env.physics, sink.scene_states(env.physics.qpos.size)),
        rig_events=env.rig_events,
        cycle_starts=[k for k in env.cycle_starts if k <= done],
    )
    if outcome.stopped is not None:
        raise GantryRunError(outcome.stopped, run)
    return run


_WIDTH = len(AxisSample._fields)
_COLUMN = {f: j for j, f in enumerate(AxisSample._fields)}


def series_of(samples: list[AxisSample]) -> AxisSeries:
    """One axis's samples as arrays."""
    n = len(samples)
    cols = np.fromiter(chain.from_iterable(samples), float, count=_WIDTH * n).reshape(n, _WIDTH)

    def col(name: str) -> np.ndarray:
        return cols[:, _COLUMN[name]].copy()

    return AxisSeries(
        reference=col("reference"),
        measurement=col("measurement"),
        error=cols[:, _COLUMN["position"]] - cols[:, _COLUMN["reference"]],
        command=col("command"),
        applied=col("applied"),
        disturbance_estimate=col("disturbance_estimate"),
        u_tilde=col("u_tilde"),
        saturated=col("saturated").astype(bool),
        fault=col("fault").astype(bool),
        disturbance=col("disturbance"),
    )
