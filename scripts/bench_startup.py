"""Start-up: end-to-end wall time of `gantry-sim --help` and of a 1-cycle pick-and-place run
(`gantry-sim run pick-and-place --cycles 1 --out DIR`), each in a fresh process, beside the
interpreter's own start-up, medians of interleaved rounds.
Usage: python scripts/bench_startup.py [--repeats N] [--json FILE]
Targets (architecture issue): --help at most 0.3 s, the 1-cycle run at most 1.0 s.
"""

import argparse
from pathlib import Path

from gantry_sim.bench import bench_startup
from gantry_sim.output.summary import write_json


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="interleaved rounds (default 5)")
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args()
    r = bench_startup(repeats=args.repeats)
    rows = [
        ("python -c pass (the interpreter alone)", "python_s"),
        ("gantry-sim --help", "help_s"),
        ("gantry-sim run pick-and-place --cycles 1", "one_cycle_run_s"),
    ]
    for label, key in rows:
        lo, hi = r[key.replace("_s", "_range_s")]
        print(f"{label:44s} median {r[key]:.3f} s (range {lo:.3f} to {hi:.3f})")
    print(f"({r['repeats']} rounds, command: {r['command']})")
    if args.json:
        write_json(r, Path(args.json))


if __name__ == "__main__":
    main()
