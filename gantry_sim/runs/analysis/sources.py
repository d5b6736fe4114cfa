"""The loops of a source: a gantry scenario's axes, a transfer-function scenario's loop or a
model file's, each controller built as ``gantry-sim run`` or ``gantry-sim design`` builds it
(:func:`analyse_source`)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ...config.builtin import DESIGN_DIR, SCENARIO_DIR, builtin_names
from ...config.model_file import ModelFileError, load_model_file
from ...config.scenario import LoopScenario, Scenario, ScenarioError, load_scenario
from ...config.schema import SchemaError, read_document
from ...design.kinds import MODEL_KINDS, build_model_controller
from ...rig.mjcf import AXES, drive_scene
from ..gantry import design_controller, plan_gantry
from ..overrides import parse_controller
from .report import AnalysisError, AxisAnalysis, analyse_loop_report

__all__ = ["LOADER_ERRORS", "analyse_source", "source_kind"]

# What the analysis of a source raises for bad input, each naming the value and the rule.
LOADER_ERRORS = (AnalysisError, ScenarioError, ModelFileError)


def source_kind(source: str) -> str:
    """``"scenario"`` or ``"model"``: a built-in name says which (a scenario first); a file
    with a [scenario] table is a scenario, any other a model file."""
    if source in builtin_names(SCENARIO_DIR):
        return "scenario"
    if source in builtin_names(DESIGN_DIR):
        return "model"
    path = Path(source)
    if not path.suffix and not path.exists():
        raise AnalysisError(
            f"{source}: no such file, built-in scenario or built-in model; built-in scenarios: "
            f"{', '.join(builtin_names(SCENARIO_DIR))}; built-in models: "
            f"{', '.join(builtin_names(DESIGN_DIR))}"
        )
    try:  # the readers' own checks: a regular file of at most 1 MB, UTF-8 TOML
        doc = read_document(path, "scenario or model")
    except SchemaError:
        return "scenario"  # its loader gives the error, naming the file
    return "scenario" if isinstance(doc.get("scenario"), dict) else "model"


def analyse_source(
    source: str,
    *,
    axis: str = "all",
    controllers: Sequence[str] = (),
    period: float | None = None,
) -> tuple[dict, list[AxisAnalysis]]:
    """The analysis of a scenario's axes (or a model file's loop): the document's head
    (source, kind, conventions) and one :class:`AxisAnalysis` per loop analysed.

    Raises :class:`AnalysisError` (or the loaders' ScenarioError, ModelFileError,
    ValueError) naming the bad value and the rule."""
    kind = source_kind(source)
    if kind == "scenario":
        scenario = load_scenario(source)
        if isinstance(scenario, LoopScenario):
            return _loop_scenario(scenario, source, axis, controllers, period)
        return _gantry(scenario, source, axis, controllers, period)
    model = load_model_file(source)
    name = "plant"
    if axis not in ("all", name):
        raise AnalysisError(
            f"--axis {axis}: a model file has one loop, {name!r}; --axis x, y, z apply to "
            "gantry scenarios"
        )
    chosen = "nmss"
    for item in controllers:
        _, chosen = parse_controller(item, (name,), MODEL_KINDS)
    controller = build_model_controller(
        chosen, model.plant, model.internal_model, weights=model.weights, allow_unstable=True
    )
    result = analyse_loop_report(name, controller, model.plant, cycle_period=period)
    result.report["kind"] = chosen
    head = {"source": str(model.path), "source_kind": "model file"}
    return head, [result]


def _loop_scenario(scenario: LoopScenario, source, axis, controllers, period):
    if axis not in ("all", scenario.axis):
        raise AnalysisError(
            f"--axis {axis}: scenario {scenario.name} has one loop, {scenario.axis!r}"
        )
    from ..transfer_function import loop_controller, loop_kind

    kind = loop_kind(scenario, controllers)
    controller = loop_controller(scenario, kind, allow_unstable=True)
    reference = np.atleast_1d(np.asarray(scenario.reference, dtype=float))
    excitation = reference if reference.size > 1 else None
    result = analyse_loop_report(
        scenario.axis,
        controller,
        scenario.plant,
        samples_per_cycle=scenario.cycle_samples,
        excitation=excitation,
        cycle_period=period,
    )
    result.report["kind"] = kind
    head = {"source": scenario.name, "source_kind": "transfer-function scenario"}
    return head, [result]


def _identified_band(axis: str) -> dict | None:
    """The shipped identified model's error band (None in a model file without one)."""
    from ...identification.store import load_identified

    _, doc = load_identified(axis)
    return doc.get("provenance", {}).get("error_band")


def _gantry(scenario: Scenario, source, axis, controllers, period):
    from ...design.kinds import design_model
    from ...identification.linearize import axis_control_model
    from ...rig.physics import GantryPhysics

    if axis not in ("all", *AXES):
        raise AnalysisError(f"--axis {axis!r} must be one of {', '.join(AXES)} or all")
    plan = plan_gantry(scenario, controllers=controllers)
    task = scenario.task
    axes = AXES if axis == "all" else (axis,)
    physics = GantryPhysics(drive_scene(scenario.drive))
    for a in AXES:
        physics.set_axis_rig(a, scenario.rig[a])
    references = task.references()
    out = []
    for a in axes:
        kind = plan.kinds[a]
        t0 = time.perf_counter()
        controller = design_controller(plan, a, kind)
        model = scenario.models.get(a, "identified")
        plant = design_model(a, model)
        mjcf = axis_control_model(a, task.control_dt, physics)
        result = analyse_loop_report(
            a,
            controller,
            plant,
            mjcf=mjcf,
            samples_per_cycle=task.samples_per_cycle,
            excitation=references[a],
            cycle_period=period,
            error_band=_identified_band(a) if model == "identified" else None,
        )
        result.report = {
            "kind": kind,
            "design_model": model,
            **result.report,
            "seconds": time.perf_counter() - t0,
        }
        out.append(result)
    head = {
        "source": scenario.name,
        "source_kind": "gantry scenario",
        "samples_per_cycle": task.samples_per_cycle,
        "control_dt_s": task.control_dt,
        "switches_not_analysed": [
            {"axis": s.axis, "at_s": s.at_s, "kind": s.kind} for s in plan.switches
        ],
    }
    return head, out
