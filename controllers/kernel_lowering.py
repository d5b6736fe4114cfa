"""The one lowering of a controller's step: a :class:`~controllers.kernel_rows.KernelSpec`
flattened into registers and an instruction list (:class:`LoweredStep`).

The Python kernel's source (:func:`controllers.kernel_python.lowered_source`), the C
extension's program (:mod:`controllers.kernel_c`) and the exported C
(:mod:`controllers.export`) are all written from it, so that they sum the same terms in the
same order. The operations' numbers (:data:`OPCODES`) are the C interpreter's
(``controllers/_ckernel.h``; tests/test_controllers/test_export.py reads them there).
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
from .memory_rows import Accumulated, Product, Push, Quotient, Select, Tap

__all__ = [
    "OPCODES",
    "LoweredRow",
    "LoweredStep",
    "LoweredSum",
    "RowLowering",
    "SignalRegisters",
    "lower_step",
    "lowered_rows",
    "register_names",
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
    clip, the value's, the lower bound's and the upper bound's. (A memory step's rows:
    :class:`~controllers.memory_lowering.LoweredMemory`; its reads of memories in a row are
    one instruction, the operation, their count, then each read's target, memory and
    reach.)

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


# The operations of a lowered row (controllers/_ckernel.h has the same numbers): those of a
# controller's step, then those of a memory step (controllers.memory_rows).
OPCODES = {
    "linear": 0,
    "subtracted": 1,
    "negated": 2,
    "difference": 3,
    "clip": 4,
    "tap": 5,
    "push": 6,
    "product": 7,
    "quotient": 8,
    "accumulated": 9,
    "select": 10,
}
_OP = {
    Linear: OPCODES["linear"],
    Subtracted: OPCODES["subtracted"],
    Difference: OPCODES["difference"],
    Clip: OPCODES["clip"],
    Tap: OPCODES["tap"],
    Push: OPCODES["push"],
    Product: OPCODES["product"],
    Quotient: OPCODES["quotient"],
    Accumulated: OPCODES["accumulated"],
    Select: OPCODES["select"],
}
_NEGATED = OPCODES["negated"]


class RowLowering:
    """Rows being lowered: the registers assigned so far and the instruction list written,
    the one lowering of :func:`lower_step` and of
    :func:`controllers.memory_lowering.lower_memory`.

    Parameters
    ----------
    inputs : iterable of str
        The names of the first registers, 0, 1, ..., in order.
    memories : iterable of (str, int)
        The memories the rows may read and append to: each name and length, numbered in
        order.

    Attributes
    ----------
    registers : dict
        Each name's register.
    size : int
        The registers allocated.
    code, coef : list
        The rows lowered so far, and their coefficients in the order the rows read them.
    """

    def __init__(self, inputs, memories=()):
        self.registers: dict[str, int] = {}
        for name in inputs:
            self.registers.setdefault(name, len(self.registers))
        self.size = len(self.registers)
        self.memories = {name: (i, n) for i, (name, n) in enumerate(memories)}
        self.begin()

    def begin(self) -> None:
        """A new instruction list (``code`` and ``coef`` empty), the registers kept."""
        self.code: list[int] = []
        self.coef: list[float] = []
        self._taps: int | None = None  # where the count of the reads just written is

    def target(self, name: str) -> int:
        """The register of ``name``, allocated at its first assignment."""
        if name not in self.registers:
            self.registers[name] = self.fresh()
        return self.registers[name]

    def fresh(self) -> int:
        """A new register of no name (an intermediate sum)."""
        self.size += 1
        return self.size - 1

    def terms(self, pairs: Terms, keep_zeros: bool = False) -> bool:
        """A sum's count of terms and their registers, its coefficients; False for a name not
        yet assigned or a coefficient not finite. Zero terms are left out (as
        :func:`~controllers.kernel_rows.linear_expression` drops them) unless
        ``keep_zeros``."""
        kept = [(c, name) for c, name in pairs if keep_zeros or c != 0.0]
        if any(name not in self.registers or not math.isfinite(c) for c, name in kept):
            return False  # a name not yet assigned, or written as inf or nan (undefined)
        self.code.append(len(kept))
        for c, name in kept:
            self.code.append(self.registers[name])
            self.coef.append(c)
        return True

    def read(self, *names: str) -> list[int] | None:
        """The registers of ``names``, or None when one is not assigned yet."""
        if any(n not in self.registers for n in names):
            return None
        return [self.registers[n] for n in names]

    def row(self, row) -> bool:
        """``row`` appended to the code; False when it cannot be lowered (a name read before
        it is assigned, a coefficient not finite, a division by zero, a memory it does not
        hold or reads beyond)."""
        code, op = self.code, _OP[type(row)]
        taps, self._taps = self._taps, None
        if isinstance(row, Linear | Subtracted):
            at = len(code)
            if isinstance(row, Linear):
                code.extend((op, -1))
            elif row.base is None:
                code.extend((_NEGATED, -1))
            else:
                base = self.read(row.base)
                if base is None:
                    return False
                code.extend((op, -1, *base))
            if not self.terms(row.terms):
                return False
            code[at + 1] = self.target(row.target)
            return True
        if isinstance(row, Accumulated):
            at = len(code)
            code.extend((op, -1))
            if not (self.terms(row.added, True) and self.terms(row.subtracted, True)):
                return False
            code[at + 1] = self.target(row.target)
            return True
        if isinstance(row, Tap | Push):
            memory, size = self.memories.get(row.memory, (None, 0))
            if isinstance(row, Tap):
                if memory is None or not 0 <= row.back < size:
                    return False
                if taps is None:  # reads in a row are one instruction: op, count, triples
                    taps = len(code) + 1
                    code.extend((op, 0))
                code[taps] += 1
                code.extend((self.target(row.target), memory, row.back))
                self._taps = taps
                return True
            value = self.read(row.value)
            if memory is None or size < 1 or value is None:
                return False
            code.extend((op, memory, *value))
            return True
        if isinstance(row, Product | Quotient):
            c = row.factor if isinstance(row, Product) else row.divisor
            value = self.read(row.value)
            if value is None or not math.isfinite(c) or (isinstance(row, Quotient) and c == 0.0):
                return False
            code.extend((op, self.target(row.target), *value))
            self.coef.append(c)
            return True
        fields = {
            Difference: ("left", "right"),
            Clip: ("value", "lo", "hi"),
            Select: ("flag", "then", "otherwise"),
        }[type(row)]
        operands = self.read(*(getattr(row, f) for f in fields))
        if operands is None:
            return False
        code.extend((op, self.target(row.target), *operands))
        return True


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
    if len(set(spec.state)) != len(spec.state):
        return None  # a state named twice: the source's own unpacking
    lowering = RowLowering((*spec.state, "e", "lo", "hi"))
    reg, code = lowering.registers, lowering.code

    def expression(expr: Expression) -> int | None:
        if isinstance(expr, str):
            return reg.get(expr)
        pairs = expr.terms if isinstance(expr, Grouped) else expr
        t = lowering.fresh()
        code.extend((_OP[Linear], t))
        return t if lowering.terms(pairs) else None

    if not all(lowering.row(row) for row in spec.rows):
        return None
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
    return LoweredStep(
        len(spec.state),
        lowering.size,
        tuple(code),
        tuple(lowering.coef),
        signals,
        tuple(following),
        tuple(checked),
        register_names(reg, lowering.size),
    )


def register_names(registers: dict[str, int], size: int) -> tuple[str, ...]:
    """Each of ``size`` registers' name in ``registers``, ``""`` for one of no name."""
    names = [""] * size
    for name, r in registers.items():
        names[r] = name
    return tuple(names)


