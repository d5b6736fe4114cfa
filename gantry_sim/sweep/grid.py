"""A sweep's grid: the ``[grid]`` table (scenario key paths, each a list of values), the
key paths a grid key sets (``axes.*.controller``: every axis's) and setting them on a
scenario document.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

from ..config.scenario import GANTRY_SCENARIO
from ..config.schema import SchemaError, Spec, Table, Tables, key_path, show

__all__ = ["RESERVED_KEYS", "Grid", "key_paths", "set_key"]


@dataclass(frozen=True)
class Grid(Spec):
    """``[grid]``: at least one key (a scenario key path), each a non-empty list of values
    (checked against the scenario's schema later, value by value)."""

    noun = "a table"

    def check(self, value, path):
        where = key_path(path)
        if not isinstance(value, dict):
            raise SchemaError(f"{where} must be a table; got {show(value)}", where)
        if not value:
            raise SchemaError(
                f"{where} must hold at least one scenario key path (an empty grid has no cases; "
                "leave [grid] out for one grid point, the scenario as it is)",
                where,
            )
        out = {}
        for key, values in value.items():
            k = key_path((*path, key))
            if not isinstance(values, list):
                raise SchemaError(
                    f"{k} must be a list of the values to sweep; got {show(values)}", k
                )
            if not values:
                raise SchemaError(f"{k} must hold at least one value (an empty grid)", k)
            out[key] = tuple(values)
        return out


# The scenario keys a grid may not sweep, each with the reason
RESERVED_KEYS = {
    "scenario.seed": "each case has its own seed (from the sweep's seed)",
    "scenario.plant": "a sweep runs gantry scenarios",
}


def _key_parts(key: str) -> tuple[str | int, ...]:
    parts = key.split(".")
    if any(not p for p in parts):
        raise ValueError("must be a dotted scenario key path (no empty parts)")
    return tuple(int(p) if p.isdigit() else p for p in parts)


def key_paths(key: str) -> list[tuple]:
    """The scenario key paths a grid key sets: itself, or with ``*`` every key of the table
    there (``axes.*.controller``: the controller of every axis, in step)."""
    out: list[tuple] = [()]
    specs: list = [GANTRY_SCENARIO]
    for part in _key_parts(key):
        if part != "*":
            out = [(*o, part) for o in out]
            specs = [_child(s, part) for s in specs]
            continue
        grown, grown_specs = [], []
        for o, spec in zip(out, specs, strict=True):
            if not isinstance(spec, Table):
                where = ".".join(map(str, o)) or "the scenario"
                raise ValueError(
                    f"uses *, which stands for every key of a table, but {where} is not a table "
                    "of the scenario"
                )
            for name, f in spec.fields.items():
                grown.append((*o, name))
                grown_specs.append(f.spec)
        out, specs = grown, grown_specs
    return out


def _child(spec, part):
    if isinstance(spec, Table) and isinstance(part, str) and part in spec.fields:
        return spec.fields[part].spec
    if isinstance(spec, Tables) and isinstance(part, int):
        return spec.table
    return None


def set_key(document: dict, parts: tuple, value) -> None:
    """Set the key path ``parts`` of a TOML ``document`` to ``value``, creating tables on the
    way; a whole-number part indexes an array of tables (``switch.0.at_s``), which must be
    there: the scenario's ``[[switch]]`` entry 0. Raises ValueError saying what is missing."""
    node = document
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        here = ".".join(map(str, parts[:i]))
        there = ".".join(map(str, parts[: i + 1]))
        if isinstance(node, list):
            if not isinstance(part, int):
                raise ValueError(
                    f"{here} is an array ({_array(here, node)}): its entries are numbered "
                    f"({here}.0, ...), not named {part!r}"
                )
            if not 0 <= part < len(node):
                raise ValueError(
                    f"the scenario has no {_array(here, node)} entry {part} "
                    f"({_entries(here, node)})"
                )
        elif isinstance(node, dict):
            if isinstance(part, int):
                raise ValueError(
                    f"{here} is a table, not an array of tables: {part} cannot index it"
                )
        else:
            raise ValueError(f"{here} is a value ({show(node)}), not a table")
        if last:
            node[part] = copy.deepcopy(value)
            return
        if isinstance(node, dict) and part not in node:
            if isinstance(parts[i + 1], int):
                raise ValueError(
                    f"the scenario has no [[{there}]] entry {parts[i + 1]} (it has no "
                    f"[[{there}]] at all): add the entries to the scenario to sweep them"
                )
            node[part] = {}
        node = node[part]


def _array(name: str, items: list) -> str:
    tables = not items or all(isinstance(x, dict) for x in items)
    return f"[[{name}]]" if tables else f"{name}"


def _entries(name: str, items: list) -> str:
    if not items:
        return f"it has no {_array(name, items)} entries"
    n = len(items)
    return f"it has {n}: entr{'y' if n == 1 else 'ies'} 0" + (f" to {n - 1}" if n > 1 else "")
