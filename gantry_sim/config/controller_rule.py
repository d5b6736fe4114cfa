"""What a gantry scenario's controller of an axis may be: its kind (a built-in one of the
catalogue, :mod:`gantry_sim.design.catalogue`, or a plug-in), the options of that kind
(``params``), the harmonics of its internal model, and the rule on an NMSS that follows the
belt. Read from the catalogue and the plug-in names (:mod:`gantry_sim.design.names`) without
designing or importing a controller.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

from ..design.catalogue import (
    FEEDFORWARD_NAMES,
    FEEDFORWARD_OPTION,
    HARMONICS_OPTION,
    KIND_NAMES,
    MAX_BELT_HARMONICS,
    controller_kind,
)
from ..design.defaults import SAMPLES_PER_CYCLE
from ..design.names import check_kind, is_builtin, plugin_rule
from ..rig.belt import BeltProfile
from ..rig.task import DEFAULT_HARMONICS, TaskSpec
from .scenario_parts import fail
from .schema import (
    Choice,
    Field,
    Number,
    Options,
    SchemaError,
    Spec,
    Table,
    Whole,
    key_path,
    show,
)

__all__ = [
    "AXIS_HARMONICS",
    "MAX_AXIS_HARMONICS",
    "MAX_OPTION",
    "ControllerKindSpec",
    "check_belt_period",
    "kind_params",
]

# The gantry controllers' internal model holds harmonics h of their 200-sample cycle with
# 2 h < 200 (gantry_sim.design.defaults.default_internal_model).
MAX_AXIS_HARMONICS = (SAMPLES_PER_CYCLE - 1) // 2
MAX_OPTION = 1_000_000  # a kind's whole-number options (samples of a period, of a lead)
AXIS_HARMONICS = Whole(minimum=1, maximum=MAX_AXIS_HARMONICS)  # an axis's harmonics


@dataclass(frozen=True)
class ControllerKindSpec(Spec):
    """A gantry controller kind: a built-in one, an import path ``package.module:factory``
    (imported when the run is planned), or a kind an installed package registers under the
    entry-point group ``gantry_sim.controllers``."""

    noun = "a controller kind"

    def check(self, value, path):
        where = key_path(path)
        rule = (
            f"{where} must be one of {', '.join(KIND_NAMES)}; got {show(value)} ({plugin_rule()})"
        )
        if not isinstance(value, str):
            raise SchemaError(rule, where)
        try:
            return check_kind(value)
        except ValueError:
            raise SchemaError(rule, where) from None


_PLUGIN_PARAMS = Options()


def kind_params(kind: str) -> Spec:
    """The table of the options controller ``kind`` takes (a built-in kind's, from the
    catalogue); a plug-in's are its factory's, read as a table of scalars and lists."""
    if not is_builtin(kind):
        return _PLUGIN_PARAMS
    return _builtin_params(kind)


@functools.cache
def _builtin_params(kind: str) -> Table:
    record = controller_kind(kind)

    def spec(name: str) -> Spec:
        if name in record.choices:
            return Choice(record.choices[name])
        if name == FEEDFORWARD_OPTION:
            return Choice(FEEDFORWARD_NAMES)
        if name == HARMONICS_OPTION:
            return AXIS_HARMONICS
        if name in record.whole:
            return Whole(minimum=0, maximum=MAX_OPTION)
        return Number()

    return Table({name: Field(spec(name)) for name in sorted(record.accepted)})


def check_belt_period(
    axis: str, kind: str, params: dict, harmonics: dict, task: TaskSpec, belt: BeltProfile
) -> None:
    """The rule on an NMSS following the belt (``period = "belt"``, its default under a
    varying belt) on ``axis``, of options ``params`` and the scenario's ``harmonics`` (axis ->
    number): its harmonics must stay below Nyquist at the belt's fastest, and few enough that
    a re-design at each new period stays cheap. Raises SchemaError naming the key."""
    if kind != "nmss" or params.get("period", "belt" if belt.varies else "fixed") != "belt":
        return
    h = params.get(HARMONICS_OPTION, harmonics.get(axis, DEFAULT_HARMONICS))
    where = f"axes.{axis}.harmonics" if axis in harmonics else f"axes.{axis}"
    if h > MAX_BELT_HARMONICS:
        fail(
            where,
            f"must be at most {MAX_BELT_HARMONICS} for an NMSS following the belt (it is "
            "re-designed at each new period: 0.08 s a design at 10 and 20 harmonics, 1.2 s at "
            f"30, 10 s at 40); got {h} harmonics",
        )
    shortest = task.part_spacing / (belt.fastest * task.control_dt)
    if not shortest * (1 - 1e-3) > 2 * h:  # the period grid rounds by up to 0.05 %
        fail(
            where,
            f"must stay below half the cycle's samples for an NMSS following the belt: at "
            f"the belt's fastest, {belt.fastest:.5g} m/s, the cycle has {shortest:.2f} "
            f"samples, and harmonic {h} would be at or past Nyquist (fewer harmonics, or a "
            "slower belt)",
        )
