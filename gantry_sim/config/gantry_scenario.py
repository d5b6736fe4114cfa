"""Gantry scenario files: their schema (:data:`GANTRY_SCENARIO`), what they are read into
(:class:`Scenario`) and the reader's rules across keys (:func:`gantry_from`). The controller
rule is :mod:`.controller_rule`'s; the disturbance, the task and the reader's errors are
shared with transfer-function scenarios (:mod:`.scenario_parts`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from ..design.catalogue import DEFAULT_KIND, MODELS
from ..rig.axis_rig import IDEAL, RIG_FIELDS, drive_rig
from ..rig.belt import BELT_KEYS, BELT_KINDS, SPEED_WINDOW_S, BeltProfile
from ..rig.effects import SERVO_NOISE_STD, default_noise_std
from ..rig.mjcf import AXES
from ..rig.servo import DEFAULT_DRIVE, DRIVE_KINDS
from ..rig.task import TaskSpec, duration_samples
from .controller_rule import AXIS_HARMONICS, ControllerKindSpec, check_belt_period, kind_params
from .scenario_parts import DESCRIPTION, DISTURBANCE, SEED, disturbance_from, fail, task_from
from .schema import Bool, Choice, Depends, Field, Number, OneOf, Table, Tables, Whole, show

__all__ = [
    "GANTRY_SCENARIO",
    "MAX_RUN_SAMPLES",
    "Scenario",
    "cycles_problem",
    "gantry_from",
]

# A gantry run's length, control periods: 10^8 is 11.6 days of the rig at 100 Hz (a run
# streams to disk, about 300 bytes a sample, and holds one cycle in memory).
MAX_RUN_SAMPLES = 100_000_000
DEFAULT_CYCLES = 30  # a run's length when the scenario gives neither cycles nor duration_s


@dataclass(frozen=True)
class Scenario:
    """A gantry scenario as read: the run's length (``cycles`` of the task, or
    ``duration_s``), the noise's seed and standard deviation (m), the task, per axis (dicts
    keyed by axis, holding only the axes the file sets but ``controllers`` and ``rig``) the
    controller kind, its internal model's harmonics, its design model, its options and an
    input disturbance, the controller switches ``(axis, at_s, kind)``, a payload ``(at_s,
    mass_kg)``, each axis's rig effects, the belt and the drives."""

    name: str
    description: str = ""
    cycles: int | None = DEFAULT_CYCLES
    duration_s: float | None = None
    seed: int = 0
    noise_std: float = SERVO_NOISE_STD  # the default drives' (the encoder's count alone)
    task: TaskSpec = field(default_factory=TaskSpec)
    controllers: dict = field(default_factory=lambda: dict.fromkeys(AXES, DEFAULT_KIND))
    harmonics: dict = field(default_factory=dict)
    models: dict = field(default_factory=dict)  # axis -> one of the design models, MODELS
    params: dict = field(default_factory=dict)  # axis -> options of the controller kind
    disturbances: dict = field(default_factory=dict)
    switches: tuple[tuple[str, float, str], ...] = ()
    payload: tuple[float, float] | None = None  # (time s, mass kg) added to the gripper
    rig: dict = field(default_factory=lambda: dict(drive_rig(DEFAULT_DRIVE)))  # axis -> AxisRig
    belt: BeltProfile = field(default_factory=BeltProfile)
    drive: str = DEFAULT_DRIVE  # "servo" (gantry-servo.xml) or "ideal-damper" (gantry.xml)


_RIG = Table(
    {
        name: Field(
            Number(minimum=0, exclusive=name in ("stribeck_velocity_m_s", "ripple_pitch_m"))
        )
        for name in RIG_FIELDS
    }
)
_BELT = Table(
    {
        "kind": Field(Choice(BELT_KINDS), default="constant"),
        "change": Field(Number(), default=0.0),  # -1 < change < 1: BeltProfile's rule
        "at_s": Field(Number(minimum=0), default=0.0),
        "duration_s": Field(Number(minimum=0, exclusive=True), default=1.0),
        "period_s": Field(Number(minimum=0, exclusive=True), default=30.0),
        "encoder_resolution_m": Field(Number(minimum=0), default=BeltProfile.encoder_resolution_m),
    }
)

_AXIS = Table(
    {
        "controller": Field(ControllerKindSpec(), default=DEFAULT_KIND),
        "rig": Field(_RIG),
        "model": Field(Choice(MODELS)),
        "harmonics": Field(AXIS_HARMONICS),
        "params": Field(Depends("controller", kind_params)),
        "disturbance": Field(DISTURBANCE),
    }
)

GANTRY_SCENARIO = Table(
    {
        "scenario": Field(
            Table(
                {
                    "description": DESCRIPTION,
                    "plant": Field(Choice(("gantry",)), default="gantry"),
                    "cycles": Field(Whole(minimum=1, maximum=MAX_RUN_SAMPLES)),
                    "duration_s": Field(Number(minimum=0, exclusive=True)),
                    "seed": SEED,
                },
                one_of=(OneOf((("cycles",), ("duration_s",))),),
            ),
            default={},
        ),
        "noise": Field(
            Table({"std": Field(Number(minimum=0), default=SERVO_NOISE_STD)}), default={}
        ),
        "task": Field(
            Table({f.name: Field(Number()) for f in dataclasses.fields(TaskSpec)}), default={}
        ),
        "axes": Field(Table({axis: Field(_AXIS) for axis in AXES}), default={}),
        "switch": Field(
            Tables(
                Table(
                    {
                        "axis": Field(Choice(AXES), required=True),
                        "at_s": Field(Number(minimum=0), required=True),
                        "controller": Field(ControllerKindSpec(), required=True),
                    }
                )
            ),
            default=(),
        ),
        "payload": Field(
            Table(
                {
                    "mass_kg": Field(Number(minimum=0), default=0.0),
                    "at_s": Field(Number(minimum=0), default=0.0),
                }
            )
        ),
        "rig": Field(
            Table(
                {
                    "ideal": Field(Bool(), default=False),
                    "drive": Field(Choice(DRIVE_KINDS), default=DEFAULT_DRIVE),
                }
            ),
            default={},
        ),
        "belt": Field(_BELT, default={}),
    }
)


