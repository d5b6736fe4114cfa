"""The plug-in RC's period memory: the learning filter on the errors, the Q-weighted reads of
one period ago, the append and its anti-windup choice, in C where the extension is built.

:class:`~controllers.learning_rc.ReferenceRepetitiveController` shifts its inner loop's
reference by v(k) = Q(q) [v(k - N) - kr L e(k - N + m)]. What a step of it does to its
memory is one object's (:func:`period_memory` builds it): :meth:`PeriodMemory.learn` takes
e(k) into the errors' preview E, runs the learning filter L (a
:class:`~controllers.feedforward.ZPETCFeedforward`) on it into the filtered errors Le, and
returns v(k); :meth:`PeriodMemory.commit` then appends to the memory V what the step stores
(the Q-filtered content alone while the inner loop saturates), or :meth:`PeriodMemory.undo`
takes the learn back when the inner loop refuses the step.

:class:`PeriodMemory` is the reference, in Python with deques. Where the C extension is built
(:func:`controllers.kernel.kernel_backend`), the memory is ``controllers._ckernel.PeriodMemory``
instead: ring buffers of the same lengths. Neither writes the memory's arithmetic: both run
the one lowering of its rows (:func:`controllers.memory_lowering.memory_program`), which the
exported C (:mod:`controllers.export_memory`) is written from too, so the three do the same
IEEE operations in the same order and give the same bits
(tests/test_controllers/test_period_memory.py steps them side by side).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import NamedTuple

from . import memory_lowering
from .errors import ConfigurationError
from .feedforward import ZPETCFeedforward
from .kernel_c import c_extension, kernel_backend
from .kernel_python import compile_functions, memory_source
from .memory_lowering import MemoryNumbers

__all__ = [
    "MemorySizes",
    "MemoryTaps",
    "PeriodMemory",
    "checked_memory_state",
    "memory_numbers",
    "memory_sizes",
    "memory_taps",
    "period_memory",
]


class MemoryTaps(NamedTuple):
    """Where Q reads the memories: for each tap i of Q (q_i, i = 0 .. 2h),
    v(k) += q_i [V[-vback_i] - kr Le[-1 - leback_i]], Le's newest entry being this step's
    filtered error Le(k - p).

    Attributes
    ----------
    q : tuple of float
        Q's taps.
    vback : tuple of int
        N - i + h: how far back in V each tap reads (1 is v(k - 1)).
    leback : tuple of int
        N - i + h - m - p: how far back in Le, before its newest entry.
    """

    q: tuple[float, ...]
    vback: tuple[int, ...]
    leback: tuple[int, ...]


def memory_taps(q: Sequence[float], period: int, lead: int, preview: int) -> MemoryTaps:
    """The taps of Q (odd length 2h + 1) on a period of ``period`` samples N, with the lead
    m = ``lead`` and the learning filter's preview p = ``preview``."""
    half, N = len(q) // 2, period
    return MemoryTaps(
        tuple(float(x) for x in q),
        tuple(N - i + half for i in range(len(q))),
        tuple(N - i + half - lead - preview for i in range(len(q))),
    )


def memory_numbers(
    learn: ZPETCFeedforward, taps: MemoryTaps, gain: float, period: int
) -> MemoryNumbers:
    """The numbers of the period memory of ``learn`` (L), ``taps`` (Q's, :func:`memory_taps`)
    and the gain ``gain`` (kr) on a period of ``period`` samples, as the C extension's
    ``PeriodMemory`` and :func:`~controllers.memory_lowering.memory_program` take them."""
    sizes = memory_sizes(learn, taps, period)
    num, den = learn.design.numerator, learn.design.denominator
    return MemoryNumbers(
        tuple(num),
        tuple(den),
        sum(num),  # the rest level's ratio, as ZPETCFeedforward sums it (Python's float sum)
        sum(den),
        learn.preview,
        tuple(taps.q),
        tuple(taps.vback),
        tuple(taps.leback),
        float(gain),
        sizes.v,
        sizes.le,
    )


