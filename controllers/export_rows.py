"""Lowered rows as C statements, for :mod:`controllers.export` and
:mod:`controllers.export_memory`: each row of an instruction list
(:func:`~controllers.kernel_lowering.lowered_rows`) one statement on the register array
``r``, the operations in the order the Python source and the C extension do them."""

from __future__ import annotations

import math
from collections.abc import Callable

from .kernel_lowering import LoweredRow, LoweredSum

__all__ = ["c_double", "c_row"]


def c_double(x: float) -> str:
    """The double ``x`` as a C99 literal with its exact bits: hexadecimal, or ``INFINITY``,
    ``-INFINITY``, ``NAN`` (``math.h``) when it is not finite."""
    x = float(x)
    if not math.isfinite(x):
        return "INFINITY" if x > 0 else "-INFINITY" if x < 0 else "NAN"
    return x.hex()


def _term(c: float, reg: int) -> str:
    if c == 1.0:
        return f"r[{reg}]"
    if c == -1.0:
        return f"-r[{reg}]"
    return f"{c_double(c)} * r[{reg}]"


def _sum(total: LoweredSum) -> str:
    """A lowered sum as C: left to right, as the interpreter's acc += ... (0.0 for none)."""
    regs, coefs = total
    if not regs:
        return "0.0"
    return " + ".join(_term(c, r) for c, r in zip(coefs, regs, strict=True))


def _accumulated(added: LoweredSum, subtracted: LoweredSum) -> str:
    """``0.0 + c*x ... - c*x ...``: every term a product, left to right."""
    parts = ["0.0"]
    for sign, (regs, coefs) in (("+", added), ("-", subtracted)):
        parts += [f"{sign} ({c_double(c)}) * r[{r}]" for c, r in zip(coefs, regs, strict=True)]
    return " ".join(parts)


def c_row(row: LoweredRow, tap: Callable[[int, int], str], push: Callable[[int, str], str]):
    """``row`` as a C statement on the registers ``r``: ``tap(m, back)`` writes the read of
    memory m, ``push(m, value)`` the statement appending the C expression ``value`` to it."""
    op, t, args = row
    if op == "push":
        return push(t, f"r[{args[0]}]")
    if op == "linear":
        expr = _sum(args[0])
    elif op == "subtracted":
        expr = f"r[{args[0]}] - ({_sum(args[1])})"
    elif op == "negated":
        expr = f"-({_sum(args[0])})"
    elif op == "difference":
        expr = f"r[{args[0]}] - r[{args[1]}]"
    elif op == "clip":
        x, lo, hi = args
        expr = f"r[{x}] < r[{lo}] ? r[{lo}] : r[{x}] > r[{hi}] ? r[{hi}] : r[{x}]"
    elif op == "tap":
        expr = tap(*args)
    elif op in ("product", "quotient"):
        expr = f"r[{args[0]}] {'*' if op == 'product' else '/'} ({c_double(args[1])})"
    elif op == "accumulated":
        expr = _accumulated(*args)
    else:  # select
        flag, then, otherwise = args
        expr = f"r[{flag}] != 0.0 ? r[{then}] : r[{otherwise}]"
    return f"r[{t}] = {expr};"
