"""Straight-line Python kernels compiled from design matrices.

A linear controller's step (and a transfer-function plant's update) is a fixed sequence of
weighted sums. Rather than matrix products over mostly-zero, tiny arrays, each is written
once as Python source with the coefficients inlined and every zero term left out, then
compiled (the technique the standard library's ``dataclasses`` uses for ``__init__``). The
paper's shifting data vector becomes a renaming of locals: no allocation, no per-step
matrix work.

A :class:`KernelSpec` describes one sample as structured rows, never as text. A sum is a
tuple of ``(coefficient, name)`` terms, written with ``repr`` of each float coefficient
(which round-trips exactly), unit coefficients bare, zero terms dropped and ``0.0`` when no
term is left. Each row is one statement:

=================================  =========================================================
row                                statement
=================================  =========================================================
``Linear(t, terms)``               ``t = c1*x1 + c2*x2 + ...``
``Subtracted(t, terms, base=b)``   ``t = b - (c1*x1 + ...)``; without a base ``t = -(...)``
``Difference(t, a, b)``            ``t = a - b``
``Clip(t, x, lo, hi)``             ``t = lo if x < lo else (hi if x > hi else x)``
=================================  =========================================================

The next state and a controller's prediction are expressions: a name, a sum, or a
:class:`Grouped` sum (written in parentheses). Fusing a controller and a plant renames the
plant's names row by row.

:func:`compile_step` turns a spec into a one-step function, :func:`compile_plant` into a
plant update and :func:`compile_loop` fuses a controller and a plant into one closed-loop
run. Every generated source is registered with :mod:`linecache` under a unique file name
(such as ``<NMSSRepetitiveController kernel 3>``), so a traceback through a kernel shows
the generated line; the entry is dropped when the compiled function is.
"""

from __future__ import annotations

import itertools
import keyword
import linecache
import math
import os
import weakref
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass

from .errors import NonFiniteCommandError

try:  # the step kernels in C, where the extension was built (setup.py)
    from . import _ckernel
except ImportError:  # pragma: no cover - a build without a C compiler
    _ckernel = None

__all__ = [
    "OPCODES",
    "Clip",
    "Difference",
    "Grouped",
    "KernelSpec",
    "Linear",
    "LoweredStep",
    "Subtracted",
    "compile_loop",
    "compile_plant",
    "compile_step",
    "kernel_backend",
    "linear_expression",
    "lower_step",
]

Terms = tuple[tuple[float, str], ...]

# Names every controller's rows define: the command u, the applied command ua, the
# disturbance estimate mu, the intermediate control ut (u~ = u + mu).
_SIGNALS = "(e, u, ua, ut, mu, ua != u, fault, {pred})"

# Numbers the generated sources, so that each has its own linecache entry.
_serial = itertools.count(1)


def _terms(pairs: Iterable[tuple[float, str]]) -> Terms:
    return tuple((float(c), name) for c, name in pairs)


def _renamed(terms: Terms, names: Mapping[str, str]) -> Terms:
    return tuple((c, names.get(name, name)) for c, name in terms)


def linear_expression(pairs: Iterable[tuple[float, str]]) -> str:
    """Python source of sum(c * name) over (c, name) pairs, leaving out zero coefficients.

    Coefficients are written with ``repr`` of a Python float, which round-trips exactly.
    """
    terms = []
    for c, name in pairs:
        c = float(c)
        if c == 0.0:
            continue
        if c == 1.0:
            terms.append(name)
        elif c == -1.0:
            terms.append(f"-{name}")
        else:
            terms.append(f"{c!r}*{name}")
    return " + ".join(terms) if terms else "0.0"


@dataclass(frozen=True)
class Linear:
    """The row ``target = c1*x1 + c2*x2 + ...``.

    Parameters
    ----------
    target : str
        Name assigned.
    terms : iterable of (float, str)
        The ``(c, x)`` pairs, stored as a tuple of (float, str).
    """

    target: str
    terms: Terms

    def __post_init__(self) -> None:
        object.__setattr__(self, "terms", _terms(self.terms))

    def source(self) -> str:
        """The statement, without indentation."""
        return f"{self.target} = {linear_expression(self.terms)}"

    def renamed(self, names: Mapping[str, str]) -> Linear:
        """The same row with every name found in ``names`` replaced."""
        return Linear(names.get(self.target, self.target), _renamed(self.terms, names))


