"""The gantry's axes as lumped mechanics, and their continuous response from drive volts to
measured metres.

Each axis is a carriage on a slide joint carrying a small tree of bodies on slide joints with
stiffness and damping along the same direction (:data:`TOPOLOGY`); the measured position is
that of one body, the sum of the joint positions on its path. Two drives move the carriage:

- the ideal damper of ``models/gantry.xml`` (:class:`Axis`): force ``kf act - kv v``, ``act``
  the drive input (V) after an optional first-order lag standing for the drive's delay;
- the servo amplifier of ``models/gantry-servo.xml`` (:class:`ServoAxis`,
  :mod:`gantry_sim.rig.servo`): a PI velocity loop on the axis's drive line,
  F = kv (Kvc L(s) u - v) + ki (Kvc u / s - q), Kvc the velocity constant, L the lag.

On Z the drive acts through a tendon q0 + beta q1 that reads the quill as well as the
carriage: the lead of the Z model (zeros slower than its poles) needs it. The figures are
fitted to the rig's published models (:data:`gantry_sim.rig.axis_models.AXIS_MODELS`) by
:mod:`.mechanics_fit`; ``models/README.md`` gives the source of every number.

The parameters are searched in logarithms: a parameter vector ``theta`` holds the logarithms
of kv, kf (or ki), the free masses in body order, then (stiffness, damping) of each body but
the carriage, then, on an axis with a drive tendon, the logarithm of exp(beta).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..rig.axis_models import AXIS_MODELS
from ..rig.servo import Z_ROTOR_INERTIA_KG_M2, Z_SCREW_LEAD_M

__all__ = [
    "SERVO_ARMATURE",
    "SERVO_BANDWIDTH_HZ",
    "SERVO_LOOP_TAU_S",
    "SERVO_MASS_BOUNDS",
    "SERVO_MODE_MAX_HZ",
    "SERVO_MODE_MIN_ZETA",
    "SERVO_STIFFNESS_MIN",
    "SERVO_TIMESTEP",
    "TOPOLOGY",
    "Axis",
    "AxisParameters",
    "Body",
    "ServoAxis",
    "ServoParameters",
    "Topology",
]


class Body(NamedTuple):
    """One body of an axis: its name (the MJCF's is ``<axis>_<name>``), the index of the body
    it rides on (None for the carriage, body 0) and its fixed mass in kg (None: fitted)."""

    name: str
    parent: int | None
    mass: float | None


@dataclass(frozen=True)
class Topology:
    """An axis's bodies (body 0 the carriage), the index of the measured body, the drive's
    first-order lag (s) and whether the drive acts through a tendon reading the quill."""

    bodies: tuple[Body, ...]
    measured: int
    lag: float
    drive_tendon: bool = False

    def carried_mass(self, free: dict[str, float]) -> float:
        """The axis's mass in all (kg), with ``free`` the fitted masses by MJCF body name:
        the carriage first, then the other bodies in order."""
        total = 0.0
        for body in self.bodies:
            total += body.mass if body.mass is not None else free[body.name]
        return total


# The measured body (X's bridge, Y's head) carries the axes mounted on it: 15 kg and 4 kg in
# all (models/README.md); the carriages are chosen (X 20 kg, Y 3 kg, Z 1.5 kg).
TOPOLOGY: dict[str, Topology] = {
    # The measured body (bridge) on a frame that also carries a tuned absorber: the absorber
    # gives the complex zeros, the frame's spring and damper the real zero.
    "x": Topology(
        bodies=(
            Body("x_carriage", None, 20.0),
            Body("x_frame", 0, None),
            Body("x_bridge", 1, 15.0),
            Body("x_absorber", 1, None),
        ),
        measured=2,
        lag=AXIS_MODELS["x"].delay,
    ),
    "y": Topology(
        bodies=(
            Body("y_carriage", None, 3.0),
            Body("y_head", 0, 4.0),
            Body("y_absorber_a", 1, None),
            Body("y_absorber_b", 1, None),
        ),
        measured=1,
        lag=AXIS_MODELS["y"].delay,
    ),
    "z": Topology(
        bodies=(Body("z_carriage", None, 1.5), Body("z_quill", 0, None)),
        measured=1,
        lag=AXIS_MODELS["z"].delay,
        drive_tendon=True,
    ),
}

# --- The servo drives' bounds (models/gantry-servo.xml) -----------------------------------------

# Z's carriage carries its motor's rotor inertia reflected through the ball screw,
# J (2 pi / lead)^2 (the motor and screw of gantry_sim.rig.servo): 6.24 kg, in kg along each axis.
SERVO_ARMATURE = {
    "x": 0.0,
    "y": 0.0,
    "z": Z_ROTOR_INERTIA_KG_M2 * (2 * math.pi / Z_SCREW_LEAD_M) ** 2,
}
SERVO_BANDWIDTH_HZ = 300.0  # kv / moving mass <= 2 pi this, Hz
# What the servo scene's physics step resolves. The velocity loop's time constant over the
# carriage alone (plus Z's rotor), m_c / kv, is at least SERVO_LOOP_TAU_S: two physics steps,
# so that the force the loop makes at each 10 ms command step is resolved. Its integral corner
# leaves the carriage-only loop at least critically damped, ki <= kv^2 / (4 m_c). Each flexible
# body's mode, sqrt(k / m), is at most SERVO_MODE_MAX_HZ, and its damping ratio
# d / (2 sqrt(k m)) at least SERVO_MODE_MIN_ZETA: no mode the step cannot resolve, none left
# undamped.
SERVO_TIMESTEP = 0.0005  # s: the servo scene's physics step (gantry-servo.xml's <option>)
SERVO_LOOP_TAU_S = 2 * SERVO_TIMESTEP
SERVO_MODE_MAX_HZ = 200.0
SERVO_MODE_MIN_ZETA = 0.02
SERVO_MASS_BOUNDS = {"x": (0.5, 40.0), "y": (0.2, 3.0), "z": (0.02, 0.3)}  # kg, free bodies
SERVO_STIFFNESS_MIN = {"x": 1.0, "y": 1.0, "z": 20.0}  # N/m: Z's quill held by a spring


class AxisParameters(NamedTuple):
    """An ideal-damper axis's figures: the servo's velocity feedback ``kv`` (N s/m) and force
    per volt ``kf`` (N/V); per body its mass (kg), and the stiffness (N/m) and damping (N s/m)
    of its joint (the carriage's damping is ``kv``); the measured position's and the drive
    tendon's coefficients on the joints."""

    kv: float
    kf: float
    masses: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    measured: np.ndarray
    drive: np.ndarray


class ServoParameters(NamedTuple):
    """A servo axis's figures: the PI velocity loop's ``kv`` (N s/m) and ``ki`` (N/m); per body
    its mass (kg), and the stiffness (N/m) and damping (N s/m) of its joint (the carriage's
    are 0); the measured position's and the drive tendon's coefficients on the joints."""

    kv: float
    ki: float
    masses: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    measured: np.ndarray
    drive: np.ndarray


class Axis:
    """An axis of ``topology`` with the ideal-damper drive, force ``kf act - kv v``.

    Parameters
    ----------
    topology : Topology
        The axis's bodies, measured body, drive lag and drive tendon.
    """

    def __init__(self, topology: Topology) -> None:
        self.topology = topology
        bodies = topology.bodies
        n = len(bodies)
        # J[i, j] = 1 if joint j is on body i's path from the frame: body i's position.
        self.J = np.zeros((n, n))
        for i, body in enumerate(bodies):
            self.J[i, i] = 1.0
            p = body.parent
            while p is not None:
                self.J[i, p] = 1.0
                p = bodies[p].parent
        self.out = self.J[topology.measured].copy()
        self.drive_tendon = topology.drive_tendon
        self.free_mass = [i for i, body in enumerate(bodies) if body.mass is None]

    @property
    def size(self) -> int:
        """The length of a parameter vector ``theta``."""
        return 2 + len(self.free_mass) + 2 * (len(self.topology.bodies) - 1) + self.drive_tendon

    def mass_index(self, k: int) -> int:
        """The index in ``theta`` of the ``k``-th free mass."""
        return 2 + k

    def stiffness_index(self, j: int) -> int:
        """The index in ``theta`` of body ``j``'s stiffness (j >= 1); its damping follows."""
        return 2 + len(self.free_mass) + 2 * (j - 1)

    def _split(self, theta):
        """exp(theta) as (first two gains, masses, stiffness, damping, drive)."""
        v = np.exp(theta)
        bodies = self.topology.bodies
        n = len(bodies)
        masses = np.array([b.mass if b.mass is not None else 0.0 for b in bodies])
        rest = list(v[2:])
        for i in self.free_mass:
            masses[i] = rest.pop(0)
        k = np.zeros(n)
        d = np.zeros(n)
        for i in range(1, n):
            k[i], d[i] = rest.pop(0), rest.pop(0)
        drive = np.zeros(n)
        drive[0] = 1.0
        if self.drive_tendon:  # the drive tendon's coefficient on joint 1 (any sign)
            drive[1] = np.log(rest.pop(0))
        return v[0], v[1], masses, k, d, drive

    def unpack(self, theta) -> AxisParameters:
        """The figures of the parameter vector ``theta`` (logarithms, see the module)."""
        kv, kf, masses, k, d, drive = self._split(theta)
        d[0] = kv
        return AxisParameters(kv, kf, masses, k, d, self.out.copy(), drive)

    def response(self, theta, w) -> np.ndarray:
        """The continuous response from drive volts to measured metres (m/V, complex) at
        angular frequencies ``w`` (rad/s) of the axis with parameters ``theta``."""
        p = self.unpack(theta)
        M = self.J.T @ np.diag(p.masses) @ self.J
        s = 1j * w
        d = p.damping.copy()
        d[0] = 0.0
        Cd = np.diag(d) + p.kv * np.outer(p.drive, p.drive)  # velocity feedback on the tendon
        A = M[None] * (s * s)[:, None, None] + Cd[None] * s[:, None, None] + np.diag(p.stiffness)
        B = p.kf * p.drive
        x = np.linalg.solve(A, np.broadcast_to(B, (len(w), len(B)))[..., None])[..., 0]
        return (x @ p.measured) / (1.0 + s * self.topology.lag)


class ServoAxis(Axis):
    """An axis of ``topology`` with a PI velocity loop on its drive line,
    F = kv (Kvc L(s) u - v_d) + ki (Kvc u / s - x_d), L(s) = 1 / (1 + s lag).

    Parameters
    ----------
    topology : Topology
        The axis's bodies, measured body, drive lag and drive tendon.
    kvc : float
        The velocity constant Kvc, (m/s)/V: the axis's DC velocity gain.
    armature : float
        The inertia the carriage carries besides its mass (Z's rotor), kg.
    """

    def __init__(self, topology: Topology, kvc: float, armature: float) -> None:
        super().__init__(topology)
        self.kvc, self.armature = kvc, armature

    def unpack(self, theta) -> ServoParameters:
        """The figures of the parameter vector ``theta`` (logarithms, see the module)."""
        kv, ki, masses, k, d, drive = self._split(theta)
        return ServoParameters(kv, ki, masses, k, d, self.out.copy(), drive)

    def response(self, theta, w) -> np.ndarray:
        """The continuous response from drive volts to measured metres (m/V, complex) at
        angular frequencies ``w`` (rad/s) of the axis with parameters ``theta``."""
        p = self.unpack(theta)
        M = self.J.T @ np.diag(p.masses) @ self.J
        M[0, 0] += self.armature
        s = 1j * w
        bb = np.outer(p.drive, p.drive)
        A = (
            M[None] * (s * s)[:, None, None]
            + (np.diag(p.damping) + p.kv * bb)[None] * s[:, None, None]
            + (np.diag(p.stiffness) + p.ki * bb)[None]
        )
        lag = 1.0 / (1.0 + s * self.topology.lag)
        u = self.kvc * (p.kv * lag + p.ki / s)
        x = np.linalg.solve(A, (u[:, None] * p.drive[None])[..., None])[..., 0]
        return x @ p.measured
