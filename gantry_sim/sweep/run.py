"""A sweep run: its directory, its cases on a backend, its results and statistics.

The directory (``--out DIR``) follows the conventions of a run's
(:mod:`gantry_sim.output.rundir`): one live sweep holds it (an ``flock`` on ``DIR/.lock``),
``status.json`` says ``running`` (with the process id), then ``complete`` or ``stopped``
(:func:`gantry_sim.output.rundir.read_status` reports a killed sweep as ``killed``), and every
file but the appended ``results.csv`` is written under a temporary name and renamed into
place. A directory that holds a sweep is never started afresh: ``--resume`` runs the cases
that have no row in its ``results.csv`` yet, once the spec is checked to be the same; a
directory that holds anything else of gantry-sim's (a run) is refused.

Files: ``results.csv`` (:mod:`gantry_sim.sweep.results`), ``sweep.json`` (the spec, the
scenario's document, the case count, the statuses, per grid point the median, 90th
percentile and maximum of each figure and the fraction of cases that placed every part; at
the start, then at the end), ``plots/`` (with matplotlib: per grid point the distributions of
the last-cycle RMS errors, and an overview), ``worst/`` (``--record-worst``: the K worst
cases re-run with a rerun recording, each a run directory and ``case-N.rrd``).
"""

from __future__ import annotations

import contextlib
import datetime
import fcntl
import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ..output.rundir import RUN_FILES, atomic_write_json, read_status, signals_deferred
from .results import (
    COUNTS,
    DRIVE_UNITS,
    FIGURES,
    LOWER_IS_WORSE,
    STATUSES,
    UNITS,
    ResultsFile,
    check_results,
    columns,
    placed_every_part,
    servo_sweep,
    statistics,
)
from .spec import SweepSpec, canonical

__all__ = [
    "SweepDirectory",
    "SweepDirectoryError",
    "SweepOutcome",
    "run_sweep",
    "worst_cases",
]

STATUS = "status.json"
LOCK = ".lock"
RESULTS = "results.csv"
SUMMARY = "sweep.json"
_OURS = {STATUS, LOCK, RESULTS, SUMMARY, "plots", "worst"}


class SweepDirectoryError(RuntimeError):
    """The directory cannot take this sweep; the message says why (exit 2)."""


