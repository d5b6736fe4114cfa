"""The catalogue of the built-in controller kinds and of the design models, importable without
designing anything (the command line's help, the configuration schema and the descriptions
of its keys read it): for each kind (:class:`ControllerKind`) its name, what it is, the
options it takes, which of them are whole numbers and which take one of a few names, its
default reference feedforward, whether a model file may use it and whether its step is a
compiled kernel. Everything that lists the kinds or their options is derived from these
records (:func:`options_text`, :func:`kinds_text`, :func:`models_text` for prose); the
builders are attached by name in :mod:`gantry_sim.design.kinds`, which checks at import that
every record has one and none is left over. Imports nothing beyond the standard library.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

__all__ = [
    "CATALOGUE",
    "COMPILED_KIND_NAMES",
    "DEFAULT_FEEDFORWARD",
    "DEFAULT_KIND",
    "DEFAULT_MODEL",
    "DESIGN_MODELS",
    "FEEDFORWARD_NAMES",
    "FEEDFORWARD_OPTION",
    "HARMONICS_OPTION",
    "KIND_NAMES",
    "MAX_BELT_HARMONICS",
    "MODELS",
    "MODEL_KIND_NAMES",
    "PERIOD_MODES",
    "ControllerKind",
    "controller_kind",
    "joined",
    "kinds_taking",
    "kinds_text",
    "models_text",
    "options_text",
    "quoted",
]

# The reference feedforward every built-in kind takes as the option ``feedforward``: the
# names of controllers.feedforward.FEEDFORWARD_KINDS, restated here so that the command
# line's parser need not import the controllers (gantry_sim.design.kinds checks at import
# that the two agree).
FEEDFORWARD_OPTION = "feedforward"
FEEDFORWARD_NAMES = ("none", "velocity", "zpetc")
HARMONICS_OPTION = "harmonics"  # the internal model's harmonics of the cycle, with DC
PERIOD_MODES = ("fixed", "belt")  # an NMSS's internal model: the task's period, or the belt's
# An NMSS following the belt is re-designed at each new period (0.08 s a design at 10 and 20
# harmonics, 1.2 s at 30, 10 s at 40, measured on this project's 2-core machine).
MAX_BELT_HARMONICS = 20


@dataclass(frozen=True)
class ControllerKind:
    """One built-in controller kind of a gantry axis.

    Attributes
    ----------
    name : what a scenario's ``controller`` and ``--controller AXIS=KIND`` say.
    summary : what it is, in a line.
    options : the options of its own a scenario's ``params`` may give, in the order prose
        lists them (the option ``feedforward``, :data:`FEEDFORWARD_OPTION`, which every kind
        takes, aside).
    whole : those of ``options`` that are whole numbers.
    choices : those of ``options`` that take one of a few names, with the names.
    default_feedforward : its reference feedforward when ``feedforward`` is not given, one
        of :data:`FEEDFORWARD_NAMES`.
    model : may a model file or a transfer-function scenario use it (a model of eq. (1) with
        its own internal model and weights)?
    compiled : is its step a compiled kernel (:mod:`controllers.kernel`), which
        ``gantry-sim export`` writes as C?
    builder : ``builder(axis, model, plant, limits, options)`` designs it (``options`` a
        dict it may consume); None in this catalogue, attached by
        :mod:`gantry_sim.design.kinds` (its ``KINDS``).
    """

    name: str
    summary: str
    options: tuple[str, ...] = ()
    whole: frozenset[str] = frozenset()
    choices: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    default_feedforward: str = "none"
    model: bool = False
    compiled: bool = True
    builder: Callable | None = None

    @property
    def accepted(self) -> set[str]:
        """Every option the kind takes: its own and :data:`FEEDFORWARD_OPTION`."""
        return {*self.options, FEEDFORWARD_OPTION}


_PID_OPTIONS = ("kp", "ki", "kd", "derivative_filter", "tracking_gain")
_HARMONICS = frozenset({HARMONICS_OPTION})

CATALOGUE: dict[str, ControllerKind] = {
    k.name: k
    for k in (
        ControllerKind(
            "nmss",
            "the NMSS disturbance-observer repetitive controller, exact realization",
            (HARMONICS_OPTION, "period"),
            _HARMONICS,
            {"period": PERIOD_MODES},
            model=True,
        ),
        ControllerKind(
            "nmss-paper",
            "the same NMSS controller, literal realization as printed",
            (HARMONICS_OPTION,),
            _HARMONICS,
            model=True,
        ),
        ControllerKind(
            "minimal",
            "the minimal-realization observer repetitive controller of the paper's sec. 5.1",
            (HARMONICS_OPTION,),
            _HARMONICS,
            model=True,
        ),
        ControllerKind(
            "pid", "PID with back-calculation anti-windup, crossover about 3 Hz", _PID_OPTIONS
        ),
        ControllerKind(
            "plugin-rc",
            "a plug-in repetitive controller around that PID: a period memory on the loop's "
            "reference through a ZPETC learning filter, with a low-pass Q",
            ("gain", "lead", "period", "cutoff_hz"),
            frozenset({"lead", "period"}),
        ),
        ControllerKind(
            "pid-ff",
            "that PID with reference feedforward",
            _PID_OPTIONS,
            default_feedforward="zpetc",
        ),
    )
}
DEFAULT_KIND = "nmss"  # an axis's controller when the scenario names none
KIND_NAMES: tuple[str, ...] = tuple(CATALOGUE)
# Kinds for a model of eq. (1) with its own internal model and weights (a model file, a
# transfer-function scenario): the paper's two designs, and the NMSS one's literal realization.
MODEL_KIND_NAMES: tuple[str, ...] = tuple(k.name for k in CATALOGUE.values() if k.model)
# Kinds whose step is a compiled kernel: those gantry-sim export writes as C.
COMPILED_KIND_NAMES: tuple[str, ...] = tuple(k.name for k in CATALOGUE.values() if k.compiled)
DEFAULT_FEEDFORWARD: dict[str, str] = {k.name: k.default_feedforward for k in CATALOGUE.values()}

# What an axis's controller is designed from, and what that is: the model identified on the
# simulated drives (the default) or the rig's published model.
DEFAULT_MODEL = "identified"
DESIGN_MODELS: dict[str, str] = {
    DEFAULT_MODEL: "the shipped model identified on the simulated drives",
    "reference": "the rig's published model",
}
MODELS: tuple[str, ...] = tuple(DESIGN_MODELS)


def controller_kind(name: str) -> ControllerKind:
    """The catalogue's record of built-in kind ``name``.

    Raises
    ------
    ValueError
        ``name`` is not a built-in kind.
    """
    if not isinstance(name, str) or name not in CATALOGUE:
        raise ValueError(f"controller kind {name!r} is unknown; known: {', '.join(KIND_NAMES)}")
    return CATALOGUE[name]


def kinds_taking(option: str) -> tuple[str, ...]:
    """The built-in kinds that take ``option`` of their own, in the catalogue's order."""
    return tuple(k.name for k in CATALOGUE.values() if option in k.options)


