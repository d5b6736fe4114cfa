"""Frequency-response tests of the simulated axes and their fits.

As on the rig: each axis is driven by a stream of sine tests, the settling part of each test
is discarded, and the response is estimated by least squares on the rest, with a constant and
a linear trend removed (the axis integrates its drive, so a transient leaves an offset and
noise a drift); the fit's residual gives each point's standard deviation. The amplitude of
each test is set from a first short constant-drive test of the axis's velocity constant, to
keep the travel and the drive within bounds. The three axes are tested at once (orthogonal
prismatic joints: no axis's drive moves another). Without physics-rate forces the tests run
in multi-threaded ``mujoco.rollout`` calls; with force ripple or Stribeck friction on (forces
updated at every physics step, :mod:`gantry_sim.rig.axis_rig`), they are stepped one by one
(:meth:`GantryPhysics.open_loop`), in as many threads as :func:`stream_threads` gives, each on
a copy of the physics (:meth:`GantryPhysics.copy`): every run starts from the ``home``
keyframe, so the readings are the same bits whatever the number of threads. The axes carry
the rig's effects as in the runs: friction, ripple, and each reading rounded to the
encoder's resolution before the sensor noise is added.
Each axis's fit, and its order, are :mod:`gantry_sim.identification.fit`'s.
"""

from __future__ import annotations

import datetime
import os
import threading
from dataclasses import asdict, dataclass, field, replace

import mujoco
import numpy as np
from mujoco import rollout

from controllers import DiscretePlant

from ..rig.axis_models import zoh
from ..rig.axis_rig import AxisRig, drive_rig
from ..rig.effects import DEFAULT_NOISE_STD
from ..rig.physics import AXES, GantryPhysics
from ..rig.task import CONTROL_DT, DEFAULT_HARMONICS, TaskSpec
from .fit import FittedModel, OrderChoice, fit_transfer_function, select_order

__all__ = [
    "FrequencyResponse",
    "IdentifiedAxis",
    "SineTest",
    "default_test",
    "discretize",
    "error_band",
    "estimate_frequency_response",
    "estimate_frequency_responses",
    "identify_axes",
    "identify_axis",
    "sine_test_frequencies",
    "stream_threads",
]


# The top of the test band, Hz: 0.8 of the control's Nyquist frequency, over the loops'
# crossovers and the axes' flexible modes.
TOP_TEST_HZ = 40.0
TEST_POINTS = 33


def sine_test_frequencies(
    points: int = TEST_POINTS, harmonics: int = DEFAULT_HARMONICS, top_hz: float = TOP_TEST_HZ
) -> tuple[float, ...]:
    """The sine tests' frequencies, Hz: the band of the internal model's ``harmonics``
    harmonics of the task's cycle (by default 0.5 to 5 Hz of the 2 s cycle) on a grid of half
    their spacing, each harmonic and the midpoints between them, then geometric steps up to
    ``top_hz``, ``points`` in all. The task's references have all but 1.3e-5 of their power
    in the default band (Z's; X's and Y's all of it): the ZPETC feedforward inverts the model
    there, and the learning factor is set at its harmonics.

    Raises ValueError when ``points`` leaves no step above the band or ``top_hz`` is not
    above it."""
    cycle = TaskSpec().cycle_period
    low = np.arange(2, 2 * harmonics + 1) / (2 * cycle)
    if not points > low.size or not top_hz > low[-1]:
        raise ValueError(
            f"sine tests of {points} points up to {top_hz} Hz: the band of {harmonics} "
            f"harmonics takes {low.size} points up to {low[-1]:g} Hz, and at least one must lie "
            "above it"
        )
    high = np.geomspace(low[-1], top_hz, points - low.size + 1)[1:]
    return tuple(float(f) for f in np.concatenate((low, high)).round(6))


@dataclass(frozen=True)
class SineTest:
    """A stream of sine tests on one axis."""

    freq_hz: tuple[float, ...] = sine_test_frequencies()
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
    std: np.ndarray  # m/V: each point's standard deviation, E|response - true|^2 = std^2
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


CHUNK_FILL = 0.7  # a rollout pads its runs to its longest; runs this much shorter go apart


def _chunks(lengths: np.ndarray) -> list[np.ndarray]:
    """The runs (indices), longest first, in groups whose shortest is at least CHUNK_FILL of
    their longest: a rollout steps every run of a call as long as the longest, so the
    padding stays under 30 % of the steps (one call for all: 3.7 times the steps)."""
    order = np.argsort(-lengths, kind="stable")
    groups, current = [], [order[0]]
    for i in order[1:]:
        if lengths[i] < CHUNK_FILL * lengths[current[0]]:
            groups.append(np.array(current))
            current = []
        current.append(i)
    groups.append(np.array(current))
    return groups


