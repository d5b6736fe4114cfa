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
from numbers import Real
from typing import NamedTuple

import numpy as np

from .errors import ConfigurationError, NonFiniteCommandError, NonFiniteMeasurementError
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
        The sample's measurement was non-finite, or gave a non-finite command or state: the
        model's prediction of the error stood in for it, and ``step`` held the last command.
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

    def advance(self, measurement: float, reference: float) -> Internals:
        """:meth:`step`, returning the step's :attr:`internals` (its ``applied`` is what
        ``step`` returns): one call a sample for a loop that logs them."""
        self.step(measurement, reference)
        return self.internals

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
        """Return to a state taken by :meth:`snapshot` of this controller.

        A snapshot of another controller, of the wrong shape or types, or with non-finite
        values raises :class:`ConfigurationError` and leaves the controller as it was.
        """


class LinearController(Controller):
    """A controller whose unsaturated step is linear in (state, e), run by a compiled kernel.

    Subclasses build a :class:`controllers.kernel.KernelSpec` from their design and call
    :meth:`_install`. The spec is kept in ``kernel_spec`` and the compiled source in
    ``kernel_source`` for inspection; :attr:`kernel` is the compiled step itself, and
    :attr:`state` with :meth:`resume` let a caller run it outside the controller (as the
    fused closed loop of :func:`controllers.simulation.simulate_loop` does).

    Non-finite values never enter the state. A non-finite measurement or reference, and a
    finite one whose step would overflow to a non-finite command u(k) or next state, are
    handled by ``on_nonfinite``: ``"raise"`` raises :class:`NonFiniteMeasurementError` or
    :class:`NonFiniteCommandError` with the state unchanged; ``"hold"`` holds the last
    applied command, advances the state with the model's prediction of the error in place
    of the measurement (the state stays as it was if even that would be non-finite) and
    flags ``internals.fault``.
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
        # The bounds the step saturates its command to now (V): the limits, which a feedforward
        # wrapper (controllers.feedforward.FeedforwardController) shifts by its share.
        self.saturation_lower, self.saturation_upper = limits.lower, limits.upper
        self.on_nonfinite = on_nonfinite
        self.reset()

    @property
    def kernel(self) -> Callable[[list, float, float, float, bool], Internals]:
        """The compiled step ``kernel(s, e, lo, hi, fault) -> Internals``.

        Advances the state list ``s`` (``state_size`` floats, in the order of
        ``kernel_spec.state``) by one sample in place, from the error ``e`` with the command
        clipped to [lo, hi], and returns that sample's signals with ``fault`` as given. It
        works on ``s`` only: the controller's own state is untouched. If the command or the
        next state would be non-finite it raises :class:`NonFiniteCommandError` and leaves
        ``s`` as it was.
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
        the controller.

        Raises
        ------
        ConfigurationError
            When ``state`` does not hold ``state_size`` finite numbers or ``internals`` is not
            an :class:`Internals` of finite numbers and bool flags; the controller is then as
            it was.
        """
        try:
            n = len(state)
        except TypeError:
            raise ConfigurationError(
                f"state must be a sequence of numbers; got {state!r}"
            ) from None
        if n != self._size:
            raise ConfigurationError(f"state must hold {self._size} values; got {n}")
        s = finite_numbers("state", state)
        if not isinstance(internals, Internals):
            raise ConfigurationError(f"internals must be an Internals; got {internals!r}")
        self._s, self._internals = s, checked_internals(tuple(internals))

    def reset(self) -> None:
        self._s = [0.0] * self._size
        held = self.limits.clip(0.0)
        self._internals = Internals(0.0, held, held, held, 0.0, False, False, 0.0)

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        if "step" in cls.__dict__ and "advance" not in cls.__dict__:
            cls.advance = Controller.advance  # a step of its own: advance goes through it

    def advance(self, measurement: float, reference: float) -> Internals:
        if "step" in self.__dict__:  # an instance's own step (a wrapper): through it
            return Controller.advance(self, measurement, reference)
        try:
            e = measurement - reference
        except TypeError:  # a string, None, a list: named
            check_step_inputs(measurement, reference)
            raise
        if type(measurement) is not float or type(reference) is not float:
            e = _checked_error(measurement, reference, e)  # a bool is refused, a float64 taken
        if e - e == 0.0:  # the kernel itself, as step runs it, without step's call
            try:
                self._internals = out = self._kernel(
                    self._s, e, self.saturation_lower, self.saturation_upper, False
                )
                return out
            except NonFiniteCommandError:
                pass  # state unchanged: step raises or holds, by the policy
        self.step(measurement, reference)
        return self._internals

    def step(self, measurement: float, reference: float) -> float:
        try:
            e = measurement - reference
        except TypeError:  # a string, None, a list: named
            check_step_inputs(measurement, reference)
            raise
        # the one check on the usual path: two floats (True - 0.5 is a float too)
        if type(measurement) is not float or type(reference) is not float:
            e = _checked_error(measurement, reference, e)
        if e - e == 0.0:  # finite (inf - inf and NaN - NaN are NaN); cheaper than isfinite
            try:
                self._internals = out = self._kernel(
                    self._s, e, self.saturation_lower, self.saturation_upper, False
                )
                return out.applied
            except NonFiniteCommandError as exc:
                if self.on_nonfinite == "raise":
                    raise NonFiniteCommandError(
                        f"the step with measurement = {float(measurement)}, reference = "
                        f"{float(reference)} overflows: {exc} (configure on_nonfinite='hold' "
                        "to hold the last command instead)"
                    ) from None
        elif self.on_nonfinite == "raise":
            raise NonFiniteMeasurementError(
                f"non-finite input to the controller: measurement = {float(measurement)}, "
                f"reference = {float(reference)}; the controller state is unchanged "
                "(configure on_nonfinite='hold' to hold the last command instead)"
            )
        held = self._internals.applied
        return self._predicted(held, held).applied

    def track(self, measurement: float, reference: float, applied: float) -> None:
        """Advance one sample with ``applied`` driving the actuator (see
        :meth:`Controller.track`). A non-finite measurement, or one that would make the state
        non-finite, is replaced by the model's prediction (``internals.fault`` flagged);
        a non-finite ``applied`` raises :class:`NonFiniteCommandError`, state unchanged."""
        if not math.isfinite(applied):
            raise NonFiniteCommandError(
                f"track: the applied command must be finite; got {applied}; the controller "
                "state is unchanged"
            )
        if type(measurement) is not float or type(reference) is not float:
            check_step_inputs(measurement, reference)  # a bool is refused, as by step
        e, applied = _double(measurement - reference), _double(applied)
        if math.isfinite(e):
            try:
                # Pinning the limits to the applied command drives the memory with it.
                self._internals = self._kernel(self._s, e, applied, applied, False)
                return
            except NonFiniteCommandError:
                pass
        self._predicted(applied, applied)

    def _predicted(self, lo: float, hi: float) -> Internals:
        """One sample with the model's prediction of the error in place of the measurement,
        the command pinned to [lo, hi], flagged as a fault. If even that step would be
        non-finite, the state stays as it was and the command is ``lo``."""
        last = self._internals
        pred = last.predicted_error
        try:
            self._internals = out = self._kernel(self._s, pred, lo, hi, True)
        except NonFiniteCommandError:
            mu = last.disturbance_estimate  # u~ = u + mu^ (eq. (2)), as every step keeps it
            self._internals = out = Internals(pred, lo, lo, lo + mu, mu, False, True, pred)
        return out

    @property
    def internals(self) -> Internals:
        return self._internals

    def snapshot(self) -> Snapshot:
        return Snapshot(self._owner(), (*self._s, *self._internals))

    def restore(self, snapshot: Snapshot) -> None:
        self._s, self._internals = self._unpacked(snapshot)

    def _unpacked(self, snapshot: Snapshot) -> tuple[list[float], Internals]:
        """The state list and internals a snapshot of this controller holds, validated."""
        if not isinstance(snapshot, Snapshot) or snapshot.owner != self._owner():
            got = snapshot.owner if isinstance(snapshot, Snapshot) else type(snapshot).__name__
            raise ConfigurationError(
                f"snapshot of {got!r} cannot be restored into {self._owner()!r}"
            )
        values, n = snapshot.values, self._size
        if not isinstance(values, tuple) or len(values) != n + len(Internals._fields):
            raise ConfigurationError(
                f"snapshot values must be a tuple of {n} states and {len(Internals._fields)} "
                f"internals; got {values!r}"
            )
        return finite_numbers("snapshot state", values[:n]), checked_internals(values[n:])

    def _owner(self) -> str:
        return f"{type(self).__name__}[{self._size}]#{id(self):x}"

    # For a controller built around this one (the plug-in RC): a step computed aside, then
    # committed, so that the outer controller can refuse it and leave this one untouched.

    def _step_aside(self, e: float, lo: float, hi: float) -> tuple[list[float], Internals]:
        """The kernel run on a copy of the state: (next state, signals); nothing changes."""
        s = self._s.copy()
        return s, self._kernel(s, e, lo, hi, False)

    def _load(self, state: list[float], internals: Internals) -> None:
        """Take a state and internals already checked, or made by this controller's kernel."""
        self._s, self._internals = state, internals

    def to_control(self):
        """The unsaturated controller as a discrete python-control ``StateSpace``.

        Input ``e`` = e(k) = y(k) - r(k), output ``u`` = u(k), sample time ``dt``, matrices
        of :meth:`state_space`: u = C(z) e. Sign convention: the controller acts on y - r,
        so closed around a plant y = G(z) u it is positive feedback,
        ``control.feedback(G, C, sign=1)``; in the usual negative-feedback form the loop
        transfer function is L = -C(z) G(z), the closed loop from r to y is
        ``control.feedback(L, 1)`` (see :func:`controllers.analysis.loop_to_control`).
        """
        return state_space_system(self.state_space(), self.dt)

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
            u = self._kernel(s, e, lo, hi, False).command
            if j < n:
                A_s[:, j], C[0, j] = s, u
            elif j == n:
                B_e[:, 0], D[0, 0] = s, u
            else:
                B_u[:, 0] = s
        return A_s, B_e, B_u, C, D


