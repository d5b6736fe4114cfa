"""The identified models' files: ``DIR/<axis>/frf.csv`` and ``DIR/<axis>/model.json``.

The package ships the models of the current MJCF in ``gantry_sim/identification/identified``
(``gantry-sim identify --axis all --out DIR`` writes them again); the gantry's default
controllers are designed from them. Reading a model needs neither MuJoCo nor the fit.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from controllers import DiscretePlant

__all__ = ["IDENTIFIED_DIR", "load_identified", "save_identified", "shipped_orders"]

IDENTIFIED_DIR = Path(__file__).with_name("identified")


def _pairs(values) -> list[list[float]]:
    return [[float(np.real(v)), float(np.imag(v))] for v in np.asarray(values).ravel()]


def save_identified(ident, out_dir: Path) -> Path:
    """Write ``out_dir/frf.csv`` (frequency in Hz, magnitude in m/V, phase in degrees and
    each point's standard deviation in m/V) and ``out_dir/model.json``; returns the model
    file."""
    out_dir.mkdir(parents=True, exist_ok=True)
    frf = ident.frf
    lines = ["freq_hz,magnitude,phase_deg,std"]
    lines += [
        f"{f:.6g},{abs(r):.9g},{math.degrees(np.angle(r)):.6f},{s:.3g}"
        for f, r, s in zip(frf.freq_hz, frf.response, frf.std, strict=True)
    ]
    (out_dir / "frf.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    doc = {
        "axis": ident.axis,
        "continuous": {
            "zeros": _pairs(ident.model.zeros),
            "poles": _pairs(ident.model.poles),
            "gain": ident.model.gain,
        },
        "discrete": {
            "a": list(ident.plant.a),
            "b": list(ident.plant.b),
            "dt": ident.plant.dt,
            "input_delay": ident.plant.input_delay,
        },
        "provenance": ident.provenance,
    }
    path = out_dir / "model.json"
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    tmp.replace(path)
    return path


def load_identified(axis: str, directory: Path = IDENTIFIED_DIR) -> tuple[DiscretePlant, dict]:
    """The discrete plant of an identified axis and its model file's contents."""
    path = Path(directory) / axis / "model.json"
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        dd = doc["discrete"]
        plant = DiscretePlant(a=dd["a"], b=dd["b"], dt=dd["dt"], input_delay=dd["input_delay"])
    except FileNotFoundError as exc:
        raise FileNotFoundError(
            f"{path}: no identified model for axis {axis} (run gantry-sim identify)"
        ) from exc
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: not a valid identified model: {exc}") from exc
    return plant, doc


def shipped_orders(directory: Path = IDENTIFIED_DIR) -> dict[str, tuple[int, int]]:
    """Each axis's (poles, zeros) as its model file records them: the orders the shipped
    models were fitted at, for a re-identification that is to give models like them."""
    from ..rig.mjcf import AXES

    out = {}
    for axis in AXES:
        _, doc = load_identified(axis, directory)
        orders = doc["provenance"]["orders"]
        out[axis] = (int(orders["poles"]), int(orders["zeros"]))
    return out
