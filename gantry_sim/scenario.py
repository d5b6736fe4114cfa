"""Scenario files (TOML): what a `gantry-sim run` simulates.

A scenario names the run's length, noise, task and, per axis, the controller kind and an
optional input disturbance (volts at the drive), and may schedule controller switches.
Built-in scenarios ship in ``gantry_sim/scenarios`` and run by name. Validation names the
file, the key and the rule; an unknown key is an error.

    [scenario]   description, cycles | duration_s, seed
    [noise]      std (m)
    [task]       any field of gantry_sim.task.TaskSpec
    [axes.x]     controller (a kind of gantry_sim.kinds), harmonics,
                 disturbance = {kind = "step" | "square" | "sines", ...}
    [[switch]]   axis, at_s, controller
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .kinds import KINDS
from .physics import AXES
from .task import TaskSpec

__all__ = ["BUILTIN_SCENARIOS", "Scenario", "ScenarioError", "load_scenario"]

SCENARIO_DIR = Path(__file__).with_name("scenarios")
BUILTIN_SCENARIOS = tuple(sorted(p.stem for p in SCENARIO_DIR.glob("*.toml")))
_TABLES = {"scenario", "noise", "task", "axes", "switch"}
_SCENARIO_KEYS = {"description", "cycles", "duration_s", "seed"}
_AXIS_KEYS = {"controller", "harmonics", "disturbance"}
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
    disturbances: dict = field(default_factory=dict)
    switches: tuple[tuple[str, float, str], ...] = ()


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
    path = Path(name_or_path)
    if path.suffix == "" and not path.exists():
        if str(name_or_path) not in BUILTIN_SCENARIOS:
            raise ScenarioError(
                f"{name_or_path}: no such scenario file or built-in scenario; built-in: "
                f"{', '.join(BUILTIN_SCENARIOS)}"
            )
        path = SCENARIO_DIR / f"{name_or_path}.toml"
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        _fail(path, "no such scenario file")
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        _fail(path, f"cannot be read as TOML: {exc}")
    _unknown(path, "", data, _TABLES)
    sc = data.get("scenario", {})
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
    controllers, harmonics, disturbances = dict.fromkeys(AXES, "nmss"), {}, {}
    for axis, body in axes_body.items():
        _unknown(path, f"axes.{axis}.", body, _AXIS_KEYS)
        kind = body.get("controller", "nmss")
        if kind not in KINDS:
            _fail(path, f"axes.{axis}.controller {kind!r} is unknown; known: {', '.join(KINDS)}")
        controllers[axis] = kind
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
        disturbances=disturbances,
        switches=tuple(switches),
    )
