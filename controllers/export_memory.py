"""The plug-in RC's period memory as C, for :func:`controllers.export.export_c`.

:class:`~controllers.learning_rc.ReferenceRepetitiveController` is its inner PID (a lowered
kernel, written by :mod:`controllers.export`) with a period memory on the PID's reference.
This module writes that memory and the step around the PID as C from the memory's one
lowering (:func:`controllers.memory_lowering.memory_program`, which the Python reference and
the C extension's ``PeriodMemory`` run too): its memories as ring buffers of fixed size in
the state struct, each row of its sections one C statement, the learn's appends taken back
in reverse when it is refused; a non-finite error, or one on which the learning filter
overflows, is held as ``on_nonfinite="hold"`` holds it (the last error learned stands in,
``fault`` set).
"""

from __future__ import annotations

from . import memory_lowering
from .export_rows import c_double, c_row
from .kernel_lowering import lowered_rows
from .memory_lowering import LoweredMemory
from .period_memory import memory_numbers, memory_taps

__all__ = [
    "MemoryWriter",
    "c_double",
    "memory_design",
    "memory_fields",
    "memory_functions",
    "memory_init",
    "ring_functions",
]


def _lowered(rc) -> LoweredMemory:
    """The plug-in RC's memory lowered, as its run-time memory is."""
    learn = rc.learning_filter
    taps = memory_taps(rc.q, rc.period, rc.lead, learn.preview)
    return memory_lowering.memory_program(*memory_numbers(learn, taps, rc.gain, rc.period))


def memory_design(rc) -> list[str]:
    """The plug-in RC's numbers as lines of the files' comment block and design hash."""
    learn = rc.learning_filter
    q = memory_taps(rc.q, rc.period, rc.lead, learn.preview).q
    return [
        f"plug-in RC: period {rc.period} samples, gain kr {rc.gain!r}, lead {rc.lead}, "
        f"Q of {len(q)} taps {q!r}",
        f"plug-in RC learning filter (ZPETC of the closed loop): numerator "
        f"{learn.design.numerator!r}, denominator {learn.design.denominator!r}, "
        f"preview {learn.preview}",
    ]


def memory_fields(rc) -> list[str]:
    """The memory's fields of the state struct."""
    out = ["    /* the plug-in RC's memory: ring buffers, each full, rc_i* its oldest entry */"]
    out += MemoryWriter("", _lowered(rc), "rc").fields()
    out += [
        "    int rc_started;  /* the learning filter has taken its first error */",
        "    double rc_error;  /* the plug-in RC's last error e(k) */",
    ]
    return out


def memory_init(rc) -> list[str]:
    """The memory at rest, as statements of the init function."""
    out = MemoryWriter("", _lowered(rc), "rc").init()
    return [*out, "    st->rc_started = 0;\n    st->rc_error = 0.0;\n"]


def ring_functions(N: str, pop: bool = True) -> list[str]:
    """The ring buffers' helpers ``N_back`` and ``N_push`` (and ``N_pop``, with ``pop``),
    as the C of :class:`MemoryWriter`'s statements calls them."""
    out = [
        "/* r[-1 - t] of a ring buffer of n entries whose oldest is b[start] */\n",
        f"static double {N}_back(const double *b, int n, int start, int t)\n{{\n",
        "    int i = start + n - 1 - t;\n    return b[i >= n ? i - n : i];\n}\n\n",
        "/* append x, dropping the oldest entry, which is returned */\n",
        f"static double {N}_push(double *b, int n, int *start, double x)\n{{\n",
        "    double old = b[*start];\n    b[*start] = x;\n",
        "    *start = *start + 1 == n ? 0 : *start + 1;\n    return old;\n}\n\n",
    ]
    if pop:
        out += [
            "/* take back the last append, whose dropped entry was old */\n",
            f"static void {N}_pop(double *b, int n, int *start, double old)\n{{\n",
            "    *start = *start == 0 ? n - 1 : *start - 1;\n    b[*start] = old;\n}\n\n",
        ]
    return out


