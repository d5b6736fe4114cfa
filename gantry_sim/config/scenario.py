"""Scenario files (TOML): what a `gantry-sim run` simulates.

A scenario names the run's length, noise, task and, per axis, the controller kind and an
optional input disturbance (volts at the drive), and may schedule controller switches.
Built-in scenarios ship in ``gantry_sim/config/scenarios`` and run by name. The file is read
with the configuration schema (:mod:`.schema`): every error names the file, the key path and
the rule; an unknown table or key is an error, and no value is coerced.

    [scenario]   description, cycles | duration_s, seed
    [noise]      std (m)
    [task]       any field of gantry_sim.rig.task.TaskSpec
    [axes.x]     controller (a kind of gantry_sim.design.kinds, or a plug-in: an import
                 path "package.module:factory" or an installed plug-in's name), model
                 ("identified" or "reference": what the controller is designed from),
                 harmonics, params = {...} (options of the kind: kp, ki, kd for pid; gain,
                 lead, period for plugin-rc; a plug-in's own, scalars and lists),
                 disturbance = {kind = "step" | "square" | "sines", ...}
    [[switch]]   axis, at_s, controller
    [payload]    mass_kg, at_s: mass added to the gripper, unbalanced
    [rig]        ideal = true: no friction, ripple or encoder resolution on any axis (the
                 models' linear plant within the drives' force limit and DAC, which stay);
                 otherwise the rig's (models/README.md);
                 drive = "servo" (default: gantry-servo.xml, force-limited PI velocity
                 loops, 16-bit DAC, I2t fold-back; [noise] std defaults to 0, the encoder's
                 count alone) or "ideal-damper" (gantry.xml's earlier velocity servos,
                 unlimited; [noise] std defaults to 10 um)
    [axes.x.rig] coulomb_n, viscous_ns_per_m, stribeck_n, stribeck_velocity_m_s, ripple_n,
                 ripple_pitch_m, encoder_resolution_m: the axis's own, over [rig]'s
    [belt]       kind = "constant" | "step" | "ramp" | "wobble", change, at_s, duration_s,
                 period_s, encoder_resolution_m (gantry_sim.rig.belt.BeltProfile; its
                 nominal speed is task.conveyor_speed)

A transfer-function scenario (``scenario.plant = "transfer-function"``) has ``steps``,
``axis``, ``cycle_samples``, ``output_unit`` and ``input_unit`` (the plant's units, for the
summary; "plant units" when not given) under ``[scenario]``, a ``[plant]`` table (shared
with model files, :mod:`.shared`), ``[controller]`` (kind, lower, upper, internal_model,
design),
``[reference]`` and ``[disturbance]``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

from controllers.feedforward import FEEDFORWARD_KINDS

from ..design.kinds import (
    DEFAULT_HARMONICS,
    KINDS,
    MAX_BELT_HARMONICS,
    MODEL_KINDS,
    MODELS,
    PERIOD_MODES,
    SAMPLES_PER_CYCLE,
    check_kind,
    is_builtin,
    kind_options,
)
from ..design.names import plugin_rule
from ..rig.axis_rig import IDEAL, RIG_FIELDS, drive_rig
from ..rig.belt import BELT_KEYS, BELT_KINDS, SPEED_WINDOW_S, BeltProfile
from ..rig.effects import SERVO_NOISE_STD, default_noise_std
from ..rig.mjcf import AXES
from ..rig.servo import DEFAULT_DRIVE, DRIVE_KINDS
from ..rig.task import TaskSpec, duration_samples
from .builtin import SCENARIO_DIR, builtin_names, resolve
from .schema import (
    Bool,
    Choice,
    Depends,
    Field,
    Items,
    Number,
    OneOf,
    Options,
    SchemaError,
    Spec,
    String,
    Table,
    Tables,
    Tagged,
    Whole,
    key_path,
    one_kind,
    read_document,
    show,
)
from .shared import DESIGN, INTERNAL_MODEL, PLANT, internal_model_from, plant_from, weights_from

__all__ = [
    "BUILTIN_SCENARIOS",
    "GANTRY_SCENARIO",
    "MAX_CYCLE_SAMPLES",
    "MAX_LOOP_STEPS",
    "MAX_RUN_SAMPLES",
    "TRANSFER_FUNCTION_SCENARIO",
    "LoopScenario",
    "Scenario",
    "ScenarioError",
    "cycles_problem",
    "load_scenario",
    "scenario_from_document",
]

BUILTIN_SCENARIOS = builtin_names(SCENARIO_DIR)
# A gantry run's length, control periods: 10^8 is 11.6 days of the rig at 100 Hz (a run
# streams to disk, about 300 bytes a sample, and holds one cycle in memory).
MAX_RUN_SAMPLES = 100_000_000
# A transfer-function run's length, samples (it is simulated in memory).
MAX_LOOP_STEPS = 1_000_000
MAX_CYCLE_SAMPLES = 100_000  # samples per cycle of the task
# The gantry controllers' internal model holds harmonics h of their 200-sample cycle with
# 2 h < 200 (gantry_sim.design.kinds.default_internal_model).
MAX_AXIS_HARMONICS = (SAMPLES_PER_CYCLE - 1) // 2
MAX_OPTION = 1_000_000  # a kind's whole-number options (samples of a period, of a lead)
MIN_PERIOD_S = 1e-6  # a square wave's period (its half is a divisor: never 0.0)


class ScenarioError(ValueError):
    """A scenario file breaks a rule; the message names the file and the key."""


@dataclass(frozen=True)
class Disturbance:
    """An input disturbance in volts at an axis's drive, a function of time."""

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


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str = ""
    cycles: int | None = 30
    duration_s: float | None = None
    seed: int = 0
    noise_std: float = SERVO_NOISE_STD  # the default drives' (the encoder's count alone)
    task: TaskSpec = field(default_factory=TaskSpec)
    controllers: dict = field(default_factory=lambda: dict.fromkeys(AXES, "nmss"))
    harmonics: dict = field(default_factory=dict)
    models: dict = field(default_factory=dict)  # axis -> "identified" | "reference"
    params: dict = field(default_factory=dict)  # axis -> options of the controller kind
    disturbances: dict = field(default_factory=dict)
    switches: tuple[tuple[str, float, str], ...] = ()
    payload: tuple[float, float] | None = None  # (time s, mass kg) added to the gripper
    rig: dict = field(default_factory=lambda: dict(drive_rig(DEFAULT_DRIVE)))  # axis -> AxisRig
    belt: BeltProfile = field(default_factory=BeltProfile)
    drive: str = DEFAULT_DRIVE  # "servo" (gantry-servo.xml) or "ideal-damper" (gantry.xml)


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


