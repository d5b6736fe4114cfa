"""Recording overhead: wall time of a 60 s pick-and-place run with its rerun recording over
the same run without, measured in the same process. Target (issue 5): at most 1.15.
Usage: python scripts/bench_recording.py
"""

from gantry_sim.bench import bench_recording


def main() -> None:
    r = bench_recording()
    print(
        f"run {r['run_s']:.2f} s, writing its recording {r['recording_write_s']:.3f} s: "
        f"overhead ratio {r['recording_overhead_ratio']:.3f} "
        f"({r['recording_bytes'] / 1e6:.1f} MB)"
    )


if __name__ == "__main__":
    main()
