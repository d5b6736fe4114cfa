"""Wall time of a full three-axis identification, as `gantry-sim identify` makes it: the
median and spread over repeats, the sine tests and the order selection apart, and each
axis's chosen order and fit error.

Usage: python scripts/bench_identify.py [--repeats N]. Target (issue 32): at most 5 s on the
CI machine (2 cores).
"""

import argparse

from gantry_sim.bench import bench_identify


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    r = bench_identify(repeats=args.repeats)
    lo, hi = r["identify_all_wall_spread_s"]
    print(
        f"three-axis identification: {r['identify_all_wall_s']:.2f} s (median of {r['repeats']},"
        f" {lo:.2f} to {hi:.2f} s); sine tests {r['sine_tests_s']:.2f} s, order selection "
        f"{r['order_selection_s']:.2f} s"
    )
    lo, hi = r["one_thread_over_threads_spread"]
    print(
        f"  the sine tests in one thread take {r['one_thread_over_threads']:.2f} times as long "
        f"as in {r['threads']} ({lo:.2f} to {hi:.2f})"
    )
    for axis, err in r["fit_error"].items():
        poles, zeros = r["orders"][axis]
        print(
            f"  {axis}: {poles} poles, {zeros} zero{'' if zeros == 1 else 's'}; fit error "
            f"{err['max_db']:.3f} dB, "
            f"{err['max_deg']:.3f} deg (max)"
        )


if __name__ == "__main__":
    main()
