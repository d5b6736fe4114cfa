"""``gantry-sim export SCENARIO|MODEL --axis AXIS --out DIR``: each axis's designed
controller as standalone C99 (:mod:`controllers.export`), for a drive's firmware, a PLC or a
real-time PC: ``DIR/gantry_<axis>.h`` and ``.c`` (a model file's loop: ``gantry_plant``), each
with the design in its comment block, a test driver ``DIR/gantry_<axis>_driver.c`` that
steps it over a CSV of measurements and references, and ``DIR/export.json`` listing them."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from .common import EXIT_FAULT, check_out_dir, fail

__all__ = ["main"]


def _weight(value) -> str:
    """A weight in a line: a number, a diagonal matrix's diagonal, or a matrix's size."""
    import numpy as np

    m = np.asarray(value, dtype=float)
    if m.ndim == 0:
        return f"{float(m):g}"
    if m.ndim == 2 and np.array_equal(m, np.diag(np.diag(m))):
        return "diag(" + " ".join(f"{x:g}" for x in np.diag(m)) + ")"
    return f"a {' x '.join(str(n) for n in m.shape)} matrix"


def _plant_lines(plant) -> dict:
    return {
        "plant a (q^-1)": ", ".join(f"{x:.10g}" for x in plant.a),
        "plant b (q^-1)": ", ".join(f"{x:.10g}" for x in plant.b),
        "plant input delay (samples)": plant.input_delay,
    }


def _design(controller, plant) -> dict:
    """What the comment block says of the design: the plant, the internal model, the
    weights and the implemented loop's margins on the design model."""
    from controllers import stability_margins
    from controllers.learning_rc import ReferenceRepetitiveController

    design = getattr(controller, "design", None)
    out = _plant_lines(plant)
    im = getattr(design, "internal_model", None)
    if im is not None:
        out["internal model"] = (
            f"period {im.period} samples, harmonics {list(im.harmonics)}, dc {im.dc}"
        )
    weights = getattr(design, "weights", None)
    if weights is not None:
        out["weights"] = ", ".join(
            f"{f.name} {_weight(getattr(weights, f.name))}" for f in dataclasses.fields(weights)
        )
    memory = controller.inner if hasattr(controller, "feedforward") else controller
    if isinstance(memory, ReferenceRepetitiveController):  # the margins of its inner loop
        out["plug-in RC ||Q(1 - kr L T)||_inf on the design model"] = (
            f"{memory.peak_learning_factor:.4g}"
        )
        margins = stability_margins(plant, memory.inner).as_dict()
        label = "margins on the design model (the inner PID's loop)"
    else:
        margins = stability_margins(plant, controller).as_dict()
        label = "margins on the design model"
    out[label] = ", ".join(f"{k} {'none' if v is None else f'{v:.4g}'}" for k, v in margins.items())
    return out


def _gantry(scenario, axes, controllers) -> list[tuple[str, object, dict]]:
    from controllers.export import check_exportable

    from ..design.kinds import design_model
    from ..runs.gantry import controller_settings, design_controller, plan_gantry

    plan = plan_gantry(scenario, controllers=controllers)
    out = []
    for axis in axes:
        kind = plan.kinds[axis]
        model, options = controller_settings(plan, axis, kind)
        controller = design_controller(plan, axis, kind)
        try:
            check_exportable(controller)
        except ValueError as exc:
            raise type(exc)(f"axis {axis} ({kind}): {exc}") from None
        plant = design_model(axis, model)
        design = {
            "scenario": scenario.name,
            "axis": axis,
            "kind": kind,
            "options": json.dumps(options, sort_keys=True),
            "designed from": f"the axis's {model} model",
            **_design(controller, plant),
        }
        out.append((f"gantry_{axis}", controller, design))
    return out


