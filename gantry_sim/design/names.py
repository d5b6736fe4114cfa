"""How a controller kind names a plug-in, and whether a kind is a built-in one, a plug-in's
import path or an installed plug-in's name, importable without designing or importing anything
(the command line's parser and the configuration's schema read it). A plug-in is an import
path ``package.module:factory`` or the name an installed package registers under the
entry-point group :data:`ENTRY_POINT_GROUP`. The built-in kinds and the design models are the
catalogue's (:mod:`gantry_sim.design.catalogue`; their names are importable from here too).
"""

from __future__ import annotations

import re

from .catalogue import CATALOGUE, DEFAULT_MODEL, KIND_NAMES, MODEL_KIND_NAMES, MODELS

__all__ = [
    "DEFAULT_MODEL",
    "ENTRY_POINT_GROUP",
    "IMPORT_PATH_FORM",
    "KIND_NAMES",
    "MODELS",
    "MODEL_KIND_NAMES",
    "PluginError",
    "check_kind",
    "is_builtin",
    "is_import_path",
    "plugin_names",
    "plugin_rule",
    "registered",
    "shadowed_plugin",
    "unknown_kind",
]

# Installed packages add controller kinds under this entry-point group: in their pyproject,
# [project.entry-points."gantry_sim.controllers"] lead-lag = "package.module:factory".
ENTRY_POINT_GROUP = "gantry_sim.controllers"
IMPORT_PATH_FORM = "package.module:factory"
_IDENTIFIER = r"[A-Za-z_][A-Za-z0-9_]*"
_IMPORT_PATH = re.compile(rf"{_IDENTIFIER}(\.{_IDENTIFIER})*:{_IDENTIFIER}(\.{_IDENTIFIER})*")


class PluginError(ValueError):
    """A plug-in controller kind cannot be found, imported or built, or what its factory
    returned is not a controller; the message names the kind and what is wrong."""


def is_import_path(kind: str) -> bool:
    """Whether ``kind`` has the form ``package.module:factory`` (a dotted module, a colon, a
    dotted attribute)."""
    return isinstance(kind, str) and _IMPORT_PATH.fullmatch(kind) is not None


def is_builtin(kind: str) -> bool:
    """Whether ``kind`` is one of the catalogue's built-in kinds (else it names a plug-in)."""
    return kind in CATALOGUE


def registered(name: str) -> list:
    """The entry points of :data:`ENTRY_POINT_GROUP` named ``name`` (read from the
    distributions on ``sys.path`` at each call; none, one, or more when several packages
    register the name)."""
    from importlib.metadata import entry_points

    return list(entry_points(group=ENTRY_POINT_GROUP, name=name))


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


def unknown_kind(kind: str) -> str:
    """The message for a controller kind that is neither built in nor a plug-in."""
    return f"unknown kind {kind!r}; known: {', '.join(KIND_NAMES)}, {plugin_rule()}"


def check_kind(kind: str) -> str:
    """``kind`` if it is a built-in kind, has the form of an import path, or is the name of
    an installed plug-in (:data:`ENTRY_POINT_GROUP`). Imports nothing
    (:func:`gantry_sim.design.plugins.resolve_factory` does).

    Raises
    ------
    PluginError
        ``kind`` is not a string, or none of these; the message says what a kind may be.
    """
    if not isinstance(kind, str):
        raise PluginError(f"a controller kind must be a string; got {kind!r}")
    if is_builtin(kind) or is_import_path(kind) or registered(kind):
        return kind
    raise PluginError(unknown_kind(kind))


def shadowed_plugin(kind: str) -> str | None:
    """For a built-in ``kind`` that an installed package also registers under
    :data:`ENTRY_POINT_GROUP`: a note saying the built-in is used and naming the entry point
    (whose plug-in its import path reaches); else None."""
    if not is_builtin(kind):
        return None
    values = sorted({ep.value for ep in registered(kind)})
    if not values:
        return None
    return (
        f"an installed package registers controller kind {kind!r} under {ENTRY_POINT_GROUP} "
        f"({', '.join(values)}): the built-in {kind!r} is used; give the plug-in's import path "
        "to use it"
    )
