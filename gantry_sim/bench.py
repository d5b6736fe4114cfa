"""Benchmarks: measured speeds, each as a ratio against a baseline timed in the same run.

Run them all with ``gantry-sim bench``, or one by one with ``python scripts/bench_*.py``.
Per-step timings take the best of several repeats, the usual way to reduce the noise of a
shared machine; the gantry's and the recording's ratios are medians of per-repeat ratios of
loops timed back to back, so that the machine's drifts do not fall between them.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable

import numpy as np

from controllers import (
    InternalModel,
    Limits,
    LinearController,
    minimal_controller,
    nmss_controller,
    simulate_loop,
)
from controllers.kernel import KERNELS_VARIABLE, kernel_backend

from .design.names import DEFAULT_MODEL
from .paper.case_studies import (
    CASE_STUDY_2_LIMITS,
    CASE_STUDY_2_PLANT,
    case_study_1_plant,
    case_study_2_disturbance,
)

__all__ = [
    "bench_all",
    "bench_controllers",
    "bench_effects",
    "bench_gantry",
    "bench_identify",
    "bench_recording",
    "bench_startup",
    "bench_sweep",
]


def _best(fn: Callable[[], object], repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _numpy_step(controller: LinearController) -> Callable[[float], float]:
    """Baseline: the same controller as numpy matrix products, the usual way to write it:
    u = C x + D e, u_act = sat(u), x' = A_s x + B_e e + B_u u_act."""
    A_s, B_e, B_u, C, D = controller.saturated_state_space()
    B_e, B_u, C, D = B_e[:, 0], B_u[:, 0], C[0], D[0, 0]
    x = np.zeros(A_s.shape[0])
    lo, hi = controller.limits.lower, controller.limits.upper

    def step(e: float) -> float:
        nonlocal x
        u = float(C @ x + D * e)
        ua = min(max(u, lo), hi)
        x = A_s @ x + B_e * e + B_u * ua
        return ua

    return step


def _per_step_us(
    controller, steps: int, repeats: int, *, numpy: bool = False
) -> tuple[float, float | None]:
    errors = (1e-4 * np.random.default_rng(0).standard_normal(steps)).tolist()
    if numpy:  # measurements as read from a numpy array: numpy float64 scalars
        errors = list(np.array(errors))
    step = controller.step

    def ours():
        for e in errors:
            step(e, 0.0)

    if not isinstance(controller, LinearController):
        return _best(ours, repeats) / steps * 1e6, None
    base_step = _numpy_step(controller)

    def baseline():
        for e in errors:
            base_step(e)

    return _best(ours, repeats) / steps * 1e6, _best(baseline, repeats) / steps * 1e6


def _python_control_loop(controller: LinearController, steps: int) -> Callable[[], object]:
    """The case study 2 loop built from python-control systems, the same controller inside."""
    import control as ct

    kernel = controller.kernel
    lo, hi = controller.limits.lower, controller.limits.upper

    def update(t, x, u, params):
        s = list(x)
        kernel(s, u[0] - u[1], lo, hi, False)
        return np.array(s)

    def output(t, x, u, params):
        return np.array([kernel(list(x), u[0] - u[1], lo, hi, False)[2]])

    ctrl = ct.nlsys(
        update, output, inputs=["y", "r"], outputs=["u"], states=controller.state_size, dt=1
    )
    A, B, C, D = ct.ssdata(ct.tf2ss(CASE_STUDY_2_PLANT.transfer_function()))
    plant = ct.ss(A, B, C, D, dt=1, inputs=["v"], outputs=["y"])
    junction = ct.summing_junction(inputs=["u", "mu"], output="v", dt=1)
    loop = ct.interconnect([ctrl, plant, junction], inplist=["r", "mu"], outlist=["y", "u"], dt=1)
    T = np.arange(steps)
    U = np.vstack((np.ones(steps), [case_study_2_disturbance(k) for k in T]))
    return lambda: ct.input_output_response(loop, T, U)


@contextlib.contextmanager
def _kernels(backend: str):
    """Controllers built inside run ``backend``'s step kernels (:data:`KERNELS_VARIABLE`)."""
    before = os.environ.get(KERNELS_VARIABLE)
    os.environ[KERNELS_VARIABLE] = backend
    try:
        yield
    finally:
        if before is None:
            del os.environ[KERNELS_VARIABLE]
        else:
            os.environ[KERNELS_VARIABLE] = before


