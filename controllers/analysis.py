"""Closed-loop analysis of a loop as implemented: plant model plus controller, linear, unsaturated.

The controller's linear model comes from its own compiled step
(:meth:`controllers.base.LinearController.state_space`), not from the design equations, so a
realization that breaks the separation principle shows up here.

Sign convention: the controller maps e = y - r to u, u = C(z) e. In the usual
negative-feedback form u = K(z) (r - y) its gain is K = -C, and the loop transfer function is

    L(z) = -C(z) G(z),    closed loop from r to y: L / (1 + L) = ``control.feedback(L, 1)``,

so the margins of :func:`stability_margins` are read the usual way (-1 is the critical point).

The loop's exogenous signals (:func:`closed_loop`): an output disturbance or sensor noise n
enters the measured error, e = y + n - r, and an input disturbance d_i the plant's input. Then

    S = 1 / (1 + L)   from n to e (from r to e: -S),
    T = 1 - S         from n to the true output y, with a minus sign (y = -T n),
    PS = G S          from d_i to e,
    CS = C S          from n to the command u.

:func:`loop_shapes` evaluates them on a grid, :func:`modulus_margin` is min |1 + L|,
:func:`harmonic_analysis` each harmonic's notch (depth, width in period error) and learning
factor per cycle, :func:`noise_gain` the H2 norm of T (a discrete Lyapunov equation) and
:func:`band_power` its share in a band, :func:`robust_stability` the small-gain margin against
another model of the plant.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import warnings
from dataclasses import dataclass

import numpy as np

from .base import LinearController
from .large_loop import LargeController, LargeLoopResponse, is_large
from .plant import DiscretePlant
from .plugin_rc import PlugInRepetitiveController
from .threads import single_threaded

__all__ = [
    "ClosedLoop",
    "HarmonicAnalysis",
    "LoopAnalysis",
    "LoopMargins",
    "LoopShapes",
    "RobustStability",
    "analyse_loop",
    "band_power",
    "band_powers",
    "closed_loop",
    "closed_loop_matrix",
    "controller_response",
    "harmonic_analysis",
    "loop_shapes",
    "loop_to_control",
    "modulus_margin",
    "multiplicative_error",
    "noise_gain",
    "plant_response",
    "robust_stability",
    "stability_margins",
]

Analysable = LinearController | PlugInRepetitiveController


@dataclass(frozen=True)
class LoopAnalysis:
    """Poles of the implemented closed loop.

    Attributes
    ----------
    poles : ndarray of complex, shape (n_plant + n_controller,)
        Eigenvalues of the closed-loop state matrix, sorted by decreasing magnitude.
    spectral_radius : float
        max |pole|; the loop is asymptotically stable when it is below 1.
    """

    poles: np.ndarray
    spectral_radius: float

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0


def closed_loop_matrix(plant: DiscretePlant, controller: Analysable) -> np.ndarray:
    """State matrix of [plant state; controller state] with the plant in the canonical form
    of eqs. (18)-(19) (input u, output e: the reference and disturbances are exogenous)."""
    A_p, B_p, C_p = plant.canonical_matrices()
    A_c, B_c, C_c, D_c = controller.state_space()
    return np.block([[A_p + B_p @ D_c @ C_p, B_p @ C_c], [B_c @ C_p, A_c]])


@single_threaded(scipy=False)
def analyse_loop(plant: DiscretePlant, controller: Analysable) -> LoopAnalysis:
    """Poles and spectral radius of ``controller`` closed around ``plant``."""
    poles = np.linalg.eigvals(closed_loop_matrix(plant, controller))
    poles = poles[np.argsort(-np.abs(poles), kind="stable")]
    return LoopAnalysis(poles=poles, spectral_radius=float(np.max(np.abs(poles))))


@single_threaded(scipy=False)
def loop_to_control(plant: DiscretePlant, controller: Analysable):
    """The open loop L(z) = -C(z) G(z) as a discrete python-control ``StateSpace``.

    Input ``r_minus_y`` (the error of the usual convention, r - y), output ``y``; the states
    are the controller's (:meth:`~controllers.base.LinearController.to_control`), then the
    plant's in the canonical form of eqs. (18)-(19). ``control.feedback(L, 1)`` is the closed
    loop from r to y; its state matrix is :func:`closed_loop_matrix` up to the order of the
    states.
    """
    import control

    A_p, B_p, C_p = plant.canonical_matrices()
    G = control.ss(A_p, B_p, C_p, np.zeros((1, 1)), plant.dt, inputs="u", outputs="y")
    L = control.series(-controller.to_control(), G)
    L.update_names(inputs=["r_minus_y"], outputs=["y"])
    return L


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


# --- Loop shapes, harmonics, noise and robustness ------------------------------------------
#
# The closed loop as implemented, with its exogenous signals: the plant y = G (u + d_i), the
# controller u = C(z) e on the error it measures, e = y + n - r (n: sensor noise or an
# output disturbance, as the controller sees both alike). With L = -C G:
#
#   e from n (or an output disturbance):  S = 1 / (1 + L)        (and from r: -S)
#   y from n (noise to true position):   -T,   T = L / (1 + L) = 1 - S
#   e from d_i (input disturbance):       PS = G S
#   u from n (control sensitivity):       CS = C S   (= -K S with K = -C, the usual form)

PlantModel = DiscretePlant | tuple


def _plant_matrices(plant: PlantModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of a plant: a DiscretePlant's canonical form (eqs. (18)-(19)), or a strictly
    proper state space given as the tuple (A, B, C) (input u, output y)."""
    if isinstance(plant, DiscretePlant):
        return plant.canonical_matrices()
    try:
        A, B, C = (np.atleast_2d(np.asarray(m, dtype=float)) for m in plant)
    except (TypeError, ValueError):
        raise TypeError(
            f"plant must be a DiscretePlant or a state space (A, B, C); got {plant!r}"
        ) from None
    n = A.shape[0]
    if A.shape != (n, n) or B.shape != (n, 1) or C.shape != (1, n):
        raise ValueError(
            f"plant (A, B, C) must be SISO with A square: got shapes {A.shape}, {B.shape}, "
            f"{C.shape}"
        )
    return A, B, C


