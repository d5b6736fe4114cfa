"""Scenario files (TOML): what a `gantry-sim run` simulates.

A scenario names the run's length, noise, task and, per axis, the controller kind and an
optional input disturbance (volts at the drive), and may schedule controller switches.
Built-in scenarios ship in ``gantry_sim/scenarios`` and run by name. Validation names the
file, the key and the rule; an unknown key is an error.

    [scenario]   description, cycles | duration_s, seed
    [noise]      std (m)
    [task]       any field of gantry_sim.task.TaskSpec
    [axes.x]     controller (a kind of gantry_sim.kinds), model ("identified" or
                 "reference": what the controller is designed from), harmonics,
                 params = {...} (options of the kind: kp, ki, kd for pid; gain, lead,
                 period for plugin-rc),
                 disturbance = {kind = "step" | "square" | "sines", ...}
    [[switch]]   axis, at_s, controller
    [payload]    mass_kg, at_s: mass added to the gripper, unbalanced
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from ..design.kinds import KINDS, MODEL_KINDS, MODELS
from ..rig.mjcf import AXES
from ..rig.task import TaskSpec
from .builtin import SCENARIO_DIR, builtin_names, resolve

__all__ = [
    "BUILTIN_SCENARIOS",
    "LoopScenario",
    "Scenario",
    "ScenarioError",
    "load_scenario",
]

BUILTIN_SCENARIOS = builtin_names(SCENARIO_DIR)
_TABLES = {"scenario", "noise", "task", "axes", "switch", "payload"}
_TF_TABLES = {"scenario", "noise", "plant", "controller", "reference", "disturbance"}
_SCENARIO_KEYS = {"description", "cycles", "duration_s", "seed", "plant"}
_TF_SCENARIO_KEYS = {"description", "steps", "seed", "plant", "axis", "cycle_samples"}
_AXIS_KEYS = {"controller", "harmonics", "disturbance", "model", "params"}
_DISTURBANCE_KEYS = {
    "step": {"kind", "amplitude", "start_s"},
    "square": {"kind", "amplitude", "period_s", "start_s"},
    "sines": {"kind", "amplitudes", "frequencies_hz", "phases_deg", "start_s"},
}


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
    noise_std: float = 10e-6
    task: TaskSpec = field(default_factory=TaskSpec)
    controllers: dict = field(default_factory=lambda: dict.fromkeys(AXES, "nmss"))
    harmonics: dict = field(default_factory=dict)
    models: dict = field(default_factory=dict)  # axis -> "identified" | "reference"
    params: dict = field(default_factory=dict)  # axis -> options of the controller kind
    disturbances: dict = field(default_factory=dict)
    switches: tuple[tuple[str, float, str], ...] = ()
    payload: tuple[float, float] | None = None  # (time s, mass kg) added to the gripper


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


def _fail(path, msg):
    raise ScenarioError(f"{path}: {msg}")


def _num(path, key, v, *, integer=False, positive=False, nonneg=False):
    if (
        isinstance(v, bool)
        or not isinstance(v, (int, float))
        or (integer and not isinstance(v, int))
    ):
        _fail(path, f"{key} must be {'a whole number' if integer else 'a number'}; got {v!r}")
    if not math.isfinite(v) or (positive and v <= 0) or (nonneg and v < 0):
        rule = "positive" if positive else ">= 0" if nonneg else "finite"
        _fail(path, f"{key} must be {rule}; got {v}")
    return v


def _unknown(path, where, body, known):
    for key in body:
        if key not in known:
            _fail(path, f"unknown key {where}{key}; known: {', '.join(sorted(known))}")


def _disturbance(path, key, body) -> Disturbance:
    if not isinstance(body, dict) or body.get("kind") not in _DISTURBANCE_KEYS:
        _fail(
            path,
            f"{key}.kind must be one of {', '.join(_DISTURBANCE_KEYS)}; got "
            f"{body.get('kind') if isinstance(body, dict) else body!r}",
        )
    kind = body["kind"]
    _unknown(path, f"{key}.", body, _DISTURBANCE_KEYS[kind])
    args = {
        "kind": kind,
        "start_s": _num(path, f"{key}.start_s", body.get("start_s", 0.0), nonneg=True),
    }
    if kind in ("step", "square"):
        args["amplitude"] = _num(path, f"{key}.amplitude", body.get("amplitude", 0.0))
    if kind == "square":
        args["period_s"] = _num(path, f"{key}.period_s", body.get("period_s", 1.0), positive=True)
    if kind == "sines":
        for name in ("amplitudes", "frequencies_hz", "phases_deg"):
            values = body.get(name, [])
            if not isinstance(values, list):
                _fail(path, f"{key}.{name} must be a list of numbers; got {values!r}")
            args[name] = tuple(_num(path, f"{key}.{name}", v) for v in values)
        if len(args["amplitudes"]) != len(args["frequencies_hz"]) or (
            args["phases_deg"] and len(args["phases_deg"]) != len(args["amplitudes"])
        ):
            _fail(
                path,
                f"{key}: amplitudes, frequencies_hz (and phases_deg) must have one entry per sine",
            )
    return Disturbance(**args)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name, or a scenario file; every error names the file and key."""
    path = resolve(name_or_path, SCENARIO_DIR, "scenario", ScenarioError)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        _fail(path, "no such scenario file")
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        _fail(path, f"cannot be read as TOML: {exc}")
    sc = data.get("scenario", {})
    plant_kind = sc.get("plant", "gantry") if isinstance(sc, dict) else "gantry"
    if plant_kind == "transfer-function":
        return _load_loop(path, data)
    if plant_kind != "gantry":
        _fail(path, f"scenario.plant must be 'gantry' or 'transfer-function'; got {plant_kind!r}")
    _unknown(path, "", data, _TABLES)
    _unknown(path, "scenario.", sc, _SCENARIO_KEYS)
    if "cycles" in sc and "duration_s" in sc:
        _fail(path, "give scenario.cycles or scenario.duration_s, not both")
    cycles = (
        _num(path, "scenario.cycles", sc["cycles"], integer=True, positive=True)
        if "cycles" in sc
        else None
    )
    duration = (
        _num(path, "scenario.duration_s", sc["duration_s"], positive=True)
        if "duration_s" in sc
        else None
    )
    if cycles is None and duration is None:
        cycles = 30
    noise = data.get("noise", {})
    _unknown(path, "noise.", noise, {"std"})
    task_fields = {f.name for f in dataclasses.fields(TaskSpec)}
    task_body = data.get("task", {})
    _unknown(path, "task.", task_body, task_fields)
    try:
        task = TaskSpec(**{k: _num(path, f"task.{k}", v) for k, v in task_body.items()})
    except ValueError as exc:
        _fail(path, str(exc))
    axes_body = data.get("axes", {})
    _unknown(path, "axes.", axes_body, set(AXES))
    controllers, harmonics, disturbances, models = dict.fromkeys(AXES, "nmss"), {}, {}, {}
    params: dict = {}
    for axis, body in axes_body.items():
        _unknown(path, f"axes.{axis}.", body, _AXIS_KEYS)
        kind = body.get("controller", "nmss")
        if kind not in KINDS:
            _fail(path, f"axes.{axis}.controller {kind!r} is unknown; known: {', '.join(KINDS)}")
        controllers[axis] = kind
        if "model" in body:
            if body["model"] not in MODELS:
                _fail(
                    path,
                    f"axes.{axis}.model {body['model']!r} is unknown; known: {', '.join(MODELS)}",
                )
            models[axis] = body["model"]
        if "params" in body:
            if not isinstance(body["params"], dict):
                _fail(path, f"axes.{axis}.params must be a table; got {body['params']!r}")
            params[axis] = {
                k: _num(path, f"axes.{axis}.params.{k}", v) for k, v in body["params"].items()
            }
        if "harmonics" in body:
            harmonics[axis] = _num(
                path, f"axes.{axis}.harmonics", body["harmonics"], integer=True, positive=True
            )
        if "disturbance" in body:
            disturbances[axis] = _disturbance(path, f"axes.{axis}.disturbance", body["disturbance"])
    switches = []
    for i, sw in enumerate(data.get("switch", [])):
        where = f"switch[{i}]"
        _unknown(path, f"{where}.", sw, {"axis", "at_s", "controller"})
        if sw.get("axis") not in AXES:
            _fail(path, f"{where}.axis must be one of {', '.join(AXES)}; got {sw.get('axis')!r}")
        if sw.get("controller") not in KINDS:
            _fail(
                path,
                f"{where}.controller must be one of {', '.join(KINDS)}; got "
                f"{sw.get('controller')!r}",
            )
        switches.append(
            (sw["axis"], _num(path, f"{where}.at_s", sw.get("at_s"), nonneg=True), sw["controller"])
        )
    payload = None
    if "payload" in data:
        pl = data["payload"]
        _unknown(path, "payload.", pl, {"mass_kg", "at_s"})
        payload = (
            _num(path, "payload.at_s", pl.get("at_s", 0.0), nonneg=True),
            _num(path, "payload.mass_kg", pl.get("mass_kg", 0.0), nonneg=True),
        )
    return Scenario(
        name=path.stem,
        description=str(sc.get("description", "")),
        cycles=cycles,
        duration_s=duration,
        seed=_num(path, "scenario.seed", sc.get("seed", 0), integer=True, nonneg=True),
        noise_std=_num(path, "noise.std", noise.get("std", 10e-6), nonneg=True),
        task=task,
        controllers=controllers,
        harmonics=harmonics,
        models=models,
        params=params,
        disturbances=disturbances,
        switches=tuple(switches),
        payload=payload,
    )