def bench_controllers(*, steps: int = 20000, loop_steps: int = 10000, repeats: int = 5) -> dict:
    """Per-step cost of each controller and the case study 2 loop's speed-up.

    Returns a dict: ``controller_step_us[name]`` (this project's step, microseconds, with
    the step kernels of ``kernels``: ``"c"`` or ``"python"``,
    :func:`controllers.kernel.kernel_backend`), ``python_kernel_step_us[name]`` (the gantry
    controllers' with the generated Python kernels),
    ``numpy_step_us[name]`` (baseline), ``case_study_2_loop_s`` and
    ``case_study_2_input_output_response_s`` (python-control, same loop, same run) and
    ``case_study_2_speedup_vs_python_control``.
    """
    x_axis = case_study_1_plant("mm")
    three = dict(period=200, harmonics=(1, 2, 3), dc=True)
    limits = Limits(-10.0, 10.0)
    cs2_dc = InternalModel(dc=True)
    controllers = {
        "nmss-exact cs1 dc+3h modal": nmss_controller(
            x_axis, InternalModel(**three, realization="modal"), limits=limits
        ),
        "nmss-exact cs1 dc+3h companion": nmss_controller(
            x_axis, InternalModel(**three), limits=limits
        ),
        "nmss-exact cs1 dc+20h modal": nmss_controller(
            x_axis,
            InternalModel(period=200, harmonics=tuple(range(1, 21)), realization="modal"),
            limits=limits,
        ),
        "minimal cs1 dc+3h modal": minimal_controller(
            x_axis, InternalModel(**three, realization="modal"), limits=limits
        ),
        "nmss-exact cs2": nmss_controller(CASE_STUDY_2_PLANT, cs2_dc, limits=CASE_STUDY_2_LIMITS),
        "nmss-paper cs2": nmss_controller(
            CASE_STUDY_2_PLANT, cs2_dc, limits=CASE_STUDY_2_LIMITS, variant="paper"
        ),
        "minimal cs2": minimal_controller(CASE_STUDY_2_PLANT, cs2_dc, limits=CASE_STUDY_2_LIMITS),
    }
    from .design.kinds import build_controller

    gantry_kinds = ("nmss", "minimal", "pid", "plugin-rc")
    for kind in gantry_kinds:
        controllers[f"{kind} gantry x (identified model)"] = build_controller(kind, "x")
    ours, baseline = {}, {}
    for name, controller in controllers.items():
        ours[name], baseline[name] = _per_step_us(controller, steps, repeats)
    # The NMSS's step with numpy float64 measurements against floats, in the same run.
    x_nmss = "nmss gantry x (identified model)"
    numpy_ratios = []
    for _ in range(repeats):
        as_numpy = _per_step_us(controllers[x_nmss], steps, 1, numpy=True)[0]
        numpy_ratios.append(as_numpy / _per_step_us(controllers[x_nmss], steps, 1)[0])
    # The same gantry controllers with the generated Python kernels instead of the C
    # extension's (controllers.kernel.kernel_backend), timed the same way.
    python_kernels = {}
    with _kernels("python"):
        for kind in gantry_kinds:
            name = f"{kind} gantry x (identified model)"
            c = build_controller(kind, "x")
            python_kernels[name] = _per_step_us(c, steps, repeats)[0]

    # Both loops are built before the clock starts; each run starts from rest.
    c = nmss_controller(CASE_STUDY_2_PLANT, cs2_dc, limits=CASE_STUDY_2_LIMITS)

    def our_loop():
        c.reset()
        simulate_loop(
            CASE_STUDY_2_PLANT,
            c,
            steps=loop_steps,
            reference=1.0,
            disturbance=case_study_2_disturbance,
        )

    loop_s = _best(our_loop, repeats)
    reference_c = nmss_controller(CASE_STUDY_2_PLANT, cs2_dc, limits=CASE_STUDY_2_LIMITS)
    ioresp_s = _best(_python_control_loop(reference_c, loop_steps), 2)
    return {
        "controller_step_us": ours,
        "kernels": kernel_backend(),
        "python_kernel_step_us": python_kernels,
        "numpy_step_us": baseline,
        "numpy_float64_over_float_step": float(np.median(numpy_ratios)),
        "numpy_float64_over_float_step_spread": [min(numpy_ratios), max(numpy_ratios)],
        "case_study_2_loop_steps": loop_steps,
        "case_study_2_loop_s": loop_s,
        "case_study_2_input_output_response_s": ioresp_s,
        "case_study_2_speedup_vs_python_control": ioresp_s / loop_s,
    }


def replay_physics(run, physics) -> list:
    """Step ``physics`` through the physics of ``run`` with no controller: each control
    period's drive inputs as the run applied them, the task's events as it ran them.

    The same physics work as the run (contacts on the belt, the grasp's weld), without the
    controllers and the loop around them; it reproduces the run's states bit for bit (tested),
    so a ratio against it measures what the loop itself costs. Runs with a payload change are
    not replayed (the payload is not part of the run's record). Returns the task's events.
    """
    from .rig.mjcf import AXES
    from .rig.task import TaskRunner

    substeps = physics.substeps(run.task.control_dt)
    drives = np.stack([run.axes[a].applied + run.axes[a].disturbance for a in AXES], axis=1)
    physics.reset()
    runner = TaskRunner(run.task, physics)
    set_drive = physics.set_drive
    for k, (ux, uy, uz) in enumerate(drives.tolist()):
        set_drive("x", ux)
        set_drive("y", uy)
        set_drive("z", uz)
        physics.step(substeps)
        runner.update(k + 1)
    return runner.events


