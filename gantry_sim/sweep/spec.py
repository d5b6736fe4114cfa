"""A sweep's spec file: the scenario, the grid of scenario settings, the Monte Carlo rigs,
read with the project's schema (:mod:`gantry_sim.config.schema`), and the cases it makes.

```toml
[sweep]
scenario = "pick-and-place"        # built-in name or scenario file
cycles = 10                        # optional: overrides the scenario's
seed = 0                           # the sweep's seed (default 0)
design = "nominal"                 # or "reidentified": identify each perturbed rig first
[grid]                             # cartesian product; keys are scenario key paths
"axes.x.controller" = ["nmss", "minimal", "pid", "plugin-rc"]
"axes.x.harmonics" = [5, 10]
[monte_carlo]                      # random rigs for each grid point
samples = 50
[monte_carlo.parameters]
"x.drive_gain" = { distribution = "uniform", low = 0.8, high = 1.2, relative = true }
```

Everything is checked before any case runs: the spec's keys and values (never coerced), each
grid value and every grid point as a scenario (the scenario schema and loader, the run's
plan), the parameters, their distributions and bounds (their extreme draws, times each nominal
value when relative, finite numbers in the parameter's domain, and set on the compiled model,
which must take them; a belt the task can pick from; the servo drives' own parameters,
``x.velocity_kv``, ``x.velocity_ki``, ``x.peak_force``, ``x.continuous_force``, only in a
scenario on the servo drives). Every error names the file, the key path and the rule
(:class:`SweepError`).

Cases: grid points in the order of the cartesian product (the first grid key varies
slowest), each with ``samples`` Monte Carlo samples; case ``i`` is sample ``i % samples`` of
point ``i // samples``. Its random numbers come from
``numpy.random.SeedSequence(seed).spawn(cases)[i]``: first its run's seed (the sensor noise),
then one draw per parameter in the spec's order. A case's results depend on nothing else.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.special import ndtr, ndtri

from ..config.builtin import SCENARIO_DIR, resolve
from ..config.scenario import (
    GANTRY_SCENARIO,
    Scenario,
    cycles_problem,
    scenario_from_document,
)
from ..config.schema import (
    Bool,
    Choice,
    Field,
    Items,
    Number,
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
from ..drives import DEFAULT_DRIVE, drive_kind
from ..rig.mjcf import AXES, drive_scene
from ..rig.physics import GantryPhysics

__all__ = [
    "DESIGNS",
    "MAX_CASES",
    "PARAMETERS",
    "PHYSICS_PARAMETERS",
    "SERVO_PARAMETERS",
    "Case",
    "Distribution",
    "Parameter",
    "SweepError",
    "SweepSpec",
    "load_sweep",
]

MAX_CASES = 100_000  # the parent holds every row for the statistics
TAIL = 1e-9  # the extreme draws checked of an unbounded distribution: these quantiles
TAIL_Z = float(-ndtri(TAIL))  # 5.998 standard deviations
DESIGNS = ("nominal", "reidentified")


class SweepError(ValueError):
    """A sweep spec breaks a rule; the message names the file, the key path and the rule."""


# --- The perturbable parameters ---------------------------------------------------------------


@dataclass(frozen=True)
class Parameter:
    """A plant parameter a Monte Carlo sample draws.

    ``factor``: a scale factor of several values (every moving body, every flexible joint),
    so its distribution must be ``relative = true``; otherwise the value is in ``unit`` (or,
    ``relative = true``, a factor of the nominal value); ``damper_unit``: its unit on the
    ideal-damper drives where that differs (``x.drive_gain``). Values must be ``> minimum``
    (``>=`` unless ``exclusive``). ``scenario_key``: the scenario key path it sets, which a
    grid key may not set too. ``servo_only``: it exists on the servo drives only (a sweep of a
    scenario on the ideal-damper drives that names it is refused).
    """

    name: str
    unit: str
    what: str
    minimum: float = 0.0
    exclusive: bool = True
    factor: bool = False
    scenario_key: str | None = None
    damper_unit: str | None = None
    servo_only: bool = False

    @property
    def domain(self) -> str:
        return f"{'>' if self.exclusive else '>='} {self.minimum:g}"

    def unit_on(self, drive: str) -> str:
        """Its unit on the drives ``drive`` (a scenario's ``[rig] drive``)."""
        if not drive_kind(drive).servo and self.damper_unit is not None:
            return self.damper_unit
        return self.unit

    @property
    def units(self) -> str:
        """Its unit, or its units on the two drives where they differ."""
        if self.damper_unit is None:
            return self.unit
        return f"{self.unit} on the servo drives, {self.damper_unit} on the ideal-damper drives"

    def admits(self, value: float) -> bool:
        return value > self.minimum if self.exclusive else value >= self.minimum


def _parameters() -> dict[str, Parameter]:
    out = {}
    for a in AXES:
        X = a.upper()
        out[f"{a}.drive_gain"] = Parameter(
            f"{a}.drive_gain",
            "(m/s)/V",
            f"the {X} drive's command gain: on the servo drives its velocity constant Kvc (the "
            "command gain of both parts of its PI velocity loop; the loop gains kv, ki "
            "unchanged), on the ideal-damper drives its force per volt kf (its velocity "
            "feedback unchanged: the velocity constant kf/kv scales with it)",
            damper_unit="N/V",
        )
        out[f"{a}.mass"] = Parameter(
            f"{a}.mass",
            "1",
            f"every moving body of the {X} axis (the bodies on its joints; their rotational "
            "inertia with them)",
            factor=True,
        )
        out[f"{a}.stiffness"] = Parameter(
            f"{a}.stiffness", "1", f"every flexible joint of the {X} axis", factor=True
        )
        out[f"{a}.damping"] = Parameter(
            f"{a}.damping",
            "1",
            f"the damping of every flexible joint of the {X} axis",
            exclusive=False,
            factor=True,
        )
        out[f"{a}.friction"] = Parameter(
            f"{a}.friction",
            "1",
            f"the {X} carriage's friction: Coulomb, viscous and Stribeck together",
            exclusive=False,
            factor=True,
        )
        out[f"{a}.ripple"] = Parameter(
            f"{a}.ripple", "1", f"the {X} motor's force ripple", exclusive=False, factor=True
        )
        out[f"{a}.velocity_kv"] = Parameter(
            f"{a}.velocity_kv",
            "N s/m",
            f"the {X} servo drive's velocity loop's proportional gain kv (its velocity "
            "constant Kvc unchanged)",
            servo_only=True,
        )
        out[f"{a}.velocity_ki"] = Parameter(
            f"{a}.velocity_ki",
            "N/m",
            f"the {X} servo drive's velocity loop's integral gain ki (Kvc unchanged; 0: no "
            "integral part)",
            exclusive=False,
            servo_only=True,
        )
        out[f"{a}.peak_force"] = Parameter(
            f"{a}.peak_force",
            "N",
            f"the {X} servo drive's peak force rating, its force limit (at or below the "
            "continuous rating: no fold-back)",
            servo_only=True,
        )
        out[f"{a}.continuous_force"] = Parameter(
            f"{a}.continuous_force",
            "N",
            f"the {X} servo drive's continuous force rating, which its I2t fold-back enforces",
            servo_only=True,
        )
    out["payload.mass_kg"] = Parameter(
        "payload.mass_kg",
        "kg",
        "the payload added to the gripper (at the scenario's payload.at_s, else from the start)",
        exclusive=False,
        scenario_key="payload.mass_kg",
    )
    out["belt.speed"] = Parameter(
        "belt.speed", "m/s", "the conveyor belt's speed (the task's planned speed unchanged)"
    )
    out["noise.std"] = Parameter(
        "noise.std",
        "m",
        "the standard deviation of each position sensor's noise",
        exclusive=False,
        scenario_key="noise.std",
    )
    return out


PARAMETERS: dict[str, Parameter] = _parameters()
# The servo drives' own parameters (gantry_sim.rig.physics.GantryPhysics.SERVO_RIG_PARAMETERS)
SERVO_PARAMETERS = frozenset(name for name, p in PARAMETERS.items() if p.servo_only)
# Those set on the compiled model (GantryPhysics.set_rig_parameter), the rest on the scenario
PHYSICS_PARAMETERS = frozenset(GantryPhysics.RIG_PARAMETERS)


# --- Distributions ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Distribution:
    """How a parameter is drawn: ``uniform`` (low, high), ``normal`` (mean, std, truncated to
    [low, high] when given), ``lognormal`` (median, sigma of the logarithm) or ``choice``
    (values, equally likely). ``relative``: the draw multiplies the nominal value. Each draw
    takes exactly one number from the case's generator."""

    kind: str
    relative: bool = False
    low: float | None = None
    high: float | None = None
    mean: float = 0.0
    std: float = 1.0
    median: float = 1.0
    sigma: float = 0.0
    values: tuple[float, ...] = ()

    def support(self) -> tuple[float, float]:
        if self.kind == "uniform":
            return self.low, self.high
        if self.kind == "normal":
            lo = -math.inf if self.low is None else self.low
            hi = math.inf if self.high is None else self.high
            return lo, hi
        if self.kind == "lognormal":
            return 0.0, math.inf
        return min(self.values), max(self.values)

    def extremes(self) -> tuple[float, float]:
        """The lowest and highest draws to expect: the support's bounds where they are
        finite, else the quantiles :data:`TAIL` and 1 - :data:`TAIL` (a log-normal's, an
        unbounded normal's), computed as the draw computes them (so a log-normal that
        underflows to 0 or overflows to inf there says so)."""
        if self.kind == "lognormal":
            with np.errstate(over="ignore", under="ignore"):
                lo = float(self.median * np.exp(-self.sigma * TAIL_Z))
                hi = float(self.median * np.exp(self.sigma * TAIL_Z))
            return lo, hi
        lo, hi = self.support()
        if self.kind == "normal":
            with np.errstate(over="ignore"):
                if math.isinf(lo):
                    lo = float(np.float64(self.mean) - np.float64(self.std) * TAIL_Z)
                if math.isinf(hi):
                    hi = float(np.float64(self.mean) + np.float64(self.std) * TAIL_Z)
        return lo, hi

    def draw(self, rng: np.random.Generator) -> float:
        if self.kind == "uniform":
            return float(rng.uniform(self.low, self.high))
        if self.kind == "normal":
            lo, hi = self.support()
            a = ndtr((lo - self.mean) / self.std)
            b = ndtr((hi - self.mean) / self.std)
            u = a + (b - a) * rng.random()  # inverse CDF of the truncated normal
            return float(min(max(self.mean + self.std * ndtri(u), lo), hi))
        if self.kind == "lognormal":
            return float(self.median * math.exp(self.sigma * rng.standard_normal()))
        return float(self.values[int(rng.integers(len(self.values)))])


_RELATIVE = Field(Bool(), default=False)
_DISTRIBUTION = Tagged(
    {
        "uniform": Table(
            {
                "distribution": one_kind("uniform"),
                "low": Field(Number(), required=True),
                "high": Field(Number(), required=True),
                "relative": _RELATIVE,
            }
        ),
        "normal": Table(
            {
                "distribution": one_kind("normal"),
                "mean": Field(Number(), required=True),
                "std": Field(Number(minimum=0, exclusive=True), required=True),
                "low": Field(Number()),
                "high": Field(Number()),
                "relative": _RELATIVE,
            }
        ),
        "lognormal": Table(
            {
                "distribution": one_kind("lognormal"),
                "median": Field(Number(minimum=0, exclusive=True), required=True),
                "sigma": Field(Number(minimum=0, exclusive=True), required=True),
                "relative": _RELATIVE,
            }
        ),
        "choice": Table(
            {
                "distribution": one_kind("choice"),
                "values": Field(Items(Number(), min_items=1), required=True),
                "relative": _RELATIVE,
            }
        ),
    },
    tag="distribution",
)


@dataclass(frozen=True)
class _Parameters(Spec):
    """``[monte_carlo.parameters]``: known parameter names, each a distribution table."""

    noun = "a table"

    def check(self, value, path):
        if not isinstance(value, dict):
            raise SchemaError(
                f"{key_path(path)} must be a table; got {show(value)}", key_path(path)
            )
        out = {}
        for name, body in value.items():
            where = (*path, name)
            if name not in PARAMETERS:
                raise SchemaError(
                    f"unknown parameter {key_path(where)}; known: {', '.join(PARAMETERS)}",
                    key_path(where),
                )
            d = _DISTRIBUTION.check(body, where)
            out[name] = _distribution(PARAMETERS[name], d, where)
        return out


def _distribution(p: Parameter, d: dict, where: tuple) -> Distribution:
    kind = d.pop("distribution")
    dist = Distribution(kind=kind, **d)
    w = key_path(where)
    if p.factor and not dist.relative:
        raise SchemaError(
            f"{w} must have relative = true: {p.name} scales {p.what}, so its draws are "
            "factors of the nominal values",
            w,
        )
    if kind in ("uniform", "normal") and dist.low is not None and dist.high is not None:
        if not dist.low < dist.high:
            raise SchemaError(
                f"{w}.low must be below {w}.high (bounds in order); got low = {show(dist.low)}, "
                f"high = {show(dist.high)}",
                f"{w}.low",
            )
    lo, hi = dist.support()
    what = "factor" if dist.relative else f"value ({p.units})"
    if kind != "lognormal" and not p.admits(lo):  # a log-normal draw is always > 0
        key = f"{w}.{'values' if kind == 'choice' else 'low'}"
        if kind == "normal" and dist.low is None:
            rule = (
                f"must be given: every {what} of {p.name} must be {p.domain}, and a normal "
                "distribution without a lower bound has no such bound"
            )
        else:
            rule = f"must be {p.domain}: every {what} of {p.name} must be; got {show(lo)}"
        raise SchemaError(f"{key} {rule}", key)
    _check_extremes(p, dist, w, what)
    if kind == "normal":
        mass = ndtr((hi - dist.mean) / dist.std) - ndtr((lo - dist.mean) / dist.std)
        if mass < 1e-12:
            raise SchemaError(
                f"{w}: the bounds [{show(lo)}, {show(hi)}] lie too far in the tails of the "
                f"normal distribution (mean {show(dist.mean)}, std {show(dist.std)}) to draw "
                "from",
                w,
            )
    return dist


def _check_extremes(p: Parameter, dist: Distribution, w: str, what: str) -> None:
    """The extreme draws (:meth:`Distribution.extremes`) must be finite numbers in the
    parameter's domain, as floats: a log-normal of a large sigma underflows to 0 and
    overflows to inf, and every case would fail."""
    lo, hi = dist.extremes()
    if math.isfinite(lo) and math.isfinite(hi) and p.admits(lo):
        return
    if dist.kind == "lognormal":
        how = (
            f"a lognormal distribution of median {show(dist.median)} and sigma "
            f"{show(dist.sigma)} draws from {lo:g} to {hi:g} at its quantiles {TAIL:g} and "
            f"1 - {TAIL:g} (the median times exp(-+{TAIL_Z:.4g} sigma), as floats)"
        )
        fix = "a smaller sigma" + (" or median" if dist.sigma * TAIL_Z < 700 else "")
    else:
        how = (
            f"a normal distribution of mean {show(dist.mean)} and std {show(dist.std)} draws "
            f"from {lo:g} to {hi:g} at its quantiles {TAIL:g} and 1 - {TAIL:g}"
        )
        fix = "bounds (low, high) or a smaller std"
    raise SchemaError(
        f"{w}: {how}; every {what} of {p.name} must be a finite number {p.domain}: {fix}",
        f"{w}.sigma" if dist.kind == "lognormal" else w,
    )


# --- The grid ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Grid(Spec):
    """``[grid]``: at least one key (a scenario key path), each a non-empty list of values
    (checked against the scenario's schema later, value by value)."""

    noun = "a table"

    def check(self, value, path):
        where = key_path(path)
        if not isinstance(value, dict):
            raise SchemaError(f"{where} must be a table; got {show(value)}", where)
        if not value:
            raise SchemaError(
                f"{where} must hold at least one scenario key path (an empty grid has no cases; "
                "leave [grid] out for one grid point, the scenario as it is)",
                where,
            )
        out = {}
        for key, values in value.items():
            k = key_path((*path, key))
            if not isinstance(values, list):
                raise SchemaError(
                    f"{k} must be a list of the values to sweep; got {show(values)}", k
                )
            if not values:
                raise SchemaError(f"{k} must hold at least one value (an empty grid)", k)
            out[key] = tuple(values)
        return out


_RESERVED = {
    "scenario.seed": "each case has its own seed (from the sweep's seed)",
    "scenario.plant": "a sweep runs gantry scenarios",
}

SWEEP = Table(
    {
        "sweep": Field(
            Table(
                {
                    "scenario": Field(String(r".+", "a scenario name or file"), required=True),
                    "description": Field(String(), default=""),
                    "cycles": Field(Whole(minimum=1)),
                    "seed": Field(Whole(minimum=0), default=0),
                    "design": Field(Choice(DESIGNS), default="nominal"),
                }
            ),
            required=True,
        ),
        "grid": Field(_Grid()),
        "monte_carlo": Field(
            Table(
                {
                    "samples": Field(Whole(minimum=1, maximum=MAX_CASES), required=True),
                    "parameters": Field(_Parameters(), default={}),
                }
            )
        ),
    }
)


def _key_parts(key: str) -> tuple[str | int, ...]:
    parts = key.split(".")
    if any(not p for p in parts):
        raise ValueError("must be a dotted scenario key path (no empty parts)")
    return tuple(int(p) if p.isdigit() else p for p in parts)


def key_paths(key: str) -> list[tuple]:
    """The scenario key paths a grid key sets: itself, or with ``*`` every key of the table
    there (``axes.*.controller``: the controller of every axis, in step)."""
    out: list[tuple] = [()]
    specs: list = [GANTRY_SCENARIO]
    for part in _key_parts(key):
        if part != "*":
            out = [(*o, part) for o in out]
            specs = [_child(s, part) for s in specs]
            continue
        grown, grown_specs = [], []
        for o, spec in zip(out, specs, strict=True):
            if not isinstance(spec, Table):
                where = ".".join(map(str, o)) or "the scenario"
                raise ValueError(
                    f"uses *, which stands for every key of a table, but {where} is not a table "
                    "of the scenario"
                )
            for name, f in spec.fields.items():
                grown.append((*o, name))
                grown_specs.append(f.spec)
        out, specs = grown, grown_specs
    return out


def _child(spec, part):
    if isinstance(spec, Table) and isinstance(part, str) and part in spec.fields:
        return spec.fields[part].spec
    if isinstance(spec, Tables) and isinstance(part, int):
        return spec.table
    return None


def set_key(document: dict, parts: tuple, value) -> None:
    """Set the key path ``parts`` of a TOML ``document`` to ``value``, creating tables on the
    way; a whole-number part indexes an array of tables (``switch.0.at_s``), which must be
    there: the scenario's ``[[switch]]`` entry 0. Raises ValueError saying what is missing."""
    node = document
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        here = ".".join(map(str, parts[:i]))
        there = ".".join(map(str, parts[: i + 1]))
        if isinstance(node, list):
            if not isinstance(part, int):
                raise ValueError(
                    f"{here} is an array ({_array(here, node)}): its entries are numbered "
                    f"({here}.0, ...), not named {part!r}"
                )
            if not 0 <= part < len(node):
                raise ValueError(
                    f"the scenario has no {_array(here, node)} entry {part} "
                    f"({_entries(here, node)})"
                )
        elif isinstance(node, dict):
            if isinstance(part, int):
                raise ValueError(
                    f"{here} is a table, not an array of tables: {part} cannot index it"
                )
        else:
            raise ValueError(f"{here} is a value ({show(node)}), not a table")
        if last:
            node[part] = copy.deepcopy(value)
            return
        if isinstance(node, dict) and part not in node:
            if isinstance(parts[i + 1], int):
                raise ValueError(
                    f"the scenario has no [[{there}]] entry {parts[i + 1]} (it has no "
                    f"[[{there}]] at all): add the entries to the scenario to sweep them"
                )
            node[part] = {}
        node = node[part]


def _array(name: str, items: list) -> str:
    tables = not items or all(isinstance(x, dict) for x in items)
    return f"[[{name}]]" if tables else f"{name}"


def _entries(name: str, items: list) -> str:
    if not items:
        return f"it has no {_array(name, items)} entries"
    n = len(items)
    return f"it has {n}: entr{'y' if n == 1 else 'ies'} 0" + (f" to {n - 1}" if n > 1 else "")


# --- The spec ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    """One case of a sweep: its grid point's values, its parameters' draws and its seed."""

    index: int
    point: int
    sample: int
    values: dict  # grid key -> value
    draws: dict  # parameter name -> value drawn (a factor when relative)
    run_seed: int


@dataclass(frozen=True)
class SweepSpec:
    """A checked sweep spec. ``document`` is the spec file as read, ``scenario_document``
    the scenario's file as read (the workers build every grid point from it, so that they need
    no file)."""

    path: str
    document: dict
    scenario: str
    scenario_name: str
    scenario_document: dict
    cycles: int | None
    seed: int
    design: str
    grid: tuple[tuple[str, tuple], ...]
    samples: int
    parameters: tuple[tuple[str, Distribution], ...]
    digest: str = field(default="", compare=False)

    @property
    def n_points(self) -> int:
        return math.prod(len(v) for _, v in self.grid)

    @property
    def n_cases(self) -> int:
        return self.n_points * self.samples

    @property
    def grid_keys(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.grid)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.parameters)

    def point_values(self, point: int) -> dict:
        """The grid values of grid point ``point`` (the first key varies slowest)."""
        if not 0 <= point < self.n_points:
            raise IndexError(f"grid point {point} is not in 0..{self.n_points - 1}")
        out = {}
        for key, values in reversed(self.grid):
            point, j = divmod(point, len(values))
            out[key] = values[j]
        return dict(reversed(out.items()))

    def point_document(self, point: int) -> dict:
        """The scenario document of grid point ``point``: the scenario's, its values set."""
        doc = copy.deepcopy(self.scenario_document)
        for key, value in self.point_values(point).items():
            for parts in key_paths(key):
                set_key(doc, parts, value)
        return doc

    def point_scenario(self, point: int) -> Scenario:
        return scenario_from_document(self.point_document(point), self.scenario_name)

    def case(self, index: int) -> Case:
        """Case ``index``: its grid point, its seed and draws from the sweep's seed."""
        if not 0 <= index < self.n_cases:
            raise IndexError(f"case {index} is not in 0..{self.n_cases - 1}")
        point, sample = divmod(index, self.samples)
        rng = np.random.default_rng(case_seed_sequence(self.seed, index))
        run_seed = int(rng.integers(2**62))
        draws = {name: d.draw(rng) for name, d in self.parameters}
        return Case(index, point, sample, self.point_values(point), draws, run_seed)


