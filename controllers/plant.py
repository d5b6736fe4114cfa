"""Discrete SISO plant models in the difference-equation form of the paper, eq. (1).

The plant is

    y(k+1) = -a1 y(k) - ... - an y(k-n+1) + b1 u(k-d) + ... + bm u(k-d-m+1)

with ``d`` an optional extra input delay in samples (``d = 0`` is the paper's case:
y(k+1) depends on u(k)).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import ModelError

__all__ = ["DiscretePlant"]


def _coefficients(name: str, values: Sequence[float]) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{name} must be a sequence of numbers; got {values!r}") from exc
    if not out:
        raise ModelError(f"{name} must hold at least one coefficient; got {name} = []")
    bad = [v for v in out if not math.isfinite(v)]
    if bad:
        raise ModelError(f"{name} must be finite; got {name} = {list(out)} (non-finite: {bad})")
    return out


def _head(p: np.ndarray, tol: float) -> int:
    """Number of leading entries of ``p`` that are zero to ``tol`` times its largest."""
    big = np.abs(p) > tol * np.max(np.abs(p), initial=0.0)
    return int(np.argmax(big)) if big.any() else p.size


def _tail(p: np.ndarray, tol: float) -> int:
    """Length of ``p`` without its trailing entries that are zero to ``tol`` times its largest."""
    return p.size - _head(p[::-1], tol)


@dataclass(frozen=True)
class DiscretePlant:
    """A discrete SISO plant given by the coefficients of eq. (1).

    Parameters
    ----------
    a : sequence of float, length n >= 1
        Denominator coefficients a1..an (A(q^-1) = 1 + a1 q^-1 + ... + an q^-n).
    b : sequence of float, length m >= 1
        Numerator coefficients b1..bm; b1 must be non-zero (put pure delay in
        ``input_delay``).
    dt : float
        Sample time in seconds.
    input_delay : int
        Extra whole samples of input delay on top of the one-sample delay of eq. (1).
    """

    a: tuple[float, ...]
    b: tuple[float, ...]
    dt: float
    input_delay: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", _coefficients("a", self.a))
        object.__setattr__(self, "b", _coefficients("b", self.b))
        if self.b[0] == 0.0:
            raise ModelError(
                f"b[0] (b1) must be non-zero: the disturbance observer needs C_m B_m = b1 != 0; "
                f"got b = {list(self.b)} (express a pure delay with input_delay instead)"
            )
        try:
            dt = float(self.dt)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"dt must be a number of seconds; got dt = {self.dt!r}") from exc
        if not (math.isfinite(dt) and dt > 0.0):
            raise ModelError(f"dt must be a positive finite number of seconds; got dt = {dt}")
        object.__setattr__(self, "dt", dt)
        if isinstance(self.input_delay, bool) or int(self.input_delay) != self.input_delay:
            raise ModelError(
                f"input_delay must be a whole number of samples; got {self.input_delay!r}"
            )
        if self.input_delay < 0:
            raise ModelError(f"input_delay must be >= 0 samples; got {self.input_delay}")
        object.__setattr__(self, "input_delay", int(self.input_delay))

    @property
    def n(self) -> int:
        """Number of denominator coefficients (order of A)."""
        return len(self.a)

    @property
    def delayed_b(self) -> tuple[float, ...]:
        """b with the extra input delay written as leading zeros: (0,)*d + b."""
        return (0.0,) * self.input_delay + self.b

    @classmethod
    def from_control(cls, sys, dt: float | None = None, *, tol: float = 1e-10) -> DiscretePlant:
        """The plant of a SISO python-control ``TransferFunction`` or ``StateSpace``.

        G(z) = N(z) / D(z) in positive powers of z, deg D = n, deg N = n - r, becomes eq. (1)
        with a_i = D_i / D_0, b = N / D_0 and ``input_delay`` d = r - 1: the relative degree
        beyond one sample. Trailing zero coefficients of a and b (factors of z shared by N
        and D) are dropped; they do not change the system. No pole-zero cancellation is
        attempted (use ``control.minreal`` first).

        Parameters
        ----------
        sys : control.TransferFunction or control.StateSpace
            Discrete (``sys.dt`` > 0, or True when ``dt`` is given), or continuous
            (``sys.dt == 0``), then discretized by zero-order hold,
            ``control.c2d(sys, dt, "zoh")``.
        dt : float, optional
            Sample time, s: required for a continuous ``sys``; for a discrete one it must
            agree with ``sys.dt`` (to 1e-9 relative).
        tol : float
            Coefficients below ``tol`` times the largest of their polynomial are zero: those
            at the head of N (the delay) and at the tails of a and b. A state-space
            conversion leaves rounding residue of about 1e-15 there.

        Raises
        ------
        ModelError
            For an object that is not a python-control transfer function or state space, a
            MIMO system, a continuous one without ``dt``, a discrete one whose ``dt``
            disagrees with the given one or is unspecified, an improper or biproper one
            (eq. (1) needs at least one sample from u to y), or a zero numerator.
        """
        import control

        if not isinstance(sys, control.TransferFunction | control.StateSpace):
            raise ModelError(
                "from_control takes a python-control TransferFunction or StateSpace; got "
                f"{type(sys).__name__}"
            )
        if (sys.ninputs, sys.noutputs) != (1, 1):
            raise ModelError(
                f"the plant must be SISO (one input, one output); got {sys.ninputs} inputs and "
                f"{sys.noutputs} outputs"
            )
        given = None if dt is None else float(dt)
        if sys.isctime(strict=True):
            if given is None:
                raise ModelError(
                    "a continuous-time system needs dt (s) to be discretized by zero-order hold"
                )
            sys = control.c2d(sys, given, "zoh")
        elif not sys.isdtime(strict=True):
            raise ModelError(f"the system's timebase is unspecified (dt = {sys.dt!r})")
        elif sys.dt is True:
            if given is None:
                raise ModelError(
                    "the discrete system's sample time is unspecified (dt = True); pass dt"
                )
        elif given is not None and not math.isclose(sys.dt, given, rel_tol=1e-9):
            raise ModelError(
                f"the system's sample time dt = {sys.dt} s disagrees with dt = {given} s"
            )
        sample = given if sys.dt is True else float(sys.dt)
        tf = control.tf(sys) if isinstance(sys, control.StateSpace) else sys
        num = np.asarray(tf.num[0][0], dtype=float)
        den = np.asarray(tf.den[0][0], dtype=float)
        num = num[_head(num, tol) :]
        if num.size == 0:
            raise ModelError("the numerator is zero: the plant has no input")
        r = den.size - num.size  # relative degree
        if r < 1:
            raise ModelError(
                f"eq. (1) needs a strictly proper plant (y(k+1) from u(k) at the latest); got "
                f"relative degree {r} ({'improper' if r < 0 else 'direct feedthrough'}: "
                f"numerator of degree {num.size - 1}, denominator of degree {den.size - 1})"
            )
        a = den[1:] / den[0]
        a = a[: max(1, _tail(a, tol))] if a.size else np.zeros(1)
        b = num / den[0]
        return cls(a=a, b=b[: _tail(b, tol)], dt=sample, input_delay=r - 1)

    def to_control(self):
        """The plant as a discrete python-control ``TransferFunction``, sample time ``dt``
        (:meth:`transfer_function`); :meth:`from_control` of it gives this plant back."""
        return self.transfer_function()

    def transfer_function(self):
        """The plant as a python-control ``TransferFunction`` in z, sample time ``dt``.

        G(z) = (b1 z^-1 + ... ) z^-d / (1 + a1 z^-1 + ...), written with positive powers of z.
        """
        import control

        num = np.array(self.delayed_b)
        den = np.concatenate(([1.0], self.a))
        order = max(len(den), len(num) + 1)
        num = np.concatenate((num, np.zeros(order - 1 - len(num))))
        den = np.concatenate((den, np.zeros(order - len(den))))
        return control.tf(num, den, self.dt)

    def frequency_response(self, omega: np.ndarray) -> np.ndarray:
        """G(e^{j omega}) at normalized frequencies ``omega`` (rad/sample), complex array."""
        zinv = np.exp(-1j * np.asarray(omega, dtype=float))
        num = zinv * np.polyval(np.array(self.delayed_b)[::-1], zinv)
        den = 1.0 + zinv * np.polyval(np.array(self.a)[::-1], zinv)
        return num / den

    def nmss_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The non-minimal state-space realization (4)-(5).

        State x(k) = [e(k), ..., e(k-n+1), u~(k-1), ..., u~(k-m'+1)] with m' = m + d,
        so ``A_m`` is (n+m'-1, n+m'-1), ``B_m`` is (n+m'-1, 1) and ``C_m`` is (1, n+m'-1).
        """
        a = np.array(self.a)
        b = np.array(self.delayed_b)
        n, mb = len(a), len(b)
        size = n + mb - 1
        A = np.zeros((size, size))
        A[0, :n] = -a
        A[0, n:] = b[1:]
        for i in range(1, n):
            A[i, i - 1] = 1.0
        for i in range(n + 1, size):
            A[i, i - 1] = 1.0
        B = np.zeros((size, 1))
        B[0, 0] = b[0]
        if mb > 1:
            B[n, 0] = 1.0
        C = np.zeros((1, size))
        C[0, 0] = 1.0
        return A, B, C

    def canonical_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The minimal controllable-canonical realization of paper sec. 5.1, eqs. (18)-(19).

        A_p has first row [-a1, ..., -a_r] and ones on the subdiagonal, B_p = [1, 0, ..., 0]^T
        and C_p = [b1, ..., b_r] (both padded with zeros to r = max(n, m + d)).
        """
        a = np.array(self.a)
        b = np.array(self.delayed_b)
        r = max(len(a), len(b))
        A = np.zeros((r, r))
        A[0, : len(a)] = -a
        for i in range(1, r):
            A[i, i - 1] = 1.0
        B = np.zeros((r, 1))
        B[0, 0] = 1.0
        C = np.zeros((1, r))
        C[0, : len(b)] = b
        return A, B, C
