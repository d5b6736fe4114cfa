"""A gantry scenario run: its plan (length, seed, each axis's controller and the scheduled
switches, the scenario's choices with the overrides applied), the controllers designed for
it, the run on the MuJoCo rig, and its summary."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ..config.scenario import Scenario
from ..design.kinds import KINDS, build_controller
from ..output.summary import axis_stats, run_facts
from ..rig.effects import InputDisturbance, PayloadChange, Switch
from ..rig.env import GantryEnv
from ..rig.mjcf import AXES
from ..rig.run import GantryRun, GantryRunError, drive_env
from .overrides import parse_controller, parse_switch

__all__ = ["GantryPlan", "GantryResult", "build_env", "gantry_summary", "plan_gantry", "run_plan"]

_HARMONIC_KINDS = ("nmss", "nmss-paper", "minimal")


@dataclass(frozen=True)
class GantryPlan:
    """What a gantry run will do: the scenario with the overrides applied."""

    scenario: Scenario
    cycles: int | None
    duration_s: float | None
    seed: int
    kinds: dict[str, str]  # axis -> the kind that drives it from the start
    switches: tuple[tuple[str, float, str], ...]  # (axis, time s, kind), in time order

    @property
    def steps(self) -> int:
        task = self.scenario.task
        if self.cycles is not None:
            return self.cycles * task.samples_per_cycle
        return round(self.duration_s / task.control_dt)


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
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ValueError(f"seed must be a whole number >= 0; got {seed!r}")
    kinds = dict(scenario.controllers)
    for item in controllers:
        axis, kind = parse_controller(item, AXES, tuple(KINDS))
        kinds[axis] = kind
    planned = list(scenario.switches)
    for item in switches:
        axis, kind, at = parse_switch(item, AXES, tuple(KINDS))
        planned.append((axis, at, kind))
    planned = [(a, float(at), k) for a, at, k in planned]
    planned.sort(key=lambda s: s[1])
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
        switches=tuple(planned),
    )


def _controller(plan: GantryPlan, axis: str, kind: str):
    """A controller of ``kind`` for ``axis`` with the scenario's settings for that axis: its
    ``params`` when the kind is the scenario's own for the axis, its harmonics and model."""
    sc = plan.scenario
    options = dict(sc.params.get(axis, {})) if kind == sc.controllers[axis] else {}
    if axis in sc.harmonics and kind in _HARMONIC_KINDS:
        options["harmonics"] = sc.harmonics[axis]
    return build_controller(kind, axis, model=sc.models.get(axis, "identified"), **options)


def build_env(plan: GantryPlan) -> GantryEnv:
    """The environment of the plan: its controllers designed, its effects composed."""
    sc = plan.scenario
    controllers = {a: _controller(plan, a, k) for a, k in plan.kinds.items()}
    effects: list = [InputDisturbance(a, f) for a, f in sc.disturbances.items()]
    if sc.payload is not None:
        effects.append(PayloadChange(*sc.payload))
    driving = dict(plan.kinds)
    for axis, at, kind in plan.switches:
        name = f"{driving[axis]} -> {kind}"
        effects.append(Switch(axis, at, _controller(plan, axis, kind), name=name))
        driving[axis] = kind
    return GantryEnv(
        controllers, task=sc.task, noise_std=sc.noise_std, effects=effects, seed=plan.seed
    )


@dataclass(frozen=True)
class GantryResult:
    run: GantryRun
    stopped: str | None  # why the run stopped early, or None
    setup_s: float  # designing the controllers and compiling the MJCF
    loop_s: float  # the simulation


def run_plan(
    plan: GantryPlan, *, progress: Callable[[int, int], None] | None = None
) -> GantryResult:
    """Design the plan's controllers, build its environment and run it. A fault or an
    interrupt during the run ends it early (``stopped`` says why; the run holds what was
    simulated); an interrupt during the set-up propagates."""
    t0 = time.perf_counter()
    env = build_env(plan)
    t1 = time.perf_counter()
    stopped = None
    try:
        run = drive_env(env, plan.steps, progress=progress)
    except GantryRunError as exc:
        run, stopped = exc.partial, str(exc)
    return GantryResult(run, stopped, t1 - t0, time.perf_counter() - t1)


def gantry_summary(plan: GantryPlan, result: GantryResult, *, wall_s: float) -> dict:
    """The run's summary: per-axis figures, the task's counts, switches and timings."""
    run = result.run
    c = run.counts
    sim = float(run.time.size * run.task.control_dt)
    return {
        "scenario": plan.scenario.name,
        "axes": {a: axis_stats(s, run.task.samples_per_cycle) for a, s in run.axes.items()},
        "task": {
            "parts_arrived": c.arrived,
            "parts_picked": c.picked,
            "parts_placed": c.placed,
            "parts_missed": c.missed,
        },
        "controllers": dict(plan.kinds),
        "switches": [
            {"axis": r.axis, "time_s": r.time, "change": r.name, "command_jump": r.command_jump}
            for r in run.switches
        ],
        **run_facts(
            sim,
            seed=plan.seed,
            stopped=result.stopped,
            setup_s=result.setup_s,
            loop_s=result.loop_s,
            wall_s=wall_s,
        ),
    }
