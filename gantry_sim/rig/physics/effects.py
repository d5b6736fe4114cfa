"""The rig's effects on :class:`GantryPhysics`'s axes (:class:`gantry_sim.rig.axis_rig.AxisRig`):
their carriages' friction and damping in the model, the force ripple and Stribeck friction
updated at the physics rate, and the forces and carriage states they are read back as.

:class:`AxisEffects` is a part of :class:`gantry_sim.rig.physics.GantryPhysics`, which
sets up the state its methods share: ``_axis_rigs`` (axis -> AxisRig), ``_rate_items`` (a
:class:`RateForce` per axis with physics-rate forces), ``_carriage_qpos`` and
``_carriage_dof`` (the carriage joints' addresses).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from typing import NamedTuple

import mujoco

from ..mjcf import AXES

__all__ = ["AxisEffects", "RateForce"]


class RateForce(NamedTuple):
    """One axis's forces updated before every physics step: its carriage's qpos address
    and dof, the ripple's amplitude (N) and wavenumber (rad/m), the Coulomb friction (N), the
    Stribeck excess (N) and the inverse of the Stribeck velocity (s/m)."""

    qpos: int
    dof: int
    ripple: float
    wavenumber: float
    coulomb: float
    stribeck: float
    inverse_vs: float


class AxisEffects:
    """The rig effects' part of :class:`gantry_sim.rig.physics.GantryPhysics`."""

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
                RateForce(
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
    def rig_effects_kept(self) -> Iterator:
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
