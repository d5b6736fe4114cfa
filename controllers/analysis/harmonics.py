"""What the loop does at each harmonic of a cycle: the notch's depth and width in period
error, and the learning factor per cycle (:func:`harmonic_analysis`)."""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass

import numpy as np

from ..plant import DiscretePlant
from ..threads import single_threaded
from .loop import Analysable, closed_loop, resolvent

__all__ = ["HarmonicAnalysis", "harmonic_analysis"]


@dataclass(frozen=True)
class HarmonicAnalysis:
    """What the loop does at one harmonic h of a cycle of N samples (frequency h f0).

    Attributes
    ----------
    h : int
        The harmonic.
    frequency_hz : float
        h f0, f0 = 1 / (N dt).
    notch_db : float or None
        20 log10 |S| at h f0; None where S vanishes there exactly (the controller has a pole
        on the unit circle at h f0: its internal model holds the harmonic's frequency).
    notch_exact : bool
        Whether it does.
    notch_width : float or None
        The smallest relative error of the period, |dN / N|, at which |S| at the harmonic's
        frequency h f0 / (1 + dN / N) has risen to -20 dB: the belt-speed error the notch
        tolerates. None if |S| at h f0 is already above -20 dB.
    notch_width_range : tuple of (float or None)
        The signed errors on either side (period shorter, longer); None on a side where
        |S| stays below -20 dB to a 50 % error.
    learning_factor : float
        The fraction of the harmonic's error left after one more cycle: |p|^N for the
        closed-loop pole p that dominates the harmonic's Fourier coefficient of the error
        (:func:`harmonic_analysis`).
    pole : complex
        That pole.
    own_pole : complex
        The closed-loop pole nearest e^{j h w0}, the notch's own (its learning factor
        |own_pole|^N is ``own_factor``).
    own_factor : float
        |own_pole|^N.
    basis : str
        What the dominant pole was chosen under: ``"excitation"`` (the reference given),
        ``"harmonic"`` (a reference of that harmonic alone, cos(h w0 k)) or ``"own pole"``
        (no reference: a period that is not a whole number of samples).
    """

    h: int
    frequency_hz: float
    notch_db: float | None
    notch_exact: bool
    notch_width: float | None
    notch_width_range: tuple[float | None, float | None]
    learning_factor: float
    pole: complex
    own_pole: complex
    own_factor: float
    basis: str

    def as_dict(self) -> dict:
        """JSON-safe: poles as [re, im] pairs."""
        out = dataclasses.asdict(self)
        for key in ("pole", "own_pole"):
            out[key] = [float(out[key].real), float(out[key].imag)]
        out["notch_width_range"] = list(self.notch_width_range)
        return out


_NOTCH_LEVEL = 0.1  # -20 dB


