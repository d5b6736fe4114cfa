"""A gantry scenario run: its plan (length, seed, each axis's controller and the scheduled
switches, the scenario's choices with the overrides applied), the controllers designed for
it, the run on the MuJoCo rig, and its summary."""

from __future__ import annotations

import bisect
import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from controllers.feedforward import FEEDFORWARD_KINDS

from ..config.scenario import MAX_RUN_SAMPLES, Scenario
from ..design.kinds import (
    DEFAULT_FEEDFORWARD,
    FEEDFORWARD_OPTION,
    KINDS,
    build_controller,
    build_plugin,
    check_kind,
    is_builtin,
    resolve_factory,
    shadowed_plugin,
)
from ..design.names import DEFAULT_MODEL
from ..output.rundir import signals_deferred
from ..output.stream import SeriesWriter, StreamedAxis, read_figures
from ..output.summary import axis_figures, axis_stats, finite_or_none, run_facts
from ..rig.belt import speed_changes
from ..rig.effects import InputDisturbance, PayloadChange, Switch, SwitchRecord
from ..rig.env import PERIOD_UPDATE_PERIODS, GantryEnv
from ..rig.mjcf import AXES, drive_scene
from ..rig.physics import GantryPhysics
from ..rig.run import (
    RUN_FAULTS,
    AxisSeries,
    GantryRunError,
    drive_env,
    fault_message,
    series_of,
)
from ..rig.servo import DRIVE_UNITS, combine_stats, drive_figures
from ..rig.task import TaskCounts, TaskSpec, duration_samples
from .overrides import OverrideError, parse_controller, parse_switch

if TYPE_CHECKING:  # rerun is imported only by a run that records
    from ..output.recording import RecordingWriter

__all__ = [
    "GantryPlan",
    "GantryResult",
    "build_env",
    "controller_settings",
    "design_controller",
    "empty_result",
    "gantry_summary",
    "plan_gantry",
    "run_plan",
    "stream_plan",
    "with_figures",
]

_HARMONIC_KINDS = ("nmss", "nmss-paper", "minimal")
# Cycles logged to the recording at a time: rerun keeps an entry of about 1.5 kB per chunk
# for the file's footer, and each entity takes a chunk each time; logging every cycle made a
# 3000-cycle recording hold about 190 MB more than a 30-cycle one
# (scripts/bench_memory.py). A killed run's recording lacks at most these last cycles (its
# series and per-cycle files have them all).
RECORDING_CYCLES = 25
DESIGN_SETTLED_S = 1.0  # a belt-following design documented once it has held this long


@dataclass(frozen=True)
class GantryPlan:
    """What a gantry run will do: the scenario with the overrides applied."""

    scenario: Scenario
    cycles: int | None
    duration_s: float | None
    seed: int
    kinds: dict[str, str]  # axis -> the kind that drives it from the start
    switches: tuple[tuple[str, float, str], ...]  # (axis, time s, kind), in time order
    notes: tuple[str, ...] = ()  # what the overrides made moot (said at the run's start)
    # axis -> feedforward given on the command line (AXIS=KIND+FEEDFORWARD) for its kind
    feedforward: dict[str, str] = field(default_factory=dict)
    # index into switches -> the feedforward given for that switch's kind
    # (AXIS=KIND+FEEDFORWARD@SECONDS)
    switch_feedforward: dict[int, str] = field(default_factory=dict)

    @property
    def steps(self) -> int:
        task = self.scenario.task
        if self.cycles is not None:
            return self.cycles * task.samples_per_cycle
        return duration_samples(self.duration_s, task.control_dt)  # rounded up


