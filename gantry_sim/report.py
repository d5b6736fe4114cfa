"""JSON output shared by the commands: pole lists and atomic file writes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["pole_pairs", "write_json"]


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
