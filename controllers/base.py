"""The interface every controller of the project shares, so any axis can take any of them.

A controller is a sample-driven state machine: :meth:`Controller.step` advances exactly one
sample from (measurement, reference) to the command applied to the actuator, reading no
clock. Its internals are readable for logging and its state can be snapshotted and restored.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .errors import ConfigurationError, NonFiniteMeasurementError

__all__ = ["NONFINITE_POLICIES", "Controller", "Internals", "Limits", "Snapshot"]

NONFINITE_POLICIES = ("raise", "hold")


@dataclass(frozen=True)
class Limits:
    """Actuator limits u_min <= u_act <= u_max (paper sec. 3). Infinite means no limit."""

    lower: float = -math.inf
    upper: float = math.inf

    def __post_init__(self) -> None:
        lo, hi = float(self.lower), float(self.upper)
        if not lo < hi:
            raise ConfigurationError(
                f"lower limit must be below upper limit; got lower = {lo}, upper = {hi}"
            )
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    def clip(self, u: float) -> float:
        return self.lower if u < self.lower else self.upper if u > self.upper else u


class Internals(NamedTuple):
    """What a controller computed at its last step, for logging.

    Attributes
    ----------
    error : float
        e(k) = y(k) - r(k) used by the step (the model's prediction when ``fault``).
    command : float
        u(k) before saturation.
    applied : float
        u_act(k) sent to the actuator.
    u_tilde : float
        Intermediate control u~(k) = u(k) + mu^(k) (eq. (2)); for controllers without a
        disturbance estimate, equal to ``command``.
    disturbance_estimate : float
        mu^(k); 0 for controllers without one.
    saturated : bool
        u_act(k) != u(k).
    fault : bool
        The measurement was non-finite and the last command was held.
    """

    error: float
    command: float
    applied: float
    u_tilde: float
    disturbance_estimate: float
    saturated: bool
    fault: bool


@dataclass(frozen=True)
class Snapshot:
    """An opaque copy of a controller's state; restore it only into the controller it came from."""

    owner: str
    values: tuple[float, ...]


class Controller(ABC):
    """Base of every controller: one step per sample, from (y(k), r(k)) to u_act(k).

    Subclasses set ``dt`` (seconds per sample), ``limits`` and ``on_nonfinite`` and implement
    :meth:`reset`, :meth:`step`, :attr:`internals`, :meth:`snapshot` and :meth:`restore`.
    """

    dt: float
    limits: Limits
    on_nonfinite: str

    @abstractmethod
    def reset(self) -> None:
        """Return to the initial state (all past errors, inputs and estimates zero)."""

    @abstractmethod
    def step(self, measurement: float, reference: float) -> float:
        """Advance one sample and return the applied command u_act(k)."""

    @property
    @abstractmethod
    def internals(self) -> Internals:
        """Signals of the last step."""

    @abstractmethod
    def snapshot(self) -> Snapshot:
        """A copy of the full internal state."""

    @abstractmethod
    def restore(self, snapshot: Snapshot) -> None:
        """Return to a state taken by :meth:`snapshot` of this controller."""


class LinearController(Controller):
    """A controller whose unsaturated step is linear in (state, e), run by a compiled kernel.

    The kernel is straight-line Python generated once from the design matrices (the same
    technique the standard library's ``dataclasses`` uses), with every zero coefficient left
    out: the paper's shifting data vector with no array allocation and no per-step matrix
    work. Subclasses call :meth:`_install` with the kernel source and the state size.

    The kernel signature is ``kernel(s, e, lo, hi) -> (u, u_act, mu_hat, u_tilde, e_pred)``:
    it updates the state list ``s`` in place and returns the command, the saturated command,
    the disturbance estimate, the intermediate control and the model's prediction of the next
    error (used when a measurement is missing).
    """

    def _install(self, source: str, size: int, *, dt: float, limits: Limits, on_nonfinite: str):
        if on_nonfinite not in NONFINITE_POLICIES:
            raise ConfigurationError(
                f"on_nonfinite {on_nonfinite!r} is unknown; known: {', '.join(NONFINITE_POLICIES)}"
            )
        namespace: dict = {}
        exec(compile(source, f"<{type(self).__name__} kernel>", "exec"), namespace)
        self.kernel_source = source
        self._kernel = namespace["kernel"]
        self._size = size
        self.dt = dt
        self.limits = limits
        self.on_nonfinite = on_nonfinite
        self.reset()

    @property
    def state_size(self) -> int:
        """Number of controller states (past errors, past inputs, observer states)."""
        return self._size

    def reset(self) -> None:
        self._s = [0.0] * self._size
        self._e = self._u = self._ua = self._mu = self._ut = 0.0
        self._e_pred = 0.0
        self._held = self.limits.clip(0.0)
        self._fault = False

    def step(self, measurement: float, reference: float) -> float:
        e = measurement - reference
        if math.isfinite(e):
            self._fault = False
            lo, hi = self.limits.lower, self.limits.upper
        elif self.on_nonfinite == "raise":
            raise NonFiniteMeasurementError(
                f"non-finite input to the controller: measurement = {measurement!r}, "
                f"reference = {reference!r}; the controller state is unchanged "
                "(configure on_nonfinite='hold' to hold the last command instead)"
            )
        else:
            self._fault = True
            e = self._e_pred
            lo = hi = self._held
        u, ua, mu, ut, e_pred = self._kernel(self._s, e, lo, hi)
        self._e, self._u, self._ua, self._mu, self._ut, self._e_pred = e, u, ua, mu, ut, e_pred
        self._held = ua
        return ua

    @property
    def internals(self) -> Internals:
        return Internals(
            self._e, self._u, self._ua, self._ut, self._mu, self._ua != self._u, self._fault
        )

    def snapshot(self) -> Snapshot:
        extra = (self._e, self._u, self._ua, self._mu, self._ut, self._e_pred, self._held)
        return Snapshot(self._owner(), (*self._s, *extra, float(self._fault)))

    def restore(self, snapshot: Snapshot) -> None:
        if not isinstance(snapshot, Snapshot) or snapshot.owner != self._owner():
            got = snapshot.owner if isinstance(snapshot, Snapshot) else type(snapshot).__name__
            raise ConfigurationError(f"snapshot of {got!r} cannot be restored into {self._owner()!r}")
        v = snapshot.values
        n = self._size
        self._s = list(v[:n])
        self._e, self._u, self._ua, self._mu, self._ut, self._e_pred, self._held = v[n : n + 7]
        self._fault = bool(v[n + 7])

    def _owner(self) -> str:
        return f"{type(self).__name__}[{self._size}]#{id(self):x}"

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The unsaturated controller as x_c(k+1) = A x_c + B e, u(k) = C x_c + D e.

        Obtained by running the compiled kernel itself on unit states and a unit error with
        the limits removed, so it describes the controller exactly as implemented.
        """
        n = self._size
        A = np.zeros((n, n))
        B = np.zeros((n, 1))
        C = np.zeros((1, n))
        D = np.zeros((1, 1))
        for j in range(n + 1):
            s = [0.0] * n
            e = 0.0
            if j < n:
                s[j] = 1.0
            else:
                e = 1.0
            u = self._kernel(s, e, -math.inf, math.inf)[0]
            if j < n:
                A[:, j] = s
                C[0, j] = u
            else:
                B[:, 0] = s
                D[0, 0] = u
        return A, B, C, D


def linear_expression(pairs) -> str:
    """Python source of sum(c * name) over (c, name) pairs, leaving out zero coefficients."""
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
