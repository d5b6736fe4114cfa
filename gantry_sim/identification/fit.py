"""Fitting a continuous transfer function to frequency-response data, stable by construction,
and choosing its order from the data.

:func:`fit_transfer_function` fits a given order. Sanathanan-Koerner iterations (a linear
least-squares fit of N(s) - H D(s), reweighted by the previous denominator) give a starting
model; as in vector fitting (B. Gustavsen and A. Semlyen, "Rational approximation of
frequency domain responses by vector fitting", IEEE Trans. Power Delivery 14(3):1052-1061,
1999), the denominator's unstable roots are flipped into the left half-plane at every
iteration. A nonlinear least-squares refinement of the log-ratio (magnitude in decibels and
phase in degrees / 5 together) then finishes it, with the denominator written as a product of
factors s^2 + e^u s + e^v and s + e^u: every coefficient positive, so every pole stable
whatever the data. Frequencies are scaled by the largest one for conditioning.

:func:`select_order` fits every candidate order on two thirds of the frequencies and scores
it on the third it did not see (every third frequency, the band's ends kept in the fit). A
candidate whose poles lie where the data cannot place them (below the lowest tested frequency
but for the integrator, or above ten times the highest) is not supported. Of the supported
ones it takes the fewest coefficients whose held-out error is at most twice the best
(:data:`ORDER_TOLERANCE`), or within the data's noise of it, and fits it again on every
frequency.
Akaike's criterion is reported beside it.

Pure numpy/scipy: usable on measured data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

__all__ = [
    "ORDER_TOLERANCE",
    "CandidateFit",
    "FitError",
    "FittedModel",
    "OrderChoice",
    "candidate_orders",
    "fit_transfer_function",
    "noise_floor",
    "select_order",
]

# The chosen order's held-out error is at most this much above the best candidate's (twice
# it), or above it by no more than the data's own noise (at least MIN_NOISE_FLOOR). On the
# servo drives what the best fits leave is the axes' nonlinearity (friction, ripple, the
# encoder's count), 10 to 100 times the points' noise: coefficients that halve it fit that
# distortion, not the linear dynamics a design uses (Y's 7-pole, 6-zero fit halves it, and
# the NMSS designed from it is unstable on the rig; its 5-pole, 4-zero fit is within twice
# the best, and both the NMSS and the PID with ZPETC track better from it).
ORDER_TOLERANCE = 1.0
MIN_NOISE_FLOOR = 1e-3  # residual units (dB, deg / 5): 0.001 dB is no difference to a design
HOLD_OUT_EVERY = 3  # every third frequency, from the second, is held out of the candidates' fits
MAX_POLES = 8  # the candidates: 2 to 8 poles (the integrator one of them), fewer zeros
DEG_PER_DB = 5.0  # the residual weighs 5 degrees of phase as 1 dB of magnitude
FAR_BAND = 10.0  # a pole above this many times the highest frequency is not supported
# The candidates' refinement stops after this many evaluations per coefficient (the chosen
# order is fitted again on every frequency with 50): a candidate that has not converged by then
# is not one the criterion would pick (measured on the three axes: the same choice, 3 times
# faster).
CANDIDATE_EFFORT = 15
# Each factor's s coefficient is at least this (in s over the highest frequency): its roots
# stay strictly stable, a real part of at least 5e-10 times the highest frequency.
DAMPING_FLOOR = 1e-9


class FitError(ValueError):
    """The data cannot support the requested fit; the message says why."""


@dataclass(frozen=True)
class FittedModel:
    """G(s) = gain * prod(s - zeros) / prod(s - poles), with the fit's error over the data."""

    zeros: np.ndarray
    poles: np.ndarray
    gain: float
    max_error_db: float
    max_error_deg: float
    rms_error_db: float

    def response(self, freq_hz) -> np.ndarray:
        s = 2j * math.pi * np.asarray(freq_hz, dtype=float)
        num = np.prod([s - z for z in self.zeros], axis=0) if self.zeros.size else np.ones_like(s)
        den = np.prod([s - p for p in self.poles], axis=0)
        return self.gain * num / den


