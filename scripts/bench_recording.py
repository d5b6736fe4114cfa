"""Recording overhead: wall time of a 60 s pick-and-place run with its rerun recording over
the same run without, measured in the same process, repeat by repeat. Target: at most 1.10.
Usage: python scripts/bench_recording.py [--repeats N]
"""

import argparse

from gantry_sim.bench import bench_recording

TARGET = 1.10


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    r = bench_recording(repeats=p.parse_args().repeats)
    ratio = r["recording_overhead_ratio"]
    print(
        f"run {r['run_s']:.2f} s, writing its recording {r['recording_write_s']:.3f} s "
        f"(medians of {r['repeats']}): overhead ratio {ratio:.3f} "
        f"(min {r['recording_overhead_min']:.3f}, max {r['recording_overhead_max']:.3f}; "
        f"target <= {TARGET:.2f}: {'met' if ratio <= TARGET else 'NOT met'}); "
        f"{r['recording_bytes'] / 1e6:.1f} MB; the designs' margins, once, {r['margins_s']:.2f} s"
    )


if __name__ == "__main__":
    main()
