"""The servo drives of :class:`GantryPhysics`: their actuators found in the model, their
I^2 t fold-back, anti-windup and statistics at the physics rate (the Python reference, or
handed to the native stepper, :mod:`gantry_sim.rig.native`), and what they report.

:class:`ServoDrives` is a part of :class:`gantry_sim.rig.physics.GantryPhysics`, which
sets up the state its methods share: ``_servo`` (a :class:`ServoAxis` per axis, ``()``
for the ideal-damper drives), ``_windup`` (an :class:`Integrator` each), ``_thermals``,
``_stats``, ``_limit_flags``, ``_folded``, ``_force_limited``, ``_dac``, ``_rate_items``
(:class:`gantry_sim.rig.physics.effects.RateForce`), ``_stepper`` and ``_drive_state``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import mujoco

from ...drives import DRIVE_CATALOGUE
from ..mjcf import AXES
from ..native import AT_LIMIT_COLUMN, FOLDED_COLUMN, HEAT_COLUMN, STATS_COLUMNS
from ..servo import DRIVES, DriveWindow, ThermalLimit

__all__ = [
    "UNLIMITED_FORCE_N",
    "Integrator",
    "ServoAxis",
    "ServoDrives",
    "integrators",
    "servo_axes",
]

# N: the servo drives' force range with their force limit off (set_drive_effects)
UNLIMITED_FORCE_N = 1e12


class DriveAccumulator:
    """A servo drive's statistics as the Python reference's steps add to them (the fields of
    :class:`gantry_sim.rig.servo.DriveWindow`, mutable)."""

    __slots__ = ("force_squared", "peak_force", "peak_use", "steps", "steps_at_limit")

    def __init__(self) -> None:
        self.clear()

    def clear(self) -> None:
        """A new window: nothing accounted for."""
        self.steps, self.force_squared, self.peak_force = 0, 0.0, 0.0
        self.steps_at_limit, self.peak_use = 0, 0.0

    def take(self) -> DriveWindow:
        """The statistics so far; the window starts anew."""
        out = DriveWindow(
            self.steps, self.force_squared, self.peak_force, self.steps_at_limit, self.peak_use
        )
        self.clear()
        return out


class ServoAxis(NamedTuple):
    """One axis's servo drive in the model: its proportional and integral actuators (ids),
    the drive tendon they act on (id) and its I^2 t fold-back."""

    axis: str
    proportional: int
    integral: int
    tendon: int
    thermal: ThermalLimit


class Integrator(NamedTuple):
    """What the anti-windup needs of a servo drive's integral actuator: its activation's
    address, its gain (N/(V s)), its position bias (N/m) and the drive tendon's joints as
    (qpos address, coefficient)."""

    activation: int
    gain: float
    bias: float
    joints: list[tuple[int, float]]


def servo_axes(model: mujoco.MjModel, actuators: dict[str, int], scene: str) -> tuple:
    """Per axis (in AXES order) of a servo scene, its :class:`ServoAxis`; ``()`` for the
    ideal-damper drives.

    Parameters
    ----------
    model : mujoco.MjModel
        The compiled scene.
    actuators : dict
        Per axis, the id of its ``<axis>_drive`` actuator.
    scene : str
        The scene file's name, for the messages.

    Raises
    ------
    ValueError
        A servo drive is not the actuators ``<axis>_drive`` and ``<axis>_drive_i`` on one
        force-limited tendon whose range is the drive's peak rating.
    """
    m = model
    obj = mujoco.mjtObj
    ids = {a: mujoco.mj_name2id(m, obj.mjOBJ_ACTUATOR, f"{a}_drive_i") for a in AXES}
    if all(i < 0 for i in ids.values()):
        return ()
    out = []
    for a in AXES:
        p, i = actuators[a], ids[a]
        tendon = int(m.actuator_trnid[p, 0])
        if (
            i < 0
            or m.actuator_trntype[p] != mujoco.mjtTrn.mjTRN_TENDON
            or int(m.actuator_trnid[i, 0]) != tendon
            or not m.tendon_actfrclimited[tendon]
        ):
            raise ValueError(
                f"{scene}: the servo drive of axis {a} must be the actuators "
                f"{a}_drive and {a}_drive_i on one force-limited tendon"
            )
        peak = DRIVES[a].peak_force_n
        lo, hi = (float(v) for v in m.tendon_actfrcrange[tendon])
        if not (lo == -peak and hi == peak):
            raise ValueError(
                f"{scene}: the {a} drive tendon's actuatorfrcrange {lo} {hi} N "
                f"must be the drive's peak rating +-{peak} N (gantry_sim.rig.servo)"
            )
        out.append(ServoAxis(a, p, i, tendon, ThermalLimit(DRIVES[a])))
    return tuple(out)


def integrators(model: mujoco.MjModel, servo: tuple) -> list[Integrator]:
    """Per servo axis of ``servo`` (:func:`servo_axes`), its :class:`Integrator` as the
    model has it now."""
    m = model
    out = []
    for s in servo:
        start, n = int(m.tendon_adr[s.tendon]), int(m.tendon_num[s.tendon])
        joints = [
            (int(m.jnt_qposadr[m.wrap_objid[w]]), float(m.wrap_prm[w]))
            for w in range(start, start + n)
        ]
        out.append(
            Integrator(
                int(m.actuator_actadr[s.integral]),
                float(m.actuator_gainprm[s.integral, 0]),
                float(m.actuator_biasprm[s.integral, 1]),
                joints,
            )
        )
    return out


class ServoDrives:
    """The servo drives' part of :class:`gantry_sim.rig.physics.GantryPhysics`."""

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
        self._stats = [DriveAccumulator() for _ in range(n)]
        self._folded = (False,) * n  # folded_back(): each ThermalLimit's, after reset
        self._limit_flags = (False,) * n  # at the force limit in the last step() call
        for s in self._servo:
            s.thermal.reset()
            limit = s.thermal.limit if self._force_limited else UNLIMITED_FORCE_N
            self.model.tendon_actfrcrange[s.tendon] = (-limit, limit)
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
        s = self._servo[AXES.index(axis)]
        f = self.data.actuator_force
        return float(f[s.proportional] + f[s.integral])

    def force_limit(self, axis: str) -> float:
        """The servo's force limit (N) now: the peak rating, or the continuous one while
        folded back."""
        return self._servo[AXES.index(axis)].thermal.limit

    def drive_ratings(self) -> dict:
        """Per axis, its servo drive's ratings now (:class:`gantry_sim.rig.servo.ServoDrive`:
        ``DRIVES``'s, or what a sweep's ``a.peak_force``, ``a.continuous_force`` set). Empty
        without servo drives."""
        return {s.axis: s.thermal.drive for s in self._servo}

    def take_drive_stats(self) -> dict[str, DriveWindow]:
        """Per axis, since the last reset or the last call: (physics steps, sum of F^2
        (N^2), peak |F| (N), steps at the force limit, peak share of the I^2 t budget); the
        window starts anew (:func:`gantry_sim.rig.servo.drive_figures` sums windows). Empty
        without servo drives."""
        if self._stepper is not None:
            out = {}
            for s, row in zip(self._servo, self._drive_state.tolist(), strict=False):
                n, f2, peak, at, use = row[STATS_COLUMNS]
                out[s.axis] = DriveWindow(int(n), f2, peak, int(at), use)
            self._drive_state[:, STATS_COLUMNS] = 0.0
            return out
        return {s.axis: st.take() for s, st in zip(self._servo, self._stats, strict=True)}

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
                s.steps += 1
                s.force_squared += f2
                a = abs(f)
                if a > s.peak_force:
                    s.peak_force = a
                if a >= limit * (1.0 - 1e-9):
                    s.steps_at_limit += 1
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
                if use > s.peak_use:
                    s.peak_use = use
        self._limit_flags = tuple(flags)
        if folded:
            self._folded = tuple([t.folded for t in self._thermals])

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
            self._limit_flags = tuple([r[AT_LIMIT_COLUMN] != 0.0 for r in rows[: len(self._servo)]])
            for t, r in zip(self._thermals, rows, strict=False):
                t.heat = r[HEAT_COLUMN]
                t.folded = r[FOLDED_COLUMN] != 0.0
            self._folded = tuple([t.folded for t in self._thermals])
