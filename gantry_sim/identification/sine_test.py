"""Frequency-response tests of the simulated axes and their 7th-order fits.

As on the rig: each axis in turn is driven by a stream of sine tests (the other axes held
still at zero drive), the settling part of each test is discarded, and the response is
estimated by least squares on the rest, with a constant and a linear trend removed (the axis
integrates its drive, so a transient leaves an offset and noise a drift). The amplitude of
each test is set from a first short constant-drive test of the axis's velocity constant, to
keep the travel and the drive within bounds. All tests of an axis run in one multi-threaded
``mujoco.rollout``; with force ripple or Stribeck friction on (forces updated at every
physics step, :mod:`gantry_sim.rig.axis_rig`), the tests are stepped one by one instead. The
axes carry the rig's effects as in the runs: friction, ripple, and each reading rounded to the
encoder's resolution before the sensor noise is added.
"""

from __future__ import annotations

import datetime
import os
from dataclasses import asdict, dataclass, field, replace

import mujoco
import numpy as np
from mujoco import rollout

from controllers import DiscretePlant

from ..rig.axis_models import zoh
from ..rig.axis_rig import RIG, AxisRig, servo_rig
from ..rig.effects import DEFAULT_NOISE_STD
from ..rig.physics import AXES, GantryPhysics
from ..rig.task import CONTROL_DT
from .fit import FittedModel, fit_transfer_function

__all__ = [
    "DEFAULT_ORDERS",
    "SERVO_ORDERS",
    "FrequencyResponse",
    "IdentifiedAxis",
    "SineTest",
    "default_test",
    "discretize",
    "estimate_frequency_response",
    "identify_axis",
]

# (poles, zeros), one pole at the origin. X: 7 poles as the authors fitted, 3 zeros as G_x.
# Y: its model's 15.5 Hz pole pair and zero pair nearly cancel (1.4 % apart) and cannot be
# seen in a response test; a 7-pole fit puts them anywhere, unstable included, so 5 poles and
# 3 zeros. Z: 4 poles and 2 zeros, as its model.
DEFAULT_ORDERS = {"x": (7, 3), "y": (5, 3), "z": (4, 2)}
# On the servo drives (gantry-servo.xml) Y's near-cancelling pair is no more visible, and a
# 5-pole fit of its response puts a real pole at +39 rad/s (unstable; with the test's noise
# or without it). Its response is that of 3 poles and 1 zero: the velocity loop's and the
# head's pair at 40 Hz (zeta 0.6) and one zero, fitted within 0.14 dB and 1 degree.
# Z's 4-pole fit puts a real pole at +97 rad/s; 3 poles and 1 zero fit it within 0.4 dB and
# 1.4 degrees (its pair at 52 Hz, zeta 0.8, and the lead's zero at 19 Hz).
SERVO_ORDERS = {"x": (7, 3), "y": (3, 1), "z": (3, 1)}


@dataclass(frozen=True)
class SineTest:
    """A stream of sine tests on one axis."""

    freq_hz: tuple[float, ...] = tuple(np.geomspace(0.5, 40.0, 30).round(6))
    max_travel: float = 10e-3  # m, position amplitude at most (from the velocity constant)
    max_drive: float = 2.0  # V
    settle_periods: float = 3.0
    settle_min_s: float = 0.5
    measure_periods: float = 4.0
    measure_min_s: float = 1.0
    # m, the tests' sensor noise: the paper's 10 um (a run's own default is none on the servo
    # drives, whose measurement is the encoder's count; the tests keep the noise of a rig)
    noise_std: float = DEFAULT_NOISE_STD
    seed: int = 0

    def __post_init__(self) -> None:
        f = np.asarray(self.freq_hz, dtype=float)
        if f.size < 2 or np.any(f <= 0) or np.any(np.diff(f) <= 0):
            raise ValueError(f"test frequencies must be positive and increasing; got {f.tolist()}")


@dataclass(frozen=True)
class FrequencyResponse:
    axis: str
    freq_hz: np.ndarray
    response: np.ndarray  # complex, m/V
    amplitude_v: np.ndarray
    sample_rate: float
    velocity_constant: float


