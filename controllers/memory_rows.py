"""The rows of a memory step: reads and appends of ring buffers, products, quotients, running
sums and a choice, as structured data (:class:`MemorySpec`), never text.

A memory is a ring buffer of fixed length, always full, oldest entry first: an append drops
its oldest entry (kept, so that the step can be taken back). With the rows of
:mod:`controllers.kernel_rows` (a :class:`~controllers.kernel_rows.Linear` sum), each row is
one statement:

==========================================  ==================================================
row                                         statement
==========================================  ==================================================
``Tap(t, m, back)``                         ``t = m[-1 - back]`` (``back`` 0: the newest)
``Push(m, x)``                              append ``x`` to ``m``, its oldest entry dropped
``Product(t, x, c)``                        ``t = x * c``
``Quotient(t, x, c)``                       ``t = x / c``
``Accumulated(t, added, subtracted)``       ``t = 0.0``, ``t += c*x`` for each added term,
                                            then ``t -= c*x`` for each subtracted one
``Select(t, flag, a, b)``                   ``t = a if flag else b``
==========================================  ==================================================

An accumulated sum keeps every term, a zero coefficient included, and writes each as a
product: it is the loop ``w = 0.0; w += c * x`` as written, whose start from ``0.0`` turns
a sum of ``-0.0`` into ``0.0``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from .kernel_rows import Linear, Terms, linear_terms

__all__ = [
    "Accumulated",
    "MemoryRow",
    "MemorySpec",
    "Product",
    "Push",
    "Quotient",
    "Select",
    "Tap",
]


@dataclass(frozen=True)
class Tap:
    """The row ``target = memory[-1 - back]``: a read ``back`` entries before the newest."""

    target: str
    memory: str
    back: int


@dataclass(frozen=True)
class Push:
    """The row that appends ``value`` to ``memory``, dropping its oldest entry (which the
    step keeps, to take the append back)."""

    memory: str
    value: str


@dataclass(frozen=True)
class Product:
    """The row ``target = value * factor``, one rounded product (no shortcut for 1 or -1)."""

    target: str
    value: str
    factor: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "factor", float(self.factor))


@dataclass(frozen=True)
class Quotient:
    """The row ``target = value / divisor``, one rounded quotient."""

    target: str
    value: str
    divisor: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "divisor", float(self.divisor))


@dataclass(frozen=True)
class Accumulated:
    """The row ``target = 0.0``, then ``target += c*x`` over ``added`` and ``target -= c*x``
    over ``subtracted``, in order: every term kept and written as a product.

    Parameters
    ----------
    target : str
        Name assigned.
    added, subtracted : iterable of (float, str)
        The ``(c, x)`` pairs added, then those subtracted.
    """

    target: str
    added: Terms = ()
    subtracted: Terms = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "added", linear_terms(self.added))
        object.__setattr__(self, "subtracted", linear_terms(self.subtracted))


@dataclass(frozen=True)
class Select:
    """The row ``target = then if flag else otherwise``; the flag is a name that holds 1.0
    or 0.0."""

    target: str
    flag: str
    then: str
    otherwise: str


MemoryRow = Linear | Tap | Push | Product | Quotient | Accumulated | Select


def _rows(rows: Iterable[MemoryRow]) -> tuple[MemoryRow, ...]:
    return tuple(rows)


@dataclass(frozen=True)
class MemorySpec:
    """One step of memories as structured rows: a learn, taken back or committed.

    A learn runs ``start`` (the first learn after a reset: what rest needs) or ``steady``
    (every later learn), then ``learn``, from the inputs (the period memory's: the error
    ``e``, then ``saturated``, which only its commit reads); its result is the name
    ``result``, and with a refusal asked for, a name of ``checked`` that is not finite takes
    the learn back (every append undone, in reverse). A commit then runs ``commit``, from the
    input ``saturated`` (1.0 or 0.0) and the learn's names. The names a ``start`` or
    ``steady`` row assigns are its own: ``learn`` and ``commit`` read only the inputs and
    their own.

    Attributes
    ----------
    memories : tuple of (str, int)
        Each memory's name and length, in the order a state gives them.
    started : int
        How many of the memories, the last ones, ``start`` fills: their entries mean
        nothing before the first learn (a state gives them as None).
    start, steady, learn, commit : tuple of rows
        The sections' rows (:data:`MemoryRow`).
    result : str
        The learn's value.
    checked : tuple of str
        The names a refusing learn needs finite.
    inputs : tuple of str
        The names the caller sets before a section runs, in order (their registers are
        the first ones: 0, 1, ...).
    """

    memories: tuple[tuple[str, int], ...]
    started: int
    start: tuple[MemoryRow, ...]
    steady: tuple[MemoryRow, ...]
    learn: tuple[MemoryRow, ...]
    commit: tuple[MemoryRow, ...]
    result: str
    checked: tuple[str, ...]
    inputs: tuple[str, ...] = ("e", "saturated")

    def __post_init__(self) -> None:
        object.__setattr__(self, "memories", tuple((str(m), int(n)) for m, n in self.memories))
        for part in ("start", "steady", "learn", "commit"):
            object.__setattr__(self, part, _rows(getattr(self, part)))
        object.__setattr__(self, "checked", tuple(self.checked))
        object.__setattr__(self, "inputs", tuple(str(n) for n in self.inputs))
