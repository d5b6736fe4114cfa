"""The one lowering of a controller's step: a :class:`~controllers.kernel_rows.KernelSpec`
flattened into registers and an instruction list (:class:`LoweredStep`).

The Python kernel's source (:func:`controllers.kernel_python.lowered_source`), the C
extension's program (:mod:`controllers.kernel_c`) and the exported C
(:mod:`controllers.export`) are all written from it, so that they sum the same terms in the
same order. The operations' numbers (:data:`OPCODES`) are the C interpreter's
(``controllers/_ckernel.c``; tests/test_controllers/test_export.py reads them there).
"""

from __future__ import annotations

import keyword
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import NamedTuple

from .kernel_rows import (
    Clip,
    Difference,
    Expression,
    Grouped,
    KernelSpec,
    Linear,
    Subtracted,
    Terms,
)

__all__ = [
    "OPCODES",
    "LoweredRow",
    "LoweredStep",
    "LoweredSum",
    "SignalRegisters",
    "lower_step",
    "lowered_rows",
]

# Names the generated source gives its own meaning: a spec that states or assigns one is
# compiled as Python only.
_RESERVED = frozenset({"e", "lo", "hi", "s", "fault", "Internals"})


class SignalRegisters(NamedTuple):
    """The registers of a :class:`LoweredStep` that hold its inputs and its signals: the
    error e(k), the command limits, the command u, the applied (saturated) command ua, the
    intermediate control u~ = u + mu, the disturbance estimate mu and the model's prediction
    of the next error."""

    e: int
    lo: int
    hi: int
    u: int
    ua: int
    ut: int
    mu: int
    predicted: int


@dataclass(frozen=True)
class LoweredStep:
    """A controller step (a :class:`KernelSpec`) as one instruction list over registers: what
    the C extension interprets and what :mod:`controllers.export` writes as C, the same sums
    term for term as the Python source of :func:`controllers.kernel.compile_step`.

    Registers 0 .. nstate - 1 hold the state, then ``e``, ``lo`` and ``hi``, then each row's
    target and each intermediate sum. ``code`` is a sequence of rows, each an operation
    (:data:`OPCODES`) and its target register, then: for a sum (linear, negated), its count of
    terms and their registers (the coefficients, in order, in ``coef``); for a subtraction,
    the base register before the sum; for a difference, the left and right registers; for a
    clip, the value's, the lower bound's and the upper bound's.

    Attributes
    ----------
    nstate, nreg : the state's length and the registers in all.
    code, coef : the rows, and the sums' coefficients in the order the rows read them.
    signals : the registers of e, lo, hi, u, ua, ut, mu and the predicted error
        (:class:`SignalRegisters`).
    following : the register of each next-state entry.
    checked : the registers the finite check adds to u (the next state's new entries).
    names : each register's name in the spec (the state's, ``e``, ``lo``, ``hi``, the rows'
        targets), or ``""`` for an intermediate sum.
    """

    nstate: int
    nreg: int
    code: tuple[int, ...]
    coef: tuple[float, ...]
    signals: SignalRegisters
    following: tuple[int, ...]
    checked: tuple[int, ...]
    names: tuple[str, ...] = ()  # each register's name in the spec ("" for a sum's own)

    def name(self, reg: int) -> str:
        """Register ``reg``'s name in the Python source: the spec's, or ``_t<reg>``."""
        given = self.names[reg] if reg < len(self.names) else ""
        return given or f"_t{reg}"


# The operations of a LoweredStep's rows (controllers/_ckernel.c has the same numbers).
OPCODES = {"linear": 0, "subtracted": 1, "negated": 2, "difference": 3, "clip": 4}
_OP = {
    Linear: OPCODES["linear"],
    Subtracted: OPCODES["subtracted"],
    Difference: OPCODES["difference"],
    Clip: OPCODES["clip"],
}
_NEGATED = OPCODES["negated"]