def case_seed_sequence(seed: int, index: int) -> np.random.SeedSequence:
    """``SeedSequence(seed).spawn(n)[index]`` for any n > index, without spawning the others."""
    return np.random.SeedSequence(seed, spawn_key=(index,))


def canonical(document: Mapping) -> str:
    return json.dumps(document, sort_keys=True, separators=(",", ":"), allow_nan=False)


def spec_digest(document: dict, scenario_document: dict) -> str:
    """What a resumed sweep must match: the spec (its description aside) and the scenario's
    document."""
    spec = copy.deepcopy(document)
    spec.get("sweep", {}).pop("description", None)
    text = canonical({"spec": spec, "scenario": scenario_document})
    return hashlib.sha256(text.encode()).hexdigest()


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and check a sweep spec file: raises :class:`SweepError` naming the file, the key
    path and the rule, for every error, before anything runs."""
    path = Path(path)
    try:
        document = read_document(path, "sweep")
        body = SWEEP.check(document, ())
    except SchemaError as exc:
        raise SweepError(f"{path}: {exc}") from None
    sw = body["sweep"]
    scenario_path = _scenario_path(path, sw["scenario"])
    try:
        scenario_document = read_document(scenario_path, "scenario")
    except SchemaError as exc:
        raise SweepError(f"{path}: sweep.scenario: {scenario_path}: {exc}") from None
    plant = scenario_document.get("scenario", {})
    plant = plant.get("plant", "gantry") if isinstance(plant, dict) else "gantry"
    if plant != "gantry":
        raise SweepError(
            f"{path}: sweep.scenario must be a gantry scenario; {scenario_path} is a "
            f"{show(plant)} scenario"
        )
    name = scenario_path.stem
    try:
        scenario_from_document(copy.deepcopy(scenario_document), name)
    except SchemaError as exc:
        raise SweepError(f"{path}: sweep.scenario: {scenario_path}: {exc}") from None
    grid = tuple(body["grid"].items()) if "grid" in body else ()
    mc = body.get("monte_carlo") or {"samples": 1, "parameters": {}}
    spec = SweepSpec(
        path=str(path),
        document=document,
        scenario=sw["scenario"],
        scenario_name=name,
        scenario_document=scenario_document,
        cycles=sw.get("cycles"),
        seed=sw["seed"],
        design=sw["design"],
        grid=grid,
        samples=mc["samples"],
        parameters=tuple(mc["parameters"].items()),
    )
    _check(spec, path)
    return replace(spec, digest=spec_digest(document, scenario_document))


def _scenario_path(spec_path: Path, given: str) -> Path:
    try:
        found = resolve(given, SCENARIO_DIR, "scenario", SweepError)
    except SweepError as exc:
        raise SweepError(f"{spec_path}: sweep.scenario: {exc}") from None
    if not found.is_absolute() and not found.exists():
        beside = spec_path.parent / found  # a scenario file named relative to the spec
        if beside.exists():
            return beside
    return found


def _check(spec: SweepSpec, path: Path) -> None:
    """Every rule that needs the scenario: grid keys and values, grid points, parameters."""
    from ..runs.gantry import plan_gantry

    n = spec.n_cases
    if n > MAX_CASES:
        raise SweepError(
            f"{path}: the sweep has {n} cases ({spec.n_points} grid points of {spec.samples} "
            f"samples); at most {MAX_CASES}"
        )
    base = spec.scenario_document
    for key, values in spec.grid:
        where = key_path(("grid", key))
        if key in _RESERVED:
            raise SweepError(f"{path}: {where} cannot be swept: {_RESERVED[key]}")
        try:
            paths = key_paths(key)
        except ValueError as exc:
            raise SweepError(f"{path}: {where} {exc}") from None
        for j, value in enumerate(values):
            doc = copy.deepcopy(base)
            try:
                for parts in paths:
                    set_key(doc, parts, value)
                scenario_from_document(doc, spec.scenario_name)
            except (SchemaError, ValueError) as exc:
                raise SweepError(
                    f"{path}: {where}[{j}] = {show(value)}: {exc} (in scenario "
                    f"{spec.scenario_name})"
                ) from None
    # Two grid keys that set one scenario key (one the other, or inside it): the later would
    # win silently.
    sets = [(key, key_paths(key)) for key, _ in spec.grid]
    for i, (key, paths) in enumerate(sets):
        for key2, paths2 in sets[i + 1 :]:
            for a in paths:
                for b in paths2:
                    n = min(len(a), len(b))
                    if a[:n] == b[:n]:
                        both = ".".join(map(str, a if len(a) >= len(b) else b))
                        raise SweepError(
                            f"{path}: {key_path(('grid', key))} and {key_path(('grid', key2))} "
                            f"both set the scenario's {both}; sweep it with one key"
                        )
        if spec.cycles is not None:
            for a in paths:
                if a[:1] == ("scenario",) and (len(a) == 1 or a[1] in ("cycles", "duration_s")):
                    raise SweepError(
                        f"{path}: {key_path(('grid', key))} sets the run's length, which "
                        f"sweep.cycles = {spec.cycles} sets for every case; choose one"
                    )
    grid_keys = set(spec.grid_keys)
    for name, _ in spec.parameters:
        p = PARAMETERS[name]
        if p.scenario_key and any(
            k == p.scenario_key or p.scenario_key.startswith(k + ".") for k in grid_keys
        ):
            raise SweepError(
                f"{path}: {key_path(('monte_carlo', 'parameters', name))} sets "
                f"{p.scenario_key}, which the grid sweeps too; choose one"
            )
    for point in range(spec.n_points):
        if spec.grid:
            label = ", ".join(f"{k} = {show(v)}" for k, v in spec.point_values(point).items())
            at = f" at grid point {point} ({label})"
            this = f"grid point {point} ({label})"
        else:
            at, this = "", f"the scenario {spec.scenario_name} as given (the sweep has no [grid])"
        try:
            scenario = spec.point_scenario(point)
        except (SchemaError, ValueError) as exc:
            raise SweepError(f"{path}: {this}: {exc}") from None
        problem = cycles_problem(spec.cycles, scenario.task)
        if problem is not None:
            raise SweepError(
                f"{path}: sweep.cycles {problem} (in scenario {spec.scenario_name}{at})"
            )
        try:
            plan_gantry(scenario, cycles=spec.cycles)
        except (SchemaError, ValueError) as exc:
            raise SweepError(f"{path}: {this}: {exc}") from None
        drive = scenario.drive
        for name, dist in spec.parameters:
            where = key_path(("monte_carlo", "parameters", name))
            p = PARAMETERS[name]
            if p.servo_only and not drive_kind(drive).servo:
                raise SweepError(
                    f"{path}: {where} exists only on the servo drives ([rig] drive = "
                    f'"servo"), and scenario {spec.scenario_name}{at} has [rig] drive = '
                    f"{show(drive)}: leave it out, or sweep a scenario on the servo drives"
                )
            if name == "belt.speed":
                _check_belt(spec, path, scenario, dist, at)
            if not dist.relative:
                continue  # its draws are the values, checked with the distribution
            nominal = nominal_values(scenario, name)
            if name in PHYSICS_PARAMETERS:
                nominal = tuple(_nominal_physics(drive).rig[name])
            if not any(nominal):
                raise SweepError(
                    f"{path}: {where} has relative = true, but the nominal {name} is 0 in "
                    f"scenario {spec.scenario_name}{at}: there is nothing to scale; give "
                    "absolute values (relative = false)"
                    + (" or a rig with it" if name.endswith(("friction", "ripple")) else "")
                )
            _check_products(path, where, p, dist, nominal, at, p.unit_on(drive))
        _check_on_model(path, spec, drive, at)


def _check_products(path, where: str, p: Parameter, dist, nominal, at: str, unit: str) -> None:
    """A relative parameter's extreme factors times each of its nominal values (in ``unit``,
    its unit on the scenario's drives) must be finite numbers in its domain, as floats."""
    for factor in dist.extremes():
        for v in nominal:
            with np.errstate(over="ignore", under="ignore"):
                value = float(np.float64(factor) * np.float64(v))
            if not (math.isfinite(value) and (v == 0 or p.admits(value))):
                raise SweepError(
                    f"{path}: {where}: its factors reach {factor:g} (the distribution's extreme "
                    f"draws), which times the nominal {v:g} {unit}{at} is {value:g}; every "
                    f"{p.name} must be a finite number {p.domain}: narrower factors"
                )