def plan_gantry(
    scenario: Scenario,
    *,
    cycles: int | None = None,
    seed: int | None = None,
    controllers: Sequence[str] = (),
    switches: Sequence[str] = (),
) -> GantryPlan:
    """The scenario's run with ``cycles``, ``seed`` and the ``AXIS=KIND`` controller and
    ``AXIS=KIND@SECONDS`` switch overrides applied. Raises ValueError (OverrideError) naming
    the offending value."""
    if cycles is not None and (isinstance(cycles, bool) or not isinstance(cycles, int)):
        raise ValueError(f"cycles must be a whole number; got {cycles!r}")
    if cycles is not None and cycles < 1:
        raise ValueError(f"cycles must be at least 1; got {cycles}")
    n = scenario.task.samples_per_cycle
    if cycles is not None and cycles * n > MAX_RUN_SAMPLES:
        raise ValueError(
            f"--cycles must be at most {MAX_RUN_SAMPLES // n} (a run of at most "
            f"{MAX_RUN_SAMPLES} samples); got {cycles}"
        )
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ValueError(f"seed must be a whole number >= 0; got {seed!r}")
    kinds = dict(scenario.controllers)
    given: dict[str, str] = {}
    feedforward: dict[str, str] = {}
    for item in controllers:
        text, ff = _feedforward_suffix(item)
        axis, kind = parse_controller(text, AXES, tuple(KINDS), check_kind)
        if axis in given:
            raise ValueError(
                f"--controller {given[axis]} and --controller {item} both set axis {axis}'s "
                "controller: give one per axis"
            )
        given[axis] = item
        kinds[axis] = kind
        if ff is not None:
            if not is_builtin(kind):
                raise OverrideError(
                    f"{item!r}: feedforward is an option of the built-in kinds; {kind!r} is a "
                    "plug-in (its factory reads its own params)"
                )
            feedforward[axis] = ff
    # (axis, time, kind, given on the command line, feedforward given), in time order
    planned = [(a, float(at), k, False, None) for a, at, k in scenario.switches]
    for item in switches:
        head, at_sign, when = item.rpartition("@")
        text, ff = _feedforward_suffix(head, item) if at_sign else (item, None)
        axis, kind, at = parse_switch(f"{text}{at_sign}{when}", AXES, tuple(KINDS), check_kind)
        if ff is not None and not is_builtin(kind):
            raise OverrideError(
                f"{item!r}: feedforward is an option of the built-in kinds; {kind!r} is a "
                "plug-in (its factory reads its own params)"
            )
        planned.append((axis, at, kind, True, ff))
    for kind in {*kinds.values(), *(s[2] for s in planned)}:
        if not is_builtin(kind):
            resolve_factory(kind)  # a module that cannot be imported is bad input (PluginError)
    planned.sort(key=lambda s: s[1])
    task = scenario.task
    overridden = cycles is not None
    if cycles is None:
        length_s = (
            scenario.cycles * task.cycle_period
            if scenario.cycles is not None
            else scenario.duration_s
        )
    else:
        length_s = cycles * task.cycle_period
    notes: list[str] = [
        note
        for kind in sorted({*kinds.values(), *(s[2] for s in planned)})
        if (note := shadowed_plugin(kind)) is not None
    ]

    def outside(what: str, at: float, given: bool) -> None:
        """A time after the run: refused when given so (on the command line, or in a file
        whose own length it exceeds); noted when --cycles shortened the file's run."""
        message = f"{what} at {at} s is not inside the run, which lasts {length_s} s"
        if given or not overridden:
            raise ValueError(message)
        notes.append(f"{message}: it does not happen")

    for i, (axis, at, kind, given, _) in enumerate(planned):
        if at >= length_s:
            outside(f"the switch of axis {axis} to {kind}", at, given=given)
        for axis2, at2, kind2, *_ in planned[i + 1 :]:
            if axis2 == axis and abs(at2 - at) < task.control_dt:
                raise ValueError(
                    f"axis {axis} is switched to {kind} at {at} s and to {kind2} at {at2} s: "
                    f"two switches of one axis in one control period ({task.control_dt} s) "
                    "conflict"
                )
    kept = [entry for entry in planned if entry[1] < length_s]
    inside = tuple((a, at, k) for a, at, k, *_ in kept)
    switch_feedforward = {i: entry[4] for i, entry in enumerate(kept) if entry[4] is not None}
    if scenario.payload is not None and scenario.payload[0] >= length_s:
        outside("the payload change", scenario.payload[0], given=False)
    for axis, d in scenario.disturbances.items():
        if d.start_s >= length_s:
            outside(f"the disturbance of axis {axis}", d.start_s, given=False)
    if cycles is None:
        cycles, duration = scenario.cycles, scenario.duration_s
    else:
        duration = None
    return GantryPlan(
        scenario=scenario,
        cycles=cycles,
        duration_s=duration,
        seed=scenario.seed if seed is None else seed,
        kinds=kinds,
        switches=inside,
        notes=tuple(notes),
        feedforward=feedforward,
        switch_feedforward=switch_feedforward,
    )


