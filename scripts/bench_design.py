"""Design time against the internal model's size: the NMSS design of case study 1 (b in m per
volt, the modal internal model of DC and harmonics 1..H of a period of N samples, an extra
input delay of d samples) through the `gantry-sim design` command's own path (read the model
file, design, build the controller, analyse the loop: margins, loop shapes, each harmonic's
notch, learning factor and noise share), in this process, one BLAS thread as every design
uses. Medians with the spread (min to max) over the repeats; a refused model prints the
refusal and how long it took.
Usage: python scripts/bench_design.py [--repeats N]
Targets (issues "designs that neither hang nor slow the start" and "faults, round 3"): every
accepted model designed and analysed in bounded time, the worst case at each limit (150
harmonics at the shortest period they allow, N = 301; the largest input delay, 100) within
30 s; every refused one refused in at most 1 s.
"""

import argparse
import io
import statistics
import sys
import tempfile
import time
from contextlib import redirect_stdout
from pathlib import Path

from controllers.riccati import MAX_HARMONICS, MAX_MODEL_ORDER

# (period N, harmonics H, controller): the NMSS design by default, and the minimal
# realization's at the limit (its observer has the plant's states too).
CASES = [
    (1000, 10, 0, "nmss"),
    (1000, 50, 0, "nmss"),
    (1000, 100, 0, "nmss"),
    (1000, 150, 0, "nmss"),
    (1000, 150, 0, "minimal"),
    (301, 150, 0, "nmss"),  # the limit: 150 harmonics at the shortest period they allow
    (301, 150, 0, "minimal"),
    (400, 150, 100, "nmss"),  # and the largest input delay
    (1000, 200, 0, "nmss"),
    (1000, 499, 0, "nmss"),
    (500, 200, 0, "nmss"),
]


def model_file(directory: Path, period: int, harmonics: int, delay: int = 0) -> Path:
    path = directory / f"n{period}-h{harmonics}-d{delay}.toml"
    path.write_text(
        "[plant]\n"
        'paper = "case-study-1"\n'
        "b_scale = 1e-3\n"
        f"input_delay = {delay}\n\n"
        "[internal_model]\n"
        f"period = {period}\n"
        f"harmonics = {list(range(1, harmonics + 1))}\n"
        "dc = true\n"
        'realization = "modal"\n'
    )
    return path


def design_once(path: Path, controller: str = "nmss") -> tuple[float, int, str]:
    """(wall time in s, exit code, the error or '') of `gantry-sim design PATH --controller`."""
    from gantry_sim.cli import main

    out, err = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    with redirect_stdout(out):
        stderr, sys.stderr = sys.stderr, err
        try:
            code = main(["design", str(path), "--controller", controller])
        finally:
            sys.stderr = stderr
    return time.perf_counter() - t0, code, err.getvalue().strip()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="repeats per case (default 3)")
    args = parser.parse_args()
    # Warm up: the imports and a first small design are not part of any case's figure.
    with tempfile.TemporaryDirectory() as tmp:
        design_once(model_file(Path(tmp), 200, 1))
        print(
            f"limit: {MAX_HARMONICS} harmonics with DC (observer order {MAX_MODEL_ORDER}); "
            f"{args.repeats} repeats, median (min to max)"
        )
        print(f"{'N':>5s} {'H':>4s} {'d':>4s} {'order':>5s} {'controller':10s} {'outcome':8s} time")
        for period, harmonics, delay, controller in CASES:
            path = model_file(Path(tmp), period, harmonics, delay)
            runs = [design_once(path, controller) for _ in range(args.repeats)]
            times = [t for t, _, _ in runs]
            code, message = runs[0][1], runs[0][2]
            outcome = "designed" if code == 0 else ("refused" if code == 2 else f"exit {code}")
            print(
                f"{period:5d} {harmonics:4d} {delay:4d} {2 * harmonics + 1:5d} {controller:10s} "
                f"{outcome:8s} "
                f"{statistics.median(times):.3f} s ({min(times):.3f} to {max(times):.3f})"
            )
            if code != 0:
                print(f"      {message}")


if __name__ == "__main__":
    main()
