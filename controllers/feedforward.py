"""Reference feedforward from a plant model, and a controller that adds it to any feedback.

Two generators, each a pure function of the reference sequence with the preview it needs
(the caller knows its future reference and hands it over; nothing here reads a clock or a
simulator):

- :class:`ZPETCFeedforward`: Tomizuka's zero-phase-error tracking controller (M. Tomizuka,
  "Zero phase error tracking algorithm for digital control", ASME J. Dyn. Sys. Meas. Control
  109(1):65-68, 1987). With the plant of eq. (1) written G(q^-1) = q^-d B(q^-1) / A(q^-1),
  d = 1 + input_delay, and B = B_a B_u split into the zeros it may cancel (B_a: inside the
  circle of radius ``cancel_radius``) and those it may not (B_u: outside it, on or beyond the
  unit circle, or too close to it, monic in q^-1, degree s),

      u_ff(k) = A(q^-1) B_u*(q^-1) / (B_a(q^-1) B_u(1)^2) r(k + d + s),

  where B_u*(q^-1) = u_s + u_(s-1) q^-1 + ... + u_0 q^-s is B_u with its coefficients
  reversed. Then G u_ff = B_u(q^-1) B_u(q) / B_u(1)^2 r: the product is real and positive at
  every frequency (zero phase error), one at DC, and its gain error is
  1 - |B_u(e^{j w})|^2 / B_u(1)^2 (:meth:`ZPETCDesign.gain_error`). The preview it needs is
  d + s samples of future reference. Without unacceptable zeros it is the plant's exact
  stable inverse.
- :class:`VelocityFeedforward`: the low-frequency inverse of the model, G^-1(s) ~ c0 + c1 s
  + c2 s^2 (Taylor series of G^-1(e^{sT}) at s = 0; c0 = 0 for an integrating axis), on the
  reference's velocity and acceleration (central differences, one sample of preview).

:class:`FeedforwardController` adds a generator's u_ff(k) to the command of a feedback
controller (the 2-degree-of-freedom structure). The feedback sees the drive's limits shifted
by -u_ff(k), so that its anti-windup (for the NMSS: the observer driven with the applied
command) sees the share of the applied command that is its own, consistently: with e =
y - r, the feedforward's effect on e is part of what the feedback's model explains as the
loop's periodic disturbance, and what remains for it to learn is only G u_ff - r.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import feedforward_lowering
from .base import Controller, Internals, Snapshot, checked_internals
from .errors import ConfigurationError, NonFiniteMeasurementError
from .kernel_python import compile_functions, generator_source
from .memory_lowering import LoweredMemory
from .plant import DiscretePlant

__all__ = [
    "FEEDFORWARD_KINDS",
    "FeedforwardController",
    "VelocityFeedforward",
    "ZPETCDesign",
    "ZPETCFeedforward",
    "low_frequency_inverse",
    "make_feedforward",
    "zpetc_design",
]

FEEDFORWARD_KINDS = ("none", "velocity", "zpetc")
DEFAULT_CANCEL_RADIUS = 0.99  # zeros at least this far out are not cancelled (ZPETC)


@dataclass(frozen=True)
class ZPETCDesign:
    """The ZPETC filter u_ff(k) = N(q^-1) / D(q^-1) r(k + preview).

    Attributes
    ----------
    numerator : tuple of float
        N = A B_u* / B_u(1)^2, coefficients of q^0, q^-1, ...
    denominator : tuple of float
        D = B_a (b1 times the monic factors of the cancelled zeros), of q^0, q^-1, ...
    preview : int
        d + s: the samples of future reference the filter reads.
    cancelled_zeros, kept_zeros : tuple of complex
        The plant's zeros (roots of B in z) cancelled by D, and those left in B_u.
    uncancelled : tuple of float
        B_u, monic in q^-1 (``(1.0,)`` when every zero is cancelled).
    dt : float
        Sample time, s.
    """

    numerator: tuple[float, ...]
    denominator: tuple[float, ...]
    preview: int
    cancelled_zeros: tuple[complex, ...]
    kept_zeros: tuple[complex, ...]
    uncancelled: tuple[float, ...]
    dt: float

    def frequency_response(self, omega: np.ndarray) -> np.ndarray:
        """The filter from r(k) to u_ff(k) at ``omega`` (rad/sample), the preview's advance
        e^{j w preview} included."""
        z1 = np.exp(-1j * np.asarray(omega, dtype=float))
        num = np.polyval(self.numerator[::-1], z1)
        den = np.polyval(self.denominator[::-1], z1)
        return num / den * np.exp(1j * np.asarray(omega) * self.preview)

    def gain_error(self, omega: np.ndarray) -> np.ndarray:
        """Closed form of 1 - G(e^{jw}) F(e^{jw}): 1 - |B_u(e^{jw})|^2 / B_u(1)^2."""
        z1 = np.exp(-1j * np.asarray(omega, dtype=float))
        bu = np.polyval(self.uncancelled[::-1], z1)
        return 1.0 - np.abs(bu) ** 2 / sum(self.uncancelled) ** 2


def _monic(roots) -> np.ndarray:
    """The real polynomial in q^-1 prod (1 - z_i q^-1), coefficients of q^0, q^-1, ..."""
    p = np.poly(np.asarray(roots, dtype=complex)) if len(roots) else np.ones(1)
    return np.real_if_close(p, tol=1e6).real


def zpetc_design(plant: DiscretePlant, *, cancel_radius: float = DEFAULT_CANCEL_RADIUS):
    """Tomizuka's ZPETC (1987) of ``plant`` (module docstring).

    Parameters
    ----------
    plant : DiscretePlant
        The model: G(q^-1) = q^-(1 + input_delay) B(q^-1) / A(q^-1).
    cancel_radius : float
        Zeros of B with |z| < ``cancel_radius`` are cancelled (inverted); the others (outside
        the unit circle, or too close to it for their inverse to be usable) are kept and
        compensated in phase only. 0 < cancel_radius <= 1.

    Returns
    -------
    ZPETCDesign
    """
    if not (isinstance(cancel_radius, (int, float)) and 0.0 < cancel_radius <= 1.0):
        raise ConfigurationError(
            f"ZPETC cancel_radius must be a number in (0, 1]; got {cancel_radius!r}"
        )
    b = np.asarray(plant.b, dtype=float)
    zeros = np.roots(b) if b.size > 1 else np.zeros(0)
    keep = np.abs(zeros) >= cancel_radius
    cancelled, kept = zeros[~keep], zeros[keep]
    b_a = b if not kept.size else b[0] * _monic(cancelled)  # B itself when all are cancelled
    b_u = _monic(kept)
    s = b_u.size - 1
    a = np.concatenate(([1.0], plant.a))
    num = np.convolve(a, b_u[::-1]) / float(np.sum(b_u)) ** 2
    return ZPETCDesign(
        numerator=tuple(float(x) for x in num),
        denominator=tuple(float(x) for x in b_a),
        preview=1 + plant.input_delay + s,
        cancelled_zeros=tuple(complex(z) for z in cancelled),
        kept_zeros=tuple(complex(z) for z in kept),
        uncancelled=tuple(float(x) for x in b_u),
        dt=plant.dt,
    )


def _series(coefficients: Sequence[float], scale: float, order: int) -> np.ndarray:
    """Taylor coefficients in s of sum_i c_i e^{scale i s}, to ``order``."""
    c = np.asarray(coefficients, dtype=float)
    i = np.arange(c.size)
    return np.array([np.sum(c * (scale * i) ** n) / math.factorial(n) for n in range(order + 1)])


def _divide(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """Power series num / den (same length; den[0] != 0)."""
    out = np.zeros_like(num)
    for n in range(num.size):
        out[n] = (num[n] - np.dot(out[:n], den[n:0:-1])) / den[0]
    return out


def low_frequency_inverse(plant: DiscretePlant, order: int = 2) -> tuple[float, ...]:
    """(c0, c1, ..., c_order): G^-1(e^{sT}) = c0 + c1 s + c2 s^2 + ... near s = 0.

    G^-1(e^{sT}) = A(e^{-sT}) e^{d s T} / B(e^{-sT}) with d = 1 + input_delay: the model's
    delays enter as phase lead (in c2). For an integrating axis (A(1) = 0) c0 = 0 and c1 is
    the inverse of its velocity constant.
    """
    T, d = plant.dt, 1 + plant.input_delay
    a = _series([1.0, *plant.a], -T, order)
    delay = np.array([(d * T) ** n / math.factorial(n) for n in range(order + 1)])
    num = np.convolve(a, delay)[: order + 1]
    den = _series(plant.b, -T, order)
    return tuple(float(x) for x in _divide(num, den))


class _Generator:
    """Common part of the feedforward generators: their lowered step
    (:mod:`controllers.feedforward_lowering`) run as the Python source
    :func:`~controllers.kernel_python.generator_source` writes, on deques."""

    preview: int
    kind: str

    def _compile(self, lowered: LoweredMemory) -> None:
        self._lowered = lowered
        self._first, self._later = compile_functions(
            generator_source(lowered), ("first", "later"), f"{self.kind} feedforward", {}
        )
        self._undone = lowered.steady.pushes + lowered.learn.pushes
        self.reset()

    def _check(self, future: Sequence[float]) -> None:
        if len(future) != self.preview + 1:
            raise ConfigurationError(
                f"{self.kind} feedforward needs r(k) .. r(k + {self.preview}), "
                f"{self.preview + 1} samples; got {len(future)}"
            )
        if not all(map(math.isfinite, future)):
            x = next(x for x in future if not math.isfinite(x))
            raise NonFiniteMeasurementError(
                f"{self.kind} feedforward: non-finite reference {x} in its preview; its "
                "state is unchanged"
            )

    def reset(self) -> None:
        """Forget the past: the next step starts the generator at rest on its first
        reference."""
        self._m = [deque([0.0] * n, maxlen=n) for n in self._lowered.sizes]
        self._started = False
        self._steps = 0
        self._dropped: list[float] = []

    def step(self, future: Sequence[float]) -> float:
        """u_ff(k) from ``future`` = [r(k), ..., r(k + preview)]; advances one sample.

        At the first step the planned sequence is the whole preview, preceded by r(k) at
        rest (and the ZPETC's past feedforward that of rest on r(k), the filter's steady
        state), so that a loop starting at rest starts without a jump; from then on only
        ``future[preview]`` enters.

        Raises
        ------
        ConfigurationError
            For a preview of another length.
        NonFiniteMeasurementError
            For a preview that is not finite (the state unchanged).
        """
        self._check(future)
        dropped: list[float] = []
        advance = self._later if self._started else self._first
        u = advance(self._m, dropped.append, *map(float, future))
        self._started, self._dropped = True, dropped
        self._steps += 1
        return u

    def state(self) -> tuple:
        """The memories' entries, oldest first, each a tuple (None before the first step)."""
        kept = len(self._m) - self._lowered.started
        return tuple(tuple(x) if i < kept or self._started else None for i, x in enumerate(self._m))

    def mark(self):
        """What :meth:`undo` needs to take back the next step (None before the first)."""
        return self._steps if self._started else None

    def undo(self, mark) -> None:
        """Take back the one step made since :meth:`mark` returned ``mark``.

        Raises
        ------
        RuntimeError
            When not exactly one step was made since.
        """
        if mark is None:
            self.reset()
            return
        if mark != self._steps - 1:
            raise RuntimeError("undo() takes back the one step made since mark()")
        for memory, oldest in zip(reversed(self._undone), reversed(self._dropped), strict=True):
            self._m[memory].pop()
            self._m[memory].appendleft(oldest)
        self._steps, self._dropped = mark, []

    def load(self, state: tuple) -> None:
        """The memories as :meth:`state` gives them."""
        parts = tuple(state)
        if len(parts) != len(self._m):
            raise ConfigurationError(
                f"a {self.kind} feedforward's state has {len(self._m)} parts; got {len(parts)}"
            )
        sizes = self._lowered.sizes
        self._started = parts[-1] is not None
        self._m = [
            deque([0.0] * n if x is None else map(float, x), maxlen=n)
            for x, n in zip(parts, sizes, strict=True)
        ]


