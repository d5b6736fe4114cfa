"""The physics of a run replayed without its controllers: the baselines of the gantry's
benchmark (:func:`gantry_sim.bench.gantry.bench_gantry`). They step the physics, not an
environment: every run steps its environment in the run engine."""

from __future__ import annotations

import numpy as np

__all__ = ["bare_inputs_physics", "replay_physics"]


def replay_physics(run, physics) -> list:
    """Step ``physics`` through the physics of ``run`` with no controller: each control
    period's drive inputs as the run applied them, the task's events as it ran them.

    The same physics work as the run (contacts on the belt, the grasp's weld), without the
    controllers and the loop around them; it reproduces the run's states bit for bit (tested),
    so a ratio against it measures what the loop itself costs. Runs with a payload change are
    not replayed (the payload is not part of the run's record).

    Parameters
    ----------
    run : gantry_sim.rig.run.GantryRun
        The run, as :func:`gantry_sim.rig.run.run_gantry` returned it.
    physics : gantry_sim.rig.physics.GantryPhysics
        The physics it ran on; it is reset before the replay.

    Returns
    -------
    list
        The task's events.
    """
    from ..rig.mjcf import AXES
    from ..rig.task import TaskRunner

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
    events as the run ran them. The bare physics loop a run is compared with. ``run`` and
    ``physics`` are :func:`replay_physics`'s.

    Returns
    -------
    list
        The task's events (the run's own, where the rig's physics-rate forces do not change
        them).
    """
    import mujoco

    from ..rig.mjcf import AXES
    from ..rig.task import TaskRunner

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