def _forget(dropped: float) -> None:
    """A commit's append is not taken back: its dropped entry is not kept."""


def _double(x) -> float:
    """``x`` as a float, as the C memory's ``PyFloat_AsDouble`` takes it (a string refused)."""
    if type(x) is float:
        return x
    if isinstance(x, str | bytes | bytearray):
        raise TypeError(f"must be a real number, not {type(x).__name__}")
    return float(x)


class PeriodMemory:
    """The period memory in Python: its lowered rows
    (:func:`~controllers.memory_lowering.memory_program`) run as the Python source
    :func:`~controllers.kernel_python.memory_source` writes, on deques, with the C memory's
    bits.

    Parameters
    ----------
    learn : ZPETCFeedforward
        The learning filter L, on the errors' preview e(k - p) .. e(k) (its numbers only: its
        own state is not used).
    taps : MemoryTaps
        Q's taps and their reach (:func:`memory_taps`).
    gain : float
        kr.
    period : int
        N; V holds N + h entries, Le N + h + 1.

    Raises
    ------
    ValueError
        For taps that would read outside the memories.
    """

    def __init__(self, learn: ZPETCFeedforward, taps: MemoryTaps, gain: float, period: int):
        self.sizes = memory_sizes(learn, taps, period)
        lowered = memory_lowering.memory_program(*memory_numbers(learn, taps, gain, period))
        self._lowered = lowered
        self._start, self._steady, self._learn, self._commit = compile_functions(
            memory_source(lowered), ("start", "steady", "learn", "commit"), "period memory", {}
        )
        self._r = [0.0] * lowered.nreg
        self._dropped: list[float] = []
        self.reset()

    def reset(self) -> None:
        """Every entry zero, the learning filter at rest."""
        self._m = [deque([0.0] * n, maxlen=n) for n in self._lowered.sizes]
        self._started = self._pending = False

    def learn(self, e: float, refuse: bool) -> float | None:
        """v(k), the memory advanced by the error ``e`` = e(k) (to be committed or undone).

        With ``refuse`` true, a v(k) or a filtered error that is not finite takes the learn
        back and returns None: nothing of the error enters the memory.
        """
        e = _double(e)
        if self._pending:  # a step that neither committed nor undid
            self.undo()
        lowered, r, m = self._lowered, self._r, self._m
        self._dropped = dropped = []
        r[lowered.e] = e
        self._was_started = self._started
        (self._steady if self._started else self._start)(r, m, dropped.append)
        self._started = True
        self._learn(r, m, dropped.append)
        self._pending = True
        if refuse and not all(math.isfinite(r[i]) for i in lowered.checked):
            self.undo()
            return None
        return r[lowered.result]

    def undo(self) -> None:
        """Take back the last :meth:`learn`, not yet committed."""
        if not self._pending:
            raise RuntimeError("undo() takes back a learn() not yet committed")
        lowered = self._lowered
        first = lowered.steady if self._was_started else lowered.start
        pushes = first.pushes + lowered.learn.pushes
        for memory, oldest in zip(reversed(pushes), reversed(self._dropped), strict=True):
            self._m[memory].pop()
            self._m[memory].appendleft(oldest)
        self._started, self._pending = self._was_started, False

    def commit(self, saturated: bool) -> None:
        """Append to V the last :meth:`learn`'s v(k), or, while the inner loop saturates
        (``saturated``), its Q-filtered memory alone (the anti-windup)."""
        if not self._pending:
            raise RuntimeError("commit() follows a learn()")
        self._r[self._lowered.saturated] = 1.0 if saturated else 0.0
        self._commit(self._r, self._m, _forget)
        self._pending = False

    @property
    def last(self) -> float:
        """V[-1], the last entry committed: v(k - 1)."""
        return self._m[0][-1]

    def state(self) -> tuple:
        """(V, Le, E, (S, U)): the entries, oldest first; S and U are the learning filter's,
        None before its first step."""
        parts = [tuple(m) for m in self._m]
        kept = len(parts) - self._lowered.started
        filled = parts[kept:] if self._started else [None] * (len(parts) - kept)
        return (*parts[:kept], tuple(filled))

    def load(self, v, le, e, s, u) -> None:
        """The entries as :meth:`state` gives them (checked by :func:`checked_memory_state`)."""
        self._started = s is not None
        given = (v, le, e, s, u) if self._started else (v, le, e, None, None)
        self._m = [
            deque([0.0] * n if x is None else x, maxlen=n)
            for x, n in zip(given, self._lowered.sizes, strict=True)
        ]
        self._pending = False