def quoted(names, quote: str = "`") -> list[str]:
    """Each of ``names`` between ``quote`` and its mirror (``'`"'`` closes with ``'"`'``)."""
    return [f"{quote}{n}{quote[::-1]}" for n in names]


def joined(items, last: str = "or") -> str:
    """``items`` as prose: ``a, b or c``."""
    items = list(items)
    return items[0] if len(items) == 1 else f"{', '.join(items[:-1])} {last} {items[-1]}"


def options_text(quote: str = "`") -> str:
    """The options of every built-in kind, for prose: each option (its names, for one that
    takes a few) in ``quote`` (``"`"`` for Markdown, ``""`` for plain text), followed by the
    kinds that take it, options the same kinds take together; then ``feedforward``, which
    every kind takes, with its names and defaults."""
    takers: dict[tuple[str, tuple[str, ...]], list[str]] = {}
    for k in CATALOGUE.values():
        for option in k.options:
            takers.setdefault((option, k.choices.get(option, ())), []).append(k.name)
    groups: dict[tuple[str, ...], list[str]] = {}
    for (option, names), kinds in takers.items():
        groups.setdefault(tuple(kinds), []).append(_option(option, names))
    parts = [
        f"{', '.join(quoted(options, quote))} ({', '.join(kinds)})"
        for kinds, options in groups.items()
    ]
    defaults = [
        f"{k.default_feedforward} for {k.name}"
        for k in CATALOGUE.values()
        if k.default_feedforward != "none"
    ]
    feedforward = quoted([_option(FEEDFORWARD_OPTION, FEEDFORWARD_NAMES)], quote)[0]
    parts.append(f"{feedforward} (every kind; default {', '.join(['none', *defaults])})")
    return "; ".join(parts)


def _option(option: str, names: tuple[str, ...]) -> str:
    """An option, with the names it takes when it takes one of a few: ``period = "a" | "b"``."""
    return f"{option} = {' | '.join(map(json.dumps, names))}" if names else option


def kinds_text(quote: str = "`", *, model: bool = False) -> str:
    """The built-in kinds (those a model may use when ``model``), each name in ``quote``, the
    default marked, for prose."""
    names = MODEL_KIND_NAMES if model else KIND_NAMES
    return ", ".join(
        f"{quoted([n], quote)[0]}{' (default)' if n == DEFAULT_KIND else ''}" for n in names
    )


def models_text(quote: str = "`") -> str:
    """The design models, each name in ``quote`` with what it is, the default marked, for
    prose."""
    return joined(
        f"{quoted([name], quote)[0]} ({'default, ' if name == DEFAULT_MODEL else ''}{what})"
        for name, what in DESIGN_MODELS.items()
    )
