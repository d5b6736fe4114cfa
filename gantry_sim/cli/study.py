"""``gantry-sim study STUDY``: studies of the rig beyond the paper (the rig's friction and
ripple, a belt whose speed changes, the baselines with and without feedforward, the figures'
convergence in the physics step), metrics in DIR/metrics.json and a figure (with matplotlib);
``baselines`` and ``convergence`` also write their tables, DIR/<study>.md, and print them."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .common import EXIT_BAD_INPUT, EXIT_FAULT, EXIT_SIGNAL, check_out_dir, fail, signal_received

__all__ = ["MAX_STUDY_CYCLES", "main"]

MAX_STUDY_CYCLES = 1000  # each run is held in memory: 1000 cycles, 200000 samples
STUDY_CYCLES = {"rig-effects": 30, "baselines": 10}  # --cycles' default per study


def main(args: argparse.Namespace) -> int:
    from ..paper.rig_studies import write_study
    from ..rig.mjcf import AXES
    from ..rig.run import GantryRunError

    out = Path(args.out)
    if args.cycles is None:
        args.cycles = STUDY_CYCLES.get(args.study, 30)
    if not 1 <= args.cycles <= MAX_STUDY_CYCLES:
        return fail(
            "study",
            f"--cycles must be at most {MAX_STUDY_CYCLES} (each run is held in memory); "
            f"got {args.cycles}",
            EXIT_BAD_INPUT,
        )
    problem = check_out_dir(out)
    if problem is not None:
        return fail("study", problem, EXIT_BAD_INPUT)
    try:
        metrics, path = write_study(args.study, out, seed=args.seed, cycles=args.cycles)
    except GantryRunError as exc:
        signame = signal_received()
        if signame is not None:
            print(f"gantry-sim study: interrupted by {signame}; nothing written", file=sys.stderr)
            return EXIT_SIGNAL[signame]
        return fail("study", f"a run of the study stopped: {exc}", EXIT_FAULT)
    except OSError as exc:
        return fail("study", f"cannot write into {out}: {exc}", EXIT_FAULT)
    runs = len(metrics["rows"]) + len(metrics.get("belt_step", ()))
    print(f"study {args.study}: {runs} runs in {metrics['wall_time_s']:.0f} s")
    if args.study in ("baselines", "convergence"):
        print((out / f"{args.study}.md").read_text(), end="")
    for row in metrics["rows"] if args.study in ("rig-effects", "belt-speed") else ():
        if args.study == "rig-effects":
            last = "/".join(f"{row[f'last_cycle_rms_{a}'] * 1e6:.3g}" for a in AXES)
            force = "/".join(f"{d['peak_force_n']:.0f}" for d in row["drives"].values())
            print(
                f"  {row['kind']:9s} {row['plant']:11s} noise {row['noise_std_m'] * 1e6:g} um: "
                f"last cycle RMS X/Y/Z {last} um, X/Y reversals "
                f"{row['reversal_error_x'][max(row['reversal_error_x'], key=int)] * 1e6:.1f}/"
                f"{row['reversal_error_y'][max(row['reversal_error_y'], key=int)] * 1e6:.1f} um, "
                f"peak force {force} N, placed {row['parts_placed']}"
            )
        else:
            rms = ", ".join(f"{a} {row[f'steady_rms_{a}'] * 1e6:.1f} um" for a in AXES)
            print(
                f"  {row['scenario']:17s} {row['controller']:27s} steady RMS {rms}; parts placed "
                f"{row['parts_placed']}, missed {row['parts_missed']}"
            )
    print(f"metrics in {path}")
    return 0