class MemorySizes(NamedTuple):
    """The lengths of a period memory's parts: V (N + h), Le (N + h + 1), the errors'
    preview E (p + 1), and the learning filter's planned sequence S and past outputs U
    (:class:`~controllers.feedforward.ZPETCFeedforward`'s ``memory_size`` and its
    denominator's order)."""

    v: int
    le: int
    e: int
    s: int
    u: int


def memory_sizes(learn: ZPETCFeedforward, taps: MemoryTaps, period: int) -> MemorySizes:
    """The lengths of the memory of ``learn`` and ``taps`` on a period of ``period``."""
    half = len(taps.q) // 2
    return MemorySizes(
        period + half,
        period + half + 1,
        learn.preview + 1,
        learn.memory_size,
        len(learn.design.denominator) - 1,
    )


def checked_memory_state(state, sizes: MemorySizes) -> tuple:
    """``state`` (as a memory's ``state()`` gives it) as (V, Le, E, S, U), each a tuple of
    floats of its length in ``sizes`` (S and U None together: the learning filter before its
    first step).

    The entries need not be finite: a step held on a fault (``on_nonfinite="hold"``) learns
    the last error without the finite check, and what a filter that overflowed then keeps is
    part of the state a snapshot gives back.

    Raises
    ------
    ConfigurationError
        When a part is missing, of another length, or not numbers.
    """
    try:
        v, le, e, (s, u) = state
    except (TypeError, ValueError):
        raise ConfigurationError(
            f"a period memory's state is (V, Le, E, (S, U)); got {state!r}"
        ) from None
    if (s is None) != (u is None):
        raise ConfigurationError("a period memory's S and U are both None or neither")
    parts = (("V", v), ("Le", le), ("E", e)) + ((("S", s), ("U", u)) if s is not None else ())
    out = []
    for (name, values), size in zip(parts, sizes, strict=False):
        try:
            values = tuple(float(x) for x in values)
        except (TypeError, ValueError):
            raise ConfigurationError(
                f"the memory's {name} must hold numbers; got {values!r}"
            ) from None
        if len(values) != size:
            raise ConfigurationError(
                f"the memory's {name} must hold {size} numbers; got {len(values)}"
            )
        out.append(values)
    return (*out, None, None) if s is None else tuple(out)


def period_memory(learn: ZPETCFeedforward, taps: MemoryTaps, gain: float, period: int):
    """The period memory of a plug-in RC: the C extension's where
    :func:`~controllers.kernel.kernel_backend` says ``"c"``, else :class:`PeriodMemory`.

    Parameters
    ----------
    learn : ZPETCFeedforward
        The learning filter L.
    taps : MemoryTaps
        Q's taps and their reach (:func:`memory_taps`).
    gain : float
        kr.
    period : int
        N, samples per period.

    Raises
    ------
    ValueError
        From the C extension, for taps that would read outside the memories.
    """
    if kernel_backend() != "c":
        return PeriodMemory(learn, taps, gain, period)
    return c_extension.PeriodMemory(*memory_numbers(learn, taps, gain, period))
