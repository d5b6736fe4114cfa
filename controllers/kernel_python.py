"""The Python source of kernels, and its compile.

Each kernel is written once as Python source with the coefficients inlined and every zero
term left out, then compiled (the technique the standard library's ``dataclasses`` uses for
``__init__``): a controller's step from its lowering (:func:`lowered_source`) or, for a spec
that cannot be lowered, from its rows as written (:func:`rows_source`); a plant's update
(:func:`compile_plant`); a controller and a plant fused into one closed-loop run
(:func:`compile_loop`). Every source is registered with :mod:`linecache` under a unique file
name (such as ``<NMSSRepetitiveController kernel 3>``, :func:`compile_source`), so a
traceback through a kernel shows the generated line; the entry is dropped when the compiled
function is.
"""

from __future__ import annotations

import itertools
import linecache
import math
import weakref
from collections.abc import Callable, Sequence

from .errors import NonFiniteCommandError
from .kernel_lowering import LoweredRow, LoweredStep, lowered_rows
from .kernel_rows import (
    Clip,
    KernelSpec,
    Linear,
    linear_expression,
    renamed_expression,
    rendered,
    tuple_source,
)

__all__ = [
    "SIGNALS",
    "compile_functions",
    "compile_loop",
    "compile_plant",
    "compile_source",
    "generator_source",
    "lowered_source",
    "memory_source",
    "python_row",
    "refuse_nonfinite",
    "rows_source",
    "step_namespace",
]

# The Internals a controller's step returns, from the names every controller's rows define:
# the command u, the applied command ua, the disturbance estimate mu, the intermediate
# control ut (u~ = u + mu); ``{pred}`` is the prediction's source.
SIGNALS = "(e, u, ua, ut, mu, ua != u, fault, {pred})"

# Numbers the generated sources, so that each has its own linecache entry.
_serial = itertools.count(1)


def compile_source(source: str, name: str, label: str, namespace: dict) -> Callable:
    """The function ``name`` that ``source`` defines, compiled as ``<label N>``.

    Parameters
    ----------
    source : str
        Python source defining ``name``.
    name : str
        The function returned.
    label : str
        The file name's label: a traceback through the function shows ``<label N>`` and
        the generated line (:mod:`linecache` holds the source until the function is freed).
    namespace : dict
        The function's globals (``name`` is taken out of it after the compile).
    """
    (function,) = compile_functions(source, (name,), label, namespace)
    return function


def compile_functions(
    source: str, names: Sequence[str], label: str, namespace: dict
) -> tuple[Callable, ...]:
    """The functions ``names`` that ``source`` defines, in that order, compiled as
    :func:`compile_source` compiles one (:mod:`linecache` holds the source until the first
    of them is freed)."""
    filename = f"<{label} {next(_serial)}>"
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    exec(compile(source, filename, "exec"), namespace)
    functions = tuple(namespace.pop(name) for name in names)  # freed by refcount, no cycle
    weakref.finalize(functions[0], linecache.cache.pop, filename, None).atexit = False
    return functions


def refuse_nonfinite(u: float, state: tuple[float, ...]) -> None:
    """Raise :class:`NonFiniteCommandError` unless ``u`` and every entry of ``state`` are
    finite. Called by a kernel when the sum of its command and next state is not finite: the
    entries are finite if only the sum overflowed."""
    if math.isfinite(u) and all(map(math.isfinite, state)):
        return
    bad = [i for i, x in enumerate(state) if not math.isfinite(x)]
    raise NonFiniteCommandError(
        f"non-finite command u = {u} or next state (non-finite entries {bad}); the state is "
        "unchanged"
    )


def _python_terms(name: Callable[[int], str], regs: Sequence[int], coefs: Sequence[float]) -> str:
    """A lowered sum as Python source: the terms as :func:`linear_expression` writes them."""
    return linear_expression((c, name(r)) for c, r in zip(coefs, regs, strict=True))


def _accumulated(name: Callable[[int], str], added, subtracted) -> str:
    """``0.0 + c*x ... - c*x ...``: every term a product, left to right."""
    parts = ["0.0"]
    for sign, (regs, coefs) in (("+", added), ("-", subtracted)):
        parts += [f"{sign} {c!r}*{name(r)}" for c, r in zip(coefs, regs, strict=True)]
    return " ".join(parts)