def lower_step(spec: KernelSpec) -> LoweredStep | None:
    """``spec`` flattened into registers and rows (:class:`LoweredStep`); None when the
    source would use a name before assigning it (the Python kernel then fails the same way
    at run time), names a state or a row like an argument, the state list or a generated name
    (the source rebinds them), or has a coefficient that is not finite."""
    names = [*spec.state, *spec.assigned]
    if any(
        n in _RESERVED or n.startswith("_") or not n.isidentifier() or keyword.iskeyword(n)
        for n in names
    ):
        return None
    reg: dict[str, int] = {name: i for i, name in enumerate(spec.state)}
    if len(reg) != len(spec.state):
        return None  # a state named twice: the source's own unpacking
    for name in ("e", "lo", "hi"):
        reg[name] = len(reg)
    code: list[int] = []
    coef: list[float] = []
    size = [len(reg)]

    def target(name: str) -> int:
        if name not in reg:
            reg[name] = size[0]
            size[0] += 1
        return reg[name]

    def fresh() -> int:
        size[0] += 1
        return size[0] - 1

    def terms(pairs: Terms) -> bool:
        kept = [(c, name) for c, name in pairs if c != 0.0]  # as linear_expression drops them
        if any(name not in reg or not math.isfinite(c) for c, name in kept):
            return False  # a name not yet assigned, or written as inf or nan (undefined)
        code.append(len(kept))
        for c, name in kept:
            code.append(reg[name])
            coef.append(c)
        return True

    def expression(expr: Expression) -> int | None:
        if isinstance(expr, str):
            return reg.get(expr)
        pairs = expr.terms if isinstance(expr, Grouped) else expr
        t = fresh()
        code.extend((_OP[Linear], t))
        return t if terms(pairs) else None

    for row in spec.rows:
        if isinstance(row, Linear):
            at = len(code)
            code.extend((_OP[Linear], -1))
            if not terms(row.terms):
                return None
            code[at + 1] = target(row.target)
        elif isinstance(row, Subtracted):
            at = len(code)
            if row.base is None:
                code.extend((_NEGATED, -1))
            else:
                if row.base not in reg:
                    return None
                code.extend((_OP[Subtracted], -1, reg[row.base]))
            if not terms(row.terms):
                return None
            code[at + 1] = target(row.target)
        elif isinstance(row, Difference):
            if row.left not in reg or row.right not in reg:
                return None
            left, right = reg[row.left], reg[row.right]
            code.extend((_OP[Difference], target(row.target), left, right))
        else:
            names = (row.value, row.lo, row.hi)
            if any(n not in reg for n in names):
                return None
            value, lo, hi = (reg[n] for n in names)
            code.extend((_OP[Clip], target(row.target), value, lo, hi))
    if any(n not in reg for n in ("u", "ua", "ut", "mu")):
        return None
    shifted = set(spec.state) - set(spec.assigned)
    following, checked = [], []
    for x in spec.next_state:
        r = expression(x)
        if r is None:
            return None
        following.append(r)
        if not (isinstance(x, str) and x in shifted):
            checked.append(r)
    pred = expression(spec.prediction)
    if pred is None:
        return None
    signals = SignalRegisters(*(reg[n] for n in ("e", "lo", "hi", "u", "ua", "ut", "mu")), pred)
    names = [""] * size[0]
    for name, r in reg.items():
        names[r] = name
    return LoweredStep(
        len(spec.state),
        size[0],
        tuple(code),
        tuple(coef),
        signals,
        tuple(following),
        tuple(checked),
        tuple(names),
    )


class LoweredSum(NamedTuple):
    """A sum of a lowered row: the registers of its terms and their coefficients, in the
    order they are added."""

    registers: tuple[int, ...]
    coefficients: tuple[float, ...]


class LoweredRow(NamedTuple):
    """One row of a :class:`LoweredStep` decoded (:func:`lowered_rows`).

    Attributes
    ----------
    operation : str
        Its operation, a key of :data:`OPCODES`.
    target : int
        The register it assigns.
    operands : tuple
        ``(sum,)`` for ``linear`` and ``negated``, ``(base, sum)`` for ``subtracted``,
        ``(left, right)`` for ``difference``, ``(value, lo, hi)`` for ``clip``: registers,
        and each sum a :class:`LoweredSum`.
    """

    operation: str
    target: int
    operands: tuple


def lowered_rows(lowered: LoweredStep) -> Iterator[LoweredRow]:
    """The rows of ``lowered`` decoded, in order, each a :class:`LoweredRow`: its operation
    (a key of :data:`OPCODES`), its target register and its operands, the base, left, right,
    value, lo and hi registers as the operation takes them and, for a sum, a
    :class:`LoweredSum`."""
    code, coef = lowered.code, lowered.coef
    pc = pk = 0
    ops = {v: k for k, v in OPCODES.items()}

    def summed() -> LoweredSum:
        nonlocal pc, pk
        n = code[pc]
        regs, coefs = code[pc + 1 : pc + 1 + n], coef[pk : pk + n]
        pc, pk = pc + 1 + n, pk + n
        return LoweredSum(regs, coefs)

    while pc < len(code):
        op, t = ops[code[pc]], code[pc + 1]
        pc += 2
        if op in ("linear", "negated"):
            yield LoweredRow(op, t, (summed(),))
        elif op == "subtracted":
            base = code[pc]
            pc += 1
            yield LoweredRow(op, t, (base, summed()))
        elif op == "difference":
            yield LoweredRow(op, t, (code[pc], code[pc + 1]))
            pc += 2
        else:
            yield LoweredRow(op, t, (code[pc], code[pc + 1], code[pc + 2]))
            pc += 3