def _feedforward_suffix(item: str, given: str | None = None) -> tuple[str, str | None]:
    """``"x=nmss+zpetc"`` -> ``("x=nmss", "zpetc")``; ``"x=nmss"`` -> ``("x=nmss", None)``.
    The feedforward must be one of :data:`controllers.feedforward.FEEDFORWARD_KINDS`; an error
    names ``given`` (the whole option, default ``item``)."""
    head, plus, ff = item.rpartition("+")
    if not plus:
        return item, None
    if ff not in FEEDFORWARD_KINDS:
        raise OverrideError(
            f"{given or item!r}: the feedforward after '+' must be one of "
            f"{', '.join(FEEDFORWARD_KINDS)}; got {ff!r}"
        )
    return head, ff


def controller_settings(plan: GantryPlan, axis: str, kind: str, role="start") -> tuple[str, dict]:
    """The design model and options of a ``kind`` controller for ``axis`` under the plan's
    scenario: its ``params`` when the kind is the scenario's own for the axis (a plug-in's
    factory gets them as they are); for a built-in kind the axis's harmonics, for ``nmss``
    under a belt whose speed varies ``period = "belt"`` unless the params say, and the
    feedforward given with the kind (``AXIS=KIND+FEEDFORWARD``; for ``role`` ``("switch",
    i)``, the plan's i-th switch, ``AXIS=KIND+FEEDFORWARD@SECONDS``)."""
    sc = plan.scenario
    options = dict(sc.params.get(axis, {})) if kind == sc.controllers[axis] else {}
    if is_builtin(kind):
        if axis in sc.harmonics and kind in _HARMONIC_KINDS:
            options["harmonics"] = sc.harmonics[axis]
        if kind == "nmss" and sc.belt.varies:
            options.setdefault("period", "belt")  # the internal model follows the belt
        if role == "start" and axis in plan.feedforward and kind == plan.kinds[axis]:
            options["feedforward"] = plan.feedforward[axis]  # AXIS=KIND+FEEDFORWARD
        elif isinstance(role, tuple) and role[1] in plan.switch_feedforward:
            options["feedforward"] = plan.switch_feedforward[role[1]]
    return sc.models.get(axis, DEFAULT_MODEL), options


def feedforward_of(plan: GantryPlan, axis: str, kind: str, role="start") -> str | None:
    """The feedforward a built-in ``kind`` runs with on ``axis`` under the plan (``none``,
    ``velocity`` or ``zpetc``: its option, else the kind's default), as the controller of
    ``role`` (:func:`controller_settings`); None for a plug-in, whose feedforward is its own."""
    if not is_builtin(kind):
        return None
    _, options = controller_settings(plan, axis, kind, role)
    return options.get(FEEDFORWARD_OPTION, DEFAULT_FEEDFORWARD.get(kind, "none"))


def controllers_as_run(plan: GantryPlan) -> list[dict[str, dict]]:
    """What drives each axis after each of the plan's switches: entry j is, per axis, its
    ``kind`` and ``feedforward`` (:func:`feedforward_of`) once the first j switches are done
    (entry 0: from the start)."""
    now = {a: {"kind": k, "feedforward": feedforward_of(plan, a, k)} for a, k in plan.kinds.items()}
    out = [now]
    for i, (axis, _, kind) in enumerate(plan.switches):
        now = {
            **now,
            axis: {"kind": kind, "feedforward": feedforward_of(plan, axis, kind, ("switch", i))},
        }
        out.append(now)
    return out