def _check_on_model(path, spec: SweepSpec, drive: str, at: str) -> None:
    """The physics parameters' extreme draws set on the compiled model of the scenario's
    drives, as a case sets them: what the model cannot take (a servo drive's command and
    loop gains whose products with its actuators' nominal values overflow) is refused here,
    not in every case. A servo drive's Kvc, kv and ki multiply into its actuators' values
    together: their extremes are tried in every combination."""
    groups: dict[tuple, list] = {}
    for name, dist in spec.parameters:
        if name not in PHYSICS_PARAMETERS:
            continue
        axis, _, what = name.partition(".")
        loop = drive_kind(drive).servo and what in GantryPhysics.SERVO_LOOP_PARAMETERS
        groups.setdefault((axis, "loop") if loop else (name,), []).append((name, dist))
    ph = _nominal_physics(drive).physics
    try:
        for members in groups.values():
            for draws in itertools.product(*(d.extremes() for _, d in members)):
                ph.restore_rig_parameters()
                try:
                    for (name, dist), x in zip(members, draws, strict=True):
                        if dist.relative:
                            ph.scale_rig_parameter(name, x)
                        else:
                            ph.set_rig_parameter(name, x)
                except ValueError as exc:
                    if len(members) == 1:
                        (name, dist), (x,) = members[0], draws
                        kind = "factors" if dist.relative else "values"
                        where = key_path(("monte_carlo", "parameters", name))
                        raise SweepError(
                            f"{path}: {where}: its {kind} reach {x:g} (the distribution's "
                            f"extreme draws){at}, which the compiled model cannot take: {exc}; "
                            f"narrower {kind}"
                        ) from None
                    these = ", ".join(
                        f"{key_path(('monte_carlo', 'parameters', n))} = {x:g}"
                        + (" (a factor)" if d.relative else "")
                        for (n, d), x in zip(members, draws, strict=True)
                    )
                    raise SweepError(
                        f"{path}: the extreme draws {these} together{at}, which the compiled "
                        f"model cannot take: {exc}; narrower distributions"
                    ) from None
    finally:
        ph.restore_rig_parameters()


