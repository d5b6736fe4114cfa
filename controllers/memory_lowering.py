"""The plug-in RC's period memory as rows, and their one lowering (:class:`LoweredMemory`).

:func:`memory_spec` writes the period memory's arithmetic once, as the rows of a
:class:`~controllers.memory_rows.MemorySpec`: the learning filter L (a ZPETC) at rest or
advanced by the error, its output, the Q-weighted reads of one period ago, and the append
with the anti-windup's choice. :func:`lower_memory` flattens them with the lowering of the
controllers' steps (:class:`~controllers.kernel_lowering.RowLowering`) into registers and
instruction lists, from which are written the Python reference
(:class:`controllers.period_memory.PeriodMemory`, from
:func:`controllers.kernel_python.memory_source`), the C extension's program (its
``PeriodMemory`` type, which builds its program with :func:`memory_program`) and the exported
C (:mod:`controllers.export_memory`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

from .kernel_lowering import RowLowering, lowered_rows, register_names
from .kernel_rows import Linear
from .memory_rows import Accumulated, MemorySpec, Product, Push, Quotient, Select, Tap

__all__ = [
    "MEMORY_NAMES",
    "LoweredMemory",
    "LoweredSection",
    "MemoryNumbers",
    "lower_memory",
    "memory_program",
    "memory_spec",
]

# The period memory's memories, in the order its state gives them: the memory V, the filtered
# errors Le, the errors' preview E, the learning filter's planned sequence S and past outputs
# U (the last two filled at the filter's first step).
MEMORY_NAMES = ("V", "Le", "E", "S", "U")


class MemoryNumbers(NamedTuple):
    """The numbers of a period memory, as the C extension's ``PeriodMemory`` takes them.

    Attributes
    ----------
    num, den : sequence of float
        The learning filter's numerator and denominator (of q^0, q^-1, ...).
    sum_num, sum_den : float
        Their sums as Python's float ``sum`` gives them: rest's ratio.
    preview : int
        p, the learning filter's preview.
    q : sequence of float
        Q's taps.
    vback, leback : sequence of int
        How far back each tap reads V (1: the newest) and Le before its newest entry
        (:class:`controllers.period_memory.MemoryTaps`).
    kr : float
        The learning gain.
    nv, nle : int
        The lengths of V and Le.
    """

    num: Sequence[float]
    den: Sequence[float]
    sum_num: float
    sum_den: float
    preview: int
    q: Sequence[float]
    vback: Sequence[int]
    leback: Sequence[int]
    kr: float
    nv: int
    nle: int


def memory_spec(numbers: MemoryNumbers) -> MemorySpec:
    """The period memory of ``numbers`` as rows: a learn takes e(k) into E, runs the
    learning filter on E into Le (at its first step at rest on E's oldest entry, its sequence
    E preceded by it), and returns v(k) = sum_i q_i V[-vback_i] - sum_i (q_i kr)
    Le[-1 - leback_i]; a commit appends to V the Q-filtered part alone while ``saturated``,
    else v(k).

    Raises
    ------
    ValueError
        For a learning filter of no coefficients, or taps of unequal counts.
    """
    num = tuple(float(c) for c in numbers.num)
    den = tuple(float(c) for c in numbers.den)
    if not num or not den:
        raise ValueError("the learning filter needs a numerator and a denominator")
    p, kr = int(numbers.preview), float(numbers.kr)
    taps = list(zip(numbers.q, numbers.vback, numbers.leback, strict=True))
    ns, nu = max(len(num), p + 1), len(den) - 1
    V, Le, E, S, U = MEMORY_NAMES
    start = [
        Push(E, "e"),
        Tap("r0", E, p),
        Product("scaled", "r0", numbers.sum_num),
        Quotient("rest", "scaled", numbers.sum_den),
        *(Push(S, "r0") for _ in range(ns - p - 1)),
    ]
    for j in range(p + 1):
        start += [Tap(f"e{j}", E, p - j), Push(S, f"e{j}")]
    start += [Push(U, "rest") for _ in range(nu)]
    learn = [Tap(f"s{j}", S, j) for j in range(len(num))]
    learn += [Tap(f"u{i}", U, i - 1) for i in range(1, nu + 1)]
    learn += [
        Accumulated(
            "w",
            [(c, f"s{j}") for j, c in enumerate(num)],
            [(den[i], f"u{i}") for i in range(1, nu + 1)],
        ),
        Quotient("le", "w", den[0]),
        *([Push(U, "le")] if nu else []),
        Push(Le, "le"),
    ]
    for t, (_, vback, leback) in enumerate(taps):
        learn += [Tap(f"v{t}", V, int(vback) - 1), Tap(f"l{t}", Le, int(leback))]
    learn += [
        Accumulated("held", [(float(q), f"v{t}") for t, (q, _, _) in enumerate(taps)]),
        Accumulated("learned", (), [(float(q) * kr, f"l{t}") for t, (q, _, _) in enumerate(taps)]),
        Linear("v", [(1.0, "held"), (1.0, "learned")]),
    ]
    sizes = (int(numbers.nv), int(numbers.nle), p + 1, ns, nu)
    return MemorySpec(
        memories=tuple(zip(MEMORY_NAMES, sizes, strict=True)),
        started=2,
        start=start,
        steady=[Push(E, "e"), Push(S, "e")],
        learn=learn,
        commit=[Select("kept", "saturated", "held", "v"), Push(V, "kept")],
        result="v",
        checked=("v", "le"),
    )


class LoweredSection(NamedTuple):
    """One section of a :class:`LoweredMemory`: its instruction list (as
    :class:`~controllers.kernel_lowering.LoweredStep`'s ``code`` and ``coef``, decoded by
    :func:`~controllers.kernel_lowering.lowered_rows`) and the memory each of its appends
    goes to, in order."""

    code: tuple[int, ...]
    coef: tuple[float, ...]
    pushes: tuple[int, ...]


@dataclass(frozen=True)
class LoweredMemory:
    """A memory step (a :class:`~controllers.memory_rows.MemorySpec`) as instruction lists
    over registers, what the Python reference, the C extension's ``PeriodMemory`` and the
    exported C run.

    The registers keep their values from a learn to its commit.

    Attributes
    ----------
    nreg : the registers in all.
    e, saturated : the registers of the inputs, the error and the saturation flag (1.0 or
        0.0).
    sizes : each memory's length (:data:`MEMORY_NAMES`).
    started : how many of the memories, the last ones, the start section fills.
    start, steady, learn, commit : the sections (:class:`LoweredSection`).
    result : the register of the learn's value.
    checked : the registers a refusing learn needs finite.
    names : each register's name in the spec, ``""`` for an intermediate.
    memories : each memory's name.
    """

    nreg: int
    e: int
    saturated: int
    sizes: tuple[int, ...]
    started: int
    start: LoweredSection
    steady: LoweredSection
    learn: LoweredSection
    commit: LoweredSection
    result: int
    checked: tuple[int, ...]
    names: tuple[str, ...]
    memories: tuple[str, ...]

    @property
    def undo_size(self) -> int:
        """The most appends a learn makes (what its undo keeps)."""
        first = max(len(self.start.pushes), len(self.steady.pushes))
        return first + len(self.learn.pushes)


def lower_memory(spec: MemorySpec) -> LoweredMemory:
    """``spec`` flattened into registers and instruction lists (:class:`LoweredMemory`).

    Raises
    ------
    ValueError
        When a row reads a name not assigned before it (in its section, or in ``learn`` for
        ``commit``), has a coefficient that is not finite, divides by zero, or reads or
        appends to a memory beyond its length.
    """
    if spec.started > len(spec.memories):
        raise ValueError("a memory step fills more memories than it has")
    lowering = RowLowering(("e", "saturated"), spec.memories)
    inputs = dict(lowering.registers)

    def section(rows, name: str) -> LoweredSection:
        lowering.begin()
        for row in rows:
            if not lowering.row(row):
                raise ValueError(f"the memory step's {name} cannot be lowered at {row!r}")
        code, coef = tuple(lowering.code), tuple(lowering.coef)
        rows = lowered_rows(LoweredSection(code, coef, ()))
        return LoweredSection(code, coef, tuple(r.target for r in rows if r.operation == "push"))

    start = section(spec.start, "start")
    lowering.registers = dict(inputs)  # the start's names are its own
    steady = section(spec.steady, "steady")
    lowering.registers = dict(inputs)
    learn = section(spec.learn, "learn")
    commit = section(spec.commit, "commit")
    regs = lowering.read(spec.result, *spec.checked)
    if regs is None:
        raise ValueError("the memory step's result or checked names are not assigned")
    return LoweredMemory(
        lowering.size,
        inputs["e"],
        inputs["saturated"],
        tuple(n for _, n in spec.memories),
        spec.started,
        start,
        steady,
        learn,
        commit,
        regs[0],
        tuple(regs[1:]),
        register_names(lowering.registers, lowering.size),
        tuple(m for m, _ in spec.memories),
    )


def memory_program(*numbers) -> LoweredMemory:
    """The period memory of ``numbers`` (:class:`MemoryNumbers`' fields, in order) lowered:
    the program the C extension's ``PeriodMemory`` runs, and the Python reference and the
    exported C theirs.

    Raises
    ------
    ValueError
        For numbers the memory cannot run on (:func:`memory_spec`, :func:`lower_memory`).
    TypeError
        For another count of numbers.
    """
    return lower_memory(memory_spec(MemoryNumbers(*numbers)))
