"""JSON output shared by the commands: pole lists and atomic file writes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["axis_stats", "pole_pairs", "rms_by_cycle", "write_json"]


def pole_pairs(poles) -> list[list[float]]:
    """Complex poles as [re, im] pairs, the JSON form every command uses."""
    return [[float(np.real(p)), float(np.imag(p))] for p in np.asarray(poles).ravel()]


def write_json(data: dict, path: Path) -> Path:
    """Write ``data`` to ``path`` through a temporary file, so a failure leaves no half file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    tmp.replace(path)
    return path


def rms_by_cycle(error, samples_per_cycle: int) -> np.ndarray:
    """RMS of ``error`` over each complete cycle of ``samples_per_cycle`` samples."""
    error = np.asarray(error, dtype=float)
    k = error.size // samples_per_cycle
    if not k:
        return np.array([])
    return np.sqrt(
        np.mean(error[: k * samples_per_cycle].reshape(k, samples_per_cycle) ** 2, axis=1)
    )


def axis_stats(series, samples_per_cycle: int | None) -> dict:
    """A run summary's figures for one axis: any series with ``error``, ``command`` and
    ``saturated`` arrays (a gantry axis or a transfer-function loop)."""
    e = np.asarray(series.error)
    if not e.size:
        return dict.fromkeys(
            ("rms_error", "max_abs_error", "max_abs_command", "saturated_fraction"), None
        ) | {"rms_error_by_cycle": []}
    by_cycle = rms_by_cycle(e, samples_per_cycle) if samples_per_cycle else np.array([])
    return {
        "rms_error": float(np.sqrt(np.mean(e**2))),
        "rms_error_by_cycle": by_cycle.tolist(),
        "max_abs_error": float(np.max(np.abs(e))),
        "max_abs_command": float(np.max(np.abs(series.command))),
        "saturated_fraction": float(np.mean(series.saturated)),
    }