@dataclass(frozen=True)
class Subtracted:
    """The row ``target = base - (c1*x1 + ...)``, or ``target = -(c1*x1 + ...)`` when
    ``base`` is None: the sum is formed first, then subtracted (an innovation, a negated
    sum).

    Parameters
    ----------
    target : str
        Name assigned.
    terms : iterable of (float, str)
        The ``(c, x)`` pairs of the subtracted sum.
    base : str, optional
        Name the sum is subtracted from.
    """

    target: str
    terms: Terms
    base: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "terms", _terms(self.terms))

    def source(self) -> str:
        """The statement, without indentation."""
        group = f"({linear_expression(self.terms)})"
        if self.base is None:
            return f"{self.target} = -{group}"
        return f"{self.target} = {self.base} - {group}"

    def renamed(self, names: Mapping[str, str]) -> Subtracted:
        """The same row with every name found in ``names`` replaced."""
        base = None if self.base is None else names.get(self.base, self.base)
        return Subtracted(names.get(self.target, self.target), _renamed(self.terms, names), base)


@dataclass(frozen=True)
class Difference:
    """The row ``target = left - right`` (e.g. u = u~ - mu^)."""

    target: str
    left: str
    right: str

    def source(self) -> str:
        """The statement, without indentation."""
        return f"{self.target} = {self.left} - {self.right}"

    def renamed(self, names: Mapping[str, str]) -> Difference:
        """The same row with every name found in ``names`` replaced."""
        return Difference(*(names.get(n, n) for n in (self.target, self.left, self.right)))


@dataclass(frozen=True)
class Clip:
    """The row ``target = lo if value < lo else (hi if value > hi else value)``: saturation
    of ``value`` to the limits held by the names ``lo`` and ``hi``."""

    target: str
    value: str
    lo: str
    hi: str

    def source(self) -> str:
        """The statement, without indentation."""
        t, x, lo, hi = self.target, self.value, self.lo, self.hi
        return f"{t} = {lo} if {x} < {lo} else ({hi} if {x} > {hi} else {x})"

    def renamed(self, names: Mapping[str, str]) -> Clip:
        """The same row with every name found in ``names`` replaced."""
        return Clip(*(names.get(n, n) for n in (self.target, self.value, self.lo, self.hi)))


Row = Linear | Subtracted | Difference | Clip


@dataclass(frozen=True)
class Grouped:
    """A sum written in parentheses, ``(c1*x1 + ...)``, as a next-state entry."""

    terms: Terms

    def __post_init__(self) -> None:
        object.__setattr__(self, "terms", _terms(self.terms))


Expression = str | Terms | Grouped


def _expression(value) -> Expression:
    """A name, a :class:`Grouped` sum, or any iterable of (c, x) pairs as a sum."""
    return value if isinstance(value, str | Grouped) else _terms(value)


def _render(expr: Expression) -> str:
    if isinstance(expr, str):
        return expr
    if isinstance(expr, Grouped):
        return f"({linear_expression(expr.terms)})"
    return linear_expression(expr)


def _rename(expr: Expression, names: Mapping[str, str]) -> Expression:
    if isinstance(expr, str):
        return names.get(expr, expr)
    if isinstance(expr, Grouped):
        return Grouped(_renamed(expr.terms, names))
    return _renamed(expr, names)


@dataclass(frozen=True)
class KernelSpec:
    """One sample of a linear state machine, as structured rows.

    Attributes
    ----------
    state : tuple of str
        Names of the state variables, in the order of the state list.
    rows : tuple of Linear, Subtracted, Difference or Clip
        Statements computing from the state, the input and the limits ``lo``/``hi``; for a
        controller the input is ``e`` and the rows define ``u, ua, mu, ut``; for a plant the
        inputs are ``u`` and ``mu`` and the rows define ``y``.
    next_state : tuple of expressions
        The next state, same length as ``state``: each a name, a sum (an iterable of
        ``(c, x)`` pairs) or a :class:`Grouped` sum.
    prediction : expression
        Controller: the model's prediction of the next error (default ``0.0``).
    """

    state: tuple[str, ...]
    rows: tuple[Row, ...]
    next_state: tuple[Expression, ...]
    prediction: Expression = ()

    def __post_init__(self) -> None:
        if len(self.state) != len(self.next_state):
            raise ValueError(
                f"kernel has {len(self.state)} states but {len(self.next_state)} next-state "
                "expressions"
            )
        object.__setattr__(self, "state", tuple(self.state))
        object.__setattr__(self, "rows", tuple(self.rows))
        object.__setattr__(self, "next_state", tuple(_expression(x) for x in self.next_state))
        object.__setattr__(self, "prediction", _expression(self.prediction))

    @property
    def assigned(self) -> tuple[str, ...]:
        """Names the rows assign, in order."""
        return tuple(row.target for row in self.rows)


