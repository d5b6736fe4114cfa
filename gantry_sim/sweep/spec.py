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
(:class:`SweepError`). The parameters are :mod:`.parameters`'s (the rig's from its
catalogue, :mod:`gantry_sim.rig.parameters`), their distributions :mod:`.distributions`'s,
the grid's keys :mod:`.grid`'s and the checks that need the scenario :mod:`.checks`'s; this
module reads the spec, makes its cases and gives every one of those names.

Cases: grid points in the order of the cartesian product (the first grid key varies
slowest), each with ``samples`` Monte Carlo samples; case ``i`` is sample ``i % samples`` of
point ``i // samples``. Its random numbers come from
``numpy.random.SeedSequence(seed).spawn(cases)[i]``: first its run's seed (the sensor noise),
then one draw per parameter in the spec's order. A case's results depend on nothing else.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..config.builtin import SCENARIO_DIR, resolve
from ..config.scenario import Scenario, scenario_from_document
from ..config.schema import (
    Choice,
    Field,
    SchemaError,
    String,
    Table,
    Whole,
    read_document,
    show,
)
from .checks import MAX_CASES, SweepError, check_spec, slowest_belt
from .distributions import TAIL, TAIL_Z, Distribution, ParameterDistributions
from .grid import Grid, key_paths, set_key
from .parameters import (
    PARAMETERS,
    PHYSICS_PARAMETERS,
    Parameter,
    apply_scenario_parameters,
    nominal_values,
)

__all__ = [
    "DESIGNS",
    "MAX_CASES",
    "PARAMETERS",
    "PHYSICS_PARAMETERS",
    "SWEEP",
    "TAIL",
    "TAIL_Z",
    "Case",
    "Distribution",
    "Parameter",
    "SweepError",
    "SweepSpec",
    "apply_scenario_parameters",
    "canonical",
    "case_seed_sequence",
    "key_paths",
    "load_sweep",
    "nominal_values",
    "set_key",
    "slowest_belt",
    "spec_digest",
]

DESIGNS = ("nominal", "reidentified")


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
        "grid": Field(Grid()),
        "monte_carlo": Field(
            Table(
                {
                    "samples": Field(Whole(minimum=1, maximum=MAX_CASES), required=True),
                    "parameters": Field(ParameterDistributions(), default={}),
                }
            )
        ),
    }
)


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
    check_spec(spec, path)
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