def bare_inputs_physics(run, physics) -> list:
    """:func:`replay_physics` with MuJoCo alone: each control period's drive inputs as the
    run applied them, then one ``mj_step(m, d, nstep=...)`` with no physics-rate work of the
    project's (no ripple, no Stribeck level, no drive statistics or fold-back), the task's
    events as the run ran them. The bare physics loop a run is compared with. Returns the
    task's events (the run's own, where the rig's physics-rate forces do not change them)."""
    import mujoco

    from .rig.mjcf import AXES
    from .rig.task import TaskRunner

    substeps = physics.substeps(run.task.control_dt)
    drives = np.stack([run.axes[a].applied + run.axes[a].disturbance for a in AXES], axis=1)
    physics.reset()
    m, d = physics.model, physics.data
    runner = TaskRunner(run.task, physics)
    set_drive, step = physics.set_drive, mujoco.mj_step
    for k, (ux, uy, uz) in enumerate(drives.tolist()):
        set_drive("x", ux)
        set_drive("y", uy)
        set_drive("z", uz)
        step(m, d, nstep=substeps)
        runner.update(k + 1)
    return runner.events


# The drives bench_gantry times, in each repeat: the default (servo amplifiers,
# models/scene-servo.xml) and the earlier ideal dampers (models/scene.xml).
GANTRY_DRIVES = ("servo", "ideal-damper")


def _range(values) -> list[float]:
    v = np.asarray(values, dtype=float)
    return [float(v.min()), float(v.max())]


def bench_gantry(*, duration: float = 60.0, repeats: int = 7, sleep: bool = True) -> dict:
    """Real-time factor of a pick-and-place run against bare physics loops, same run, on
    both drives.

    ``bare``: the default drives' model (servo, ``GantryPhysics()``) stepped by MuJoCo alone
    with constant (zero) controls, the parts parked: the issue's baseline, which has none of
    the task's contacts or grasps nor the servo's physics-rate work. On each drive of
    :data:`GANTRY_DRIVES` (the servo drives, the default, and the ideal dampers,
    ``GantryPhysics(SCENE)``): the run, three NMSS controllers
    (:func:`gantry_sim.design.kinds.reference_nmss_controller` per axis) and the task on the
    rig with every one of its effects (the drives' own: :func:`gantry_sim.rig.axis_rig.
    servo_rig`, :data:`gantry_sim.rig.axis_rig.RIG`) and the drives' default sensor noise
    (none on the servo's encoders, 10 um on the ideal dampers), no logging; ``replay``,
    the run's own physics (its drive inputs and task events, :func:`replay_physics`) with no
    controller; and ``inputs``, the same inputs and events through MuJoCo's ``mj_step`` alone
    (:func:`bare_inputs_physics`). Each repeat times bare, then per drive its run, its replay
    and its inputs loop, back to back;
    ratios are medians over repeats of per-repeat ratios, so that the machine's drifts do not
    fall between them, with their spread (min, max) over the repeats.

    Top-level keys are the default drives' (servo): ``gantry_realtime_factor``,
    ``gantry_overhead_ratio`` = bare / run (issue 3's figure), ``gantry_replay_ratio`` =
    replay / run (the loop's own cost), ``bare_inputs_ratio`` = inputs / run (the run against
    its bare ``mj_step`` loop with the same inputs), ``task_physics_ratio`` = bare / replay, with
    ``*_range`` spreads. ``drives[kind]`` holds each drive's ``gantry_realtime_factor``,
    ``replay_realtime_factor``, ``gantry_replay_ratio``, ``loop_us_per_period`` and their
    ranges; ``ideal_damper_realtime_factor`` and ``ideal_damper_replay_ratio`` repeat the
    ideal dampers' beside the servo's. ``sleep=False`` times everything with the models'
    sleeping disabled, for comparison.
    """
    import mujoco

    from .design.kinds import reference_nmss_controller
    from .rig.mjcf import AXES, SCENE
    from .rig.physics import GantryPhysics
    from .rig.run import run_gantry
    from .rig.task import CONTROL_DT

    physics = {"servo": GantryPhysics(), "ideal-damper": GantryPhysics(SCENE)}
    if not physics["servo"].servo or physics["ideal-damper"].servo:
        raise RuntimeError("bench_gantry expects the servo drives as GantryPhysics()'s default")
    if not sleep:
        for ph in physics.values():
            ph.model.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    bare_physics = physics["servo"]
    m, d = bare_physics.model, bare_physics.data
    substeps = bare_physics.substeps(CONTROL_DT)
    periods = round(duration / CONTROL_DT)
    controllers = {kind: {a: reference_nmss_controller(a) for a in AXES} for kind in physics}
    recorded = {}

    def bare():
        bare_physics.reset()
        d.ctrl[:] = 0.0
        for _ in range(periods):
            mujoco.mj_step(m, d, nstep=substeps)

    def gantry(kind):
        def run():
            for c in controllers[kind].values():
                c.reset()
            recorded[kind] = run_gantry(controllers[kind], duration=duration, physics=physics[kind])

        return run

    def replay(kind):
        return lambda: replay_physics(recorded[kind], physics[kind])

    def inputs(kind):
        return lambda: bare_inputs_physics(recorded[kind], physics[kind])

    loops = [("bare", bare)]
    for kind in GANTRY_DRIVES:
        loops += [(f"run {kind}", gantry(kind)), (f"replay {kind}", replay(kind))]
        loops.append((f"inputs {kind}", inputs(kind)))
    times: dict[str, list[float]] = {key: [] for key, _ in loops}
    for _ in range(repeats):
        for key, fn in loops:
            t0 = time.perf_counter()
            fn()
            times[key].append(time.perf_counter() - t0)
    t = {k: np.array(v) for k, v in times.items()}
    bare_t = t["bare"]
    drives = {}
    for kind in GANTRY_DRIVES:
        run_t, replay_t, inputs_t = t[f"run {kind}"], t[f"replay {kind}"], t[f"inputs {kind}"]
        drives[kind] = {
            "gantry_realtime_factor": duration / float(np.median(run_t)),
            "gantry_realtime_factor_range": _range(duration / run_t),
            "replay_realtime_factor": duration / float(np.median(replay_t)),
            "replay_realtime_factor_range": _range(duration / replay_t),
            "gantry_replay_ratio": float(np.median(replay_t / run_t)),
            "gantry_replay_ratio_range": _range(replay_t / run_t),
            "gantry_overhead_ratio": float(np.median(bare_t / run_t)),
            "bare_inputs_ratio": float(np.median(inputs_t / run_t)),
            "bare_inputs_ratio_range": _range(inputs_t / run_t),
            "loop_us_per_period": float(np.median(run_t - replay_t)) / periods * 1e6,
            "loop_us_per_period_range": _range((run_t - replay_t) / periods * 1e6),
            "run_s": times[f"run {kind}"],
            "replay_s": times[f"replay {kind}"],
        }
    servo, damper = drives["servo"], drives["ideal-damper"]
    run_t, replay_t = t["run servo"], t["replay servo"]
    return {
        "duration_s": duration,
        "repeats": repeats,
        "controllers": "reference_nmss_controller per axis",
        "bare_realtime_factor": duration / float(np.median(bare_t)),
        "bare_realtime_factor_range": _range(duration / bare_t),
        "replay_realtime_factor": servo["replay_realtime_factor"],
        "gantry_realtime_factor": servo["gantry_realtime_factor"],
        "gantry_realtime_factor_range": servo["gantry_realtime_factor_range"],
        "gantry_overhead_ratio": servo["gantry_overhead_ratio"],
        "gantry_overhead_ratio_range": _range(bare_t / run_t),
        "gantry_replay_ratio": servo["gantry_replay_ratio"],
        "gantry_replay_ratio_range": servo["gantry_replay_ratio_range"],
        "bare_inputs_ratio": servo["bare_inputs_ratio"],
        "bare_inputs_ratio_range": servo["bare_inputs_ratio_range"],
        "task_physics_ratio": float(np.median(bare_t / replay_t)),
        "task_physics_ratio_range": _range(bare_t / replay_t),
        "loop_us_per_period": servo["loop_us_per_period"],
        "ideal_damper_realtime_factor": damper["gantry_realtime_factor"],
        "ideal_damper_replay_ratio": damper["gantry_replay_ratio"],
        "drives": drives,
        "bare_s": times["bare"],
    }


