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
from .memory_rows import (
    Accumulated,
    MemoryRow,
    MemorySpec,
    Product,
    Push,
    Quotient,
    Select,
    Tap,
)

__all__ = [
    "MEMORY_NAMES",
    "FilterNumbers",
    "FilterRows",
    "LoweredMemory",
    "LoweredSection",
    "MemoryNumbers",
    "filter_rows",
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


class FilterNumbers(NamedTuple):
    """A ZPETC filter's numbers, as :func:`filter_rows` takes them.

    Attributes
    ----------
    num, den : sequence of float
        The numerator and denominator (of q^0, q^-1, ...).
    sum_num, sum_den : float
        Their sums as Python's float ``sum`` gives them: rest's ratio.
    """

    num: Sequence[float]
    den: Sequence[float]
    sum_num: float
    sum_den: float


class FilterRows(NamedTuple):
    """The rows of a ZPETC filter N(q^-1) / D(q^-1) on a planned sequence S, its past
    outputs in U (:class:`~controllers.feedforward.ZPETCFeedforward`): ``start``, at rest on
    the sequence's first sample, the whole sequence entering S; ``steady``, its newest
    sample entering S; ``learn``, the filter's output from S and U, appended to U."""

    start: tuple[MemoryRow, ...]
    steady: tuple[MemoryRow, ...]
    learn: tuple[MemoryRow, ...]


def filter_rows(numbers, sequence, newest, output, s_memory, u_memory) -> FilterRows:
    """The ZPETC filter of ``numbers`` (its ``num``, ``den``, ``sum_num``, ``sum_den``, as
    :class:`MemoryNumbers`) as rows: at its first step S is the ``sequence`` (the names of
    p + 1 samples, oldest first) preceded by its first sample at rest, and U the output at
    rest, r0 sum_num / sum_den; at a later step the name ``newest`` enters S. Its output,
    the name ``output``, is w / D_0 with w = sum_j N_j S[-1 - j] - sum_i D_i U[-i], summed
    in that order (the loop ``w = 0.0; w += ...``).

    Parameters
    ----------
    numbers : FilterNumbers or MemoryNumbers
        The filter: its ``num``, ``den``, ``sum_num`` and ``sum_den``.
    sequence : sequence of str
        The names of the samples that enter S at the first step, oldest first.
    newest : str
        The name of the sample that enters S at a later step.
    output : str
        The name of the filter's output.
    s_memory, u_memory : (str, int)
        S's and U's names and lengths (S at least p + 1 and the numerator's length, U the
        denominator's order).

    Raises
    ------
    ValueError
        For a filter of no coefficients, or an empty ``sequence``.
    """
    num = tuple(float(c) for c in numbers.num)
    den = tuple(float(c) for c in numbers.den)
    if not (num and den and sequence):
        raise ValueError("a ZPETC filter needs a numerator, a denominator and a sequence")
    (S, ns), (U, nu) = s_memory, u_memory
    first = sequence[0]
    start = [
        Product("scaled", first, numbers.sum_num),
        Quotient("rest", "scaled", numbers.sum_den),
        *(Push(S, first) for _ in range(ns - len(sequence))),
        *(Push(S, x) for x in sequence),
        *(Push(U, "rest") for _ in range(nu)),
    ]
    learn = [Tap(f"s{j}", S, j) for j in range(len(num))]
    learn += [Tap(f"u{i}", U, i - 1) for i in range(1, nu + 1)]
    learn += [
        Accumulated(
            "w",
            [(c, f"s{j}") for j, c in enumerate(num)],
            [(den[i], f"u{i}") for i in range(1, nu + 1)],
        ),
        Quotient(output, "w", den[0]),
        *([Push(U, output)] if nu else []),
    ]
    return FilterRows(tuple(start), (Push(S, newest),), tuple(learn))


def memory_spec(numbers: MemoryNumbers) -> MemorySpec:
    """The period memory of ``numbers`` as rows: a learn takes e(k) into E, runs the
    learning filter on E into Le (at its first step at rest on E's oldest entry, its sequence
    E preceded by it), and returns v(k) = sum_i q_i V[-vback_i] - sum_i (q_i kr)
    Le[-1 - leback_i]; a commit appends to V the Q-filtered part alone while ``saturated``,
    else v(k).

    Raises
    ------
    ValueError
        For a learning filter of no coefficients or a negative preview, or taps of unequal
        counts.
    """
    num = tuple(float(c) for c in numbers.num)
    den = tuple(float(c) for c in numbers.den)
    if not num or not den:
        raise ValueError("the learning filter needs a numerator and a denominator")
    p, kr = int(numbers.preview), float(numbers.kr)
    if p < 0:
        raise ValueError(f"the learning filter's preview is a count of samples; got {p}")
    taps = list(zip(numbers.q, numbers.vback, numbers.leback, strict=True))
    ns, nu = max(len(num), p + 1), len(den) - 1
    V, Le, E, S, U = MEMORY_NAMES
    samples = [f"e{j}" for j in range(p + 1)]  # E oldest first: e(k - p) .. e(k)
    lfilter = filter_rows(numbers, samples, "e", "le", (S, ns), (U, nu))
    start = [Push(E, "e"), *(Tap(x, E, p - j) for j, x in enumerate(samples)), *lfilter.start]
    learn = [*lfilter.learn, Push(Le, "le")]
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
        steady=[Push(E, "e"), *lfilter.steady],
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
    inputs : the inputs' names (:class:`~controllers.memory_rows.MemorySpec`), the first
        registers in order.
    sizes : each memory's length (:data:`MEMORY_NAMES`).
    started : how many of the memories, the last ones, the start section fills.
    start, steady, learn, commit : the sections (:class:`LoweredSection`).
    result : the register of the learn's value.
    checked : the registers a refusing learn needs finite.
    names : each register's name in the spec, ``""`` for an intermediate.
    memories : each memory's name.
    """

    nreg: int
    inputs: tuple[str, ...]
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
    def e(self) -> int:
        """The period memory's register of the error e(k)."""
        return self.inputs.index("e")

    @property
    def saturated(self) -> int:
        """The period memory's register of the saturation flag (1.0 or 0.0)."""
        return self.inputs.index("saturated")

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
        For inputs named twice, or when a row reads a name not assigned before it (in its
        section, or in ``learn`` for ``commit``), has a coefficient that is not finite,
        divides by zero, or reads or appends to a memory beyond its length.
    """
    if spec.started > len(spec.memories):
        raise ValueError("a memory step fills more memories than it has")
    if len(set(spec.inputs)) != len(spec.inputs):
        raise ValueError(f"a memory step's inputs are named twice: {spec.inputs!r}")
    lowering = RowLowering(spec.inputs, spec.memories)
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
        spec.inputs,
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
