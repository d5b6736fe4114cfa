"""The plug-in repetitive controller as the literature builds it: a period memory that shifts
the reference of a stabilized closed loop, through a learning filter that inverts that loop.

After Tomizuka, Tsao and Chew ("Analysis and synthesis of discrete-time repetitive
controllers", ASME J. Dyn. Sys. Meas. Control 111(3):353-358, 1989): with the inner feedback
(a PID) closed around the plant, T(q^-1) the closed loop from its reference to the output,
e(k) = y(k) - r(k) and N samples per period, the memory

    v(k) = Q(q) [v(k - N) - kr q^m L(q) e(k - N)]

is added to the inner loop's reference, r'(k) = r(k) + v(k). L is the ZPETC of T
(:func:`controllers.feedforward.zpetc_design` on :func:`closed_loop_plant`: L T is real and
positive at every frequency, one where every zero of T is cancelled), Q a zero-phase
low-pass FIR centred on one period ago, m an optional extra lead. From cycle j to j + 1 each
harmonic of the error is multiplied by the learning factor

    F(w) = Q(e^{jw}) (1 - kr e^{jwm} L(e^{jw}) T(e^{jw})),

and the memory converges, for any periodic reference and disturbance, when
||F||_inf < 1 (the small-gain condition of the period delay's loop). The gain kr is chosen
(:func:`learning_gain`) as the smallest on a grid of 0.05 for which |F| <= 0.5 at every
harmonic of the period up to Q's cut-off (|Q| = 0.5), on the identified model, and
||F||_inf < 1 is checked on a dense grid of frequencies.

While the command saturates the memory stops learning (it keeps its Q-filtered content):
the inner PID's back-calculation handles the saturation of its own loop.
"""

from __future__ import annotations

import math

import numpy as np

from .base import (
    Controller,
    Internals,
    LinearController,
    Snapshot,
    check_step_inputs,
    checked_internals,
)
from .errors import (
    ConfigurationError,
    DesignError,
    NonFiniteCommandError,
    NonFiniteMeasurementError,
)
from .feedforward import ZPETCFeedforward
from .period_memory import checked_memory_state, memory_sizes, memory_taps, period_memory
from .plant import DiscretePlant

__all__ = [
    "TARGET_LEARNING_FACTOR",
    "ReferenceRepetitiveController",
    "closed_loop_plant",
    "learning_factor",
    "learning_gain",
    "lowpass_q",
]

_new = tuple.__new__  # builds a step's Internals (a NamedTuple) without its Python __new__

TARGET_LEARNING_FACTOR = 0.5  # per cycle, at each harmonic up to Q's cut-off


def closed_loop_plant(plant: DiscretePlant, inner: LinearController) -> DiscretePlant:
    """T(q^-1), the loop of ``inner`` closed around ``plant``, from the inner's reference to
    the output, as a :class:`DiscretePlant` (eq. (1) form).

    With u = C(q^-1) e, e = y - r (the controllers' convention) and G = q^-d B / A:
    T = -G C / (1 - G C). C is the inner controller as implemented (its kernel probed by
    :meth:`LinearController.state_space`).
    """
    A_c, B_c, C_c, D_c = inner.state_space()
    from scipy.signal import ss2tf  # only here: `import controllers` stays light

    num_c, den_c = ss2tf(A_c, B_c, C_c, D_c)
    num_c = np.atleast_1d(np.squeeze(num_c))  # in z descending = q^-1 ascending (same length)
    ng = np.array([0.0, *plant.delayed_b])
    dg = np.array([1.0, *plant.a])
    gc = np.convolve(ng, num_c)
    dd = np.convolve(dg, den_c)
    size = max(gc.size, dd.size)
    gc, dd = np.pad(gc, (0, size - gc.size)), np.pad(dd, (0, size - dd.size))
    den = dd - gc
    num = -gc / den[0]
    den = den / den[0]
    big = np.abs(num) > 1e-12 * np.max(np.abs(num))
    first, last = int(np.argmax(big)), int(len(big) - np.argmax(big[::-1]))
    tail = np.abs(den) > 1e-14
    a_last = int(len(tail) - np.argmax(tail[::-1]))
    return DiscretePlant(
        a=den[1:a_last] if a_last > 1 else (0.0,),
        b=num[first:last],
        dt=plant.dt,
        input_delay=first - 1,
    )