def _rollout(physics: GantryPhysics, controls: np.ndarray, lengths=None, threads: int = 1):
    """Sensor data of open-loop runs from home: controls (nbatch, nstep, nu), run i's first
    ``lengths[i]`` steps (all by default); each run's reading at step k is the state before
    that step's integration (zeros past its length)."""
    if physics.has_rate_forces:
        return _stepped(physics, controls, lengths, threads)
    nbatch, nstep, _ = controls.shape
    lengths = np.full(nbatch, nstep) if lengths is None else np.asarray(lengths, dtype=int)
    state0 = _initial_state(physics)
    out = np.zeros((nbatch, nstep, physics.model.nsensordata))
    nthread = max(1, min(threads, nbatch))
    datas = [mujoco.MjData(physics.model) for _ in range(nthread)]
    for group in _chunks(lengths):
        n = int(lengths[group].max())
        _, sensordata = rollout.rollout(
            physics.model, datas[: min(nthread, group.size)], state0[None], controls[group, :n]
        )
        out[group, :n] = sensordata
    return out


# At most this many threads step a stream's runs: each needs its own copy of the physics, and
# the stream's longest run bounds the time beyond a few.
MAX_TEST_THREADS = 8


def stream_threads(threads: int | None = None) -> int:
    """The threads a sine-test stream is stepped in: ``threads`` (an int >= 1), or by default
    the CPUs this process may run on, at most :data:`MAX_TEST_THREADS`."""
    if threads is None:
        try:
            available = len(os.sched_getaffinity(0))
        except AttributeError:  # not on Linux
            available = os.cpu_count() or 1
        return max(1, min(available, MAX_TEST_THREADS))
    if isinstance(threads, bool) or not isinstance(threads, int):
        raise TypeError(f"threads must be an int >= 1 or None; got {threads!r}")
    if threads < 1:
        raise ValueError(f"threads must be at least 1; got {threads}")
    return threads


def _stepped(physics: GantryPhysics, controls: np.ndarray, lengths, threads: int = 1) -> np.ndarray:
    """As :func:`_rollout`, stepping each run from ``home`` (the physics-rate forces need it):
    the runs shared out, longest first, among ``threads`` threads, each with a physics of its
    own (this one and copies of it). A run that fails does not stop the others; the failure of
    the first run in order is raised, as one thread stepping them in order would."""
    nbatch, nstep, _ = controls.shape
    lengths = np.full(nbatch, nstep) if lengths is None else np.asarray(lengths, dtype=int)
    out = np.zeros((nbatch, nstep, physics.model.nsensordata))
    if physics.physics_backend != "native":  # the Python physics holds the GIL: one thread
        threads = 1
    threads = min(threads, nbatch)
    queue = iter(np.argsort(-lengths, kind="stable").tolist())
    take = threading.Lock()
    failures: dict[int, BaseException] = {}
    stop = threading.Event()

    def work(ph: GantryPhysics) -> None:
        while not stop.is_set():
            with take:
                i = next(queue, None)
            if i is None:
                return
            try:
                ph.reset()
                out[i, : lengths[i]] = ph.open_loop(controls[i, : lengths[i]])
            except Exception as exc:  # raised below, in run order
                failures[i] = exc

    helpers = [
        threading.Thread(target=work, args=(physics.copy(),), daemon=True)
        for _ in range(threads - 1)
    ]
    for t in helpers:
        t.start()
    try:
        work(physics)  # this thread steps too: an interrupt reaches it between runs
    finally:
        stop.set()
        for t in helpers:
            t.join()
    if failures:
        raise failures[min(failures)]
    return out


def estimate_frequency_response(
    axis: str,
    test: SineTest | None = None,
    physics: GantryPhysics | None = None,
    rig: dict[str, AxisRig] | None = None,
    *,
    threads: int | None = None,
) -> FrequencyResponse:
    """Sine-stream estimate of ``axis``'s response from drive (V) to measured position (m),
    on the rig with ``rig``'s effects on every axis (default the rig's own,
    :data:`gantry_sim.rig.axis_rig.RIG`), the other axes held at zero drive. ``test``
    defaults to :func:`default_test`'s; ``threads`` as :func:`estimate_frequency_responses`'."""
    tests = None if test is None else {axis: test}
    return estimate_frequency_responses((axis,), tests, physics, rig, threads=threads)[axis]


