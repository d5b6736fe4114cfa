"""``gantry-sim run SCENARIO``: a headless run of a scenario, its summary and an optional
rerun recording."""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

from .common import EXIT_FAULT, EXIT_SIGNAL, fail, signal_received

__all__ = ["main"]


def main(args: argparse.Namespace) -> int:
    from ..config.scenario import LoopScenario, ScenarioError, load_scenario

    t0 = time.perf_counter()
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        return fail("run", str(exc))
    if isinstance(scenario, LoopScenario):
        return _transfer_function(args, scenario, t0)
    return _gantry(args, scenario, t0)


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
    from controllers import ControllersError

    from ..runs.gantry import gantry_summary, plan_gantry, run_plan

    try:
        plan = plan_gantry(
            scenario,
            cycles=args.cycles,
            seed=args.seed,
            controllers=args.controller,
            switches=args.switch,
        )
    except ValueError as exc:
        return fail("run", str(exc))
    show = sys.stderr.isatty()
    try:
        result = run_plan(plan, progress=_progress if show else None)
    except (ControllersError, ValueError, FileNotFoundError) as exc:
        return fail("run", f"{scenario.name}: cannot build the run: {exc}")
    if show:
        print(file=sys.stderr)
    run, stopped = result.run, result.stopped
    signame = signal_received()
    if stopped and signame:
        stopped = f"interrupted by {signame} at t = {run.time.size * run.task.control_dt:.2f} s"
        result = replace(result, stopped=stopped)
    summary = gantry_summary(plan, result, wall_s=time.perf_counter() - t0)
    code = (EXIT_SIGNAL[signame] if signame else EXIT_FAULT) if stopped else 0
    out = _write_summary(args, summary)
    if out is None:
        code = code or EXIT_FAULT
    recorded = None
    if args.rrd:
        from ..design.kinds import drive_limits
        from ..output.recording import write_recording

        limits = drive_limits("x")
        recorded = _record(
            args,
            lambda path: write_recording(
                run, path, drive_limits=(limits.lower, limits.upper), note=stopped or ""
            ),
        )
        code = code or (EXIT_FAULT if recorded is None else 0)
    elif args.spawn:
        print("gantry-sim run: --spawn needs --rrd FILE", file=sys.stderr)
    if stopped:
        print(f"gantry-sim run: {stopped}", file=sys.stderr)
    c = run.counts
    print(
        f"{args.scenario}: {summary['sim_time_s']:.2f} s simulated in "
        f"{summary['wall_time_s']:.2f} s; parts arrived {c.arrived}, picked {c.picked}, "
        f"placed {c.placed}, missed {c.missed}"
        + (f"; summary in {out}" if out else "")
        + (f"; recording in {recorded}" if recorded else "")
    )
    return code


def _transfer_function(args: argparse.Namespace, scenario, t0: float) -> int:
    from controllers import ControllersError

    from ..runs.transfer_function import run_transfer_function, transfer_function_summary

    if args.switch or args.cycles is not None:
        return fail("run", "--switch and --cycles apply to gantry scenarios")
    try:
        outcome = run_transfer_function(scenario, seed=args.seed, controllers=args.controller)
    except ControllersError as exc:
        return fail("run", f"{scenario.name}: {exc}")
    except ValueError as exc:
        return fail("run", f"--controller {exc} for this scenario")
    seed = scenario.seed if args.seed is None else args.seed
    summary = transfer_function_summary(
        scenario, outcome, seed=seed, wall_s=time.perf_counter() - t0
    )
    code = EXIT_FAULT if outcome.stopped else 0
    out = _write_summary(args, summary)
    if out is None:
        code = code or EXIT_FAULT
    recorded = None
    if args.rrd:
        from ..output.recording import write_loop_recording

        recorded = _record(
            args,
            lambda path: write_loop_recording(
                outcome.result,
                path,
                axis=scenario.axis,
                dt=scenario.plant.dt,
                limits=scenario.limits,
                samples_per_cycle=scenario.cycle_samples,
                note=outcome.stopped or "",
            ),
        )
        code = code or (EXIT_FAULT if recorded is None else 0)
    elif args.spawn:
        print("gantry-sim run: --spawn needs --rrd FILE", file=sys.stderr)
    if outcome.stopped:
        print(f"gantry-sim run: {outcome.stopped}", file=sys.stderr)
    rms = summary["axes"][scenario.axis]["rms_error"]
    print(
        f"{scenario.name}: {outcome.result.error.size} samples, RMS error "
        + (f"{rms:.4g}" if rms is not None else "-")
        + (f"; summary in {out}" if out else "")
        + (f"; recording in {recorded}" if recorded else "")
    )
    return code


def _write_summary(args: argparse.Namespace, summary: dict) -> Path | None:
    from ..output.summary import write_json

    try:
        return write_json(summary, Path(args.out) / "summary.json")
    except (OSError, ValueError) as exc:
        print(f"gantry-sim run: cannot write the summary: {exc}", file=sys.stderr)
        return None


def _record(args: argparse.Namespace, write) -> Path | None:
    """Write the run's recording with ``write(path)``, then open the viewer on ``--spawn``.
    Returns the path written, or None (the failure is reported)."""
    try:
        recorded = write(args.rrd)
    except Exception as exc:  # rerun reports a full disk as its own error type
        print(f"gantry-sim run: cannot write the recording {args.rrd}: {exc}", file=sys.stderr)
        return None
    if args.spawn:
        _spawn_viewer(recorded)
    return recorded


def _spawn_viewer(path) -> None:
    """Open ``path`` in the rerun viewer (the ``rerun`` command of rerun-sdk), detached."""
    viewer = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    try:
        subprocess.Popen([viewer, str(path)], start_new_session=True)
    except OSError as exc:
        print(f"gantry-sim run: cannot start the rerun viewer ({viewer}): {exc}", file=sys.stderr)