def bench_effects(*, duration: float = 30.0, repeats: int = 5) -> dict:
    """The cost of each of the rig's effects: the pick-and-place run (three NMSS controllers)
    on the ideal plant, with each effect of the default drives' rig
    (:func:`gantry_sim.rig.axis_rig.servo_rig`) alone, and with all of them, interleaved in
    each repeat. ``cost_us_per_period`` is the median over repeats of (run - ideal run) per
    control period; ``realtime_factor`` the median real-time factor of each."""
    import dataclasses

    from .design.kinds import reference_nmss_controller
    from .rig.axis_rig import IDEAL, servo_rig
    from .rig.mjcf import AXES
    from .rig.physics import GantryPhysics
    from .rig.run import run_gantry
    from .rig.task import CONTROL_DT

    RIG = servo_rig()  # the default drives' effects

    def only(*fields):
        return {
            a: dataclasses.replace(IDEAL[a], **{f: getattr(RIG[a], f) for f in fields})
            for a in AXES
        }

    variants = {
        "ideal": IDEAL,
        "friction": only("coulomb_n", "viscous_ns_per_m"),
        "stribeck": only("coulomb_n", "stribeck_n", "stribeck_velocity_m_s"),
        "ripple": only("ripple_n", "ripple_pitch_m"),
        "encoder": only("encoder_resolution_m"),
        "all": RIG,
    }
    physics = GantryPhysics()
    controllers = {a: reference_nmss_controller(a) for a in AXES}
    periods = round(duration / CONTROL_DT)
    times = {k: [] for k in variants}
    for _ in range(repeats):
        for name, rig in variants.items():
            for c in controllers.values():
                c.reset()
            t0 = time.perf_counter()
            run_gantry(controllers, duration=duration, physics=physics, rig=rig)
            times[name].append(time.perf_counter() - t0)
    t = {k: np.array(v) for k, v in times.items()}
    return {
        "duration_s": duration,
        "repeats": repeats,
        "realtime_factor": {k: duration / float(np.median(v)) for k, v in t.items()},
        "cost_us_per_period": {
            k: float(np.median(v - t["ideal"])) / periods * 1e6
            for k, v in t.items()
            if k != "ideal"
        },
        "cost_spread_us_per_period": {
            k: [
                float(np.min(v - t["ideal"])) / periods * 1e6,
                float(np.max(v - t["ideal"])) / periods * 1e6,
            ]
            for k, v in t.items()
            if k != "ideal"
        },
    }


