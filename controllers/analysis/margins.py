"""The margins of the implemented loop: gain, phase and delay margins and the sensitivity
peak on the unit circle (:func:`stability_margins`), and the modulus margin on a grid
(:func:`modulus_margin`)."""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass

import numpy as np

from ..large_loop import LargeLoopResponse, is_large
from ..plant import DiscretePlant
from ..threads import single_threaded
from .loop import Analysable, loop_to_control
from .shapes import LoopShapes

__all__ = ["LoopMargins", "modulus_margin", "stability_margins"]


@dataclass(frozen=True)
class LoopMargins:
    """Classical margins of the loop L(z) = -C(z) G(z) on the unit circle, 0 <= f <= 1/(2 dt).

    A figure that does not exist is None (JSON null): no phase crossover, an infinite gain
    margin; no gain crossover, an infinite phase margin and delay margin.

    Attributes
    ----------
    gain_margin_db : float or None
        20 log10 (1 / |L|) at the phase crossover whose margin is nearest 0 dB (negative: the
        loop goes unstable when its gain is reduced by that much).
    phase_margin_deg : float or None
        180 + arg L at the gain crossover (|L| = 1) of the smallest |margin|, in [-180, 180).
    gain_crossover_hz : float or None
        That gain crossover's frequency.
    phase_crossover_hz : float or None
        The frequency of that phase crossover (arg L = -180 deg; the Nyquist frequency counts
        when L(-1) < 0).
    delay_margin_s : float or None
        The smallest extra loop delay, seconds, that takes a gain crossover to -180 deg:
        min over the crossovers of ((180 + arg L) mod 360, in rad) / (2 pi f). With one
        crossover of positive phase margin it is phase margin / (2 pi gain crossover).
    sensitivity_peak_db : float or None
        max over the unit circle of |1 / (1 + L)|, in dB; None if 1 + L vanishes there.
    sensitivity_peak_hz : float or None
        Where that peak is.
    """

    gain_margin_db: float | None
    phase_margin_deg: float | None
    gain_crossover_hz: float | None
    phase_crossover_hz: float | None
    delay_margin_s: float | None
    sensitivity_peak_db: float | None
    sensitivity_peak_hz: float | None

    def as_dict(self) -> dict[str, float | None]:
        """The figures by name: floats and None only, JSON-safe with ``allow_nan=False``."""
        return dataclasses.asdict(self)


@single_threaded
def stability_margins(
    plant: DiscretePlant, controller: Analysable, *, points: int = 4096
) -> LoopMargins:
    """Gain, phase and delay margins and the sensitivity peak of the implemented loop.

    The loop is :func:`loop_to_control`, evaluated by python-control on a grid of about
    ``points`` frequencies in (0, pi/dt) split at the open loop's poles on the unit circle
    (the internal model's, the integrators'), denser at those and near lightly damped poles;
    each crossing bracketed on it is refined by ``scipy.optimize.brentq`` on L itself, the
    sensitivity peak by a bounded scalar search, and the end points z = 1 and z = -1 (where L
    is real) are examined directly. The selection follows ``control.stability_margins``: the
    phase margin of smallest magnitude, the gain margin nearest 0 dB.

    A controller of more than 64 states (a large internal model's) is evaluated in O(n) per
    frequency through a block-triangular split of its state matrix and a diagonalization of
    its largest block, checked against a direct solve (python-control's solve at each of
    the tens of thousands of frequencies takes minutes there); a controller that fails the
    check is evaluated by python-control.

    ``control.stability_margins`` is not called on the loop itself: its polynomial method
    finds tens of spurious crossings for the gantry's loops (40 states, poles on the unit
    circle) and leaves out the Nyquist frequency, and its frequency-data method interpolates
    through the poles.
    """
    from scipy.optimize import brentq, minimize_scalar

    dt = plant.dt
    large = LargeLoopResponse(plant, controller) if is_large(controller) else None
    if large is not None and large.verified():
        resp, poles = large, large.poles
    else:
        L = loop_to_control(plant, controller)
        poles = L.poles()

        def resp(w):
            z = np.exp(1j * np.asarray(w, dtype=float) * dt)
            return np.atleast_1d(L(z, warn_infinite=False))

    segments = _segments(poles, points)
    w_all = np.concatenate(segments) / dt
    L_all = resp(w_all)
    gain_brackets, phase_brackets = [], []
    start = 0
    for th in segments:
        w = th / dt
        Lw = L_all[start : start + w.size]
        start += w.size
        mag = np.abs(Lw) - 1.0
        for i in np.flatnonzero(np.sign(mag[:-1]) * np.sign(mag[1:]) < 0):
            gain_brackets.append((w[i], w[i + 1]))
        im = Lw.imag
        for i in np.flatnonzero(np.sign(im[:-1]) * np.sign(im[1:]) < 0):
            phase_brackets.append((w[i], w[i + 1]))
    if resp is large:
        # Every bracket at once, by bisection: a few dozen evaluations on arrays.
        gain_w = _bisect(lambda x: np.abs(resp(x)) - 1.0, gain_brackets).tolist()
        phase_x = _bisect(lambda x: resp(x).imag, phase_brackets)
        phase_L = resp(phase_x) if phase_x.size else np.zeros(0, dtype=complex)
    else:
        gain_w = [
            brentq(lambda x: abs(resp(x)[0]) - 1.0, lo, hi, xtol=1e-13) for lo, hi in gain_brackets
        ]
        phase_x = [
            brentq(lambda x: resp(x)[0].imag, lo, hi, xtol=1e-13) for lo, hi in phase_brackets
        ]
        phase_L = [resp(x)[0] for x in phase_x]
    phase_w = [
        x
        for x, Lx in zip(phase_x, phase_L, strict=True)
        if Lx.real < 0.0 and abs(Lx.imag) <= 1e-9 * abs(Lx)  # not a jump at a pole
    ]
    ends = [w for w, z in ((0.0, 1.0), (math.pi / dt, -1.0)) if not _is_pole(poles, z)]
    for w in ends:
        if resp(w)[0].real < 0.0:
            phase_w.append(w)

    pm = gm = w_c = w_pc = delay = None
    if gain_w:
        pms = np.remainder(np.angle(resp(gain_w), deg=True), 360.0) - 180.0
        i = int(np.argmin(np.abs(pms)))
        pm, w_c = float(pms[i]), gain_w[i]
        delay = float(np.min(np.radians(np.remainder(pms, 360.0)) / np.array(gain_w)))
    if phase_w:
        gms = -20.0 * np.log10(np.abs(resp(phase_w)))
        i = int(np.argmin(np.abs(gms)))
        gm, w_pc = float(gms[i]), phase_w[i]

    # Sensitivity peak: the grid's largest |S|, refined between its neighbours.
    w_s = np.concatenate((w_all, ends))
    S = 1.0 / np.abs(1.0 + np.concatenate((L_all, resp(ends) if ends else [])))
    order = np.argsort(w_s)
    w_s, S = w_s[order], S[order]
    k = int(np.argmax(S))
    peak_w, peak = w_s[k], S[k]
    if math.isfinite(peak) and 0 < k < w_s.size - 1:
        found = minimize_scalar(
            lambda x: -1.0 / abs(1.0 + resp(x)[0]),
            bounds=(w_s[k - 1], w_s[k + 1]),
            method="bounded",
            options={"xatol": 1e-12 * w_s[-1]},
        )
        if -found.fun > peak:
            peak_w, peak = float(found.x), -float(found.fun)

    def hz(w):
        return None if w is None else float(w) / (2 * math.pi)

    return LoopMargins(
        gain_margin_db=gm,
        phase_margin_deg=pm,
        gain_crossover_hz=hz(w_c),
        phase_crossover_hz=hz(w_pc),
        delay_margin_s=delay,
        sensitivity_peak_db=20.0 * math.log10(peak) if math.isfinite(peak) else None,
        sensitivity_peak_hz=hz(peak_w) if math.isfinite(peak) else None,
    )