def _first_difference(a, b, path: str = "") -> str:
    """The first key path where two JSON-like documents differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if key not in a or key not in b or canonical({"v": a[key]}) != canonical({"v": b[key]}):
                inner = f"{path}.{key}" if path else str(key)
                if key in a and key in b:
                    return _first_difference(a[key], b[key], inner)
                return inner
    return path or "the document"


class SweepDirectory:
    """``--out DIR`` of a sweep: :meth:`acquire` takes the lock and checks what is there;
    :meth:`status` writes ``status.json``."""

    def __init__(self, path: str | Path, *, command: str) -> None:
        self.path = Path(path)
        self.command = command
        self.started = ""
        self.outcome: SweepOutcome | None = None  # set by run_sweep, however it ends
        self._fd: int | None = None
        self._made_lock = False  # acquire created the lock file
        self._made_dirs: list[Path] = []  # and these directories, deepest first

    def acquire(self, spec: SweepSpec, *, resume: bool) -> dict | None:
        """Take the lock; refuse a directory held by a live process, holding something else
        than a sweep, or a sweep without ``resume`` (or, with it, a sweep of another spec).
        Returns the directory's earlier ``sweep.json`` when resuming one."""
        p = self.path
        if p.exists() and not p.is_dir():
            raise SweepDirectoryError(f"--out {p} exists and is not a directory")
        made = [d for d in (p, *p.parents) if not d.exists()]  # deepest first
        try:
            p.mkdir(parents=True, exist_ok=True)
            lock_made = not (p / LOCK).exists()
            fd = os.open(p / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise SweepDirectoryError(f"cannot use {p} as the output directory: {exc}") from None
        self._made_lock, self._made_dirs = lock_made, made
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            holder = read_status(p) or {}
            raise SweepDirectoryError(
                f"{p} is held by a live process: pid {holder.get('pid', '?')}, "
                f"{holder.get('command', '?')!r}, started {holder.get('started', '?')}; "
                "wait for it or choose another --out"
            ) from None
        self._fd = fd
        try:
            return self._check(spec, resume)
        except BaseException:
            self.abandon()  # a directory refused keeps no lock file of ours
            raise

    def _check(self, spec: SweepSpec, resume: bool) -> dict | None:
        p = self.path
        summary_path, results_path = p / SUMMARY, p / RESULTS
        holds_sweep = summary_path.exists() or results_path.exists()
        foreign = sorted(n for n in RUN_FILES if n != STATUS and (p / n).exists())
        own_status = (read_status(p) or {}).get("kind") == "sweep"
        if not holds_sweep and (foreign or ((p / STATUS).exists() and not own_status)):
            raise SweepDirectoryError(
                f"{p} holds the output of another gantry-sim command "
                f"({', '.join(foreign or [STATUS])}); choose another --out"
            )
        if not holds_sweep:
            return None  # empty, or a sweep's status alone (one that could not start)
        state = (read_status(p) or {}).get("state", "unknown")
        if not resume:
            raise SweepDirectoryError(
                f"{p} holds a sweep (state {state}); give --resume to run the cases it has not "
                "run yet, or choose another --out"
            )
        try:
            if summary_path.exists() and not summary_path.is_file():
                raise ValueError("it is not a regular file")
            earlier = json.loads(summary_path.read_text(encoding="utf-8"))
            if not isinstance(earlier, dict):
                raise ValueError(f"it holds a {type(earlier).__name__}, not a table")
        except (OSError, ValueError) as exc:
            raise SweepDirectoryError(
                f"{p} holds results.csv but no readable {SUMMARY} ({exc}): it cannot be "
                "resumed; choose another --out"
            ) from None
        if earlier.get("digest") != spec.digest:
            mine = {"spec": spec.document, "scenario": spec.scenario_document}
            theirs = {"spec": earlier.get("spec"), "scenario": earlier.get("scenario_document")}
            mine["spec"].get("sweep", {}).pop("description", None)
            theirs_sweep = (theirs["spec"] or {}).get("sweep")
            if isinstance(theirs_sweep, dict):
                theirs_sweep.pop("description", None)
            where = _first_difference(mine, theirs)
            raise SweepDirectoryError(
                f"--resume: the spec {spec.path} is not the one of the sweep in {p} (they "
                f"differ at {where}); resume it with its own spec, or choose another --out"
            )
        try:
            check_results(spec, results_path)
        except (OSError, ValueError) as exc:
            raise SweepDirectoryError(
                f"--resume: {exc}; the directory is left as it was (repair or remove the "
                "row, or choose another --out)"
            ) from None
        return earlier

    def status(self, state: str, **extra) -> None:
        atomic_write_json(
            self.path / STATUS,
            {
                "state": state,
                "kind": "sweep",
                "pid": os.getpid(),
                "command": self.command,
                "started": self.started,
                "python": sys.executable,
                **extra,
            },
        )

    def start(self) -> None:
        self.started = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
        self.status("running")

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def abandon(self) -> None:
        """Give the directory up before the sweep started (its backend could not run): what
        :meth:`acquire` created is removed (the lock file, the directory if it made it), so
        that it is as it was; a directory that held a sweep keeps it untouched."""
        if self._fd is not None and self._made_lock:
            with contextlib.suppress(OSError):
                (self.path / LOCK).unlink()  # while held: no one else can hold it meanwhile
        self.close()
        made, self._made_dirs, self._made_lock = self._made_dirs, [], False
        for d in made:
            with contextlib.suppress(OSError):
                d.rmdir()  # only if empty (another process may have put a file there)


@dataclass
class SweepOutcome:
    """How a sweep ended: ``complete`` or ``stopped`` (why), the statuses of its rows."""

    directory: Path
    cases: int
    done: int
    ran: int
    status: dict
    complete: bool
    stopped: str | None
    wall_s: float
    timings: list = field(default_factory=list)  # per case run here: setup_s, loop_s, wall_s
    worst: list = field(default_factory=list)
    plots: list = field(default_factory=list)


def _finite(x):
    return x if not isinstance(x, float) or math.isfinite(x) else None


def _summary(spec, rows, *, backend: str, complete: bool, stopped, wall_s, extra=None) -> dict:
    status = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
    return {
        "spec_file": spec.path,
        "spec": spec.document,
        "digest": spec.digest,
        "scenario": spec.scenario_name,
        "scenario_document": spec.scenario_document,
        "design": spec.design,
        "seed": spec.seed,
        "cases": spec.n_cases,
        "grid_points": spec.n_points,
        "samples": spec.samples,
        "columns": list(columns(spec)),
        "done": len(rows),
        "status": status,
        "placed_every_part": (sum(placed_every_part(r) for r in rows) / len(rows))
        if rows
        else None,
        "complete": complete,
        "stopped": stopped,
        "backend": backend,
        "wall_time_s": _finite(wall_s),
        "units": {**UNITS, **DRIVE_UNITS} if servo_sweep(spec) else UNITS,
        "points": statistics(spec, rows),
        **(extra or {}),
    }


def run_sweep(
    spec: SweepSpec,
    directory: SweepDirectory,
    backend,
    *,
    resume: bool = False,
    earlier: dict | None = None,
    on_row: Callable[[dict, int, int], None] | None = None,
    plots: bool = True,
) -> SweepOutcome:
    """Run ``spec``'s cases that have no row yet on ``backend`` (connected) into
    ``directory`` (acquired). An interrupt (KeyboardInterrupt) stops it: every finished row
    is kept, the status and ``sweep.json`` say it stopped, and the interrupt propagates.
    ``on_row(row, done, total)`` follows progress."""
    t0 = time.perf_counter()
    out = directory.path
    with signals_deferred():
        fresh = not (out / RESULTS).exists()
        results = None
        try:
            directory.start()
            results = ResultsFile(out / RESULTS, columns(spec), resume=resume)
            done = results.done
            todo = [i for i in range(spec.n_cases) if i not in done]
            atomic_write_json(
                out / SUMMARY,
                _summary(
                    spec,
                    results.rows,
                    backend=backend.description,
                    complete=False,
                    stopped=None,
                    wall_s=0.0,
                    extra={"resumed_from": len(done)} if resume and earlier else None,
                ),
            )
        except OSError as exc:
            # A full disk at the start: nothing ran; a fresh sweep's files are removed (it
            # can be started again), a resumed one's kept as they were; the status says so.
            if results is not None:
                results.close()
            if fresh:
                for name in (RESULTS, SUMMARY):
                    with contextlib.suppress(OSError):
                        (out / name).unlink()
            try:
                directory.status("stopped", reason=f"the sweep could not start: {exc}")
            except OSError:
                with contextlib.suppress(OSError):
                    (out / STATUS).unlink()  # rather none than one saying running
            raise
    timings: list = []
    total = spec.n_cases

    def on_result(row: dict, t: dict) -> None:
        results.append(row)
        timings.append(t)
        if on_row is not None:
            on_row(row, len(results.rows), total)

    stopped = None
    try:
        if todo:
            backend.run(todo, on_result)
    except KeyboardInterrupt:
        stopped = "interrupted"
        raise
    except Exception as exc:  # the backend's (BackendError) or a write that failed
        stopped = str(exc)
        raise
    finally:
        with signals_deferred():
            backend.close()
            # Every case has its row: complete, even when a signal came after the last one.
            complete = len(results.rows) == total
            if complete:
                results.finish()
            else:
                results.close()
            wall = time.perf_counter() - t0
            outcome = SweepOutcome(
                directory=out,
                cases=total,
                done=len(results.rows),
                ran=len(timings),
                status={s: sum(r["status"] == s for r in results.rows) for s in STATUSES},
                complete=complete,
                stopped=stopped if not complete else None,
                wall_s=wall,
                timings=timings,
            )
            if stopped is None and not complete:
                outcome.stopped = f"{total - len(results.rows)} cases have no row"
            if complete and plots:
                outcome.plots = _plots(spec, results.rows, out)
            summary = _summary(
                spec,
                results.rows,
                backend=backend.description,
                complete=complete,
                stopped=outcome.stopped,
                wall_s=wall,
                extra={"plots": [str(p.relative_to(out)) for p in outcome.plots]},
            )
            directory.outcome = outcome
            try:
                atomic_write_json(out / SUMMARY, summary)
                directory.status("complete" if complete else "stopped", reason=outcome.stopped)
            except OSError as exc:  # a full disk: the status must not say running
                with contextlib.suppress(OSError):
                    directory.status("stopped", reason=f"the sweep's files: {exc}")
                if (read_status(out) or {}).get("state") == "running":
                    with contextlib.suppress(OSError):
                        (out / STATUS).unlink()
                raise
    return outcome


def _plots(spec, rows, out: Path) -> list[Path]:
    try:
        from .plots import write_plots
    except ImportError:
        return []
    try:
        return write_plots(spec, rows, out / "plots")
    except ImportError:
        return []
    except Exception as exc:  # a plot must not lose the results
        print(f"gantry-sim sweep: the plots could not be drawn: {exc}", file=sys.stderr)
        return []


def worst_cases(
    rows: list[dict], figure: str, k: int, names: tuple[str, ...] = (*FIGURES, *COUNTS)
) -> list[tuple[int, float]]:
    """The ``k`` worst cases by ``figure``, one of ``names`` (the sweep's
    :func:`~gantry_sim.sweep.results.figure_names`), among those that have it: the highest
    values (the lowest for :data:`~gantry_sim.sweep.results.LOWER_IS_WORSE`), ties by case
    number."""
    if figure not in names:
        raise ValueError(f"--worst-by must be one of {', '.join(names)}; got {figure!r}")
    found = []
    for r in rows:
        try:
            v = float(r[figure])
        except (KeyError, ValueError):
            continue
        if math.isfinite(v):
            found.append((int(r["case"]), v))
    sign = 1 if figure in LOWER_IS_WORSE else -1
    found.sort(key=lambda cv: (sign * cv[1], cv[0]))
    return found[:k]
