"""A sweep spec's checks that need its scenario: the grid's keys and values, every grid
point as a scenario and a run's plan, and each parameter's draws against the scenario's
drives, its nominal values and the compiled model, which must take them; every error a
:class:`SweepError` naming the file, the key path and the rule.
"""

from __future__ import annotations

import copy
import functools
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..config.scenario import Scenario, cycles_problem, scenario_from_document
from ..config.schema import SchemaError, key_path, show
from ..drives import DEFAULT_DRIVE, drive_kind
from ..rig.mjcf import drive_scene
from ..rig.parameters import SERVO_LOOP_PARAMETERS
from ..rig.physics import GantryPhysics
from .grid import RESERVED_KEYS, key_paths, set_key
from .parameters import PARAMETERS, PHYSICS_PARAMETERS, Parameter, nominal_values

if TYPE_CHECKING:
    from .spec import SweepSpec

__all__ = ["MAX_CASES", "NominalRig", "SweepError", "check_spec", "nominal_rig", "slowest_belt"]

MAX_CASES = 100_000  # the parent holds every row for the statistics


class SweepError(ValueError):
    """A sweep spec breaks a rule; the message names the file, the key path and the rule."""


def check_spec(spec: SweepSpec, path: Path) -> None:
    """Every rule of ``spec`` (read from ``path``) that needs the scenario: grid keys and
    values, grid points, parameters.

    Raises
    ------
    SweepError
        The first rule broken, naming the file, the key path and the rule.
    """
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
        if key in RESERVED_KEYS:
            raise SweepError(f"{path}: {where} cannot be swept: {RESERVED_KEYS[key]}")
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
                nominal = tuple(nominal_rig(drive).rig[name])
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
        loop = drive_kind(drive).servo and what in SERVO_LOOP_PARAMETERS
        groups.setdefault((axis, "loop") if loop else (name,), []).append((name, dist))
    ph = nominal_rig(drive).physics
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
class NominalRig:
    """What the checks need of the compiled MJCF of one kind of drives: the physics
    parameters' nominal values (those it has), where parts arrive on the belt along X from
    the gripper's home, and the physics itself (to try draws on, restored after)."""

    rig: dict
    arrival_x: float
    physics: object = field(compare=False, repr=False)


@functools.cache
def nominal_rig(drive: str = DEFAULT_DRIVE) -> NominalRig:
    """The :class:`NominalRig` of the drives ``drive``, compiled once a process: the model
    the workers compile for a scenario on these drives (about 40 ms)."""
    ph = GantryPhysics(drive_scene(drive))
    rig = {name: ph.nominal_rig_parameter(name).tolist() for name in ph.rig_parameters}
    arrival_x = float(ph.arrival_position()[0] - ph.gripper_position()[0])
    return NominalRig(rig, arrival_x, ph)


def slowest_belt(scenario: Scenario) -> float:
    """The slowest belt speed (m/s) the task of ``scenario`` can pick from: a part must ride
    from where it arrives to the pick within pick_time, (pick_x - arrival) / pick_time
    (:class:`gantry_sim.rig.task.TaskRunner`'s rule); the belt must run faster."""
    task = scenario.task
    return (task.pick_x - nominal_rig(scenario.drive).arrival_x) / task.pick_time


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
    arrival = nominal_rig(scenario.drive).arrival_x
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
