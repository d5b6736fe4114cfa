"""Per-axis controller choices given as text (``AXIS=KIND``, ``AXIS=KIND@SECONDS``), the form
the command line and scenario overrides share. KIND is one of the given kinds, or, with a
``check``, whatever that accepts (a plug-in's import path ``package.module:factory`` or its
registered name)."""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence

_DECIMAL = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")

__all__ = ["OverrideError", "parse_controller", "parse_switch"]


class OverrideError(ValueError):
    """A controller choice breaks its form; the message names the text and the rule."""


def _kind_rule(kinds: Sequence[str], check) -> str:
    if check is None:
        return f"one of {', '.join(kinds)}"
    return f"one of {', '.join(kinds)} or a plug-in (package.module:factory, or its name)"


def parse_controller(
    item: str,
    axes: Sequence[str],
    kinds: Sequence[str],
    check: Callable[[str], str] | None = None,
) -> tuple[str, str]:
    """``"x=pid"`` -> ``("x", "pid")``, the axis one of ``axes`` and the kind one of ``kinds``,
    or one ``check`` accepts (it raises ValueError with its reason otherwise)."""
    axis, sep, kind = item.partition("=")
    if not sep or axis not in axes:
        form = (
            f"{axes[0]}=KIND" if len(axes) == 1 else f"AXIS=KIND with AXIS one of {', '.join(axes)}"
        )
        raise OverrideError(f"{item!r} must be {form} and KIND {_kind_rule(kinds, check)}")
    if kind not in kinds:
        if check is None:
            raise OverrideError(f"{item!r}: unknown kind {kind!r}; known: {', '.join(kinds)}")
        try:
            check(kind)
        except ValueError as exc:
            raise OverrideError(f"{item!r}: {exc}") from None
    return axis, kind


def parse_switch(
    item: str,
    axes: Sequence[str],
    kinds: Sequence[str],
    check: Callable[[str], str] | None = None,
) -> tuple[str, str, float]:
    """``"x=pid@20"`` -> ``("x", "pid", 20.0)``: at 20 s, hand axis x over to a PID."""
    head, sep, when = item.rpartition("@")
    rule = (
        f"{item!r} must be AXIS=KIND@SECONDS with AXIS one of {', '.join(axes)}, KIND "
        f"{_kind_rule(kinds, check)}, SECONDS a finite number >= 0 (ASCII decimal digits)"
    )
    if not sep:
        raise OverrideError(rule)
    axis, _, kind = head.partition("=")
    if check is not None and axis in axes and kind and kind not in kinds:
        parse_controller(head, axes, kinds, check)  # its own reason for a plug-in kind
    try:
        axis, kind = parse_controller(head, axes, kinds, check)
        if not _DECIMAL.fullmatch(when):  # float() would take "1_0" and other scripts' digits
            raise ValueError(when)
        at = float(when)
    except (OverrideError, ValueError) as exc:
        raise OverrideError(rule) from exc
    if not (math.isfinite(at) and at >= 0):
        raise OverrideError(rule)
    return axis, kind, at