@dataclass(frozen=True)
class CandidateFit:
    """One candidate order of :func:`select_order`, fitted on the frequencies it kept."""

    poles: int
    zeros: int
    coefficients: int
    held_out_rms: float  # RMS of the residual (dB, deg / 5) on the held-out frequencies
    held_out_max_db: float
    held_out_max_deg: float
    aic: float  # Akaike's criterion on the fitted frequencies
    supported: bool
    reason: str  # why it is not supported ("" when it is)
    model: FittedModel | None = field(default=None, repr=False, compare=False)  # the fit

    def as_dict(self) -> dict:
        return {
            "poles": self.poles,
            "zeros": self.zeros,
            "coefficients": self.coefficients,
            "held_out_rms": _finite(self.held_out_rms),
            "held_out_max_db": _finite(self.held_out_max_db),
            "held_out_max_deg": _finite(self.held_out_max_deg),
            "aic": _finite(self.aic),
            "supported": self.supported,
            "reason": self.reason,
        }


@dataclass(frozen=True)
class OrderChoice:
    """The order :func:`select_order` chose, its model fitted on every frequency, and the
    candidates it chose from."""

    poles: int
    zeros: int
    model: FittedModel
    candidates: tuple[CandidateFit, ...]
    held_out: tuple[float, ...]  # Hz

    def as_dict(self) -> dict:
        return {
            "criterion": (
                f"the fewest coefficients whose error on the held-out frequencies (every "
                f"{HOLD_OUT_EVERY}rd) is at most {1 + ORDER_TOLERANCE:g} times the best "
                "supported candidate's, or within the points' noise of it; supported: no pole "
                "below the "
                f"lowest tested frequency (but the integrator) nor above {FAR_BAND:g} "
                "times the highest"
            ),
            "chosen": [self.poles, self.zeros],
            "held_out_hz": list(self.held_out),
            "candidates": [c.as_dict() for c in self.candidates],
        }


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _errors(model_resp, data):
    q = model_resp / data
    db = 20 * np.log10(np.abs(q))
    deg = np.angle(q, deg=True)
    return db, deg