# --- The schema ------------------------------------------------------------------------------

_PLANT_KINDS = ("gantry", "transfer-function")
_DESCRIPTION = Field(String(), default="")
_SEED = Field(Whole(minimum=0), default=0)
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

_HARMONICS = Whole(minimum=1, maximum=MAX_AXIS_HARMONICS)


@dataclass(frozen=True)
class _Kind(Spec):
    """A gantry controller kind: a built-in one, an import path ``package.module:factory``
    (imported when the run is planned), or a kind an installed package registers under the
    entry-point group ``gantry_sim.controllers``."""

    noun = "a controller kind"

    def check(self, value, path):
        where = key_path(path)
        if not isinstance(value, str):
            raise SchemaError(
                f"{where} must be one of {', '.join(KINDS)}; got {show(value)} ({plugin_rule()})",
                where,
            )
        try:
            return check_kind(value)
        except ValueError:
            raise SchemaError(
                f"{where} must be one of {', '.join(KINDS)}; got {show(value)} ({plugin_rule()})",
                where,
            ) from None


_PLUGIN_PARAMS = Options()


def _params(kind: str) -> Spec:
    """The options a controller kind takes (gantry_sim.design.kinds.kind_options); a
    plug-in's are its factory's, read as a table of scalars and lists."""
    if not is_builtin(kind):
        return _PLUGIN_PARAMS
    return _builtin_params(kind)


