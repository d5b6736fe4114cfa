"""A gantry scenario run: the environment of its plan (:mod:`gantry_sim.runs.plan`), the
run in memory through the run engine, its result and its summary."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..output.statistics import RunStatistics
from ..output.summary import finite_or_none, run_facts
from ..rig.effects import InputDisturbance, PayloadChange, Switch, SwitchRecord
from ..rig.engine import ArraySink, EngineRun, run_env
from ..rig.env import GantryEnv
from ..rig.mjcf import AXES, drive_scene
from ..rig.physics import GantryPhysics
from ..rig.run import RUN_FAULTS, AxisSeries, fault_message, series_of
from ..rig.servo import DRIVE_UNITS, combine_stats, drive_figures
from ..rig.task import TaskCounts, TaskSpec
from .plan import (
    GantryPlan,
    PlannedSwitch,
    controller_settings,
    controllers_as_run,
    design_controller,
    feedforward_of,
    plan_gantry,
)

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
    "feedforward_of",
    "finite_drives",
    "gantry_summary",
    "plan_gantry",
    "result_of",
    "run_plan",
]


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


def result_of(
    env: GantryEnv,
    run: EngineRun,
    stats: RunStatistics,
    *,
    setup_s: float,
    windows: list,
    axes: dict[str, AxisSeries] | None = None,
) -> GantryResult:
    """The result of a run through the run engine on ``env``: its figures from ``stats``, the
    servo drives' from their statistics ``windows`` (:func:`drive_summary`), the task's
    counts, switches and cycles, and ``axes`` for a run in memory."""
    return GantryResult(
        run.samples,
        stats.figures(),
        env.counts,
        env.switches,
        env.task,
        run.stopped,
        setup_s,
        run.loop_s,
        env.end_stop_hits(),
        drive_summary(env, windows),
        [s for s in env.cycle_starts if s <= run.samples],
        axes or {},
    )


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
    return result_of(
        env,
        run,
        stats,
        setup_s=t1 - t0,
        windows=[env.physics.take_drive_stats()] if env.physics.servo else [],
        axes={a: series_of(arrays.rows[a]) for a in AXES},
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