@dataclass(frozen=True)
class ClosedLoop:
    """The implemented closed loop's state space with its exogenous inputs and outputs.

    State [plant; controller], x(k+1) = A x(k) + B_n n(k) + B_i d_i(k); the plant's output
    y = C_y x, the measured error e = C_y x + n (with r = 0: a reference enters as -n), the
    command u = C_u x + D_u n.

    Attributes
    ----------
    A : ndarray, shape (n, n)
        :func:`closed_loop_matrix` (for a DiscretePlant).
    B_n, B_i : ndarray, shape (n, 1)
        Inputs: sensor noise or output disturbance n, input disturbance d_i.
    C_y, C_u : ndarray, shape (1, n)
        Outputs: the plant's true output y, the command u.
    D_u : float
        The command's direct term from n.
    dt : float
        Sample time, s.

    A loop whose controller has more than 64 states (a large internal model's) is evaluated
    from the controller's and the plant's own responses (:class:`LargeController`, O(n) per
    frequency), S = 1 / (1 + L) with L = -C G, when that agrees with the resolvent at a few
    frequencies; otherwise, and for smaller controllers, from the resolvent of the closed
    loop, (zI - A)^-1 [B_n B_i] (a dense solve at each frequency).
    """

    A: np.ndarray
    B_n: np.ndarray
    B_i: np.ndarray
    C_y: np.ndarray
    C_u: np.ndarray
    D_u: float
    dt: float
    fast: tuple | None = dataclasses.field(default=None, repr=False, compare=False)

    def responses(self, omega: np.ndarray) -> dict[str, np.ndarray]:
        """S, T, PS and CS (complex) at normalized frequencies ``omega`` (rad/sample):
        finite wherever the loop is stable, the internal model's frequencies included
        (there S is zero up to rounding)."""
        omega = np.asarray(omega, dtype=float)
        if self.fast is not None:
            return _responses_from_parts(*self.fast, omega)
        return self.resolvent_responses(omega)

    def resolvent_responses(self, omega: np.ndarray) -> dict[str, np.ndarray]:
        """:meth:`responses` from the closed loop's resolvent (a dense solve at each
        frequency)."""
        omega = np.asarray(omega, dtype=float)
        X = _resolvent(self.A, np.hstack((self.B_n, self.B_i)), np.exp(1j * omega))
        Xn, Xi = X[:, :, 0], X[:, :, 1]
        S = Xn @ self.C_y[0] + 1.0
        return {
            "S": S,
            "T": 1.0 - S,
            "PS": Xi @ self.C_y[0],
            "CS": Xn @ self.C_u[0] + self.D_u,
        }


