"""Benchmarks: measured speeds, each as a ratio against a baseline timed in the same run.

Run them with ``python scripts/bench_controllers.py`` (and, later, ``gantry-sim bench``).
Timings take the best of several repeats, the usual way to reduce the noise of a shared
machine; ratios compare runs made seconds apart on the same machine.
"""

from __future__ import annotations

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

from .case_studies import (
    CASE_STUDY_2_LIMITS,
    CASE_STUDY_2_PLANT,
    case_study_1_plant,
    case_study_2_disturbance,
)

__all__ = ["bench_controllers"]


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


def _per_step_us(controller, steps: int, repeats: int) -> tuple[float, float | None]:
    errors = (1e-4 * np.random.default_rng(0).standard_normal(steps)).tolist()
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

    kernel = controller._kernel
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


def bench_controllers(*, steps: int = 20000, loop_steps: int = 10000, repeats: int = 5) -> dict:
    """Per-step cost of each controller and the case study 2 loop's speed-up.

    Returns a dict: ``controller_step_us[name]`` (this project's step, microseconds),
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
    from .kinds import build_controller

    for kind in ("nmss", "minimal", "pid", "plugin-rc"):
        controllers[f"{kind} gantry x (identified model)"] = build_controller(kind, "x")
    ours, baseline = {}, {}
    for name, controller in controllers.items():
        ours[name], baseline[name] = _per_step_us(controller, steps, repeats)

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
        "numpy_step_us": baseline,
        "case_study_2_loop_steps": loop_steps,
        "case_study_2_loop_s": loop_s,
        "case_study_2_input_output_response_s": ioresp_s,
        "case_study_2_speedup_vs_python_control": ioresp_s / loop_s,
    }


def bench_gantry(*, duration: float = 60.0, repeats: int = 5) -> dict:
    """Real-time factor of a pick-and-place run against bare physics loops, same run.

    ``bare``: the same model stepped with constant controls, the parts parked (no contact).
    ``bare_belt``: likewise with one part riding the conveyor (the contacts the task has
    about 40 % of the time). The gantry run has three NMSS controllers and the task, no
    logging.
    """
    import mujoco

    from .axes import AXES, CONTROL_DT, reference_nmss_controller
    from .loop import run_gantry
    from .physics import GantryPhysics

    physics = GantryPhysics()
    m, d = physics.model, physics.data
    substeps = physics.substeps(CONTROL_DT)
    periods = round(duration / CONTROL_DT)

    def bare(with_part: bool):
        def run():
            physics.reset()
            if with_part:
                physics.place_at_arrival(0)
            d.ctrl[:] = 0.0
            for _ in range(periods):
                mujoco.mj_step(m, d, nstep=substeps)

        return run

    controllers = {a: reference_nmss_controller(a) for a in AXES}

    def gantry():
        for c in controllers.values():
            c.reset()
        run_gantry(controllers, duration=duration, physics=physics)

    # Interleaved: each repeat times the three loops back to back, and the ratios are the
    # medians over repeats, so that the machine's drifts do not fall between them.
    times = {"bare": [], "belt": [], "run": []}
    for _ in range(repeats):
        for key, fn in (("bare", bare(False)), ("belt", bare(True)), ("run", gantry)):
            t0 = time.perf_counter()
            fn()
            times[key].append(time.perf_counter() - t0)
    bare_t, belt_t, run_t = (np.array(times[k]) for k in ("bare", "belt", "run"))
    return {
        "duration_s": duration,
        "bare_realtime_factor": duration / float(np.median(bare_t)),
        "bare_belt_realtime_factor": duration / float(np.median(belt_t)),
        "gantry_realtime_factor": duration / float(np.median(run_t)),
        "gantry_overhead_ratio": float(np.median(bare_t / run_t)),
        "gantry_belt_ratio": float(np.median(belt_t / run_t)),
    }


def bench_identify(*, repeats: int = 1) -> dict:
    """Wall time of a full three-axis identification (sine tests, fits, discretization)."""
    from .identify import identify_axis
    from .physics import AXES, GantryPhysics

    physics = GantryPhysics()
    results = {}

    def run():
        for a in AXES:
            results[a] = identify_axis(a, physics=physics)

    wall = _best(run, repeats)
    return {
        "identify_all_wall_s": wall,
        "fit_error": {a: r.provenance["fit_error"] for a, r in results.items()},
    }


def bench_recording(*, duration: float = 60.0, repeats: int = 3) -> dict:
    """Wall time of a pick-and-place run with its rerun recording against without.

    Each repeat times a run, then the writing of its recording (buffered columns, flush,
    read-back check); the ratio (run + recording) / run is the median over repeats, so that
    the machine's run-to-run noise does not enter it.
    """
    import tempfile
    import time
    from pathlib import Path

    from .axes import DRIVE_LIMITS, default_controllers
    from .loop import run_gantry
    from .physics import GantryPhysics
    from .recording import write_recording

    physics = GantryPhysics()
    controllers = default_controllers()
    ratios, runs, writes = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.rrd"
        for _ in range(repeats):
            for c in controllers.values():
                c.reset()
            t0 = time.perf_counter()
            run = run_gantry(controllers, duration=duration, physics=physics)
            t1 = time.perf_counter()
            write_recording(run, path, drive_limits=(DRIVE_LIMITS.lower, DRIVE_LIMITS.upper))
            t2 = time.perf_counter()
            runs.append(t1 - t0)
            writes.append(t2 - t1)
            ratios.append((t2 - t0) / (t1 - t0))
        size = path.stat().st_size
    return {
        "run_s": float(np.median(runs)),
        "recording_write_s": float(np.median(writes)),
        "recording_overhead_ratio": float(np.median(ratios)),
        "recording_bytes": size,
    }


def bench_all() -> dict:
    """Every benchmark of the project, with the keys of ``gantry-sim bench``'s bench.json."""
    controllers = bench_controllers()
    gantry = bench_gantry()
    recording = bench_recording()
    identify = bench_identify()
    return {
        "controller_step_us": controllers["controller_step_us"],
        "case_study_2_speedup_vs_python_control": controllers[
            "case_study_2_speedup_vs_python_control"
        ],
        "gantry_realtime_factor": gantry["gantry_realtime_factor"],
        "gantry_overhead_ratio": gantry["gantry_overhead_ratio"],
        "recording_overhead_ratio": recording["recording_overhead_ratio"],
        "identify_all_wall_s": identify["identify_all_wall_s"],
        "details": {
            "controllers": controllers,
            "gantry": gantry,
            "recording": recording,
            "identify": identify,
        },
    }
