"""Peak memory of streamed runs: a long pick-and-place run against a short one, with and
without a recording, each `gantry-sim run` in its own process (peak RSS from wait4).
Usage: python scripts/bench_memory.py [--short 30] [--long 3000] [--without-rrd] [--json FILE]
Targets: without a recording, the long run's peak RSS within 5 MB of the short run's (the run
engine's sinks hold a cycle at a time and the summary is computed as the run streams); with
one, within 50 MB (rerun keeps an index entry per logged chunk).
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from gantry_sim.output.summary import write_json


def peak_rss_mb(cycles: int, record: bool) -> tuple[float, float, int]:
    """(peak RSS in MB, wall time in s, recording bytes) of one run."""
    with tempfile.TemporaryDirectory() as tmp:
        argv = [sys.executable, "-m", "gantry_sim", "run", "pick-and-place"]
        argv += ["--cycles", str(cycles), "--out", str(Path(tmp) / "out")]
        if record:
            argv += ["--rrd", str(Path(tmp) / "run.rrd")]
        t0 = time.perf_counter()
        proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        if os.waitstatus_to_exitcode(status) != 0:
            raise SystemExit(f"{' '.join(argv)} failed")
        size = (Path(tmp) / "run.rrd").stat().st_size if record else 0
    return usage.ru_maxrss / 1024.0, wall, size


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--short", type=int, default=30, help="cycles of the short run")
    parser.add_argument("--long", type=int, default=3000, help="cycles of the long run")
    parser.add_argument("--without-rrd", action="store_true", help="only the runs without --rrd")
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args()
    out = {"short_cycles": args.short, "long_cycles": args.long}
    # A first run designs the controllers into the design cache: the runs measured then both
    # load them (a design afresh imports the design stack and would count in one run alone).
    peak_rss_mb(1, False)
    for record in (False,) if args.without_rrd else (False, True):
        label = "with --rrd" if record else "without --rrd"
        short, t_short, _ = peak_rss_mb(args.short, record)
        long, t_long, size = peak_rss_mb(args.long, record)
        print(
            f"{label:14s} peak RSS: {args.short} cycles {short:6.1f} MB ({t_short:.0f} s), "
            f"{args.long} cycles {long:6.1f} MB ({t_long:.0f} s); difference {long - short:+.1f} MB"
            + (f"; recording {size / 1e6:.1f} MB" if record else "")
        )
        key = "rrd" if record else "no_rrd"
        out[key] = {
            "short_peak_rss_mb": short,
            "long_peak_rss_mb": long,
            "difference_mb": long - short,
            "short_wall_s": t_short,
            "long_wall_s": t_long,
            "long_recording_bytes": size,
        }
    if args.json:
        write_json(out, Path(args.json))


if __name__ == "__main__":
    main()