def cycles_problem(cycles: int | None, task: TaskSpec) -> str | None:
    """What is wrong with a run of ``cycles`` cycles of ``task`` (None: nothing, or no cycles
    given): more than :data:`MAX_RUN_SAMPLES` control periods in all."""
    n = task.samples_per_cycle
    if cycles is None or cycles * n <= MAX_RUN_SAMPLES:
        return None
    return (
        f"must be at most {MAX_RUN_SAMPLES // n} (a run of at most {MAX_RUN_SAMPLES} samples "
        f"of {n} a cycle); got {cycles}"
    )


def gantry_from(path: Path, doc: dict, data: dict | None = None) -> Scenario:
    """The gantry scenario of the checked document ``doc`` (of :data:`GANTRY_SCENARIO`),
    named after ``path``; ``data`` is the document as read (its keys as given, before the
    defaults), for the rules on which keys go together. Raises SchemaError naming the key
    for a rule across keys: the run's length, the belt's keys for its kind, an NMSS
    following the belt (:func:`~.controller_rule.check_belt_period`)."""
    sc = doc["scenario"]
    task = task_from(doc["task"])
    cycles, duration = sc.get("cycles"), sc.get("duration_s")
    if cycles is None and duration is None:
        cycles = DEFAULT_CYCLES
    problem = cycles_problem(cycles, task)
    if problem is not None:
        fail("scenario.cycles", problem)
    if duration is not None and not (
        1 <= duration_samples(duration, task.control_dt) <= MAX_RUN_SAMPLES
    ):
        fail(
            "scenario.duration_s",
            f"must be > 0 and at most {MAX_RUN_SAMPLES} control periods ({task.control_dt} s; "
            f"a duration is rounded up to whole periods); got {show(duration)}",
        )
    controllers, harmonics, models, params, disturbances = (
        dict.fromkeys(AXES, DEFAULT_KIND),
        {},
        {},
        {},
        {},
    )
    for axis, body in doc["axes"].items():
        controllers[axis] = body["controller"]
        if "model" in body:
            models[axis] = body["model"]
        if "harmonics" in body:
            harmonics[axis] = body["harmonics"]
        if "params" in body:
            params[axis] = body["params"]
        if "disturbance" in body:
            disturbances[axis] = disturbance_from(body["disturbance"], f"axes.{axis}.disturbance")
    payload = doc.get("payload")
    drive = doc["rig"]["drive"]
    base = IDEAL if doc["rig"]["ideal"] else drive_rig(drive)
    noise_std = doc["noise"]["std"]
    if "std" not in (data or {}).get("noise", {}):
        noise_std = default_noise_std(drive)  # the drives' own sensors
    rig = dict(base)
    for axis, body in doc["axes"].items():
        if "rig" in body:
            rig[axis] = dataclasses.replace(base[axis], **body["rig"])
    given = set((data or {}).get("belt", {})) - {"kind", "encoder_resolution_m"}
    kind = doc["belt"]["kind"]
    unused = sorted(given - set(BELT_KEYS[kind]))
    if unused:
        fail(
            f"belt.{unused[0]}",
            f"is not used by a {kind!r} belt (its keys: "
            f"{', '.join(('kind', *BELT_KEYS[kind], 'encoder_resolution_m'))})",
        )
    if kind != "constant" and "change" not in given:
        fail(
            "belt.change",
            f"is required by a {kind!r} belt (without it the belt runs constant; its keys: "
            f"{', '.join(BELT_KEYS[kind])})",
        )
    shortest = {"wobble": ("period_s", 2 * SPEED_WINDOW_S), "ramp": ("duration_s", task.control_dt)}
    if kind in shortest:
        key, low = shortest[kind]
        value = doc["belt"].get(key)
        if isinstance(value, (int, float)) and value < low:
            why = (
                f"twice the {SPEED_WINDOW_S} s over which the belt's speed is measured"
                if kind == "wobble"
                else "one control period"
            )
            fail(f"belt.{key}", f"must be at least {low:g} s ({why}); got {show(value)}")
    try:
        belt = BeltProfile(speed_m_s=task.conveyor_speed, **doc["belt"])
    except ValueError as exc:  # the rules across keys: -1 < change < 1, the encoder's count
        fail("", str(exc).replace("belt ", "belt.", 1))
    for axis in AXES:
        check_belt_period(axis, controllers[axis], params.get(axis, {}), harmonics, task, belt)
    return Scenario(
        name=path.stem,
        description=sc["description"],
        cycles=cycles,
        duration_s=duration,
        seed=sc["seed"],
        noise_std=noise_std,
        task=task,
        controllers=controllers,
        harmonics=harmonics,
        models=models,
        params=params,
        disturbances=disturbances,
        switches=tuple((s["axis"], s["at_s"], s["controller"]) for s in doc["switch"]),
        payload=None if payload is None else (payload["at_s"], payload["mass_kg"]),
        rig=rig,
        belt=belt,
        drive=drive,
    )