def _responses_from_parts(
    controller: LargeController, plant: PlantModel, omega: np.ndarray
) -> dict[str, np.ndarray]:
    """S, T, PS, CS from C(z) and G(z): S = 1 / (1 + L), T = 1 / (1 + 1 / L), PS = G S,
    CS = 1 / (1 / C - G). Where C or G is infinite (a pole of the internal model or the
    plant's integrator on the grid) they are their limits there: S = 0, T = 1, and
    PS = 0, CS = -1 / G at a pole of C; PS = -1 / C, CS = 0 at a pole of G."""
    with np.errstate(all="ignore"):
        G = plant_response(plant, omega)
        C = controller(np.exp(1j * omega))
        L = -C * G
        S = 1.0 / (1.0 + L)
        T = 1.0 / (1.0 + 1.0 / L)
        PS = G * S
        CS = 1.0 / (1.0 / C - G)
        pole_c, pole_g = ~np.isfinite(C), ~np.isfinite(G)
        T[L == 0.0] = 0.0
        only_c, only_g = pole_c & ~pole_g, pole_g & ~pole_c
        PS[only_c], CS[only_c] = 0.0, -1.0 / G[only_c]
        PS[only_g], CS[only_g] = -1.0 / C[only_g], 0.0
        both = pole_c & pole_g
        PS[both], CS[both] = 0.0, 0.0
        pole = pole_c | pole_g
        S[pole], T[pole] = 0.0, 1.0
    return {"S": S, "T": T, "PS": PS, "CS": CS}


def closed_loop(plant: PlantModel, controller: Analysable) -> ClosedLoop:
    """The implemented closed loop with its exogenous inputs and outputs.

    Parameters
    ----------
    plant : DiscretePlant or tuple of ndarray
        The plant: a DiscretePlant (its canonical form, eqs. (18)-(19)), or a strictly
        proper SISO state space (A, B, C) with the controller's sample time.
    controller : LinearController or PlugInRepetitiveController
        The controller, read from its own compiled step (``state_space()``).

    Returns
    -------
    ClosedLoop
        State [plant; controller]; its ``A`` is :func:`closed_loop_matrix` for a
        DiscretePlant.
    """
    A_p, B_p, C_p = _plant_matrices(plant)
    A_c, B_c, C_c, D_c = controller.state_space()
    d = float(D_c[0, 0])
    n_c = A_c.shape[0]
    A = np.block([[A_p + B_p @ D_c @ C_p, B_p @ C_c], [B_c @ C_p, A_c]])
    loop = ClosedLoop(
        A=A,
        B_n=np.vstack((B_p * d, B_c)),
        B_i=np.vstack((B_p, np.zeros((n_c, 1)))),
        C_y=np.hstack((C_p, np.zeros((1, n_c)))),
        C_u=np.hstack((d * C_p, C_c)),
        D_u=d,
        dt=float(controller.dt),
    )
    if is_large(controller):
        fast = LargeController(controller)
        if fast.verified() and _parts_agree(loop, fast, plant):
            loop = dataclasses.replace(loop, fast=(fast, plant))
    return loop