@single_threaded(scipy=False)
def harmonic_analysis(
    plant: DiscretePlant | tuple,
    controller: Analysable,
    period: float,
    harmonics,
    *,
    excitation: np.ndarray | None = None,
    from_cycle: int = 5,
) -> list[HarmonicAnalysis]:
    """Notch depth and width and the learning factor of each harmonic h of a cycle of
    ``period`` samples N (w0 = 2 pi / N rad/sample).

    The learning factor is the ratio |E_{c+1}(h)| / |E_c(h)| that the harmonic's Fourier
    coefficient of the error, E_c(h) = sum over cycle c of e(k) e^{-j h w0 k}, settles at.
    In the closed loop x(k+1) = A x(k) + B r(k) driven by a periodic reference from rest,
    e = e_periodic + C A^k x_0 with x_0 = -(the periodic state at k = 0), and with the
    poles p_i of A (right and left eigenvectors v_i, u_i),

        E_c(h) = sum_i w_i(h) p_i^(c N),
        w_i(h) = (C v_i)(u_i^H x_0) / (u_i^H v_i) * sum_{k<N} p_i^k e^{-j h w0 k}

    (the periodic part has no content at h when the notch is exact). From cycle c on it is
    dominated by the pole of largest |w_i(h)| |p_i|^(c N), which advances it by |p_i|^N per
    cycle; that pole is found for c = ``from_cycle``. The reference is ``excitation`` (one
    cycle, N samples, N whole), or without it the harmonic alone, r(k) = cos(h w0 k): a slow
    pole of the loop that is not the notch's (a slow real one) dominates every harmonic when
    its transient outlasts the notch's own, and an unstable one dominates them all. For a
    period that is not a whole number of samples there is no periodic reference of N
    samples: the pole is the notch's own, the closed-loop pole nearest e^{j h w0}. Only poles with
    |p|^N > 1e-12 are weighed (the others are gone after one cycle); each is refined from
    numpy's eigenvalues by the smallest singular vectors of A - p I, as the closed-loop
    matrix is far from normal.

    Parameters
    ----------
    plant, controller
        The loop's plant (a DiscretePlant or its matrices) and controller (a LinearController
        or PlugInRepetitiveController), as for :func:`closed_loop`.
    period : float
        N, samples per cycle (need not be whole without ``excitation``).
    harmonics : sequence of int
        The harmonics h, each below N / 2.
    excitation : array_like, optional
        One cycle of the reference, N samples.
    from_cycle : int
        The cycle from which the dominant pole is chosen.

    Returns
    -------
    list of HarmonicAnalysis
        One per harmonic, in order.

    Raises
    ------
    ValueError
        A period not above twice the highest harmonic, or an excitation not of N samples.
    """
    from scipy.optimize import brentq

    period = float(period)
    harmonics = [int(h) for h in harmonics]
    if not period > 2 * max(harmonics, default=0):
        raise ValueError(
            f"the period ({period} samples) must exceed twice the highest harmonic "
            f"({max(harmonics)})"
        )
    w0 = 2 * math.pi / period
    cl = closed_loop(plant, controller)
    A = cl.A
    poles = np.linalg.eigvals(A)
    ctrl_poles = np.linalg.eigvals(controller.state_space()[0])
    refined: dict[int, tuple] = {}

    def refine(i: int) -> tuple:
        if i not in refined:
            refined[i] = _refined(A, poles[i])
        return refined[i]

    slow = [refine(i) for i, p in enumerate(poles) if abs(p) ** period > 1e-12 and p.imag >= 0]
    whole = abs(round(period) - period) <= 1e-9
    B_r = -cl.B_n[:, 0]  # e = y - r: the reference enters as -n

    def transient_start(r):
        """x_0: minus the periodic state at k = 0 under the periodic reference r."""
        x = np.zeros(A.shape[0])
        for rk in r:
            x = A @ x + B_r * rk
        power = np.linalg.matrix_power(A, r.size)
        return -np.linalg.solve(np.eye(A.shape[0]) - power, x)

    x0 = None
    if excitation is not None:
        r = np.asarray(excitation, dtype=float)
        if not whole or r.shape != (round(period),):
            raise ValueError(
                f"excitation must be one cycle of {period:g} samples (a whole number); got "
                f"shape {r.shape}"
            )
        x0 = transient_start(r)
    k = np.arange(round(period)) if whole else None
    starts = None
    if x0 is None and whole and slow:
        # Each harmonic's x_0 under r(k) = cos(h w0 k) = Re e^{j h w0 k}: the periodic state
        # at k = 0 is the sinusoidal steady state Re (e^{j h w0} I - A)^-1 B_r (the same as
        # transient_start's, one solve instead of N steps).
        z = np.exp(1j * np.array(harmonics, dtype=float) * w0)
        starts = -resolvent(A, B_r[:, None], z)[:, :, 0].real.T
    # The candidates for the dominant pole: each slow pole and its conjugate, with what the
    # weights w_i(h) need of them (C v_i, u_i^H v_i, u_i).
    cands = []
    for p, v, u in slow:
        cands.append((p, v, u))
        if abs(p.imag) >= 1e-12:
            cands.append((p.conj(), v.conj(), u.conj()))
    if cands:
        Q = np.array([p for p, _, _ in cands])
        CV = np.array([cl.C_y[0] @ v for _, v, _ in cands])
        UV = np.array([u.conj() @ v for _, v, u in cands])
        UH = np.array([u.conj() for _, _, u in cands])
        decay = np.abs(Q) ** (from_cycle * period)

    def S_of(w):
        return np.abs(cl.responses(np.asarray(w, dtype=float))["S"])

    def S_at(w):
        return float(S_of(np.array([w]))[0])

    out = []
    for h in harmonics:
        wh = h * w0
        target = np.exp(1j * wh)
        exact = bool(np.any(np.abs(ctrl_poles - target) < 1e-9))
        depth = S_at(wh)
        notch_db = None if exact else 20 * math.log10(max(depth, 1e-300))
        sides: list[float | None] = []
        for sign in (-1.0, 1.0):
            found = None
            if depth < _NOTCH_LEVEL:
                scan = np.geomspace(1e-7, 0.5, 120)
                above = np.flatnonzero(S_of(wh / (1 + sign * scan)) >= _NOTCH_LEVEL)
                if above.size:
                    i = int(above[0])
                    found = sign * brentq(
                        lambda x, wh=wh, sign=sign: S_at(wh / (1 + sign * x)) - _NOTCH_LEVEL,
                        scan[i - 1] if i else 0.0,
                        scan[i],
                        xtol=1e-12,
                    )
            sides.append(found)
        widths = [abs(s) for s in sides if s is not None]
        own = refine(int(np.argmin(np.abs(poles - target))))[0]
        pole = own
        if x0 is not None:
            basis, x_h = "excitation", x0
        elif whole:
            basis = "harmonic"
            x_h = starts[:, harmonics.index(h)] if starts is not None else None
        else:
            basis, x_h = "own pole", None
        if x_h is not None and cands:
            # F = sum_{k<N} (q e^{-j wh})^k, in closed form away from a = 1.
            a = Q * np.exp(-1j * wh)
            n_k = round(period)
            with np.errstate(all="ignore"):
                F = (1.0 - a**n_k) / (1.0 - a)
            for i in np.flatnonzero(~(np.abs(1.0 - a) >= 1e-3)):
                F[i] = np.sum(Q[i] ** k * np.exp(-1j * wh * k))
            with np.errstate(all="ignore"):
                scores = np.abs(CV * (UH @ x_h) / UV * F) * decay
            scores = np.where(np.isnan(scores), -np.inf, scores)
            i = int(np.argmax(scores))
            if scores[i] > -1.0:
                pole = Q[i]
        pole_p, own_p = complex(pole), complex(own)
        out.append(
            HarmonicAnalysis(
                h=h,
                frequency_hz=wh / (2 * math.pi * cl.dt),
                notch_db=notch_db,
                notch_exact=exact,
                notch_width=min(widths) if widths else None,
                notch_width_range=(sides[0], sides[1]),
                learning_factor=float(abs(pole_p) ** period),
                pole=pole_p,
                own_pole=own_p,
                own_factor=float(abs(own_p) ** period),
                basis=basis,
            )
        )
    return out


