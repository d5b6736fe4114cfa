"""The gantry's benchmark: the real-time factor of a pick-and-place run against bare physics
loops, on both drives."""

from __future__ import annotations

import time

import numpy as np

from .common import value_range
from .replay import bare_inputs_physics, replay_physics

__all__ = ["GANTRY_DRIVES", "bench_gantry"]


# The drives bench_gantry times, in each repeat: the default (servo amplifiers,
# models/scene-servo.xml) and the earlier ideal dampers (models/scene.xml).
GANTRY_DRIVES = ("servo", "ideal-damper")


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

    Parameters
    ----------
    duration : float
        Simulated time of each loop, s.
    repeats : int
        Repeats of the loops.
    sleep : bool
        False: every loop with the models' sleeping disabled, for comparison.

    Returns
    -------
    dict
        Top-level keys are the default drives' (servo): ``gantry_realtime_factor``,
        ``gantry_overhead_ratio`` = bare / run (issue 3's figure), ``gantry_replay_ratio`` =
        replay / run (the loop's own cost), ``bare_inputs_ratio`` = inputs / run (the run
        against its bare ``mj_step`` loop with the same inputs), ``task_physics_ratio`` = bare
        / replay, with ``*_range`` spreads. ``drives[kind]`` holds each drive's
        ``gantry_realtime_factor``, ``replay_realtime_factor``, ``gantry_replay_ratio``,
        ``loop_us_per_period`` and their ranges; ``ideal_damper_realtime_factor`` and
        ``ideal_damper_replay_ratio`` repeat the ideal dampers' beside the servo's.

    Raises
    ------
    RuntimeError
        If ``GantryPhysics()`` is not the servo drives, or ``GantryPhysics(SCENE)`` is.
    """
    import mujoco

    from ..design.kinds import reference_nmss_controller
    from ..rig.mjcf import AXES, SCENE
    from ..rig.physics import GantryPhysics
    from ..rig.run import run_gantry
    from ..rig.task import CONTROL_DT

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
            "gantry_realtime_factor_range": value_range(duration / run_t),
            "replay_realtime_factor": duration / float(np.median(replay_t)),
            "replay_realtime_factor_range": value_range(duration / replay_t),
            "gantry_replay_ratio": float(np.median(replay_t / run_t)),
            "gantry_replay_ratio_range": value_range(replay_t / run_t),
            "gantry_overhead_ratio": float(np.median(bare_t / run_t)),
            "bare_inputs_ratio": float(np.median(inputs_t / run_t)),
            "bare_inputs_ratio_range": value_range(inputs_t / run_t),
            "loop_us_per_period": float(np.median(run_t - replay_t)) / periods * 1e6,
            "loop_us_per_period_range": value_range((run_t - replay_t) / periods * 1e6),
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
        "bare_realtime_factor_range": value_range(duration / bare_t),
        "replay_realtime_factor": servo["replay_realtime_factor"],
        "gantry_realtime_factor": servo["gantry_realtime_factor"],
        "gantry_realtime_factor_range": servo["gantry_realtime_factor_range"],
        "gantry_overhead_ratio": servo["gantry_overhead_ratio"],
        "gantry_overhead_ratio_range": value_range(bare_t / run_t),
        "gantry_replay_ratio": servo["gantry_replay_ratio"],
        "gantry_replay_ratio_range": servo["gantry_replay_ratio_range"],
        "bare_inputs_ratio": servo["bare_inputs_ratio"],
        "bare_inputs_ratio_range": servo["bare_inputs_ratio_range"],
        "task_physics_ratio": float(np.median(bare_t / replay_t)),
        "task_physics_ratio_range": value_range(bare_t / replay_t),
        "loop_us_per_period": servo["loop_us_per_period"],
        "ideal_damper_realtime_factor": damper["gantry_realtime_factor"],
        "ideal_damper_replay_ratio": damper["gantry_replay_ratio"],
        "drives": drives,
        "bare_s": times["bare"],
    }
