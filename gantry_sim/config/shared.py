"""The tables model files and transfer-function scenarios share, declared once: ``[plant]``
(eq. (1), or a printed model of the paper by name), ``[internal_model]`` and ``[design]``; what
they are read into (``controllers.DiscretePlant``, ``InternalModel``, ``Weights``); and the
paper's printed models (``gantry_sim/paper/data/<name>.toml``).

In model files the three tables are at the top level; in transfer-function scenarios
``[plant]`` is, and ``internal_model`` and ``design`` are keys of ``[controller]``.
"""

from __future__ import annotations

import functools

from controllers import REALIZATIONS, DiscretePlant, InternalModel, Weights
from controllers.errors import ControllersError

from .builtin import PAPER_DIR, builtin_names
from .schema import (
    Bool,
    Choice,
    Field,
    Items,
    Number,
    OneOf,
    SchemaError,
    Table,
    Whole,
    read_document,
)

__all__ = [
    "DESIGN",
    "INTERNAL_MODEL",
    "MAX_COEFFICIENTS",
    "MAX_INPUT_DELAY",
    "PAPER_MODELS",
    "PLANT",
    "internal_model_from",
    "plant_from",
    "printed_model",
    "weights_from",
]

PAPER_MODELS = builtin_names(PAPER_DIR)  # the paper's printed models: case-study-1, -2
MAX_COEFFICIENTS = 100  # per polynomial of eq. (1)
# Samples of input delay: each adds a state to the NMSS design, whose cost grows as the cube of
# the states (on this 2-core machine about 0.7 s at 100 samples, 6 s at 300, 30 s at 600).
MAX_INPUT_DELAY = 100

COEFFICIENTS = Items(Number(), min_items=1, max_items=MAX_COEFFICIENTS)
_A = Field(COEFFICIENTS)  # a1..an
_B = Field(COEFFICIENTS)  # b1..bm
_DT = Field(Number(minimum=0, exclusive=True))  # s per sample

PLANT = Table(
    {
        "a": _A,
        "b": _B,
        "dt": _DT,
        "input_delay": Field(Whole(minimum=0, maximum=MAX_INPUT_DELAY), default=0),
        "paper": Field(Choice(PAPER_MODELS)),  # a printed model of the paper, instead of a, b, dt
        "b_scale": Field(Number(nonzero=True), requires="paper"),  # b times this (units)
    },
    one_of=(OneOf((("paper",), ("a", "b", "dt")), required=True),),
)

INTERNAL_MODEL = Table(
    {
        "period": Field(Whole(minimum=2)),  # samples per cycle N
        "harmonics": Field(Items(Whole(minimum=1)), default=()),
        "dc": Field(Bool(), default=True),
        "frequencies": Field(Items(Number()), default=()),  # rad/sample, in (0, pi)
        "realization": Field(Choice(REALIZATIONS), default="companion"),
    }
)

# Scalars that multiply identity matrices; absent ones take controllers.Weights' defaults
# (the paper's). Q positive semidefinite, R positive definite.
DESIGN = Table(
    {
        "state_weight": Field(Number(minimum=0)),
        "input_weight": Field(Number(minimum=0, exclusive=True)),
        "observer_state_weight": Field(Number(minimum=0)),
        "observer_input_weight": Field(Number(minimum=0, exclusive=True)),
    }
)

# A printed model's data file: a [plant] table with a, b, dt (the same keys, the same rules).
_PRINTED = Table({"plant": Field(Table({"a": _A, "b": _B, "dt": _DT}), required=True)})


@functools.cache
def printed_model(name: str) -> tuple[tuple[float, ...], tuple[float, ...], float]:
    """``(a, b, dt)`` of the paper's printed model ``name`` (``case-study-1``: b in mm per V),
    as read from ``gantry_sim/paper/data/<name>.toml``."""
    if name not in PAPER_MODELS:
        raise ValueError(f"no printed model {name!r}; known: {', '.join(PAPER_MODELS)}")
    path = PAPER_DIR / f"{name}.toml"
    try:
        plant = _PRINTED.check(read_document(path, "printed model"), ())["plant"]
    except SchemaError as exc:
        raise SchemaError(f"the printed model {path} is broken: {exc}") from None
    return plant["a"], plant["b"], plant["dt"]


def _built(where: str, build):
    try:
        return build()
    except ControllersError as exc:
        raise SchemaError(f"{where}: {exc}", where) from None


def plant_from(body: dict, where: str = "plant") -> DiscretePlant:
    """The plant of a :data:`PLANT` table as read (``where`` is its key path). A printed
    model's b is scaled by ``b_scale`` as ``bi * b_scale``."""
    if "paper" in body:
        a, b, dt = printed_model(body["paper"])
        if "b_scale" in body:
            b = tuple(bi * body["b_scale"] for bi in b)
    else:
        a, b, dt = body["a"], body["b"], body["dt"]
    return _built(where, lambda: DiscretePlant(a=a, b=b, dt=dt, input_delay=body["input_delay"]))


def internal_model_from(body: dict, where: str = "internal_model") -> InternalModel:
    """The internal model of an :data:`INTERNAL_MODEL` table as read."""
    return _built(where, lambda: InternalModel(**body))


def weights_from(body: dict, where: str = "design") -> Weights:
    """The weights of a :data:`DESIGN` table as read."""
    return _built(where, lambda: Weights(**body))