class ZPETCFeedforward(_Generator):
    """u_ff(k) of :func:`zpetc_design` from the reference's preview, one sample a step.

    The filter runs on one sequence s: at each step the preview's newest sample s(k + p) =
    ``future[p]`` enters it and stays as it entered. When the plan changes (a belt-following
    cam whose phase is extrapolated from the belt's speed), the feedforward is then the exact
    inverse of the sequence as it was planned, and the plant's output follows it: the error
    left is the plan's own error p samples ahead, not that error integrated by the axis (a
    filter that re-read the revised samples with its other coefficients would feed the
    integrating axis a bias of N_0 times each revision).

    Its step is the rows of :func:`controllers.feedforward_lowering.zpetc_spec`, lowered; its
    state is (S, U): the planned sequence (``memory_size`` entries, its numerator's length
    and at least its preview + 1) and the past outputs (the denominator's order).

    Parameters
    ----------
    plant : DiscretePlant
        The identified model.
    cancel_radius : float
        See :func:`zpetc_design`.
    """

    kind = "zpetc"

    def __init__(self, plant: DiscretePlant, *, cancel_radius: float = DEFAULT_CANCEL_RADIUS):
        self.design = zpetc_design(plant, cancel_radius=cancel_radius)
        self.preview = self.design.preview
        lowered = self.program()
        self.memory_size = lowered.sizes[0]
        self._compile(lowered)

    def program(self) -> LoweredMemory:
        """The generator's step lowered
        (:func:`controllers.feedforward_lowering.zpetc_program`): what its Python step runs
        and the exported C (:mod:`controllers.export_feedforward`) is written from."""
        design = self.design
        return feedforward_lowering.zpetc_program(
            design.numerator, design.denominator, design.preview
        )