def _tuple(exprs: Iterable[Expression]) -> str:
    parts = [_render(x) for x in exprs]
    return f"({', '.join(parts)},)" if parts else "()"


def _compile(source: str, name: str, label: str, namespace: dict) -> Callable:
    """Compile ``source`` as ``<label N>``, registered with linecache, and return ``name``."""
    filename = f"<{label} {next(_serial)}>"
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    exec(compile(source, filename, "exec"), namespace)
    function = namespace.pop(name)  # no cycle through its own globals: freed by refcount
    weakref.finalize(function, linecache.cache.pop, filename, None).atexit = False
    return function


def _refuse_nonfinite(u: float, state: tuple[float, ...]) -> None:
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


# The environment variable that selects the kernels: "c" (the default, where the extension
# controllers._ckernel was built) or "python" (the generated Python kernels). Both give the
# same bits (tests/test_controllers/test_ckernel.py).
KERNELS_VARIABLE = "GANTRY_KERNELS"
KERNEL_BACKENDS = ("c", "python")


def kernel_backend() -> str:
    """The kernels :func:`compile_step` builds now: ``"c"`` where the C extension is built
    and :data:`KERNELS_VARIABLE` does not say ``"python"``, else ``"python"``."""
    asked = os.environ.get(KERNELS_VARIABLE, "c")
    if asked not in KERNEL_BACKENDS:
        shown = repr(asked) if len(asked) <= 40 else f"{asked[:40]!r}... ({len(asked)} characters)"
        raise ValueError(
            f"{KERNELS_VARIABLE}={shown} is not a kernel backend; use one of "
            f"{', '.join(KERNEL_BACKENDS)}"
        )
    return "c" if asked == "c" and _ckernel is not None else "python"


# Names the generated source gives its own meaning: a spec that states or assigns one is
# compiled as Python only.
_RESERVED = frozenset({"e", "lo", "hi", "s", "fault", "Internals"})


@dataclass(frozen=True)
class LoweredStep:
    """A controller step (a :class:`KernelSpec`) as one instruction list over registers: what
    the C extension interprets and what :mod:`controllers.export` writes as C, the same sums
    term for term as the Python source of :func:`compile_step`.

    Registers 0 .. nstate - 1 hold the state, then ``e``, ``lo`` and ``hi``, then each row's
    target and each intermediate sum. ``code`` is a sequence of rows, each an operation
    (:data:`OPCODES`) and its target register, then: for a sum (linear, negated), its count of
    terms and their registers (the coefficients, in order, in ``coef``); for a subtraction,
    the base register before the sum; for a difference, the left and right registers; for a
    clip, the value's, the lower bound's and the upper bound's.

    Attributes
    ----------
    nstate, nreg : the state's length and the registers in all.
    code, coef : the rows, and the sums' coefficients in the order the rows read them.
    signals : the registers of e, lo, hi, u, ua, ut, mu and the predicted error.
    following : the register of each next-state entry.
    checked : the registers the finite check adds to u (the next state's new entries).
    names : each register's name in the spec (the state's, ``e``, ``lo``, ``hi``, the rows'
        targets), or ``""`` for an intermediate sum.
    """

    nstate: int
    nreg: int
    code: tuple[int, ...]
    coef: tuple[float, ...]
    signals: tuple[int, ...]
    following: tuple[int, ...]
    checked: tuple[int, ...]
    names: tuple[str, ...] = ()  # each register's name in the spec ("" for a sum's own)

    def name(self, reg: int) -> str:
        """Register ``reg``'s name in the Python source: the spec's, or ``_t<reg>``."""
        given = self.names[reg] if reg < len(self.names) else ""
        return given or f"_t{reg}"


# The operations of a LoweredStep's rows (controllers/_ckernel.c has the same numbers).
OPCODES = {"linear": 0, "subtracted": 1, "negated": 2, "difference": 3, "clip": 4}
_OP = {
    Linear: OPCODES["linear"],
    Subtracted: OPCODES["subtracted"],
    Difference: OPCODES["difference"],
    Clip: OPCODES["clip"],
}
_NEGATED = OPCODES["negated"]