def _bisect(fun, brackets, xtol: float = 1e-13) -> np.ndarray:
    """Roots of ``fun`` (vectorized) in each bracket (lo, hi) where it changes sign, to
    within ``xtol`` plus 4 eps |x| (brentq's tolerance), all brackets bisected together."""
    if not brackets:
        return np.zeros(0)
    lo, hi = (np.array(x, dtype=float) for x in zip(*brackets, strict=True))
    f_lo = fun(lo)
    while True:
        mid = 0.5 * (lo + hi)
        if np.all(hi - lo <= 2.0 * (xtol + 4.0 * np.finfo(float).eps * np.abs(mid))):
            return mid
        f_mid = fun(mid)
        left = np.sign(f_mid) * np.sign(f_lo) <= 0.0
        hi = np.where(left, mid, hi)
        lo, f_lo = np.where(left, lo, mid), np.where(left, f_lo, f_mid)


def _is_pole(poles: np.ndarray, z: float) -> bool:
    return bool(np.any(np.abs(poles - z) < 1e-6))


def _segments(poles: np.ndarray, points: int) -> list[np.ndarray]:
    """Normalized frequencies (rad/sample) in (0, pi), one array per interval between the
    open loop's poles on the unit circle, each excluding its ends; points cluster
    geometrically towards the ends and around poles within 0.1 of the circle."""
    poles = np.asarray(poles, dtype=complex)
    on = np.abs(np.abs(poles) - 1.0) < 1e-6
    cuts = np.unique(np.clip(np.abs(np.angle(poles[on])), 0.0, math.pi))
    bounds = np.unique(np.concatenate(([0.0, math.pi], cuts)))
    near = np.abs(np.angle(poles[~on & (np.abs(np.abs(poles) - 1.0) < 0.1)]))
    near_grid = (near[:, None] + np.concatenate((-_GEO, _GEO))[None, :]).ravel()
    out = []
    for lo, hi in itertools.pairwise(bounds):
        width = hi - lo
        if width <= 1e-6:  # inside a cluster of poles (a repeated one, computed apart)
            continue
        n = max(32, round(points * width / math.pi))
        t = np.concatenate((np.linspace(0.0, 1.0, n + 2)[1:-1], _GEO_UNIT, 1.0 - _GEO_UNIT))
        th = np.concatenate((lo + width * t, near_grid[(near_grid > lo) & (near_grid < hi)]))
        th = np.unique(th)
        out.append(th[(th > lo + 1e-9 * width) & (th < hi - 1e-9 * width)])
    return out


# Offsets that cluster the grid towards a segment's ends (in units of its width) and around
# a pole near the circle (rad/sample).
_GEO_UNIT = np.geomspace(1e-7, 0.5, 48)
_GEO = np.geomspace(1e-7, 0.05, 24)


def modulus_margin(shapes: LoopShapes) -> tuple[float, float]:
    """The modulus margin, the smallest distance of L from the critical point.

    Parameters
    ----------
    shapes : LoopShapes
        The loop on a grid (:func:`loop_shapes`).

    Returns
    -------
    margin : float
        min |1 + L| = 1 / max |S| on the grid; its resolution bounds the accuracy
        (:func:`stability_margins` refines the sensitivity peak between grid points).
    freq_hz : float
        Where it is.
    """
    mag = np.abs(shapes.S)
    i = int(np.argmax(mag))
    return 1.0 / float(mag[i]), float(shapes.freq_hz[i])
