"""The MuJoCo gantry: the one module that knows MuJoCo indices.

Everything else asks by axis name (``"x"``, ``"y"``, ``"z"``) or part number, the way
dm_control's suites give their ``Physics`` named accessors.
"""

from __future__ import annotations

import contextlib
import math
import operator
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import ClassVar

import mujoco
import numpy as np

from ..drives import DRIVE_CATALOGUE
from . import native
from .mjcf import AXES, MODEL_DIR, SCENE, SERVO_SCENE, drive_scene
from .servo import DEFAULT_DRIVE, DRIVES, ThermalLimit, quantize

__all__ = [
    "AXES",
    "MIN_TIMESTEP",
    "MODEL_DIR",
    "SCENE",
    "SERVO_SCENE",
    "GantryPhysics",
    "PhysicsDivergence",
]

_PARKED_HEIGHT = 0.5  # m: parked parts float here, gravity compensated, touching nothing
_WARNINGS = ("mjWARN_BADQACC", "mjWARN_BADQPOS", "mjWARN_BADQVEL")
# The rig parameters (GantryPhysics.RIG_PARAMETERS): per axis on either drives, and on the
# servo drives only; the servo's velocity loop's (its command gain and its two loop gains).
_COMMON_PARAMETERS = ("drive_gain", "mass", "stiffness", "damping")
_SERVO_PARAMETERS = ("velocity_kv", "velocity_ki", "peak_force", "continuous_force")
_LOOP = ("drive_gain", "velocity_kv", "velocity_ki")


# The servo drives' force range with their force limit off (set_drive_effects), N.
_UNLIMITED = 1e12


# N: the range of a servo rating a sweep or a scenario may set. The I^2 t budget squares
# the ratings, which must stay normal floating-point numbers, and below a micronewton the
# force limit's flags (a force within 1e-9 of the limit) would be read on subnormal numbers.
MIN_RATING_N = 1e-6
MAX_RATING_N = 1e150
# s: the finest physics step GantryPhysics(timestep=...) takes (a 10 ms control period of
# 10,000 steps; the convergence study goes down to 0.05 ms)
MIN_TIMESTEP = 1e-6


class PhysicsDivergence(RuntimeError):
    """The physics diverged (MuJoCo bad qacc/qpos/qvel or a non-finite state), or MuJoCo
    stopped it with an error (``axis`` None)."""

    def __init__(self, message: str, axis: str | None, time: float) -> None:
        super().__init__(message)
        self.axis = axis
        self.time = time