@functools.cache
def _builtin_params(kind: str) -> Table:
    known, integers = kind_options(kind)
    return Table(
        {
            name: Field(
                Choice(PERIOD_MODES)
                if kind == "nmss" and name == "period"
                else Choice(FEEDFORWARD_KINDS)
                if name == "feedforward"
                else _HARMONICS
                if name == "harmonics"
                else Whole(minimum=0, maximum=MAX_OPTION)
                if name in integers
                else Number()
            )
            for name in sorted(known)
        }
    )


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
        "controller": Field(_Kind(), default="nmss"),
        "rig": Field(_RIG),
        "model": Field(Choice(MODELS)),
        "harmonics": Field(_HARMONICS),
        "params": Field(Depends("controller", _params)),
        "disturbance": Field(DISTURBANCE),
    }
)

GANTRY_SCENARIO = Table(
    {
        "scenario": Field(
            Table(
                {
                    "description": _DESCRIPTION,
                    "plant": Field(Choice(("gantry",)), default="gantry"),
                    "cycles": Field(Whole(minimum=1, maximum=MAX_RUN_SAMPLES)),
                    "duration_s": Field(Number(minimum=0, exclusive=True)),
                    "seed": _SEED,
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
                        "controller": Field(_Kind(), required=True),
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
                    "description": _DESCRIPTION,
                    "plant": Field(Choice(("transfer-function",)), required=True),
                    "steps": Field(Whole(minimum=1, maximum=MAX_LOOP_STEPS), required=True),
                    "output_unit": Field(_UNIT),
                    "input_unit": Field(_UNIT),
                    "seed": _SEED,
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
                    "kind": Field(Choice(MODEL_KINDS), default="nmss"),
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


# --- Reading ---------------------------------------------------------------------------------


def _fail(key: str, rule: str):
    raise SchemaError(f"{key} {rule}" if key else rule, key)


def _disturbance(body: dict, where: str) -> Disturbance:
    if body["kind"] == "sines":
        n = len(body["amplitudes"])
        if len(body["frequencies_hz"]) != n or (
            body["phases_deg"] and len(body["phases_deg"]) != n
        ):
            _fail(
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


def _task(body: dict, **fields) -> TaskSpec:
    try:
        task = TaskSpec(**body, **fields)
    except ValueError as exc:
        _fail("", _task_message(str(exc)))
    except ArithmeticError:
        task = {f.name: f.default for f in dataclasses.fields(TaskSpec)} | body | fields
        _fail(
            "",
            "task cycle_period / control_dt must be a whole number of samples; got "
            f"{show(task['cycle_period'])} s / {show(task['control_dt'])} s",
        )
    if task.samples_per_cycle > MAX_CYCLE_SAMPLES:
        _fail(
            "",
            f"task cycle_period / control_dt must be at most {MAX_CYCLE_SAMPLES} samples per "
            f"cycle; got {task.cycle_period} s / {task.control_dt} s = {task.samples_per_cycle}",
        )
    return task


def load_scenario(name_or_path: str | Path) -> Scenario | LoopScenario:
    """A built-in scenario by name, or a scenario file; every error names the file and key."""
    path = resolve(name_or_path, SCENARIO_DIR, "scenario", ScenarioError)
    try:
        data = read_document(path, "scenario")
        sc = data.get("scenario")
        plant = sc.get("plant", "gantry") if isinstance(sc, dict) else "gantry"
        Choice(_PLANT_KINDS).check(plant, ("scenario", "plant"))
        if plant == "transfer-function":
            return _loop(path, TRANSFER_FUNCTION_SCENARIO.check(data, ()))
        return _gantry(path, GANTRY_SCENARIO.check(data, ()), data)
    except SchemaError as exc:
        raise ScenarioError(f"{path}: {exc}") from None


def scenario_from_document(document: dict, name: str) -> Scenario:
    """The gantry scenario ``name`` from a parsed TOML ``document`` (a scenario file's
    contents, changed by a sweep): the same schema and rules as :func:`load_scenario`.
    Raises SchemaError naming the key path and the rule (the caller names the source)."""
    return _gantry(Path(f"{name}.toml"), GANTRY_SCENARIO.check(document, ()), document)


def _check_belt_period(axis, kind, params, harmonics, task, belt) -> None:
    """An NMSS following the belt (``period = "belt"``, its default under a varying belt):
    its harmonics must stay below Nyquist at the belt's fastest, and few enough that a
    re-design at each new period stays cheap."""
    if kind != "nmss" or params.get("period", "belt" if belt.varies else "fixed") != "belt":
        return
    h = params.get("harmonics", harmonics.get(axis, DEFAULT_HARMONICS))
    where = f"axes.{axis}.harmonics" if axis in harmonics else f"axes.{axis}"
    if h > MAX_BELT_HARMONICS:
        _fail(
            where,
            f"must be at most {MAX_BELT_HARMONICS} for an NMSS following the belt (it is "
            "re-designed at each new period: 0.08 s a design at 10 and 20 harmonics, 1.2 s at "
            f"30, 10 s at 40); got {h} harmonics",
        )
    shortest = task.part_spacing / (belt.fastest * task.control_dt)
    if not shortest * (1 - 1e-3) > 2 * h:  # the period grid rounds by up to 0.05 %
        _fail(
            where,
            f"must stay below half the cycle's samples for an NMSS following the belt: at "
            f"the belt's fastest, {belt.fastest:.5g} m/s, the cycle has {shortest:.2f} "
            f"samples, and harmonic {h} would be at or past Nyquist (fewer harmonics, or a "
            "slower belt)",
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


def _gantry(path: Path, doc: dict, data: dict | None = None) -> Scenario:
    """The scenario of the checked document ``doc``; ``data`` is the document as read (its
    keys as given, before the defaults), for the rules on which keys go together."""
    sc = doc["scenario"]
    task = _task(doc["task"])
    cycles, duration = sc.get("cycles"), sc.get("duration_s")
    if cycles is None and duration is None:
        cycles = 30
    problem = cycles_problem(cycles, task)
    if problem is not None:
        _fail("scenario.cycles", problem)
    if duration is not None and not (
        1 <= duration_samples(duration, task.control_dt) <= MAX_RUN_SAMPLES
    ):
        _fail(
            "scenario.duration_s",
            f"must be > 0 and at most {MAX_RUN_SAMPLES} control periods ({task.control_dt} s; "
            f"a duration is rounded up to whole periods); got {show(duration)}",
        )
    controllers, harmonics, models, params, disturbances = (
        dict.fromkeys(AXES, "nmss"),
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
            disturbances[axis] = _disturbance(body["disturbance"], f"axes.{axis}.disturbance")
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
        _fail(
            f"belt.{unused[0]}",
            f"is not used by a {kind!r} belt (its keys: "
            f"{', '.join(('kind', *BELT_KEYS[kind], 'encoder_resolution_m'))})",
        )
    if kind != "constant" and "change" not in given:
        _fail(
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
            _fail(f"belt.{key}", f"must be at least {low:g} s ({why}); got {show(value)}")
    try:
        belt = BeltProfile(speed_m_s=task.conveyor_speed, **doc["belt"])
    except ValueError as exc:  # the rules across keys: -1 < change < 1, the encoder's count
        _fail("", str(exc).replace("belt ", "belt.", 1))
    for axis in AXES:
        _check_belt_period(axis, controllers[axis], params.get(axis, {}), harmonics, task, belt)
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


def _loop(path: Path, doc: dict) -> LoopScenario:
    sc, ct, ref = doc["scenario"], doc["controller"], doc["reference"]
    plant = plant_from(doc["plant"])
    model = internal_model_from(ct["internal_model"], "controller.internal_model")
    weights = weights_from(ct["design"], "controller.design")
    lo, hi = ct.get("lower", -math.inf), ct.get("upper", math.inf)
    if not lo < hi:
        _fail("controller.lower", f"must be below controller.upper; got {lo}, {hi}")
    if ref["kind"] == "constant":
        reference = ref["value"]
    else:
        try:
            task = _task({}, control_dt=plant.dt)
        except SchemaError:
            cycle = TaskSpec().cycle_period
            _fail(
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
        disturbance=None if dist is None else _disturbance(dist, "disturbance"),
        cycle_samples=sc.get("cycle_samples"),
        output_unit=sc.get("output_unit"),
        input_unit=sc.get("input_unit"),
    )
