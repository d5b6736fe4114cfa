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
instead: ring buffers of the same lengths, the same IEEE operations in the same order, the
same bits (tests/test_controllers/test_period_memory.py steps both side by side).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import NamedTuple

from .errors import ConfigurationError
from .feedforward import ZPETCFeedforward
from .kernel_c import c_extension, kernel_backend

__all__ = [
    "MemorySizes",
    "MemoryTaps",
    "PeriodMemory",
    "checked_memory_state",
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


class PeriodMemory:
    """The period memory in Python: the reference the C one gives the bits of.

    Parameters
    ----------
    learn : ZPETCFeedforward
        The learning filter L, on the errors' preview e(k - p) .. e(k).
    taps : MemoryTaps
        Q's taps and their reach (:func:`memory_taps`).
    gain : float
        kr.
    period : int
        N; V holds N + h entries, Le N + h + 1.
    """

    def __init__(self, learn: ZPETCFeedforward, taps: MemoryTaps, gain: float, period: int):
        self._learn, self._taps, self._gain = learn, tuple(zip(*taps, strict=True)), gain
        self.sizes = memory_sizes(learn, taps, period)
        self._pending: tuple | None = None
        self.reset()

    def reset(self) -> None:
        """Every entry zero, the learning filter at rest."""
        nv, nle, ne, _, _ = self.sizes
        self._v = deque([0.0] * nv, maxlen=nv)  # v(k - 1) last
        self._le = deque([0.0] * nle, maxlen=nle)  # Le(k - p) last, after a learn
        self._e = deque([0.0] * ne, maxlen=ne)  # e(k - p) .. e(k)
        self._learn.reset()
        self._pending = None

    def learn(self, e: float, refuse: bool) -> float | None:
        """v(k), the memory advanced by the error ``e`` = e(k) (to be committed or undone).

        With ``refuse`` true, a v(k) or a filtered error that is not finite takes the learn
        back and returns None: nothing of the error enters the memory.
        """
        if self._pending is not None:  # a step that neither committed nor undid
            self.undo()
        E = self._e
        mark = (E[0], self._le[0], self._learn.mark())
        E.append(e)
        self._le.append(self._learn.step(E))
        V, LE, kr = self._v, self._le, self._gain
        held = learned = 0.0
        for qi, back, j in self._taps:
            held += qi * V[-back]
            learned -= qi * kr * LE[-1 - j]
        v = held + learned
        self._pending = (mark, v, held)
        if refuse and not (math.isfinite(v) and math.isfinite(LE[-1])):
            self.undo()
            return None
        return v

    def undo(self) -> None:
        """Take back the last :meth:`learn`, not yet committed."""
        if self._pending is None:
            raise RuntimeError("undo() takes back a learn() not yet committed")
        (e0, le0, learn), _, _ = self._pending
        for memory, oldest in ((self._e, e0), (self._le, le0)):
            memory.pop()
            memory.appendleft(oldest)
        self._learn.undo(learn)
        self._pending = None

    def commit(self, saturated: bool) -> None:
        """Append to V the last :meth:`learn`'s v(k), or, while the inner loop saturates
        (``saturated``), its Q-filtered memory alone (the anti-windup)."""
        if self._pending is None:
            raise RuntimeError("commit() follows a learn()")
        _, v, held = self._pending
        self._v.append(held if saturated else v)
        self._pending = None

    @property
    def last(self) -> float:
        """V[-1], the last entry committed: v(k - 1)."""
        return self._v[-1]

    def state(self) -> tuple:
        """(V, Le, E, (S, U)): the entries, oldest first; S and U are the learning filter's
        (:meth:`ZPETCFeedforward.state`), None before its first step."""
        return tuple(self._v), tuple(self._le), tuple(self._e), self._learn.state()

    def load(self, v, le, e, s, u) -> None:
        """The entries as :meth:`state` gives them (checked by :func:`checked_memory_state`)."""
        nv, nle, ne, _, _ = self.sizes
        self._v, self._le = deque(v, maxlen=nv), deque(le, maxlen=nle)
        self._e = deque(e, maxlen=ne)
        self._learn.load((s, u))
        self._pending = None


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
    sizes = memory_sizes(learn, taps, period)
    num, den = learn.design.numerator, learn.design.denominator
    return c_extension.PeriodMemory(
        list(num),
        list(den),
        sum(num),  # the rest level's ratio, as ZPETCFeedforward sums it (Python's float sum)
        sum(den),
        learn.preview,
        list(taps.q),
        list(taps.vback),
        list(taps.leback),
        float(gain),
        sizes.v,
        sizes.le,
    )
