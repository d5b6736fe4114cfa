"""``gantry-sim run SCENARIO``: a headless run of a scenario, its summary and an optional
rerun recording."""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from .common import (
    EXIT_BAD_INPUT,
    EXIT_FAULT,
    EXIT_SIGNAL,
    fail,
    signal_received,
    signals_deferred,
)

__all__ = ["main"]


def main(args: argparse.Namespace) -> int:
    from ..config.scenario import LoopScenario, ScenarioError, load_scenario

    t0 = time.perf_counter()
    if getattr(args, "spawn", False) and not _has_display():
        return fail(
            "run",
            "--spawn opens the rerun viewer, which needs a display: neither DISPLAY nor "
            "WAYLAND_DISPLAY is set (run without --spawn and open the recording with "
            "`rerun FILE` where there is a display)",
        )
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        return fail("run", str(exc))
    if isinstance(scenario, LoopScenario):
        return _transfer_function(args, scenario, t0)
    return _gantry(args, scenario, t0)


def _has_display() -> bool:
    """Whether a window can be opened: on Linux an X or Wayland display is set."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _progress(done: int, total: int) -> None:
    width = 30
    filled = width * done // total
    print(
        f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} samples",
        end="",
        file=sys.stderr,
        flush=True,
    )


def _gantry(args: argparse.Namespace, scenario, t0: float) -> int:
    from ..config.builtin import SCENARIO_DIR, resolve
    from ..design.kinds import plugin_files
    from ..output.rundir import RunDirectory, RunDirectoryError, check_outputs
    from ..runs.gantry import plan_gantry

    try:
        plan = plan_gantry(
            scenario,
            cycles=args.cycles,
            seed=args.seed,
            controllers=args.controller,
            switches=args.switch,
        )
        kinds = {*plan.kinds.values(), *(k for _, _, k in plan.switches)}
        check_outputs(
            Path(args.out),
            rrd=Path(args.rrd) if args.rrd else None,
            inputs=[
                resolve(args.scenario, SCENARIO_DIR, "scenario", ValueError),
                *(f for k in sorted(kinds) for f in plugin_files(k)),  # plug-ins' sources
            ],
        )
    except ValueError as exc:
        return fail("run", str(exc))
    for note in plan.notes:
        print(f"gantry-sim run: note: {note}", file=sys.stderr)
    command = " ".join(["gantry-sim", *sys.argv[1:]]) if sys.argv else "gantry-sim run"
    rundir = RunDirectory(args.out, command=command)
    try:
        with signals_deferred():  # the directory is marked running only as a whole
            rundir.open()
        return _stream(args, plan, rundir, t0)
    except RunDirectoryError as exc:
        return fail("run", str(exc))
    except KeyboardInterrupt:
        # Between the steps that handle it themselves: the directory still tells the truth.
        from ..runs.gantry import empty_result, gantry_summary

        signame = signal_received() or "SIGINT"
        stopped = f"interrupted by {signame} before the run started"
        if rundir.started and not rundir.finished:
            result = empty_result(plan, stopped)
            _finish(rundir, gantry_summary(plan, result, wall_s=time.perf_counter() - t0))
        return fail("run", stopped, EXIT_SIGNAL[signame])
    finally:
        rundir.close()


def _stream(args: argparse.Namespace, plan, rundir, t0: float) -> int:
    """Run the plan into ``rundir`` (:func:`gantry_sim.runs.lifecycle.run_into_directory`,
    which writes the summary and the status however the run ends) and say how it went."""
    from ..runs.lifecycle import run_into_directory

    show = sys.stderr.isatty()
    run = run_into_directory(
        plan,
        rundir,
        t0=t0,
        rrd=Path(args.rrd) if args.rrd else None,
        progress=_progress if show else None,
    )
    if show and run.ran:
        print(file=sys.stderr)
    if run.summary_error is not None:
        print(f"gantry-sim run: cannot write the summary: {run.summary_error}", file=sys.stderr)
    recorded = run.recorded
    if recorded and recorded["error"]:
        print(f"gantry-sim run: {recorded['error']}", file=sys.stderr)
    if not run.ran:  # it ended before its loop: its reason is the message
        code = EXIT_BAD_INPUT if run.failure == "bad_input" else EXIT_FAULT
        if run.failure == "signal":
            code = EXIT_SIGNAL[run.signal or "SIGINT"]
        return fail("run", run.stopped or "stopped before the run", code)
    code = 0 if run.failure is None else EXIT_FAULT
    if run.signal:
        code = EXIT_SIGNAL[run.signal]
        if not run.stopped:
            print(
                f"gantry-sim run: {run.signal} received after the run's last cycle; its files "
                "are complete",
                file=sys.stderr,
            )
    _viewer_and_stop(args, recorded, run.stopped)
    c = run.result.counts
    summary = run.summary
    out = run.summary_path
    print(
        f"{args.scenario}: {summary['sim_time_s']:.2f} s simulated in "
        f"{summary['wall_time_s']:.2f} s; parts arrived {c.arrived}, picked {c.picked}, "
        f"placed {c.placed}, missed {c.missed}"
        + _steady(summary)
        + (f"; summary in {out}" if out else "")
        + (f"; recording in {recorded['path']}" if recorded and recorded["verified"] else "")
    )
    return code


def _steady(summary: dict) -> str:
    """The console's steady RMS error per axis (um), when the run completed a cycle."""
    axes = summary.get("axes", {})
    values = {a: f.get("steady_rms_error") for a, f in axes.items()}
    if not values or any(v is None for v in values.values()):
        return ""
    return (
        "; steady RMS error " + ", ".join(f"{a} {v * 1e6:.3g}" for a, v in values.items()) + " um"
    )