def bench_identify(*, repeats: int = 1) -> dict:
    """Wall time of a full three-axis identification as ``gantry-sim identify`` makes it (the
    three axes' sine tests at once, each axis's order chosen, its fit and discretization),
    its median and spread over ``repeats``, split into the tests and the fits; and the tests
    stepped in one thread against the default threads (:func:`stream_threads`), as the
    median of each repeat's ratio."""
    from .identification.fit import select_order
    from .identification.sine_test import (
        estimate_frequency_responses,
        identify_axes,
        stream_threads,
    )
    from .rig.mjcf import AXES
    from .rig.physics import GantryPhysics

    physics = GantryPhysics()
    walls, tests, fits, ratios = [], [], [], []
    results = {}
    for _ in range(repeats):
        t0 = time.perf_counter()
        results = identify_axes(AXES, physics=physics)
        walls.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        frfs = estimate_frequency_responses(AXES, physics=physics)
        tests.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        estimate_frequency_responses(AXES, physics=physics, threads=1)
        ratios.append((time.perf_counter() - t0) / tests[-1])
        t0 = time.perf_counter()
        for frf in frfs.values():
            select_order(frf.freq_hz, frf.response, sample_rate=frf.sample_rate, std=frf.std)
        fits.append(time.perf_counter() - t0)
    return {
        "identify_all_wall_s": float(np.median(walls)),
        "identify_all_wall_spread_s": [min(walls), max(walls)],
        "sine_tests_s": float(np.median(tests)),
        "order_selection_s": float(np.median(fits)),
        "threads": stream_threads(),
        "one_thread_over_threads": float(np.median(ratios)),
        "one_thread_over_threads_spread": [min(ratios), max(ratios)],
        "repeats": repeats,
        "orders": {
            a: [r.provenance["orders"]["poles"], r.provenance["orders"]["zeros"]]
            for a, r in results.items()
        },
        "fit_error": {a: r.provenance["fit_error"] for a, r in results.items()},
    }


def bench_recording(*, duration: float = 60.0, repeats: int = 5) -> dict:
    """Wall time of a pick-and-place run with its rerun recording against without.

    Each repeat times a run, then the writing of its recording as ``gantry-sim run --rrd``
    writes it (every series, the 3D scene, the per-cycle views, the design documents with
    their margins, the run summary; flush, read-back check); the ratio (run + recording) /
    run is taken within each repeat, so that the machine's run-to-run noise enters it less,
    and reported as its median with its spread (min, max) over the repeats. The first
    repeat computes the designs' margins (``margins_s``); later ones reuse them, as the
    documents of a run's switches and belt updates reuse a design's.
    """
    import tempfile
    import time
    from pathlib import Path

    from .design.kinds import default_controllers
    from .output.recording import describe_controller, write_recording
    from .rig.mjcf import drive_range
    from .rig.physics import GantryPhysics
    from .rig.run import run_gantry

    physics = GantryPhysics()
    controllers = default_controllers()

    def describe(axis, kind):
        return describe_controller(controllers[axis], kind=kind, model=DEFAULT_MODEL)

    t0 = time.perf_counter()
    for a in controllers:  # the margins, once per design (cached by the documents)
        describe(a, "nmss")
    margins_s = time.perf_counter() - t0
    ratios, runs, writes = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.rrd"
        for _ in range(repeats):
            for c in controllers.values():
                c.reset()
            t0 = time.perf_counter()
            run = run_gantry(controllers, duration=duration, physics=physics)
            t1 = time.perf_counter()
            write_recording(
                run,
                path,
                drive_limits=drive_range("x"),
                kinds=dict.fromkeys(controllers, "nmss"),
                describe=describe,
            )
            t2 = time.perf_counter()
            runs.append(t1 - t0)
            writes.append(t2 - t1)
            ratios.append((t2 - t0) / (t1 - t0))
        size = path.stat().st_size
    return {
        "run_s": float(np.median(runs)),
        "recording_write_s": float(np.median(writes)),
        "recording_overhead_ratio": float(np.median(ratios)),
        "recording_overhead_min": float(np.min(ratios)),
        "recording_overhead_max": float(np.max(ratios)),
        "repeats": repeats,
        "margins_s": margins_s,
        "recording_bytes": size,
    }


BENCH_SWEEP = """
[sweep]
scenario = "pick-and-place"
cycles = {cycles}
seed = 0
[grid]
"axes.x.controller" = ["nmss", "minimal", "pid", "plugin-rc"]
[monte_carlo]
samples = {samples}
[monte_carlo.parameters]
"x.mass" = {{ distribution = "uniform", low = 0.8, high = 1.2, relative = true }}
"x.stiffness" = {{ distribution = "uniform", low = 0.8, high = 1.2, relative = true }}
"x.drive_gain" = {{ distribution = "uniform", low = 0.8, high = 1.2, relative = true }}
"x.friction" = {{ distribution = "uniform", low = 0.5, high = 1.5, relative = true }}
"""


