"""The rig parameters on :class:`GantryPhysics`'s compiled model, for robustness studies:
where each parameter of the catalogue (:mod:`gantry_sim.rig.parameters`, its names, units
and rules) lives in the model, its nominal values, and setting, scaling and restoring them.

Per axis ``a``: ``a.drive_gain`` is the drive's command gain: on the servo drives its
velocity constant Kvc, the command gain of both parts of its PI loop, so that it scales the
gainprm[0] of ``<a>_drive`` (kv Kvc) and of ``<a>_drive_i`` (ki Kvc) together, the loop
gains kv and ki unchanged; on the ideal-damper drives its force per volt kf, the actuator's
gainprm[0], its velocity feedback kv unchanged, so that its velocity constant kf/kv scales
with it. ``a.mass`` is each moving body of the axis, the bodies on its joints (their
rotational inertia scales with them); ``a.stiffness`` and ``a.damping`` each flexible joint
of the axis, every joint but the carriage. On the servo drives only: ``a.velocity_kv`` (the
velocity loop's proportional gain kv: ``<a>_drive``'s gainprm[0] and -biasprm[2] together,
Kvc unchanged), ``a.velocity_ki`` (its integral gain ki: ``<a>_drive_i``'s gainprm[0] and
-biasprm[1] together, Kvc unchanged; 0 turns the integral part off), ``a.peak_force`` and
``a.continuous_force`` (the ratings: the axis's I^2 t fold-back, its ThermalLimit, and its
drive tendon's actuatorfrcrange follow them; a peak rating at or below the continuous one
leaves nothing to fold back). The servo's nominal Kvc is its proportional part's gainprm[0]
/ kv (its integral part's gainprm[0] / ki agrees to the MJCF's 6 digits); the actuators'
values are their nominal ones times the ratios of the parameters they are the product of to
their nominal values, so the nominal parameters give the compiled model back bit for bit.
Values are arrays, one entry per body or joint (one for a drive's), in model order. The
nominal values are the compiled model's as first read by one of these methods (the
gripper's without a payload; the ratings gantry_sim.rig.servo.DRIVES's).

:class:`RigParameters` is a part of :class:`gantry_sim.rig.physics.GantryPhysics`; its
state (``_rig_parameter_sites``, ``_rig_nominal``, ``_rig_inertia``, ``_servo_now``,
``_servo_nominal``) is made on first use.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import NamedTuple

import mujoco
import numpy as np

from ..mjcf import AXES
from ..parameters import (
    RIG_PARAMETERS,
    SERVO_LOOP_PARAMETERS,
    SERVO_RIG_PARAMETERS,
    rig_parameter_record,
)
from ..servo import ServoDrive
from .drives import UNLIMITED_FORCE_N, integrators

__all__ = ["NominalServo", "RigParameters", "RigSite", "ServoGains"]


class RigSite(NamedTuple):
    """Where a rig parameter lives in the model: the name of the ``MjModel`` array, the
    indices into it and the column (``None``: the whole rows). A servo drive's parameter:
    ``array`` None, ``ids`` [its axis's index in AXES]."""

    array: str | None
    ids: list[int]
    column: int | None


class ServoGains(NamedTuple):
    """A servo drive's actuator values: its proportional part's gain (N/V) and velocity
    bias (N s/m), its integral part's gain (N/(V s)) and position bias (N/m)."""

    gain: float
    velocity_bias: float
    integral_gain: float
    position_bias: float


class NominalServo(NamedTuple):
    """A servo drive's nominal actuator values and ratings, which its parameters scale."""

    gains: ServoGains
    drive: ServoDrive


class RigParameters:
    """The rig parameters' part of :class:`gantry_sim.rig.physics.GantryPhysics`."""

    RIG_PARAMETERS: tuple[str, ...] = RIG_PARAMETERS
    SERVO_RIG_PARAMETERS: frozenset[str] = SERVO_RIG_PARAMETERS
    SERVO_LOOP_PARAMETERS: tuple[str, ...] = SERVO_LOOP_PARAMETERS

    @property
    def rig_parameters(self) -> tuple[str, ...]:
        """The names of this physics' rig parameters (the servo drives': all of
        :attr:`RIG_PARAMETERS`; the ideal-damper drives': those but
        :attr:`SERVO_RIG_PARAMETERS`)."""
        if self._servo:
            return self.RIG_PARAMETERS
        return tuple(n for n in self.RIG_PARAMETERS if n not in self.SERVO_RIG_PARAMETERS)

    def _rig_sites(self) -> dict[str, RigSite]:
        """name -> its :class:`RigSite`, with the nominal values taken on first use."""
        sites = self.__dict__.get("_rig_parameter_sites")
        if sites is not None:
            return sites
        m = self.model
        obj = mujoco.mjtObj
        sites = {}
        for a in AXES:
            carriage = mujoco.mj_name2id(m, obj.mjOBJ_JOINT, f"{a}_carriage")
            joints = [
                j
                for j in range(m.njnt)
                if (mujoco.mj_id2name(m, obj.mjOBJ_JOINT, j) or "").startswith(f"{a}_")
            ]
            flexible = [j for j in joints if j != carriage]
            bodies = sorted({int(m.jnt_bodyid[j]) for j in joints})
            sites[f"{a}.drive_gain"] = RigSite("actuator_gainprm", [self._actuator[a]], 0)
            sites[f"{a}.mass"] = RigSite("body_mass", bodies, None)
            sites[f"{a}.stiffness"] = RigSite("jnt_stiffness", flexible, None)
            dofs = [int(m.jnt_dofadr[j]) for j in flexible]
            sites[f"{a}.damping"] = RigSite("dof_damping", dofs, None)
        # The servo drives: their parameters now, and what they scale: the actuators' nominal
        # values (the proportional part's gain and velocity bias, the integral part's gain and
        # position bias) and the nominal ratings.
        self._servo_now: dict[str, np.ndarray] = {}
        self._servo_nominal: dict[str, NominalServo] = {}
        for j, (a, p, i, _, thermal) in enumerate(self._servo):
            gains = ServoGains(
                float(m.actuator_gainprm[p, 0]),
                float(m.actuator_biasprm[p, 2]),
                float(m.actuator_gainprm[i, 0]),
                float(m.actuator_biasprm[i, 1]),
            )
            self._servo_nominal[a] = NominalServo(gains, thermal.drive)
            kv = -gains.velocity_bias
            values = {
                "drive_gain": gains.gain / kv,
                "velocity_kv": kv,
                "velocity_ki": -gains.position_bias,
                "peak_force": thermal.drive.peak_force_n,
                "continuous_force": thermal.drive.continuous_force_n,
            }
            for what, v in values.items():
                sites[f"{a}.{what}"] = RigSite(None, [j], None)
                self._servo_now[f"{a}.{what}"] = np.array([v])
        self._rig_parameter_sites = sites
        self._rig_nominal = {name: self.rig_parameter(name) for name in sites}
        self._rig_inertia = {
            b: m.body_inertia[b].copy() for a in AXES for b in sites[f"{a}.mass"].ids
        }
        return sites

    def _rig_site(self, name: str) -> RigSite:
        sites = self._rig_sites()
        if name not in sites:
            if name in self.SERVO_RIG_PARAMETERS:
                raise ValueError(
                    f"rig parameter {name!r} exists only on the servo drives ([rig] drive = "
                    f'"servo"); {self.path.name} has the ideal-damper drives'
                )
            raise ValueError(
                f"rig parameter {name!r} is unknown; known: {', '.join(self.rig_parameters)}"
            )
        return sites[name]

    def rig_parameter(self, name: str) -> np.ndarray:
        """The values of rig parameter ``name`` now (a copy; one per body or joint; the
        gripper's mass without a payload), in :meth:`rig_parameter_unit`."""
        array, ids, column = self._rig_site(name)
        if array is None:
            return self._servo_now[name].copy()
        values = getattr(self.model, array)
        out = np.array(values[ids, column] if column is not None else values[ids], dtype=float)
        if array == "body_mass" and self._gripper_body in ids:
            out[ids.index(self._gripper_body)] = self._gripper_mass
        return out

    def nominal_rig_parameter(self, name: str) -> np.ndarray:
        """The nominal values of rig parameter ``name`` (a copy)."""
        self._rig_site(name)
        return self._rig_nominal[name].copy()

    def rig_parameter_unit(self, name: str) -> str:
        """The unit of rig parameter ``name``'s values on this physics (``a.drive_gain``:
        (m/s)/V on the servo drives, N/V on the ideal-damper drives)."""
        self._rig_site(name)
        return rig_parameter_record(name).unit_on(bool(self._servo))

    def set_rig_parameter(self, name: str, values) -> None:
        """Set rig parameter ``name`` to ``values`` (one number for all its bodies or joints,
        or one each, in :meth:`rig_parameter_unit`).

        A mass takes its bodies' rotational inertia along, in proportion; the gripper's mass
        is the one a payload (:meth:`set_payload`) adds to.

        Raises
        ------
        ValueError
            ``name`` is not a rig parameter of this physics; a value is not finite or breaks
            the parameter's rule in the catalogue (:mod:`gantry_sim.rig.parameters`: >= 0
            for a damping or a velocity loop's integral gain, > 0 for the others, a rating
            within [MIN_RATING_N, MAX_RATING_N)); or a servo drive's Kvc, kv and ki would
            leave its actuators' gains and biases not finite or zero (the integral part's
            may be zero with ki).
        """
        array, ids, column = self._rig_site(name)
        nominal = self._rig_nominal[name]
        v = np.broadcast_to(np.asarray(values, dtype=float), nominal.shape).copy()
        _, _, what = name.partition(".")
        record = rig_parameter_record(name)
        if not record.domain.admits_all(v):
            raise ValueError(
                f"rig parameter {name} must be finite and {record.domain}; got {v.tolist()}"
            )
        if record.limits is not None:
            low, high = record.limits
            if not (np.all(v >= low) and np.all(v < high)):
                unit = self.rig_parameter_unit(name)
                raise ValueError(
                    f"rig parameter {name} = {v.tolist()} {unit}: {record.why}, so each must "
                    f"lie in [{low:g}, {high:g}) {unit}"
                )
        if array is None:
            self._set_servo_parameter(name, v)
            return
        m = self.model
        target = getattr(m, array)
        if column is not None:
            target[ids, column] = v
        elif what == "mass":
            g = self._gripper_body
            payload = float(m.body_mass[g]) - self._gripper_mass if g in ids else 0.0
            for b, mass, base in zip(ids, v, nominal, strict=True):
                m.body_mass[b] = mass
                m.body_inertia[b] = self._rig_inertia[b] * (mass / base)
            if g in ids:
                self._gripper_mass = float(v[ids.index(g)])
                self.set_payload(payload if payload > 1e-12 else 0.0)
        else:
            target[ids] = v

    def _set_servo_parameter(self, name: str, v: np.ndarray) -> None:
        a = name.partition(".")[0]
        now = dict(self._servo_now)
        now[name] = v.copy()
        model = self._servo_model(a, now)
        gain, bias, gain_i, bias_i = model
        off = now[f"{a}.velocity_ki"][0] == 0.0  # no integral part
        if not (
            all(math.isfinite(x) for x in model)
            and gain > 0.0
            and bias < 0.0
            and (off or (gain_i > 0.0 and bias_i < 0.0))
        ):
            raise ValueError(
                f"rig parameter {name} = {v[0]:g} {self.rig_parameter_unit(name)} would make "
                f"the {a} servo drive's proportional part's gain kv Kvc {gain:g} N/V and "
                f"velocity bias -kv {bias:g} N s/m, its integral part's gain ki Kvc {gain_i:g} "
                f"N/V and position bias -ki {bias_i:g} N/m: each must be a finite number, "
                "nonzero (the integral part's unless ki is 0)"
            )
        self._servo_now = now
        self._apply_servo(a, model)

    def _servo_model(self, a: str, now: dict) -> ServoGains:
        """Axis ``a``'s actuator values for the servo parameters ``now``: each nominal value
        times the ratios of the parameters it is the product of to their nominal values (all
        1.0 at the nominal parameters: the nominal values bit for bit)."""
        gain, bias, gain_i, bias_i = self._servo_nominal[a].gains
        nominal = self._rig_nominal
        # Python floats: a product or ratio out of range is inf, quietly (then refused)
        r = {
            k: float(now[f"{a}.{k}"][0]) / float(nominal[f"{a}.{k}"][0])
            for k in SERVO_LOOP_PARAMETERS
        }
        command, kv, ki = r["drive_gain"], r["velocity_kv"], r["velocity_ki"]
        return ServoGains(gain * command * kv, bias * kv, gain_i * command * ki, bias_i * ki)

    def _apply_servo(self, a: str, model: ServoGains) -> None:
        """Write axis ``a``'s actuator values ``model`` and its ratings now (its
        ThermalLimit's, its drive tendon's force range)."""
        m = self.model
        _, p, i, tendon, thermal = self._servo[AXES.index(a)]
        m.actuator_gainprm[p, 0], m.actuator_biasprm[p, 2] = model.gain, model.velocity_bias
        m.actuator_gainprm[i, 0] = model.integral_gain
        m.actuator_biasprm[i, 1] = model.position_bias
        drive = self._servo_nominal[a].drive
        peak = float(self._servo_now[f"{a}.peak_force"][0])
        continuous = float(self._servo_now[f"{a}.continuous_force"][0])
        if (peak, continuous) != (drive.peak_force_n, drive.continuous_force_n):
            drive = replace(drive, peak_force_n=peak, continuous_force_n=continuous)
        thermal.rate(drive)
        limit = thermal.limit if self._force_limited else UNLIMITED_FORCE_N
        m.tendon_actfrcrange[tendon] = (-limit, limit)
        self._windup = integrators(m, self._servo)  # the anti-windup's gains follow
        self._configure_native()

    def scale_rig_parameter(self, name: str, factor: float) -> None:
        """Set rig parameter ``name`` to ``factor`` times its nominal values."""
        self._rig_site(name)
        self.set_rig_parameter(name, self._rig_nominal[name] * factor)

    def restore_rig_parameters(self) -> None:
        """Every rig parameter back to its nominal values (bit for bit)."""
        sites = self._rig_sites()
        for name, site in sites.items():
            if site.array is None:
                self._servo_now[name] = self._rig_nominal[name].copy()
            else:
                self.set_rig_parameter(name, self._rig_nominal[name])
        for s in self._servo:
            self._apply_servo(s.axis, self._servo_model(s.axis, self._servo_now))