def _viewer_and_stop(args: argparse.Namespace, recorded: dict | None, stopped: str | None):
    """Open the viewer on ``--spawn`` once the recording is verified; say why a run stopped."""
    if args.spawn and recorded and recorded["verified"]:
        _spawn_viewer(recorded["path"])
    elif args.spawn and not args.rrd:
        print("gantry-sim run: --spawn needs --rrd FILE", file=sys.stderr)
    if stopped:
        print(f"gantry-sim run: {stopped}", file=sys.stderr)


def _finish(rundir, summary: dict) -> Path | None:
    try:
        return rundir.finish(summary)
    except (OSError, ValueError) as exc:
        print(f"gantry-sim run: cannot write the summary: {exc}", file=sys.stderr)
        return None


def _transfer_function(args: argparse.Namespace, scenario, t0: float) -> int:
    from controllers import ControllersError

    from ..config.builtin import SCENARIO_DIR, resolve
    from ..output.recording import RecordingError, write_loop_recording
    from ..output.rundir import RunDirectory, RunDirectoryError, check_outputs
    from ..runs.transfer_function import run_transfer_function, transfer_function_summary

    if args.switch or args.cycles is not None:
        return fail("run", "--switch and --cycles apply to gantry scenarios")
    try:
        check_outputs(
            Path(args.out),
            rrd=Path(args.rrd) if args.rrd else None,
            inputs=[resolve(args.scenario, SCENARIO_DIR, "scenario", ValueError)],
        )
        rundir = RunDirectory(args.out, command=" ".join(["gantry-sim", *sys.argv[1:]])).open()
    except (ValueError, RunDirectoryError) as exc:
        return fail("run", str(exc))
    try:
        try:
            outcome = run_transfer_function(scenario, seed=args.seed, controllers=args.controller)
        except ControllersError as exc:
            message = f"{scenario.name}: {exc}"
            _finish(rundir, {"scenario": scenario.name, "complete": False, "stopped": message})
            return fail("run", message)
        except ValueError as exc:
            message = f"--controller {exc} for this scenario"
            _finish(rundir, {"scenario": scenario.name, "complete": False, "stopped": message})
            return fail("run", message)
        stopped = outcome.stopped
        code = EXIT_FAULT if stopped else 0
        recorded = None
        if args.rrd:
            try:
                path = write_loop_recording(
                    outcome.result,
                    args.rrd,
                    axis=scenario.axis,
                    dt=scenario.plant.dt,
                    limits=scenario.limits,
                    samples_per_cycle=scenario.cycle_samples,
                    note=stopped or "",
                )
                recorded = {"path": str(path), "verified": True, "error": None}
            except (RecordingError, OSError) as exc:
                print(f"gantry-sim run: {exc}", file=sys.stderr)
                recorded = {"path": str(args.rrd), "verified": False, "error": str(exc)}
                code = code or EXIT_FAULT
        seed = scenario.seed if args.seed is None else args.seed
        summary = transfer_function_summary(
            scenario, outcome, seed=seed, wall_s=time.perf_counter() - t0
        )
        summary["recording"] = recorded
        out = _finish(rundir, summary)
        if out is None:
            code = code or EXIT_FAULT
    finally:
        rundir.close()
    _viewer_and_stop(args, recorded, stopped)
    rms = summary["axes"][scenario.axis]["rms_error"]
    print(
        f"{scenario.name}: {outcome.result.error.size} samples, RMS error "
        + (f"{rms:.4g}" if rms is not None else "-")
        + (f"; summary in {out}" if out else "")
        + (f"; recording in {recorded['path']}" if recorded and recorded["verified"] else "")
    )
    return code


def _spawn_viewer(path) -> None:
    """Open ``path`` in the rerun viewer (the ``rerun`` command of rerun-sdk), detached, its
    server bound to this machine only (rerun 0.41 binds 0.0.0.0 by default, and
    ``rr.spawn`` has no bind option)."""
    viewer = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    try:
        subprocess.Popen([viewer, "--bind", "127.0.0.1", str(path)], start_new_session=True)
    except OSError as exc:
        print(f"gantry-sim run: cannot start the rerun viewer ({viewer}): {exc}", file=sys.stderr)
