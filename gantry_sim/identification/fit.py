"""Fitting a continuous transfer function to frequency-response data.

Sanathanan-Koerner iterations (a linear least-squares fit of N(s) - H D(s), reweighted by the
previous denominator) give a starting model; a nonlinear least-squares refinement of the
log-ratio (magnitude in decibels and phase in degrees together) then finishes it. Frequencies
are scaled by the largest one for conditioning. Pure numpy/scipy: usable on measured data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

__all__ = ["FitError", "FittedModel", "fit_transfer_function"]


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


def _errors(model_resp, data):
    q = model_resp / data
    db = 20 * np.log10(np.abs(q))
    deg = np.angle(q, deg=True)
    return db, deg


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
    """Fit ``zeros`` zeros and ``poles`` poles (one of them at the origin when ``integrator``).

    Parameters
    ----------
    freq_hz : array of positive frequencies (Hz), strictly increasing.
    response : complex array, the measured response at those frequencies.
    sample_rate : the test's sampling rate (Hz); every frequency must lie below its Nyquist
        frequency.
    """
    f = np.asarray(freq_hz, dtype=float).ravel()
    H = np.asarray(response, dtype=complex).ravel()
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
    if zeros < 0 or poles < 1 or zeros > poles or (integrator and poles < 1):
        raise FitError(f"orders must satisfy 0 <= zeros <= poles, poles >= 1; got {zeros}, {poles}")
    free_den = poles - (1 if integrator else 0)  # monic: free_den coefficients
    unknowns = (zeros + 1) + free_den
    if 2 * f.size <= unknowns:
        raise FitError(
            f"{f.size} frequencies give {2 * f.size} real equations, not enough for the "
            f"{unknowns} coefficients of {zeros} zeros and {poles} poles"
        )
    w0 = 2 * math.pi * f.max()
    s = 2j * math.pi * f / w0  # normalized
    sint = s if integrator else np.ones_like(s)

    def num_den(theta):
        b = theta[: zeros + 1]  # N = sum b_k s^k
        a = np.concatenate((theta[zeros + 1 :], [1.0]))  # D' monic
        N = np.polyval(b[::-1], s)
        D = sint * np.polyval(a[::-1], s)
        return N, D

    # Sanathanan-Koerner: minimise |(N - H D) / (H D_prev)|.
    weight = 1.0 / np.abs(H)
    theta = np.zeros(unknowns)
    Dprev = np.ones_like(s)
    for _ in range(iterations):
        cols = [s**k for k in range(zeros + 1)]
        cols += [-H * sint * s**k for k in range(free_den)]
        A = np.array(cols).T * (weight / np.abs(Dprev))[:, None]
        rhs = H * sint * s**free_den * (weight / np.abs(Dprev))
        M = np.vstack((A.real, A.imag))
        r = np.concatenate((rhs.real, rhs.imag))
        new, *_ = np.linalg.lstsq(M, r, rcond=None)
        _, Dnew = num_den(new)
        converged = np.allclose(new, theta, rtol=1e-10, atol=1e-12)
        theta, Dprev = new, Dnew
        if converged:
            break

    def residual(th):
        N, D = num_den(th)
        q = N / D / H
        return np.concatenate((20 * np.log10(np.abs(q)), np.angle(q, deg=True) / 5.0))

    with np.errstate(all="ignore"):
        sol = least_squares(residual, theta, method="lm", max_nfev=200 * unknowns)
    if np.all(np.isfinite(sol.x)) and np.sum(residual(sol.x) ** 2) < np.sum(residual(theta) ** 2):
        theta = sol.x
    b = theta[: zeros + 1]
    a = np.concatenate((theta[zeros + 1 :], [1.0]))
    if abs(b[-1]) < 1e-300:
        raise FitError("the fitted numerator's leading coefficient vanished: fewer zeros fit")
    # Back to physical s: N(s/w0)/D(s/w0) = gain * prod(s - z) / prod(s - p).
    z = np.roots(b[::-1]) * w0 if zeros else np.array([])
    p = np.roots(a[::-1]) * w0
    if integrator:
        p = np.concatenate(([0.0], p))
    gain = b[-1] * w0 ** (poles - zeros)
    moving = p[np.abs(p) > 1e-9 * w0] if integrator else p
    if np.any(moving.real > 0) or np.any(np.abs(moving) > 1e3 * w0) or not np.isfinite(gain):
        raise FitError(
            f"the data ({f.min():g} to {f.max():g} Hz) cannot support {poles} poles and "
            f"{zeros} zeros: "
            f"the fit put poles at {np.round(moving, 1).tolist()} (unstable or far out of "
            "band); fit fewer"
        )
    model = FittedModel(np.asarray(z, complex), np.asarray(p, complex), float(gain), 0, 0, 0)
    db, deg = _errors(model.response(f), H)
    return FittedModel(
        model.zeros,
        model.poles,
        model.gain,
        float(np.max(np.abs(db))),
        float(np.max(np.abs(deg))),
        float(np.sqrt(np.mean(db**2))),
    )