def design_controller(plan: GantryPlan, axis: str, kind: str, role="start"):
    """A controller of ``kind`` for ``axis`` with the scenario's settings for that axis
    (:func:`controller_settings`)."""
    model, options = controller_settings(plan, axis, kind, role)
    if not is_builtin(kind):
        return build_plugin(kind, axis, model=model, params=options)
    return build_controller(kind, axis, model=model, **options)


def build_env(
    plan: GantryPlan,
    *,
    design: Callable[[str, str, object], object] | None = None,
    physics=None,
) -> GantryEnv:
    """The environment of the plan: its controllers designed, its effects composed.

    ``design(axis, kind, role)`` gives each controller (default: designed afresh with the
    scenario's settings, :func:`controller_settings`); ``role`` is ``"start"`` for the one
    driving the axis from the start, ``("switch", i)`` for the one the plan's i-th switch
    brings in. ``physics`` is the compiled model to use (default a new one)."""
    sc = plan.scenario
    if design is None:

        def design(axis, kind, role):
            return design_controller(plan, axis, kind, role)

    controllers = {a: design(a, k, "start") for a, k in plan.kinds.items()}
    effects: list = [InputDisturbance(a, f) for a, f in sc.disturbances.items()]
    if sc.payload is not None:
        effects.append(PayloadChange(*sc.payload))
    driving = dict(plan.kinds)
    for i, (axis, at, kind) in enumerate(plan.switches):
        name = f"{driving[axis]} -> {kind}"
        effects.append(Switch(axis, at, design(axis, kind, ("switch", i)), name=name))
        driving[axis] = kind
    if physics is None:
        physics = GantryPhysics(drive_scene(sc.drive))
    elif physics.drive != sc.drive:
        raise ValueError(
            f"the scenario's drive is {sc.drive!r} but the physics given "
            f"({physics.path.name}) has {physics.drive} drives"
        )
    return GantryEnv(
        controllers,
        task=sc.task,
        noise_std=sc.noise_std,
        effects=effects,
        rig=sc.rig,
        belt=sc.belt,
        physics=physics,
        seed=plan.seed,
    )


@dataclass(frozen=True)
class GantryResult:
    """What a run left: its series per axis (in memory or read back from its directory), its
    length, the task's counts, the switches, why it stopped early (or None), and timings."""

    time: np.ndarray
    axes: dict[str, AxisSeries]
    counts: TaskCounts
    switches: list[SwitchRecord]
    task: TaskSpec
    stopped: str | None
    setup_s: float  # designing the controllers and compiling the MJCF
    loop_s: float  # the simulation
    end_stops: dict[str, int] = field(default_factory=lambda: dict.fromkeys(AXES, 0))
    drives: dict | None = None  # servo drives: each axis's motor force figures
    # Where the task's cycles start (sample indices, GantryEnv.cycle_starts); None: every
    # samples_per_cycle (a streamed result's figures carry their own, from cycles.jsonl)
    cycle_starts: list[int] | None = None


def _finite_drives(drives: dict) -> dict:
    """The drives' figures with each number that is not finite as None (JSON null), as a
    diverged run's axis figures are."""
    return {
        a: {k: finite_or_none(v) if isinstance(v, float) else v for k, v in fig.items()}
        for a, fig in drives.items()
    }


def _drive_summary(env: GantryEnv, windows) -> dict | None:
    """The servo drives' figures of a run (None for the ideal-damper drives)."""
    if not env.physics.servo:
        return None
    events = {k: env.rig_event_counts(k) for k in ("force_limit", "fold_back")}
    return _finite_drives(
        drive_figures(combine_stats(windows), events, env.physics.drive_ratings())
    )


