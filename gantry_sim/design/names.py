"""The names of the controller kinds and design models, importable without designing anything
(the command line's help lists them), and how a kind names a plug-in: an import path
``package.module:factory`` or the name an installed package registers under the entry-point
group :data:`ENTRY_POINT_GROUP`."""

from __future__ import annotations

import re

__all__ = [
    "DEFAULT_MODEL",
    "ENTRY_POINT_GROUP",
    "IMPORT_PATH_FORM",
    "KIND_NAMES",
    "MODELS",
    "MODEL_KIND_NAMES",
    "is_import_path",
    "kind_rule",
    "plugin_names",
    "plugin_rule",
]

# Kinds any gantry axis can take (gantry_sim.design.kinds.KINDS builds them).
KIND_NAMES = ("nmss", "nmss-paper", "minimal", "pid", "plugin-rc", "pid-ff")
# Kinds for a model of eq. (1) with its own internal model and weights (a model file, a
# transfer-function scenario): the paper's two designs, and the NMSS one's literal realization.
MODEL_KIND_NAMES = ("nmss", "nmss-paper", "minimal")
# What an axis's controller is designed from: the model identified on the simulated drives
# (the default) or the rig's published model.
DEFAULT_MODEL = "identified"
MODELS = (DEFAULT_MODEL, "reference")

# Installed packages add controller kinds under this entry-point group: in their pyproject,
# [project.entry-points."gantry_sim.controllers"] lead-lag = "package.module:factory".
ENTRY_POINT_GROUP = "gantry_sim.controllers"
IMPORT_PATH_FORM = "package.module:factory"
_IDENTIFIER = r"[A-Za-z_][A-Za-z0-9_]*"
_IMPORT_PATH = re.compile(rf"{_IDENTIFIER}(\.{_IDENTIFIER})*:{_IDENTIFIER}(\.{_IDENTIFIER})*")


def is_import_path(kind: str) -> bool:
    """Whether ``kind`` has the form ``package.module:factory`` (a dotted module, a colon, a
    dotted attribute)."""
    return isinstance(kind, str) and _IMPORT_PATH.fullmatch(kind) is not None


def plugin_names() -> tuple[str, ...]:
    """The controller kinds installed packages register under :data:`ENTRY_POINT_GROUP`
    (read from the distributions on ``sys.path`` at each call), built-in names excluded."""
    from importlib.metadata import entry_points

    names = {ep.name for ep in entry_points(group=ENTRY_POINT_GROUP)}
    return tuple(sorted(names - set(KIND_NAMES)))


def plugin_rule() -> str:
    """What else than a built-in a gantry controller kind may be, for messages."""
    installed = plugin_names()
    return (
        f"or a plug-in: an import path {IMPORT_PATH_FORM}, or a kind an installed package "
        f"registers under the entry-point group {ENTRY_POINT_GROUP} "
        f"({', '.join(installed) if installed else 'none installed'})"
    )


def kind_rule(builtin: tuple[str, ...] = KIND_NAMES) -> str:
    """What a gantry controller kind may be, for messages."""
    return f"one of {', '.join(builtin)}, {plugin_rule()}"