def _check(f, H, poles, zeros, integrator, sample_rate) -> None:
    if f.size != H.size:
        raise FitError(f"{f.size} frequencies but {H.size} response values")
    if f.size == 0 or np.any(~np.isfinite(f)) or np.any(f <= 0):
        raise FitError("frequencies must be positive and finite")
    if np.any(np.diff(f) <= 0):
        raise FitError("frequencies must be strictly increasing")
    if np.any(~np.isfinite(H)) or np.any(H == 0):
        raise FitError("the response must be finite and non-zero at every frequency")
    if sample_rate is not None and np.any(f >= sample_rate / 2):
        bad = f[f >= sample_rate / 2]
        raise FitError(
            f"frequencies {bad.tolist()} Hz are at or above the Nyquist frequency "
            f"{sample_rate / 2:g} Hz of the test (sample rate {sample_rate:g} Hz)"
        )
    for name, value in (("poles", poles), ("zeros", zeros)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise FitError(f"the number of {name} must be a whole number; got {value!r}")
    if zeros < 0 or poles < 1 or zeros >= poles + (0 if integrator else 1):
        raise FitError(
            f"orders must satisfy 0 <= zeros < poles (zeros <= poles without the integrator), "
            f"poles >= 1; got {poles} poles, {zeros} zeros"
        )
    unknowns = (zeros + 1) + poles - (1 if integrator else 0)
    if 2 * f.size <= unknowns:
        raise FitError(
            f"{f.size} frequencies give {2 * f.size} real equations, not enough for the "
            f"{unknowns} coefficients of {zeros} zeros and {poles} poles"
        )


def _flipped(roots: np.ndarray) -> np.ndarray:
    """The roots with their unstable ones mirrored into the left half-plane."""
    return np.where(roots.real > 0, -roots.real + 1j * roots.imag, roots)


def _factors(roots: np.ndarray) -> tuple[list[float], int, int]:
    """Stable roots (normalized s) as the factors' log-coefficients: (u, v) of each complex
    pair's s^2 + (e^u + DAMPING_FLOOR) s + e^v, then u of each real root's
    s + e^u + DAMPING_FLOOR: however far the refinement drives u, the roots stay in the open
    left half-plane."""
    tiny = 1e-8
    roots = np.where(roots.real > -tiny, -tiny + 1j * roots.imag, roots)  # strictly stable
    pairs = sorted((p for p in roots if p.imag > tiny), key=abs)
    reals = sorted(p.real for p in roots if abs(p.imag) <= tiny)
    # A conjugate pair whose partner was taken as real (rounding): keep the count right.
    missing = roots.size - 2 * len(pairs) - len(reals)
    reals += [-tiny] * missing
    theta = []
    for p in pairs:
        theta += [math.log(-2 * p.real - DAMPING_FLOOR), math.log(abs(p) ** 2)]
    theta += [math.log(-r - DAMPING_FLOOR) for r in reals]
    return theta, len(pairs), len(reals)


def _fit(f, H, poles, zeros, integrator, iterations, effort: int = 50) -> FittedModel:
    """The fit of the module's docstring at one order, on validated data: stable poles.
    ``effort``: the refinement's evaluations at most, per coefficient."""
    w0 = 2 * math.pi * f.max()
    s = 2j * math.pi * f / w0  # normalized
    sint = s if integrator else np.ones_like(s)
    free_den = poles - (1 if integrator else 0)
    weight = 1.0 / np.abs(H)

    # Sanathanan-Koerner: minimise |(N - H D) / (H D_prev)|, the roots flipped each time.
    Dprev = np.ones_like(s)
    roots = np.array([], dtype=complex)
    previous = None
    for _ in range(iterations):
        scale = (weight / np.abs(Dprev))[:, None]
        cols = [s**k for k in range(zeros + 1)]
        cols += [-H * sint * s**k for k in range(free_den)]
        A = np.array(cols).T * scale
        rhs = H * sint * s**free_den * scale[:, 0]
        M = np.vstack((A.real, A.imag))
        r = np.concatenate((rhs.real, rhs.imag))
        theta, *_ = np.linalg.lstsq(M, r, rcond=None)
        a = np.concatenate((theta[zeros + 1 :], [1.0]))
        roots = _flipped(np.roots(a[::-1])) if free_den else roots
        Dprev = sint * (np.prod([s - p for p in roots], axis=0) if free_den else 1.0)
        if previous is not None and np.allclose(theta, previous, rtol=1e-10, atol=1e-12):
            break
        previous = theta

    log_den, npair, nreal = _factors(roots)

    def den(th):
        D = sint.copy()
        for i in range(npair):
            D = D * (s**2 + (np.exp(th[2 * i]) + DAMPING_FLOOR) * s + np.exp(th[2 * i + 1]))
        for j in range(nreal):
            D = D * (s + np.exp(th[2 * npair + j]) + DAMPING_FLOOR)
        return D

    # The numerator for the starting denominator by linear least squares on N / (H D) = 1.
    cols = np.array([s**k for k in range(zeros + 1)]).T / (H * den(np.asarray(log_den)))[:, None]
    M = np.vstack((cols.real, cols.imag))
    b0, *_ = np.linalg.lstsq(M, np.concatenate((np.ones(f.size), np.zeros(f.size))), rcond=None)
    x0 = np.concatenate((b0, log_den))

    powers = np.array([s**k for k in range(zeros + 1)])  # (zeros + 1, frequencies)
    to_db, to_deg = 20 / math.log(10), 180 / math.pi / DEG_PER_DB

    def residual(x):
        q = np.polyval(x[: zeros + 1][::-1], s) / den(x[zeros + 1 :]) / H
        return np.concatenate((20 * np.log10(np.abs(q)), np.angle(q, deg=True) / DEG_PER_DB))

    def jacobian(x):
        # d log q: s^k / N for the numerator's b_k, -d log D for the factors' u and v.
        th = x[zeros + 1 :]
        N = np.polyval(x[: zeros + 1][::-1], s)
        cols = list(powers / N)
        for i in range(npair):
            eu, ev = np.exp(th[2 * i]), np.exp(th[2 * i + 1])
            quad = s**2 + (eu + DAMPING_FLOOR) * s + ev
            cols += [-eu * s / quad, -ev / quad]
        for j in range(nreal):
            e = np.exp(th[2 * npair + j])
            cols.append(-e / (s + e + DAMPING_FLOOR))
        d = np.array(cols).T
        return np.vstack((to_db * d.real, to_deg * d.imag))

    with np.errstate(all="ignore"):
        sol = least_squares(residual, x0, jac=jacobian, method="lm", max_nfev=effort * x0.size)
        start = np.sum(residual(x0) ** 2)
        better = np.all(np.isfinite(sol.x)) and np.sum(residual(sol.x) ** 2) < start
    x = sol.x if better else x0
    b, th = x[: zeros + 1], x[zeros + 1 :]
    if not np.all(np.isfinite(x)) or abs(b[-1]) < 1e-300:
        raise FitError(
            f"the fit of {poles} poles and {zeros} zeros did not converge to finite "
            "coefficients: fit fewer"
        )
    p = []
    for i in range(npair):
        p += list(np.roots([1.0, np.exp(th[2 * i]) + DAMPING_FLOOR, np.exp(th[2 * i + 1])]))
    p += [-(np.exp(th[2 * npair + j]) + DAMPING_FLOOR) for j in range(nreal)]
    # Back to physical s: N(s/w0)/D(s/w0) = gain * prod(s - z) / prod(s - p).
    p = np.asarray(p, dtype=complex) * w0
    if integrator:
        p = np.concatenate(([0.0], p))
    z = np.roots(b[::-1]).astype(complex) * w0 if zeros else np.array([], dtype=complex)
    gain = float(b[-1] * w0 ** (poles - zeros))
    if not np.isfinite(gain) or not np.all(np.isfinite(p)) or not np.all(np.isfinite(z)):
        raise FitError(f"the fit of {poles} poles and {zeros} zeros is not finite: fit fewer")
    model = FittedModel(z, p, gain, 0.0, 0.0, 0.0)
    db, deg = _errors(model.response(f), H)
    return FittedModel(
        z,
        p,
        gain,
        float(np.max(np.abs(db))),
        float(np.max(np.abs(deg))),
        float(np.sqrt(np.mean(db**2))),
    )


def _unsupported(model: FittedModel, f: np.ndarray, integrator: bool) -> str:
    """Why the data cannot place ``model``'s poles ("" when it can). A factor's coefficient
    that underflowed to 0 is a pole at the origin: below every tested frequency."""
    moving = model.poles[1:] if integrator else model.poles
    low, high = 2 * math.pi * f.min(), FAR_BAND * 2 * math.pi * f.max()
    below = moving[np.abs(moving) < low]
    above = moving[np.abs(moving) > high]
    hz = lambda v: sorted({round(float(abs(x)) / (2 * math.pi), 3) for x in v})  # noqa: E731
    if below.size:
        return f"poles at {hz(below)} Hz, below the lowest tested {f.min():g} Hz"
    if above.size:
        return f"poles at {hz(above)} Hz, above {FAR_BAND:g} times the highest tested"
    return ""


def fit_transfer_function(
    freq_hz,
    response,
    *,
    poles: int = 7,
    zeros: int = 3,
    integrator: bool = True,
    sample_rate: float | None = None,
    iterations: int = 30,
) -> FittedModel:
    """Fit ``zeros`` zeros and ``poles`` poles (one of them at the origin when ``integrator``),
    every pole stable.

    Parameters
    ----------
    freq_hz : array of positive frequencies (Hz), strictly increasing.
    response : complex array, the measured response at those frequencies.
    poles, zeros : int
        The order; ``zeros < poles`` (a strictly proper fit; without the integrator,
        ``zeros <= poles``).
    sample_rate : the test's sampling rate (Hz); every frequency must lie below its Nyquist
        frequency.

    Raises
    ------
    FitError
        On bad data or order, or when the data cannot place the poles (a pole below the
        lowest frequency or above ten times the highest, but for the integrator).
    """
    f = np.asarray(freq_hz, dtype=float).ravel()
    H = np.asarray(response, dtype=complex).ravel()
    _check(f, H, poles, zeros, integrator, sample_rate)
    model = _fit(f, H, poles, zeros, integrator, iterations)
    reason = _unsupported(model, f, integrator)
    if reason:
        raise FitError(
            f"the data ({f.min():g} to {f.max():g} Hz) cannot support {poles} poles and "
            f"{zeros} zeros: the fit put {reason}; fit fewer"
        )
    return model


def candidate_orders(max_poles: int = MAX_POLES, *, integrator: bool = True):
    """The (poles, zeros) :func:`select_order` tries by default: 2 to ``max_poles`` poles, each
    with every number of zeros below it."""
    return tuple((p, z) for p in range(2, max_poles + 1) for z in range(p if integrator else p + 1))


def noise_floor(std: np.ndarray, response: np.ndarray) -> float:
    """The RMS residual (dB, deg / 5) that points of standard deviation ``std`` give a model
    that is exact: complex noise of relative size r moves the log-magnitude by r / sqrt(2)
    nepers and the phase by r / sqrt(2) rad, one standard deviation each."""
    rel = np.abs(std) / np.abs(response) / math.sqrt(2)
    db, deg = 20 / math.log(10) * rel, 180 / math.pi * rel / DEG_PER_DB
    return float(np.sqrt(np.mean(np.concatenate((db, deg)) ** 2)))


def _residual_vector(model: FittedModel, f, H) -> np.ndarray:
    db, deg = _errors(model.response(f), H)
    return np.concatenate((db, deg / DEG_PER_DB))


def select_order(
    freq_hz,
    response,
    *,
    candidates=None,
    integrator: bool = True,
    sample_rate: float | None = None,
    std=None,
) -> OrderChoice:
    """The order the data supports, by the criterion of the module's docstring, fitted on
    every frequency.

    Parameters
    ----------
    freq_hz, response : as :func:`fit_transfer_function`'s.
    candidates : sequence of (poles, zeros), optional
        The orders to try (default :func:`candidate_orders`).
    std : array, optional
        Each point's standard deviation (the response's unit): the held-out error it
        explains, :func:`noise_floor`, is no ground to prefer a larger order.

    Raises
    ------
    FitError
        On bad data, or when no candidate is supported.
    """
    f = np.asarray(freq_hz, dtype=float).ravel()
    H = np.asarray(response, dtype=complex).ravel()
    candidates = tuple(candidates or candidate_orders(integrator=integrator))
    if not candidates:
        raise FitError("no candidate order to choose from")
    held = np.zeros(f.size, dtype=bool)
    held[1:-1:HOLD_OUT_EVERY] = True
    fit_f, fit_H = f[~held], H[~held]
    results = []
    for poles, zeros in candidates:
        _check(fit_f, fit_H, poles, zeros, integrator, sample_rate)
        k = (zeros + 1) + poles - (1 if integrator else 0)
        try:
            model = _fit(fit_f, fit_H, poles, zeros, integrator, 30, CANDIDATE_EFFORT)
        except FitError as exc:
            results.append(
                CandidateFit(
                    poles, zeros, k, math.inf, math.inf, math.inf, math.inf, False, str(exc)
                )
            )
            continue
        r = _residual_vector(model, f[held], H[held])
        rss = float(np.sum(_residual_vector(model, fit_f, fit_H) ** 2))
        n = 2 * fit_f.size
        aic = n * math.log(max(rss, 1e-300) / n) + 2 * k
        db, deg = r[: held.sum()], r[held.sum() :] * DEG_PER_DB
        reason = _unsupported(model, fit_f, integrator)
        results.append(
            CandidateFit(
                poles,
                zeros,
                k,
                float(np.sqrt(np.mean(r**2))),
                float(np.max(np.abs(db))),
                float(np.max(np.abs(deg))),
                aic,
                not reason,
                reason,
                model,
            )
        )
    supported = [c for c in results if c.supported]
    if not supported:
        raise FitError(
            "no candidate order is supported by the data: "
            + "; ".join(f"{c.poles} poles, {c.zeros} zeros: {c.reason}" for c in results[:3])
        )
    best = min(c.held_out_rms for c in supported)
    floor = MIN_NOISE_FLOOR
    if std is not None:
        floor = max(floor, noise_floor(np.asarray(std, dtype=float)[held], H[held]))
    within = [c for c in supported if c.held_out_rms <= best + max(ORDER_TOLERANCE * best, floor)]
    chosen = min(within, key=lambda c: (c.coefficients, c.held_out_rms))
    model = fit_transfer_function(
        f, H, poles=chosen.poles, zeros=chosen.zeros, integrator=integrator, sample_rate=sample_rate
    )
    return OrderChoice(chosen.poles, chosen.zeros, model, tuple(results), tuple(f[held].tolist()))