def lower_step(spec: KernelSpec) -> LoweredStep | None:
    """``spec`` flattened into registers and rows (:class:`LoweredStep`); None when the
    source would use a name before assigning it (the Python kernel then fails the same way
    at run time), names a state or a row like an argument, the state list or a generated name
    (the source rebinds them), or has a coefficient that is not finite."""
    names = [*spec.state, *spec.assigned]
    if any(
        n in _RESERVED or n.startswith("_") or not n.isidentifier() or keyword.iskeyword(n)
        for n in names
    ):
        return None
    reg: dict[str, int] = {name: i for i, name in enumerate(spec.state)}
    if len(reg) != len(spec.state):
        return None  # a state named twice: the source's own unpacking
    for name in ("e", "lo", "hi"):
        reg[name] = len(reg)
    code: list[int] = []
    coef: list[float] = []
    size = [len(reg)]

    def target(name: str) -> int:
        if name not in reg:
            reg[name] = size[0]
            size[0] += 1
        return reg[name]

    def fresh() -> int:
        size[0] += 1
        return size[0] - 1

    def terms(pairs: Terms) -> bool:
        kept = [(c, name) for c, name in pairs if c != 0.0]  # as linear_expression drops them
        if any(name not in reg or not math.isfinite(c) for c, name in kept):
            return False  # a name not yet assigned, or written as inf or nan (undefined)
        code.append(len(kept))
        for c, name in kept:
            code.append(reg[name])
            coef.append(c)
        return True

    def expression(expr: Expression) -> int | None:
        if isinstance(expr, str):
            return reg.get(expr)
        pairs = expr.terms if isinstance(expr, Grouped) else expr
        t = fresh()
        code.extend((_OP[Linear], t))
        return t if terms(pairs) else None

    for row in spec.rows:
        if isinstance(row, Linear):
            at = len(code)
            code.extend((_OP[Linear], -1))
            if not terms(row.terms):
                return None
            code[at + 1] = target(row.target)
        elif isinstance(row, Subtracted):
            at = len(code)
            if row.base is None:
                code.extend((_NEGATED, -1))
            else:
                if row.base not in reg:
                    return None
                code.extend((_OP[Subtracted], -1, reg[row.base]))
            if not terms(row.terms):
                return None
            code[at + 1] = target(row.target)
        elif isinstance(row, Difference):
            if row.left not in reg or row.right not in reg:
                return None
            left, right = reg[row.left], reg[row.right]
            code.extend((_OP[Difference], target(row.target), left, right))
        else:
            names = (row.value, row.lo, row.hi)
            if any(n not in reg for n in names):
                return None
            value, lo, hi = (reg[n] for n in names)
            code.extend((_OP[Clip], target(row.target), value, lo, hi))
    if any(n not in reg for n in ("u", "ua", "ut", "mu")):
        return None
    shifted = set(spec.state) - set(spec.assigned)
    following, checked = [], []
    for x in spec.next_state:
        r = expression(x)
        if r is None:
            return None
        following.append(r)
        if not (isinstance(x, str) and x in shifted):
            checked.append(r)
    pred = expression(spec.prediction)
    if pred is None:
        return None
    signals = (reg["e"], reg["lo"], reg["hi"], reg["u"], reg["ua"], reg["ut"], reg["mu"], pred)
    names = [""] * size[0]
    for name, r in reg.items():
        names[r] = name
    return LoweredStep(
        len(spec.state),
        size[0],
        tuple(code),
        tuple(coef),
        signals,
        tuple(following),
        tuple(checked),
        tuple(names),
    )


def _python_terms(lowered: LoweredStep, regs: Sequence[int], coefs: Sequence[float]) -> str:
    """A lowered sum as Python source: the terms as :func:`linear_expression` writes them."""
    return linear_expression((c, lowered.name(r)) for c, r in zip(coefs, regs, strict=True))