def python_row(row: LoweredRow, name: Callable[[int], str], memory: Callable[[int], str]) -> str:
    """A lowered row (:func:`~controllers.kernel_lowering.lowered_rows`) as a Python
    statement: ``name(r)`` writes register r, ``memory(m)`` memory m (a deque, oldest entry
    first; an append first hands its oldest entry to ``keep``)."""
    op, t, args = row
    if op == "push":
        m = memory(t)
        return f"keep({m}[0]); {m}.append({name(args[0])})"
    if op == "linear":
        expr = _python_terms(name, *args[0])
    elif op == "negated":
        expr = f"-({_python_terms(name, *args[0])})"
    elif op == "subtracted":
        expr = f"{name(args[0])} - ({_python_terms(name, *args[1])})"
    elif op == "difference":
        expr = f"{name(args[0])} - {name(args[1])}"
    elif op == "clip":
        x, lo, hi = (name(r) for r in args)
        expr = f"{lo} if {x} < {lo} else ({hi} if {x} > {hi} else {x})"
    elif op == "tap":
        expr = f"{memory(args[0])}[{-1 - args[1]}]"
    elif op in ("product", "quotient"):
        expr = f"{name(args[0])} {'*' if op == 'product' else '/'} {args[1]!r}"
    elif op == "accumulated":
        expr = _accumulated(name, *args)
    else:  # select
        flag, then, otherwise = (name(r) for r in args)
        expr = f"{then} if {flag} else {otherwise}"
    return f"{name(t)} = {expr}"


def lowered_source(lowered: LoweredStep) -> str:
    """The Python kernel of ``lowered``, ``kernel(s, e, lo, hi, fault)``: the source
    :func:`controllers.kernel.compile_step` compiles, written from the same instruction list
    as the C interpreter's program and the exported C (:mod:`controllers.export`)."""
    n = lowered.name
    lines = ["def kernel(s, e, lo, hi, fault):"]
    if lowered.nstate:
        lines.append(f"    {', '.join(n(i) for i in range(lowered.nstate))}, = s")
    lines += [f"    {python_row(row, n, str)}" for row in lowered_rows(lowered)]
    e, _, _, u, ua, ut, mu, pred = (n(r) for r in lowered.signals)
    lines += _epilogue(
        u,
        [n(r) for r in lowered.checked],
        tuple_source(n(r) for r in lowered.following),
        f"({e}, {u}, {ua}, {ut}, {mu}, {ua} != {u}, fault, {pred})",
    )
    return "\n".join(lines) + "\n"


def _epilogue(u: str, checked: list[str], following: str, signals: str) -> list[str]:
    """A step's last lines: the command ``u`` and the ``checked`` next-state entries summed
    once (a non-finite one makes the sum non-finite: the step refused, its state left as it
    was), the next state ``following`` stored, the ``signals`` returned as Internals."""
    return [
        f"    _z = {' + '.join([u, *checked])}",
        "    if _z - _z != 0.0:",
        f"        _refuse_nonfinite({u}, {following})",
        f"    s[:] = {following}",
        f"    return _new(Internals, {signals})",
    ]


def rows_source(spec: KernelSpec) -> str:
    """The Python kernel of ``spec`` written from its rows as they are, without lowering: the
    source :func:`controllers.kernel.compile_step` compiles for a spec
    :func:`~controllers.kernel_lowering.lower_step` refuses."""
    lines = ["def kernel(s, e, lo, hi, fault):"]
    if spec.state:
        lines.append(f"    {', '.join(spec.state)}, = s")
    lines += [f"    {row.source()}" for row in spec.rows]
    shifted = set(spec.state) - set(spec.assigned)
    entries, new = [], []
    for i, x in enumerate(spec.next_state):
        if not isinstance(x, str):
            lines.append(f"    _n{i} = {rendered(x)}")
            x = f"_n{i}"
        entries.append(x)
        if x not in shifted:
            new.append(x)
    lines += _epilogue(
        "u", new, tuple_source(entries), SIGNALS.format(pred=rendered(spec.prediction))
    )
    return "\n".join(lines) + "\n"


def step_namespace(internals_type: type) -> dict:
    """The globals of a controller step's source: ``_new`` (``tuple.__new__``), which builds
    its ``Internals`` result of type ``internals_type``, and ``_refuse_nonfinite``."""
    return {
        "_new": tuple.__new__,
        "_refuse_nonfinite": refuse_nonfinite,
        "Internals": internals_type,
    }


def compile_plant(spec: KernelSpec, lo: float, hi: float, label: str) -> tuple[str, Callable]:
    """``advance(s, u, mu) -> y``: one plant sample, input clipped to [lo, hi]."""
    lines = ["def advance(s, u, mu):", f"    {Clip('u', 'u', 'lo', 'hi').source()}"]
    if spec.state:
        lines.append(f"    {', '.join(spec.state)}, = s")
    lines += [f"    {row.source()}" for row in spec.rows]
    lines.append(f"    s[:] = {tuple_source(spec.next_state)}")
    lines.append("    return y")
    source = "\n".join(lines) + "\n"
    return source, compile_source(source, "advance", label, {"lo": lo, "hi": hi})


