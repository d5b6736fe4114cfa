"""One schema for the configuration files: a declarative description of their tables and keys,
one validator that walks a parsed TOML document against it, and the reading of the file.

A schema is built from specs: :class:`Number` (a finite number; an integer is read as a float),
:class:`Whole` (an integer, never a float), :class:`Bool`, :class:`Choice` (a string from a
set), :class:`String`, :class:`Items` (a list of one spec), :class:`Table` (named
:class:`Field` s, each required or optional with a default), :class:`Tables` (an array of
tables), :class:`Tagged` (a table whose ``kind`` key chooses its keys) and :class:`Depends` (a
value whose spec depends on a sibling key read before it). :meth:`Spec.check` returns the value
read (tuples for lists, dicts for tables) or raises :class:`SchemaError` naming the key path
(``controller.internal_model.harmonics[1]``, ``switch[0].at_s``) and the rule. Nothing is ever
coerced: a string where a number or a list belongs, a scalar where a table belongs, a float
where an integer belongs, a boolean where a number belongs are refused; an integer where a
number belongs is read as that number.
"""

from __future__ import annotations

import datetime
import json
import math
import os
import re
import stat
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "MAX_FILE_BYTES",
    "MISSING",
    "Bool",
    "Choice",
    "Depends",
    "Field",
    "Items",
    "Number",
    "OneOf",
    "SchemaError",
    "Spec",
    "String",
    "Table",
    "Tables",
    "Tagged",
    "Whole",
    "key_path",
    "one_kind",
    "read_document",
    "show",
]

MAX_FILE_BYTES = 1 << 20  # 1 MB: a configuration file is a few kB
INT64 = (-(1 << 63), (1 << 63) - 1)  # TOML's integers


class _Missing:
    def __repr__(self) -> str:
        return "MISSING"


MISSING = _Missing()  # a field without a default


class SchemaError(ValueError):
    """A document (or its file) breaks a rule; the message names the key path and the rule.

    The loaders prefix the file's path: ``path/to/file.toml: axes.x.harmonics must be a whole
    number; got 2.7``."""

    def __init__(self, message: str, key: str = "") -> None:
        super().__init__(message)
        self.key = key


