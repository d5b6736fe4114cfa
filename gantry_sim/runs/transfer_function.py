"""A transfer-function scenario run: the plant of eq. (1) in closed loop with a controller of
one of the model kinds (the paper's case studies), and its summary."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from controllers import Controller, Limits, LoopResult, SimulationError, simulate_loop

from ..config.scenario import LoopScenario
from ..design.kinds import MODEL_KINDS, build_model_controller
from ..output.summary import axis_stats, run_facts
from .overrides import OverrideError, parse_controller

__all__ = ["RUN_UNITS", "LoopOutcome", "run_transfer_function", "transfer_function_summary"]

# The units of the figures every run's summary has (gantry_sim.output.summary.run_facts).
RUN_UNITS = {
    "sim_time_s": "s",
    "wall_time_s": "s",
    "setup_s": "s",
    "loop_s": "s",
    "realtime_factor": "1 (simulated s per loop s)",
}


@dataclass(frozen=True)
class LoopOutcome:
    kind: str
    controller: Controller
    result: LoopResult
    stopped: str | None
    setup_s: float
    loop_s: float


def loop_kind(scenario: LoopScenario, controllers: Sequence[str] = ()) -> str:
    """The kind a transfer-function scenario's loop runs: the scenario's, or the one the last
    ``AXIS=KIND`` override names (ValueError naming a bad one)."""
    kind = scenario.kind
    for item in controllers:
        _, kind = parse_controller(item, (scenario.axis,), MODEL_KINDS)
    return kind


def loop_controller(scenario: LoopScenario, kind: str, *, allow_unstable: bool = False):
    """A controller of ``kind`` for the scenario's loop: designed from its plant, internal
    model and weights, within its limits."""
    return build_model_controller(
        kind,
        scenario.plant,
        scenario.internal_model,
        weights=scenario.weights,
        limits=Limits(*scenario.limits),
        allow_unstable=allow_unstable,
    )


def run_transfer_function(
    scenario: LoopScenario, *, seed: int | None = None, controllers: Sequence[str] = ()
) -> LoopOutcome:
    """Design the scenario's controller (or the kind an ``AXIS=KIND`` override names) and run
    the loop. Raises ValueError on a bad override and controllers' errors on a design that
    cannot be built; a loop that stops on a fault returns its part (``stopped`` says why)."""
    kind = loop_kind(scenario, controllers)
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise OverrideError(f"seed must be a whole number >= 0; got {seed!r}")
    t0 = time.perf_counter()
    controller = loop_controller(scenario, kind)
    n = scenario.steps
    reference = scenario.reference
    if isinstance(reference, np.ndarray):
        reference = np.resize(reference, n)
    dist = scenario.disturbance
    disturbance = 0.0 if dist is None else [dist(k * scenario.plant.dt) for k in range(n)]
    t1 = time.perf_counter()
    stopped = None
    try:
        result = simulate_loop(
            scenario.plant,
            controller,
            steps=n,
            reference=reference,
            disturbance=disturbance,
            noise_std=scenario.noise_std,
            seed=scenario.seed if seed is None else seed,
        )
    except SimulationError as exc:
        result, stopped = exc.partial, str(exc)
    return LoopOutcome(kind, controller, result, stopped, t1 - t0, time.perf_counter() - t1)


def transfer_function_summary(
    scenario: LoopScenario, outcome: LoopOutcome, *, seed: int, wall_s: float
) -> dict:
    """The run's summary: the plant's figures as one axis, the spectral radius of the loop,
    and ``units``, the unit of each figure: the plant's, as the scenario names them
    (``output_unit``, ``input_unit``), else "plant units"."""
    result = outcome.result
    out = scenario.output_unit or "plant units (output)"
    u = scenario.input_unit or "plant units (input)"
    return {
        "scenario": scenario.name,
        "axes": {scenario.axis: axis_stats(result, scenario.cycle_samples)},
        "task": None,
        "controllers": {scenario.axis: outcome.kind},
        "spectral_radius": outcome.controller.analysis.spectral_radius,
        **run_facts(
            float(result.error.size * scenario.plant.dt),
            seed=seed,
            stopped=outcome.stopped,
            setup_s=outcome.setup_s,
            loop_s=outcome.loop_s,
            wall_s=wall_s,
        ),
        "units": {
            "axes": {
                "rms_error": out,
                "rms_error_by_cycle": out,
                "steady_rms_error": out,
                "max_abs_error": out,
                "max_abs_command": u,
                "saturated_fraction": "1 (fraction of samples)",
            },
            "spectral_radius": "1",
            **RUN_UNITS,
        },
    }