@dataclass(frozen=True)
class _Rig:
    """What the checks need of the compiled MJCF of one kind of drives: the physics
    parameters' nominal values (those it has), where parts arrive on the belt along X from
    the gripper's home, and the physics itself (to try draws on, restored after)."""

    rig: dict
    arrival_x: float
    physics: object = field(compare=False, repr=False)


@functools.cache
def _nominal_physics(drive: str = DEFAULT_DRIVE) -> _Rig:

    # the model the workers compile for a scenario on these drives (about 40 ms)
    ph = GantryPhysics(drive_scene(drive))
    rig = {name: ph.nominal_rig_parameter(name).tolist() for name in ph.rig_parameters}
    arrival_x = float(ph.arrival_position()[0] - ph.gripper_position()[0])
    return _Rig(rig, arrival_x, ph)


def slowest_belt(scenario: Scenario) -> float:
    """The slowest belt speed (m/s) the task of ``scenario`` can pick from: a part must ride
    from where it arrives to the pick within pick_time, (pick_x - arrival) / pick_time
    (:class:`gantry_sim.rig.task.TaskRunner`'s rule); the belt must run faster."""
    task = scenario.task
    return (task.pick_x - _nominal_physics(scenario.drive).arrival_x) / task.pick_time


def _check_belt(spec: SweepSpec, path: Path, scenario: Scenario, dist, at: str) -> None:
    """belt.speed runs a constant belt at the drawn speed: less than twice its nominal, and
    faster than the slowest the task can pick from (:func:`slowest_belt`)."""
    where = key_path(("monte_carlo", "parameters", "belt.speed"))
    belt = scenario.belt
    if belt.kind != "constant":
        raise SweepError(
            f"{path}: {where} needs the scenario's belt to be constant (it runs the belt at "
            f"the drawn speed from the start); scenario {spec.scenario_name}{at} has a "
            f"{belt.kind} belt"
        )
    unit = " (a factor)" if dist.relative else " m/s"
    given_lo, given_hi = dist.support()
    lo, hi = given_lo, given_hi
    if not dist.relative:
        lo, hi = lo / belt.speed_m_s, hi / belt.speed_m_s
    if not hi < 2.0:
        raise SweepError(
            f"{path}: {where} must stay below twice the belt's nominal speed "
            f"({2 * belt.speed_m_s:g} m/s{at}); its distribution reaches {given_hi:g}{unit}"
        )
    # As the case runs it (apply_scenario_parameters, BeltProfile.slowest, TaskRunner).
    slowest = belt.speed_m_s * min(1.0, 1.0 + (lo - 1.0))
    task = scenario.task
    arrival = _nominal_physics(scenario.drive).arrival_x
    ride = task.pick_x - arrival
    if not (slowest > 0 and ride / slowest < task.pick_time):
        need = slowest_belt(scenario)
        speed = f" ({slowest:.5g} m/s)" if dist.relative else ""
        raise SweepError(
            f"{path}: {where} draws down to {given_lo:g}{unit}{speed}: too slow for the task; "
            f"the belt must run faster than {need:.5g} m/s (a factor {need / belt.speed_m_s:.4g} "
            f"of its nominal {belt.speed_m_s:g} m/s{at}) to bring a part from where it arrives "
            f"({arrival:.5g} m along X) to the pick (task.pick_x "
            f"{task.pick_x:g} m) within task.pick_time ({task.pick_time:g} s); raise the low "
            "bound"
        )


