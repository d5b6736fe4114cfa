"""The core of :class:`GantryPhysics`: the compiled scene, its ids by name, the physics step
and its divergence checks, and the axes' drive inputs and readings.

Everything else asks by axis name (``"x"``, ``"y"``, ``"z"``) or part number, the way
dm_control's suites give their ``Physics`` named accessors. The servo drives
(:mod:`.drives`), the rig's effects (:mod:`.effects`), the rig parameters
(:mod:`.rig_parameters`) and the scene (:mod:`.scene`) are the class's other parts.
"""

from __future__ import annotations

import math
import operator
from pathlib import Path

import mujoco
import numpy as np

from .. import native
from ..mjcf import AXES, drive_scene
from ..servo import DEFAULT_DRIVE, quantize
from .drives import ServoDrives, integrators, servo_axes
from .effects import AxisEffects
from .rig_parameters import RigParameters
from .scene import SceneAccess

__all__ = ["MIN_TIMESTEP", "GantryPhysics", "PhysicsDivergence"]

_WARNINGS = ("mjWARN_BADQACC", "mjWARN_BADQPOS", "mjWARN_BADQVEL")

# s: the finest physics step GantryPhysics(timestep=...) takes (a 10 ms control period of
# 10,000 steps; the convergence study goes down to 0.05 ms)
MIN_TIMESTEP = 1e-6


class PhysicsDivergence(RuntimeError):
    """The physics diverged (MuJoCo bad qacc/qpos/qvel or a non-finite state), or MuJoCo
    stopped it with an error (``axis`` None). ``axis``: the axis whose state is not finite,
    the first in :data:`AXES` order when several are (the message names them all), else the
    one with the largest velocity or acceleration; ``time``: the physics' time (s)."""

    def __init__(self, message: str, axis: str | None, time: float) -> None:
        super().__init__(message)
        self.axis = axis
        self.time = time


class GantryPhysics(ServoDrives, AxisEffects, RigParameters, SceneAccess):
    """A compiled gantry scene with named access to axes, parts and the gripper.

    Its methods come in parts, a module each of :mod:`gantry_sim.rig.physics`: this core
    (the model, the step, the axes), the servo drives (:class:`.drives.ServoDrives`), the
    rig's effects (:class:`.effects.AxisEffects`), the rig parameters
    (:class:`.rig_parameters.RigParameters`) and the scene (:class:`.scene.SceneAccess`).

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
        self._nominal_belt_speed = float(m.geom_surfacevel[self._belt, 0])  # the MJCF's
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
        self._servo = servo_axes(m, self._actuator, self.path.name)
        self._servo_ctrl = {s.axis: (s.proportional, s.integral) for s in self._servo}
        self._thermals = tuple(s.thermal for s in self._servo)  # their folded flags
        self._windup = integrators(m, self._servo)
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
        self.set_belt_speed(self._nominal_belt_speed)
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

    def actuator_index(self, axis: str) -> int:
        return int(self._actuator[axis])

    def actuator_indices(self, axis: str) -> tuple[int, ...]:
        """Every actuator the axis's drive input feeds (one; the servo's two)."""
        if self._servo:
            s = self._servo[AXES.index(axis)]
            return (int(s.proportional), int(s.integral))
        return (int(self._actuator[axis]),)

    def sensor_index(self, axis: str) -> int:
        return self._sensor[axis]

    def axis_dofs(self, axis: str) -> list[int]:
        """The degrees of freedom of ``axis``'s joints (its carriage and the flexible bodies
        it carries), as indices into ``qvel``."""
        if axis not in AXES:
            raise ValueError(f"axis {axis!r} is unknown; known: {', '.join(AXES)}")
        return list(self._axis_dofs[axis])
