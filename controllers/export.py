"""Designed controllers as standalone C99 that a drive's firmware, a PLC's C block or a
real-time PC compiles: the bits of the Python controller, from the same instruction list.

:func:`export_c` writes a controller as a header and a source. The header declares a state
struct of fixed size, an init function and a step function; the source has the design's
numbers as ``const`` data (each a C99 hexadecimal literal, the double itself) and no heap,
no global that is not ``const`` and no dependency beyond the C standard library (``math.h``
for ``isfinite``).

The step is the controller's step. The feedback part is its kernel lowered once
(:func:`controllers.kernel.lower_step`, the program the C kernels interpret): the same sums,
term for term and in the same order, the saturation, anti-windup, observer and internal
model included. Around it, as :class:`controllers.base.LinearController` runs it with
``on_nonfinite="hold"``: a non-finite measurement, or a step that would make the command or
the state non-finite, holds the last applied command, advances the state with the model's
prediction of the error, and sets ``fault``. A controller with reference feedforward
(:class:`controllers.feedforward.FeedforwardController`, ZPETC or velocity) takes the
reference's preview r(k) .. r(k + p) and keeps the generator's memory in the state; a
non-finite preview leaves the whole state as it was, holds the last command and sets
``fault`` (the Python controller raises there).

Compile it as the project's own C is compiled, one IEEE operation per operation written:
``-ffp-contract=off`` (no fused multiply-adds; GCC's default for ISO C, not for GNU C) and
no fast math (the source refuses ``__FAST_MATH__``). Then, for the same inputs, each step's
command and state are the Python controller's to the bit
(``tests/test_controllers/test_export.py`` compiles and compares them).
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from .base import LinearController
from .errors import ConfigurationError
from .export_feedforward import feedforward_fields, feedforward_function, feedforward_init
from .export_memory import (
    memory_design,
    memory_fields,
    memory_functions,
    memory_init,
    ring_functions,
)
from .export_rows import c_double, c_row
from .feedforward import FeedforwardController, VelocityFeedforward, ZPETCFeedforward
from .kernel import LoweredStep, lower_step, lowered_rows
from .learning_rc import ReferenceRepetitiveController

__all__ = ["CExport", "ExportError", "check_exportable", "export_c"]

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,62}\Z")


class ExportError(ConfigurationError):
    """A controller that cannot be written as C, with the reason."""


@dataclass(frozen=True)
class CExport:
    """A controller written as C: ``name.h`` and ``name.c``.

    Attributes
    ----------
    name : the C prefix of every name it declares, and the files' stem.
    header, source : the files' text.
    preview : p, the reference samples ahead its step takes (0: the reference alone).
    """

    name: str
    header: str
    source: str
    preview: int

    def write(self, directory: str | Path) -> tuple[Path, Path]:
        """Write ``name.h`` and ``name.c`` into ``directory`` (made if missing); returns
        their paths."""
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        header, source = out / f"{self.name}.h", out / f"{self.name}.c"
        header.write_text(self.header, encoding="utf-8")
        source.write_text(self.source, encoding="utf-8")
        return header, source

    @property
    def driver(self) -> str:
        """A test driver's C source (``name_driver.c``, a program of its own, compiled with
        ``name.c``): it reads lines ``measurement,r(k)[,r(k + 1), ..., r(k + p)]`` from
        standard input, steps the controller once a line from rest, and prints each applied
        command with 17 significant digits (the double itself). Lines that do not start
        with a number (a CSV header) are skipped; a line with too few columns is an error."""
        n, p = self.name, self.preview
        call = "pv[0]" if p == 0 else "pv"
        return "".join(
            [
                f"/* {n}_driver: measurement,r(k)"
                + ("" if p == 0 else ",r(k+1)" if p == 1 else f",r(k+1),...,r(k+{p})")
                + " lines in, applied commands out.\n"
                f" * cc -std=c99 -O2 -ffp-contract=off {n}.c {n}_driver.c -o {n}_driver */\n",
                f'#include "{n}.h"\n\n#include <stdio.h>\n#include <stdlib.h>\n\n',
                "int main(void)\n{\n",
                f"    {n}_state st;\n    {n}_init(&st);\n",
                "    static char line[1 << 16];\n    long number = 0;\n",
                "    while (fgets(line, sizeof line, stdin) != NULL) {\n",
                "        number++;\n        char *at = line, *end;\n",
                "        double y = strtod(at, &end);\n",
                "        if (end == at)\n            continue; /* a header, or an empty line */\n",
                f"        double pv[{p + 1}];\n",
                f"        for (int j = 0; j <= {p}; j++) {{\n",
                "            at = end;\n",
                "            if (*at != ',') {\n",
                '                fprintf(stderr, "line %ld: needs %d references\\n", number, '
                f"{p + 1});\n",
                "                return 2;\n            }\n",
                "            pv[j] = strtod(at + 1, &end);\n        }\n",
                f'        printf("%.17g\\n", {n}_step(&st, y, {call}));\n',
                "    }\n    return 0;\n}\n",
            ]
        )


def _rows(lowered: LoweredStep) -> list[str]:
    """The rows as C statements on the register array r."""
    return [c_row(row, None, None) for row in lowered_rows(lowered)]


def check_exportable(controller) -> LinearController:
    """The feedback part of ``controller`` if :func:`export_c` can write it, else
    :class:`ExportError` naming why: only a compiled kernel with a fixed design (the NMSS,
    minimal and PID kinds) or the plug-in RC around one, alone or with ZPETC or velocity
    feedforward. For the plug-in RC its inner kernel is returned."""
    inner = controller.inner if isinstance(controller, FeedforwardController) else controller
    if isinstance(inner, ReferenceRepetitiveController):
        inner = inner.inner
    if not isinstance(inner, LinearController) or "step" in inner.__dict__:
        raise ExportError(
            f"a {type(inner).__name__} cannot be written as C: only controllers whose step is "
            "a compiled kernel (controllers.base.LinearController: the NMSS, minimal and PID "
            "kinds) or the plug-in RC around one, with or without ZPETC or velocity "
            "feedforward, can"
        )
    if hasattr(inner, "set_period"):
        raise ExportError(
            f"a {type(inner).__name__} follows the task's period at run time (it re-designs "
            "its internal model when the belt's speed changes), which a C step of fixed "
            "numbers cannot do (a scenario whose belt runs steady exports its fixed design)"
        )
    ff = controller.feedforward if isinstance(controller, FeedforwardController) else None
    if ff is not None and not isinstance(ff, ZPETCFeedforward | VelocityFeedforward):
        raise ExportError(f"feedforward {type(ff).__name__} cannot be written as C")
    return inner


def _comment(lines: list[str]) -> str:
    body = []
    for line in lines:
        body.append((" * " + line.replace("*/", "* /")).rstrip())
    return "/*\n" + "\n".join(body) + "\n */\n"


def export_c(controller, name: str, *, design: Mapping[str, object] | None = None) -> CExport:
    """``controller`` as standalone C99 (see the module's notes).

    Parameters
    ----------
    controller : LinearController, ReferenceRepetitiveController or FeedforwardController
        A designed controller: its kernel (the NMSS, minimal or PID kinds) or the plug-in RC
        around one (its period memory written by :mod:`controllers.export_memory`), alone or
        with ZPETC or velocity feedforward.
    name : str
        The C identifier that prefixes every declared name (``NAME_state``, ``NAME_init``,
        ``NAME_step``) and names the files.
    design : mapping, optional
        What the controller was designed from (model, weights, harmonics, period, limits,
        margins), written line by line into the files' comment block.

    Raises
    ------
    ExportError
        For a controller of another class, a name that is not a C identifier, or a kernel
        that cannot be lowered.
    """
    if not isinstance(name, str) or not _IDENTIFIER.match(name):
        raise ExportError(
            f"the name must be a C identifier of at most 63 characters (a letter or _, then "
            f"letters, digits or _); got {name!r}"
        )
    inner = check_exportable(controller)
    lowered = lower_step(inner.kernel_spec)
    if lowered is None:
        raise ExportError(f"the kernel of this {type(inner).__name__} cannot be lowered")
    ff = controller.feedforward if isinstance(controller, FeedforwardController) else None
    outer = controller.inner if ff is not None else controller
    rc = outer if isinstance(outer, ReferenceRepetitiveController) else None
    preview = 0 if ff is None else ff.preview
    limits = controller.limits
    held = limits.clip(0.0)
    e_reg, lo_reg, hi_reg, u, ua, ut, mu, pred = lowered.signals
    n, N = lowered.nstate, name

    # -- the header --------------------------------------------------------------------
    fields = [
        f"    double s[{max(n, 1)}];  /* the feedback's state: past errors, commands, estimates */"
    ]
    fields += [
        "    /* the feedback's last step (controllers.Internals) */",
        "    double e, u, applied, ut, mu, pred;",
        "    int saturated, fault;",
    ]
    if rc is not None:
        fields += memory_fields(rc)
    if ff is not None:
        fields += [
            "    /* the whole controller's last step: the feedback's and the feedforward's */",
            "    double out_u, out_applied, out_ut, uff;",
            "    int out_saturated, out_fault;",
        ]
        fields += feedforward_fields(ff)
    if ff is None:
        step_decl = f"double {N}_step({N}_state *st, double measurement, double reference)"
        step_doc = [
            "One sample: the measurement y(k) and the reference r(k) in, the applied command",
            "u_act(k) out (also in st->applied).",
        ]
    else:
        step_decl = (
            f"double {N}_step({N}_state *st, double measurement, "
            f"const double preview[{N.upper()}_PREVIEW + 1])"
        )
        step_doc = [
            "One sample: the measurement y(k) and the reference's preview r(k) .. r(k + p)",
            "in, the applied command u_act(k) out (also in st->out_applied).",
        ]
    stamp = hashlib.sha256()
    zpetc = getattr(ff, "design", None)  # a ZPETC feedforward's filter
    numerator = getattr(zpetc, "numerator", ())
    denominator = getattr(zpetc, "denominator", ())
    for part in (repr(lowered), repr(limits), repr(preview), repr(numerator)):
        stamp.update(part.encode())
    rc_lines = [] if rc is None else memory_design(rc)
    for part in (repr(denominator), repr(getattr(ff, "coefficients", ())), *rc_lines):
        stamp.update(part.encode())
    about = [
        f"{N}: a controller designed with gantry-rc, as standalone C99.",
        "",
        *(f"{k}: {v}" for k, v in (design or {}).items()),
        f"limits: {limits.lower!r} .. {limits.upper!r} (applied command)",
        f"sample period: {controller.dt!r} s",
        f"feedforward: {'none' if ff is None else ff.kind} (preview {preview})",
        *rc_lines,
        "non-finite values: held (the last command kept, fault set), as on_nonfinite='hold';"
        f" the Python controller's policy: {inner.on_nonfinite}",
        f"design hash (sha256 of the numbers below): {stamp.hexdigest()}",
        "",
        "Compile with -ffp-contract=off and without fast math: each step then gives the",
        "Python controller's bits. No heap, no writable global, only the C standard library.",
    ]
    guard = f"{N.upper()}_H"
    header = "".join(
        [
            _comment(about),
            f"#ifndef {guard}\n#define {guard}\n\n",
            f"#define {N.upper()}_PREVIEW {preview}\n\n" if ff is not None else "",
            "typedef struct {\n",
            "\n".join(fields),
            f"\n}} {N}_state;\n\n",
            "/* The state at rest: every past value zero, the command at rest. */\n",
            f"void {N}_init({N}_state *st);\n\n",
            "/* " + " ".join(step_doc) + " */\n",
            f"{step_decl};\n\n",
            f"#endif /* {guard} */\n",
        ]
    )

    # -- the source --------------------------------------------------------------------
    rows = "\n".join(f"    {r}" for r in _rows(lowered))
    z = " + ".join(f"r[{x}]" for x in (u, *lowered.checked))
    nonfinite = " || ".join(f"!isfinite(r[{x}])" for x in (u, *lowered.following))
    write_state = "\n".join(f"    s[{i}] = r[{x}];" for i, x in enumerate(lowered.following))
    src = [
        _comment(about),
        f'#include "{N}.h"\n\n#include <math.h>\n\n',
        "#if defined(__FAST_MATH__)\n",
        f'#error "{N}.c must be compiled without fast math: its bits are IEEE double\'s"\n',
        "#endif\n\n",
        f"static const double {N}_lower = {c_double(limits.lower)};\n",
        f"static const double {N}_upper = {c_double(limits.upper)};\n\n",
        "/* The feedback's kernel: the state s advanced in place, or left as it was (0 returned)\n"
        " * when the command or the next state would not be finite. */\n",
        f"static int {N}_kernel({N}_state *st, double e, double lo, double hi, int fault)\n{{\n",
        f"    double r[{lowered.nreg}] = {{0.0}};\n",
        f"    double *s = st->s;\n    for (int i = 0; i < {n}; i++)\n        r[i] = s[i];\n"
        if n
        else "",
        f"    r[{e_reg}] = e;\n    r[{lo_reg}] = lo;\n    r[{hi_reg}] = hi;\n",
        rows + "\n",
        f"    double z = {z};\n",
        f"    if (!(z - z == 0.0) && ({nonfinite}))\n        return 0;\n",
        write_state + "\n" if n else "",
        f"    st->e = e;\n    st->u = r[{u}];\n    st->applied = r[{ua}];\n",
        f"    st->ut = r[{ut}];\n    st->mu = r[{mu}];\n    st->pred = r[{pred}];\n",
        f"    st->saturated = r[{ua}] != r[{u}];\n    st->fault = fault;\n",
        "    return 1;\n}\n\n",
        "/* The feedback's step within [lo, hi]; a non-finite value holds its last command. */\n",
        f"static double {N}_feedback({N}_state *st, double measurement, double reference,\n"
        f"                           double lo, double hi)\n{{\n",
        "    double e = measurement - reference;\n",
        f"    if (e - e == 0.0 && {N}_kernel(st, e, lo, hi, 0))\n        return st->applied;\n",
        "    double held = st->applied, pred = st->pred, mu = st->mu;\n",
        f"    if (!{N}_kernel(st, pred, held, held, 1)) {{\n",
        "        st->e = pred;\n        st->u = st->applied = held;\n",
        "        st->ut = held + mu;\n        st->mu = mu;\n        st->pred = pred;\n",
        "        st->saturated = 0;\n        st->fault = 1;\n    }\n",
        "    return st->applied;\n}\n\n",
        f"void {N}_init({N}_state *st)\n{{\n",
        f"    for (int i = 0; i < {max(n, 1)}; i++)\n        st->s[i] = 0.0;\n",
        "    st->e = st->mu = st->pred = 0.0;\n",
        f"    st->u = st->applied = st->ut = {c_double(held)};\n",
        "    st->saturated = st->fault = 0;\n",
        *([] if rc is None else memory_init(rc)),
    ]
    # the feedback the step calls: the kernel's, or the plug-in RC's around it
    feedback = f"{N}_feedback" if rc is None else f"{N}_rc"
    rc_source = [] if rc is None else memory_functions(N, rc)
    if rc is not None or ff is not None:  # the memories' ring buffers (N_pop: the RC's undo)
        rc_source = [*ring_functions(N, pop=rc is not None), *rc_source]
    if ff is None:
        src += [
            "}\n\n",
            *rc_source,
            f"{step_decl}\n{{\n",
            f"    return {feedback}(st, measurement, reference, {N}_lower, {N}_upper);\n}}\n",
        ]
    else:
        src += [
            f"    st->out_u = st->out_applied = st->out_ut = {c_double(held)};\n",
            "    st->uff = 0.0;\n    st->out_saturated = st->out_fault = 0;\n",
            *feedforward_init(ff),
            "}\n\n",
            *rc_source,
            *feedforward_function(N, ff),
            f"{step_decl}\n{{\n",
            f"    for (int j = 0; j <= {preview}; j++) {{\n",
            "        if (!isfinite(preview[j])) {  /* refused: the state as it was */\n",
            "            st->out_fault = 1;\n            return st->out_applied;\n",
            "        }\n    }\n",
            f"    double uff = {N}_offset(st, preview);\n",
            f"    {feedback}(st, measurement, preview[0], {N}_lower - uff, {N}_upper - uff);\n",
            "    double a = st->applied + uff;\n",
            f"    st->out_applied = a < {N}_lower ? {N}_lower : a > {N}_upper ? {N}_upper : a;\n",
            "    st->out_u = st->u + uff;\n    st->out_ut = st->ut + uff;\n    st->uff = uff;\n",
            "    st->out_saturated = st->saturated;\n    st->out_fault = st->fault;\n",
            "    return st->out_applied;\n}\n",
        ]
    return CExport(N, header, "".join(src), preview)
