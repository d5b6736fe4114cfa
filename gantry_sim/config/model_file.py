"""Reading a controller-design model file (TOML) into the ``controllers`` objects.

Format (all tables and keys documented in the README)::

    [plant]                  # eq. (1)
    a = [-1.9, 1.15, -0.225]
    b = [1.0, -0.4, 0.03]
    dt = 1.0                 # seconds per sample
    input_delay = 0          # optional, extra samples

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
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from controllers import DiscretePlant, InternalModel, Weights
from controllers.errors import ControllersError

from .builtin import DESIGN_DIR, builtin_names, resolve

__all__ = ["BUILTIN_MODELS", "ModelFile", "ModelFileError", "load_model_file", "resolve_model"]

BUILTIN_MODELS = builtin_names(DESIGN_DIR)

_SCHEMA = {
    "plant": ({"a", "b", "dt"}, {"input_delay"}),
    "internal_model": (set(), {"period", "harmonics", "dc", "frequencies", "realization"}),
    "design": (
        set(),
        {"state_weight", "input_weight", "observer_state_weight", "observer_input_weight"},
    ),
}
_REQUIRED_TABLES = ("plant", "internal_model")


class ModelFileError(ValueError):
    """A model file is missing, unreadable, or breaks a rule; the message names file and key."""


@dataclass(frozen=True)
class ModelFile:
    path: Path
    plant: DiscretePlant
    internal_model: InternalModel
    weights: Weights


def _number(path: Path, key: str, value, *, allow_int_only: bool = False):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        kind = "a whole number" if allow_int_only else "a number"
        raise ModelFileError(f"{path}: {key} must be {kind}; got {value!r}")
    return value


def _number_list(path: Path, key: str, value) -> list[float]:
    if not isinstance(value, list):
        raise ModelFileError(f"{path}: {key} must be a list of numbers; got {value!r}")
    return [float(_number(path, f"{key}[{i}]", v)) for i, v in enumerate(value)]


def resolve_model(name_or_path: str | Path) -> Path:
    """A built-in model's file by name (``case-study-2``), or the path as given."""
    return resolve(name_or_path, DESIGN_DIR, "model", ModelFileError)


def load_model_file(path: str | Path) -> ModelFile:
    """Parse and validate ``path`` (or a built-in model's name); errors name file, key, rule."""
    path = resolve_model(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise ModelFileError(f"{path}: no such model file") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"{path}: cannot be read: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ModelFileError(f"{path}: not valid TOML: {exc}") from exc
    for table in data:
        if table not in _SCHEMA:
            raise ModelFileError(
                f"{path}: unknown table [{table}]; known tables: {', '.join(_SCHEMA)}"
            )
    for table in _REQUIRED_TABLES:
        if table not in data:
            raise ModelFileError(f"{path}: missing table [{table}]")
    for table, (required, optional) in _SCHEMA.items():
        body = data.get(table, {})
        if not isinstance(body, dict):
            raise ModelFileError(f"{path}: {table} must be a table")
        for key in body:
            if key not in required | optional:
                known = ", ".join(sorted(required | optional))
                raise ModelFileError(f"{path}: unknown key {table}.{key}; known keys: {known}")
        for key in sorted(required):
            if key not in body:
                raise ModelFileError(f"{path}: missing key {table}.{key}")
    pt, im, ds = data["plant"], data["internal_model"], data.get("design", {})
    try:
        plant = DiscretePlant(
            a=_number_list(path, "plant.a", pt["a"]),
            b=_number_list(path, "plant.b", pt["b"]),
            dt=_number(path, "plant.dt", pt["dt"]),
            input_delay=_number(
                path, "plant.input_delay", pt.get("input_delay", 0), allow_int_only=True
            ),
        )
        harmonics = im.get("harmonics", [])
        if not isinstance(harmonics, list):
            raise ModelFileError(
                f"{path}: internal_model.harmonics must be a list; got {harmonics!r}"
            )
        dc = im.get("dc", True)
        if not isinstance(dc, bool):
            raise ModelFileError(f"{path}: internal_model.dc must be true or false; got {dc!r}")
        period = im.get("period")
        if period is not None:
            _number(path, "internal_model.period", period, allow_int_only=True)
        model = InternalModel(
            period=period,
            harmonics=tuple(_number(path, "internal_model.harmonics", h) for h in harmonics),
            dc=dc,
            frequencies=tuple(
                _number_list(path, "internal_model.frequencies", im.get("frequencies", []))
            ),
            realization=im.get("realization", "companion"),
        )
        weights = Weights(**{k: _number(path, f"design.{k}", v) for k, v in ds.items()})
    except ControllersError as exc:
        raise ModelFileError(f"{path}: {exc}") from exc
    return ModelFile(path=path, plant=plant, internal_model=model, weights=weights)
