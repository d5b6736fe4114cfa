"""What one BLAS thread costs: the three axes' NMSS designs (and a 50-harmonic observer)
with the linear algebra pinned to one thread (controllers.threads, as shipped) against the
same designs with BLAS free to use every core, interleaved in one process, medians and
ranges over repeats.

Usage: python scripts/bench_threads.py [--repeats N]

Pinning is what makes a design the same bits whatever OPENBLAS_NUM_THREADS says; this
measures its price on the machine at hand (the matrices are small, so threads rarely help).
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import time

import controllers.threads as threads
from controllers import InternalModel, nmss_controller
from gantry_sim.design.kinds import axis_weights, default_internal_model, design_model
from gantry_sim.rig.mjcf import AXES


@contextlib.contextmanager
def _free(scipy: bool):
    yield


def _designs() -> None:
    for axis in AXES:
        plant = design_model(axis)
        nmss_controller(plant, default_internal_model(), weights=axis_weights(plant, axis))


def _large() -> None:
    plant = design_model("x")
    model = InternalModel(period=1000, harmonics=tuple(range(1, 51)), realization="modal")
    nmss_controller(plant, model, weights=axis_weights(plant, "x"))


def _time(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="interleaved repeats (default 7)")
    args = parser.parse_args()
    from threadpoolctl import threadpool_info

    pinned = threads._one_thread
    _designs()  # imports (scipy's OpenBLAS too) and first-call costs out of the way
    pools = ", ".join(f"{p['internal_api']} {p['num_threads']} threads" for p in threadpool_info())
    print(f"BLAS pools when free: {pools}")
    for label, fn in (("three axis designs", _designs), ("50-harmonic design", _large)):
        times: dict[str, list[float]] = {"one thread": [], "free": []}
        for _ in range(args.repeats):
            for mode in times:
                threads._one_thread = pinned if mode == "one thread" else _free
                try:
                    times[mode].append(_time(fn))
                finally:
                    threads._one_thread = pinned
        one, free = (statistics.median(times[m]) for m in ("one thread", "free"))
        ratios = [a / b for a, b in zip(times["one thread"], times["free"], strict=True)]
        print(
            f"{label:22s} one thread {one * 1e3:8.1f} ms, free {free * 1e3:8.1f} ms, "
            f"ratio {statistics.median(ratios):.3f} (range {min(ratios):.3f} to "
            f"{max(ratios):.3f}, {args.repeats} repeats)"
        )


if __name__ == "__main__":
    main()