class MemoryWriter:
    """A lowered memory step's memories and sections as C: each memory a ring buffer of the
    state struct (``st->PREFIX_name``, its oldest entry at ``st->PREFIX_iname``), each row
    one statement, each append's dropped entry numbered.

    Parameters
    ----------
    N : str
        The C prefix of the ring helpers (:func:`ring_functions`).
    lowered : LoweredMemory
        The step.
    prefix : str
        The prefix of its fields in the state struct.
    """

    def __init__(self, N: str, lowered: LoweredMemory, prefix: str):
        self.N, self.lowered, self.prefix = N, lowered, prefix

    def ring(self, m: int) -> tuple[str, int, str]:
        """Memory m's buffer, length and index of its oldest entry, as C."""
        name, p = self.lowered.memories[m].lower(), self.prefix
        return f"st->{p}_{name}", self.lowered.sizes[m], f"st->{p}_i{name}"

    def fields(self) -> list[str]:
        """The memories' fields of the state struct."""
        lowered, p = self.lowered, self.prefix
        out = [
            f"    double {p}_{name.lower()}[{max(n, 1)}];  /* {name} */"
            for name, n in zip(lowered.memories, lowered.sizes, strict=True)
        ]
        return [*out, f"    int {', '.join(f'{p}_i{name.lower()}' for name in lowered.memories)};"]

    def init(self) -> list[str]:
        """The memories at rest (every entry zero), as statements of the init function."""
        out = []
        for m in range(len(self.lowered.sizes)):
            buf, n, start = self.ring(m)
            out.append(f"    for (int i = 0; i < {max(n, 1)}; i++)\n        {buf}[i] = 0.0;\n")
            out.append(f"    {start} = 0;\n")
        return out

    def tap(self, m: int, back: int) -> str:
        buf, n, start = self.ring(m)
        return f"{self.N}_back({buf}, {n}, {start}, {back})"

    def statements(self, section, indent: str, first: int | None = None) -> list[str]:
        """The section's rows; with ``first``, its appends keep their dropped entries in
        dropped[first], dropped[first + 1], ..."""
        at = [first]

        def push(m: int, value: str) -> str:
            buf, n, start = self.ring(m)
            call = f"{self.N}_push({buf}, {n}, &{start}, {value});"
            if at[0] is None:
                return call
            at[0] += 1
            return f"dropped[{at[0] - 1}] = {call}"

        return [f"{indent}{c_row(row, self.tap, push)}\n" for row in lowered_rows(section)]

    def undone(self, section, indent: str, first: int) -> list[str]:
        """The section's appends taken back, last first."""
        out = []
        for k, m in reversed(list(enumerate(section.pushes, first))):
            buf, n, start = self.ring(m)
            out.append(f"{indent}{self.N}_pop({buf}, {n}, &{start}, dropped[{k}]);\n")
        return out


def memory_functions(N: str, rc) -> list[str]:
    """``N_rc(st, measurement, reference, lo, hi)``: the plug-in RC's step around the
    feedback's ``N_feedback``, with its learn ``N_learn`` before it (the ring helpers,
    :func:`ring_functions`, before both)."""
    lowered = _lowered(rc)
    w = MemoryWriter(N, lowered, "rc")
    first = max(len(lowered.start.pushes), len(lowered.steady.pushes))
    finite = " && ".join(f"isfinite(r[{c}])" for c in lowered.checked) or "1"
    learn_fn = [
        "/* v(k) in r, the memory advanced by the error in r (the rows of\n"
        " * controllers.memory_lowering); with refuse set, a v or a filtered error that is not\n"
        " * finite takes it back: 0. */\n",
        f"static int {N}_learn({N}_state *st, double *r, int refuse)\n{{\n",
        f"    double dropped[{max(lowered.undo_size, 1)}] = {{0.0}};\n",
        "    int was_started = st->rc_started;\n",
        "    if (!was_started) {  /* the learning filter at rest */\n",
        *w.statements(lowered.start, "        ", 0),
        "        st->rc_started = 1;\n    } else {\n",
        *w.statements(lowered.steady, "        ", 0),
        "    }\n",
        *w.statements(lowered.learn, "    ", first),
        f"    if (refuse && !({finite})) {{\n",
        *w.undone(lowered.learn, "        ", first),
        "        if (was_started) {\n",
        *w.undone(lowered.steady, "            ", 0),
        "        } else {\n",
        *w.undone(lowered.start, "            ", 0),
        "            st->rc_started = 0;\n        }\n",
        "        return 0;\n    }\n",
        "    return 1;\n}\n\n",
    ]
    e, sat, v = lowered.e, lowered.saturated, lowered.result
    step = [
        "/* The plug-in RC's step: its memory shifts the feedback's reference by v(k); while\n"
        " * the feedback saturates, V keeps only its Q-filtered part. */\n",
        f"static double {N}_rc({N}_state *st, double measurement, double reference,\n"
        f"                     double lo, double hi)\n{{\n",
        f"    double r[{lowered.nreg}] = {{0.0}};\n",
        "    double e = measurement - reference;\n",
        "    int fault = !(e - e == 0.0);\n",
        "    if (fault)\n        e = st->rc_error;\n",
        f"    r[{e}] = e;\n",
        f"    if (!{N}_learn(st, r, !fault)) {{\n",
        f"        fault = 1;\n        e = st->rc_error;\n        r[{e}] = e;\n",
        f"        {N}_learn(st, r, 0);\n    }}\n",
        f"    {N}_feedback(st, measurement, reference + r[{v}], lo, hi);\n",
        f"    r[{sat}] = st->saturated ? 1.0 : 0.0;\n",
        *w.statements(lowered.commit, "    "),
        "    st->rc_error = e;\n",
        "    st->fault = fault || st->fault;  /* the plug-in RC's own */\n",
        "    return st->applied;\n}\n\n",
    ]
    return learn_fn + step