def run_plan(
    plan: GantryPlan, *, progress: Callable[[int, int], None] | None = None
) -> GantryResult:
    """Design the plan's controllers, build its environment and run it in memory. A fault or
    an interrupt during the run ends it early (``stopped`` says why)."""
    t0 = time.perf_counter()
    env = build_env(plan)
    t1 = time.perf_counter()
    stopped = None
    try:
        run = drive_env(env, plan.steps, progress=progress)
    except GantryRunError as exc:
        run, stopped = exc.partial, str(exc)
    hits = dict.fromkeys(AXES, 0)
    for e in run.rig_events:
        if e.kind == "end_stop":
            hits[e.axis] += 1
    return GantryResult(
        run.time,
        run.axes,
        run.counts,
        run.switches,
        run.task,
        stopped,
        t1 - t0,
        time.perf_counter() - t1,
        hits,
        _drive_summary(env, [env.physics.take_drive_stats()] if env.physics.servo else []),
        run.cycle_starts or None,
    )


def stream_plan(
    plan: GantryPlan,
    directory: Path,
    *,
    recording: RecordingWriter | None = None,
    progress: Callable[[int, int], None] | None = None,
    env: GantryEnv | None = None,
    read_back: bool = True,
) -> GantryResult:
    """Run the plan streaming to ``directory`` one cycle at a time (:mod:`gantry_sim.output.
    stream`) and to ``recording`` :data:`RECORDING_CYCLES` cycles at a time, holding no more
    than that in memory; the result's figures are read back from the directory. ``env`` is
    the plan's environment if already built (:func:`build_env`); its set-up time then counts
    as zero here. ``read_back=False`` leaves the figures to :func:`with_figures` (after the
    recording is closed, so that the two do not hold memory at once)."""
    t0 = time.perf_counter()
    env = env or build_env(plan)
    t1 = time.perf_counter()
    task = env.task
    N, dt, steps = task.samples_per_cycle, task.control_dt, plan.steps
    writer = SeriesWriter(directory, samples_per_cycle=N, dt=dt)
    ph = env.physics
    qpos = ph.qpos
    stopped = None
    k = n_events = n_switches = n_rig = 0
    as_run = controllers_as_run(plan)
    switch_times = [at for _, at, _ in plan.switches]

    def driving(t: float) -> dict:
        """Each axis's kind and feedforward in a cycle that ends at ``t``: the last switch
        before ``t`` counts (it drove the cycle's end)."""
        return as_run[bisect.bisect_left(switch_times, t)]

    held: list = []  # cycles not yet in the recording
    servo = ph.servo
    windows: list = []  # the servo drives' statistics, cycle by cycle
    if recording is not None:
        from ..output.recording import gantry_entries
    belt_changes = list(speed_changes(plan.scenario.belt))  # events, when they come
    designs = None
    try:
        try:
            env.reset()
        except RUN_FAULTS as exc:
            stopped = fault_message(exc, 0.0)
        if recording is not None and stopped is None:  # the designs as they start
            recording.document_designs(0.0)
            designs = _DesignUpdates(env, recording)
        while k < steps and stopped is None:
            n = min(N, steps - k)
            rows: dict[str, list] = {a: [] for a in AXES}
            keep = [rows[a].append for a in AXES]
            states = np.empty((n, qpos.size)) if recording is not None else None
            # the belt's measured speed at each sample, for the recording
            speeds = np.empty(n) if recording is not None and env.belt is not None else None
            step = env.step
            try:
                for i in range(n):
                    if states is not None:
                        states[i] = qpos
                    if speeds is not None:
                        speeds[i] = env.belt.measured_speed
                    axes = step().axes
                    for a, add in zip(AXES, keep, strict=True):
                        add(axes[a])
                    if designs is not None and (k + i) % PERIOD_UPDATE_PERIODS == 0:
                        designs.check((k + i) * dt)
            except RUN_FAULTS as exc:
                stopped = fault_message(exc, (k + len(rows["x"])) * dt)
                if env.partial_sample is not None:
                    for a in AXES:
                        rows[a].append(env.partial_sample.axes[a])
                m = min(len(r) for r in rows.values())  # whole samples only (an interrupt
                for r in rows.values():  # may come between two axes' appends)
                    del r[m:]
            # The chunk is written as a whole: a signal meanwhile waits for its end.
            with signals_deferred():
                m = len(rows["x"])
                t = (k + np.arange(m)) * dt
                events = env.events_since(n_events)
                switches = env.switches_since(n_switches)
                rig = env.rig_events_since(n_rig)
                belt_events = [c for c in belt_changes if c.time < (k + m) * dt]
                del belt_changes[: len(belt_events)]
                starts = [s for s in env.cycle_starts if s > k]
                n_events += len(events)
                n_switches += len(switches)
                n_rig += len(rig)
                belt = env.belt
                measured = (
                    None
                    if belt is None
                    else {
                        "speed_m_s": belt.measured_speed,
                        "period_samples": env.cycle_period_samples,
                    }
                )
                drives = None
                if servo:
                    window = ph.take_drive_stats()
                    windows.append(window)
                    drives = _finite_drives(drive_figures(window, ratings=ph.drive_ratings()))
                if recording is not None and m:
                    entries = gantry_entries(events, switches, rig, belt_events)
                    speed = None
                    if speeds is not None:
                        v = speeds[:m]
                        profile = plan.scenario.belt
                        speed = {
                            "speed": np.array([profile.speed(x) for x in t]),
                            "measured_speed": v,
                            "period": task.part_spacing / (v * dt),
                        }
                    end = None if drives is None else ((k + m) * dt, len(windows), drives)
                    held.append((t, rows, entries, states[:m], speed, end))
                writer.append(
                    t,
                    rows,
                    sorted([*events, *belt_events, *switches, *rig], key=lambda e: e.time),
                    env.counts,
                    belt=measured,
                    drives=drives,
                    cycle_starts=starts,
                    controllers=driving,
                )
                if held and (
                    len(held) >= RECORDING_CYCLES or stopped is not None or k + m >= steps
                ):
                    _record(recording, held, ph, env.cycle_starts)
                k += m
            if progress is not None and m == N:
                progress(k, steps)
    except KeyboardInterrupt:
        # Between two chunks (each on disk whole). After the last one the run is whole: the
        # caller learns of the signal otherwise (gantry_sim.cli.common.signal_received).
        if k < steps:
            stopped = stopped or f"interrupted at t = {k * dt:.2f} s"
    finally:
        try:
            with signals_deferred():
                writer.close()
                if recording is not None and held and stopped is not None:
                    _record(recording, held, ph, env.cycle_starts)
        except KeyboardInterrupt:
            if k < steps:
                stopped = stopped or f"interrupted at t = {k * dt:.2f} s"
    t2 = time.perf_counter()
    result = GantryResult(
        np.arange(k) * dt,
        {},
        env.counts,
        env.switches,
        task,
        stopped,
        t1 - t0,
        t2 - t1,
        env.end_stop_hits(),
        _drive_summary(env, windows),
        [s for s in env.cycle_starts if s <= k],
    )
    return with_figures(result, directory) if read_back else result


