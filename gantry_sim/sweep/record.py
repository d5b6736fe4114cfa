"""``--record-worst K --worst-by FIGURE``: the K worst cases of a sweep re-run, each into a
run directory with a rerun recording, exactly as the sweep ran them (the same draws, the
same seed; the re-run's figure is checked against the case's row)."""

from __future__ import annotations

import contextlib
import math
import shutil
import time
from pathlib import Path

from ..design.names import DEFAULT_MODEL
from ..output.rundir import RECEIVED, RunDirectory
from ..rig.effects import Switch
from .results import DRIVE_FIGURES
from .worker import CaseRunner

__all__ = ["record_cases"]


def _figure(summary: dict, figure: str) -> float | None:
    """``figure`` (a results column) from a run's summary."""
    if figure.startswith("parts_"):
        return summary["task"].get(figure)
    name, _, axis = figure.rpartition("_")
    if figure in DRIVE_FIGURES:  # the motor force's: the summary's drives
        return (summary.get("drives") or {}).get(axis, {}).get(name)
    fig = summary["axes"][axis]
    if name == "last_cycle_rms_error":
        by_cycle = fig.get("rms_error_by_cycle") or []
        return by_cycle[-1] if by_cycle else fig.get("rms_error")
    return fig.get(name)


def _clear(out: Path) -> None:
    """Remove an earlier --record-worst's cases (its case-N directories and recordings): the
    directory lists only those sweep.json names."""
    if not out.is_dir():
        return
    for p in out.iterdir():
        if not p.name.startswith("case-"):
            continue
        with contextlib.suppress(OSError):
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()


def record_cases(spec, cases: list[tuple[int, float]], figure: str, out: Path, *, command: str):
    """Re-run each ``(case, value)`` with a recording in ``out/case-N/`` and
    ``out/case-N.rrd``; returns one entry per case (its recording, the figure as re-run, and
    whether it reproduces the row's value)."""
    from ..design.kinds import drive_limits
    from ..output.recording import RecordingError, RecordingWriter, describe_controller
    from ..runs.gantry import gantry_summary
    from ..runs.streaming import stream_plan

    runner = CaseRunner(spec)
    entries = []
    _clear(out)
    for index, value in cases:
        t0 = time.perf_counter()
        name = f"case-{index:0{max(6, len(str(spec.n_cases - 1)))}d}"
        rundir = RunDirectory(out / name, command=command)
        rrd = out / f"{name}.rrd"
        entry = {"case": index, "figure": figure, "value": value, "directory": str(out / name)}
        rundir.open()
        recording = None
        try:
            prepared = runner.prepare(index)
            plan, env = prepared.plan, prepared.env
            N = plan.scenario.task.samples_per_cycle
            limits = drive_limits("x")
            designs = {(a, plan.kinds[a]): c for a, c in env.controllers.items()}
            for e in env.effects:
                if isinstance(e, Switch):
                    designs[(e.axis, e.name.split("->")[-1].strip())] = e.controller
            models = plan.scenario.models

            def describe(axis: str, kind: str, designs=designs, models=models) -> str:
                c = designs.get((axis, kind))
                if c is None:
                    return f"{kind} (switched in)"
                return describe_controller(c, kind=kind, model=models.get(axis, DEFAULT_MODEL))

            recording = RecordingWriter(
                rrd,
                limits=(limits.lower, limits.upper),
                samples_per_cycle=N,
                scene=(env.physics.scene_bodies(), env.physics.scene_geometry()),
                cycles=-(-plan.steps // N),
                kinds=dict(plan.kinds),
                describe=describe,
            )
            recording.document_case(
                {
                    "case": index,
                    "values": prepared.values,
                    "draws": prepared.draws,
                    "seed": plan.seed,
                    figure: value,
                }
            )
            result = stream_plan(plan, rundir.path, recording=recording, env=env)
            # Stopped by a signal, or one came after the last cycle: no further case.
            interrupted = (result.stopped or "").startswith("interrupted") or bool(RECEIVED)
            try:
                if result.drives:  # the servo drives' figures, for the run-summary document
                    recording.drive_summary(result.drives)
                path = recording.close(result.stopped or "")
                entry["recording"] = {"path": str(path), "verified": True, "error": None}
            except RecordingError as exc:
                entry["recording"] = {
                    "path": str(recording.partial),
                    "verified": False,
                    "error": str(exc),
                }
            summary = gantry_summary(plan, result, wall_s=time.perf_counter() - t0)
            summary["recording"] = entry["recording"]
            summary["sweep_case"] = {
                "case": index,
                "values": prepared.values,
                "draws": prepared.draws,
                "seed": plan.seed,
                figure: value,
            }
            rundir.finish(summary)
            again = _figure(summary, figure)
            entry["rerun_value"] = again
            entry["reproduced"] = again is not None and math.isclose(
                again, value, rel_tol=1e-12, abs_tol=0.0
            )
            if interrupted:  # the run's directory tells how far it went
                entry["error"] = result.stopped or "interrupted after its last cycle"
                entries.append(entry)
                break
        except KeyboardInterrupt:
            # Between the steps that handle it themselves (the set-up): the directory says
            # it stopped, the recording is left at its partial path.
            entry["error"] = "interrupted"
            if recording is not None:
                recording.abandon()
            if not rundir.finished:
                with contextlib.suppress(OSError, ValueError):
                    rundir.finish({"complete": False, "stopped": "interrupted", "case": index})
            entries.append(entry)
            break
        except Exception as exc:
            entry["error"] = f"{type(exc).__name__}: {exc}"
        finally:
            rundir.close()
            runner.physics.restore_rig_parameters()
        entries.append(entry)
    return entries
