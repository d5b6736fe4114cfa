"""Wall time of a full three-axis identification, with each axis's fit error.

Usage: python scripts/bench_identify.py. Target (issue 4): under 60 s.
"""

from gantry_sim.bench import bench_identify


def main() -> None:
    r = bench_identify()
    print(f"three-axis identification: {r['identify_all_wall_s']:.1f} s")
    for axis, err in r["fit_error"].items():
        print(f"  {axis}: fit error {err['max_db']:.3f} dB, {err['max_deg']:.3f} deg (max)")


if __name__ == "__main__":
    main()