def _spread(values) -> dict:
    v = np.asarray(values, dtype=float)
    return {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max())}


def _time_cases(spec, cases: list[int]) -> float:
    """Wall time of running ``cases`` in this process, its runner warmed up first."""
    from .sweep.worker import runner_for

    runner = runner_for(spec)
    runner.run(cases[0])
    t0 = time.perf_counter()
    for i in cases:
        runner.run(i)
    return time.perf_counter() - t0


def _two_process_ceiling(spec, cases: list[int]) -> float:
    """What two processes get from this machine now, on the sweep's own work: ``cases``
    run in one process alone, then in two at once, directly (no pool, no rows): 2 x the
    time alone over the longer of the two (2.0 on two free cores)."""
    from concurrent.futures import ProcessPoolExecutor

    from .sweep.backends import without_main, worker_context

    with ProcessPoolExecutor(2, mp_context=worker_context()) as pool:
        with without_main():
            list(pool.map(_time_cases, [spec, spec], [cases[:1], cases[:1]]))  # both warm
        alone = pool.submit(_time_cases, spec, cases).result()
        both = list(pool.map(_time_cases, [spec, spec], [cases, cases]))
    return 2 * alone / max(both)


def bench_sweep(*, cycles: int = 2, samples: int = 4, repeats: int = 3) -> dict:
    """Sweep cases per second on the local process pool with 1 and 2 workers, the 2-worker
    speed-up, and the per-case overhead against the case's own simulation.

    The sweep: pick-and-place, ``cycles`` cycles a case, X's controller in nmss, minimal,
    pid and plugin-rc, each on ``samples`` random rigs (X's masses, stiffness, drive gain and
    friction). Each repeat runs it with 1 worker, then 2 (the pools started afresh each
    time, their start counted). Per repeat, with 1 worker: ``worker_overhead_ratio``, the
    median over cases (each worker's first aside, which designs the controllers) of (case
    wall time - its simulation) / its simulation, measured in the worker;
    ``sweep_overhead_ratio``, the parent's time from the first row to the last over the
    simulations of those cases, less 1 (dispatch, the rows written included). Medians with
    the spread (min, max) over ``repeats``. ``two_process_ceiling``: what two processes got
    from the machine in each repeat on the same cases, run directly in two processes at
    once (:func:`_two_process_ceiling`; below 2 when the two cores are not free, or not
    two), the most the pool's speed-up could reach.
    """
    import tempfile
    from pathlib import Path

    from .sweep.backends import ProcessPool
    from .sweep.run import SweepDirectory, run_sweep
    from .sweep.spec import load_sweep

    out: dict = {"cycles": cycles, "cases": 4 * samples, "repeats": repeats}
    walls: dict[int, list[float]] = {1: [], 2: []}
    worker_ratio, sweep_ratio, ceiling = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.toml"
        path.write_text(BENCH_SWEEP.format(cycles=cycles, samples=samples))
        spec = load_sweep(path)
        for r in range(repeats):
            ceiling.append(_two_process_ceiling(spec, list(range(0, spec.n_cases, 4))))
            for workers in (1, 2):
                directory = SweepDirectory(Path(tmp) / f"{r}-{workers}", command="bench")
                directory.acquire(spec, resume=False)
                stamps: list[float] = []
                try:
                    t0 = time.perf_counter()
                    outcome = run_sweep(
                        spec,
                        directory,
                        ProcessPool(spec, workers),
                        on_row=lambda row, done, total, stamps=stamps: stamps.append(
                            time.perf_counter()
                        ),
                        plots=False,
                    )
                    walls[workers].append(time.perf_counter() - t0)
                finally:
                    directory.close()
                if outcome.status["ok"] != spec.n_cases:
                    raise RuntimeError(f"the benchmark sweep has cases not ok: {outcome.status}")
                if workers == 1:
                    t = outcome.timings[1:]  # the first case designs the controllers
                    worker_ratio.append(
                        float(np.median([(x["wall_s"] - x["loop_s"]) / x["loop_s"] for x in t]))
                    )
                    sweep_ratio.append((stamps[-1] - stamps[0]) / sum(x["loop_s"] for x in t) - 1)
    speedup = [a / b for a, b in zip(walls[1], walls[2], strict=True)]
    out.update(
        one_worker_cases_per_s=_spread([out["cases"] / w for w in walls[1]]),
        two_workers_cases_per_s=_spread([out["cases"] / w for w in walls[2]]),
        two_worker_speedup=_spread(speedup),
        worker_overhead_ratio=_spread(worker_ratio),
        sweep_overhead_ratio=_spread(sweep_ratio),
        two_process_ceiling=_spread(ceiling),
        per_repeat=[
            {"two_worker_speedup": a, "two_process_ceiling": b}
            for a, b in zip(speedup, ceiling, strict=True)
        ],
        one_worker_wall_s=walls[1],
        two_workers_wall_s=walls[2],
    )
    return out