def _parts_agree(loop: ClosedLoop, controller: LargeController, plant, tol: float = 1e-8) -> bool:
    """Whether S, PS and CS from C and G agree with the resolvent at a few frequencies away
    from the poles, within ``tol`` relative to max(|x|, 1) (S) and to the largest magnitude
    of each at those frequencies (PS, CS)."""
    theta = np.linspace(0.0, math.pi, 7)[1:-1] + 0.5 * math.pi / 6 * 0.41
    fast = _responses_from_parts(controller, plant, theta)
    slow = loop.resolvent_responses(theta)
    for key in ("S", "PS", "CS"):
        scale = np.maximum(np.abs(slow[key]), 1.0 if key == "S" else np.max(np.abs(slow[key])))
        if not np.all(np.abs(fast[key] - slow[key]) <= tol * scale):
            return False
    return True


def _resolvent(A: np.ndarray, B: np.ndarray, z: np.ndarray, chunk: int = 256) -> np.ndarray:
    """(z I - A)^-1 B for each z: shape (len(z), n, k). A z at an eigenvalue of A gives inf."""
    n = A.shape[0]
    eye = np.eye(n)
    out = np.empty((z.size, n, B.shape[1]), dtype=complex)
    for i in range(0, z.size, chunk):
        zz = z[i : i + chunk]
        M = zz[:, None, None] * eye - A
        try:
            out[i : i + chunk] = np.linalg.solve(M, np.broadcast_to(B, (zz.size, *B.shape)))
        except np.linalg.LinAlgError:  # one of them exactly singular: one at a time
            for j, m in enumerate(M):
                try:
                    out[i + j] = np.linalg.solve(m, B)
                except np.linalg.LinAlgError:
                    out[i + j] = np.inf
    return out


def plant_response(plant: PlantModel, omega: np.ndarray) -> np.ndarray:
    """The plant's frequency response.

    Parameters
    ----------
    plant : DiscretePlant or tuple of ndarray
        A DiscretePlant or a state space (A, B, C).
    omega : array_like
        Normalized frequencies, rad/sample.

    Returns
    -------
    ndarray of complex
        G(e^{j omega}).
    """
    if isinstance(plant, DiscretePlant):
        return plant.frequency_response(omega)
    A, B, C = _plant_matrices(plant)
    return _resolvent(A, B, np.exp(1j * np.asarray(omega, dtype=float)))[:, :, 0] @ C[0]


def controller_response(controller: Analysable, omega: np.ndarray) -> np.ndarray:
    """The controller's frequency response as implemented.

    Parameters
    ----------
    controller : LinearController or PlugInRepetitiveController
        The controller (u = C e, e = y - r).
    omega : array_like
        Normalized frequencies, rad/sample.

    Returns
    -------
    ndarray of complex
        C(e^{j omega}); very large or infinite at its poles on the unit circle (the
        internal model's frequencies).
    """
    z = np.exp(1j * np.asarray(omega, dtype=float))
    if is_large(controller):
        fast = LargeController(controller)
        if fast.verified():
            return fast(z)
    A, B, C, D = controller.state_space()
    with np.errstate(invalid="ignore", over="ignore"):
        X = _resolvent(A, B, z)[:, :, 0]
        return X @ C[0] + D[0, 0]


@dataclass(frozen=True)
class LoopShapes:
    """The loop's frequency responses on a grid (complex arrays, one entry per frequency).

    Attributes
    ----------
    freq_hz : ndarray
        Frequencies, Hz.
    G, C : ndarray
        Plant and controller (u = C e, e = y - r).
    L : ndarray
        Loop transfer function -C G (negative-feedback form; -1 is the critical point);
        infinite at the controller's poles on the unit circle.
    S, T, PS, CS : ndarray
        Sensitivity (n to e), complementary sensitivity (-T: n to y), process sensitivity
        (d_i to e) and control sensitivity (n to u), from the closed loop
        (:meth:`ClosedLoop.responses`).
    """

    freq_hz: np.ndarray
    G: np.ndarray
    C: np.ndarray
    L: np.ndarray
    S: np.ndarray
    T: np.ndarray
    PS: np.ndarray
    CS: np.ndarray