def _refined(A: np.ndarray, p: complex, steps: int = 3):
    """(p, v, u): an eigenvalue of A refined from its estimate p with its right and left
    eigenvectors, by inverse iteration: ``steps`` solves each with A - p I and its conjugate
    transpose (one LU factorization at numpy's estimate, whose distance to the eigenvalue is
    rounding, so that each solve gains many digits), then p the two-sided Rayleigh quotient
    u^H A v / u^H v, accurate to about the square of the vectors' error. (The smallest
    singular vectors of A - p I are the same vectors, at about ten times the cost.)"""
    from scipy.linalg import lu_factor, lu_solve

    n = A.shape[0]
    eye = np.eye(n)
    # A fixed start with no symmetry that could leave it orthogonal to an eigenvector.
    start = np.exp(1j * np.arange(n) * 0.7548776662466927) * (1.0 + np.arange(n) / n)
    v = u = start / np.linalg.norm(start)
    M = A - p * eye
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (nearly) singular: that is the point
        lu = lu_factor(M, check_finite=False)
        if np.any(np.diag(lu[0]) == 0.0):  # exactly singular: shifted by a few ulps
            shift = 8 * np.finfo(float).eps * max(float(np.max(np.abs(A))), 1.0)
            lu = lu_factor(M - shift * eye, check_finite=False)
    for _ in range(steps):
        v = lu_solve(lu, v, check_finite=False)
        u = lu_solve(lu, u, trans=2, check_finite=False)
        v, u = v / np.linalg.norm(v), u / np.linalg.norm(u)
    p = (np.conj(u) @ A @ v) / (np.conj(u) @ v)
    return p, v, u
