"""The rows of a kernel: one sample of a linear state machine as structured data, never text.

A :class:`KernelSpec` describes one sample as structured rows. A sum is a tuple of
``(coefficient, name)`` terms, written with ``repr`` of each float coefficient (which
round-trips exactly), unit coefficients bare, zero terms dropped and ``0.0`` when no term is
left. Each row is one statement:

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
plant's names row by row (:meth:`Linear.renamed`, :func:`renamed_expression`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

__all__ = [
    "Clip",
    "Difference",
    "Expression",
    "Grouped",
    "KernelSpec",
    "Linear",
    "Row",
    "Subtracted",
    "Terms",
    "linear_expression",
    "linear_terms",
    "renamed_expression",
    "rendered",
    "tuple_source",
]

# A sum: its (coefficient, name) terms, in the order they are added.
Terms = tuple[tuple[float, str], ...]


def linear_terms(pairs: Iterable[tuple[float, str]]) -> Terms:
    """The (c, x) pairs as stored: a tuple of (float, str) (the rows' sums, and those of
    :mod:`controllers.memory_rows`)."""
    return tuple((float(c), name) for c, name in pairs)


def _renamed(terms: Terms, names: Mapping[str, str]) -> Terms:
    """The terms with every name found in ``names`` replaced."""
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
        object.__setattr__(self, "terms", linear_terms(self.terms))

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
        object.__setattr__(self, "terms", linear_terms(self.terms))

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
        object.__setattr__(self, "terms", linear_terms(self.terms))


Expression = str | Terms | Grouped


def _expression(value) -> Expression:
    """A name, a :class:`Grouped` sum, or any iterable of (c, x) pairs as a sum."""
    return value if isinstance(value, str | Grouped) else linear_terms(value)


def rendered(expr: Expression) -> str:
    """Python source of a next-state entry or a prediction: a name as it is, a
    :class:`Grouped` sum in parentheses, a sum as :func:`linear_expression` writes it."""
    if isinstance(expr, str):
        return expr
    if isinstance(expr, Grouped):
        return f"({linear_expression(expr.terms)})"
    return linear_expression(expr)


def renamed_expression(expr: Expression, names: Mapping[str, str]) -> Expression:
    """The expression ``expr`` with every name found in ``names`` replaced (a plant's names
    in a fused closed loop)."""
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


def tuple_source(exprs: Iterable[Expression]) -> str:
    """Python source of a tuple of expressions (:func:`rendered`): ``(a, b,)``, or ``()``."""
    parts = [rendered(x) for x in exprs]
    return f"({', '.join(parts)},)" if parts else "()"