def lowpass_q(cutoff_hz: float, dt: float, half: int = 15) -> tuple[float, ...]:
    """Zero-phase FIR low-pass of 2 ``half`` + 1 taps: a Hann-windowed sinc of cut-off
    ``cutoff_hz`` (where |Q| is about 0.5), scaled to sum to 1 (Q(1) = 1)."""
    if not (math.isfinite(cutoff_hz) and 0 < cutoff_hz < 0.5 / dt):
        raise ConfigurationError(
            f"Q cut-off must be between 0 and the Nyquist frequency {0.5 / dt} Hz; got {cutoff_hz}"
        )
    if int(half) != half or half < 1:
        raise ConfigurationError(f"Q half-length must be a whole number >= 1; got {half}")
    n = np.arange(-half, half + 1)
    fc = cutoff_hz * dt
    taps = 2 * fc * np.sinc(2 * fc * n) * (0.5 + 0.5 * np.cos(np.pi * n / (half + 1)))
    taps /= taps.sum()
    return tuple(float(x) for x in (taps + taps[::-1]) / 2)


def _q_response(q, omega):
    h = len(q) // 2
    n = np.arange(-h, h + 1)
    return np.real(np.exp(-1j * np.outer(omega, n)) @ np.asarray(q))


def learning_factor(
    plant: DiscretePlant, inner: LinearController, *, q, gain: float, lead: int, omega
) -> np.ndarray:
    """|F(w)| = |Q (1 - kr e^{jwm} L T)| at ``omega`` (rad/sample), on ``plant``."""
    return _factor(_loop_responses(plant, inner), q, gain, lead, omega)


def _loop_responses(plant, inner):
    T = closed_loop_plant(plant, inner)
    L = ZPETCFeedforward(T).design
    return lambda omega: L.frequency_response(omega) * T.frequency_response(omega)


def _factor(lt, q, gain, lead, omega):
    omega = np.asarray(omega, dtype=float)
    g = lt(omega) * np.exp(1j * omega * lead)
    return np.abs(_q_response(q, omega) * (1 - gain * g))


