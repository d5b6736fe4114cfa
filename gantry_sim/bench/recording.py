"""The recording's benchmark: a pick-and-place run with its rerun recording against without."""

from __future__ import annotations

import time

import numpy as np

from ..design.names import DEFAULT_MODEL

__all__ = ["bench_recording"]


def bench_recording(*, duration: float = 60.0, repeats: int = 5) -> dict:
    """Wall time of a pick-and-place run with its rerun recording against without.

    Each repeat times a run, then the writing of its recording as ``gantry-sim run --rrd``
    writes it (every series, the 3D scene, the per-cycle views, the design documents with
    their margins, the run summary; flush, read-back check); the ratio (run + recording) /
    run is taken within each repeat, so that the machine's run-to-run noise enters it less,
    and reported as its median with its spread (min, max) over the repeats. The first
    repeat computes the designs' margins (``margins_s``); later ones reuse them, as the
    documents of a run's switches and belt updates reuse a design's.

    Parameters
    ----------
    duration : float
        Simulated time of each run, s.
    repeats : int
        Repeats of the run and its recording.

    Returns
    -------
    dict
        ``run_s`` and ``recording_write_s`` (medians, s), ``recording_overhead_ratio`` with
        its ``_min`` and ``_max``, ``margins_s`` and ``recording_bytes``.
    """
    import tempfile
    from pathlib import Path

    from ..design.kinds import default_controllers
    from ..output.recording import describe_controller, write_recording
    from ..rig.mjcf import drive_range
    from ..rig.physics import GantryPhysics
    from ..rig.run import run_gantry

    physics = GantryPhysics()
    controllers = default_controllers()

    def describe(axis, kind):
        return describe_controller(controllers[axis], kind=kind, model=DEFAULT_MODEL)

    t0 = time.perf_counter()
    for a in controllers:  # the margins, once per design (cached by the documents)
        describe(a, "nmss")
    margins_s = time.perf_counter() - t0
    ratios, runs, writes = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.rrd"
        for _ in range(repeats):
            for c in controllers.values():
                c.reset()
            t0 = time.perf_counter()
            run = run_gantry(controllers, duration=duration, physics=physics)
            t1 = time.perf_counter()
            write_recording(
                run,
                path,
                drive_limits=drive_range("x"),
                kinds=dict.fromkeys(controllers, "nmss"),
                describe=describe,
            )
            t2 = time.perf_counter()
            runs.append(t1 - t0)
            writes.append(t2 - t1)
            ratios.append((t2 - t0) / (t1 - t0))
        size = path.stat().st_size
    return {
        "run_s": float(np.median(runs)),
        "recording_write_s": float(np.median(writes)),
        "recording_overhead_ratio": float(np.median(ratios)),
        "recording_overhead_min": float(np.min(ratios)),
        "recording_overhead_max": float(np.max(ratios)),
        "repeats": repeats,
        "margins_s": margins_s,
        "recording_bytes": size,
    }