def _command() -> list[str]:
    """The ``gantry-sim`` console script of this interpreter's environment, else
    ``python -m gantry_sim``."""
    import shutil
    import sys
    from pathlib import Path

    script = Path(sys.executable).with_name("gantry-sim")
    if script.exists():
        return [str(script)]
    found = shutil.which("gantry-sim")
    return [found] if found else [sys.executable, "-m", "gantry_sim"]


def _children_cpu_s() -> float:
    """User and system CPU time of this process's waited-for children so far, s."""
    import resource

    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _source_root() -> str:
    """The directory this process imports ``gantry_sim`` from (a checkout or site-packages):
    put first on the commands' PYTHONPATH, so that they run the code being measured."""
    from pathlib import Path

    return str(Path(__file__).resolve().parents[1])


# The 1-cycle run's variants timed in each round: the design cache warm (the usual start),
# off (every design made), cold (emptied before each run: the designs made and written), and
# as before the cache and the command's MUJOCO_GL=disable (designs made, GLFW loaded).
STARTUP_RUNS = ("run_warm", "run_no_cache", "run_cold", "run_before")


def bench_startup(*, repeats: int = 5) -> dict:
    """End-to-end wall time of ``gantry-sim --help`` and of ``gantry-sim run pick-and-place
    --cycles 1`` (2 s simulated, summary written), each in a fresh process, against the
    interpreter's own start-up (``python -c pass``), in ``repeats`` interleaved rounds. The
    run is timed with the design cache (:mod:`gantry_sim.design.cache`) warm, turned off
    (``GANTRY_NO_CACHE=1``: the designs made) and cold (emptied before the run), each round in
    a temporary cache directory, and as the command started before the cache and before it
    set ``MUJOCO_GL=disable`` (the cache off and ``MUJOCO_GL=glfw``: GLFW loaded with
    mujoco). Medians and ranges; the ratios of the warm run to the uncached one and to the
    one as before are per round, then their medians and ranges. Each command's CPU time
    (user and system, ``*_cpu_s``) is measured too: on a machine shared with other work it
    is nearer what the wall time is on an idle one. Issue targets: at most 0.3 s for
    ``--help`` and 1.0 s for the run."""
    import os
    import shutil
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    command = _command()
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [_source_root(), env.get("PYTHONPATH")]))
    env.pop("GANTRY_NO_CACHE", None)
    env.pop("MUJOCO_GL", None)
    keys = ("python", "help", *STARTUP_RUNS)
    times: dict[str, list[float]] = {k: [] for k in keys}
    cpu: dict[str, list[float]] = {k: [] for k in keys}
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / "cache"
        run = [*command, "run", "pick-and-place", "--cycles", "1", "--out"]
        runs = {
            "python": ([sys.executable, "-c", "pass"], {}),
            "help": ([*command, "--help"], {}),
            "run_warm": ([*run, f"{tmp}/warm"], {"GANTRY_CACHE_DIR": str(cache)}),
            "run_no_cache": ([*run, f"{tmp}/off"], {"GANTRY_NO_CACHE": "1"}),
            "run_cold": ([*run, f"{tmp}/cold"], {"GANTRY_CACHE_DIR": f"{tmp}/cold-cache"}),
            "run_before": ([*run, f"{tmp}/before"], {"GANTRY_NO_CACHE": "1", "MUJOCO_GL": "glfw"}),
        }
        # Warm the cache (and the file system's cache of the libraries) before the rounds.
        argv, extra = runs["run_warm"]
        subprocess.run(argv, check=True, capture_output=True, cwd=tmp, env={**env, **extra})
        for _ in range(repeats):
            for key, (argv, extra) in runs.items():
                if key == "run_cold":
                    shutil.rmtree(f"{tmp}/cold-cache", ignore_errors=True)
                c0 = _children_cpu_s()
                t0 = time.perf_counter()
                subprocess.run(argv, check=True, capture_output=True, cwd=tmp, env={**env, **extra})
                times[key].append(time.perf_counter() - t0)
                cpu[key].append(_children_cpu_s() - c0)
    out: dict = {"repeats": repeats, "command": " ".join(command)}
    labels = {
        "python": "python_s",
        "help": "help_s",
        "run_warm": "one_cycle_run_s",
        "run_no_cache": "one_cycle_run_no_cache_s",
        "run_cold": "one_cycle_run_cold_cache_s",
        "run_before": "one_cycle_run_before_s",
    }
    for key, label in labels.items():
        values = np.array(times[key])
        out[label] = float(np.median(values))
        out[label.replace("_s", "_range_s")] = [float(values.min()), float(values.max())]
        out[label.replace("_s", "_cpu_s")] = _spread(cpu[key])
    for other, label in (("run_no_cache", "no_cache"), ("run_before", "before")):
        out[f"warm_over_{label}_ratio"] = _spread(
            [w / n for w, n in zip(times["run_warm"], times[other], strict=True)]
        )
    out["times_s"] = times
    out["cpu_s"] = cpu
    return out


