"""Start-up: end-to-end wall time of `gantry-sim --help` and of a 1-cycle pick-and-place run
(`gantry-sim run pick-and-place --cycles 1 --out DIR`), each in a fresh process, beside the
interpreter's own start-up, medians of interleaved rounds. The run is timed with the design
cache warm, turned off (GANTRY_NO_CACHE=1: every design made), cold (emptied before each run)
and as it started before the cache and MUJOCO_GL=disable (GANTRY_NO_CACHE=1 MUJOCO_GL=glfw),
in the same rounds, with the code this script imports (run it with PYTHONPATH=. from a
checkout).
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
    if args.repeats < 1:
        parser.error(f"--repeats must be at least 1; got {args.repeats}")
    r = bench_startup(repeats=args.repeats)
    rows = [
        ("python -c pass (the interpreter alone)", "python_s"),
        ("gantry-sim --help", "help_s"),
        ("1-cycle run, design cache warm", "one_cycle_run_s"),
        ("1-cycle run, cache off (GANTRY_NO_CACHE=1)", "one_cycle_run_no_cache_s"),
        ("1-cycle run, cache cold (designs written)", "one_cycle_run_cold_cache_s"),
        ("1-cycle run as before (cache off, GLFW)", "one_cycle_run_before_s"),
    ]
    for label, key in rows:
        lo, hi = r[key.replace("_s", "_range_s")]
        cpu = r[key.replace("_s", "_cpu_s")]
        print(
            f"{label:44s} median {r[key]:.3f} s (range {lo:.3f} to {hi:.3f}); "
            f"CPU {cpu['median']:.3f} s ({cpu['min']:.3f} to {cpu['max']:.3f})"
        )
    for label, key in (
        ("warm / off, per round", "warm_over_no_cache_ratio"),
        ("warm / as before, per round", "warm_over_before_ratio"),
    ):
        ratio = r[key]
        print(
            f"{label:44s} median {ratio['median']:.3f} "
            f"(range {ratio['min']:.3f} to {ratio['max']:.3f})"
        )
    print(f"({r['repeats']} rounds, command: {r['command']} run pick-and-place --cycles 1)")
    if args.json:
        write_json(r, Path(args.json))


if __name__ == "__main__":
    main()