def estimate_frequency_responses(
    axes=AXES,
    tests: dict[str, SineTest] | None = None,
    physics: GantryPhysics | None = None,
    rig: dict[str, AxisRig] | None = None,
    *,
    threads: int | None = None,
) -> dict[str, FrequencyResponse]:
    """:func:`estimate_frequency_response` of each of ``axes``, all driven at once: each run
    of the stream drives every one of them at its frequency, with its own amplitude. The
    gantry's axes are orthogonal prismatic joints, whose mass matrix is diagonal: no axis's
    drive moves another (the MJCF's linearization couples them by exactly 0), so the three
    tests take the time of one. ``tests`` (default :func:`default_test`'s) must share their
    frequencies and durations. The stream's runs are stepped in ``threads`` threads (default
    :func:`stream_threads`'), with the same bits whatever their number."""
    threads = stream_threads(threads)
    axes = tuple(axes)
    for axis in axes:
        if axis not in AXES:
            raise ValueError(f"axis {axis!r} is unknown; known: {', '.join(AXES)}")
    if not axes or len(set(axes)) != len(axes):
        raise ValueError(f"axes must be distinct and at least one; got {axes}")
    if physics is None:
        physics = GantryPhysics()
        tests = {a: (tests or {}).get(a) or default_test(physics, a) for a in axes}
        return _estimate(axes, tests, physics, rig, threads)
    tests = {a: (tests or {}).get(a) or default_test(physics, a) for a in axes}
    with physics.rig_effects_kept():  # the caller's physics: its own rig's effects kept
        return _estimate(axes, tests, physics, rig, threads)


_TIMING = ("freq_hz", "settle_periods", "settle_min_s", "measure_periods", "measure_min_s")


def _estimate(axes, tests, physics, rig, threads) -> dict[str, FrequencyResponse]:
    first = tests[axes[0]]
    for a in axes[1:]:
        if any(getattr(tests[a], k) != getattr(first, k) for k in _TIMING):
            raise ValueError(
                f"the tests of axes {', '.join(axes)} run at once: their {', '.join(_TIMING)} "
                "must agree"
            )
    rigs = dict(drive_rig(physics.drive)) | dict(rig or {})
    for a in AXES:
        physics.set_axis_rig(a, rigs[a])
    m = physics.model
    h = physics.timestep
    # The drive input feeds one actuator, or the servo's two (its PI loop) alike.
    inputs = {a: physics.actuator_indices(a) for a in axes}
    f = np.asarray(first.freq_hz, dtype=float)
    if np.any(f >= 0.5 / h):
        raise ValueError(f"test frequencies must lie below the physics Nyquist {0.5 / h:g} Hz")
    # Velocity constants from 0.5 s at a constant 0.2 V (slope over the last 0.2 s).
    n0 = round(0.5 / h)
    ramp = np.zeros((1, n0, m.nu))
    for a in axes:
        ramp[0, :, list(inputs[a])] = 0.2
    y0 = _rollout(physics, ramp)[0]
    k = round(0.2 / h)
    w = 2 * np.pi * f
    settle = np.maximum(first.settle_periods / f, first.settle_min_s)
    periods = np.ceil(np.maximum(first.measure_periods, first.measure_min_s * f))
    n_settle = np.round(settle / h).astype(int)
    n_total = n_settle + np.round(periods / f / h).astype(int)
    nstep = int(n_total.max())
    t = np.arange(nstep) * h
    vc, amp = {}, {}
    controls = np.zeros((f.size, nstep, m.nu))
    for a in axes:
        y_col = physics.sensor_index(a)
        vc[a] = abs((y0[-1, y_col] - y0[-1 - k, y_col]) / (k * h) / 0.2)
        amp[a] = np.minimum(tests[a].max_drive, tests[a].max_travel * w / vc[a])
        for i in range(f.size):
            wave = amp[a][i] * np.cos(w[i] * t[: n_total[i]])
            for u in inputs[a]:
                controls[i, : n_total[i], u] = wave
    sensors = _rollout(physics, controls, n_total, threads)
    out = {}
    for a in axes:
        out[a] = _response(
            a,
            tests[a],
            rigs[a],
            physics.sensor_index(a),
            sensors,
            f,
            amp[a],
            n_settle,
            n_total,
            t,
            h,
            vc[a],
        )
    return out


def _response(axis, test, rig, y_col, sensors, f, amp, n_settle, n_total, t, h, vc):
    """One axis's response from the runs' readings: least squares on each run's measured
    part, its reading rounded to the encoder's count and the test's noise added."""
    resolution = rig.encoder_resolution_m
    rng = np.random.default_rng(test.seed)
    w = 2 * np.pi * f
    response = np.empty(f.size, dtype=complex)
    std = np.empty(f.size)
    for i in range(f.size):
        sl = slice(n_settle[i], n_total[i])
        tt = t[sl]
        y = sensors[i, sl, y_col]
        if resolution:
            y = np.round(y / resolution) * resolution
        y = y + test.noise_std * rng.standard_normal(tt.size)
        X = np.column_stack((np.cos(w[i] * tt), np.sin(w[i] * tt), np.ones_like(tt), tt))
        coef, rss, *_ = np.linalg.lstsq(X, y, rcond=None)
        a, b = coef[0], coef[1]
        # y = Re(Y e^{jwt}); the input is held over each timestep, which delays it by half a
        # step: removed, to compare with G(jw).
        response[i] = (a - 1j * b) / amp[i] * np.exp(1j * w[i] * h * 0.5)
        # The estimate's standard deviation from the fit's own residual: var(a) + var(b),
        # sigma^2 (X^T X)^-1 with sigma^2 = RSS / (n - 4) (the noise, the encoder's rounding
        # and what the axis's nonlinearity leaves at other frequencies).
        dof = max(1, tt.size - 4)
        resid = float(rss[0]) if rss.size else float(np.sum((y - X @ coef) ** 2))
        cov = resid / dof * np.linalg.inv(X.T @ X)
        std[i] = np.sqrt(cov[0, 0] + cov[1, 1]) / amp[i]
    return FrequencyResponse(axis, f, response, amp, std, 1.0 / h, vc)