def learning_gain(
    plant: DiscretePlant,
    inner: LinearController,
    *,
    q,
    lead: int,
    period: int,
    target: float = TARGET_LEARNING_FACTOR,
) -> float:
    """The smallest kr in 0.05, 0.10, ..., 1 for which |F| <= ``target`` at every harmonic
    2 pi i / ``period`` up to Q's cut-off (|Q| >= 0.5), with ||F||_inf < 1 on a grid of 4096
    frequencies up to Nyquist. Raises :class:`DesignError` naming the best found otherwise."""
    harmonics = 2 * np.pi * np.arange(1, period // 2 + 1) / period
    band = harmonics[_q_response(q, harmonics) >= 0.5]
    dense = np.linspace(1e-4, np.pi, 4096)
    best = (math.inf, None)
    lt = _loop_responses(plant, inner)
    # Q and e^{jwm} L T at the band and the grid, evaluated once for every gain
    qb, gb = _q_response(q, band), lt(band) * np.exp(1j * band * lead)
    qd, gd = _q_response(q, dense), lt(dense) * np.exp(1j * dense * lead)
    for kr in np.arange(1, 21) * 0.05:
        worst = float(np.max(np.abs(qb * (1 - kr * gb))))
        peak = float(np.max(np.abs(qd * (1 - kr * gd))))
        if worst <= target and peak < 1:
            return float(kr)
        best = min(best, (worst, kr), key=lambda x: x[0])
    raise DesignError(
        f"no learning gain in (0, 1] keeps the learning factor at or below {target} up to Q's "
        f"cut-off with ||Q(1 - kr L T)||_inf < 1; the best, kr = {best[1]}, gives {best[0]:.3g}"
    )


class ReferenceRepetitiveController(Controller):
    """A period memory on the reference of an inner feedback loop (module docstring).

    Parameters
    ----------
    inner : LinearController
        The stabilizing feedback (a PID); it steps on y - (r + v) with its own anti-windup.
    plant : DiscretePlant
        The model the learning filter L (the ZPETC of the closed loop) is designed on.
    period : int
        Samples per period N.
    gain : float, optional
        kr; default :func:`learning_gain`'s.
    lead : int
        Extra lead m in samples (default 0: L already compensates T's phase).
    q_filter : sequence of float
        Symmetric FIR taps of Q, odd length, summing to at most 1; default
        :func:`lowpass_q` at 10 Hz (31 taps).
    """

    def __init__(
        self,
        inner: LinearController,
        plant: DiscretePlant,
        *,
        period: int,
        gain: float | None = None,
        lead: int = 0,
        q_filter=None,
    ) -> None:
        if not isinstance(inner, LinearController):
            raise ConfigurationError(
                f"the inner controller must be a LinearController; got {inner!r}"
            )
        if isinstance(period, bool) or int(period) != period or period < 4:
            raise ConfigurationError(f"plug-in RC period must be a whole number >= 4; got {period}")
        q = list(lowpass_q(10.0, inner.dt) if q_filter is None else (float(x) for x in q_filter))
        if len(q) % 2 != 1 or not np.allclose(q, q[::-1]) or sum(q) > 1 + 1e-12:
            raise ConfigurationError(
                f"q_filter must be symmetric, of odd length, summing to at most 1; got {q}"
            )
        self.inner = inner
        self.closed_loop = closed_loop_plant(plant, inner)
        #: L, the ZPETC of the closed loop on the errors (its state is the period memory's)
        self.learning_filter = ZPETCFeedforward(self.closed_loop)
        p, half = self.learning_filter.preview, len(q) // 2
        if isinstance(lead, bool) or int(lead) != lead or lead < 0 or half + lead + p > period:
            raise ConfigurationError(
                f"plug-in RC lead must be a whole number in [0, {period - half - p}] (the period "
                f"less Q's half-length {half} and the learning filter's preview {p}, or the "
                f"memory would read a future error); got {lead}"
            )
        if gain is None:
            gain = learning_gain(plant, inner, q=q, lead=int(lead), period=int(period))
        if isinstance(gain, bool) or not (
            isinstance(gain, (int, float)) and math.isfinite(gain) and gain >= 0
        ):
            raise ConfigurationError(f"plug-in RC gain must be finite and >= 0; got {gain!r}")
        self.period, self.gain, self.lead, self.q = int(period), float(gain), int(lead), q
        dense = np.linspace(1e-4, np.pi, 4096)
        lt = _loop_responses(plant, inner)
        #: ||Q (1 - kr L T)||_inf on the design model: below 1 for convergence
        self.peak_learning_factor = float(np.max(_factor(lt, q, self.gain, self.lead, dense)))
        if not self.peak_learning_factor < 1:
            raise DesignError(
                f"plug-in RC gain {self.gain} with lead {self.lead}: ||Q(1 - kr L T)||_inf = "
                f"{self.peak_learning_factor:.3g} on the design model, not below 1 (the memory "
                "would diverge); choose a smaller gain"
            )
        self.dt, self.limits, self.on_nonfinite = inner.dt, inner.limits, inner.on_nonfinite
        # v(k) += q_i [v(k-N+i-h) - kr Le(k-N+i-h+m)], Le(k-p) being this step's filtered error
        taps = memory_taps(q, self.period, self.lead, p)
        self._sizes = memory_sizes(self.learning_filter, taps, self.period)
        self._memory = period_memory(self.learning_filter, taps, self.gain, self.period)
        self.reset()

    # the limits the step saturates to: the inner's (a feedforward wrapper shifts them)
    @property
    def saturation_lower(self) -> float:
        return self.inner.saturation_lower

    @saturation_lower.setter
    def saturation_lower(self, value: float) -> None:
        self.inner.saturation_lower = value

    @property
    def saturation_upper(self) -> float:
        return self.inner.saturation_upper

    @saturation_upper.setter
    def saturation_upper(self, value: float) -> None:
        self.inner.saturation_upper = value

    def reset(self) -> None:
        self.inner.reset()
        self._memory.reset()
        self._internals = self.inner.internals

    def step(self, measurement: float, reference: float) -> float:
        if type(measurement) is float and type(reference) is float:
            e = measurement - reference
            if e - e == 0.0:  # finite: the usual step, without _advance's checks
                memory = self._memory
                v = memory.learn(e, True)
                if v is not None:
                    inner = self.inner
                    try:
                        inner.step(measurement, reference + v)
                    except Exception:  # the inner refused the step: the memory as it was too
                        memory.undo()
                        raise
                    i = inner.internals
                    memory.commit(i.saturated)
                    self._internals = _new(
                        Internals,
                        (e, i.command, i.applied, i.u_tilde, 0.0, i.saturated, i.fault, e),
                    )
                    return i.applied
        return self._advance(measurement, reference, None)

    def track(self, measurement: float, reference: float, applied: float) -> None:
        self._advance(measurement, reference, applied)

    def _advance(self, measurement, reference, applied) -> float:
        check_step_inputs(measurement, reference)
        e = measurement - reference
        fault = not math.isfinite(e)
        if fault:
            if self.on_nonfinite == "raise" and applied is None:
                raise NonFiniteMeasurementError(
                    f"non-finite input to the controller: measurement = {float(measurement)}, "
                    f"reference = {float(reference)}; the controller state is unchanged"
                )
            e = self._internals.error
        memory = self._memory
        v = memory.learn(e, not fault)
        if v is None:
            # A finite error so large that the learning filter overflows: nothing of it enters
            # the memory. Refused as a non-finite step, or held as one: the last error learned.
            if self.on_nonfinite == "raise" and applied is None:
                raise NonFiniteCommandError(
                    f"the step with measurement = {float(measurement)}, reference = "
                    f"{float(reference)} overflows the plug-in RC's memory; the controller "
                    "state is unchanged"
                )
            fault, e = True, self._internals.error
            v = memory.learn(e, False)
        try:
            if applied is None:
                self.inner.step(measurement, reference + v)
            else:
                self.inner.track(measurement, reference + v, applied)
        except Exception:  # the inner refused the step (a type, a non-finite value): the memory
            memory.undo()  # as it was too
            raise
        i = self.inner.internals
        memory.commit(i.saturated)
        self._internals = Internals(
            e, i.command, i.applied, i.u_tilde, 0.0, i.saturated, fault or i.fault, e
        )
        return i.applied

    @property
    def internals(self) -> Internals:
        return self._internals

    @property
    def learned_reference(self) -> float:
        """v(k-1), the memory's last shift of the reference (m)."""
        return self._memory.last

    def snapshot(self) -> Snapshot:
        return Snapshot(
            f"ReferenceRC#{id(self):x}",
            (self.inner.snapshot(), *self._memory.state(), tuple(self._internals)),
        )

    def restore(self, snapshot: Snapshot) -> None:
        if not isinstance(snapshot, Snapshot) or snapshot.owner != f"ReferenceRC#{id(self):x}":
            got = snapshot.owner if isinstance(snapshot, Snapshot) else type(snapshot).__name__
            raise ConfigurationError(f"snapshot of {got!r} cannot be restored into this controller")
        values = snapshot.values
        if not isinstance(values, tuple) or len(values) < 3:
            raise ConfigurationError(
                "snapshot values must be a tuple of the inner controller's snapshot, the "
                f"memory's parts and the internals; got {type(values).__name__}"
            )
        inner, *memory, internals = values
        internals = checked_internals(internals)
        memory = checked_memory_state(memory, self._sizes)
        self.inner.restore(inner)
        self._memory.load(*memory)
        self._internals = internals
