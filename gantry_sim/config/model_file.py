"""Reading a controller-design model file (TOML) into the ``controllers`` objects.

Format (all tables and keys documented in the README)::

    [plant]                  # eq. (1)
    a = [-1.9, 1.15, -0.225]
    b = [1.0, -0.4, 0.03]
    dt = 1.0                 # seconds per sample
    input_delay = 0          # optional, extra samples
    # or, instead of a, b, dt: a printed model of the paper by name
    # paper = "case-study-1"
    # b_scale = 1e-3         # optional: b times this (case study 1's b is in mm per volt)

    [internal_model]         # D(q^-1)
    period = 200             # samples per cycle (needed with harmonics)
    harmonics = [1]
    dc = true
    frequencies = []         # optional, rad/sample
    realization = "companion"  # or "modal"

    [design]                 # scalars times identity matrices (optional; paper defaults)
    state_weight = 1.0
    input_weight = 1.0
    observer_state_weight = 1.0
    observer_input_weight = 0.1

The tables are declared once (:mod:`.shared`, shared with transfer-function scenarios) and read
with the configuration schema (:mod:`.schema`): no value is coerced, and every error names the
file, the key path and the rule.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from controllers import DiscretePlant, InternalModel, Weights

from .builtin import DESIGN_DIR, builtin_names, resolve
from .schema import Field, SchemaError, Table, read_document
from .shared import DESIGN, INTERNAL_MODEL, PLANT, internal_model_from, plant_from, weights_from

__all__ = [
    "BUILTIN_MODELS",
    "MODEL_FILE",
    "ModelFile",
    "ModelFileError",
    "load_model_file",
    "resolve_model",
]

BUILTIN_MODELS = builtin_names(DESIGN_DIR)

MODEL_FILE = Table(
    {
        "plant": Field(PLANT, required=True),
        "internal_model": Field(INTERNAL_MODEL, required=True),
        "design": Field(DESIGN, default={}),
    }
)


class ModelFileError(ValueError):
    """A model file is missing, unreadable, or breaks a rule; the message names file and key."""


@dataclass(frozen=True)
class ModelFile:
    path: Path
    plant: DiscretePlant
    internal_model: InternalModel
    weights: Weights


def resolve_model(name_or_path: str | Path) -> Path:
    """A built-in model's file by name (``case-study-2``), or the path as given."""
    return resolve(name_or_path, DESIGN_DIR, "model", ModelFileError)


def load_model_file(path: str | Path) -> ModelFile:
    """Parse and validate ``path`` (or a built-in model's name); errors name file, key, rule."""
    path = resolve_model(path)
    try:
        doc = MODEL_FILE.check(read_document(path, "model"), ())
        return ModelFile(
            path=path,
            plant=plant_from(doc["plant"]),
            internal_model=internal_model_from(doc["internal_model"]),
            weights=weights_from(doc["design"]),
        )
    except SchemaError as exc:
        raise ModelFileError(f"{path}: {exc}") from None