class LoweredSum(NamedTuple):
    """A sum of a lowered row: the registers of its terms and their coefficients, in the
    order they are added."""

    registers: tuple[int, ...]
    coefficients: tuple[float, ...]


class LoweredRow(NamedTuple):
    """One row of a :class:`LoweredStep` (or of a memory step's section) decoded
    (:func:`lowered_rows`).

    Attributes
    ----------
    operation : str
        Its operation, a key of :data:`OPCODES`.
    target : int
        The register it assigns; for ``push``, the memory it appends to.
    operands : tuple
        ``(sum,)`` for ``linear`` and ``negated``, ``(base, sum)`` for ``subtracted``,
        ``(left, right)`` for ``difference``, ``(value, lo, hi)`` for ``clip``, ``(memory,
        back)`` for ``tap``, ``(value,)`` for ``push``, ``(value, coefficient)`` for
        ``product`` and ``quotient``, ``(added, subtracted)`` for ``accumulated``, ``(flag,
        then, otherwise)`` for ``select``: registers, memories' numbers, and each sum a
        :class:`LoweredSum`.
    """

    operation: str
    target: int
    operands: tuple


# the operations' registers (or memory and reach) after the target, for those of no sum
_FIXED = {"difference": 2, "clip": 3, "push": 1, "select": 3}


def lowered_rows(lowered) -> Iterator[LoweredRow]:
    """The rows of ``lowered`` (a :class:`LoweredStep`, or anything with its ``code`` and
    ``coef``) decoded, in order, each a :class:`LoweredRow`: its operation (a key of
    :data:`OPCODES`), its target register and its operands as the operation takes them,
    each sum a :class:`LoweredSum`."""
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
        elif op == "accumulated":
            added = summed()
            yield LoweredRow(op, t, (added, summed()))
        elif op in ("product", "quotient"):
            yield LoweredRow(op, t, (code[pc], coef[pk]))
            pc, pk = pc + 1, pk + 1
        elif op == "tap":  # t reads, each its target, memory and reach
            for i in range(pc, pc + 3 * t, 3):
                yield LoweredRow(op, code[i], (code[i + 1], code[i + 2]))
            pc += 3 * t
        else:
            n = _FIXED[op]
            yield LoweredRow(op, t, tuple(code[pc : pc + n]))
            pc += n