def error_band(model: FittedModel, frf: FrequencyResponse) -> dict:
    """The fitted model's relative error band at the test's frequencies: how far the true
    response may lie from the model, |G_true / G_model - 1|, bounded by the fit's residual
    there plus two of the point's standard deviations (about 95 % for each point)."""
    g = model.response(frf.freq_hz)
    bound = (np.abs(g - frf.response) + 2 * frf.std) / np.abs(g)
    return {
        "freq_hz": frf.freq_hz.tolist(),
        "relative": bound.tolist(),
        "std_relative": (frf.std / np.abs(frf.response)).tolist(),
        "definition": "|G_true / G_model - 1| <= (|G_model - H| + 2 std) / |G_model| at each "
        "test frequency, H the measured point and std its standard deviation",
    }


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
    selection: OrderChoice | None = None  # the criterion's candidates and choice


def identify_axis(
    axis: str,
    *,
    test: SineTest | None = None,
    orders: tuple[int, int] | None = None,
    dt: float = CONTROL_DT,
    physics: GantryPhysics | None = None,
    rig: dict[str, AxisRig] | None = None,
    threads: int | None = None,
) -> IdentifiedAxis:
    """Sine-stream test of ``axis`` on the rig with ``rig``'s effects (default the rig's),
    fit and ZOH: :func:`identify_axes` of one axis."""
    tests = None if test is None else {axis: test}
    return identify_axes(
        (axis,), tests=tests, orders=orders, dt=dt, physics=physics, rig=rig, threads=threads
    )[axis]


def identify_axes(
    axes=AXES,
    *,
    tests: dict[str, SineTest] | None = None,
    orders: tuple[int, int] | dict | None = None,
    dt: float = CONTROL_DT,
    physics: GantryPhysics | None = None,
    rig: dict[str, AxisRig] | None = None,
    compare: bool = True,
    threads: int | None = None,
) -> dict[str, IdentifiedAxis]:
    """Sine-stream tests of ``axes``, all at once (:func:`estimate_frequency_responses`), on
    the rig with ``rig``'s effects (default the rig's); each axis's fit and its ZOH.

    ``orders`` = (poles, zeros), one pole at the origin, for every axis, or a dict of them by
    axis (an axis it leaves out, or maps to None, is chosen); by default each axis's order is
    the one its data supports (:func:`gantry_sim.identification.fit.select_order`, with the
    points' standard deviations from the test). With an order given, ``compare`` also makes
    and records the criterion's choice (``provenance.orders.selection``; None without).
    ``threads``: the sine tests' (:func:`estimate_frequency_responses`)."""
    physics = physics or GantryPhysics()
    tests = {a: (tests or {}).get(a) or default_test(physics, a) for a in axes}
    rigs = dict(drive_rig(physics.drive)) | dict(rig or {})
    by_axis = orders if isinstance(orders, dict) else dict.fromkeys(axes, orders)
    frfs = estimate_frequency_responses(axes, tests, physics, rigs, threads=threads)
    return {
        a: _identified(a, frfs[a], tests[a], by_axis.get(a), dt, physics, rigs, compare)
        for a in axes
    }


def _identified(axis, frf, test, orders, dt, physics, rigs, compare) -> IdentifiedAxis:
    selection = None
    if orders is None or compare:
        selection = select_order(
            frf.freq_hz, frf.response, sample_rate=frf.sample_rate, std=frf.std
        )
    if orders is None:
        poles, zeros, model = selection.poles, selection.zeros, selection.model
    else:
        poles, zeros = orders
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
        "orders": {
            "poles": poles,
            "zeros": zeros,
            "integrator": True,
            "given": orders is not None,
            "selection": None if selection is None else selection.as_dict(),
        },
        "fit_error": {
            "max_db": model.max_error_db,
            "max_deg": model.max_error_deg,
            "rms_db": model.rms_error_db,
        },
        "error_band": error_band(model, frf),
    }
    return IdentifiedAxis(axis, frf, model, plant, provenance, selection)