class VelocityFeedforward(_Generator):
    """u_ff(k) = c0 s(k) + c1 s'(k) + c2 s''(k), the coefficients from
    :func:`low_frequency_inverse`, the derivatives by central differences on the planned
    sequence s (one sample of preview: s(k + 1) enters at step k, as in
    :class:`ZPETCFeedforward`).

    Its step is the rows of :func:`controllers.feedforward_lowering.velocity_spec`, lowered;
    its state is ((s(k - 1), s(k)),) before the step."""

    kind = "velocity"
    preview = 1

    def __init__(self, plant: DiscretePlant) -> None:
        self.coefficients = low_frequency_inverse(plant, 2)
        self.dt = plant.dt
        self._compile(self.program())

    def program(self) -> LoweredMemory:
        """The generator's step lowered
        (:func:`controllers.feedforward_lowering.velocity_program`): what its Python step
        runs and the exported C (:mod:`controllers.export_feedforward`) is written from."""
        return feedforward_lowering.velocity_program(self.coefficients, self.dt)


def make_feedforward(kind: str, plant: DiscretePlant):
    """The generator of ``kind`` (one of :data:`FEEDFORWARD_KINDS` but ``"none"``)."""
    if kind == "zpetc":
        return ZPETCFeedforward(plant)
    if kind == "velocity":
        return VelocityFeedforward(plant)
    raise ConfigurationError(
        f"feedforward {kind!r} is unknown; known: {', '.join(FEEDFORWARD_KINDS)}"
    )


