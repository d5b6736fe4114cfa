"""Closed-loop analysis of a loop as implemented: plant model plus controller, linear, unsaturated.

The controller's linear model comes from its own compiled step
(:meth:`controllers.base.LinearController.state_space`), not from the design equations, so a
realization that breaks the separation principle shows up here.

Sign convention: the controller maps e = y - r to u, u = C(z) e. In the usual
negative-feedback form u = K(z) (r - y) its gain is K = -C, and the loop transfer function is

    L(z) = -C(z) G(z),    closed loop from r to y: L / (1 + L) = ``control.feedback(L, 1)``,

so the margins of :func:`stability_margins` are read the usual way (-1 is the critical point).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass

import numpy as np

from .base import LinearController
from .plant import DiscretePlant
from .plugin_rc import PlugInRepetitiveController
from .threads import single_threaded

__all__ = [
    "LoopAnalysis",
    "LoopMargins",
    "analyse_loop",
    "closed_loop_matrix",
    "loop_to_control",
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
    large = _LargeLoopResponse(plant, controller) if _is_large(controller) else None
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


def _is_large(controller: Analysable) -> bool:
    return controller.state_size > _LARGE_LOOP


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


class _LargeLoopResponse:
    """L(e^{j w dt}) = -C(e^{j w dt}) G(e^{j w dt}) of a loop with a large controller, at
    O(n) per frequency instead of python-control's O(n^3) solve.

    The controller's state matrix A (as probed from its step) is split into the strongly
    connected components of its nonzero pattern, in an order where each depends only on
    earlier ones (block triangular, exactly: the e(k-i) history is a chain of 1x1 blocks),
    and the components grouped by level (those fed by no one, those fed only by the first
    level, ...): the components of a level do not feed each other. A level of at most
    :data:`_DIRECT_BLOCK` states is solved directly at each frequency; a larger one (the
    observer with the u(k-i) history; the minimal realization's modes) is diagonalized once,
    A_cc = V Lambda V^-1, and kept in those coordinates: (zI - A_cc)^-1 r(z) =
    V (V^-1 r(z)) / (z - lambda), where r(z) involves only the few states of earlier levels
    that feed it. G(z) is the plant's own polynomial ratio.

    The result is checked against a direct solve of (zI - A) x = B at a few frequencies
    (:meth:`verified`); a controller whose diagonalization is too ill-conditioned fails it.
    """

    def __init__(self, plant: DiscretePlant, controller: Analysable) -> None:
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import connected_components

        self.plant = plant
        A, B, C, D = controller.state_space()
        self.matrices = (A, B, C, D)
        n = A.shape[0]
        nz = A != 0.0
        count, labels = connected_components(csr_matrix(nz.T), connection="strong")
        # Component j feeds component i when some A[row of i, column of j] != 0.
        rows, cols = np.nonzero(nz)
        pairs = np.unique(labels[cols].astype(np.int64) * count + labels[rows])
        feeds = {(int(p // count), int(p % count)) for p in pairs if p // count != p % count}
        waiting = [0] * count
        after: list[list[int]] = [[] for _ in range(count)]
        for j, i in feeds:
            waiting[i] += 1
            after[j].append(i)
        # Levels: a component's is one more than the highest of those feeding it. The
        # components of one level do not feed each other, so each level is handled as one
        # block (block-diagonal inside: one diagonalization for all its small blocks).
        level = [0] * count
        ready = [c for c in range(count) if waiting[c] == 0]
        while ready:
            c = ready.pop()
            for i in after[c]:
                level[i] = max(level[i], level[c] + 1)
                waiting[i] -= 1
                if waiting[i] == 0:
                    ready.append(i)
        labels = np.asarray(level)[labels]
        count = int(labels.max()) + 1
        pairs = np.unique(labels[cols].astype(np.int64) * count + labels[rows])
        feeds = {(int(p // count), int(p % count)) for p in pairs if p // count != p % count}
        members = [np.flatnonzero(labels == c) for c in range(count)]
        # Each level: its state indices, how its coordinates map to its states (None: the
        # states themselves), its eigenvalues (diagonalized) or its block (direct), and its
        # inputs: (earlier level, that level's coupling matrix in coordinates).
        self.blocks: list[dict] = []  # level c is self.blocks[c]
        poles = []
        for c, idx in enumerate(members):
            block = A[np.ix_(idx, idx)]
            inputs = []
            for k in range(c):
                if (k, c) in feeds:
                    sub = A[np.ix_(idx, self.blocks[k]["idx"])]
                    basis = self.blocks[k]["basis"]
                    inputs.append((k, sub if basis is None else sub @ basis))
            entry = {"idx": idx, "b": B[idx, 0].astype(complex), "inputs": inputs}
            if idx.size > _DIRECT_BLOCK:
                lam, V = np.linalg.eig(block)
                Vinv = np.linalg.inv(V)
                entry.update(
                    basis=V, lam=lam, b=Vinv @ B[idx, 0], inputs=[(k, Vinv @ M) for k, M in inputs]
                )
            else:
                entry.update(basis=None, block=block.astype(complex))
                lam = np.linalg.eigvals(block) if idx.size > 1 else block[0]
            poles.append(np.atleast_1d(lam))
            out = C[0, idx]
            entry["out"] = out if entry["basis"] is None else out @ entry["basis"]
            self.blocks.append(entry)
        # A diagonalized block that feeds no later one contributes to C(z) only through
        # sum_i out_i (b_i + sum_j M_ij x_j(z)) / (z - lambda_i): one Cauchy matrix
        # 1 / (z - lambda_i) times a few weight columns, without forming its coordinates.
        fed = {k for entry in self.blocks for k, _ in entry["inputs"]}
        for k, entry in enumerate(self.blocks):
            if entry["basis"] is not None and k not in fed:
                out = entry["out"]
                columns = [out * entry["b"]] + [out[:, None] * M for _, M in entry["inputs"]]
                entry["weights"] = np.column_stack(columns)
        self.d = float(D[0, 0])
        A_p, _, _ = plant.canonical_matrices()
        poles.append(np.linalg.eigvals(A_p))
        self.poles = np.concatenate(poles).astype(complex)
        self.size = n

    def controller(self, z: np.ndarray) -> np.ndarray:
        """C(z) at the points ``z`` (complex array)."""
        z = np.atleast_1d(np.asarray(z, dtype=complex))
        coords = []
        total = np.full(z.shape, self.d, dtype=complex)
        with np.errstate(all="ignore"):
            for entry in self.blocks:
                if "weights" in entry:
                    coords.append(None)  # fed to no later block
                    total += self._terminal(z, entry, coords)
                    continue
                rhs = np.broadcast_to(entry["b"], (z.size, entry["b"].size)).copy()
                for j, M in entry["inputs"]:
                    rhs += coords[j] @ M.T
                if entry["basis"] is not None:
                    x = rhs / (z[:, None] - entry["lam"][None, :])
                elif entry["idx"].size == 1:
                    x = rhs / (z[:, None] - entry["block"][0, 0])
                else:
                    k = entry["idx"].size
                    lhs = z[:, None, None] * np.eye(k) - entry["block"][None, :, :]
                    x = np.linalg.solve(lhs, rhs[:, :, None])[:, :, 0]
                coords.append(x)
                total += x @ entry["out"]
        return total

    @staticmethod
    def _terminal(z: np.ndarray, entry: dict, coords: list) -> np.ndarray:
        """A terminal diagonalized block's part of C(z), in chunks of frequencies."""
        part = np.empty(z.size, dtype=complex)
        for s in range(0, z.size, _CHUNK):
            zz = z[s : s + _CHUNK]
            sums = (1.0 / (zz[:, None] - entry["lam"][None, :])) @ entry["weights"]
            chunk = sums[:, 0].copy()
            col = 1
            for k, M in entry["inputs"]:
                width = M.shape[1]
                chunk += np.sum(coords[k][s : s + _CHUNK] * sums[:, col : col + width], axis=1)
                col += width
            part[s : s + _CHUNK] = chunk
        return part

    def __call__(self, w) -> np.ndarray:
        """L(e^{j w dt}) at the frequencies ``w`` (rad/s)."""
        theta = np.atleast_1d(np.asarray(w, dtype=float)) * self.plant.dt
        with np.errstate(all="ignore"):
            return -self.controller(np.exp(1j * theta)) * self.plant.frequency_response(theta)

    def verified(self, tol: float = 1e-8) -> bool:
        """Whether C(z) agrees with a direct solve of (zI - A) x = B, C x + D, within ``tol``
        (relative), at a few frequencies away from the poles."""
        A, B, C, D = self.matrices
        theta = np.linspace(0.0, math.pi, 9)[1:-1] + 0.5 * math.pi / 8 * 0.37
        z = np.exp(1j * theta)
        fast = self.controller(z)
        eye = np.eye(self.size)
        for zk, fk in zip(z, fast, strict=True):
            try:
                slow = (C @ np.linalg.solve(zk * eye - A, B))[0, 0] + D[0, 0]
            except np.linalg.LinAlgError:
                continue
            if not abs(fk - slow) <= tol * max(abs(slow), 1.0):
                return False
        return True


# Controllers with more states than this have their margins computed through
# _LargeLoopResponse rather than python-control (whose cost at each frequency is a solve:
# about 15 s for the 120-state loop of 50 harmonics).
_LARGE_LOOP = 64
# Strongly connected components of the controller's A up to this size are solved directly.
_DIRECT_BLOCK = 16
# Frequencies per chunk of a Cauchy matrix (a few MB at an observer of a few hundred states).
_CHUNK = 1024

# Offsets that cluster the grid towards a segment's ends (in units of its width) and around
# a pole near the circle (rad/sample).
_GEO_UNIT = np.geomspace(1e-7, 0.5, 48)
_GEO = np.geomspace(1e-7, 0.05, 24)