# ---------------------------------------------------------------------------------------------
# Key paths and values as the messages show them


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def key_path(path: tuple) -> str:
    """``("switch", 0, "at_s")`` -> ``switch[0].at_s``; keys that are not bare are quoted."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
            continue
        name = part if _BARE_KEY.fullmatch(part) else _quote(part[:40])
        out += ("." if out else "") + name
    return out


def _quote(text: str) -> str:
    text = text.encode("utf-8", "backslashreplace").decode("utf-8")  # lone surrogates
    return json.dumps(text, ensure_ascii=False)


def show(value, limit: int = 60) -> str:
    """``value`` written as in TOML (``true``, ``"12"``, ``[1, 2]``, ``{x = 1}``), shortened."""
    text = _toml(value, 3)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _toml(value, depth: int) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        digits = str(value)
        return digits if len(digits) <= 24 else f"{digits[:8]}...({len(digits)} digits)"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _quote(value[:80])
    if depth <= 0:
        return "[...]" if isinstance(value, list) else "{...}" if isinstance(value, dict) else "..."
    if isinstance(value, list):
        items = [_toml(v, depth - 1) for v in value[:6]]
        return "[" + ", ".join(items + (["..."] if len(value) > 6 else [])) + "]"
    if isinstance(value, dict):
        items = [f"{key_path((k,))} = {_toml(v, depth - 1)}" for k, v in list(value.items())[:4]]
        return "{" + ", ".join(items + (["..."] if len(value) > 4 else [])) + "}"
    if isinstance(value, (datetime.date, datetime.time)):
        return value.isoformat()
    return type(value).__name__


def _fail(path: tuple, rule: str, value=MISSING):
    key = key_path(path)
    got = "" if value is MISSING else f"; got {show(value)}"
    raise SchemaError(f"{key} {rule}{got}", key)


# ---------------------------------------------------------------------------------------------
# Specs


class Spec:
    """What a value must be. ``noun`` names it in messages ("a number")."""

    noun = "a value"

    def check(self, value, path: tuple):
        raise NotImplementedError


def _bounds_rule(low, low_open: bool, high, *, whole: bool) -> str:
    parts = []
    if low is not None:
        if (low == 0 and low_open) or (whole and low == 1 and not low_open):
            parts.append("positive")
        else:
            parts.append(f"{'>' if low_open else '>='} {low}")
    if high is not None:
        parts.append(f"at most {high}")
    return " and ".join(parts)


@dataclass(frozen=True)
class Number(Spec):
    """A finite number, read as a float (an integer is fine; a boolean or a string is not).
    ``minimum`` (``exclusive`` makes it a strict bound) and ``maximum`` bound it;
    ``nonzero`` refuses 0."""

    minimum: float | None = None
    maximum: float | None = None
    exclusive: bool = False
    nonzero: bool = False
    noun = "a number"

    @property
    def rule(self) -> str:
        rule = _bounds_rule(self.minimum, self.exclusive, self.maximum, whole=False)
        return " and ".join(r for r in (rule, "non-zero" if self.nonzero else "") if r)

    def check(self, value, path):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            _fail(path, "must be a number", value)
        try:
            number = float(value)
        except OverflowError:
            number = math.inf
        if not math.isfinite(number):
            _fail(path, "must be a finite number", value)
        lo, hi = self.minimum, self.maximum
        if (
            (lo is not None and (number < lo or (self.exclusive and number == lo)))
            or (hi is not None and number > hi)
            or (self.nonzero and number == 0)
        ):
            _fail(path, f"must be {self.rule}", value)
        return number


@dataclass(frozen=True)
class Whole(Spec):
    """An integer (a float, even 200.0, is refused), within ``minimum`` and ``maximum``
    (by default TOML's 64-bit range)."""

    minimum: int = INT64[0]
    maximum: int = INT64[1]
    noun = "a whole number"

    @property
    def rule(self) -> str:
        low = None if self.minimum == INT64[0] else self.minimum
        high = None if self.maximum == INT64[1] else self.maximum
        return _bounds_rule(low, False, high, whole=True)

    def check(self, value, path):
        if isinstance(value, bool) or not isinstance(value, int):
            _fail(path, "must be a whole number", value)
        low, high = self.minimum, self.maximum
        if (value < low and low != INT64[0]) or (value > high and high != INT64[1]):
            _fail(path, f"must be {self.rule}", value)
        if not INT64[0] <= value <= INT64[1]:
            _fail(path, f"must be a 64-bit integer (at most {INT64[1]} in size)", value)
        return value


@dataclass(frozen=True)
class Bool(Spec):
    noun = "true or false"

    def check(self, value, path):
        if not isinstance(value, bool):
            _fail(path, "must be true or false", value)
        return value


@dataclass(frozen=True)
class Choice(Spec):
    """One of ``options`` (strings)."""

    options: tuple[str, ...]
    noun = "a name"

    def check(self, value, path):
        if not isinstance(value, str) or value not in self.options:
            _fail(path, f"must be one of {', '.join(self.options)}", value)
        return value


@dataclass(frozen=True)
class String(Spec):
    """A string; with ``pattern``, one that matches it in full (``rule`` says what it is)."""

    pattern: str | None = None
    rule: str = ""
    noun = "a string"

    def check(self, value, path):
        if not isinstance(value, str):
            _fail(path, "must be a string", value)
        if self.pattern is not None and not re.fullmatch(self.pattern, value):
            _fail(path, f"must be {self.rule or 'a string matching ' + self.pattern}", value)
        return value


@dataclass(frozen=True)
class Items(Spec):
    """A list of values of ``item``, read as a tuple, of ``min_items`` to ``max_items``."""

    item: Spec
    min_items: int = 0
    max_items: int = 1000

    @property
    def noun(self) -> str:
        plural = {"a number": "numbers", "a whole number": "whole numbers"}
        return f"a list of {plural.get(self.item.noun, 'values')}"

    def check(self, value, path):
        if not isinstance(value, list):
            _fail(path, f"must be {self.noun}", value)
        if len(value) < self.min_items:
            _fail(
                path,
                f"must hold at least {self.min_items} entr{'y' if self.min_items == 1 else 'ies'}",
                value,
            )
        if len(value) > self.max_items:
            _fail(path, f"must hold at most {self.max_items} entries; got {len(value)}")
        return tuple(self.item.check(v, (*path, i)) for i, v in enumerate(value))


@dataclass(frozen=True)
class Scalar(Spec):
    """A TOML scalar: a finite number, a whole number, true or false, or a string (as is)."""

    noun = "a number, true or false, or a string"

    def check(self, value, path):
        if isinstance(value, (bool, str, int)):
            return Whole().check(value, path) if type(value) is int else value
        if isinstance(value, float):
            return Number().check(value, path)
        _fail(path, f"must be {self.noun}", value)


@dataclass(frozen=True)
class Options(Spec):
    """A table of options whose names its user owns (a plug-in's ``params``): any keys, each a
    :class:`Scalar` or a list of them, read as is (lists as tuples)."""

    max_items: int = 1000
    noun = "a table"

    def check(self, value, path):
        if not isinstance(value, dict):
            _fail(path, "must be a table", value)
        if len(value) > self.max_items:
            _fail(path, f"must hold at most {self.max_items} keys; got {len(value)}")
        out = {}
        for key, v in value.items():
            if isinstance(v, list):
                out[key] = Items(Scalar(), max_items=self.max_items).check(v, (*path, key))
            elif isinstance(v, dict):
                _fail((*path, key), "must be a number, true or false, a string or a list", v)
            else:
                out[key] = Scalar().check(v, (*path, key))
        return out


@dataclass(frozen=True)
class Field:
    """A key of a table: its spec, whether it must be given, its default when it is not
    (a table's default is read through its spec, so its own defaults fill in), and the key
    it goes only with (``requires``)."""

    spec: Spec
    required: bool = False
    default: object = MISSING
    requires: str | None = None


@dataclass(frozen=True)
class OneOf:
    """Groups of keys of a table of which at most one may be given (exactly one if
    ``required``); the group given must be given in full."""

    groups: tuple[tuple[str, ...], ...]
    required: bool = False


@dataclass(frozen=True)
class Depends(Spec):
    """A value whose spec depends on the sibling key ``on`` (read before it, with its default
    when absent): ``choose(sibling value)`` returns the spec."""

    on: str
    choose: Callable[[object], Spec]

    def check(self, value, path):  # pragma: no cover - a Table resolves it first
        raise TypeError("Depends is resolved by its table")


def _group_names(path: tuple, group: tuple[str, ...]) -> str:
    names = [key_path((*path, k)) for k in group]
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


@dataclass(frozen=True)
class Table(Spec):
    """A table of named fields; an unknown key is refused, naming the known ones."""

    fields: Mapping[str, Field]
    one_of: tuple[OneOf, ...] = ()
    noun = "a table"

    def check(self, value, path):
        if not isinstance(value, dict):
            _fail(path, "must be a table", value)
        known = ", ".join(sorted(self.fields))
        for key in value:
            if key not in self.fields:
                where = key_path((*path, key))
                if not path and isinstance(value[key], dict):
                    raise SchemaError(f"unknown table [{where}]; known: {known}", where)
                raise SchemaError(f"unknown key {where}; known: {known}", where)
        for rule in self.one_of:
            given = [g for g in rule.groups if any(k in value for k in g)]
            if len(given) > 1:
                names = [_group_names(path, g) for g in given]
                raise SchemaError(f"give {' or '.join(names)}, not both", key_path(path))
            if not given and rule.required:
                names = [_group_names(path, g) for g in rule.groups]
                raise SchemaError(
                    f"missing key{'s' if len(rule.groups[-1]) > 1 else ''} {names[-1]}"
                    + "".join(f" (or give {n})" for n in names[:-1]),
                    key_path(path),
                )
            for group in given:
                for k in group:
                    if k not in value:
                        self._missing(path, k)
        out: dict = {}
        for name, f in self.fields.items():
            spec = f.spec.choose(out.get(f.spec.on)) if isinstance(f.spec, Depends) else f.spec
            if name in value:
                if f.requires is not None and f.requires not in value:
                    _fail((*path, name), f"goes only with {key_path((*path, f.requires))}")
                out[name] = spec.check(value[name], (*path, name))
            elif f.required:
                self._missing(path, name)
            elif f.default is not MISSING:
                default = f.default
                out[name] = (
                    spec.check(default, (*path, name))
                    if isinstance(spec, (Table, Tagged))
                    else default
                )
        return out

    @staticmethod
    def _missing(path, name):
        where = key_path((*path, name))
        raise SchemaError(f"missing table [{where}]" if not path else f"missing key {where}", where)


@dataclass(frozen=True)
class Tables(Spec):
    """An array of tables (``[[switch]]``), read as a tuple of dicts."""

    table: Table
    max_items: int = 1000
    noun = "an array of tables"

    def check(self, value, path):
        if not isinstance(value, list):
            _fail(path, f"must be an array of tables ([[{key_path(path)}]])", value)
        if len(value) > self.max_items:
            _fail(path, f"must hold at most {self.max_items} tables; got {len(value)}")
        return tuple(self.table.check(v, (*path, i)) for i, v in enumerate(value))


@dataclass(frozen=True)
class Tagged(Spec):
    """A table whose ``tag`` key (a name) chooses which table it is: ``variants[name]``,
    which declares the tag among its fields."""

    variants: Mapping[str, Table]
    tag: str = "kind"
    noun = "a table"

    def check(self, value, path):
        if not isinstance(value, dict):
            _fail(path, "must be a table", value)
        names = tuple(self.variants)
        if self.tag not in value:
            where = key_path((*path, self.tag))
            raise SchemaError(f"missing key {where} (one of {', '.join(names)})", where)
        kind = Choice(names).check(value[self.tag], (*path, self.tag))
        return self.variants[kind].check(value, path)


def one_kind(name: str) -> Field:
    """The tag field of a :class:`Tagged` variant."""
    return Field(Choice((name,)), required=True)


# ---------------------------------------------------------------------------------------------
# The file


def read_document(path: Path, what: str) -> dict:
    """The TOML document in ``path`` (a ``what`` file: "scenario", "model"). Refuses, with a
    SchemaError, what is not a regular file (a directory, a device, a FIFO: nothing is read
    from them), a file larger than :data:`MAX_FILE_BYTES`, text that is not UTF-8 or not
    TOML."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise SchemaError(f"no such {what} file") from None
    except (OSError, ValueError) as exc:
        raise SchemaError(f"cannot be read: {getattr(exc, 'strerror', None) or exc}") from None
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise SchemaError(f"is a directory, not a {what} file")
        if not stat.S_ISREG(mode):
            raise SchemaError(
                f"is not a regular file (a device, a FIFO or a socket); a {what} file must be one"
            )
        with os.fdopen(os.dup(fd), "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise SchemaError(f"cannot be read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    if len(raw) > MAX_FILE_BYTES:
        raise SchemaError(
            f"is larger than 1 MB ({MAX_FILE_BYTES} bytes); a {what} file is a few kB"
        )
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SchemaError(f"is not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    try:
        return tomllib.loads(text.removeprefix("\ufeff"))
    except tomllib.TOMLDecodeError as exc:
        raise SchemaError(f"not valid TOML: {exc}") from None
    except (ValueError, RecursionError) as exc:  # an integer of thousands of digits, deep nesting
        raise SchemaError(f"not valid TOML: {type(exc).__name__}: {str(exc)[:100]}") from None
