"""Real-time factor of a 60 s pick-and-place run with three NMSS controllers (no logging), on
the rig with its effects, on the servo drives (the default) and on the ideal dampers, and its
ratios to a bare physics loop of the same model with constant controls and to the run's own
physics replayed without controllers, measured in the same run.
Usage: python scripts/bench_gantry.py [--json FILE] [--without-sleep]
Targets (issue 3): at least 50 times real time, ratio to the bare loop at least 0.6.
"""

import argparse
from pathlib import Path

from gantry_sim.bench import bench_gantry
from gantry_sim.output.summary import write_json


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="also write the figures to this file")
    parser.add_argument(
        "--without-sleep", action="store_true", help="disable the model's sleeping bodies"
    )
    args = parser.parse_args()
    r = bench_gantry(sleep=not args.without_sleep)
    rows = [
        ("bare physics loop (constant controls, parts parked)", "bare_realtime_factor"),
        ("the run's physics replayed, no controllers", "replay_realtime_factor"),
        ("pick-and-place, 3 NMSS controllers, 60 s", "gantry_realtime_factor"),
    ]
    for label, key in rows:
        print(f"{label:52s} {r[key]:6.0f}x real time")
    print(f"ratio to the bare loop (issue 3's figure):        {r['gantry_overhead_ratio']:.2f}")
    print(f"ratio to the replayed physics (the loop's cost):  {r['gantry_replay_ratio']:.2f}")
    print(f"bare loop / replayed physics (ceiling of the first): {r['task_physics_ratio']:.2f}")
    print(
        f"loop cost: {r['loop_us_per_period']:.0f} us per control period (medians of "
        f"{r['repeats']} interleaved repeats)"
    )
    for kind, g in r["drives"].items():
        (lo, hi), (f_lo, f_hi) = g["gantry_replay_ratio_range"], g["gantry_realtime_factor_range"]
        print(
            f"{kind} drives: replayed / run {g['gantry_replay_ratio']:.2f} ({lo:.2f} to "
            f"{hi:.2f}), {g['gantry_realtime_factor']:.1f}x real time ({f_lo:.1f} to {f_hi:.1f})"
        )
    if args.json:
        write_json(r, Path(args.json))


if __name__ == "__main__":
    main()
