"""The plug-in RC's period memory as C, for :func:`controllers.export.export_c`.

:class:`~controllers.learning_rc.ReferenceRepetitiveController` is its inner PID (a lowered
kernel, written by :mod:`controllers.export`) with a period memory on the PID's reference.
This module writes that memory and the step around the PID as C: the ring buffers of the
C extension's ``PeriodMemory`` (``controllers/_ckernel.c``) as arrays of fixed size in the
state struct, and the learn, its refusal and the anti-windup's append as the Python reference
does them (:class:`controllers.period_memory.PeriodMemory`), the same IEEE operations in the
same order; a non-finite error, or one on which the learning filter overflows, is held as
``on_nonfinite="hold"`` holds it (the last error learned stands in, ``fault`` set).
"""

from __future__ import annotations

import math

from .period_memory import memory_sizes, memory_taps

__all__ = ["c_double", "memory_design", "memory_fields", "memory_functions", "memory_init"]


def c_double(x: float) -> str:
    """The double ``x`` as a C99 literal with its exact bits: hexadecimal, or ``INFINITY``,
    ``-INFINITY``, ``NAN`` (``math.h``) when it is not finite."""
    x = float(x)
    if not math.isfinite(x):
        return "INFINITY" if x > 0 else "-INFINITY" if x < 0 else "NAN"
    return x.hex()


def _array(name: str, values, kind: str = "double") -> str:
    body = ", ".join(c_double(v) if kind == "double" else str(int(v)) for v in values)
    return f"static const {kind} {name}[{max(len(values), 1)}] = {{{body or '0'}}};\n"


def _parts(rc):
    learn = rc.learning_filter
    taps = memory_taps(rc.q, rc.period, rc.lead, learn.preview)
    return learn, taps, memory_sizes(learn, taps, rc.period)


def memory_design(rc) -> list[str]:
    """The plug-in RC's numbers as lines of the files' comment block and design hash."""
    learn, taps, _ = _parts(rc)
    return [
        f"plug-in RC: period {rc.period} samples, gain kr {rc.gain!r}, lead {rc.lead}, "
        f"Q of {len(taps.q)} taps {taps.q!r}",
        f"plug-in RC learning filter (ZPETC of the closed loop): numerator "
        f"{learn.design.numerator!r}, denominator {learn.design.denominator!r}, "
        f"preview {learn.preview}",
    ]


def memory_fields(rc) -> list[str]:
    """The memory's fields of the state struct."""
    _, _, sizes = _parts(rc)
    return [
        "    /* the plug-in RC's memory: ring buffers, each full, rc_i* its oldest entry */",
        f"    double rc_v[{sizes.v}];  /* V: the period memory, v(k - 1) newest */",
        f"    double rc_le[{sizes.le}];  /* Le: the filtered errors */",
        f"    double rc_e[{sizes.e}];  /* E: the errors' preview of the learning filter */",
        f"    double rc_s[{sizes.s}];  /* S: the learning filter's sequence */",
        f"    double rc_u[{max(sizes.u, 1)}];  /* U: its past outputs */",
        "    int rc_iv, rc_ile, rc_ie, rc_is, rc_iu;",
        "    int rc_started;  /* the learning filter has taken its first error */",
        "    double rc_error;  /* the plug-in RC's last error e(k) */",
    ]


def memory_init(rc) -> list[str]:
    """The memory at rest, as statements of the init function."""
    _, _, sizes = _parts(rc)
    out = []
    for name, n in (("v", sizes.v), ("le", sizes.le), ("e", sizes.e), ("s", sizes.s)):
        out.append(f"    for (int i = 0; i < {n}; i++)\n        st->rc_{name}[i] = 0.0;\n")
    out += [
        f"    for (int i = 0; i < {max(sizes.u, 1)}; i++)\n        st->rc_u[i] = 0.0;\n",
        "    st->rc_iv = st->rc_ile = st->rc_ie = st->rc_is = st->rc_iu = 0;\n",
        "    st->rc_started = 0;\n    st->rc_error = 0.0;\n",
    ]
    return out


