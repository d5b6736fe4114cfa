"""The reference feedforward generator as C, for :func:`controllers.export.export_c`.

A :class:`~controllers.feedforward.ZPETCFeedforward` or
:class:`~controllers.feedforward.VelocityFeedforward` is written from its one lowering
(its ``program()``, from :mod:`controllers.feedforward_lowering`, which the Python
generator runs too): its memories
as ring buffers of the state struct (``ff_s``, ``ff_u``, ...), each row of its sections one
C statement of ``N_offset(st, future)``, the preview r(k) .. r(k + p) in its first
registers. The exported step refuses a non-finite preview before it calls ``N_offset``, and
the feedback after it never refuses: no append of the generator is taken back.
"""

from __future__ import annotations

from .export_memory import MemoryWriter

__all__ = ["feedforward_fields", "feedforward_function", "feedforward_init"]


def feedforward_fields(ff) -> list[str]:
    """The fields of the generator ``ff`` (a ZPETC or velocity feedforward) in the state
    struct."""
    lowered = ff.program()
    return [
        "    /* the feedforward's memories: ring buffers, each full, ff_i* its oldest entry */",
        *MemoryWriter("", lowered, "ff").fields(),
        "    int ff_started;  /* the feedforward has taken its first preview */",
    ]


def feedforward_init(ff) -> list[str]:
    """The generator before its first step, as statements of the init function."""
    return [*MemoryWriter("", ff.program(), "ff").init(), "    st->ff_started = 0;\n"]


def feedforward_function(N: str, ff) -> list[str]:
    """``N_offset(st, future)``: u_ff(k) from the preview ``future`` = r(k) .. r(k + p), the
    generator's memories advanced (the ring helpers, from
    :func:`~controllers.export_memory.ring_functions`, before it)."""
    lowered = ff.program()
    w = MemoryWriter(N, lowered, "ff")
    n = len(lowered.inputs)
    steady = w.statements(lowered.steady, "        ")
    return [
        "/* The feedforward's step (the rows of controllers.feedforward_lowering): u_ff(k) from\n"
        " * the preview r(k) .. r(k + p), at the first step at rest on r(k). */\n",
        f"static double {N}_offset({N}_state *st, const double *future)\n{{\n",
        f"    double r[{lowered.nreg}] = {{0.0}};\n",
        f"    for (int j = 0; j < {n}; j++)\n        r[j] = future[j];\n",
        "    if (!st->ff_started) {  /* at rest on r(k) */\n",
        *w.statements(lowered.start, "        "),
        "        st->ff_started = 1;\n",
        *(["    } else {\n", *steady, "    }\n"] if steady else ["    }\n"]),
        *w.statements(lowered.learn, "    "),
        f"    return r[{lowered.result}];\n}}\n\n",
    ]