class GantryPhysics:
    """A compiled gantry scene with named access to axes, parts and the gripper.

    Parameters
    ----------
    path : str or Path, optional
        The MJCF scene (default: the default drives' packaged ``scene-servo.xml``;
        ``scene.xml`` has the ideal-damper drives; see :mod:`gantry_sim.rig.mjcf`). A scene
        whose axes have servo drives (an ``<axis>_drive_i`` actuator beside
        ``<axis>_drive``: ``scene-servo.xml``, :mod:`gantry_sim.rig.servo`) is stepped with
        their I^2 t fold-back, anti-windup and force statistics at the physics rate, and its
        commands pass through the 16-bit DAC. The physics-rate work (those, and the rig's
        ripple and Stribeck forces) runs in C where the extension is built
        (:mod:`gantry_sim.rig.native`, ``physics_backend``), else in this class's Python
        loop, the reference, with the same bits; ``GANTRY_PHYSICS=python`` selects it.
    timestep : float, optional
        The physics step (s) instead of the MJCF's (``scene-servo.xml``: 0.5 ms), for
        a study of the figures' convergence: at least :data:`MIN_TIMESTEP`; the control
        period must be a whole number of steps (:meth:`substeps`).
    """

    def __init__(self, path: str | Path | None = None, *, timestep: float | None = None) -> None:
        if path is None:  # the default drives' scene (gantry_sim.rig.servo.DEFAULT_DRIVE)
            path = drive_scene(DEFAULT_DRIVE)
        if timestep is not None:
            if not isinstance(timestep, float) or not math.isfinite(timestep):
                raise ValueError(f"timestep must be a finite float (s); got {timestep!r}")
            if not timestep >= MIN_TIMESTEP:
                raise ValueError(f"timestep must be at least {MIN_TIMESTEP:g} s; got {timestep!r}")
            timestep = float(timestep)
        self.path = Path(path)
        self.model = mujoco.MjModel.from_xml_path(str(self.path))
        self._step_given = timestep is not None
        if timestep is not None:  # a physics step other than the MJCF's (a convergence study)
            self.model.opt.timestep = timestep
        self.data = mujoco.MjData(self.model)
        m = self.model
        name = mujoco.mj_name2id
        obj = mujoco.mjtObj
        self._actuator = {a: name(m, obj.mjOBJ_ACTUATOR, f"{a}_drive") for a in AXES}
        self._sensor = {
            a: int(m.sensor_adr[name(m, obj.mjOBJ_SENSOR, f"{a}_position")]) for a in AXES
        }
        carriage = {a: name(m, obj.mjOBJ_JOINT, f"{a}_carriage") for a in AXES}
        self._carriage_qpos = [int(m.jnt_qposadr[carriage[a]]) for a in AXES]
        self._carriage_dof = {a: int(m.jnt_dofadr[carriage[a]]) for a in AXES}
        self._belt = name(m, obj.mjOBJ_GEOM, "conveyor_belt")
        self._belt_speed0 = float(m.geom_surfacevel[self._belt, 0])  # the MJCF's, for reset
        self._nominal_belt_speed = float(m.geom_surfacevel[self._belt][0])
        self._rate_items: tuple = ()  # the axes' physics-rate forces (ripple, Stribeck)
        self._axis_rigs: dict = {}
        self._travel = {
            a: (float(m.jnt_range[j][0]), float(m.jnt_range[j][1]))
            if m.jnt_limited[j]
            else (-math.inf, math.inf)
            for a, j in carriage.items()
        }
        self._stops = tuple(v for a in AXES for v in self._travel[a])  # (lo, hi) per axis
        self._axis_dofs = {a: [] for a in AXES}
        for j in range(m.njnt):
            jname = mujoco.mj_id2name(m, obj.mjOBJ_JOINT, j) or ""
            axis, sep, _ = jname.partition("_")
            if sep and axis in self._axis_dofs:  # an axis's joint: <axis>_carriage, <axis>_...
                self._axis_dofs[axis].append(int(m.jnt_dofadr[j]))
        self.parts = []
        while name(m, obj.mjOBJ_BODY, f"part_{len(self.parts)}") >= 0:
            i = len(self.parts)
            body = name(m, obj.mjOBJ_BODY, f"part_{i}")
            joint = name(m, obj.mjOBJ_JOINT, f"part_{i}_free")
            self.parts.append(
                {
                    "body": body,
                    "qpos": int(m.jnt_qposadr[joint]),
                    "dof": int(m.jnt_dofadr[joint]),
                    "weld": name(m, obj.mjOBJ_EQUALITY, f"grasp_{i}"),
                    "parked": m.body_pos[body].copy(),
                }
            )
        self._gripper_body = name(m, obj.mjOBJ_BODY, "z_carriage")
        self._gripper_site = name(m, obj.mjOBJ_SITE, "gripper")
        self._gripper_mass = float(m.body_mass[self._gripper_body])
        self._arrival_site = name(m, obj.mjOBJ_SITE, "part_arrival")
        self._bin_site = name(m, obj.mjOBJ_SITE, "bin_center")
        self._home = name(m, obj.mjOBJ_KEY, "home")
        ids = sorted({int(b) for b in m.geom_bodyid if b != 0 and m.body_mocapid[b] < 0})
        # A contiguous run of bodies (the usual case) is read as a slice: 10x cheaper.
        contiguous = ids == list(range(ids[0], ids[-1] + 1))
        self._scene_ids = slice(ids[0], ids[-1] + 1) if contiguous else np.array(ids)
        self._scene_list = ids
        # Live views of what is read and written each period, as memoryviews: an attribute
        # of MjData is a new array each time it is read (0.2 us), and a memoryview reads and
        # writes one float twice as fast as an array.
        self._ctrl = memoryview(self.data.ctrl)
        self._qpos = memoryview(self.data.qpos)  # the state, for the per-period checks
        sensordata = memoryview(self.data.sensordata)
        adr = [self._sensor[a] for a in AXES]
        if type(self).position is not GantryPhysics.position:  # a subclass's own readings
            self._read_positions = lambda: [self.position(a) for a in AXES]
        elif adr == list(range(m.nsensordata)):  # the scene's sensors are the three axes'
            self._read_positions = sensordata.tolist
        else:
            pick = operator.itemgetter(*adr)
            self._read_positions = lambda: list(pick(sensordata.tolist()))
        self._warning_stats = [self.data.warning[getattr(mujoco.mjtWarning, w)] for w in _WARNINGS]
        self._scratch = mujoco.MjData(m)  # for poses computed from a recorded state
        self._servo = self._servo_drives()
        self._servo_ctrl = {a: (p, i) for a, p, i, _, _ in self._servo}  # set_drive's
        self._thermals = tuple(t for *_, t in self._servo)  # their folded flags: folded_back
        self._windup = self._integrators()
        self._force_limited = True  # the servo drives' force limit (set_drive_effects)
        self._dac = True  # the servo drives' DAC quantization
        self._stats: list = []  # the servo drives' statistics (none without them)
        self._limit_flags: tuple = ()
        self._folded: tuple = ()
        # The physics-rate loop: in C (gantry_sim.rig.native) or the Python reference.
        self.physics_backend = native.physics_backend()
        self._stepper = None
        if self.physics_backend == "native":
            # Per servo drive (at least one row): gantry_sim.rig._cphysics's state columns,
            # its heat, folded flag, statistics and force-limit flag.
            self._drive_state = np.zeros((max(len(self._servo), 1), native.STATE_COLUMNS))
            self._stepper = native.stepper(self.model, self.data, self._drive_state, ())
        self.reset()

    def _servo_drives(self) -> tuple:
        """Per axis (in AXES order) of a servo scene: (axis, proportional actuator, integral
        actuator, drive tendon, ThermalLimit); () for the ideal-damper drives."""
        m = self.model
        obj = mujoco.mjtObj
        ids = {a: mujoco.mj_name2id(m, obj.mjOBJ_ACTUATOR, f"{a}_drive_i") for a in AXES}
        if all(i < 0 for i in ids.values()):
            return ()
        out = []
        for a in AXES:
            p, i = self._actuator[a], ids[a]
            tendon = int(m.actuator_trnid[p, 0])
            if (
                i < 0
                or m.actuator_trntype[p] != mujoco.mjtTrn.mjTRN_TENDON
                or int(m.actuator_trnid[i, 0]) != tendon
                or not m.tendon_actfrclimited[tendon]
            ):
                raise ValueError(
                    f"{self.path.name}: the servo drive of axis {a} must be the actuators "
                    f"{a}_drive and {a}_drive_i on one force-limited tendon"
                )
            peak = DRIVES[a].peak_force_n
            lo, hi = (float(v) for v in m.tendon_actfrcrange[tendon])
            if not (lo == -peak and hi == peak):
                raise ValueError(
                    f"{self.path.name}: the {a} drive tendon's actuatorfrcrange {lo} {hi} N "
                    f"must be the drive's peak rating +-{peak} N (gantry_sim.rig.servo)"
                )
            out.append((a, p, i, tendon, ThermalLimit(DRIVES[a])))
        return tuple(out)

    def _integrators(self) -> list:
        """Per servo axis, what the anti-windup needs of its integral actuator: (its
        activation's address, gain N/(V s), position bias N/m, the drive tendon's joints as
        (qpos address, coefficient))."""
        m = self.model
        out = []
        for _, _, i, tendon, _ in self._servo:
            start, n = int(m.tendon_adr[tendon]), int(m.tendon_num[tendon])
            joints = [
                (int(m.jnt_qposadr[m.wrap_objid[w]]), float(m.wrap_prm[w]))
                for w in range(start, start + n)
            ]
            out.append(
                (
                    int(m.actuator_actadr[i]),
                    float(m.actuator_gainprm[i, 0]),
                    float(m.actuator_biasprm[i, 1]),
                    joints,
                )
            )
        return out

    # -- the servo drives (gantry_sim.rig.servo) ------------------------------------------
    @property
    def servo(self) -> bool:
        """Are the axes driven by servo amplifiers (force-limited PI velocity loops)?"""
        return bool(self._servo)

    @property
    def drive(self) -> str:
        """The scene's kind of drive, as a scenario's ``[rig] drive`` names it
        (:data:`gantry_sim.drives.DRIVE_CATALOGUE`): ``"servo"`` where the axes have servo
        drives, else ``"ideal-damper"``."""
        servo = bool(self._servo)
        return next(d.name for d in DRIVE_CATALOGUE.values() if d.servo == servo)

    def set_drive_effects(self, *, force_limit: bool = True, dac: bool = True) -> None:
        """Turn the servo drives' nonlinear parts on or off, for a study of each effect
        alone: ``force_limit`` the peak rating, the I^2 t fold-back and the anti-windup (off:
        the PI loop's force unbounded), ``dac`` the command's 16-bit quantization (off: the
        command as given). Both are on unless set here; :meth:`reset` keeps the setting.
        Without servo drives both must stay on (the ideal-damper drives have neither)."""
        for name, value in (("force_limit", force_limit), ("dac", dac)):
            if not isinstance(value, bool):
                raise TypeError(f"{name} must be True or False; got {value!r}")
        if not self._servo and not (force_limit and dac):
            raise ValueError(
                f"{self.path.name} has the ideal-damper drives: no force limit or DAC to turn off"
            )
        self._force_limited, self._dac = force_limit, dac
        if self._servo:
            self._reset_drive_stats()

    @property
    def drive_effects(self) -> dict[str, bool]:
        """The servo drives' nonlinear parts now (:meth:`set_drive_effects`)."""
        return {"force_limit": self._force_limited, "dac": self._dac}

    def _reset_drive_stats(self) -> None:
        n = len(self._servo)
        # per axis: steps, sum of F^2, peak |F|, steps at the force limit, peak I^2 t use
        self._stats = [[0, 0.0, 0.0, 0, 0.0] for _ in range(n)]
        self._folded = (False,) * n  # folded_back(): each ThermalLimit's, after reset
        self._limit_flags = (False,) * n  # at the force limit in the last step() call
        for _, _, _, tendon, thermal in self._servo:
            thermal.reset()
            limit = thermal.limit if self._force_limited else _UNLIMITED
            self.model.tendon_actfrcrange[tendon] = (-limit, limit)
        if self._stepper is not None:
            self._drive_state[:] = 0.0
            self._configure_native()

    def _configure_native(self) -> None:
        """Hand the C stepper the rig's physics-rate forces and the servo drives' figures as
        they are now (after every change of them)."""
        if self._stepper is None:
            return
        drives = []
        for (_, p, i, tendon, thermal), (adr, gain, bias, joints) in zip(
            self._servo, self._windup, strict=True
        ):
            d = thermal.drive
            row = [int(p), int(i), int(tendon), adr, gain, bias, float(thermal.capacity)]
            row += [
                float(thermal.continuous_squared),
                float(d.peak_force_n),
                float(d.continuous_force_n),
            ]
            row.append(float(thermal.release))
            for qadr, coef in joints:
                row += [qadr, coef]
            drives.append(row)
        rate = [
            (qadr, dof, float(r), float(k), float(c), float(st), float(iv))
            for qadr, dof, r, k, c, st, iv in self._rate_items
        ]
        self._stepper.configure(rate, drives, self._force_limited)

    def motor_force(self, axis: str) -> float:
        """The servo's motor force (N) along ``axis`` in the last physics step (after the
        clamp to the force limit)."""
        _, p, i, _, _ = self._servo[AXES.index(axis)]
        f = self.data.actuator_force
        return float(f[p] + f[i])

    def force_limit(self, axis: str) -> float:
        """The servo's force limit (N) now: the peak rating, or the continuous one while
        folded back."""
        return self._servo[AXES.index(axis)][4].limit

    def drive_ratings(self) -> dict:
        """Per axis, its servo drive's ratings now (:class:`gantry_sim.rig.servo.ServoDrive`:
        ``DRIVES``'s, or what a sweep's ``a.peak_force``, ``a.continuous_force`` set). Empty
        without servo drives."""
        return {a: thermal.drive for a, _, _, _, thermal in self._servo}

    def take_drive_stats(self) -> dict[str, tuple]:
        """Per axis, since the last reset or the last call: (physics steps, sum of F^2
        (N^2), peak |F| (N), steps at the force limit, peak share of the I^2 t budget); the
        window starts anew (:func:`gantry_sim.rig.servo.drive_figures` sums windows). Empty
        without servo drives."""
        if self._stepper is not None:
            out = {}
            for (a, *_), row in zip(self._servo, self._drive_state.tolist(), strict=False):
                n, f2, peak, at, use = row[2:7]
                out[a] = (int(n), f2, peak, int(at), use)
            self._drive_state[:, 2:7] = 0.0
            return out
        out = {a: tuple(s) for (a, *_), s in zip(self._servo, self._stats, strict=True)}
        for s in self._stats:
            s[:] = [0, 0.0, 0.0, 0, 0.0]
        return out

    def at_force_limits(self) -> tuple[bool, ...]:
        """Per axis: was its motor force at its limit in a step of the last :meth:`step`?"""
        return self._limit_flags

    def folded_back(self) -> tuple[bool, ...]:
        """Per axis: is its force limit folded back to the continuous rating now?"""
        return self._folded  # its ThermalLimit's, read again when one changes its limit

    def _step_servo(self, n: int) -> None:
        """``n`` physics steps of the servo drives: each step's rig forces (ripple,
        Stribeck) set before it, and after it each motor's force accounted for: its I^2 t
        budget (the next step's force range) and its statistics."""
        m, d = self.model, self.data
        qpos, qvel, qfrc, loss = d.qpos, d.qvel, d.qfrc_applied, m.dof_frictionloss
        force, frcrange = d.actuator_force, m.tendon_actfrcrange
        items, sin, exp, step = self._rate_items, math.sin, math.exp, mujoco.mj_step
        h = m.opt.timestep
        act = d.act
        limited = self._force_limited
        drives = [
            (p, i, tendon, thermal, s, w)
            for (_, p, i, tendon, thermal), s, w in zip(
                self._servo, self._stats, self._windup, strict=True
            )
        ]
        flags = [False] * len(drives)
        folded = False  # a limit folded back or released
        for _ in range(n):
            for qadr, dof, ripple, wavenumber, coulomb, stribeck, inverse_vs in items:
                if ripple:
                    qfrc[dof] = ripple * sin(wavenumber * qpos[qadr])
                if stribeck:
                    v = float(qvel[dof]) * inverse_vs
                    loss[dof] = coulomb + stribeck * exp(-v * v)
            step(m, d)
            for j, (p, i, tendon, thermal, s, w) in enumerate(drives):
                f = float(force[p] + force[i])
                limit = thermal.limit if limited else math.inf
                f2 = f * f
                s[0] += 1
                s[1] += f2
                a = abs(f)
                if a > s[2]:
                    s[2] = a
                if a >= limit * (1.0 - 1e-9):
                    s[3] += 1
                    flags[j] = True
                    # Anti-windup: at the limit, the integral part's own force
                    # ki (Kvc integral(u) - q) is held within the limit, as a servo
                    # amplifier clamps its velocity loop's integrator.
                    adr, gain, bias, joints = w
                    length = 0.0
                    for qadr, coef in joints:
                        length += coef * qpos[qadr]
                    fi = gain * act[adr] + bias * length
                    if fi > limit:
                        act[adr] = (limit - bias * length) / gain
                    elif fi < -limit:
                        act[adr] = (-limit - bias * length) / gain
                if limited:
                    new = thermal.update(f, h)
                    if new != limit:
                        frcrange[tendon] = (-new, new)
                        folded = True
                else:  # no fold-back: the heat is still accounted for
                    thermal.accumulate(f, h)
                use = thermal.heat / thermal.capacity
                if use > s[4]:
                    s[4] = use
        self._limit_flags = tuple(flags)
        if folded:
            self._folded = tuple([t.folded for t in self._thermals])

    # -- time and stepping --------------------------------------------------------------
    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def substeps(self, control_dt: float) -> int:
        """Physics steps per control period; the period must be a whole number of them."""
        n = control_dt / self.timestep
        if n < 1 or abs(n - round(n)) > 1e-9 * n:
            raise ValueError(
                f"the control period {control_dt} s must be a whole multiple of the physics "
                f"timestep {self.timestep} s ("
                + (
                    "given as GantryPhysics's timestep"
                    if self._step_given
                    else f"set in {self.path.name}"
                )
                + ")"
            )
        return round(n)

    def copy(self) -> GantryPhysics:
        """A new physics of this one's scene and physics step, with what this class's methods
        set copied: the rig parameters (:meth:`set_rig_parameter`), the axes' rig effects
        (:meth:`set_axis_rig`) and the drive effects (:meth:`set_drive_effects`); at the
        ``home`` keyframe (:meth:`reset`). It shares no memory with this one, so that the two
        may step in threads of their own (the native physics releases the GIL in
        :meth:`open_loop`). Values written into ``model`` directly are not copied, nor is a
        subclass's own state (its class is kept; :meth:`GantryPhysics.__init__` builds it)."""
        new = GantryPhysics.__new__(type(self))
        GantryPhysics.__init__(new, self.path, timestep=self.timestep if self._step_given else None)
        if "_rig_parameter_sites" in self.__dict__:  # else every parameter is nominal
            for name in self.rig_parameters:
                values = self.rig_parameter(name)
                if not np.array_equal(values, self.nominal_rig_parameter(name)):
                    new.set_rig_parameter(name, values)
        for axis, rig in self._axis_rigs.items():
            new.set_axis_rig(axis, rig)
        if self._servo:
            new.set_drive_effects(**self.drive_effects)
        new.reset()
        return new

    def home_data(self) -> mujoco.MjData:
        """A new ``MjData`` of the model at the ``home`` keyframe, forwarded (for analyses
        that must leave this physics's own state alone)."""
        d = mujoco.MjData(self.model)
        mujoco.mj_resetDataKeyframe(self.model, d, self._home)
        mujoco.mj_forward(self.model, d)
        return d

    def reset(self) -> None:
        """The ``home`` keyframe: axes at zero, parts parked, grasps off, the belt at the
        MJCF's speed."""
        mujoco.mj_resetDataKeyframe(self.model, self.data, self._home)
        self.set_payload(0.0)
        self.set_belt_speed(self._belt_speed0)
        for _, dof, _, _, coulomb, stribeck, _ in self._rate_items:
            self.model.dof_frictionloss[dof] = coulomb + stribeck  # at rest
        self.data.eq_active[:] = 0
        for i in range(len(self.parts)):
            self.park(i)
        if self._servo:
            self._reset_drive_stats()
        self._warnings = self._warning_counts()
        self._warning_total = sum(self._warnings)
        mujoco.mj_forward(self.model, self.data)

    def step(self, n: int) -> None:
        """Advance ``n`` physics steps with the current drive inputs; raise on divergence.

        With an axis's force ripple or Stribeck friction on (:meth:`set_axis_rig`), their
        forces are updated before every physics step, from the state at its start."""
        m, d = self.model, self.data
        try:
            if self._stepper is not None:
                self._step_native(n)
            elif self._servo:
                self._step_servo(n)
            elif self._rate_items:
                self._step_with_forces(n)
            else:
                mujoco.mj_step(m, d, nstep=n)
        except (mujoco.FatalError, native.MuJoCoError) as exc:  # MuJoCo's mju_error
            raise PhysicsDivergence(
                f"MuJoCo stopped the physics at t = {self.time:.4f} s: {exc}", None, self.time
            ) from None
        # mj_step leaves sensordata at the state before its last timestep; recompute the
        # position sensors (kinematics, tendons) so that they read the current state.
        mujoco.mj_kinematics(m, d)
        mujoco.mj_tendon(m, d)
        mujoco.mj_sensorPos(m, d)
        # MuJoCo checks qpos, qvel and qacc for non-finite or huge values every step and
        # counts a warning (auto-reset is disabled in the model).
        w_pos, w_vel, w_acc = self._warning_stats
        if w_pos.number + w_vel.number + w_acc.number != self._warning_total:
            raise self._divergence(self._warning_counts())

    def open_loop(self, controls: np.ndarray) -> np.ndarray:
        """Step once per row of ``controls`` (n, nu), the drive inputs held over that
        physics step, from the current state; returns the sensor readings before each step
        (n, nsensordata). The same bits as setting ``data.ctrl`` and calling ``step(1)`` n
        times, with the per-call work done once (a frequency-response test steps 10^5
        times): the physics' divergence is checked at the end. The native physics runs the
        whole sequence in one call into C that releases the GIL, so that physics of their own
        (:meth:`copy`) step sequences in threads at once."""
        controls = np.asarray(controls, dtype=float)
        m, d = self.model, self.data
        if controls.ndim != 2 or controls.shape[1] != m.nu:
            raise ValueError(f"controls must be (steps, {m.nu}); got {controls.shape}")
        out = np.empty((controls.shape[0], m.nsensordata))
        if self._stepper is None:  # the Python physics: step by step, as ever
            for k, row in enumerate(controls):
                out[k] = d.sensordata
                d.ctrl[:] = row
                self.step(1)
            return out
        # In C, the GIL released: the same operations, one call for the whole sequence.
        try:
            self._stepper.open_loop(np.ascontiguousarray(controls), out, m.opt.timestep)
        except (mujoco.FatalError, native.MuJoCoError) as exc:
            raise PhysicsDivergence(
                f"MuJoCo stopped the physics at t = {self.time:.4f} s: {exc}", None, self.time
            ) from None
        finally:
            self._read_drive_state()
        if sum(self._warning_counts()) != self._warning_total:
            raise self._divergence(self._warning_counts())
        return out

    def _step_native(self, n: int) -> None:
        """:meth:`_step_servo` (or :meth:`_step_with_forces`) in C, with the same bits; the
        drives' flags and fold-back read back from its state."""
        try:
            self._stepper.step(n, self.model.opt.timestep)
        finally:  # also after an error part of the way: the state is what the steps left
            self._read_drive_state()

    def _read_drive_state(self) -> None:
        """The servo drives' flags and fold-back, from the native stepper's state."""
        if self._servo:
            rows = self._drive_state.tolist()
            self._limit_flags = tuple([r[7] != 0.0 for r in rows[: len(self._servo)]])
            for t, r in zip(self._thermals, rows, strict=False):
                t.heat = r[0]
                t.folded = r[1] != 0.0
            self._folded = tuple([t.folded for t in self._thermals])

    def _step_with_forces(self, n: int) -> None:
        m, d = self.model, self.data
        qpos, qvel, qfrc, loss = d.qpos, d.qvel, d.qfrc_applied, m.dof_frictionloss
        items, sin, exp, step = self._rate_items, math.sin, math.exp, mujoco.mj_step
        for _ in range(n):
            for qadr, dof, ripple, wavenumber, coulomb, stribeck, inverse_vs in items:
                if ripple:
                    qfrc[dof] = ripple * sin(wavenumber * qpos[qadr])
                if stribeck:
                    v = float(qvel[dof]) * inverse_vs  # a float: overflow is inf, quietly
                    loss[dof] = coulomb + stribeck * exp(-v * v)
            step(m, d)

    def _warning_counts(self) -> tuple[int, ...]:
        return tuple(w.number for w in self._warning_stats)

    def _divergence(self, counts) -> PhysicsDivergence:
        what = [
            w[7:].lower()
            for w, c, o in zip(_WARNINGS, counts, self._warnings, strict=True)
            if c != o
        ] or ["non-finite state"]
        axis = None
        worst = -1.0
        broken = []  # the axes whose state is not finite
        for a, dofs in self._axis_dofs.items():
            v = np.concatenate((self.data.qvel[dofs], self.data.qacc[dofs]))
            finite = bool(np.all(np.isfinite(v)))
            if not finite:
                broken.append(a)
            size = math.inf if not finite else float(np.max(np.abs(v)))
            if size > worst:
                axis, worst = a, size
        if len(broken) > 1:  # not one axis's: name them all
            where = f"on axes {', '.join(broken)} ({', '.join(what)}; each a non-finite state)"
        else:
            where = (
                f"on axis {axis} ({', '.join(what)}; largest velocity or acceleration of that "
                f"axis: {worst:.3g})"
            )
        return PhysicsDivergence(
            f"physics diverged at t = {self.time:.4f} s {where}",
            axis,
            self.time,
        )

    # -- axes ---------------------------------------------------------------------------
    def position(self, axis: str) -> float:
        """The axis's measured position (m) now, from its ``<axis>_position`` sensor."""
        return float(self.data.sensordata[self._sensor[axis]])

    def positions(self) -> list[float]:
        """Every axis's measured position (m) now, in :data:`AXES` order: :meth:`position`
        of each, in one read (a subclass's own ``position``, if it has one, axis by axis)."""
        return self._read_positions()

    def set_drive(self, axis: str, volts: float) -> None:
        """Set the axis's drive input (V); MuJoCo clamps it to the actuator's ctrlrange. A
        servo drive takes it through its 16-bit DAC (:func:`gantry_sim.rig.servo.quantize`)
        into both actuators of its PI loop."""
        ctrl = self._ctrl
        if self._servo:
            p, i = self._servo_ctrl[axis]
            ctrl[p] = ctrl[i] = quantize(volts) if self._dac else volts
            return
        ctrl[self._actuator[axis]] = volts

    def drive_range(self, axis: str) -> tuple[float, float]:
        """The actuator's ctrlrange (V)."""
        lo, hi = self.model.actuator_ctrlrange[self._actuator[axis]]
        return float(lo), float(hi)

    def travel(self, axis: str) -> tuple[float, float]:
        """The axis carriage's travel (m): its joint range, the end stops."""
        return self._travel[axis]

    def at_end_stops(self) -> tuple[bool, ...]:
        """Per axis (in AXES order): is its carriage at or past an end stop now?"""
        q = self._qpos
        (ix, iy, iz), (xl, xh, yl, yh, zl, zh) = self._carriage_qpos, self._stops
        return (not xl < q[ix] < xh, not yl < q[iy] < yh, not zl < q[iz] < zh)

    # -- the rig's effects (gantry_sim.rig.axis_rig) and the conveyor ----------------------
    def set_axis_rig(self, axis: str, rig) -> None:
        """Give ``axis`` the friction and force ripple of ``rig``
        (:class:`gantry_sim.rig.axis_rig.AxisRig`): its carriage joint's ``frictionloss``
        (Coulomb plus, at rest, the Stribeck excess) and ``damping`` (viscous), and the
        physics-rate forces :meth:`step` applies. The encoder's resolution acts on the
        sensor, in the environment, not here."""
        if axis not in AXES:
            raise ValueError(f"axis {axis!r} is unknown; known: {', '.join(AXES)}")
        m = self.model
        dof = self._carriage_dof[axis]
        m.dof_frictionloss[dof] = rig.coulomb_n + rig.stribeck_n
        m.dof_damping[dof] = rig.viscous_ns_per_m
        self._axis_rigs[axis] = rig
        items = []
        for a in AXES:
            r = self._axis_rigs.get(a)
            if r is None or not r.physics_rate:
                continue
            j = AXES.index(a)
            items.append(
                (
                    self._carriage_qpos[j],
                    self._carriage_dof[a],
                    r.ripple_n,
                    2 * math.pi / r.ripple_pitch_m,
                    r.coulomb_n,
                    r.stribeck_n,
                    1.0 / r.stribeck_velocity_m_s,
                )
            )
        self._rate_items = tuple(items)
        self.data.qfrc_applied[dof] = 0.0
        self._configure_native()

    @contextlib.contextmanager
    def rig_effects_kept(self) -> Iterator[GantryPhysics]:
        """A block in which the axes' rig effects may be changed (:meth:`set_axis_rig`, as a
        frequency-response test on another rig does): on leaving it, whatever happened
        inside, they are back as they were, the joints' friction and damping, the
        physics-rate forces (in the native stepper too) and the applied forces."""
        m = self.model
        saved = (
            m.dof_frictionloss.copy(),
            m.dof_damping.copy(),
            dict(self._axis_rigs),
            self._rate_items,
            self.data.qfrc_applied.copy(),
        )
        try:
            yield self
        finally:
            loss, damping, rigs, items, qfrc = saved
            m.dof_frictionloss[:] = loss
            m.dof_damping[:] = damping
            self._axis_rigs.clear()
            self._axis_rigs.update(rigs)
            self._rate_items = items
            self.data.qfrc_applied[:] = qfrc
            self._configure_native()

    @property
    def has_rate_forces(self) -> bool:
        """Are forces updated at every physics step (an axis's ripple or Stribeck term)?"""
        return bool(self._rate_items)

    def ripple_force(self, axis: str) -> float:
        """The force ripple (N) applied to ``axis``'s carriage in the last physics step."""
        return float(self.data.qfrc_applied[self._carriage_dof[axis]])

    def friction_force(self, axis: str) -> float:
        """The friction-loss constraint force (N) on ``axis``'s carriage in the last physics
        step, as MuJoCo reports it: the force of the carriage dof's friction row of the
        constraints (``efc_force``), not the whole of its ``qfrc_constraint``, which also
        holds a held part's weld's share."""
        d = self.data
        n = d.nefc
        dof = self._carriage_dof[axis]
        rows = (d.efc_type[:n] == mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF) & (d.efc_id[:n] == dof)
        return float(d.efc_force[:n][rows].sum())

    def carriage_velocity(self, axis: str) -> float:
        """``axis``'s carriage velocity (m/s) now."""
        return float(self.data.qvel[self._carriage_dof[axis]])

    def carriage_position(self, axis: str) -> float:
        """``axis``'s carriage position (m) from home now (the motor's, before the flexible
        joints the sensor also reads)."""
        return self._qpos[self._carriage_qpos[AXES.index(axis)]]

    @property
    def nominal_belt_speed(self) -> float:
        """The conveyor belt's surface velocity (m/s) in the MJCF."""
        return self._nominal_belt_speed

    def set_belt_speed(self, speed: float) -> None:
        """The conveyor belt's surface velocity along X (m/s) from now on."""
        self.model.geom_surfacevel[self._belt, 0] = speed

    def belt_speed(self) -> float:
        return float(self.model.geom_surfacevel[self._belt, 0])

    def actuator_index(self, axis: str) -> int:
        return int(self._actuator[axis])

    def actuator_indices(self, axis: str) -> tuple[int, ...]:
        """Every actuator the axis's drive input feeds (one; the servo's two)."""
        if self._servo:
            _, p, i, _, _ = self._servo[AXES.index(axis)]
            return (int(p), int(i))
        return (int(self._actuator[axis]),)

    def sensor_index(self, axis: str) -> int:
        return self._sensor[axis]

    def axis_dofs(self, axis: str) -> list[int]:
        """The degrees of freedom of ``axis``'s joints (its carriage and the flexible bodies
        it carries), as indices into ``qvel``."""
        if axis not in AXES:
            raise ValueError(f"axis {axis!r} is unknown; known: {', '.join(AXES)}")
        return list(self._axis_dofs[axis])

    # -- payload ---------------------------------------------------------------------------
    def set_payload(self, mass: float) -> None:
        """Add ``mass`` kg to the Z carriage (the gripper), not counterbalanced: its weight
        loads the Z drive and its inertia all three axes. 0 restores the model."""
        if not (np.isfinite(mass) and mass >= 0):
            raise ValueError(f"payload mass must be >= 0 kg; got {mass}")
        b = self._gripper_body
        base = self._gripper_mass
        self.model.body_mass[b] = base + mass
        # gravcomp = 1 balanced the carriage alone; the payload's weight stays unbalanced.
        self.model.body_gravcomp[b] = base / (base + mass)

    # -- scene, for recordings ------------------------------------------------------------
    def scene_geometry(self) -> list[dict]:
        """Every box and cylinder geom: its body, name, kind, size, local pose and colour.

        Sizes as MuJoCo gives them (half sizes; cylinder radius and half length); quaternions
        (w, x, y, z).
        """
        m = self.model
        obj = mujoco.mjtObj
        kinds = {
            int(mujoco.mjtGeom.mjGEOM_BOX): "box",
            int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
        }
        out = []
        for g in range(m.ngeom):
            kind = kinds.get(int(m.geom_type[g]))
            if kind is None:
                continue
            body = int(m.geom_bodyid[g])
            out.append(
                {
                    "body": mujoco.mj_id2name(m, obj.mjOBJ_BODY, body) or "world",
                    "name": mujoco.mj_id2name(m, obj.mjOBJ_GEOM, g) or f"geom_{g}",
                    "kind": kind,
                    "size": m.geom_size[g].copy(),
                    "pos": m.geom_pos[g].copy(),
                    "quat": m.geom_quat[g].copy(),
                    "rgba": m.geom_rgba[g].copy(),
                }
            )
        return out

    def scene_bodies(self) -> list[str]:
        """Names of the moving bodies that carry geometry, in the order of :meth:`scene_pose`."""
        return [
            mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, b) for b in self._scene_list
        ]

    @property
    def qpos(self) -> np.ndarray:
        """The generalized positions now (a live view; copy it to keep it): the whole scene's
        pose, as :meth:`scene_poses` reads it back."""
        return self.data.qpos

    def scene_poses(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World positions (K, n, 3) and quaternions (K, n, 4; w, x, y, z) of
        :meth:`scene_bodies`, for each of K recorded states ``qpos`` (K, nq)."""
        qpos = np.asarray(qpos, dtype=float)
        if qpos.ndim != 2 or qpos.shape[1] != self.model.nq:
            raise ValueError(f"qpos must be (K, {self.model.nq}); got shape {qpos.shape}")
        m, d, ids = self.model, self._scratch, self._scene_ids
        n = len(self._scene_list)
        pos, quat = np.empty((len(qpos), n, 3)), np.empty((len(qpos), n, 4))
        for k, q in enumerate(qpos):
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            pos[k] = d.xpos[ids]
            quat[k] = d.xquat[ids]
        return pos, quat

    # -- gripper and parts --------------------------------------------------------------
    def gripper_position(self) -> np.ndarray:
        return self.data.site_xpos[self._gripper_site].copy()

    def arrival_position(self) -> np.ndarray:
        return self.model.site_pos[self._arrival_site].copy()

    def bin_position(self) -> np.ndarray:
        return self.model.site_pos[self._bin_site].copy()

    def part_position(self, i: int) -> np.ndarray:
        return self.data.xpos[self.parts[i]["body"]].copy()

    def _set_part_pose(self, i: int, pos, floating: bool) -> None:
        p = self.parts[i]
        self.data.qpos[p["qpos"] : p["qpos"] + 3] = pos
        self.data.qpos[p["qpos"] + 3 : p["qpos"] + 7] = (1.0, 0.0, 0.0, 0.0)
        self.data.qvel[p["dof"] : p["dof"] + 6] = 0.0
        self.model.body_gravcomp[p["body"]] = 1.0 if floating else 0.0

    def park(self, i: int) -> None:
        """Move part ``i`` out of the scene: floating beside the rig, touching nothing."""
        self.release(i)
        self._set_part_pose(i, self.parts[i]["parked"], floating=True)

    def place_at_arrival(self, i: int, offset: float = 0.0, speed: float = 0.0) -> None:
        """Put part ``i`` on the conveyor at the arrival spot (``offset`` m further along
        X), under gravity, moving along X at ``speed`` (m/s; 0: at rest)."""
        pos = self.arrival_position()
        if offset:
            pos[0] += offset
        self._set_part_pose(i, pos, floating=False)
        if speed:
            self.data.qvel[self.parts[i]["dof"]] = speed
        mujoco.mj_forward(self.model, self.data)

    def grasp(self, i: int) -> None:
        """Weld part ``i`` to the gripper where it is now (relative pose written first)."""
        p = self.parts[i]
        mujoco.mj_forward(self.model, self.data)
        g = self._gripper_body
        # eq_data of a weld: anchor (3), relpose position (3), relpose quaternion (4), torquescale.
        rel = self.data.xmat[g].reshape(3, 3).T @ (self.data.xpos[p["body"]] - self.data.xpos[g])
        quat = np.zeros(4)
        neg = np.zeros(4)
        mujoco.mju_negQuat(neg, self.data.xquat[g])
        mujoco.mju_mulQuat(quat, neg, self.data.xquat[p["body"]])
        self.model.eq_data[p["weld"], 0:3] = 0.0
        self.model.eq_data[p["weld"], 3:6] = rel
        self.model.eq_data[p["weld"], 6:10] = quat
        self.data.eq_active[p["weld"]] = 1

    def release(self, i: int) -> None:
        self.data.eq_active[self.parts[i]["weld"]] = 0

    # -- rig parameters, for robustness studies --------------------------------------------
    # Per axis a, by name, on either drives: "a.drive_gain" (the drive's command gain: on the
    # servo drives its velocity constant Kvc, (m/s)/V, the command gain of both parts of its
    # PI loop, so that it scales the gainprm[0] of <a>_drive (kv Kvc) and of <a>_drive_i
    # (ki Kvc) together, the loop gains kv and ki unchanged; on the ideal-damper drives its
    # force per volt kf, N/V, the actuator's gainprm[0], its velocity feedback kv unchanged, so
    # that its velocity constant kf/kv scales with it), "a.mass" (each moving body of the
    # axis, the bodies on its joints, kg; their rotational inertia scales with them),
    # "a.stiffness" and "a.damping" (each flexible joint of the axis, every joint but the
    # carriage: N/m and N s/m). On the servo drives only (SERVO_RIG_PARAMETERS):
    # "a.velocity_kv" (the velocity loop's proportional gain kv, N s/m: <a>_drive's
    # gainprm[0] and -biasprm[2] together, Kvc unchanged), "a.velocity_ki" (its integral gain
    # ki, N/m: <a>_drive_i's gainprm[0] and -biasprm[1] together, Kvc unchanged; 0 turns the
    # integral part off), "a.peak_force" and "a.continuous_force" (the ratings, N: the axis's
    # I^2 t fold-back, its ThermalLimit, and its drive tendon's actuatorfrcrange follow them;
    # a peak rating at or below the continuous one leaves nothing to fold back). The servo's
    # nominal Kvc is its proportional part's gainprm[0] / kv (its integral part's
    # gainprm[0] / ki agrees to the MJCF's 6 digits); the actuators' values are their nominal
    # ones times the ratios of the parameters they are the product of to their nominal
    # values, so the nominal parameters give the compiled model back bit for bit. Values are
    # arrays, one entry per body or joint (one for a drive's), in model order. The nominal
    # values are the compiled model's as first read by one of these methods (the gripper's
    # without a payload; the ratings gantry_sim.rig.servo.DRIVES's).
    RIG_PARAMETERS: tuple[str, ...] = tuple(
        f"{a}.{p}" for a in AXES for p in (*_COMMON_PARAMETERS, *_SERVO_PARAMETERS)
    )
    SERVO_RIG_PARAMETERS: frozenset[str] = frozenset(
        f"{a}.{p}" for a in AXES for p in _SERVO_PARAMETERS
    )
    # What a servo drive's actuators are the products of (a sweep tries their extremes
    # together): its command gain and its velocity loop's two gains.
    SERVO_LOOP_PARAMETERS: tuple[str, ...] = _LOOP
    _RIG_UNITS: ClassVar[dict[str, str]] = {
        "drive_gain": "N/V",
        "mass": "kg",
        "stiffness": "N/m",
        "damping": "N s/m",
        "velocity_kv": "N s/m",
        "velocity_ki": "N/m",
        "peak_force": "N",
        "continuous_force": "N",
    }
    _SERVO_UNITS: ClassVar[dict[str, str]] = {"drive_gain": "(m/s)/V"}

    @property
    def rig_parameters(self) -> tuple[str, ...]:
        """The names of this physics' rig parameters (the servo drives': all of
        :attr:`RIG_PARAMETERS`; the ideal-damper drives': those but
        :attr:`SERVO_RIG_PARAMETERS`)."""
        if self._servo:
            return self.RIG_PARAMETERS
        return tuple(n for n in self.RIG_PARAMETERS if n not in self.SERVO_RIG_PARAMETERS)

    def _rig_sites(self) -> dict:
        """name -> (model array, indices, column), with the nominal values taken on first use;
        a servo drive's parameter: (None, [its axis's index in AXES], None)."""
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
            sites[f"{a}.drive_gain"] = ("actuator_gainprm", [self._actuator[a]], 0)
            sites[f"{a}.mass"] = ("body_mass", bodies, None)
            sites[f"{a}.stiffness"] = ("jnt_stiffness", flexible, None)
            sites[f"{a}.damping"] = ("dof_damping", [int(m.jnt_dofadr[j]) for j in flexible], None)
        # The servo drives: their parameters now, and what they scale: the actuators' nominal
        # values (the proportional part's gain and velocity bias, the integral part's gain and
        # position bias) and the nominal ratings.
        self._servo_now: dict[str, np.ndarray] = {}
        self._servo_base: dict[str, tuple] = {}
        for j, (a, p, i, _, thermal) in enumerate(self._servo):
            model = (
                float(m.actuator_gainprm[p, 0]),
                float(m.actuator_biasprm[p, 2]),
                float(m.actuator_gainprm[i, 0]),
                float(m.actuator_biasprm[i, 1]),
            )
            self._servo_base[a] = (model, thermal.drive)
            kv = -model[1]
            values = {
                "drive_gain": model[0] / kv,
                "velocity_kv": kv,
                "velocity_ki": -model[3],
                "peak_force": thermal.drive.peak_force_n,
                "continuous_force": thermal.drive.continuous_force_n,
            }
            for what, v in values.items():
                sites[f"{a}.{what}"] = (None, [j], None)
                self._servo_now[f"{a}.{what}"] = np.array([v])
        self._rig_parameter_sites = sites
        self._rig_nominal = {name: self.rig_parameter(name) for name in sites}
        self._rig_inertia = {
            b: m.body_inertia[b].copy() for a in AXES for b in sites[f"{a}.mass"][1]
        }
        return sites

    def _rig_site(self, name: str):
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
        what = name.partition(".")[2]
        if self._servo and what in self._SERVO_UNITS:
            return self._SERVO_UNITS[what]
        return self._RIG_UNITS[what]

    def set_rig_parameter(self, name: str, values) -> None:
        """Set rig parameter ``name`` to ``values`` (one number for all its bodies or joints,
        or one each): finite, >= 0 for a stiffness, a damping or a velocity loop's integral
        gain, > 0 for the others. A mass takes its bodies' rotational inertia along, in
        proportion; the gripper's mass is the one a payload (:meth:`set_payload`) adds to. A
        servo drive's Kvc, kv and ki must leave its actuators' gains and biases finite and
        nonzero (the integral part's zero with ki)."""
        array, ids, column = self._rig_site(name)
        nominal = self._rig_nominal[name]
        v = np.broadcast_to(np.asarray(values, dtype=float), nominal.shape).copy()
        what = name.partition(".")[2]
        positive = what not in ("stiffness", "damping", "velocity_ki")
        if not np.all(np.isfinite(v)) or np.any(v <= 0 if positive else v < 0):
            rule = "> 0" if positive else ">= 0"
            raise ValueError(f"rig parameter {name} must be finite and {rule}; got {v.tolist()}")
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
        peak = float(now[f"{a}.peak_force"][0])
        continuous = float(now[f"{a}.continuous_force"][0])
        if name.endswith(("peak_force", "continuous_force")) and not (
            MIN_RATING_N <= peak < MAX_RATING_N and MIN_RATING_N <= continuous < MAX_RATING_N
        ):
            raise ValueError(
                f"rig parameter {name} = {v[0]:g} N: the I^2 t budget squares the ratings, so "
                f"each must lie in [{MIN_RATING_N:g}, {MAX_RATING_N:g}) N (peak {peak:g} N, "
                f"continuous {continuous:g} N)"
            )
        self._servo_now = now
        self._apply_servo(a, model)

    def _servo_model(self, a: str, now: dict) -> tuple[float, float, float, float]:
        """Axis ``a``'s actuator values for the servo parameters ``now``: each nominal value
        times the ratios of the parameters it is the product of to their nominal values (all
        1.0 at the nominal parameters: the nominal values bit for bit)."""
        (gain, bias, gain_i, bias_i), _ = self._servo_base[a]
        nominal = self._rig_nominal
        # Python floats: a product or ratio out of range is inf, quietly (then refused)
        r = {k: float(now[f"{a}.{k}"][0]) / float(nominal[f"{a}.{k}"][0]) for k in _LOOP}
        command, kv, ki = r["drive_gain"], r["velocity_kv"], r["velocity_ki"]
        return gain * command * kv, bias * kv, gain_i * command * ki, bias_i * ki

    def _apply_servo(self, a: str, model) -> None:
        """Write axis ``a``'s actuator values ``model`` and its ratings now (its
        ThermalLimit's, its drive tendon's force range)."""
        m = self.model
        _, p, i, tendon, thermal = self._servo[AXES.index(a)]
        m.actuator_gainprm[p, 0], m.actuator_biasprm[p, 2] = model[0], model[1]
        m.actuator_gainprm[i, 0], m.actuator_biasprm[i, 1] = model[2], model[3]
        _, drive = self._servo_base[a]
        peak = float(self._servo_now[f"{a}.peak_force"][0])
        continuous = float(self._servo_now[f"{a}.continuous_force"][0])
        if (peak, continuous) != (drive.peak_force_n, drive.continuous_force_n):
            drive = replace(drive, peak_force_n=peak, continuous_force_n=continuous)
        thermal.rate(drive)
        limit = thermal.limit if self._force_limited else _UNLIMITED
        m.tendon_actfrcrange[tendon] = (-limit, limit)
        self._windup = self._integrators()  # the anti-windup's gains follow
        self._configure_native()

    def scale_rig_parameter(self, name: str, factor: float) -> None:
        """Set rig parameter ``name`` to ``factor`` times its nominal values."""
        self._rig_site(name)
        self.set_rig_parameter(name, self._rig_nominal[name] * factor)

    def restore_rig_parameters(self) -> None:
        """Every rig parameter back to its nominal values (bit for bit)."""
        sites = self._rig_sites()
        for name, (array, _, _) in sites.items():
            if array is None:
                self._servo_now[name] = self._rig_nominal[name].copy()
            else:
                self.set_rig_parameter(name, self._rig_nominal[name])
        for a, _, _, _, _ in self._servo:
            self._apply_servo(a, self._servo_model(a, self._servo_now))
