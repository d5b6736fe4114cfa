"""A gantry scenario run: its plan (length, seed, each axis's controller and the scheduled
switches, the scenario's choices with the overrides applied), the controllers designed for
it, the run on the MuJoCo rig, and its summary."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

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
from ..output.statistics import RunStatistics
from ..output.summary import finite_or_none, run_facts
from ..rig.effects import InputDisturbance, PayloadChange, Switch, SwitchRecord
from ..rig.engine import ArraySink, run_env
from ..rig.env import GantryEnv
from ..rig.mjcf import AXES, drive_scene
from ..rig.physics import GantryPhysics
from ..rig.run import (
    RUN_FAULTS,
    AxisSeries,
    fault_message,
    series_of,
)
from ..rig.servo import DRIVE_UNITS, combine_stats, drive_figures
from ..rig.task import TaskCounts, TaskSpec, duration_samples
from .overrides import OverrideError, parse_controller, parse_switch

if TYPE_CHECKING:  # rerun is imported only by a run that records
    pass

__all__ = [
    "GantryPlan",
    "GantryResult",
    "PlannedSwitch",
    "build_env",
    "controller_settings",
    "controllers_as_run",
    "design_controller",
    "drive_summary",
    "empty_result",
    "finite_drives",
    "gantry_summary",
    "plan_gantry",
    "run_plan",
]

_HARMONIC_KINDS = ("nmss", "nmss-paper", "minimal")


class PlannedSwitch(NamedTuple):
    """A controller switch a run's plan holds: ``axis`` hands over at ``at_s`` (s) to a
    controller of ``kind``."""

    axis: str
    at_s: float
    kind: str


class _Candidate(NamedTuple):
    """A switch while the plan is made: given on the command line (else in the file), with
    the feedforward given for its kind (or None)."""

    axis: str
    at_s: float
    kind: str
    given: bool
    feedforward: str | None


@dataclass(frozen=True)
class GantryPlan:
    """What a gantry run will do: the scenario with the overrides applied."""

    scenario: Scenario
    cycles: int | None
    duration_s: float | None
    seed: int
    kinds: dict[str, str]  # axis -> the kind that drives it from the start
    switches: tuple[PlannedSwitch, ...]  # in time order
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
    planned = [_Candidate(a, float(at), k, False, None) for a, at, k in scenario.switches]
    for item in switches:
        head, at_sign, when = item.rpartition("@")
        text, ff = _feedforward_suffix(head, item) if at_sign else (item, None)
        axis, kind, at = parse_switch(f"{text}{at_sign}{when}", AXES, tuple(KINDS), check_kind)
        if ff is not None and not is_builtin(kind):
            raise OverrideError(
                f"{item!r}: feedforward is an option of the built-in kinds; {kind!r} is a "
                "plug-in (its factory reads its own params)"
            )
        planned.append(_Candidate(axis, at, kind, True, ff))
    for kind in {*kinds.values(), *(s.kind for s in planned)}:
        if not is_builtin(kind):
            resolve_factory(kind)  # a module that cannot be imported is bad input (PluginError)
    planned.sort(key=lambda s: s.at_s)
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
        for kind in sorted({*kinds.values(), *(s.kind for s in planned)})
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
    kept = [entry for entry in planned if entry.at_s < length_s]
    inside = tuple(PlannedSwitch(e.axis, e.at_s, e.kind) for e in kept)
    switch_feedforward = {i: e.feedforward for i, e in enumerate(kept) if e.feedforward is not None}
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


def controller_settings(
    plan: GantryPlan, axis: str, kind: str, switch: int | None = None
) -> tuple[str, dict]:
    """The design model and options of a ``kind`` controller for ``axis`` under the plan's
    scenario: its ``params`` when the kind is the scenario's own for the axis (a plug-in's
    factory gets them as they are); for a built-in kind the axis's harmonics, for ``nmss``
    under a belt whose speed varies ``period = "belt"`` unless the params say, and the
    feedforward given with the kind (``AXIS=KIND+FEEDFORWARD``; for the controller the plan's
    ``switch``-th switch brings in, ``AXIS=KIND+FEEDFORWARD@SECONDS``; ``switch`` None: the
    one driving the axis from the start)."""
    sc = plan.scenario
    options = dict(sc.params.get(axis, {})) if kind == sc.controllers[axis] else {}
    if is_builtin(kind):
        if axis in sc.harmonics and kind in _HARMONIC_KINDS:
            options["harmonics"] = sc.harmonics[axis]
        if kind == "nmss" and sc.belt.varies:
            options.setdefault("period", "belt")  # the internal model follows the belt
        if switch is None and axis in plan.feedforward and kind == plan.kinds[axis]:
            options["feedforward"] = plan.feedforward[axis]  # AXIS=KIND+FEEDFORWARD
        elif switch is not None and switch in plan.switch_feedforward:
            options["feedforward"] = plan.switch_feedforward[switch]
    return sc.models.get(axis, DEFAULT_MODEL), options


def feedforward_of(plan: GantryPlan, axis: str, kind: str, switch: int | None = None) -> str | None:
    """The feedforward a built-in ``kind`` runs with on ``axis`` under the plan (``none``,
    ``velocity`` or ``zpetc``: its option, else the kind's default), as the controller from
    the start or of the plan's ``switch``-th switch (:func:`controller_settings`); None for a
    plug-in, whose feedforward is its own."""
    if not is_builtin(kind):
        return None
    _, options = controller_settings(plan, axis, kind, switch)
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
            axis: {"kind": kind, "feedforward": feedforward_of(plan, axis, kind, i)},
        }
        out.append(now)
    return out


def design_controller(plan: GantryPlan, axis: str, kind: str, switch: int | None = None):
    """A controller of ``kind`` for ``axis`` with the scenario's settings for that axis, from
    the start or for the plan's ``switch``-th switch (:func:`controller_settings`)."""
    model, options = controller_settings(plan, axis, kind, switch)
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

    ``design(axis, kind, switch)`` gives each controller (default: designed afresh with the
    scenario's settings, :func:`controller_settings`); ``switch`` is None for the one
    driving the axis from the start, i for the one the plan's i-th switch brings in.
    ``physics`` is the compiled model to use (default a new one)."""
    sc = plan.scenario
    if design is None:

        def design(axis, kind, switch):
            return design_controller(plan, axis, kind, switch)

    controllers = {a: design(a, k, None) for a, k in plan.kinds.items()}
    effects: list = [InputDisturbance(a, f) for a, f in sc.disturbances.items()]
    if sc.payload is not None:
        effects.append(PayloadChange(*sc.payload))
    driving = dict(plan.kinds)
    for i, (axis, at, kind) in enumerate(plan.switches):
        name = f"{driving[axis]} -> {kind}"
        effects.append(Switch(axis, at, design(axis, kind, i), name=name, kind=kind))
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
    """What a run left: its length (``samples``), per axis its figures (``figures``:
    :class:`gantry_sim.output.statistics.RunStatistics`, computed as the run went) and, for a
    run in memory, its series (``axes``; empty for a streamed run, whose series are on disk),
    the task's counts, the switches, why it stopped early (or None), and timings."""

    samples: int
    figures: dict[str, dict]
    counts: TaskCounts
    switches: list[SwitchRecord]
    task: TaskSpec
    stopped: str | None
    setup_s: float  # designing the controllers and compiling the MJCF
    loop_s: float  # the simulation
    end_stops: dict[str, int] = field(default_factory=lambda: dict.fromkeys(AXES, 0))
    drives: dict | None = None  # servo drives: each axis's motor force figures
    # Where the task's cycles start (sample indices, GantryEnv.cycle_starts)
    cycle_starts: list[int] | None = None
    axes: dict[str, AxisSeries] = field(default_factory=dict)  # a run in memory's series

    @property
    def time(self) -> np.ndarray:
        """The sample times (s)."""
        return np.arange(self.samples) * self.task.control_dt


def finite_drives(drives: dict) -> dict:
    """The drives' figures (:func:`gantry_sim.rig.servo.drive_figures`) with each number
    that is not finite as None (JSON null), as a diverged run's axis figures are."""
    return {
        a: {k: finite_or_none(v) if isinstance(v, float) else v for k, v in fig.items()}
        for a, fig in drives.items()
    }


def drive_summary(env: GantryEnv, windows) -> dict | None:
    """The servo drives' figures of a run (None for the ideal-damper drives)."""
    if not env.physics.servo:
        return None
    events = {k: env.rig_event_counts(k) for k in ("force_limit", "fold_back")}
    return finite_drives(drive_figures(combine_stats(windows), events, env.physics.drive_ratings()))


def run_plan(
    plan: GantryPlan, *, progress: Callable[[int, int], None] | None = None
) -> GantryResult:
    """Design the plan's controllers, build its environment and run it in memory through the
    run engine (:func:`gantry_sim.rig.engine.run_env`). A fault or an interrupt during the run
    ends it early (``stopped`` says why)."""
    t0 = time.perf_counter()
    env = build_env(plan)
    t1 = time.perf_counter()
    arrays, stats = ArraySink(states=False), RunStatistics()
    run = run_env(
        env,
        plan.steps,
        [arrays, stats],
        progress=progress,
        faults=RUN_FAULTS,
        fault_text=fault_message,
    )
    return GantryResult(
        run.samples,
        stats.figures(),
        env.counts,
        env.switches,
        env.task,
        run.stopped,
        t1 - t0,
        run.loop_s,
        env.end_stop_hits(),
        drive_summary(env, [env.physics.take_drive_stats()] if env.physics.servo else []),
        [s for s in env.cycle_starts if s <= run.samples],
        {a: series_of(arrays.rows[a]) for a in AXES},
    )


def empty_result(plan: GantryPlan, stopped: str, *, setup_s: float = 0.0) -> GantryResult:
    """The result of a run that stopped before it simulated anything (``stopped`` says why)."""
    return GantryResult(
        0,
        RunStatistics().figures(),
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
    sim = float(result.samples * task.control_dt)
    as_run = controllers_as_run(plan)
    return {
        "scenario": plan.scenario.name,
        "axes": dict(result.figures),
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
