"""The classic plug-in repetitive controller: a period delay with a low-pass robustness filter,
added to a stabilizing feedback controller (a baseline to compare with).

With e(k) = y(k) - r(k) and N samples per period:

    v(k) = Q(q) [v(k-N) - kr e(k-N+m)]    (the repetitive memory; Q a zero-phase FIR low-pass
                                           centred on one period ago)
    u(k) = u_fb(k) + v(k)

where u_fb is the inner controller's unsaturated command and m a phase lead in samples. While
the command saturates, the memory stores what was applied (anti-windup): v(k) is replaced by
u_act(k) - u_fb(k) when the sum exceeds the limits.
"""

from __future__ import annotations

import math
from collections import deque

from .base import Controller, Internals, Limits, LinearController, Snapshot
from .errors import ConfigurationError, NonFiniteMeasurementError

__all__ = ["PlugInRepetitiveController"]


class PlugInRepetitiveController(Controller):
    """Period-delay repetitive memory around an inner :class:`LinearController`.

    Parameters
    ----------
    inner : LinearController
        The stabilizing feedback (e.g. a PID); its limits are removed, this controller saturates.
    period : int
        Samples per period N (>= 4).
    gain : float
        kr, the learning gain (command units per unit of error).
    lead : int
        Phase lead m in samples (0 <= m < N).
    q_filter : sequence of float
        Symmetric FIR taps of Q (odd length, summing to at most 1), default [0.25, 0.5, 0.25].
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
        if int(lead) != lead or not 0 <= lead < period:
            raise ConfigurationError(f"plug-in RC lead must be in [0, {period}); got {lead}")
        q = [float(x) for x in q_filter]
        if len(q) % 2 != 1 or q != q[::-1] or sum(q) > 1 + 1e-12:
            raise ConfigurationError(
                f"q_filter must be symmetric, of odd length, summing to at most 1; got {q}"
            )
        self.inner = inner
        self.period, self.gain, self.lead, self.q = int(period), float(gain), int(lead), q
        self.dt, self.limits, self.on_nonfinite = inner.dt, limits, on_nonfinite
        self._half = len(q) // 2
        self.reset()

    def reset(self) -> None:
        self.inner.reset()
        h = self._half
        self._v = deque([0.0] * (self.period + h), maxlen=self.period + h)  # v(k-1) last
        self._e = deque([0.0] * (self.period + h + 1), maxlen=self.period + h + 1)  # e(k) last
        held = self.limits.clip(0.0)
        self._internals = Internals(0.0, held, held, held, 0.0, False, False, 0.0)

    def step(self, measurement: float, reference: float) -> float:
        return self._advance(measurement, reference, None)

    def track(self, measurement: float, reference: float, applied: float) -> None:
        self._advance(measurement, reference, applied)

    def _advance(self, measurement: float, reference: float, applied: float | None) -> float:
        e = measurement - reference
        fault = not math.isfinite(e)
        if fault:
            if self.on_nonfinite == "raise" and applied is None:
                raise NonFiniteMeasurementError(
                    f"non-finite input to the controller: measurement = {float(measurement)}, "
                    f"reference = {float(reference)}; the controller state is unchanged"
                )
            e = self._internals.error
        self._e.append(e)
        if applied is None:
            self.inner.step(e, 0.0)
        else:
            self.inner.track(e, 0.0, applied - self._last_v())
        u_fb = self.inner.internals.command  # the inner feedback, unsaturated
        N, m, h, kr = self.period, self.lead, self._half, self.gain
        V, E = self._v, self._e
        # v(k) = sum_i q_i [v(k-N+i-h) - kr e(k-N+m+i-h)]
        v = 0.0
        for i, qi in enumerate(self.q):
            back = N - i + h
            v += qi * (V[-back] - kr * E[-1 - (back - m)])
        u = u_fb + v
        if applied is not None:
            ua = applied
        else:
            ua = self._internals.applied if fault else self.limits.clip(u)
        V.append(ua - u_fb if ua != u else v)  # anti-windup: remember what was applied
        self._internals = Internals(e, u, ua, u, -v, ua != u, fault, e)
        return ua

    def _last_v(self) -> float:
        """The memory's output for the coming sample, for tracking the inner controller."""
        N, m, h, kr = self.period, self.lead, self._half, self.gain
        V, E = self._v, self._e
        return sum(
            qi * (V[-(N - i + h)] - kr * E[-1 - (N - i + h - m)]) for i, qi in enumerate(self.q)
        )

    @property
    def internals(self) -> Internals:
        return self._internals

    def snapshot(self) -> Snapshot:
        return Snapshot(
            f"PlugInRC#{id(self):x}",
            (self.inner.snapshot(), tuple(self._v), tuple(self._e), tuple(self._internals)),
        )

    def restore(self, snapshot: Snapshot) -> None:
        if not isinstance(snapshot, Snapshot) or snapshot.owner != f"PlugInRC#{id(self):x}":
            raise ConfigurationError("snapshot cannot be restored into this plug-in RC")
        inner, w, e, internals = snapshot.values
        self.inner.restore(inner)
        self._v = deque(w, maxlen=self._v.maxlen)
        self._e = deque(e, maxlen=self._e.maxlen)
        self._internals = Internals(*internals)
