"""Per-axis controller choices given as text (``AXIS=KIND``, ``AXIS=KIND@SECONDS``), the form
the command line and scenario overrides share."""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["OverrideError", "parse_controller", "parse_switch"]


class OverrideError(ValueError):
    """A controller choice breaks its form; the message names the text and the rule."""


def parse_controller(item: str, axes: Sequence[str], kinds: Sequence[str]) -> tuple[str, str]:
    """``"x=pid"`` -> ``("x", "pid")``, the axis one of ``axes`` and the kind one of ``kinds``."""
    axis, sep, kind = item.partition("=")
    if not sep or axis not in axes:
        form = (
            f"{axes[0]}=KIND" if len(axes) == 1 else f"AXIS=KIND with AXIS one of {', '.join(axes)}"
        )
        raise OverrideError(f"{item!r} must be {form} and KIND one of {', '.join(kinds)}")
    if kind not in kinds:
        raise OverrideError(f"{item!r}: unknown kind {kind!r}; known: {', '.join(kinds)}")
    return axis, kind


def parse_switch(item: str, axes: Sequence[str], kinds: Sequence[str]) -> tuple[str, str, float]:
    """``"x=pid@20"`` -> ``("x", "pid", 20.0)``: at 20 s, hand axis x over to a PID."""
    head, sep, when = item.partition("@")
    rule = (
        f"{item!r} must be AXIS=KIND@SECONDS with AXIS one of {', '.join(axes)}, KIND one of "
        f"{', '.join(kinds)}, SECONDS a finite number >= 0"
    )
    if not sep:
        raise OverrideError(rule)
    try:
        axis, kind = parse_controller(head, axes, kinds)
        at = float(when)
    except (OverrideError, ValueError) as exc:
        raise OverrideError(rule) from exc
    if not (math.isfinite(at) and at >= 0):
        raise OverrideError(rule)
    return axis, kind, at