def compile_loop(controller: KernelSpec, plant: KernelSpec, label: str) -> tuple[str, Callable]:
    """A closed loop of a controller kernel and a plant kernel, fused into one function.

    ``run(cs, ps, rs, ms, vs, lo, hi, plo, phi) -> (columns, last)``: from controller state
    list ``cs`` and plant state list ``ps`` (both updated in place), for each sample k it
    measures y(k) + vs[k], steps the controller with reference rs[k] and limits lo/hi,
    applies its command (clipped to plo/phi) plus disturbance ms[k] to the plant.
    ``columns`` holds the lists y, u, ua, ut, mu per sample and ``last`` the signals of the
    last sample; the run stops early if y becomes non-finite.
    The arithmetic is the same, term for term, as calling the two step kernels in turn.
    """
    ren = {name: f"P_{name}" for name in (*plant.state, *plant.assigned, "y", "u", "mu")}
    pstate = tuple(ren[n] for n in plant.state)
    prows = [row.renamed(ren) for row in plant.rows]
    pnext = [renamed_expression(x, ren) for x in plant.next_state]
    measured = ren[plant.state[0]]
    lines = ["def run(cs, ps, rs, ms, vs, lo, hi, plo, phi):", "    fault = False"]
    if controller.state:
        lines.append(f"    {', '.join(controller.state)}, = cs")
    lines.append(f"    {', '.join(pstate)}, = ps")
    cols = ("y", "u", "ua", "ut", "mu")
    lines += [f"    c_{c} = []" for c in cols]
    lines += [f"    keep_{c} = c_{c}.append" for c in cols]
    lines += [
        "    last = None",
        "    for r, m, v in zip(rs, ms, vs):",
        f"        e = {measured} + v - r",
    ]
    lines += [f"        {row.source()}" for row in controller.rows]
    lines.append(f"        keep_y({measured})")
    lines += [f"        keep_{c}({c})" for c in cols[1:]]
    if controller.state:
        lines.append(
            f"        {', '.join(controller.state)}, = {tuple_source(controller.next_state)}"
        )
    lines.append(f"        {Clip(ren['u'], 'ua', 'plo', 'phi').source()}")
    lines.append(f"        {Linear(ren['mu'], [(1.0, 'm')]).source()}")
    lines += [f"        {row.source()}" for row in prows]
    lines.append(f"        {', '.join(pstate)}, = {tuple_source(pnext)}")
    lines.append(f"        if {ren['y']} - {ren['y']} != 0.0:")
    lines.append("            break")
    lines.append("    if c_u:")
    lines.append(f"        last = {SIGNALS.format(pred=rendered(controller.prediction))}")
    if controller.state:
        lines.append(f"    cs[:] = {tuple_source(controller.state)}")
    lines.append(f"    ps[:] = {tuple_source(pstate)}")
    lines.append(f"    return ({', '.join('c_' + c for c in cols)}), last")
    source = "\n".join(lines) + "\n"
    return source, compile_source(source, "run", label, {})


def memory_source(lowered) -> str:
    """The Python functions of a lowered memory step
    (:class:`~controllers.memory_lowering.LoweredMemory`), written from its instruction lists
    as the C extension's ``PeriodMemory`` and the exported C run them: ``start``, ``steady``
    and ``learn`` of ``(r, m, keep)`` and ``commit`` of ``(r, m)``, on the registers ``r`` (a
    list), the memories ``m`` (a list of deques, each full) and ``keep``, which takes each
    append's dropped entry."""
    memories = ", ".join(f"m{i}" for i in range(len(lowered.sizes)))
    lines = [f"# registers r[i]; memories {memories}: {', '.join(lowered.memories)}"]
    for part in ("start", "steady", "learn", "commit"):
        lines += [f"def {part}(r, m, keep=None):", f"    {memories}, = m"]
        rows = lowered_rows(getattr(lowered, part))
        lines += [f"    {python_row(row, lambda i: f'r[{i}]', 'm{}'.format)}" for row in rows]
        lines.append("")
    return "\n".join(lines)


def generator_source(lowered) -> str:
    """The Python functions of a feedforward generator's lowered step
    (:mod:`controllers.feedforward_lowering`), written from the instruction lists the exported
    C is written from: ``first`` (the start section, then learn) and ``later`` (the steady
    section, then learn), each of ``(m, keep, r0, ..., rp)``, with the memories ``m`` (a list
    of deques, each full), ``keep`` (which takes each append's dropped entry) and the inputs,
    returning the result. The registers are the functions' locals ``r0``, ``r1``, ..."""
    memories = ", ".join(f"m{i}" for i in range(len(lowered.sizes)))
    inputs = ", ".join(f"r{i}" for i in range(len(lowered.inputs)))
    lines = [f"# memories {memories}: {', '.join(lowered.memories)}"]
    for name, first in (("first", lowered.start), ("later", lowered.steady)):
        lines += [f"def {name}(m, keep, {inputs}):", f"    {memories}, = m"]
        for section in (first, lowered.learn):
            rows = lowered_rows(section)
            lines += [f"    {python_row(row, 'r{}'.format, 'm{}'.format)}" for row in rows]
        lines += [f"    return r{lowered.result}", ""]
    return "\n".join(lines)
