"""The interface every controller of the project shares, so any axis can take any of them.

A controller is a sample-driven state machine: :meth:`Controller.step` advances exactly one
sample from (measurement, reference) to the command applied to the actuator, reading no
clock. Its internals are readable for logging and its state can be snapshotted and restored.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .errors import ConfigurationError, NonFiniteMeasurementError
from .kernel import KernelSpec, compile_step

__all__ = [
    "NONFINITE_POLICIES",
    "Controller",
    "Internals",
    "Limits",
    "LinearController",
    "Snapshot",
]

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
    predicted_error : float
        The controller model's one-step prediction of e(k+1) (its innovation is
        e(k+1) - predicted_error).
    """

    error: float
    command: float
    applied: float
    u_tilde: float
    disturbance_estimate: float
    saturated: bool
    fault: bool
    predicted_error: float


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
    def track(self, measurement: float, reference: float, applied: float) -> None:
        """Advance one sample while another controller drives the actuator with ``applied``.

        The controller's memory (past inputs, observer, integrators) then holds the loop's
        actual history, so that switching to it later is bumpless.
        """

    @abstractmethod
    def snapshot(self) -> Snapshot:
        """A copy of the full internal state."""

    @abstractmethod
    def restore(self, snapshot: Snapshot) -> None:
        """Return to a state taken by :meth:`snapshot` of this controller."""


class LinearController(Controller):
    """A controller whose unsaturated step is linear in (state, e), run by a compiled kernel.

    Subclasses build a :class:`controllers.kernel.KernelSpec` from their design and call
    :meth:`_install`. The spec is kept in ``kernel_spec`` and the compiled source in
    ``kernel_source`` for inspection; :attr:`kernel` is the compiled step itself, and
    :attr:`state` with :meth:`resume` let a caller run it outside the controller (as the
    fused closed loop of :func:`controllers.simulation.simulate_loop` does).
    """

    def _install(self, spec: KernelSpec, *, dt: float, limits: Limits, on_nonfinite: str):
        if on_nonfinite not in NONFINITE_POLICIES:
            raise ConfigurationError(
                f"on_nonfinite {on_nonfinite!r} is unknown; known: {', '.join(NONFINITE_POLICIES)}"
            )
        if not isinstance(limits, Limits):
            raise ConfigurationError(f"limits must be a Limits; got {limits!r}")
        self.kernel_spec = spec
        self.kernel_source, self._kernel = compile_step(
            spec, Internals, f"{type(self).__name__} kernel"
        )
        self._size = len(spec.state)
        self.dt = dt
        self.limits = limits
        self._lo, self._hi = limits.lower, limits.upper
        self.on_nonfinite = on_nonfinite
        self.reset()

    @property
    def kernel(self) -> Callable[[list, float, float, float, bool], Internals]:
        """The compiled step ``kernel(s, e, lo, hi, fault) -> Internals``.

        Advances the state list ``s`` (``state_size`` floats, in the order of
        ``kernel_spec.state``) by one sample in place, from the error ``e`` with the command
        clipped to [lo, hi], and returns that sample's signals with ``fault`` as given. It
        works on ``s`` only: the controller's own state is untouched.
        """
        return self._kernel

    @property
    def state_size(self) -> int:
        """Number of controller states (past errors, past inputs, observer states)."""
        return self._size

    @property
    def state(self) -> tuple[float, ...]:
        """The controller state, in the order of ``kernel_spec.state`` (a copy)."""
        return tuple(self._s)

    def resume(self, state: Sequence[float], internals: Internals) -> None:
        """Continue from ``state`` (ordered as :attr:`state`), ``internals`` being the
        signals of the last step: hands back the result of running :attr:`kernel` outside
        the controller."""
        if len(state) != self._size:
            raise ConfigurationError(f"state must hold {self._size} values; got {len(state)}")
        if not isinstance(internals, Internals):
            raise ConfigurationError(f"internals must be an Internals; got {internals!r}")
        self._s = [float(x) for x in state]
        self._internals = internals

    def reset(self) -> None:
        self._s = [0.0] * self._size
        held = self.limits.clip(0.0)
        self._internals = Internals(0.0, held, held, held, 0.0, False, False, 0.0)

    def step(self, measurement: float, reference: float) -> float:
        e = measurement - reference
        if math.isfinite(e):
            self._internals = out = self._kernel(self._s, e, self._lo, self._hi, False)
            return out[2]
        if self.on_nonfinite == "raise":
            raise NonFiniteMeasurementError(
                f"non-finite input to the controller: measurement = {float(measurement)}, "
                f"reference = {float(reference)}; the controller state is unchanged "
                "(configure on_nonfinite='hold' to hold the last command instead)"
            )
        last = self._internals
        held = last.applied
        self._internals = out = self._kernel(self._s, last.predicted_error, held, held, True)
        return out[2]

    def track(self, measurement: float, reference: float, applied: float) -> None:
        e = measurement - reference
        if not math.isfinite(e):
            e = self._internals.predicted_error
        # Pinning the limits to the applied command drives the memory with what was applied.
        self._internals = self._kernel(self._s, e, applied, applied, False)

    @property
    def internals(self) -> Internals:
        return self._internals

    def snapshot(self) -> Snapshot:
        return Snapshot(self._owner(), (*self._s, *self._internals))

    def restore(self, snapshot: Snapshot) -> None:
        if not isinstance(snapshot, Snapshot) or snapshot.owner != self._owner():
            got = snapshot.owner if isinstance(snapshot, Snapshot) else type(snapshot).__name__
            raise ConfigurationError(
                f"snapshot of {got!r} cannot be restored into {self._owner()!r}"
            )
        n = self._size
        self._s = list(snapshot.values[:n])
        e, u, ua, ut, mu, sat, fault, pred = snapshot.values[n:]
        self._internals = Internals(e, u, ua, ut, mu, bool(sat), bool(fault), pred)

    def _owner(self) -> str:
        return f"{type(self).__name__}[{self._size}]#{id(self):x}"

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The unsaturated controller as x_c(k+1) = A x_c + B e, u(k) = C x_c + D e.

        Obtained by running the compiled kernel itself on unit states and a unit error, so it
        describes the controller exactly as implemented. Shapes (n, n), (n, 1), (1, n),
        (1, 1) with n = ``state_size``.
        """
        A_s, B_e, B_u, C, D = self.saturated_state_space()
        return A_s + B_u @ C, B_e + B_u @ D, C, D

    def saturated_state_space(self):
        """The controller with its saturation: x_c(k+1) = A_s x_c + B_e e + B_u u_act(k),
        u(k) = C x_c + D e, u_act = sat(u). Returns (A_s, B_e, B_u, C, D).

        ``B_u`` is how the applied command drives the internal model: the anti-windup path.
        Probed from the compiled kernel, like :meth:`state_space`.
        """
        n = self._size
        A_s = np.zeros((n, n))
        B_e = np.zeros((n, 1))
        B_u = np.zeros((n, 1))
        C = np.zeros((1, n))
        D = np.zeros((1, 1))
        for j in range(n + 2):
            s = [0.0] * n
            e, lo, hi = 0.0, 0.0, 0.0  # u_act pinned at 0: the update sees only (s, e)
            if j < n:
                s[j] = 1.0
            elif j == n:
                e = 1.0
            else:
                lo = hi = 1.0  # zero state and error, u_act = 1
            u = self._kernel(s, e, lo, hi, False)[1]
            if j < n:
                A_s[:, j], C[0, j] = s, u
            elif j == n:
                B_e[:, 0], D[0, 0] = s, u
            else:
                B_u[:, 0] = s
        return A_s, B_e, B_u, C, D
