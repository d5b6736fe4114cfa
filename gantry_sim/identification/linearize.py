"""Frequency responses of the MuJoCo gantry's axes from the model itself.

``mujoco.mjd_transitionFD`` linearizes one physics timestep about the home keyframe:
x(k+1) = A x(k) + B u(k), y(k) = C x(k) + D u(k). The axis's response from its drive input
to its measured position is that discrete system's, evaluated on the unit circle; the
half-timestep delay that a zero-order hold adds is removed, so the result compares directly
with a continuous model. The carriages' dry friction is left out (it has no linearization at
rest); the rest of the rig's effects act on the sensor or at the physics rate, not in the
model's dynamics.

:func:`axis_control_model` is the same linearization as the control loop sees it: one axis
alone, its drive held over a control period, its position read at the period's start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from ..rig.physics import AXES, GantryPhysics

__all__ = [
    "LoopMargins",
    "axis_control_model",
    "axis_frequency_response",
    "axis_state_space",
    "linearize",
    "velocity_loop_margins",
    "velocity_loop_response",
]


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


def axis_state_space(axis: str, physics: GantryPhysics):
    """(A, B, C) of ``axis`` alone over one physics timestep, from :func:`linearize`.

    The states are the axis's joints' positions and velocities and its drive's activation
    (when the drive has dynamics); the input its drive (V), the output its measured position
    (m). The other axes and the parts are left out: the check that they are decoupled from
    this axis (no entry of A, B or C links them, to 1e-12 of the largest) raises ValueError
    naming the axis if it fails.
    """
    if axis not in AXES:
        raise ValueError(f"axis {axis!r} is unknown; known: {', '.join(AXES)}")
    A, B, C, D = linearize(physics)
    m = physics.model
    # The axis's drive input feeds one actuator, or the servo's two (its PI loop): their
    # columns add, and each one's activation (lag, integrator) is a state of the axis.
    inputs = list(physics.actuator_indices(axis))
    b = B[:, inputs].sum(axis=1)
    y = physics.sensor_index(axis)
    dofs = physics.axis_dofs(axis)
    keep = [*dofs, *(m.nv + d for d in dofs)]
    for u in inputs:
        if m.actuator_actadr[u] >= 0:
            keep.append(2 * m.nv + int(m.actuator_actadr[u]))
    keep = np.array(keep)
    rest = np.setdiff1d(np.arange(A.shape[0]), keep)
    scale = max(np.abs(A[np.ix_(keep, keep)]).max(), 1.0)
    coupling = max(
        np.abs(A[np.ix_(keep, rest)]).max(initial=0.0),
        np.abs(A[np.ix_(rest, keep)]).max(initial=0.0),
        np.abs(b[rest]).max(initial=0.0),
        np.abs(C[y, rest]).max(initial=0.0),
        abs(D[y, inputs].sum()),
    )
    if coupling > 1e-12 * scale:
        raise ValueError(
            f"axis {axis}: its linearization is coupled to other states (largest entry "
            f"{coupling:.3g}): it cannot be analysed alone"
        )
    return A[np.ix_(keep, keep)], b[keep, None], C[y : y + 1, keep]


def axis_control_model(axis: str, control_dt: float, physics: GantryPhysics | None = None):
    """(A, B, C) of ``axis`` as the control loop sees it: its drive input held for one
    control period ``control_dt`` (zero-order hold over the physics steps in it) and its
    position read at the period's start, x(k+1) = A x(k) + B u(k), y(k) = C x(k).

    The environment (:class:`gantry_sim.rig.env.GantryEnv`) reads each sensor at the start of
    a period, sets the drive for it and steps the physics through it, so y(k+1) is the first
    reading that u(k) moves: the one-sample delay of eq. (1). ``physics`` (default a new
    one, the MJCF's own friction and damping) is linearized as configured: an
    :class:`~gantry_sim.rig.axis_rig.AxisRig` set on it changes the viscous friction
    linearized; dry friction is left out (:func:`linearize`).
    """
    physics = physics or GantryPhysics()
    n = physics.substeps(control_dt)
    A1, B1, C = axis_state_space(axis, physics)
    A = np.linalg.matrix_power(A1, n)
    B = np.zeros_like(B1)
    Ak = np.eye(A1.shape[0])
    for _ in range(n):  # B + A B + ... + A^(n-1) B
        B += Ak @ B1
        Ak = Ak @ A1
    return A, B, C


def _drive_line(physics: GantryPhysics, axis: str):
    """The servo drive of ``axis``: (kv N s/m, ki N/m, the drive line's coefficient per dof of
    the axis) from the compiled model."""
    if axis not in AXES:
        raise ValueError(f"axis {axis!r} is unknown; known: {', '.join(AXES)}")
    if not physics.servo:
        raise ValueError(
            f"{physics.path.name} has the ideal-damper drives: no velocity loop to open"
        )
    m = physics.model
    p, i = physics.actuator_indices(axis)
    kv, ki = -float(m.actuator_biasprm[p, 2]), -float(m.actuator_biasprm[i, 1])
    tendon = int(m.actuator_trnid[p, 0])
    dofs = physics.axis_dofs(axis)
    coef = np.zeros(len(dofs))
    start, n = int(m.tendon_adr[tendon]), int(m.tendon_num[tendon])
    for w in range(start, start + n):
        dof = int(m.jnt_dofadr[m.wrap_objid[w]])
        coef[dofs.index(dof)] += float(m.wrap_prm[w])
    return kv, ki, coef


def _loop_parts(axis: str, physics: GantryPhysics):
    """(kv, ki, b, M, D, K) of ``axis``'s velocity loop from the compiled model at its home
    keyframe, computed on a scratch ``MjData`` (``physics``'s state is left as it is)."""
    kv, ki, b = _drive_line(physics, axis)
    m = physics.model
    d = physics.home_data()
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    dofs = physics.axis_dofs(axis)
    M = full[np.ix_(dofs, dofs)]
    D = np.diag(m.dof_damping[dofs])
    K = np.diag(m.jnt_stiffness[[int(m.dof_jntid[k]) for k in dofs]])
    return kv, ki, b, M, D, K


def _loop(parts, freq_hz: np.ndarray) -> np.ndarray:
    kv, ki, b, M, D, K = parts
    out = []
    for f in freq_hz:
        s = 2j * math.pi * f
        admittance = s * (b @ np.linalg.solve(M * s * s + D * s + K, b))
        out.append((kv + ki / s) * admittance)
    return np.array(out)


def _frequencies(freq_hz) -> np.ndarray:
    f = np.atleast_1d(np.asarray(freq_hz, dtype=float))
    if f.ndim != 1 or not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise ValueError(f"frequencies must be finite and > 0 Hz; got {freq_hz!r}")
    return f


def velocity_loop_response(axis: str, freq_hz, physics: GantryPhysics | None = None) -> np.ndarray:
    """The open loop L(j w) of ``axis``'s servo velocity loop, from the compiled MJCF (the
    servo drives, ``scene-servo.xml``): the PI, kv + ki / s, times the drive line's velocity
    per unit of its force, s b' (M s^2 + D s + K)^-1 b, where M, D and K are the mass matrix
    (rotor inertia and any payload included), damping and stiffness of the axis's joints at
    home and b the drive line's coefficients. The loop is broken at the velocity feedback; the
    command's lag (Y, Z) is outside it. Continuous: the physics step's own lag (half a step
    of phase at most, about 14 degrees at X's crossover at 0.5 ms) is not in it. ``physics``'s
    state is not changed."""
    physics = physics or GantryPhysics()
    return _loop(_loop_parts(axis, physics), _frequencies(freq_hz))


@dataclass(frozen=True)
class LoopMargins:
    """A loop's gain crossover (Hz, the highest frequency where |L| falls through 1), its
    phase margin there (deg), and the peak of its sensitivity 1 / |1 + L| (dB)."""

    crossover_hz: float
    phase_margin_deg: float
    sensitivity_peak_db: float


def velocity_loop_margins(
    axis: str, physics: GantryPhysics | None = None, *, band_hz=(1.0, 5000.0), points=4000
) -> LoopMargins:
    """:class:`LoopMargins` of :func:`velocity_loop_response` on a log grid over
    ``band_hz``, the crossover refined by bisection on log frequency."""
    physics = physics or GantryPhysics()
    parts = _loop_parts(axis, physics)
    f = np.geomspace(band_hz[0], band_hz[1], points)
    L = _loop(parts, f)
    mag = np.abs(L)
    falls = np.flatnonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0))
    if not falls.size:
        raise ValueError(
            f"axis {axis}: the velocity loop's gain does not cross 1 between {band_hz[0]:g} and "
            f"{band_hz[1]:g} Hz"
        )
    lo, hi = math.log(f[falls[-1]]), math.log(f[falls[-1] + 1])
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if abs(_loop(parts, [math.exp(mid)])[0]) >= 1.0:
            lo = mid
        else:
            hi = mid
    fc = math.exp(0.5 * (lo + hi))
    Lc = _loop(parts, [fc])[0]
    margin = 180.0 + math.degrees(np.angle(Lc))
    return LoopMargins(
        crossover_hz=fc,
        phase_margin_deg=margin,
        sensitivity_peak_db=float(np.max(-20.0 * np.log10(np.abs(1.0 + L)))),
    )
