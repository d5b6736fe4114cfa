"""Per-step cost of each controller and the case study 2 closed-loop speed-up.

Usage: python scripts/bench_controllers.py [--json FILE]
Targets (issue 2): per-step cost at most 10 us (case study 1 design with DC and 3 harmonics),
case study 2 loop at least 100 times faster than python-control's input_output_response.
"""

import argparse
from pathlib import Path

from gantry_sim.bench import bench_controllers
from gantry_sim.output.summary import write_json


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args()
    r = bench_controllers()
    print(f"{'controller':40s} {'step us':>8s} {'numpy us':>9s} {'ratio':>6s}")
    for name, us in r["controller_step_us"].items():
        base = r["numpy_step_us"][name]
        if base is None:
            print(f"{name:40s} {us:8.2f} {'-':>9s} {'-':>6s}")
        else:
            print(f"{name:40s} {us:8.2f} {base:9.2f} {base / us:6.1f}")
    print(
        f"case study 2 loop, {r['case_study_2_loop_steps']} steps: "
        f"{r['case_study_2_loop_s'] * 1e3:.1f} ms; python-control input_output_response: "
        f"{r['case_study_2_input_output_response_s'] * 1e3:.0f} ms; "
        f"speed-up {r['case_study_2_speedup_vs_python_control']:.0f}x"
    )
    if args.json:
        write_json(r, Path(args.json))


if __name__ == "__main__":
    main()
