"""What both kinds of scenario file (the gantry's, :mod:`.gantry_scenario`, and a
transfer-function plant's, :mod:`.loop_scenario`) share: the input disturbance (its table and
what it is read into), the task read from its keys, the description and seed keys, and how a
reader states a broken rule.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from ..rig.task import TaskSpec
from .schema import Field, Items, Number, SchemaError, String, Table, Tagged, Whole, one_kind, show

__all__ = [
    "DESCRIPTION",
    "DISTURBANCE",
    "MAX_CYCLE_SAMPLES",
    "MIN_PERIOD_S",
    "SEED",
    "Disturbance",
    "disturbance_from",
    "fail",
    "task_from",
]

MAX_CYCLE_SAMPLES = 100_000  # samples per cycle of the task
MIN_PERIOD_S = 1e-6  # a square wave's period (its half is a divisor: never 0.0)


@dataclass(frozen=True)
class Disturbance:
    """An input disturbance at an axis's drive (V; a transfer-function plant's input unit),
    a function of time (s): ``step`` (``amplitude`` from ``start_s`` on), ``square`` (+-
    ``amplitude``, period ``period_s``) or ``sines`` (a sum of ``amplitudes`` at
    ``frequencies_hz`` and ``phases_deg``)."""

    kind: str
    amplitude: float = 0.0
    start_s: float = 0.0
    period_s: float = 1.0
    amplitudes: tuple[float, ...] = ()
    frequencies_hz: tuple[float, ...] = ()
    phases_deg: tuple[float, ...] = ()

    def __call__(self, t: float) -> float:
        if t < self.start_s:
            return 0.0
        if self.kind == "step":
            return self.amplitude
        if self.kind == "square":
            half = ((t - self.start_s) // (self.period_s / 2)) % 2
            return self.amplitude if half == 0 else -self.amplitude
        phases = self.phases_deg or (0.0,) * len(self.amplitudes)
        return sum(
            a * math.sin(2 * math.pi * f * t + math.radians(p))
            for a, f, p in zip(self.amplitudes, self.frequencies_hz, phases, strict=True)
        )


DESCRIPTION = Field(String(), default="")  # a scenario's description
SEED = Field(Whole(minimum=0), default=0)  # a scenario's seed
_START = Field(Number(minimum=0), default=0.0)
_LIST = Items(Number())

DISTURBANCE = Tagged(
    {
        "step": Table(
            {"kind": one_kind("step"), "amplitude": Field(Number(), default=0.0), "start_s": _START}
        ),
        "square": Table(
            {
                "kind": one_kind("square"),
                "amplitude": Field(Number(), default=0.0),
                "period_s": Field(Number(minimum=MIN_PERIOD_S), default=1.0),
                "start_s": _START,
            }
        ),
        "sines": Table(
            {
                "kind": one_kind("sines"),
                "amplitudes": Field(_LIST, default=()),
                "frequencies_hz": Field(_LIST, default=()),
                "phases_deg": Field(_LIST, default=()),
                "start_s": _START,
            }
        ),
    }
)


def fail(key: str, rule: str):
    """Raise the SchemaError of ``key`` (a key path; "" for the document) breaking ``rule``."""
    raise SchemaError(f"{key} {rule}" if key else rule, key)


def disturbance_from(body: dict, where: str) -> Disturbance:
    """The disturbance of the checked :data:`DISTURBANCE` table ``body`` at key path
    ``where``. Raises SchemaError when a ``sines`` table's lists differ in length."""
    if body["kind"] == "sines":
        n = len(body["amplitudes"])
        if len(body["frequencies_hz"]) != n or (
            body["phases_deg"] and len(body["phases_deg"]) != n
        ):
            fail(
                where,
                "must give one entry per sine in amplitudes, frequencies_hz (and phases_deg); "
                f"got {n}, {len(body['frequencies_hz'])} (and {len(body['phases_deg'])})",
            )
    return Disturbance(**body)


def _task_message(message: str) -> str:
    """TaskSpec's "task cycle_period 2.005 s must ..." as "task.cycle_period 2.005 s must ..."."""
    for f in dataclasses.fields(TaskSpec):
        if message.startswith(f"task {f.name} "):
            return f"task.{f.name} {message.removeprefix(f'task {f.name} ')}"
    return f"task: {message}"


def task_from(body: dict, **fields) -> TaskSpec:
    """The task of a scenario's checked ``[task]`` table ``body`` and further ``fields``
    (TaskSpec's). Raises SchemaError naming the key when TaskSpec refuses them, when the
    cycle is not a whole number of control periods, or has more than
    :data:`MAX_CYCLE_SAMPLES`."""
    try:
        task = TaskSpec(**body, **fields)
    except ValueError as exc:
        fail("", _task_message(str(exc)))
    except ArithmeticError:
        task = {f.name: f.default for f in dataclasses.fields(TaskSpec)} | body | fields
        fail(
            "",
            "task cycle_period / control_dt must be a whole number of samples; got "
            f"{show(task['cycle_period'])} s / {show(task['control_dt'])} s",
        )
    if task.samples_per_cycle > MAX_CYCLE_SAMPLES:
        fail(
            "",
            f"task cycle_period / control_dt must be at most {MAX_CYCLE_SAMPLES} samples per "
            f"cycle; got {task.cycle_period} s / {task.control_dt} s = {task.samples_per_cycle}",
        )
    return task
