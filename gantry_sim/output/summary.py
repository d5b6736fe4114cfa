"""Run summaries and JSON output shared by the commands: per-axis figures, pole lists,
atomic file writes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..rig.run import cycle_bounds, rms_by_cycle, rms_by_task_cycle
from .rundir import atomic_write_json

# steady_rms_error: the RMS error over the last STEADY_CYCLES complete cycles (all of them
# when the run has fewer)
STEADY_CYCLES = 5

__all__ = [
    "STEADY_CYCLES",
    "axis_figures",
    "axis_stats",
    "finite_or_none",
    "pole_pairs",
    "rms_by_cycle",
    "run_facts",
    "summary_digest",
    "write_json",
]


def pole_pairs(poles) -> list[list[float]]:
    """Complex poles as [re, im] pairs, the JSON form every command uses."""
    return [[float(np.real(p)), float(np.imag(p))] for p in np.asarray(poles).ravel()]


def write_json(data: dict, path: Path) -> Path:
    """Write ``data`` to ``path`` through a unique temporary file renamed into place, so a
    failure leaves no half file (:func:`gantry_sim.output.rundir.atomic_write_json`)."""
    return atomic_write_json(Path(path), data)


def axis_stats(series, samples_per_cycle: int | None, cycle_starts=None) -> dict:
    """A run summary's figures for one axis: any series with ``error``, ``command`` and
    ``saturated`` arrays (a gantry axis or a transfer-function loop); ``cycle_starts``: the
    task's cycles (sample indices), else every ``samples_per_cycle`` samples."""
    e = np.asarray(series.error)
    if not e.size:
        return axis_figures(e, 0.0, 0, samples_per_cycle, cycle_starts)
    with np.errstate(over="ignore", invalid="ignore"):
        peak_command = np.max(np.abs(series.command))
    return axis_figures(
        e, peak_command, int(np.sum(series.saturated)), samples_per_cycle, cycle_starts
    )


def steady_rms(error, bounds: list[tuple[int, int]]) -> float | None:
    """The RMS error over the last :data:`STEADY_CYCLES` complete cycles (``bounds``:
    (first sample, end) of each), or None without one."""
    if not bounds:
        return None
    last = bounds[-STEADY_CYCLES:]
    e = np.asarray(error)[last[0][0] : last[-1][1]]
    with np.errstate(over="ignore", invalid="ignore"):
        return finite_or_none(np.sqrt(np.mean(e**2)))


def axis_figures(
    error: np.ndarray,
    max_abs_command: float,
    saturated: int,
    samples_per_cycle: int | None,
    cycle_starts=None,
) -> dict:
    """The figures of :func:`axis_stats` from the whole tracking error, the largest absolute
    command and the number of saturated samples (what a streamed run keeps); the per-cycle
    ones over the task's cycles (``cycle_starts``, else every ``samples_per_cycle``)."""
    e = np.asarray(error)
    if not e.size:
        return dict.fromkeys(
            ("rms_error", "steady_rms_error", "max_abs_error", "max_abs_command"), None
        ) | {"rms_error_by_cycle": [], "saturated_fraction": None}
    if cycle_starts is not None:
        bounds = cycle_bounds(cycle_starts, e.size)
        by_cycle = rms_by_task_cycle(e, cycle_starts)
    elif samples_per_cycle:
        bounds = cycle_bounds(range(0, e.size + 1, samples_per_cycle), e.size)
        by_cycle = rms_by_cycle(e, samples_per_cycle)
    else:
        bounds, by_cycle = [], np.array([])
    with np.errstate(over="ignore", invalid="ignore"):
        return {
            "rms_error": finite_or_none(np.sqrt(np.mean(e**2))),
            "rms_error_by_cycle": [finite_or_none(x) for x in by_cycle],
            "steady_rms_error": steady_rms(e, bounds),
            "max_abs_error": finite_or_none(np.max(np.abs(e))),
            "max_abs_command": finite_or_none(max_abs_command),
            # the mean of 0s and 1s: their count (exact) over the samples
            "saturated_fraction": saturated / e.size,
        }


SUMMARY_FIGURE_KEYS = ("scenario", "controllers", "axes", "task", "sim_time_s")


def summary_figures(summary: dict) -> dict:
    """What a run's summary says of the run itself (its scenario, controllers, per-axis
    figures, the task's counts, the simulated time), not of its timings: what a screenshot of
    the run's recording was made from."""
    return {k: summary.get(k) for k in SUMMARY_FIGURE_KEYS}


def summary_digest(summary: dict) -> str:
    """A hash of :func:`summary_figures`, per-axis figures to 9 significant digits: a name
    for the run, not a test of equality across machines (a BLAS kernel moves the 9th digit)."""
    import hashlib
    import json

    def rounded(v):
        if isinstance(v, float):
            return float(f"{v:.9g}")
        if isinstance(v, dict):
            return {k: rounded(x) for k, x in v.items()}
        if isinstance(v, list):
            return [rounded(x) for x in v]
        return v

    text = json.dumps(rounded(summary_figures(summary)), sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def finite_or_none(x) -> float | None:
    """``x`` as a float, or None (JSON null) when it is not finite: a diverged run's figures."""
    x = float(x)
    return x if math.isfinite(x) else None


def run_facts(
    sim_s: float, *, seed: int, stopped: str | None, setup_s: float, loop_s: float, wall_s: float
) -> dict:
    """The summary's entries every run has: simulated time, the wall time split into set-up
    (designing controllers, compiling the model) and the loop, the real-time factor of the
    loop, the seed and whether the run completed."""
    return {
        "sim_time_s": sim_s,
        "wall_time_s": wall_s,
        "setup_s": setup_s,
        "loop_s": loop_s,
        "realtime_factor": sim_s / loop_s if loop_s > 0 else None,
        "seed": seed,
        "complete": stopped is None,
        "stopped": stopped,
    }