def lowered_rows(lowered: LoweredStep):
    """The rows of ``lowered`` decoded, in order: ``(operation, target, operands)`` with
    ``operands`` the base, left, right, value, lo and hi registers as the operation takes
    them and, for a sum, ``(registers, coefficients)``."""
    code, coef = lowered.code, lowered.coef
    pc = pk = 0
    ops = {v: k for k, v in OPCODES.items()}

    def summed():
        nonlocal pc, pk
        n = code[pc]
        regs, coefs = code[pc + 1 : pc + 1 + n], coef[pk : pk + n]
        pc, pk = pc + 1 + n, pk + n
        return regs, coefs

    while pc < len(code):
        op, t = ops[code[pc]], code[pc + 1]
        pc += 2
        if op in ("linear", "negated"):
            yield op, t, (summed(),)
        elif op == "subtracted":
            base = code[pc]
            pc += 1
            yield op, t, (base, summed())
        elif op == "difference":
            yield op, t, (code[pc], code[pc + 1])
            pc += 2
        else:
            yield op, t, (code[pc], code[pc + 1], code[pc + 2])
            pc += 3


def lowered_source(lowered: LoweredStep) -> str:
    """The Python kernel of ``lowered``, ``kernel(s, e, lo, hi, fault)``: the source
    :func:`compile_step` compiles, written from the same instruction list as the C
    interpreter's program and the exported C (:mod:`controllers.export`)."""
    n = lowered.name
    lines = ["def kernel(s, e, lo, hi, fault):"]
    if lowered.nstate:
        lines.append(f"    {', '.join(n(i) for i in range(lowered.nstate))}, = s")
    for op, t, args in lowered_rows(lowered):
        if op == "linear":
            expr = _python_terms(lowered, *args[0])
        elif op == "negated":
            expr = f"-({_python_terms(lowered, *args[0])})"
        elif op == "subtracted":
            expr = f"{n(args[0])} - ({_python_terms(lowered, *args[1])})"
        elif op == "difference":
            expr = f"{n(args[0])} - {n(args[1])}"
        else:
            x, lo, hi = (n(r) for r in args)
            expr = f"{lo} if {x} < {lo} else ({hi} if {x} > {hi} else {x})"
        lines.append(f"    {n(t)} = {expr}")
    e, _, _, u, ua, ut, mu, pred = (n(r) for r in lowered.signals)
    following = _tuple(n(r) for r in lowered.following)
    lines += [
        f"    _z = {' + '.join([u, *(n(r) for r in lowered.checked)])}",
        "    if _z - _z != 0.0:",
        f"        _refuse_nonfinite({u}, {following})",
        f"    s[:] = {following}",
        f"    return _new(Internals, ({e}, {u}, {ua}, {ut}, {mu}, {ua} != {u}, fault, {pred}))",
    ]
    return "\n".join(lines) + "\n"


def _program(lowered: LoweredStep, internals_type: type, python: Callable):
    """``lowered`` (:func:`lower_step`) as the C extension's program. Inputs that are not
    floats, or a state that is not a list of floats, are handed to ``python``, the Python
    kernel."""
    program = _ckernel.Program(
        lowered.nstate,
        lowered.nreg,
        list(lowered.code),
        list(lowered.coef),
        lowered.signals,
        list(lowered.following),
        list(lowered.checked),
        internals_type,
        _refuse_nonfinite,
        python,
    )
    return program.step


def _tuple_new_builds(internals_type) -> bool:
    """Whether ``tuple.__new__(internals_type, ...)``, as the kernel builds its result, is
    allowed (tried once, on an empty tuple): a tuple subclass that is built by
    ``tuple.__new__``, such as a NamedTuple (:class:`controllers.base.Internals`). For any other
    type (``os.stat_result``, which has its own ``__new__``, or not a tuple type at all) the
    Python kernel runs, and raises as ``tuple.__new__`` does."""
    try:
        tuple.__new__(internals_type, ())
    except TypeError:
        return False
    return True


def compile_step(spec: KernelSpec, internals_type: type, label: str) -> tuple[str, Callable]:
    """``kernel(s, e, lo, hi, fault) -> internals_type``: one controller sample.

    Updates the state list ``s`` in place, only if the command ``u`` and the whole next
    state are finite: otherwise it raises :class:`controllers.errors.NonFiniteCommandError`
    and leaves ``s`` as it was. The check is one sum, of ``u`` and of the next state's new
    entries (a state variable shifted along was finite already), whose entries are examined
    one by one only when the sum is not finite. Returns the source and the function,
    compiled under the file name ``<label N>``.

    Where the C extension ``controllers._ckernel`` is built (:func:`kernel_backend`), the
    function returned runs the same rows in C, term for term in the source's order, with the
    source's bits (a NaN's sign aside, which CPython's own arithmetic does not fix either);
    the source is returned, and compiled when inputs that are not floats first need it.
    """
    lowered = lower_step(spec)
    if lowered is not None:  # one lowering: the Python source, the C program, the export
        return _kernels(lowered, lowered_source(lowered), internals_type, label)
    # A spec that cannot be lowered (a name used before it is assigned, a coefficient that
    # is not finite...): its rows as written, which fail at run time as Python does.
    source = rows_source(spec)
    return source, _compile(source, "kernel", label, _namespace(internals_type))


