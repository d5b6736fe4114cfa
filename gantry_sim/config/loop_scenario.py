"""Transfer-function scenario files (``scenario.plant = "transfer-function"``): a plant of
the paper's eq. (1) in closed loop with a controller of its own design, their schema
(:data:`TRANSFER_FUNCTION_SCENARIO`), what they are read into (:class:`LoopScenario`) and the
reader (:func:`loop_from`). The ``[plant]`` table and the controller's ``internal_model`` and
``design`` are shared with model files (:mod:`.shared`); the disturbance, the task and the
reader's errors with gantry scenarios (:mod:`.scenario_parts`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from ..design.catalogue import DEFAULT_KIND, MODEL_KIND_NAMES
from ..rig.mjcf import AXES
from ..rig.task import TaskSpec
from .scenario_parts import (
    DESCRIPTION,
    DISTURBANCE,
    MAX_CYCLE_SAMPLES,
    SEED,
    Disturbance,
    disturbance_from,
    fail,
    task_from,
)
from .schema import Choice, Field, Number, SchemaError, String, Table, Tagged, Whole, one_kind, show
from .shared import DESIGN, INTERNAL_MODEL, PLANT, internal_model_from, plant_from, weights_from

__all__ = [
    "MAX_LOOP_STEPS",
    "TRANSFER_FUNCTION_SCENARIO",
    "LoopScenario",
    "loop_from",
]

# A transfer-function run's length, samples (it is simulated in memory).
MAX_LOOP_STEPS = 1_000_000


@dataclass(frozen=True)
class LoopScenario:
    """A transfer-function plant of eq. (1) in closed loop (the paper's case studies)."""

    name: str
    description: str
    steps: int
    seed: int
    noise_std: float
    axis: str
    plant: object  # controllers.DiscretePlant
    kind: str
    internal_model: object  # controllers.InternalModel
    weights: object  # controllers.Weights
    limits: tuple[float, float]
    reference: object  # float or array of one cycle
    disturbance: Disturbance | None
    cycle_samples: int | None = None
    output_unit: str | None = None  # the plant's units, when the scenario names them
    input_unit: str | None = None


_REFERENCE = Tagged(
    {
        "constant": Table({"kind": one_kind("constant"), "value": Field(Number(), default=0.0)}),
        "task": Table(
            {
                "kind": one_kind("task"),
                "axis": Field(Choice(AXES), required=True),
                "scale": Field(Number(), default=1.0),
            }
        ),
    }
)

# The unit of a transfer-function plant's output or input, for the summary ("mm", "V").
_UNIT = String(r"\S(.{0,38}\S)?", "a unit: 1 to 40 characters, not blank at either end")

TRANSFER_FUNCTION_SCENARIO = Table(
    {
        "scenario": Field(
            Table(
                {
                    "description": DESCRIPTION,
                    "plant": Field(Choice(("transfer-function",)), required=True),
                    "steps": Field(Whole(minimum=1, maximum=MAX_LOOP_STEPS), required=True),
                    "output_unit": Field(_UNIT),
                    "input_unit": Field(_UNIT),
                    "seed": SEED,
                    "axis": Field(
                        String(r"[A-Za-z0-9_-]+", "a name of letters, digits, - and _"),
                        default="plant",
                    ),
                    "cycle_samples": Field(Whole(minimum=1, maximum=MAX_LOOP_STEPS)),
                }
            ),
            required=True,
        ),
        "noise": Field(Table({"std": Field(Number(minimum=0), default=0.0)}), default={}),
        "plant": Field(PLANT, required=True),
        "controller": Field(
            Table(
                {
                    "kind": Field(Choice(MODEL_KIND_NAMES), default=DEFAULT_KIND),
                    "lower": Field(Number()),
                    "upper": Field(Number()),
                    "internal_model": Field(INTERNAL_MODEL, default={}),
                    "design": Field(DESIGN, default={}),
                }
            ),
            default={},
        ),
        "reference": Field(_REFERENCE, default={"kind": "constant"}),
        "disturbance": Field(DISTURBANCE),
    }
)


def loop_from(path: Path, doc: dict) -> LoopScenario:
    """The transfer-function scenario of the checked document ``doc`` (of
    :data:`TRANSFER_FUNCTION_SCENARIO`), named after ``path``. Raises SchemaError naming the
    key for a rule across keys: the actuator's limits in order, a task reference's ``plant.dt``
    dividing the task's cycle, a ``sines`` disturbance's lists of one length, and the
    shared tables' rules."""
    sc, ct, ref = doc["scenario"], doc["controller"], doc["reference"]
    plant = plant_from(doc["plant"])
    model = internal_model_from(ct["internal_model"], "controller.internal_model")
    weights = weights_from(ct["design"], "controller.design")
    lo, hi = ct.get("lower", -math.inf), ct.get("upper", math.inf)
    if not lo < hi:
        fail("controller.lower", f"must be below controller.upper; got {lo}, {hi}")
    if ref["kind"] == "constant":
        reference = ref["value"]
    else:
        try:
            task = task_from({}, control_dt=plant.dt)
        except SchemaError:
            cycle = TaskSpec().cycle_period
            fail(
                "plant.dt",
                f'must divide the task\'s {cycle} s cycle (reference.kind = "task") into a '
                f"whole number of samples, at least 4 and at most {MAX_CYCLE_SAMPLES}; "
                f"got {show(plant.dt)}",
            )
        reference = task.references()[ref["axis"]] * ref["scale"]
    dist = doc.get("disturbance")
    return LoopScenario(
        name=path.stem,
        description=sc["description"],
        steps=sc["steps"],
        seed=sc["seed"],
        noise_std=doc["noise"]["std"],
        axis=sc["axis"],
        plant=plant,
        kind=ct["kind"],
        internal_model=model,
        weights=weights,
        limits=(lo, hi),
        reference=reference,
        disturbance=None if dist is None else disturbance_from(dist, "disturbance"),
        cycle_samples=sc.get("cycle_samples"),
        output_unit=sc.get("output_unit"),
        input_unit=sc.get("input_unit"),
    )
