"""Run summaries and JSON output shared by the commands: per-axis figures, pole lists,
atomic file writes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..rig.run import rms_by_cycle
from .rundir import atomic_write_json

__all__ = [
    "axis_figures",
    "axis_stats",
    "finite_or_none",
    "pole_pairs",
    "rms_by_cycle",
    "run_facts",
    "write_json",
]


def pole_pairs(poles) -> list[list[float]]:
    """Complex poles as [re, im] pairs, the JSON form every command uses."""
    return [[float(np.real(p)), float(np.imag(p))] for p in np.asarray(poles).ravel()]


def write_json(data: dict, path: Path) -> Path:
    """Write ``data`` to ``path`` through a unique temporary file renamed into place, so a
    failure leaves no half file (:func:`gantry_sim.output.rundir.atomic_write_json`)."""
    return atomic_write_json(Path(path), data)


def axis_stats(series, samples_per_cycle: int | None) -> dict:
    """A run summary's figures for one axis: any series with ``error``, ``command`` and
    ``saturated`` arrays (a gantry axis or a transfer-function loop)."""
    e = np.asarray(series.error)
    if not e.size:
        return axis_figures(e, 0.0, 0, samples_per_cycle)
    with np.errstate(over="ignore", invalid="ignore"):
        peak_command = np.max(np.abs(series.command))
    return axis_figures(e, peak_command, int(np.sum(series.saturated)), samples_per_cycle)


def axis_figures(
    error: np.ndarray, max_abs_command: float, saturated: int, samples_per_cycle: int | None
) -> dict:
    """The figures of :func:`axis_stats` from the whole tracking error, the largest absolute
    command and the number of saturated samples (what a streamed run keeps)."""
    e = np.asarray(error)
    if not e.size:
        return dict.fromkeys(
            ("rms_error", "max_abs_error", "max_abs_command", "saturated_fraction"), None
        ) | {"rms_error_by_cycle": []}
    by_cycle = rms_by_cycle(e, samples_per_cycle) if samples_per_cycle else np.array([])
    with np.errstate(over="ignore", invalid="ignore"):
        return {
            "rms_error": finite_or_none(np.sqrt(np.mean(e**2))),
            "rms_error_by_cycle": [finite_or_none(x) for x in by_cycle],
            "max_abs_error": finite_or_none(np.max(np.abs(e))),
            "max_abs_command": finite_or_none(max_abs_command),
            # the mean of 0s and 1s: their count (exact) over the samples
            "saturated_fraction": saturated / e.size,
        }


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