def _double(e):
    """A numpy float64 as a float, the same double (any other value as it is): the C kernels
    take floats, so that a measurement read from a numpy array steps in C with the same bits
    (it ran the Python kernel, several times slower)."""
    return float(e) if type(e) is np.float64 else e


_DOUBLES = frozenset({float, np.float64})


def _checked_error(measurement, reference, e):
    """The error ``e`` = measurement - reference of a step whose inputs are not both floats:
    a float where both are floats or numpy float64s (the same double), else as it is, once
    :func:`check_step_inputs` has taken the inputs."""
    if type(measurement) in _DOUBLES and type(reference) in _DOUBLES:
        return float(e)
    check_step_inputs(measurement, reference)
    return _double(e)


def check_step_inputs(measurement, reference) -> None:
    """Refuse a step whose measurement or reference is not one real number (an array, a
    string): TypeError naming both. A bool is refused too; an int or a numpy float is taken."""
    for name, x in (("measurement", measurement), ("reference", reference)):
        if isinstance(x, bool | np.bool_) or not isinstance(x, Real):
            raise TypeError(
                f"a controller step takes real numbers; got {name} = {x!r} "
                f"({type(x).__name__}); the controller state is unchanged"
            )


def _finite_number(name: str, x) -> float:
    """``x`` as a float if it is a finite real number (a bool is refused), else
    :class:`ConfigurationError` naming it."""
    if isinstance(x, bool) or not isinstance(x, Real):
        raise ConfigurationError(f"{name} must be a real number; got {x!r}")
    x = float(x)
    if not math.isfinite(x):
        raise ConfigurationError(f"{name} must be finite; got {x}")
    return x


def finite_numbers(name: str, values) -> list[float]:
    """``values`` as a list of floats, each checked by :func:`_finite_number`."""
    return [_finite_number(f"{name}[{i}]", x) for i, x in enumerate(values)]


def checked_internals(values: tuple) -> Internals:
    """An :class:`Internals` from its 8 values: finite numbers and the two bool flags."""
    fields = Internals._fields
    if len(values) != len(fields):
        raise ConfigurationError(f"internals must hold {len(fields)} values; got {len(values)}")
    out = []
    for name, x in zip(fields, values, strict=True):
        if name in ("saturated", "fault"):
            if not isinstance(x, bool | np.bool_):
                raise ConfigurationError(f"internals.{name} must be a bool; got {x!r}")
            out.append(bool(x))
        else:
            out.append(_finite_number(f"internals.{name}", x))
    return Internals(*out)


def state_space_system(matrices, dt: float):
    """A python-control ``StateSpace`` from e to u with these (A, B, C, D), sample time dt."""
    import control

    return control.ss(*matrices, dt, inputs="e", outputs="u")
