"""The configuration reference, generated from the schema: every key a document accepts, with
its type, default and rule as the validator applies them, and its description.

:func:`keys` walks a :class:`~gantry_sim.config.schema.Table` and yields one :class:`Key` per
key path (``axes.x.controller``, ``switch[].at_s``, ``disturbance.x{kind=sine}.period_s``);
:func:`markdown` writes them as a table. The documentation site builds its configuration
reference with these at build time, so it cannot drift from what the files accept; the
descriptions live in :mod:`gantry_sim.config.descriptions`, one per key, and the test suite
refuses a key without one.
"""

from __future__ import annotations

import html
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

from .schema import (
    MISSING,
    Choice,
    Depends,
    Field,
    Items,
    Number,
    Options,
    Spec,
    String,
    Table,
    Tables,
    Tagged,
    Whole,
    show,
)

__all__ = ["Key", "keys", "markdown"]


@dataclass(frozen=True)
class Key:
    """One key of a document.

    Attributes
    ----------
    path : str
        Its key path: tables joined by ``.``, an array of tables as ``name[]``, a tagged
        table's variant as ``name{kind=step}``.
    kind : str
        What the value must be ("a number", "a table", ...).
    default : str
        Its default as written in TOML, ``required``, or ``""`` (optional, no default).
    rule : str
        The rule the value must follow beyond its type ("positive", "one of a, b").
    """

    path: str
    kind: str
    default: str
    rule: str


def _rule(spec: Spec) -> str:
    if isinstance(spec, Number):
        return spec.rule
    if isinstance(spec, Whole):
        return spec.rule
    if isinstance(spec, Choice):
        return "one of " + ", ".join(spec.options)
    if isinstance(spec, String):
        return spec.rule or (f"matches {spec.pattern}" if spec.pattern else "")
    if isinstance(spec, Items):
        inner = _rule(spec.item)
        size = f"{spec.min_items} to {spec.max_items} entries"
        return f"{size}; each {inner}" if inner else size
    if isinstance(spec, Options):
        return "any keys: numbers, true or false, strings, or lists of them"
    rule = getattr(spec, "rule", "")
    return rule if isinstance(rule, str) else ""


def _default(f: Field) -> str:
    if f.required:
        return "required"
    if f.default is MISSING:
        return ""
    if isinstance(f.spec, Table | Tagged) and f.default == {}:
        return ""
    default = list(f.default) if isinstance(f.default, tuple) else f.default
    return show(default, limit=80)


def keys(table: Table, prefix: str = "") -> Iterator[Key]:
    """Every key path of ``table``, in the schema's order, its sub-tables' keys after it.

    Sibling tables with the same schema (``axes.x``, ``axes.y``, ``axes.z``) are given once,
    as ``axes.{x,y,z}``.
    """
    done: set[str] = set()
    for name, f in table.fields.items():
        if name in done:
            continue
        same = [n for n, g in table.fields.items() if g == f] if _nested(f.spec) else [name]
        done.update(same)
        label = name if len(same) == 1 else "{" + ",".join(same) + "}"
        path = f"{prefix}.{label}" if prefix else label
        spec = f.spec
        if isinstance(spec, Depends):
            yield Key(path, "depends on " + spec.on, _default(f), "see the rule of " + spec.on)
            continue
        yield Key(path, spec.noun, _default(f), _rule(spec))
        yield from _inner(spec, path)


def _nested(spec: Spec) -> bool:
    return isinstance(spec, Table | Tables | Tagged)


def _inner(spec: Spec, path: str) -> Iterator[Key]:
    if isinstance(spec, Table):
        yield from keys(spec, path)
    elif isinstance(spec, Tables):
        yield from keys(spec.table, path + "[]")
    elif isinstance(spec, Tagged):
        for kind, variant in spec.variants.items():
            yield from keys(variant, f"{path}{{{spec.tag}={kind}}}")


def markdown(table: Table, descriptions: Mapping[str, str]) -> str:
    """The keys of ``table`` as a Markdown table: key, type, default, rule, description."""
    rows = [
        "| key | type | default | rule | description |",
        "| --- | --- | --- | --- | --- |",
    ]
    for key in keys(table):
        cells = (
            f"`{key.path}`",
            key.kind,
            f"`{key.default}`" if key.default else "",
            key.rule,
            descriptions.get(key.path, ""),
        )
        rows.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(rows) + "\n"


_CODE_WITH_PIPE = re.compile(r"`([^`]*\|[^`]*)`")


def _cell(text: str) -> str:
    """``text`` as a Markdown table cell: a pipe escaped, and a code span that holds one
    written as HTML, its pipe an entity (in a code span the escape would show)."""
    text = _CODE_WITH_PIPE.sub(
        lambda m: "<code>" + html.escape(m.group(1)).replace("|", "&#124;") + "</code>", text
    )
    return text.replace("|", "\\|")
