"""The reference feedforward generators' steps as rows, and their one lowering.

A generator's step (:class:`~controllers.feedforward.ZPETCFeedforward`,
:class:`~controllers.feedforward.VelocityFeedforward`) is written once, as the rows of a
:class:`~controllers.memory_rows.MemorySpec` whose inputs are the reference's preview r(k)
.. r(k + p) (the names ``r0`` .. ``rp``, registers 0 .. p): ``start``, the first step after
a reset, at rest on r(k) with the whole preview entering the planned sequence S; ``steady``,
every later step, only r(k + p) entering it; ``learn``, the generator's output u_ff(k) from
S (and the ZPETC's past outputs U). It is lowered by
:func:`~controllers.memory_lowering.lower_memory`, the lowering of the period memory, into
the :class:`~controllers.memory_lowering.LoweredMemory` from which the Python generator's
step (:func:`controllers.kernel_python.memory_source`) and the exported C's ``N_offset``
(:mod:`controllers.export_feedforward`) are both written.
"""

from __future__ import annotations

from collections.abc import Sequence

from .kernel_rows import Difference, Linear
from .memory_lowering import FilterNumbers, LoweredMemory, filter_rows, lower_memory
from .memory_rows import MemorySpec, Product, Push, Quotient, Tap

__all__ = [
    "preview_inputs",
    "velocity_program",
    "velocity_spec",
    "zpetc_program",
    "zpetc_spec",
]


def preview_inputs(preview: int) -> tuple[str, ...]:
    """The names of a generator's inputs r(k) .. r(k + ``preview``): ``r0`` .. ``rp``."""
    return tuple(f"r{j}" for j in range(preview + 1))


def zpetc_spec(numerator: Sequence[float], denominator: Sequence[float], preview: int):
    """The ZPETC generator's step as rows (:class:`~controllers.memory_rows.MemorySpec`):
    the filter u_ff(k) = N(q^-1) / D(q^-1) s(k + p) on the planned sequence S
    (:func:`~controllers.memory_lowering.filter_rows`), at its first step S the preview
    preceded by r(k) at rest and U at rest, r(k) sum(N) / sum(D) (Python's float ``sum``).

    Parameters
    ----------
    numerator, denominator : sequence of float
        N and D, of q^0, q^-1, ...
    preview : int
        p, the samples of future reference the filter reads.

    Raises
    ------
    ValueError
        For a filter of no coefficients or a negative preview.
    """
    num, den, p = tuple(map(float, numerator)), tuple(map(float, denominator)), int(preview)
    if p < 0:
        raise ValueError(f"a ZPETC's preview is a count of samples; got {p}")
    inputs = preview_inputs(p)
    memories = (("S", max(len(num), p + 1)), ("U", max(len(den) - 1, 0)))
    rows = filter_rows(
        FilterNumbers(num, den, sum(num), sum(den)), inputs, inputs[p], "u", *memories
    )
    return MemorySpec(memories, 2, rows.start, rows.steady, rows.learn, (), "u", (), inputs)


def velocity_spec(coefficients: Sequence[float], dt: float) -> MemorySpec:
    """The velocity generator's step as rows: u_ff(k) = c0 s(k) + c1 (s(k + 1) - s(k - 1)) /
    (2T) + c2 (s(k + 1) - 2 s(k) + s(k - 1)) / T^2 on S = (s(k - 1), s(k)), at the first step
    (r(k), r(k)), r(k + 1) entering it at each step.

    Parameters
    ----------
    coefficients : (float, float, float)
        c0, c1, c2 (:func:`~controllers.feedforward.low_frequency_inverse`).
    dt : float
        T, the sample time.
    """
    c0, c1, c2 = (float(c) for c in coefficients)
    T = float(dt)
    learn = [
        Tap("rm", "S", 1),
        Tap("rn", "S", 0),
        Push("S", "r1"),
        Product("position", "rn", c0),
        Difference("d1", "r1", "rm"),
        Product("v1", "d1", c1),
        Quotient("velocity", "v1", 2 * T),
        Linear("d2", [(1.0, "r1"), (-2.0, "rn"), (1.0, "rm")]),
        Product("a2", "d2", c2),
        Quotient("acceleration", "a2", T * T),
        Linear("u", [(1.0, "position"), (1.0, "velocity"), (1.0, "acceleration")]),
    ]
    start = [Push("S", "r0"), Push("S", "r0")]
    return MemorySpec((("S", 2),), 1, start, (), learn, (), "u", (), preview_inputs(1))


def zpetc_program(numerator, denominator, preview: int) -> LoweredMemory:
    """The ZPETC generator's step (:func:`zpetc_spec`) lowered: what the Python generator
    runs and the exported C is written from.

    Raises
    ------
    ValueError
        For numbers the step cannot be lowered with (:func:`zpetc_spec`,
        :func:`~controllers.memory_lowering.lower_memory`).
    """
    return lower_memory(zpetc_spec(numerator, denominator, preview))


def velocity_program(coefficients, dt: float) -> LoweredMemory:
    """The velocity generator's step (:func:`velocity_spec`) lowered.

    Raises
    ------
    ValueError
        For coefficients or a sample time that are not finite, or a zero sample time.
    """
    return lower_memory(velocity_spec(coefficients, dt))