def _load_loop(path: Path, data: dict) -> LoopScenario:
    from controllers import ControllersError, DiscretePlant, InternalModel, Weights

    _unknown(path, "", data, _TF_TABLES)
    sc = data["scenario"]
    _unknown(path, "scenario.", sc, _TF_SCENARIO_KEYS)
    pt = data.get("plant")
    if not isinstance(pt, dict):
        _fail(path, "a transfer-function scenario needs a [plant] table with a, b, dt")
    _unknown(path, "plant.", pt, {"a", "b", "dt", "input_delay"})
    ct = data.get("controller", {})
    _unknown(path, "controller.", ct, {"kind", "lower", "upper", "internal_model", "design"})
    kind = ct.get("kind", "nmss")
    if kind not in MODEL_KINDS:
        _fail(
            path,
            f"controller.kind {kind!r} is unknown for a transfer-function plant; known: "
            f"{', '.join(MODEL_KINDS)}",
        )
    im = ct.get("internal_model", {"dc": True})
    _unknown(
        path,
        "controller.internal_model.",
        im,
        {"period", "harmonics", "dc", "frequencies", "realization"},
    )
    ds = ct.get("design", {})
    _unknown(path, "controller.design.", ds, {f.name for f in dataclasses.fields(Weights)})
    try:
        plant = DiscretePlant(
            a=pt.get("a", []),
            b=pt.get("b", []),
            dt=pt.get("dt", 0.0),
            input_delay=pt.get("input_delay", 0),
        )
        model = InternalModel(
            period=im.get("period"),
            harmonics=tuple(im.get("harmonics", ())),
            dc=im.get("dc", True),
            frequencies=tuple(im.get("frequencies", ())),
            realization=im.get("realization", "companion"),
        )
        weights = Weights(**{k: _num(path, f"controller.design.{k}", v) for k, v in ds.items()})
    except (ControllersError, TypeError) as exc:
        _fail(path, str(exc))
    lo = _num(path, "controller.lower", ct.get("lower", -math.inf)) if "lower" in ct else -math.inf
    hi = _num(path, "controller.upper", ct.get("upper", math.inf)) if "upper" in ct else math.inf
    if not lo < hi:
        _fail(path, f"controller.lower must be below controller.upper; got {lo}, {hi}")
    ref = data.get("reference", {"kind": "constant", "value": 0.0})
    rkind = ref.get("kind")
    if rkind == "constant":
        _unknown(path, "reference.", ref, {"kind", "value"})
        reference = float(_num(path, "reference.value", ref.get("value", 0.0)))
    elif rkind == "task":
        _unknown(path, "reference.", ref, {"kind", "axis", "scale"})
        if ref.get("axis") not in AXES:
            _fail(path, f"reference.axis must be one of {', '.join(AXES)}; got {ref.get('axis')!r}")
        scale = _num(path, "reference.scale", ref.get("scale", 1.0))
        reference = TaskSpec(control_dt=plant.dt).references()[ref["axis"]] * scale
    else:
        _fail(path, f"reference.kind must be 'constant' or 'task'; got {rkind!r}")
    dist = _disturbance(path, "disturbance", data["disturbance"]) if "disturbance" in data else None
    noise = data.get("noise", {})
    _unknown(path, "noise.", noise, {"std"})
    cycle = sc.get("cycle_samples")
    return LoopScenario(
        name=path.stem,
        description=str(sc.get("description", "")),
        steps=_num(path, "scenario.steps", sc.get("steps", 0), integer=True, positive=True),
        seed=_num(path, "scenario.seed", sc.get("seed", 0), integer=True, nonneg=True),
        noise_std=_num(path, "noise.std", noise.get("std", 0.0), nonneg=True),
        axis=str(sc.get("axis", "plant")),
        plant=plant,
        kind=kind,
        internal_model=model,
        weights=weights,
        limits=(lo, hi),
        reference=reference,
        disturbance=dist,
        cycle_samples=_num(path, "scenario.cycle_samples", cycle, integer=True, positive=True)
        if cycle is not None
        else None,
    )
