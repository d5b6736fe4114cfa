"""The classic plug-in repetitive controller: a period delay with a low-pass robustness filter,
added to a stabilizing feedback controller (a baseline to compare with).

With e(k) = y(k) - r(k) and N samples per period:

    v(k) = Q(q) [v(k-N) - kr e(k-N+m)]    (the repetitive memory; Q a zero-phase FIR low-pass
                                           centred on one period ago)
    u(k) = u_fb(k) + v(k)

where u_fb is the inner controller's unsaturated command and m a phase lead in samples. While
the command saturates, the memory stores what was applied (anti-windup): v(k) is replaced by
u_act(k) - u_fb(k) when the sum exceeds the limits.

Unsaturated, the controller is linear: :meth:`PlugInRepetitiveController.state_space` probes
it, like :meth:`controllers.base.LinearController.state_space`, with the state
[inner state, v(k-1-N-h+1..k-1), e(k-N-h..k-1)] (h the half-length of Q).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from .base import (
    Controller,
    Internals,
    Limits,
    LinearController,
    Snapshot,
    checked_internals,
    finite_numbers,
    state_space_system,
)
from .errors import ConfigurationError, NonFiniteCommandError, NonFiniteMeasurementError

__all__ = ["PlugInRepetitiveController"]

_new = tuple.__new__  # an Internals without NamedTuple's Python-level __new__


class PlugInRepetitiveController(Controller):
    """Period-delay repetitive memory around an inner :class:`LinearController`.

    Parameters
    ----------
    inner : LinearController
        The stabilizing feedback (e.g. a PID). Its unsaturated command u_fb enters the sum;
        its own limits still drive its own anti-windup, and this controller saturates the sum.
    period : int
        Samples per period N (>= 4).
    gain : float
        kr, the learning gain (command units per unit of error).
    lead : int
        Phase lead m in samples (0 <= m < N, and m <= N - h so that the memory never reads a
        future error).
    q_filter : sequence of float
        Symmetric FIR taps of Q (odd length 2h + 1, summing to at most 1), default
        [0.25, 0.5, 0.25].
    limits : Limits
        Actuator limits of the sum.
    on_nonfinite : {"raise", "hold"}
        On a non-finite measurement or reference, or one whose step would make the command
        or the memory non-finite: raise (:class:`NonFiniteMeasurementError`,
        :class:`NonFiniteCommandError`; state unchanged), or hold the last applied command,
        advance the memory with the last error in place of the measurement (the state stays
        as it was if even that would be non-finite) and flag ``fault``.
    """

    def __init__(
        self,
        inner: LinearController,
        *,
        period: int,
        gain: float,
        lead: int = 0,
        q_filter=(0.25, 0.5, 0.25),
        limits: Limits = Limits(),
        on_nonfinite: str = "raise",
    ) -> None:
        if int(period) != period or period < 4:
            raise ConfigurationError(f"plug-in RC period must be a whole number >= 4; got {period}")
        if not (math.isfinite(gain) and gain >= 0):
            raise ConfigurationError(f"plug-in RC gain must be finite and >= 0; got {gain}")
        q = [float(x) for x in q_filter]
        if len(q) % 2 != 1 or q != q[::-1] or sum(q) > 1 + 1e-12:
            raise ConfigurationError(
                f"q_filter must be symmetric, of odd length, summing to at most 1; got {q}"
            )
        half = len(q) // 2
        if int(lead) != lead or not 0 <= lead < period or lead > period - half:
            raise ConfigurationError(
                f"plug-in RC lead must be in [0, {min(period - 1, period - half)}] (below the "
                f"period, and at most the period less the half-length {half} of Q, or the "
                f"memory would read a future error); got {lead}"
            )
        self.inner = inner
        self.period, self.gain, self.lead, self.q = int(period), float(gain), int(lead), q
        self.dt, self.limits, self.on_nonfinite = inner.dt, limits, on_nonfinite
        self._half = half
        self._inner_limits = inner.limits.lower, inner.limits.upper
        # (q_i, back, j): v(k) takes q_i [v(k-back) - kr e(k-j)], back = N - i + h, j = back - m
        N, m = self.period, self.lead
        self._taps = tuple((qi, N - i + half, N - i + half - m) for i, qi in enumerate(q))
        self.reset()

    def reset(self) -> None:
        self.inner.reset()
        h = self._half
        self._v = deque([0.0] * (self.period + h), maxlen=self.period + h)  # v(k-1) last
        self._e = deque([0.0] * (self.period + h + 1), maxlen=self.period + h + 1)  # e(k-1) last
        held = self.limits.clip(0.0)
        self._internals = Internals(0.0, held, held, held, 0.0, False, False, 0.0)

    def step(self, measurement: float, reference: float) -> float:
        return self._advance(measurement, reference, None)

    def track(self, measurement: float, reference: float, applied: float) -> None:
        """Advance one sample with ``applied`` driving the actuator; a non-finite ``applied``
        raises :class:`NonFiniteCommandError`, state unchanged."""
        if not math.isfinite(applied):
            raise NonFiniteCommandError(
                f"track: the applied command must be finite; got {applied}; the controller "
                "state is unchanged"
            )
        self._advance(measurement, reference, applied)

    def _advance(self, measurement: float, reference: float, applied: float | None) -> float:
        e = measurement - reference
        policy_raises = self.on_nonfinite == "raise" and applied is None
        if math.isfinite(e):
            try:
                return self._commit(e, applied, False)
            except NonFiniteCommandError as exc:
                if policy_raises:
                    raise NonFiniteCommandError(
                        f"the step with measurement = {float(measurement)}, reference = "
                        f"{float(reference)} overflows: {exc}"
                    ) from None
        elif policy_raises:
            raise NonFiniteMeasurementError(
                f"non-finite input to the controller: measurement = {float(measurement)}, "
                f"reference = {float(reference)}; the controller state is unchanged"
            )
        last = self._internals
        try:
            return self._commit(last.error, applied, True)
        except NonFiniteCommandError:
            held = last.applied if applied is None else applied
            self._internals = Internals(last.error, held, held, held, 0.0, False, True, last.error)
            return held

    def _commit(self, e: float, applied: float | None, fault: bool) -> float:
        """One sample from the error ``e``: computed aside, then committed if finite (else
        :class:`NonFiniteCommandError`, nothing changed). ``applied`` pins the command
        (tracking); ``fault`` holds the last applied command."""
        v = self._memory(self._v, self._e, e)
        if applied is None:
            s, out = self.inner._step_aside(e, *self._inner_limits)
            ua = self._internals.applied if fault else self.limits.clip(out.command + v)
        else:
            s, out = self.inner._step_aside(e, applied - v, applied - v)
            ua = applied
        u_fb = out.command  # the inner feedback, unsaturated
        u = u_fb + v
        w = ua - u_fb if ua != u else v  # anti-windup: remember what was applied
        z = u + w
        if z - z != 0.0 and not (math.isfinite(u) and math.isfinite(w)):
            raise NonFiniteCommandError(
                f"non-finite command u = {u} or memory v = {w}; the state is unchanged"
            )
        self.inner._load(s, out)
        self._v.append(w)
        self._e.append(e)
        self._internals = _new(Internals, (e, u, ua, u, -v, ua != u, fault, e))
        return ua

    def _memory(self, V: Sequence[float], E: Sequence[float], e: float) -> float:
        """v(k) = sum_i q_i [v(k-N+i-h) - kr e(k-N+m+i-h)] from the memories V (v(k-1) last)
        and E (e(k-1) last) and the current error e = e(k)."""
        kr = self.gain
        v = 0.0
        for qi, back, j in self._taps:
            v += qi * (V[-back] - kr * (E[-j] if j else e))  # E[-j]: e(k-j); j = 0 is e(k)
        return v

    @property
    def internals(self) -> Internals:
        return self._internals

    def snapshot(self) -> Snapshot:
        return Snapshot(
            self._owner(),
            (self.inner.snapshot(), tuple(self._v), tuple(self._e), tuple(self._internals)),
        )

    def restore(self, snapshot: Snapshot) -> None:
        if not isinstance(snapshot, Snapshot) or snapshot.owner != self._owner():
            got = snapshot.owner if isinstance(snapshot, Snapshot) else type(snapshot).__name__
            raise ConfigurationError(
                f"snapshot of {got!r} cannot be restored into {self._owner()!r}"
            )
        values = snapshot.values
        if not isinstance(values, tuple) or len(values) != 4:
            raise ConfigurationError(
                "plug-in RC snapshot values must be a tuple (inner snapshot, memory, errors, "
                f"internals); got {values!r}"
            )
        inner, v, e, internals = values
        inner_state = self.inner._unpacked(inner)
        memories = []
        for name, values, size in (("memory", v, self._v.maxlen), ("errors", e, self._e.maxlen)):
            if not isinstance(values, tuple) or len(values) != size:
                raise ConfigurationError(
                    f"plug-in RC snapshot {name} must be a tuple of {size} numbers; got {values!r}"
                )
            memories.append(finite_numbers(f"snapshot {name}", values))
        if not isinstance(internals, tuple):
            raise ConfigurationError(f"snapshot internals must be a tuple; got {internals!r}")
        internals = checked_internals(internals)
        self.inner._load(*inner_state)
        self._v = deque(memories[0], maxlen=self._v.maxlen)
        self._e = deque(memories[1], maxlen=self._e.maxlen)
        self._internals = internals

    def _owner(self) -> str:
        return f"PlugInRC#{id(self):x}"

    @property
    def state_size(self) -> int:
        """Number of states of :meth:`state_space`: the inner's, and 2 (N + h) memories."""
        return self.inner.state_size + 2 * (self.period + self._half)

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The unsaturated controller as x(k+1) = A x + B e, u(k) = C x + D e.

        The state is [inner state, v(k-N-h), ..., v(k-1), e(k-N-h), ..., e(k-1)]; probed by
        running the step's own arithmetic (:meth:`_memory` and the inner kernel, unlimited)
        on unit states and a unit error. Shapes (n, n), (n, 1), (1, n), (1, 1) with
        n = ``state_size``.
        """
        n_inner, size = self.inner.state_size, self.period + self._half
        n = self.state_size
        A, B, C, D = np.zeros((n, n)), np.zeros((n, 1)), np.zeros((1, n)), np.zeros((1, 1))
        for j in range(n + 1):
            x = [0.0] * (n + 1)
            x[j] = 1.0
            s, V = x[:n_inner], x[n_inner : n_inner + size]
            E, e = [0.0, *x[n_inner + size : n]], x[n]  # E[0] leaves the window unread
            v = self._memory(V, E, e)
            u = self.inner.kernel(s, e, -math.inf, math.inf, False).command + v
            new = [*s, *V[1:], v, *E[2:], e]
            if j < n:
                A[:, j], C[0, j] = new, u
            else:
                B[:, 0], D[0, 0] = new, u
        return A, B, C, D

    def to_control(self):
        """The unsaturated controller as a discrete python-control ``StateSpace`` from e to u,
        with the sign convention of :meth:`controllers.base.LinearController.to_control`."""
        return state_space_system(self.state_space(), self.dt)