@single_threaded(scipy=False)
def loop_shapes(plant: PlantModel, controller: Analysable, freq_hz: np.ndarray) -> LoopShapes:
    """The loop's frequency responses L, S, T, PS and CS.

    L is evaluated from the plant's and the controller's own responses, S, T, PS and CS
    from the closed loop's state space (:func:`closed_loop`): two routes, so that
    S (1 + L) = 1 checks one against the other.

    Parameters
    ----------
    plant : DiscretePlant or tuple of ndarray
        The plant, as for :func:`closed_loop`.
    controller : LinearController or PlugInRepetitiveController
        The controller.
    freq_hz : array_like
        Frequencies, Hz, from 0 to the Nyquist frequency 1 / (2 dt).

    Returns
    -------
    LoopShapes

    Raises
    ------
    ValueError
        A frequency outside [0, 1 / (2 dt)].
    """
    freq_hz = np.asarray(freq_hz, dtype=float)
    dt = float(controller.dt)
    if freq_hz.ndim != 1 or np.any(freq_hz < 0) or np.any(freq_hz > 0.5 / dt * (1 + 1e-12)):
        raise ValueError(
            f"frequencies must lie in [0, {0.5 / dt:g}] Hz (the Nyquist frequency); got "
            f"{freq_hz.min(initial=0.0):g} to {freq_hz.max(initial=0.0):g} Hz"
        )
    omega = 2 * math.pi * freq_hz * dt
    G = plant_response(plant, omega)
    C = controller_response(controller, omega)
    with np.errstate(invalid="ignore", over="ignore"):
        L = -C * G
    r = closed_loop(plant, controller).responses(omega)
    return LoopShapes(freq_hz, G, C, L, r["S"], r["T"], r["PS"], r["CS"])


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


@single_threaded(scipy=False)
def noise_gain(plant: PlantModel, controller: Analysable) -> float:
    """The RMS gain from white sensor noise to the plant's true output.

    The H2 norm of T, sqrt(C_y P C_y'), with P solving the discrete Lyapunov equation
    P = A P A' + B_n B_n' of the closed loop (:func:`closed_loop`): white sensor noise of
    RMS sigma moves the true output by sigma times this, RMS.

    Parameters
    ----------
    plant : DiscretePlant or tuple of ndarray
        The plant, as for :func:`closed_loop`.
    controller : LinearController or PlugInRepetitiveController
        The controller.

    Returns
    -------
    float

    Raises
    ------
    ValueError
        The closed loop is not asymptotically stable (the norm is infinite).
    """
    from scipy.linalg import solve_discrete_lyapunov

    cl = closed_loop(plant, controller)
    radius = float(np.max(np.abs(np.linalg.eigvals(cl.A))))
    if radius >= 1.0:
        raise ValueError(
            f"the closed loop is not stable (spectral radius {radius:.6g} >= 1): its noise "
            "gain is infinite"
        )
    P = solve_discrete_lyapunov(cl.A, cl.B_n @ cl.B_n.T)
    return math.sqrt(max(float((cl.C_y @ P @ cl.C_y.T)[0, 0]), 0.0))


def band_power(
    plant: PlantModel, controller: Analysable, lo: float, hi: float, *, points: int = 513
) -> float:
    """The part of the squared noise gain that sensor noise in a band brings.

    (1 / pi) times the integral of |T|^2 over lo <= omega <= hi: by Parseval's theorem the
    whole of [0, pi] gives :func:`noise_gain` squared.

    Parameters
    ----------
    plant : DiscretePlant or tuple of ndarray
        The plant, as for :func:`closed_loop`.
    controller : LinearController or PlugInRepetitiveController
        The controller.
    lo, hi : float
        The band, rad/sample, 0 <= lo < hi <= pi.
    points : int
        Frequencies of Simpson's rule (made odd).

    Returns
    -------
    float
    """
    return band_powers(plant, controller, [(lo, hi)], points=points)[0]