def with_figures(result: GantryResult, directory: Path) -> GantryResult:
    """``result`` with its per-axis figures read back from the run's ``directory``
    (:func:`gantry_sim.output.stream.read_figures`): what the summary needs."""
    samples, axes = read_figures(directory)
    return replace(result, time=np.arange(samples) * result.task.control_dt, axes=axes)


def _record(recording: RecordingWriter, held: list, physics, cycle_starts) -> None:
    """Log the held cycles to the recording as one chunk per entity, and forget them."""
    t = np.concatenate([h[0] for h in held])
    series = {a: series_of([s for h in held for s in h[1][a]]) for a in AXES}
    entries = [e for h in held for e in h[2]]
    states = np.concatenate([h[3] for h in held])
    belt = None
    if held[0][4] is not None:
        belt = {key: np.concatenate([h[4][key] for h in held]) for key in held[0][4]}
    recording.append(
        t,
        series,
        entries=entries,
        poses=physics.scene_poses(states),
        cycle_starts=list(cycle_starts),
        belt=belt,
        drives=[h[5] for h in held if h[5] is not None],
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


def _figures(series, samples_per_cycle: int, cycle_starts=None) -> dict:
    if isinstance(series, StreamedAxis):
        return axis_figures(
            series.error,
            series.max_abs_command,
            series.saturated,
            samples_per_cycle,
            series.cycle_starts,
        )
    return axis_stats(series, samples_per_cycle, cycle_starts)


def empty_result(plan: GantryPlan, stopped: str, *, setup_s: float = 0.0) -> GantryResult:
    """The result of a run that stopped before it simulated anything (``stopped`` says why)."""
    empty = series_of([])
    return GantryResult(
        np.array([]),
        dict.fromkeys(AXES, empty),
        TaskCounts(),
        [],
        plan.scenario.task,
        stopped,
        setup_s,
        0.0,
    )


def gantry_summary(plan: GantryPlan, result: GantryResult, *, wall_s: float) -> dict:
    """The run's summary: per-axis figures, the task's counts, switches and timings, and
    ``units``, the unit of each figure (per-axis figures under ``units.axes``)."""
    c = result.counts
    task = result.task
    sim = float(result.time.size * task.control_dt)
    as_run = controllers_as_run(plan)
    return {
        "scenario": plan.scenario.name,
        "axes": {
            a: _figures(s, task.samples_per_cycle, result.cycle_starts)
            for a, s in result.axes.items()
        },
        "task": {
            "parts_arrived": c.arrived,
            "parts_picked": c.picked,
            "parts_placed": c.placed,
            "parts_missed": c.missed,
        },
        "controllers": dict(plan.kinds),
        # each axis's feedforward as run (AXIS=KIND+FEEDFORWARD, params.feedforward, pid-ff's)
        "feedforward": {a: feedforward_of(plan, a, k) for a, k in plan.kinds.items()},
        "rig": {a: dataclasses.asdict(r) for a, r in plan.scenario.rig.items()},
        "belt": {
            **dataclasses.asdict(plan.scenario.belt),
            "task_follows_belt": plan.scenario.belt.varies,
        },
        "notes": list(plan.notes),
        "end_stops": dict(result.end_stops),  # times each axis reached an end stop
        **(
            {} if result.drives is None else {"drive": plan.scenario.drive, "drives": result.drives}
        ),
        "switches": [
            {
                "axis": r.axis,
                "time_s": r.time,
                "change": r.name,
                # the kind switched in and its feedforward (the plan's i-th switch: the
                # switches happen in the plan's order)
                **as_run[i + 1][r.axis],
                "command_jump": r.command_jump,
                # false: switched in cold (a plug-in without track())
                "bumpless": r.bumpless,
            }
            for i, r in enumerate(result.switches)
        ],
        **run_facts(
            sim,
            seed=plan.seed,
            stopped=result.stopped,
            setup_s=result.setup_s,
            loop_s=result.loop_s,
            wall_s=wall_s,
        ),
        "units": {
            "axes": {
                "rms_error": "m",
                "rms_error_by_cycle": "m",  # over each of the task's complete cycles
                "steady_rms_error": "m",  # over the last STEADY_CYCLES complete cycles
                "max_abs_error": "m",
                "max_abs_command": "V",
                "saturated_fraction": "1 (fraction of samples)",
            },
            "task": "parts",
            "rig": {
                "coulomb_n": "N",
                "viscous_ns_per_m": "N s/m",
                "stribeck_n": "N",
                "stribeck_velocity_m_s": "m/s",
                "ripple_n": "N",
                "ripple_pitch_m": "m",
                "encoder_resolution_m": "m",
            },
            "belt": {
                "speed_m_s": "m/s",
                "change": "1 (relative to speed_m_s)",
                "at_s": "s",
                "duration_s": "s",
                "period_s": "s",
                "encoder_resolution_m": "m",
            },
            "end_stops": "times reached",
            **({} if result.drives is None else {"drives": DRIVE_UNITS}),
            "switches": {"time_s": "s", "command_jump": "V"},
            "sim_time_s": "s",
            "wall_time_s": "s",
            "setup_s": "s",
            "loop_s": "s",
            "realtime_factor": "1 (simulated s per loop s)",
        },
    }
