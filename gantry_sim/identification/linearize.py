"""Frequency responses of the MuJoCo gantry's axes from the model itself.

``mujoco.mjd_transitionFD`` linearizes one physics timestep about the home keyframe:
x(k+1) = A x(k) + B u(k), y(k) = C x(k) + D u(k). The axis's response from its drive input
to its measured position is that discrete system's, evaluated on the unit circle; the
half-timestep delay that a zero-order hold adds is removed, so the result compares directly
with a continuous model. The carriages' dry friction is left out (it has no linearization at
rest); the rest of the rig's effects act on the sensor or at the physics rate, not in the
model's dynamics.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..rig.physics import AXES, GantryPhysics

__all__ = ["axis_frequency_response", "linearize"]


def linearize(physics: GantryPhysics, eps: float = 1e-6):
    """(A, B, C, D) of one physics timestep about the ``home`` keyframe, centred differences."""
    physics.reset()
    m, d = physics.model, physics.data
    # Dry friction has no linearization (a carriage at rest sticks): the linear part of the
    # axes, their viscous friction kept, is linearized.
    friction = m.dof_frictionloss.copy()
    m.dof_frictionloss[:] = 0.0
    nx = 2 * m.nv + m.na
    A = np.zeros((nx, nx))
    B = np.zeros((nx, m.nu))
    C = np.zeros((m.nsensordata, nx))
    D = np.zeros((m.nsensordata, m.nu))
    # Finite differences do not support sleeping bodies (the parked parts): all stay awake.
    flags = m.opt.enableflags
    m.opt.enableflags = flags & ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    try:
        mujoco.mjd_transitionFD(m, d, eps, True, A, B, C, D)
    finally:
        m.opt.enableflags = flags
        m.dof_frictionloss[:] = friction
    return A, B, C, D


def axis_frequency_response(
    axis: str, freq_hz: np.ndarray, physics: GantryPhysics | None = None
) -> np.ndarray:
    """Complex response (m/V) of ``axis`` from its drive input (``<axis>_drive``, and the
    servo's ``<axis>_drive_i`` fed the same) to ``<axis>_position``."""
    if axis not in AXES:
        raise ValueError(f"axis {axis!r} is unknown; known: {', '.join(AXES)}")
    physics = physics or GantryPhysics()
    A, B, C, D = linearize(physics)
    # The axis's drive input feeds one actuator, or the servo's two (its PI loop): their
    # columns add.
    inputs = physics.actuator_indices(axis)
    b = B[:, inputs[0]] if len(inputs) == 1 else B[:, list(inputs)].sum(axis=1)
    d = D[:, inputs[0]] if len(inputs) == 1 else D[:, list(inputs)].sum(axis=1)
    y = physics.sensor_index(axis)
    h = physics.timestep
    freq_hz = np.asarray(freq_hz, dtype=float)
    nyquist = 0.5 / h
    if np.any(freq_hz <= 0) or np.any(freq_hz >= nyquist):
        raise ValueError(f"frequencies must lie in (0, {nyquist:g}) Hz for timestep {h} s")
    eye = np.eye(A.shape[0])
    out = []
    for f in freq_hz:
        z = np.exp(2j * np.pi * f * h)
        out.append(C[y] @ np.linalg.solve(z * eye - A, b) + d[y])
    return np.array(out) * np.exp(1j * np.pi * freq_hz * h)