def _loop(scenario, axis: str, controllers) -> list[tuple[str, object, dict]]:
    """A transfer-function scenario's loop (the paper's case studies)."""
    from controllers.export import check_exportable

    from ..runs.analysis import AnalysisError
    from ..runs.transfer_function import loop_controller, loop_kind

    if axis not in ("all", scenario.axis):
        raise AnalysisError(
            f"--axis {axis}: scenario {scenario.name} has one loop, {scenario.axis!r}"
        )
    kind = loop_kind(scenario, controllers)
    controller = loop_controller(scenario, kind)
    check_exportable(controller)
    design = {"scenario": scenario.name, "kind": kind, **_design(controller, scenario.plant)}
    return [(f"gantry_{scenario.axis}", controller, design)]


def _model_file(source: str, controllers) -> list[tuple[str, object, dict]]:
    from controllers.export import check_exportable

    from ..config.model_file import load_model_file
    from ..design.kinds import MODEL_KINDS, build_model_controller
    from ..runs.overrides import parse_controller

    model = load_model_file(source)
    kind = "nmss"
    for item in controllers:
        _, kind = parse_controller(item, ("plant",), MODEL_KINDS)
    controller = build_model_controller(
        kind, model.plant, model.internal_model, weights=model.weights
    )
    check_exportable(controller)
    design = {"model file": str(model.path), "kind": kind, **_design(controller, model.plant)}
    return [("gantry_plant", controller, design)]


def main(args: argparse.Namespace) -> int:
    from controllers import ControllersError
    from controllers.export import ExportError, export_c

    from .. import __version__
    from ..config.model_file import ModelFileError
    from ..config.scenario import LoopScenario, ScenarioError, load_scenario
    from ..rig.mjcf import AXES
    from ..runs.analysis import AnalysisError, source_kind
    from ..runs.overrides import OverrideError

    out = Path(args.out)
    problem = check_out_dir(out, "the exported controllers")
    if problem is not None:
        return fail("export", problem)
    try:
        if source_kind(args.source) == "scenario":
            scenario = load_scenario(args.source)
            if isinstance(scenario, LoopScenario):
                designs = _loop(scenario, args.axis, args.controller)
            else:
                axes = AXES if args.axis == "all" else (args.axis,)
                designs = _gantry(scenario, axes, args.controller)
        else:
            if args.axis != "all":
                raise AnalysisError(
                    f"--axis {args.axis}: a model file has one loop, 'plant'; --axis x, y, z "
                    "apply to gantry scenarios"
                )
            designs = _model_file(args.source, args.controller)
        exports = []
        for name, controller, design in designs:
            try:
                exports.append(export_c(controller, name, design=design))
            except ExportError as exc:
                where = design.get("axis", "plant")
                raise ExportError(f"{where} ({design['kind']}): {exc}") from None
    except (
        AnalysisError,
        ScenarioError,
        ModelFileError,
        OverrideError,
        ExportError,
        ControllersError,
        ValueError,
    ) as exc:
        return fail("export", str(exc))
    from ..output.rundir import same_file

    source = Path(args.source)
    outputs = [out / "export.json"]
    for export in exports:
        outputs += [out / f"{export.name}{end}" for end in (".h", ".c", "_driver.c")]
    for path in outputs:
        if source.exists() and same_file(source, path):
            return fail(
                "export",
                f"{args.source} is the export's output {path.name} in --out {out}: it would "
                "be overwritten; give another --out",
            )
    written = {}
    try:
        for export in exports:
            header, source = export.write(out)
            driver = out / f"{export.name}_driver.c"
            driver.write_text(export.driver, encoding="utf-8")
            written[export.name] = {
                "header": header.name,
                "source": source.name,
                "driver": driver.name,
                "preview": export.preview,
            }
        (out / "export.json").write_text(
            json.dumps(
                {"source": args.source, "gantry_sim": __version__, "controllers": written},
                indent=2,
            )
            + "\n",
            encoding="utf-8",
        )
    except OSError as exc:
        return fail("export", f"cannot write into {out}: {exc.strerror or exc}", EXIT_FAULT)
    for name, files in written.items():
        print(f"{name}: {out / files['header']}, {out / files['source']}")
    return 0
