"""The parameters a sweep's Monte Carlo samples draw: the rig's (its catalogue,
:mod:`gantry_sim.rig.parameters`, set on the compiled model) and what the sweep adds, set
on the scenario (each axis's friction and force ripple, the payload, the belt's speed, the
sensors' noise); their nominal values in a scenario and a case's draws applied to it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

from ..config.scenario import Scenario
from ..drives import drive_kind
from ..rig.mjcf import AXES
from ..rig.parameters import (
    NON_NEGATIVE,
    POSITIVE,
    RIG_PARAMETER_CATALOGUE,
    RIG_PARAMETERS,
    Domain,
    RigParameter,
)

__all__ = [
    "PARAMETERS",
    "PHYSICS_PARAMETERS",
    "Parameter",
    "apply_scenario_parameters",
    "nominal_values",
]


@dataclass(frozen=True)
class Parameter:
    """A plant parameter a Monte Carlo sample draws.

    Parameters
    ----------
    name : str
        Its name in ``[monte_carlo.parameters]`` (``"x.mass"``, ``"noise.std"``).
    unit : str
        The unit of an absolute value (``"1"``: a factor only).
    what : str
        What it changes, one line.
    domain : Domain
        The values it may take (a value, or a factor of the nominal values times them),
        the rig catalogue's for a rig parameter.
    factor : bool
        A scale factor of several values (every moving body, every flexible joint, the
        friction's three terms), so its distribution must be ``relative = true``.
    scenario_key : str or None
        The scenario key path it sets, which a grid key may not set too.
    damper_unit : str or None
        Its unit on the ideal-damper drives where that differs (``x.drive_gain``).
    servo_only : bool
        It exists on the servo drives only (a sweep of a scenario on the ideal-damper
        drives that names it is refused).
    """

    name: str
    unit: str
    what: str
    domain: Domain = POSITIVE
    factor: bool = False
    scenario_key: str | None = None
    damper_unit: str | None = None
    servo_only: bool = False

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
        """Is ``value`` a finite number in its domain?"""
        return self.domain.admits(value)


def _rig_parameter(axis: str, p: RigParameter) -> Parameter:
    """Axis ``axis``'s rig parameter ``p`` of the catalogue, as a sweep draws it: a factor
    of its values where it has several (one per body or joint)."""
    return Parameter(
        f"{axis}.{p.name}",
        "1" if p.several else p.unit,
        p.describe(axis),
        domain=p.domain,
        factor=p.several,
        damper_unit=None if p.several else p.damper_unit,
        servo_only=p.servo_only,
    )


def _parameters() -> dict[str, Parameter]:
    out = {}
    for a in AXES:
        X = a.upper()
        for p in RIG_PARAMETER_CATALOGUE:
            if not p.servo_only:
                out[f"{a}.{p.name}"] = _rig_parameter(a, p)
        out[f"{a}.friction"] = Parameter(
            f"{a}.friction",
            "1",
            f"the {X} carriage's friction: Coulomb, viscous and Stribeck together",
            domain=NON_NEGATIVE,
            factor=True,
        )
        out[f"{a}.ripple"] = Parameter(
            f"{a}.ripple", "1", f"the {X} motor's force ripple", domain=NON_NEGATIVE, factor=True
        )
        for p in RIG_PARAMETER_CATALOGUE:
            if p.servo_only:
                out[f"{a}.{p.name}"] = _rig_parameter(a, p)
    out["payload.mass_kg"] = Parameter(
        "payload.mass_kg",
        "kg",
        "the payload added to the gripper (at the scenario's payload.at_s, else from the start)",
        domain=NON_NEGATIVE,
        scenario_key="payload.mass_kg",
    )
    out["belt.speed"] = Parameter(
        "belt.speed", "m/s", "the conveyor belt's speed (the task's planned speed unchanged)"
    )
    out["noise.std"] = Parameter(
        "noise.std",
        "m",
        "the standard deviation of each position sensor's noise",
        domain=NON_NEGATIVE,
        scenario_key="noise.std",
    )
    return out


PARAMETERS: dict[str, Parameter] = _parameters()
# Those set on the compiled model (GantryPhysics.set_rig_parameter), the rest on the scenario
PHYSICS_PARAMETERS = frozenset(RIG_PARAMETERS)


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
