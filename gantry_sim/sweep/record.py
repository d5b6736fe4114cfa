"""``--record-worst K --worst-by FIGURE``: the K worst cases of a sweep re-run, each into a
run directory with a rerun recording, exactly as the sweep ran them (the same draws, the
same seed; the re-run's figure is checked against the case's row)."""

from __future__ import annotations

import contextlib
import math
import shutil
import time
from pathlib import Path

from ..output.rundir import RunDirectory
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
    from ..runs.lifecycle import run_into_directory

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
        try:
            prepared = runner.prepare(index)
            case = {
                "case": index,
                "values": prepared.values,
                "draws": prepared.draws,
                "seed": prepared.plan.seed,
                figure: value,
            }
            run = run_into_directory(
                prepared.plan,
                rundir,
                t0=t0,
                rrd=rrd,
                env=prepared.env,
                before_run=lambda recording, case=case: recording.document_case(case),
                summary_extra={"sweep_case": case},
            )
            entry["recording"] = run.recorded
            summary = run.summary
            # Stopped by a signal, or one came after the last cycle: no further case.
            interrupted = run.failure == "signal" or run.signal is not None
            if not run.ran:
                entry["error"] = run.stopped
            again = _figure(summary, figure)
            entry["rerun_value"] = again
            entry["reproduced"] = again is not None and math.isclose(
                again, value, rel_tol=1e-12, abs_tol=0.0
            )
            if interrupted:  # the run's directory tells how far it went
                entry["error"] = run.stopped or "interrupted after its last cycle"
                entries.append(entry)
                break
        except KeyboardInterrupt:
            # Between the steps that handle it themselves (the set-up): the directory says
            # it stopped, the recording is left at its partial path.
            entry["error"] = "interrupted"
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