def nominal_values(scenario: Scenario, name: str) -> tuple[float, ...]:
    """The nominal value(s) a scenario-level parameter scales (physics parameters: (1.0,),
    their nominal values are the compiled model's)."""
    if name in PHYSICS_PARAMETERS:
        return (1.0,)
    if name == "noise.std":
        return (scenario.noise_std,)
    if name == "payload.mass_kg":
        return (scenario.payload[1] if scenario.payload else 0.0,)
    if name == "belt.speed":
        return (scenario.belt.speed_m_s,)
    axis, _, what = name.partition(".")
    rig = scenario.rig[axis]
    if what == "friction":
        return (rig.coulomb_n, rig.viscous_ns_per_m, rig.stribeck_n)
    if what == "ripple":
        return (rig.ripple_n,)
    raise ValueError(f"parameter {name!r} is unknown")


def apply_scenario_parameters(scenario: Scenario, draws: Mapping[str, float], spec) -> Scenario:
    """``scenario`` with the scenario-level parameters of ``draws`` set (physics parameters
    are set on the compiled model, :func:`gantry_sim.sweep.worker`)."""
    relative = {name: d.relative for name, d in spec.parameters}
    changes: dict = {}
    rig = dict(scenario.rig)
    for name, value in draws.items():
        if name in PHYSICS_PARAMETERS:
            continue
        r = relative[name]
        if name == "noise.std":
            changes["noise_std"] = value * scenario.noise_std if r else value
        elif name == "payload.mass_kg":
            at, mass = scenario.payload if scenario.payload else (0.0, 0.0)
            changes["payload"] = (at, value * mass if r else value)
        elif name == "belt.speed":
            # The belt runs at the drawn speed from the start; the task plans for its nominal
            # speed and follows the belt (gantry_sim.rig.belt).
            belt = scenario.belt
            factor = value if r else value / belt.speed_m_s
            if factor != 1.0:
                changes["belt"] = replace(belt, kind="step", at_s=0.0, change=factor - 1.0)
        else:
            axis, _, what = name.partition(".")
            a = rig[axis]
            if what == "friction":
                rig[axis] = replace(
                    a,
                    coulomb_n=a.coulomb_n * value,
                    viscous_ns_per_m=a.viscous_ns_per_m * value,
                    stribeck_n=a.stribeck_n * value,
                )
            else:
                rig[axis] = replace(a, ripple_n=a.ripple_n * value)
    if rig != scenario.rig:
        changes["rig"] = rig
    return replace(scenario, **changes) if changes else scenario


def grid_product(spec: SweepSpec):
    """Every grid point's values, in case order."""
    keys = spec.grid_keys
    for combo in itertools.product(*(v for _, v in spec.grid)):
        yield dict(zip(keys, combo, strict=True))
