"""``gantry-sim sweep SWEEP.toml --out DIR``: a robustness sweep on the local process pool or a
Dask cluster (:mod:`gantry_sim.sweep`).

Exit codes: 0 every case has its row (whatever its status); 1 the backend cannot run (a
scheduler that cannot be reached within 10 s, a worker pool that cannot start: the directory
is left as it was, a new one removed) or a write failed; 2 bad input (the spec, the options,
a malformed --scheduler, Dask not installed for --scheduler, a directory that cannot take
the sweep); 130 and 143 interrupted by SIGINT and SIGTERM, every finished row kept
(``--resume`` goes on).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from .common import EXIT_FAULT, EXIT_SIGNAL, fail, signal_received

__all__ = ["MAX_WORKERS_PER_CORE", "main"]

# --workers: each worker is a process with its own compiled model; beyond a few per core they
# only compete for the cores and the memory.
MAX_WORKERS_PER_CORE = 4


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def main(args: argparse.Namespace) -> int:
    from ..sweep.results import COUNTS, DRIVE_FIGURES, FIGURES, figure_names
    from ..sweep.spec import SweepError, load_sweep

    t0 = time.perf_counter()
    if args.workers is not None and args.scheduler is not None:
        return fail(
            "sweep",
            "--workers sets the local process pool; with --scheduler, the cluster's workers "
            "run the cases (local:N starts N of them)",
        )
    if args.record_worst and not args.worst_by:
        return fail("sweep", "--record-worst needs --worst-by FIGURE, the figure that ranks them")
    if args.worst_by and not args.record_worst:
        return fail("sweep", "--worst-by ranks the cases --record-worst K records; give K")
    if args.worst_by and args.worst_by not in (*FIGURES, *COUNTS, *DRIVE_FIGURES):
        return fail(
            "sweep",
            f"--worst-by must be a figure of results.csv: {', '.join((*FIGURES, *COUNTS))}, "
            f"and on the servo drives {', '.join(DRIVE_FIGURES)}; got {args.worst_by!r}",
        )
    from ..sweep.backends import (
        BackendError,
        DaskCluster,
        ProcessPool,
        parse_scheduler,
        require_dask,
    )

    if args.scheduler is not None:
        # A malformed address and a missing Dask are bad input, refused at once.
        try:
            address, local = parse_scheduler(args.scheduler)
            require_dask()
        except (ValueError, ImportError) as exc:
            return fail("sweep", str(exc))
    try:
        spec = load_sweep(args.spec)
    except SweepError as exc:
        return fail("sweep", str(exc))
    if args.worst_by and args.worst_by not in figure_names(spec):
        return fail(
            "sweep",
            f"--worst-by {args.worst_by}: a figure of the servo drives; this sweep's scenario "
            "runs the ideal-damper drives (its figures: "
            f"{', '.join(figure_names(spec))})",
        )
    from ..sweep.run import (
        LOCK,
        RESULTS,
        STATUS,
        SUMMARY,
        SweepDirectory,
        SweepDirectoryError,
        run_sweep,
    )

    spec_path, out_path = Path(args.spec).resolve(), Path(args.out).resolve()
    if spec_path.parent == out_path and spec_path.name in (SUMMARY, RESULTS, STATUS, LOCK):
        return fail(
            "sweep",
            f"the spec {args.spec} lies in --out {args.out} under the name of a file the sweep "
            f"writes ({spec_path.name}): rename it or choose another --out",
        )

    if args.scheduler is None:
        cores = _cores()
        if args.workers is not None and args.workers > MAX_WORKERS_PER_CORE * cores:
            return fail(
                "sweep",
                f"--workers must be at most {MAX_WORKERS_PER_CORE} per core "
                f"({MAX_WORKERS_PER_CORE * cores} on this machine's {cores}); got {args.workers}",
            )
        # No more workers than cases: the others would only start and wait.
        backend = ProcessPool(spec, min(args.workers or cores, spec.n_cases))
    else:
        backend = DaskCluster(spec, address=address, local_workers=local)
    command = " ".join(["gantry-sim", *sys.argv[1:]]) if sys.argv else "gantry-sim sweep"
    directory = SweepDirectory(args.out, command=command)
    try:
        earlier = directory.acquire(spec, resume=args.resume)
    except SweepDirectoryError as exc:
        return fail("sweep", str(exc))
    try:
        try:
            backend.connect()
        except BaseException as exc:
            # Nothing ran: the directory is left as it was (a new one removed again).
            backend.close()
            directory.abandon()
            if isinstance(exc, BackendError):
                return fail("sweep", str(exc), EXIT_FAULT)
            raise
        show = sys.stderr.isatty()
        print(
            f"gantry-sim sweep: {spec.n_cases} cases ({spec.n_points} grid points x "
            f"{spec.samples} samples) of {spec.scenario_name} on the {backend.description}",
            file=sys.stderr,
        )
        try:
            outcome = run_sweep(
                spec,
                directory,
                backend,
                resume=args.resume,
                earlier=earlier,
                on_row=_progress if show else None,
                plots=not args.no_plots,
            )
        except KeyboardInterrupt:
            signame = signal_received() or "SIGINT"
            outcome = getattr(directory, "outcome", None)
            kept = f"; {outcome.done} of {outcome.cases} cases have their row" if outcome else ""
            if show:
                print(file=sys.stderr)
            return fail(
                "sweep",
                f"interrupted by {signame}{kept} in {Path(args.out) / 'results.csv'} "
                "(--resume runs the rest)",
                EXIT_SIGNAL[signame],
            )
        except BackendError as exc:
            return fail("sweep", str(exc), EXIT_FAULT)
        except OSError as exc:
            return fail("sweep", f"cannot write the sweep's files into {args.out}: {exc}", 1)
        if show:
            print(file=sys.stderr)
        code = 0
        worst = []
        if args.record_worst and outcome.complete:
            try:
                worst = _record(spec, outcome, args, command)
            except KeyboardInterrupt:
                worst = []
            if any(not w.get("reproduced") for w in worst):
                code = EXIT_FAULT
            signame = signal_received()
            if signame:
                return fail(
                    "sweep",
                    f"interrupted by {signame} while recording the worst cases; every case "
                    f"has its row in {Path(args.out) / 'results.csv'}",
                    EXIT_SIGNAL[signame],
                )
    finally:
        directory.close()
    s = outcome.status
    print(
        f"{spec.n_cases} cases: ok {s['ok']}, error {s['error']}, diverged {s['diverged']}, "
        f"failed {s['failed']} ({outcome.ran} run now, in {time.perf_counter() - t0:.1f} s); "
        f"results in {Path(args.out) / 'results.csv'}, statistics in "
        f"{Path(args.out) / 'sweep.json'}"
        + (f"; {len(worst)} worst cases recorded in {Path(args.out) / 'worst'}" if worst else "")
    )
    return code


def _progress(row: dict, done: int, total: int) -> None:
    width = 30
    filled = width * done // total
    print(
        f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} cases",
        end="",
        file=sys.stderr,
        flush=True,
    )


def _record(spec, outcome, args, command: str) -> list[dict]:
    import json

    from ..output.rundir import atomic_write_json
    from ..sweep.record import record_cases
    from ..sweep.results import figure_names, read_results
    from ..sweep.run import SUMMARY, worst_cases

    out = Path(args.out)
    _, rows = read_results(out / "results.csv")
    chosen = worst_cases(rows, args.worst_by, args.record_worst, figure_names(spec))
    entries = record_cases(spec, chosen, args.worst_by, out / "worst", command=command)
    for e in entries:
        if "error" in e:
            print(f"gantry-sim sweep: case {e['case']} not recorded: {e['error']}", file=sys.stderr)
        elif not e.get("reproduced"):
            print(
                f"gantry-sim sweep: case {e['case']} re-run gives {args.worst_by} = "
                f"{e.get('rerun_value')}, not its row's {e['value']}",
                file=sys.stderr,
            )
    path = out / SUMMARY
    summary = json.loads(path.read_text(encoding="utf-8"))
    summary["worst"] = {"by": args.worst_by, "cases": entries}
    atomic_write_json(path, summary)
    return entries