def default_test(physics: GantryPhysics, axis: str, seed: int = 0) -> SineTest:
    """The sine test of ``axis`` on ``physics``: :class:`SineTest`'s, or on servo drives with
    its amplitude at most 0.8 of what the velocity loop's proportional part turns into the
    peak force (the 2 V default at 40 Hz asks X's servo for about 7 kN, and a response
    clamped at the force limit cannot be fitted)."""
    test = SineTest(seed=seed)
    if not physics.servo:
        return test
    gain = float(physics.model.actuator_gainprm[physics.actuator_index(axis), 0])  # N/V
    cap = 0.8 * physics.drive_ratings()[axis].peak_force_n / gain
    return replace(test, max_drive=min(test.max_drive, cap))


def _initial_state(physics: GantryPhysics) -> np.ndarray:
    physics.reset()
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.zeros(mujoco.mj_stateSize(physics.model, spec))
    mujoco.mj_getState(physics.model, physics.data, state, spec)
    return state


def _rollout(physics: GantryPhysics, controls: np.ndarray, lengths=None) -> np.ndarray:
    """Sensor data of open-loop runs from home: controls (nbatch, nstep, nu); each run's
    reading at step k is the state before that step's integration."""
    if physics.has_rate_forces:
        return _stepped(physics, controls, lengths)
    state0 = _initial_state(physics)
    nthread = max(1, min(os.cpu_count() or 1, controls.shape[0]))
    datas = [mujoco.MjData(physics.model) for _ in range(nthread)]
    _, sensordata = rollout.rollout(physics.model, datas, state0[None], controls)
    return sensordata


def _stepped(physics: GantryPhysics, controls: np.ndarray, lengths) -> np.ndarray:
    """As :func:`_rollout`, stepping each run in turn (the physics-rate forces need it)."""
    nbatch, nstep, _ = controls.shape
    d = physics.data
    out = np.zeros((nbatch, nstep, physics.model.nsensordata))
    for i in range(nbatch):
        n = nstep if lengths is None else int(lengths[i])
        physics.reset()
        for k in range(n):
            out[i, k] = d.sensordata
            d.ctrl[:] = controls[i, k]
            physics.step(1)
    return out


def estimate_frequency_response(
    axis: str,
    test: SineTest | None = None,
    physics: GantryPhysics | None = None,
    rig: dict[str, AxisRig] | None = None,
) -> FrequencyResponse:
    """Sine-stream estimate of ``axis``'s response from drive (V) to measured position (m),
    on the rig with ``rig``'s effects on every axis (default the rig's own,
    :data:`gantry_sim.rig.axis_rig.RIG`). ``test`` defaults to :func:`default_test`'s."""
    if axis not in AXES:
        raise ValueError(f"axis {axis!r} is unknown; known: {', '.join(AXES)}")
    if physics is None:
        physics = GantryPhysics()
        return _estimate(axis, test or default_test(physics, axis), physics, rig)
    test = test or default_test(physics, axis)
    # The caller's physics: its own rig's effects are given back afterwards.
    m = physics.model
    saved = (
        m.dof_frictionloss.copy(),
        m.dof_damping.copy(),
        dict(physics._axis_rigs),
        physics._rate_items,
        physics.data.qfrc_applied.copy(),
    )
    try:
        return _estimate(axis, test, physics, rig)
    finally:
        loss, damping, rigs, items, qfrc = saved
        m.dof_frictionloss[:] = loss
        m.dof_damping[:] = damping
        physics._axis_rigs.clear()
        physics._axis_rigs.update(rigs)
        physics._rate_items = items
        physics.data.qfrc_applied[:] = qfrc