def rows_source(spec: KernelSpec) -> str:
    """The Python kernel of ``spec`` written from its rows as they are, without lowering: the
    source :func:`compile_step` compiles for a spec :func:`lower_step` refuses."""
    lines = ["def kernel(s, e, lo, hi, fault):"]
    if spec.state:
        lines.append(f"    {', '.join(spec.state)}, = s")
    lines += [f"    {row.source()}" for row in spec.rows]
    shifted = set(spec.state) - set(spec.assigned)
    entries, new = [], []
    for i, x in enumerate(spec.next_state):
        if not isinstance(x, str):
            lines.append(f"    _n{i} = {_render(x)}")
            x = f"_n{i}"
        entries.append(x)
        if x not in shifted:
            new.append(x)
    following = _tuple(entries)
    lines += [
        f"    _z = {' + '.join(['u', *new])}",
        "    if _z - _z != 0.0:",
        f"        _refuse_nonfinite(u, {following})",
        f"    s[:] = {following}",
        f"    return _new(Internals, {_SIGNALS.format(pred=_render(spec.prediction))})",
    ]
    return "\n".join(lines) + "\n"


def _namespace(internals_type: type) -> dict:
    return {
        "_new": tuple.__new__,
        "_refuse_nonfinite": _refuse_nonfinite,
        "Internals": internals_type,
    }


def _kernels(lowered: LoweredStep, source: str, internals_type: type, label: str):
    """The kernel of ``lowered``: the C program where the extension runs (the Python source
    compiled on first use, for the inputs that are not floats it hands on), else the source
    compiled."""
    namespace = _namespace(internals_type)
    if kernel_backend() == "c" and _tuple_new_builds(internals_type):
        compiled: list[Callable] = []

        def python(s, e, lo, hi, fault):
            # compiled on first use, not with every design (two thirds of a design's kernel
            # cost)
            if not compiled:
                compiled.append(_compile(source, "kernel", label, namespace))
            return compiled[0](s, e, lo, hi, fault)

        return source, _program(lowered, internals_type, python)
    return source, _compile(source, "kernel", label, namespace)


def compile_plant(spec: KernelSpec, lo: float, hi: float, label: str) -> tuple[str, Callable]:
    """``advance(s, u, mu) -> y``: one plant sample, input clipped to [lo, hi]."""
    lines = ["def advance(s, u, mu):", f"    {Clip('u', 'u', 'lo', 'hi').source()}"]
    if spec.state:
        lines.append(f"    {', '.join(spec.state)}, = s")
    lines += [f"    {row.source()}" for row in spec.rows]
    lines.append(f"    s[:] = {_tuple(spec.next_state)}")
    lines.append("    return y")
    source = "\n".join(lines) + "\n"
    return source, _compile(source, "advance", label, {"lo": lo, "hi": hi})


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
    pnext = [_rename(x, ren) for x in plant.next_state]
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
        lines.append(f"        {', '.join(controller.state)}, = {_tuple(controller.next_state)}")
    lines.append(f"        {Clip(ren['u'], 'ua', 'plo', 'phi').source()}")
    lines.append(f"        {Linear(ren['mu'], [(1.0, 'm')]).source()}")
    lines += [f"        {row.source()}" for row in prows]
    lines.append(f"        {', '.join(pstate)}, = {_tuple(pnext)}")
    lines.append(f"        if {ren['y']} - {ren['y']} != 0.0:")
    lines.append("            break")
    lines.append("    if c_u:")
    lines.append(f"        last = {_SIGNALS.format(pred=_render(controller.prediction))}")
    if controller.state:
        lines.append(f"    cs[:] = {_tuple(controller.state)}")
    lines.append(f"    ps[:] = {_tuple(pstate)}")
    lines.append(f"    return ({', '.join('c_' + c for c in cols)}), last")
    source = "\n".join(lines) + "\n"
    return source, _compile(source, "run", label, {})