def memory_functions(N: str, rc) -> list[str]:
    """``N_rc(st, measurement, reference, lo, hi)``: the plug-in RC's step around the
    feedback's ``N_feedback``, with the memory's helpers and numbers before it."""
    learn, taps, sizes = _parts(rc)
    num, den, p = learn.design.numerator, learn.design.denominator, learn.preview
    nu, ns = sizes.u, sizes.s
    rest = ns - p - 1
    ring = [
        "/* r[-1 - t] of a ring buffer of n entries whose oldest is b[start] */\n",
        f"static double {N}_back(const double *b, int n, int start, int t)\n{{\n",
        "    int i = start + n - 1 - t;\n    return b[i >= n ? i - n : i];\n}\n\n",
        "/* append x, dropping the oldest entry, which is returned */\n",
        f"static double {N}_push(double *b, int n, int *start, double x)\n{{\n",
        "    double old = b[*start];\n    b[*start] = x;\n",
        "    *start = *start + 1 == n ? 0 : *start + 1;\n    return old;\n}\n\n",
        "/* take back the last append, whose dropped entry was old */\n",
        f"static void {N}_pop(double *b, int n, int *start, double old)\n{{\n",
        "    *start = *start == 0 ? n - 1 : *start - 1;\n    b[*start] = old;\n}\n\n",
    ]
    consts = [
        _array(f"{N}_rc_num", num),
        _array(f"{N}_rc_den", den),
        _array(f"{N}_rc_q", taps.q),
        _array(f"{N}_rc_vback", taps.vback, "int"),
        _array(f"{N}_rc_leback", taps.leback, "int"),
        "\n",
    ]
    push_u = f"    double u0 = {N}_push(st->rc_u, {nu}, &st->rc_iu, le);\n" if nu else ""
    pop_u = f"        {N}_pop(st->rc_u, {nu}, &st->rc_iu, u0);\n" if nu else ""
    learn_fn = [
        "/* v(k), the memory advanced by e (controllers.period_memory.PeriodMemory.learn);\n"
        " * with refuse set, a v or a filtered error that is not finite takes it back: 0. */\n",
        f"static int {N}_learn({N}_state *st, double e, int refuse, double *v, double *held)\n",
        "{\n",
        f"    double e0 = {N}_push(st->rc_e, {sizes.e}, &st->rc_ie, e), s0 = 0.0;\n",
        "    int was_started = st->rc_started;\n",
        "    if (!st->rc_started) {  /* at rest on E[0], the sequence E preceded by it */\n",
        f"        double r0 = {N}_back(st->rc_e, {sizes.e}, st->rc_ie, {p});\n",
        f"        double a = r0 * {c_double(sum(num))} / {c_double(sum(den))};\n",
        f"        for (int i = 0; i < {rest}; i++)\n            st->rc_s[i] = r0;\n",
        f"        for (int j = 0; j <= {p}; j++)\n",
        f"            st->rc_s[{rest} + j] = {N}_back(st->rc_e, {sizes.e}, st->rc_ie, {p} - j);\n",
        "        st->rc_is = 0;\n",
        f"        for (int i = 0; i < {nu}; i++)\n            st->rc_u[i] = a;\n" if nu else "",
        "        (void)a;\n" if not nu else "",
        "        st->rc_iu = 0;\n        st->rc_started = 1;\n",
        "    } else {\n",
        f"        s0 = {N}_push(st->rc_s, {ns}, &st->rc_is, e);\n    }}\n",
        "    double w = 0.0;\n",
        f"    for (int j = 0; j < {len(num)}; j++)\n",
        f"        w += {N}_rc_num[j] * {N}_back(st->rc_s, {ns}, st->rc_is, j);\n",
        f"    for (int i = 1; i < {len(den)}; i++)\n" if nu else "",
        f"        w -= {N}_rc_den[i] * {N}_back(st->rc_u, {nu}, st->rc_iu, i - 1);\n" if nu else "",
        f"    double le = w / {N}_rc_den[0];\n",
        push_u,
        f"    double le0 = {N}_push(st->rc_le, {sizes.le}, &st->rc_ile, le);\n",
        "    double h = 0.0, learned = 0.0;\n",
        f"    for (int t = 0; t < {len(taps.q)}; t++) {{\n",
        f"        double qt = {N}_rc_q[t];\n",
        f"        h += qt * {N}_back(st->rc_v, {sizes.v}, st->rc_iv, {N}_rc_vback[t] - 1);\n",
        f"        learned -= qt * {c_double(rc.gain)} * "
        f"{N}_back(st->rc_le, {sizes.le}, st->rc_ile, {N}_rc_leback[t]);\n",
        "    }\n",
        "    *v = h + learned;\n    *held = h;\n",
        "    if (refuse && !(isfinite(*v) && isfinite(le))) {\n",
        f"        {N}_pop(st->rc_le, {sizes.le}, &st->rc_ile, le0);\n",
        pop_u,
        "        if (was_started)\n",
        f"            {N}_pop(st->rc_s, {ns}, &st->rc_is, s0);\n",
        "        else\n            st->rc_started = 0;\n",
        f"        {N}_pop(st->rc_e, {sizes.e}, &st->rc_ie, e0);\n",
        "        return 0;\n    }\n",
        "    return 1;\n}\n\n",
    ]
    step = [
        "/* The plug-in RC's step: its memory shifts the feedback's reference by v(k); while\n"
        " * the feedback saturates, V keeps only its Q-filtered part. */\n",
        f"static double {N}_rc({N}_state *st, double measurement, double reference,\n"
        f"                     double lo, double hi)\n{{\n",
        "    double e = measurement - reference, v, held;\n",
        "    int fault = !(e - e == 0.0);\n",
        "    if (fault)\n        e = st->rc_error;\n",
        f"    if (!{N}_learn(st, e, !fault, &v, &held)) {{\n",
        "        fault = 1;\n        e = st->rc_error;\n",
        f"        {N}_learn(st, e, 0, &v, &held);\n    }}\n",
        f"    {N}_feedback(st, measurement, reference + v, lo, hi);\n",
        f"    {N}_push(st->rc_v, {sizes.v}, &st->rc_iv, st->saturated ? held : v);\n",
        "    st->rc_error = e;\n",
        "    st->fault = fault || st->fault;  /* the plug-in RC's own */\n",
        "    return st->applied;\n}\n\n",
    ]
    return ring + consts + learn_fn + step