def _estimate(axis, test, physics, rig) -> FrequencyResponse:
    rigs = dict(servo_rig() if physics.servo else RIG) | dict(rig or {})
    for a in AXES:
        physics.set_axis_rig(a, rigs[a])
    resolution = rigs[axis].encoder_resolution_m
    m = physics.model
    h = physics.timestep
    # The drive input feeds one actuator, or the servo's two (its PI loop) alike.
    inputs = physics.actuator_indices(axis)
    y_col = physics.sensor_index(axis)
    rng = np.random.default_rng(test.seed)
    f = np.asarray(test.freq_hz, dtype=float)
    if np.any(f >= 0.5 / h):
        raise ValueError(f"test frequencies must lie below the physics Nyquist {0.5 / h:g} Hz")
    # Velocity constant from 0.5 s at a constant 0.2 V (slope over the last 0.2 s).
    n0 = round(0.5 / h)
    ramp = np.zeros((1, n0, m.nu))
    ramp[0, :, list(inputs)] = 0.2
    y0 = _rollout(physics, ramp)[0, :, y_col]
    k = round(0.2 / h)
    vc = abs((y0[-1] - y0[-1 - k]) / (k * h) / 0.2)
    w = 2 * np.pi * f
    amp = np.minimum(test.max_drive, test.max_travel * w / vc)
    settle = np.maximum(test.settle_periods / f, test.settle_min_s)
    periods = np.ceil(np.maximum(test.measure_periods, test.measure_min_s * f))
    n_settle = np.round(settle / h).astype(int)
    n_total = n_settle + np.round(periods / f / h).astype(int)
    nstep = int(n_total.max())
    t = np.arange(nstep) * h
    controls = np.zeros((f.size, nstep, m.nu))
    for i in range(f.size):
        wave = amp[i] * np.cos(w[i] * t[: n_total[i]])
        for u in inputs:
            controls[i, : n_total[i], u] = wave
    sensors = _rollout(physics, controls, n_total)
    response = np.empty(f.size, dtype=complex)
    for i in range(f.size):
        sl = slice(n_settle[i], n_total[i])
        tt = t[sl]
        y = sensors[i, sl, y_col]
        if resolution:
            y = np.round(y / resolution) * resolution
        y = y + test.noise_std * rng.standard_normal(tt.size)
        X = np.column_stack((np.cos(w[i] * tt), np.sin(w[i] * tt), np.ones_like(tt), tt))
        (a, b, _, _), *_ = np.linalg.lstsq(X, y, rcond=None)
        # y = Re(Y e^{jwt}); the input is held over each timestep, which delays it by half a
        # step: removed, to compare with G(jw).
        response[i] = (a - 1j * b) / amp[i] * np.exp(1j * w[i] * h * 0.5)
    return FrequencyResponse(axis, f, response, amp, 1.0 / h, vc)


def discretize(model: FittedModel, dt: float) -> DiscretePlant:
    """Zero-order-hold discretization (python-control) as eq. (1), b in m/V."""
    return zoh(model.zeros, model.poles, model.gain, dt)


@dataclass(frozen=True)
class IdentifiedAxis:
    axis: str
    frf: FrequencyResponse
    model: FittedModel
    plant: DiscretePlant
    provenance: dict = field(default_factory=dict)


def identify_axis(
    axis: str,
    *,
    test: SineTest | None = None,
    orders: tuple[int, int] | None = None,
    dt: float = CONTROL_DT,
    physics: GantryPhysics | None = None,
    rig: dict[str, AxisRig] | None = None,
) -> IdentifiedAxis:
    """Sine-stream test on the rig with ``rig``'s effects (default the rig's), fit
    (``orders`` = (poles, zeros), one pole at the origin) and ZOH."""
    physics = physics or GantryPhysics()
    test = test or default_test(physics, axis)
    rigs = dict(servo_rig() if physics.servo else RIG) | dict(rig or {})
    frf = estimate_frequency_response(axis, test, physics, rigs)
    poles, zeros = orders or (SERVO_ORDERS if physics.servo else DEFAULT_ORDERS)[axis]
    model = fit_transfer_function(
        frf.freq_hz, frf.response, poles=poles, zeros=zeros, sample_rate=frf.sample_rate
    )
    plant = discretize(model, dt)
    provenance = {
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "model_file": str(physics.path.name),
        "physics_timestep_s": physics.timestep,
        "rig": {a: asdict(r) for a, r in sorted(rigs.items())},
        "test": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(test).items()},
        "amplitude_v": frf.amplitude_v.tolist(),
        "velocity_constant_estimate": frf.velocity_constant,
        "orders": {"poles": poles, "zeros": zeros, "integrator": True},
        "fit_error": {
            "max_db": model.max_error_db,
            "max_deg": model.max_error_deg,
            "rms_db": model.rms_error_db,
        },
    }
    return IdentifiedAxis(axis, frf, model, plant, provenance)