class FeedforwardController(Controller):
    """A feedback controller with reference feedforward added to its command.

    Parameters
    ----------
    inner : LinearController or a controller with the same limit hooks
        The feedback (NMSS, minimal, PID, plug-in RC). It keeps acting on e = y - r; its
        limits are shifted by -u_ff(k) at each step, so that its saturation and anti-windup
        see its own share of the applied command.
    feedforward : ZPETCFeedforward or VelocityFeedforward
        The generator. Its preview r(k) .. r(k + ``preview``) is given before each step by
        :meth:`set_preview` (the environment does, from the task's plan); without one, the
        step's reference is held over the preview.

    Notes
    -----
    On a fault (a non-finite measurement held by ``on_nonfinite="hold"``) the feedback holds
    its last command and the feedforward goes on: it reads the reference only.
    """

    def __init__(self, inner: Controller, feedforward) -> None:
        if not (hasattr(inner, "saturation_lower") and hasattr(inner, "saturation_upper")):
            raise ConfigurationError(
                f"feedforward needs a built-in feedback controller (a LinearController or the "
                f"plug-in RC); got a {type(inner).__name__}"
            )
        self.inner = inner
        self.feedforward = feedforward
        self.preview = feedforward.preview
        self.dt, self.limits, self.on_nonfinite = inner.dt, inner.limits, inner.on_nonfinite
        self.saturation_lower, self.saturation_upper = (
            inner.saturation_lower,
            inner.saturation_upper,
        )
        if hasattr(inner, "set_period"):
            self.set_period = inner.set_period
        self.reset()

    def __getattr__(self, name):
        # design, analysis, gains, kernel_spec ...: the feedback's (for logging and summaries)
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def reset(self) -> None:
        self.inner.reset()
        self.feedforward.reset()
        self._future: Sequence[float] | None = None
        self._uff = 0.0
        self._internals = self.inner.internals

    def set_preview(self, future: Sequence[float]) -> None:
        """The reference r(k) .. r(k + preview) of the coming step."""
        self._future = future

    def _offset(self, reference: float) -> float:
        future = self._future
        if future is None or future[0] != reference:
            future = (reference,) * (self.preview + 1)
        self._future = None
        return self.feedforward.step(future)

    def step(self, measurement: float, reference: float) -> float:
        ff = self.feedforward
        # a generator of one's own may not take its step back (mark and undo)
        future, mark = self._future, (ff.mark() if hasattr(ff, "mark") else None)
        uff = self._offset(reference)
        inner = self.inner
        inner.saturation_lower, inner.saturation_upper = (
            self.saturation_lower - uff,
            self.saturation_upper - uff,
        )
        try:
            inner.step(measurement, reference)
        except Exception:  # the feedback refused the step: the generator as it was too
            if hasattr(ff, "undo"):
                ff.undo(mark)
            self._future = future
            raise
        finally:
            inner.saturation_lower, inner.saturation_upper = (
                self.saturation_lower,
                self.saturation_upper,
            )
        return self._record(uff)

    def track(self, measurement: float, reference: float, applied: float) -> None:
        uff = self._offset(reference)
        self.inner.track(measurement, reference, applied - uff)
        self._record(uff)

    def _record(self, uff: float) -> float:
        i = self.inner.internals
        self._uff = uff
        self._internals = Internals(
            i.error,
            i.command + uff,
            self.limits.clip(i.applied + uff),  # the sum within the limits to the last bit
            i.u_tilde + uff,
            i.disturbance_estimate,
            i.saturated,
            i.fault,
            i.predicted_error,
        )
        return self._internals.applied

    @property
    def internals(self) -> Internals:
        return self._internals

    @property
    def feedforward_command(self) -> float:
        """u_ff(k) of the last step (V)."""
        return self._uff

    def snapshot(self) -> Snapshot:
        return Snapshot(
            f"Feedforward#{id(self):x}",
            (self.inner.snapshot(), self.feedforward.state(), self._uff, tuple(self._internals)),
        )

    def restore(self, snapshot: Snapshot) -> None:
        if not isinstance(snapshot, Snapshot) or snapshot.owner != f"Feedforward#{id(self):x}":
            got = snapshot.owner if isinstance(snapshot, Snapshot) else type(snapshot).__name__
            raise ConfigurationError(f"snapshot of {got!r} cannot be restored into this controller")
        inner, ff, uff, internals = snapshot.values
        internals = checked_internals(internals)
        self.inner.restore(inner)
        self.feedforward.load(ff)
        self._uff, self._internals = float(uff), internals