def band_powers(
    plant: PlantModel, controller: Analysable, bands, *, points: int = 513
) -> list[float]:
    """:func:`band_power` of each band ``(lo, hi)`` in ``bands``, the closed loop formed once."""
    from scipy.integrate import simpson

    bands = [(float(lo), float(hi)) for lo, hi in bands]
    for lo, hi in bands:
        if not 0.0 <= lo < hi <= math.pi:
            raise ValueError(f"the band must satisfy 0 <= lo < hi <= pi; got lo = {lo}, hi = {hi}")
    if not bands:
        return []
    loop = closed_loop(plant, controller)
    w = np.concatenate([np.linspace(lo, hi, points | 1) for lo, hi in bands])
    T2 = np.abs(loop.responses(w)["T"]) ** 2
    n = points | 1
    return [
        float(simpson(T2[i * n : (i + 1) * n], x=w[i * n : (i + 1) * n])) / math.pi
        for i in range(len(bands))
    ]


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
    plant : DiscretePlant or tuple of ndarray
        The plant, as for :func:`closed_loop`.
    controller : LinearController or PlugInRepetitiveController
        The controller.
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
        starts = -_resolvent(A, B_r[:, None], z)[:, :, 0].real.T
    # The candidates for the dominant pole: each slow pole and its conjugate, with what the
    # weights w_i(h) need of them (C v_i, u_i^H v_i, u_i).
    cands = []
    for p, v, u in slow:
        cands.append((p, v, u))
        if abs(p.imag) >= 1e-12:
            cands.append((p.conj(), v.conj(), u.conj()))
    if cands:
        Q = np.array([c[0] for c in cands])
        CV = np.array([cl.C_y[0] @ c[1] for c in cands])
        UV = np.array([c[2].conj() @ c[1] for c in cands])
        UH = np.array([c[2].conj() for c in cands])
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


@dataclass(frozen=True)
class RobustStability:
    """Robust stability of the loop designed on a nominal plant G against another plant G'.

    With the multiplicative error Delta = (G' - G) / G, the loop stays stable with G' if
    |Delta T| < 1 at every frequency (T the nominal complementary sensitivity, small gain).

    Attributes
    ----------
    margin : float
        min over the grid of 1 / |Delta T|: above 1, the small-gain test guarantees stability
        with G'; it is the factor by which the error could grow before the test fails.
    margin_hz : float
        Where that minimum is.
    max_relative_error : float
        max |Delta| on the grid.
    max_relative_error_hz : float
        Where.
    uniform_tolerance : float
        1 / max |T|: the largest |Delta|, the same at every frequency, the test accepts.
    peak_t_hz : float
        Where |T| peaks.
    """

    margin: float
    margin_hz: float
    max_relative_error: float
    max_relative_error_hz: float
    uniform_tolerance: float
    peak_t_hz: float

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


def multiplicative_error(nominal: np.ndarray, other: np.ndarray) -> np.ndarray:
    """The multiplicative error of a plant against the nominal one.

    Parameters
    ----------
    nominal, other : array_like of complex
        G and G' on one grid.

    Returns
    -------
    ndarray of complex
        Delta = (G' - G) / G.
    """
    nominal, other = np.asarray(nominal), np.asarray(other)
    return (other - nominal) / nominal


def robust_stability(shapes: LoopShapes, other: np.ndarray) -> RobustStability:
    """Robust stability of a loop against another model of its plant (small gain).

    Parameters
    ----------
    shapes : LoopShapes
        The nominal loop (its G and T) on a grid.
    other : array_like of complex
        The other plant's response G' on the same grid.

    Returns
    -------
    RobustStability
    """
    delta = multiplicative_error(shapes.G, other)
    dT = np.abs(delta * shapes.T)
    i = int(np.argmax(dT))
    j = int(np.argmax(np.abs(delta)))
    t = int(np.argmax(np.abs(shapes.T)))
    f = shapes.freq_hz
    return RobustStability(
        margin=float(1.0 / dT[i]) if dT[i] > 0 else math.inf,
        margin_hz=float(f[i]),
        max_relative_error=float(abs(delta[j])),
        max_relative_error_hz=float(f[j]),
        uniform_tolerance=float(1.0 / abs(shapes.T[t])),
        peak_t_hz=float(f[t]),
    )
