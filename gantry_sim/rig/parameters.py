"""The rig parameters: the one catalogue of what a robustness study may change on the
compiled model, per axis, by name (``"x.mass"``, ``"z.velocity_ki"``).

Each record (:class:`RigParameter`) gives a parameter's name, its unit (and its unit on the
ideal-damper drives where that differs), its rule (:class:`Domain`, and the numeric range
the model can take where there is one), which drives have it and what it changes. The
physics' registry and checks (:meth:`gantry_sim.rig.physics.GantryPhysics.set_rig_parameter`)
and the sweep's parameters (:data:`gantry_sim.sweep.parameters.PARAMETERS`) are derived
from it. Free of MuJoCo: where each parameter lives in the model is the physics' business.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .mjcf import AXES

__all__ = [
    "MAX_RATING_N",
    "MIN_RATING_N",
    "NON_NEGATIVE",
    "POSITIVE",
    "RIG_PARAMETERS",
    "RIG_PARAMETER_CATALOGUE",
    "SERVO_LOOP_PARAMETERS",
    "SERVO_RIG_PARAMETERS",
    "Domain",
    "RigParameter",
    "rig_parameter_record",
]

# N: the range of a servo rating a sweep or a scenario may set. The I^2 t budget squares
# the ratings, which must stay normal floating-point numbers, and below a micronewton the
# force limit's flags (a force within 1e-9 of the limit) would be read on subnormal numbers.
MIN_RATING_N = 1e-6
MAX_RATING_N = 1e150


@dataclass(frozen=True)
class Domain:
    """The values a parameter may take: finite numbers above ``minimum`` (or at it, unless
    ``exclusive``). Its text (``str``) is the rule as the error messages give it: ``> 0``,
    ``>= 0``."""

    minimum: float = 0.0
    exclusive: bool = True

    def __str__(self) -> str:
        return f"{'>' if self.exclusive else '>='} {self.minimum:g}"

    def admits(self, value: float) -> bool:
        """Is ``value`` a finite number in the domain?"""
        if not math.isfinite(value):
            return False
        return value > self.minimum if self.exclusive else value >= self.minimum

    def admits_all(self, values) -> bool:
        """Is every one of ``values`` (a numpy array) a finite number in the domain?"""
        import numpy as np  # the catalogue itself loads without numpy (the command line's help)

        above = values > self.minimum if self.exclusive else values >= self.minimum
        return bool(np.all(np.isfinite(values)) and np.all(above))


# The two domains of the catalogue (and of the sweep's own parameters): > 0 and >= 0.
POSITIVE = Domain()
NON_NEGATIVE = Domain(exclusive=False)


@dataclass(frozen=True)
class RigParameter:
    """One rig parameter, which every axis ``a`` has as ``a.<name>``.

    Parameters
    ----------
    name : str
        The parameter's name after the axis (``"drive_gain"``).
    unit : str
        The unit of its values (on the servo drives, where it differs).
    what : str
        What it changes, one line; ``{X}`` stands for the axis's capital letter
        (:meth:`describe`).
    domain : Domain
        The values it may take: its sign rule, the same for an absolute value and a factor
        of a nominal value (a nominal value obeys it).
    limits : (float, float) or None
        The numeric range ``[low, high)`` the model can take beyond the domain (the
        ratings': :data:`MIN_RATING_N`, :data:`MAX_RATING_N`), with ``why`` the reason.
    servo_only : bool
        It exists on the servo drives only (:data:`SERVO_RIG_PARAMETERS`).
    several : bool
        It has one value per body or joint of the axis (a mass, a stiffness, a damping),
        so that a sweep draws a factor of them.
    damper_unit : str or None
        Its unit on the ideal-damper drives where that differs from ``unit``.
    loop : bool
        A servo drive's actuators are products of it (:data:`SERVO_LOOP_PARAMETERS`).
    """

    name: str
    unit: str
    what: str
    domain: Domain = POSITIVE
    limits: tuple[float, float] | None = None
    why: str = ""
    servo_only: bool = False
    several: bool = False
    damper_unit: str | None = None
    loop: bool = False

    def unit_on(self, servo: bool) -> str:
        """Its unit on the servo drives (``servo``) or on the ideal-damper drives."""
        if not servo and self.damper_unit is not None:
            return self.damper_unit
        return self.unit

    def describe(self, axis: str) -> str:
        """What it changes on ``axis`` (``"x"``), one line."""
        return self.what.format(X=axis.upper())


RIG_PARAMETER_CATALOGUE: tuple[RigParameter, ...] = (
    RigParameter(
        "drive_gain",
        "(m/s)/V",
        "the {X} drive's command gain: on the servo drives its velocity constant Kvc (the "
        "command gain of both parts of its PI velocity loop; the loop gains kv, ki "
        "unchanged), on the ideal-damper drives its force per volt kf (its velocity "
        "feedback unchanged: the velocity constant kf/kv scales with it)",
        damper_unit="N/V",
        loop=True,
    ),
    RigParameter(
        "mass",
        "kg",
        "every moving body of the {X} axis (the bodies on its joints; their rotational "
        "inertia with them)",
        several=True,
    ),
    # > 0: a flexible joint without stiffness has no rest position; the frame or the load
    # would drift on its damper, a rig no longer (MuJoCo would step it).
    RigParameter("stiffness", "N/m", "every flexible joint of the {X} axis", several=True),
    RigParameter(
        "damping",
        "N s/m",
        "the damping of every flexible joint of the {X} axis",
        domain=NON_NEGATIVE,
        several=True,
    ),
    RigParameter(
        "velocity_kv",
        "N s/m",
        "the {X} servo drive's velocity loop's proportional gain kv (its velocity "
        "constant Kvc unchanged)",
        servo_only=True,
        loop=True,
    ),
    RigParameter(
        "velocity_ki",
        "N/m",
        "the {X} servo drive's velocity loop's integral gain ki (Kvc unchanged; 0: no "
        "integral part)",
        domain=NON_NEGATIVE,
        servo_only=True,
        loop=True,
    ),
    RigParameter(
        "peak_force",
        "N",
        "the {X} servo drive's peak force rating, its force limit (at or below the "
        "continuous rating: no fold-back)",
        limits=(MIN_RATING_N, MAX_RATING_N),
        why="the I^2 t budget squares the ratings",
        servo_only=True,
    ),
    RigParameter(
        "continuous_force",
        "N",
        "the {X} servo drive's continuous force rating, which its I2t fold-back enforces",
        limits=(MIN_RATING_N, MAX_RATING_N),
        why="the I^2 t budget squares the ratings",
        servo_only=True,
    ),
)
_BY_NAME = {p.name: p for p in RIG_PARAMETER_CATALOGUE}

# Every rig parameter's full name, per axis in AXES order, in the catalogue's order.
RIG_PARAMETERS: tuple[str, ...] = tuple(
    f"{a}.{p.name}" for a in AXES for p in RIG_PARAMETER_CATALOGUE
)
# Those of the servo drives only.
SERVO_RIG_PARAMETERS: frozenset[str] = frozenset(
    f"{a}.{p.name}" for a in AXES for p in RIG_PARAMETER_CATALOGUE if p.servo_only
)
# What a servo drive's actuators are the products of (a sweep tries their extremes
# together): its command gain and its velocity loop's two gains.
SERVO_LOOP_PARAMETERS: tuple[str, ...] = tuple(p.name for p in RIG_PARAMETER_CATALOGUE if p.loop)


def rig_parameter_record(name: str) -> RigParameter:
    """The catalogue's record of rig parameter ``name`` (``"x.mass"``).

    Raises
    ------
    KeyError
        ``name`` is not an axis's rig parameter.
    """
    axis, _, what = name.partition(".")
    if axis not in AXES or what not in _BY_NAME:
        raise KeyError(name)
    return _BY_NAME[what]
