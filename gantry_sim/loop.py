"""The closed loop on the MuJoCo gantry: one controller per axis at the control period.

Each control period: read each axis's sensor (plus seeded noise), step its controller, apply
its command (zero-order hold) plus any input disturbance, step the physics the number of
timesteps that make one control period, then run the task's events. The drive saturates at
the actuator's ctrlrange.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from itertools import chain

import numpy as np

from controllers import Controller, ControllersError, Internals

from .physics import AXES, GantryPhysics, PhysicsDivergence
from .report import rms_by_cycle
from .task import TaskCounts, TaskError, TaskEvent, TaskRunner, TaskSpec

__all__ = [
    "AxisSeries",
    "GantryRun",
    "GantryRunError",
    "Scene",
    "Switch",
    "SwitchRecord",
    "run_gantry",
]

DEFAULT_NOISE_STD = 10e-6  # m: measurement noise per axis (10 micrometres)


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


@dataclass(frozen=True)
class Switch:
    """At ``time`` (s), ``axis`` hands over to ``controller``. Until then the incoming
    controller tracks the loop (its memory follows the applied command), so the handover is
    bumpless; ``bumpless=False`` starts it cold instead, for comparison."""

    axis: str
    time: float
    controller: Controller
    name: str = ""
    bumpless: bool = True


@dataclass(frozen=True)
class SwitchRecord:
    axis: str
    time: float
    name: str
    command_jump: float  # |u_act(k) - u_act(k-1)| at the switch, V


class GantryRunError(RuntimeError):
    """A run stopped on a fault; ``partial`` holds everything up to it."""

    def __init__(self, message: str, partial: GantryRun) -> None:
        super().__init__(message)
        self.partial = partial


Disturbance = Callable[[float], float]


def run_gantry(
    controllers: Mapping[str, Controller],
    *,
    cycles: int | None = None,
    duration: float | None = None,
    task: TaskSpec = TaskSpec(),
    noise_std: float | Mapping[str, float] = DEFAULT_NOISE_STD,
    disturbances: Mapping[str, Disturbance] | None = None,
    seed: int = 0,
    physics: GantryPhysics | None = None,
    progress: Callable[[int, int], None] | None = None,
    switches: Sequence[Switch] = (),
    payload: tuple[float, float] | None = None,
    references: Mapping[str, np.ndarray] | None = None,
) -> GantryRun:
    """Run the pick-and-place task for ``cycles`` cycles (or ``duration`` seconds).

    ``controllers`` maps each axis name to a controller designed for the task's control
    period. Noise is ``numpy.random.default_rng(seed)``: the same seed, the same bits.
    Disturbances map an axis to a function of time giving volts added to its drive input.
    ``references`` replaces the task's one-cycle reference of some axes (arrays of
    ``task.samples_per_cycle`` samples, m); the task's events keep their times.
    ``payload = (time, mass)`` adds ``mass`` kg to the gripper at ``time`` s, unbalanced.
    ``progress(done, total)`` is called at the end of each cycle. An interrupt
    (KeyboardInterrupt) ends the run like a fault: ``GantryRunError`` with the partial run.
    """
    if set(controllers) != set(AXES):
        raise ValueError(f"controllers must be given for axes {AXES}; got {sorted(controllers)}")
    for axis, c in controllers.items():
        if abs(c.dt - task.control_dt) > 1e-12:
            raise ValueError(
                f"the {axis} controller is designed for {c.dt} s but the task runs at "
                f"{task.control_dt} s"
            )
    N = task.samples_per_cycle
    if (cycles is None) == (duration is None):
        raise ValueError("give exactly one of cycles and duration")
    steps = cycles * N if cycles is not None else round(duration / task.control_dt)
    if steps < 1:
        raise ValueError(f"the run must last at least one control period; got {steps} samples")
    stds = {
        a: float(noise_std if not isinstance(noise_std, Mapping) else noise_std.get(a, 0.0))
        for a in AXES
    }
    for a, s in stds.items():
        if not (math.isfinite(s) and s >= 0):
            raise ValueError(f"noise standard deviation of axis {a} must be >= 0; got {s}")
    disturbances = dict(disturbances or {})
    ph = physics or GantryPhysics()
    ph.reset()
    substeps = ph.substeps(task.control_dt)
    runner = TaskRunner(task, ph)
    refs = {a: r.tolist() for a, r in task.references().items()}
    for a, r in (references or {}).items():
        r = np.asarray(r, dtype=float)
        if a not in AXES or r.shape != (N,) or not np.all(np.isfinite(r)):
            raise ValueError(f"reference of axis {a!r} must be {N} finite samples (one cycle)")
        refs[a] = r.tolist()
    noise = np.random.default_rng(seed).standard_normal((steps, len(AXES))).tolist()
    # Per axis, what the loop measured (reference, measurement, true position, disturbance)
    # and what its controller reported (its Internals), one entry per sample.
    signals = {a: [] for a in AXES}
    internals = {a: [] for a in AXES}
    done = 0
    fault = None
    for sw in switches:
        if sw.axis not in AXES:
            raise ValueError(f"switch axis {sw.axis!r} is unknown; known: {', '.join(AXES)}")
        if abs(sw.controller.dt - task.control_dt) > 1e-12:
            raise ValueError(
                f"the controller switched in on {sw.axis} is not designed for {task.control_dt} s"
            )
    pending = sorted(switches, key=lambda sw: sw.time)
    records: list[SwitchRecord] = []
    # Per axis, in the loop's order: noise column, axis, reference cycle, noise level,
    # controller, disturbance, and where its samples go.
    lanes = [
        [j, a, refs[a], stds[a], controllers[a], disturbances.get(a), signals[a], internals[a]]
        for j, a in enumerate(AXES)
    ]
    position, set_drive = ph.position, ph.set_drive
    qpos = ph.qpos
    states = np.empty((steps, qpos.size))  # the scene's pose at each sample, for recordings
    dt = task.control_dt
    payload_k = round(payload[0] / dt) if payload is not None else -1
    try:
        for k in range(steps):
            t = k * dt
            phase = k % N
            noise_k = noise[k]
            if k == payload_k:
                ph.set_payload(payload[1])
            switched = []
            while pending and t >= pending[0].time - 1e-12:
                sw = pending.pop(0)
                lanes[AXES.index(sw.axis)][4] = sw.controller
                switched.append(sw)
            for j, a, ref, std, c, dist, sig, ints in lanes:
                r = ref[phase]
                true = position(a)
                y = true + std * noise_k[j]
                c.step(y, r)
                i = c.internals
                d = dist(t) if dist is not None else 0.0
                set_drive(a, i.applied + d)
                sig.append((r, y, true, d))
                ints.append(i)
            for sw in switched:
                ints = internals[sw.axis]
                jump = abs(ints[-1].applied - ints[-2].applied) if k else abs(ints[-1].applied)
                records.append(SwitchRecord(sw.axis, t, sw.name, jump))
            for sw in pending:  # incoming controllers follow the loop until their turn
                if sw.bumpless:
                    r, y, _, _ = signals[sw.axis][-1]
                    sw.controller.track(y, r, internals[sw.axis][-1].applied)
            states[k] = qpos
            done = k + 1
            ph.step(substeps)
            runner.update(done)
            if progress is not None and done % N == 0:
                progress(done, steps)
    except (PhysicsDivergence, TaskError) as exc:
        fault = str(exc)
    except ControllersError as exc:
        fault = f"controller fault at t = {done * dt:.2f} s: {exc}"
    except KeyboardInterrupt:
        fault = f"interrupted at t = {done * dt:.2f} s"
    run = GantryRun(
        time=np.arange(done) * dt,
        axes={a: _series(signals[a][:done], internals[a][:done]) for a in AXES},
        events=list(runner.events),
        counts=runner.counts,
        task=task,
        switches=records,
        scene=Scene(ph, states[:done]),
    )
    if fault is not None:
        raise GantryRunError(fault, run)
    return run


def _series(signals: list, internals: list) -> AxisSeries:
    n, width = len(signals), len(Internals._fields)
    sig = np.fromiter(chain.from_iterable(signals), float, count=4 * n).reshape(n, 4)
    ints = np.fromiter(chain.from_iterable(internals), float, count=width * n).reshape(n, width)
    col = {f: ints[:, j].copy() for j, f in enumerate(Internals._fields)}
    return AxisSeries(
        reference=sig[:, 0].copy(),
        measurement=sig[:, 1].copy(),
        error=sig[:, 2] - sig[:, 0],  # true position - reference
        command=col["command"],
        applied=col["applied"],
        disturbance_estimate=col["disturbance_estimate"],
        u_tilde=col["u_tilde"],
        saturated=col["saturated"].astype(bool),
        fault=col["fault"].astype(bool),
        disturbance=sig[:, 3].copy(),
    )
