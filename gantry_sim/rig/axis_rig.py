"""The rig's nonlinear effects on each axis: friction, force ripple and encoder resolution.

An axis of the real gantry is not the linear plant its model describes. Its carriage runs on
guides with dry and viscous friction, its motor pulls with a force that ripples with the
carriage's position (cogging), and its position is read by an encoder of finite resolution.
:class:`AxisRig` holds one axis's figures; :data:`RIG` the rig's (their sources are in
``models/README.md``), :data:`IDEAL` none of them (the linear plant of the models).

Where MuJoCo has the effect, the MJCF has it: the Coulomb friction is the carriage joint's
``frictionloss`` and the viscous friction its ``damping``, both in ``gantry-servo.xml``
(:func:`servo_rig`, the default drives') and ``gantry.xml`` (:data:`RIG`, the ideal-damper
drives') and read from them here without compiling them (each figure defined once). The
rest act at the physics rate from :class:`gantry_sim.rig.physics.GantryPhysics` (force
ripple, the Stribeck term) or on the sensor (:class:`gantry_sim.rig.env.GantryEnv`
quantizes each position reading to the encoder's resolution before the sensor noise is
added).

The friction force on a carriage moving at velocity v is the Stribeck curve

    F(v) = -(F_c + F_s exp(-(v / v_s)^2)) sign(v) - b v,

with F_c ``coulomb_n``, F_s ``stribeck_n`` (the static friction's excess over the Coulomb
level), v_s ``stribeck_velocity_m_s`` and b ``viscous_ns_per_m``. At rest the carriage sticks
until the drive overcomes F_c + F_s (MuJoCo's friction-loss constraint, whose level is set to
F_c + F_s exp(-(v / v_s)^2) each physics step). The ripple force is
``ripple_n * sin(2 pi q / ripple_pitch_m)``, q the carriage's position from home.
"""

from __future__ import annotations

import functools
import math
import numbers
import xml.etree.ElementTree as ET
from dataclasses import dataclass, fields

from ..drives import drive_kind
from .mjcf import AXES, GANTRY, SERVO_GANTRY

__all__ = ["IDEAL", "RIG", "RIG_FIELDS", "AxisRig", "carriage_friction", "drive_rig", "servo_rig"]


@functools.cache
def _carriages(path=GANTRY) -> dict[str, tuple[float, float]]:
    """Each ``<axis>_carriage`` joint's (frictionloss, damping) in the MJCF ``path``
    (gantry.xml; gantry-servo.xml for the servo drives)."""
    out = {}
    for joint in ET.parse(path).getroot().iter("joint"):
        name = joint.get("name", "")
        if name.endswith("_carriage"):
            out[name[: -len("_carriage")]] = (
                float(joint.get("frictionloss", "0")),
                float(joint.get("damping", "0")),
            )
    return out


def carriage_friction(axis: str) -> tuple[float, float]:
    """The MJCF's Coulomb (N) and viscous (N s/m) friction of ``axis``'s carriage."""
    friction = _carriages()
    if axis not in friction:
        raise ValueError(f"axis {axis!r} is unknown; known: {', '.join(friction)}")
    return friction[axis]


@dataclass(frozen=True)
class AxisRig:
    """One axis's nonlinear effects (each >= 0; 0 turns the effect off).

    Parameters
    ----------
    coulomb_n : float
        Coulomb (dry) friction of the carriage, N.
    viscous_ns_per_m : float
        Viscous friction of the carriage, N s/m.
    stribeck_n : float
        Static friction's excess over the Coulomb level, N, falling off with speed.
    stribeck_velocity_m_s : float
        Stribeck velocity v_s, m/s (> 0).
    ripple_n : float
        Amplitude of the force ripple (cogging), N.
    ripple_pitch_m : float
        Its period in the carriage's position, m (> 0).
    encoder_resolution_m : float
        Resolution of the position encoder, m: each reading is rounded to a multiple of it.
    """

    coulomb_n: float = 0.0
    viscous_ns_per_m: float = 0.0
    stribeck_n: float = 0.0
    stribeck_velocity_m_s: float = 0.001
    ripple_n: float = 0.0
    ripple_pitch_m: float = 0.032
    encoder_resolution_m: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real):
                raise TypeError(f"rig {f.name} must be a number; got {v!r}")
            positive = f.name in ("stribeck_velocity_m_s", "ripple_pitch_m")
            if not math.isfinite(v) or v < 0 or (positive and v == 0):
                rule = "> 0" if positive else ">= 0"
                raise ValueError(f"rig {f.name} must be a finite number {rule}; got {v}")
            object.__setattr__(self, f.name, float(v))

    @property
    def ideal(self) -> bool:
        """No effect at all: the linear plant."""
        return not (
            self.coulomb_n
            or self.viscous_ns_per_m
            or self.stribeck_n
            or self.ripple_n
            or self.encoder_resolution_m
        )

    @property
    def physics_rate(self) -> bool:
        """Does the axis need forces updated at every physics step (ripple, Stribeck)?"""
        return bool(self.ripple_n or self.stribeck_n)


RIG_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(AxisRig))

# The rig's figures besides the MJCF's friction; sources in models/README.md.
_RIPPLE = {"x": (5.0, 0.024), "y": (2.0, 0.024), "z": (0.0, 0.005)}  # N, m
_ENCODER = {"x": 1e-6, "y": 1e-6, "z": 0.005 / 4096}  # m
_STRIBECK = {"x": (3.0, 0.001), "y": (1.5, 0.001), "z": (0.06, 0.001)}  # N, m/s


# The servo drives' Z (gantry-servo.xml): its friction realistic for a ball-screw axis, its
# Stribeck excess 0.3 of it as on X and Y (models/README.md, "The servo drives").
_SERVO_STRIBECK = {**_STRIBECK, "z": (0.6, 0.001)}


def _rig(path=GANTRY, stribeck=_STRIBECK) -> dict[str, AxisRig]:
    out = {}
    for a in AXES:
        coulomb, viscous = _carriages(path)[a]
        out[a] = AxisRig(
            coulomb_n=coulomb,
            viscous_ns_per_m=viscous,
            stribeck_n=stribeck[a][0],
            stribeck_velocity_m_s=stribeck[a][1],
            ripple_n=_RIPPLE[a][0],
            ripple_pitch_m=_RIPPLE[a][1],
            encoder_resolution_m=_ENCODER[a],
        )
    return out


RIG: dict[str, AxisRig] = _rig()  # the rig's effects, per axis
IDEAL: dict[str, AxisRig] = {a: AxisRig() for a in AXES}  # none: the models' linear plant


# The rig's effects with the servo drives ([rig] drive = "servo"): the friction of
# gantry-servo.xml's carriages, the rest as RIG's but Z's Stribeck excess. Read on first use:
# what a module does at import changes the heap's layout, and with it the last bits of
# numpy's vectorized powers in the task's references (the default runs' golden files).
@functools.cache
def servo_rig() -> dict[str, AxisRig]:
    """The rig's effects with the servo drives (read from gantry-servo.xml on first use)."""
    return _rig(SERVO_GANTRY, _SERVO_STRIBECK)


def drive_rig(drive: str) -> dict[str, AxisRig]:
    """The rig's effects with drive kind ``drive``: :func:`servo_rig` on the servo drives,
    :data:`RIG` on the ideal-damper drives (:data:`gantry_sim.drives.DRIVE_CATALOGUE`)."""
    return servo_rig() if drive_kind(drive).servo else RIG
