"""A gantry run into its run directory, from set-up to summary: the environment built, the
recording opened, the run streamed through the run engine
(:func:`gantry_sim.runs.streaming.stream_plan`), the recording closed and the summary and
status written, on every way the run ends (complete, a fault, a signal, a full disk, bad
input found while building it). The command line's ``run`` and a sweep's recorded cases both
go through :func:`run_into_directory`; each then says what happened in its own words.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

from ..design.names import DEFAULT_MODEL
from ..output.rundir import RECEIVED, RunDirectory, signals_deferred
from ..rig.effects import Switch
from ..rig.env import GantryEnv
from ..rig.mjcf import AXES
from .gantry import GantryPlan, GantryResult, build_env, empty_result, gantry_summary
from .streaming import stream_plan

if TYPE_CHECKING:  # rerun is imported only by a run that records
    from ..output.recording import RecordingWriter

__all__ = ["FAILURES", "DirectoryRun", "open_recording", "run_into_directory"]

# Why a run into a directory did not complete: its plan could not be built (bad input), a
# fault (of a controller, the physics, a plug-in's own code, a write), a signal.
FAILURES = ("bad_input", "fault", "signal")


@dataclass(frozen=True)
class DirectoryRun:
    """How a run into a directory ended: its result and ``summary`` (as written to
    ``summary_path``; None when it could not be written, ``summary_error`` says why), the
    recording's entry (``recorded``: its path, whether it verified, its error; None without a
    recording), ``failure`` (one of :data:`FAILURES`, or None for a complete run; a run
    stopped by a fault is ``"fault"``) and ``signal``, the signal received (SIGINT, SIGTERM)
    if one came at any time, also after the last cycle."""

    result: GantryResult
    summary: dict
    summary_path: Path | None
    summary_error: str | None
    recorded: dict | None
    failure: str | None
    signal: str | None
    ran: bool = True

    @property
    def stopped(self) -> str | None:
        """Why the run stopped early (None: complete)."""
        return self.result.stopped


def _received() -> str | None:
    return RECEIVED[0] if RECEIVED else None


def open_recording(plan: GantryPlan, env: GantryEnv, path: Path) -> RecordingWriter:
    """The recording of ``plan``'s run on ``env`` at ``path``: the scene, the drive limits,
    the cycles planned, the kinds and the design documents of every controller the run uses
    (from the start, and each one a switch hands over to, by the kind it switches in).
    Raises RecordingError (an OSError) when it cannot be opened."""
    from ..design.kinds import drive_limits
    from ..output.recording import RecordingWriter, describe_controller

    designs = {(a, plan.kinds[a]): c for a, c in env.controllers.items()}
    for e in env.effects:
        if isinstance(e, Switch) and e.kind:
            designs[(e.axis, e.kind)] = e.controller
    models = plan.scenario.models

    def describe(axis: str, kind: str) -> str:
        c = designs.get((axis, kind))
        if c is None:
            return f"{kind} (switched in)"
        return describe_controller(c, kind=kind, model=models.get(axis, DEFAULT_MODEL))

    N = plan.scenario.task.samples_per_cycle
    return RecordingWriter(
        path,
        limits={a: (drive_limits(a).lower, drive_limits(a).upper) for a in AXES},
        samples_per_cycle=N,
        scene=(env.physics.scene_bodies(), env.physics.scene_geometry()),
        cycles=-(-plan.steps // N),  # colours from the first cycle to the last
        kinds=dict(plan.kinds),
        describe=describe,
    )


def run_into_directory(
    plan: GantryPlan,
    rundir: RunDirectory,
    *,
    t0: float,
    rrd: Path | None = None,
    env: GantryEnv | None = None,
    progress: Callable[[int, int], None] | None = None,
    before_run: Callable[[RecordingWriter], None] | None = None,
    summary_extra: dict | None = None,
) -> DirectoryRun:
    """Run ``plan`` into the open ``rundir`` (and ``rrd``, a recording, if given), writing
    its summary and status however it ends; ``t0`` is when the command started (for the
    summary's wall time). ``env``: the plan's environment if already built (else it is built
    here, and a failure to build it is the run's end: bad input, or a fault of a plug-in's own
    code). ``before_run(recording)`` is called once the recording is open (a sweep documents
    its case there); ``summary_extra`` is merged into the summary."""
    from controllers import ControllersError

    from ..design.kinds import PluginFault

    setup_s = 0.0

    def ended(result: GantryResult, failure: str | None, recorded=None, ran=False) -> DirectoryRun:
        summary = gantry_summary(plan, result, wall_s=time.perf_counter() - t0)
        summary["recording"] = recorded
        summary.update(summary_extra or {})
        path = error = None
        try:
            path = rundir.finish(summary)
        except (OSError, ValueError) as exc:
            error = str(exc)
            failure = failure or "fault"
        return DirectoryRun(result, summary, path, error, recorded, failure, _received(), ran)

    if env is None:
        t_setup = time.perf_counter()
        try:
            env = build_env(plan)
        except KeyboardInterrupt:
            signame = _received() or "SIGINT"
            stopped = f"interrupted by {signame} during the set-up"
            setup_s = time.perf_counter() - t_setup
            return ended(empty_result(plan, stopped, setup_s=setup_s), "signal")
        except (ControllersError, ValueError, FileNotFoundError) as exc:
            message = f"{plan.scenario.name}: cannot build the run: {exc}"
            setup_s = time.perf_counter() - t_setup
            # A plug-in's own code that failed (its reset) is a fault; the rest is bad input.
            failure = "fault" if isinstance(exc, PluginFault) else "bad_input"
            return ended(empty_result(plan, message, setup_s=setup_s), failure)
        setup_s = time.perf_counter() - t_setup
    recording = None
    if rrd is not None:  # rerun is imported only by a run that records
        from ..output.recording import RecordingError

        try:
            recording = open_recording(plan, env, rrd)
            if before_run is not None:
                before_run(recording)
        except (RecordingError, OSError) as exc:
            if recording is not None:
                recording.abandon()
            # another live run's recording, a path that cannot be written: the user's choice
            return ended(empty_result(plan, str(exc), setup_s=setup_s), "bad_input")
    try:
        result = stream_plan(plan, rundir.path, recording=recording, progress=progress, env=env)
    except OSError as exc:  # the series could not be written (a full disk)
        if recording is not None:
            recording.abandon()
        message = f"cannot write the run's series into {rundir.path}: {exc}"
        return ended(empty_result(plan, message, setup_s=setup_s), "fault")
    result = replace(result, setup_s=setup_s + result.setup_s)
    closed = None
    while closed is None:
        try:
            # The run's files are finished as a whole: a signal meanwhile waits for the end
            # (and then only sets the exit code: the files tell the run as it was).
            with signals_deferred():
                closed = _close(plan, result, recording, ended)
        except KeyboardInterrupt:
            pass
    return replace(closed, signal=_received())


def _close(plan, result: GantryResult, recording, ended) -> DirectoryRun:
    """Close the recording, then write the summary and status."""
    stopped = result.stopped
    signame = _received()
    if stopped and signame:
        stopped = f"interrupted by {signame} at t = {result.samples * result.task.control_dt:.2f} s"
        result = replace(result, stopped=stopped)
    failure = ("signal" if signame else "fault") if stopped else None
    recorded = None
    if recording is not None:
        from ..output.recording import RecordingError

        try:
            if result.drives:  # the servo drives' figures, for the run-summary document
                recording.drive_summary(result.drives)
            path = recording.close(stopped or "")
            recorded = {"path": str(path), "verified": True, "error": None}
        except RecordingError as exc:
            recorded = {"path": str(recording.partial), "verified": False, "error": str(exc)}
            failure = failure or "fault"
    return ended(result, failure, recorded, ran=True)