def bench_against(python: str, *, repeats: int = 5, cycles: int | None = None) -> dict:
    """The real-time factor of ``gantry-sim run pick-and-place`` (its summary's: simulated
    time over the loop's wall time) by this code and by the ``gantry-sim`` that the
    interpreter ``python`` imports (another version installed in another environment, for
    example the commit before, ``pip install`` of a worktree of it), in ``repeats``
    interleaved rounds on the same machine. The ratio this / that is per round, then its
    median and range."""
    import json
    import os
    import subprocess
    import sys
    import tempfile

    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [_source_root(), env.get("PYTHONPATH")]))
    other_env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    extra = [] if cycles is None else ["--cycles", str(cycles)]
    factors: dict[str, list[float]] = {"this": [], "other": []}
    with tempfile.TemporaryDirectory() as tmp:
        versions = {}
        for key, exe, e in (("this", sys.executable, env), ("other", python, other_env)):
            done = subprocess.run(
                [exe, "-c", "import gantry_sim; print(gantry_sim.__file__)"],
                capture_output=True,
                text=True,
                cwd=tmp,
                env=e,
                check=True,
            )
            versions[key] = done.stdout.strip()
        for r in range(repeats):
            for key, exe, e in (("this", sys.executable, env), ("other", python, other_env)):
                out = f"{tmp}/{key}-{r}"
                argv = [exe, "-m", "gantry_sim", "run", "pick-and-place", *extra, "--out", out]
                subprocess.run(argv, check=True, capture_output=True, cwd=tmp, env=e)
                with open(f"{out}/summary.json") as f:
                    factors[key].append(json.load(f)["realtime_factor"])
    ratio = [a / b for a, b in zip(factors["this"], factors["other"], strict=True)]
    return {
        "against": python,
        "imports": versions,
        "repeats": repeats,
        "this_realtime_factor": _spread(factors["this"]),
        "other_realtime_factor": _spread(factors["other"]),
        "ratio": _spread(ratio),
        "realtime_factors": factors,
    }


def bench_all(against: str | None = None, *, quick: bool = False) -> dict:
    """Every benchmark of the project, with the keys of ``gantry-sim bench``'s bench.json;
    ``against``: the Python of another version to time beside this one (first, so that a
    failure there costs no other benchmark); ``quick``: each benchmark once, its runs 4 s
    long (figures that show it runs, too noisy to quote)."""
    if quick:
        sizes = {
            "controllers": {"steps": 2000, "loop_steps": 1000, "repeats": 1},
            "gantry": {"duration": 4.0, "repeats": 1, "sleep": False},
            "effects": {"duration": 4.0, "repeats": 1},
            "recording": {"duration": 4.0, "repeats": 1},
            "startup": {"repeats": 1},
            "sweep": {"cycles": 1, "samples": 2, "repeats": 1},
            "against": {"repeats": 1, "cycles": 1},
        }
    else:
        sizes = {}
    compared = (
        {} if against is None else {"against": bench_against(against, **sizes.get("against", {}))}
    )
    controllers = bench_controllers(**sizes.get("controllers", {}))
    gantry = bench_gantry(**sizes.get("gantry", {}))
    effects = bench_effects(**sizes.get("effects", {}))
    recording = bench_recording(**sizes.get("recording", {}))
    identify = bench_identify()
    startup = bench_startup(**sizes.get("startup", {}))
    sweep = bench_sweep(**sizes.get("sweep", {}))
    return {
        **compared,
        "controller_step_us": controllers["controller_step_us"],
        "kernels": controllers["kernels"],
        "python_kernel_step_us": controllers["python_kernel_step_us"],
        "numpy_float64_over_float_step": controllers["numpy_float64_over_float_step"],
        "numpy_float64_over_float_step_spread": controllers["numpy_float64_over_float_step_spread"],
        "case_study_2_speedup_vs_python_control": controllers[
            "case_study_2_speedup_vs_python_control"
        ],
        "gantry_realtime_factor": gantry["gantry_realtime_factor"],
        "gantry_overhead_ratio": gantry["gantry_overhead_ratio"],
        "gantry_replay_ratio": gantry["gantry_replay_ratio"],
        "gantry_replay_ratio_range": gantry["gantry_replay_ratio_range"],
        "bare_inputs_ratio": gantry["bare_inputs_ratio"],
        "bare_inputs_ratio_range": gantry["bare_inputs_ratio_range"],
        "task_physics_ratio": gantry["task_physics_ratio"],
        "gantry_drives": {
            kind: {
                k: v[k]
                for k in (
                    "gantry_realtime_factor",
                    "gantry_realtime_factor_range",
                    "gantry_replay_ratio",
                    "gantry_replay_ratio_range",
                )
            }
            for kind, v in gantry["drives"].items()
        },
        "effects_cost_us_per_period": effects["cost_us_per_period"],
        "recording_overhead_ratio": recording["recording_overhead_ratio"],
        "identify_all_wall_s": identify["identify_all_wall_s"],
        "startup": startup,
        "sweep_cases_per_s": sweep["two_workers_cases_per_s"]["median"],
        "sweep_two_worker_speedup": sweep["two_worker_speedup"]["median"],
        "details": {
            "controllers": controllers,
            "gantry": gantry,
            "effects": effects,
            "recording": recording,
            "identify": identify,
            "sweep": sweep,
        },
    }
