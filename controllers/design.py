"""Control design: LQR state feedback and disturbance-observer gains (paper secs. 2, 4.2-4.3, 5).

Two designs share the same weights:

- :func:`design_nmss`: LQR on the non-minimal realization (A_m, B_m) and a disturbance
  observer on (A_d, C_m B_m C_d), as in secs. 2.2-2.3.
- :func:`design_minimal`: LQR on the minimal realization (A_p, B_p) and a full-order observer of
  the plant state and the disturbance on (A_F, C_F), as in sec. 5.1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import DesignError
from .internal_model import InternalModel
from .plant import DiscretePlant
from .riccati import DOUBLING_THRESHOLD, check_order, solve_dare_doubling, suspect_modes
from .threads import single_threaded

__all__ = [
    "VARIANTS",
    "MinimalDesign",
    "NMSSDesign",
    "Weights",
    "design_minimal",
    "design_nmss",
    "lqr_gain",
    "observer_gain",
]

VARIANTS = ("exact", "paper")


def _weight_matrix(name: str, value, size: int, *, definite: bool) -> np.ndarray:
    """A scalar times identity, or a (size, size) symmetric matrix, checked (semi)definite."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = float(arr) * np.eye(size)
    if arr.shape != (size, size):
        raise DesignError(
            f"{name} must be a scalar or a ({size}, {size}) matrix; got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise DesignError(f"{name} must be finite; got {arr.tolist()}")
    if not np.allclose(arr, arr.T, rtol=1e-10, atol=1e-12):
        raise DesignError(f"{name} must be symmetric; got {arr.tolist()}")
    low = float(np.min(np.linalg.eigvalsh(arr)))
    if definite and low <= 0.0:
        raise DesignError(f"{name} must be positive definite; its smallest eigenvalue is {low:g}")
    if not definite and low < -1e-12 * max(1.0, float(np.max(np.abs(arr)))):
        raise DesignError(
            f"{name} must be positive semidefinite; its smallest eigenvalue is {low:g}"
        )
    return arr


@dataclass(frozen=True)
class Weights:
    """LQR weights. Scalars multiply identity matrices, as in the paper.

    Defaults are the paper's: Q = I, R = 1 for the state feedback (sec. 4.2) and Q = I,
    R = 0.1 for the observer (secs. 4.3, 5.1, 5.2).
    """

    state_weight: object = 1.0
    input_weight: object = 1.0
    observer_state_weight: object = 1.0
    observer_input_weight: object = 0.1


def _check_stabilizable(A: np.ndarray, B: np.ndarray, what: str) -> None:
    """PBH test on every mode with |lambda| >= 1: rank [A - lambda I, B] must be full.

    Up to :data:`~controllers.riccati.DOUBLING_THRESHOLD` states, one SVD per such mode;
    above it, one eigendecomposition with left eigenvectors picks the suspect modes
    (:func:`~controllers.riccati.suspect_modes`) and the SVD test is run on those alone.
    """
    n = A.shape[0]
    scale = max(1.0, float(np.max(np.abs(A))), float(np.max(np.abs(B))))
    if n > DOUBLING_THRESHOLD:
        modes = suspect_modes(A, B)
    else:
        modes = [lam for lam in np.linalg.eigvals(A) if abs(lam) >= 1.0 - 1e-9]
    for lam in modes:
        M = np.hstack((A - lam * np.eye(n), B))
        smin = np.linalg.svd(M, compute_uv=False)[n - 1]
        if smin < 1e-9 * scale:
            raise DesignError(
                f"{what} is not stabilizable: the mode at z = {complex(np.round(lam, 6))} "
                f"(|z| = {abs(lam):.6g} >= 1) cannot be moved by the input "
                f"(PBH rank test, smallest singular value {smin:.3g})"
            )


@single_threaded
def lqr_gain(A, B, Q, R, *, what: str = "the plant") -> tuple[np.ndarray, np.ndarray]:
    """Discrete LQR gain: u = -K x minimises sum x'Qx + u'Ru.

    Up to :data:`~controllers.riccati.DOUBLING_THRESHOLD` states, solves the discrete
    algebraic Riccati equation for P with scipy's ``solve_discrete_are`` and forms
    K = (B'PB + R)^-1 B'PA, in the same operations as python-control's ``dlqr`` (its scipy
    method, cross weight N = 0), so the gains are python-control's to the last bit without
    importing it. Above it (a large internal model's observer), solves it by structured
    doubling (:func:`~controllers.riccati.solve_dare_doubling`, checked for its residual and
    a stable closed loop), many times faster; more than
    :data:`~controllers.riccati.MAX_ORDER` states are refused at once.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    Q : float or array_like, shape (n, n)
        State weight, symmetric positive semidefinite (a scalar times identity).
    R : float or array_like, shape (m, m)
        Input weight, symmetric positive definite.
    what : str
        What (A, B) is, for the error messages.

    Returns
    -------
    K : ndarray, shape (m, n)
    poles : ndarray of complex, shape (n,)
        The closed-loop poles eig(A - B K).

    Raises
    ------
    DesignError
        When (A, B) has more than :data:`~controllers.riccati.MAX_ORDER` states, a weight is
        malformed, (A, B) is not stabilizable or the Riccati equation has no stabilizing
        solution.
    """
    from scipy.linalg import eigvals, solve, solve_discrete_are

    A = np.atleast_2d(np.asarray(A, dtype=float))
    check_order(A.shape[0], what)
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    Qm = _weight_matrix("state weight Q", Q, A.shape[0], definite=False)
    Rm = _weight_matrix("input weight R", R, B.shape[1], definite=True)
    _check_stabilizable(A, B, what)
    for name, M in (("Q", Qm), ("R", Rm)):
        # dlqr's own symmetry test, stricter than _weight_matrix's: M - M' below epsilon.
        if not np.all(M - M.T < np.finfo(float).eps):
            raise DesignError(f"LQR design failed for {what}: {name} must be a symmetric matrix")
    if A.shape[0] > DOUBLING_THRESHOLD:
        _, K, poles = solve_dare_doubling(A, B, Qm, Rm, what=what)
        return K, poles
    N = np.zeros((A.shape[0], B.shape[1]))
    try:
        # Extreme weights make scipy's solver fail on non-finite numbers (a NaN cast to an
        # integer): the failure is raised below with its reason, not warned about.
        with np.errstate(all="ignore"):
            P = solve_discrete_are(A, B, Qm, Rm, s=N)
            K = solve(B.T @ P @ B + Rm, B.T @ P @ A + N.T)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise DesignError(f"LQR design failed for {what}: {exc}") from exc
    poles = eigvals(A - B @ K)
    radius = float(np.max(np.abs(poles)))
    if not radius < 1.0:  # scipy's solution of a Q blind to a mode on the unit circle
        raise DesignError(
            f"LQR design failed for {what}: the Riccati equation has no stabilizing solution "
            f"(closed-loop spectral radius {radius:.6g} >= 1: Q must see every mode on or "
            "outside the unit circle)"
        )
    return K, poles


@single_threaded
def observer_gain(A, C, *, Q=None, R=None, poles=None, what: str = "the observer"):
    """Observer gain L for x(k+1) = A x + L (y - C x): error dynamics A - L C.

    Either LQR on the dual pair (A', C') with weights ``Q``, ``R`` (:func:`lqr_gain`, the
    gains of python-control's ``dlqr`` as the paper uses), or pole placement on the dual by
    python-control's ``place`` (``acker`` for repeated poles) when ``poles`` is given.
    Returns ``(L, poles)`` with L of shape (n, p).
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    check_order(A.shape[0], what)
    C = np.asarray(C, dtype=float).reshape(-1, A.shape[0])
    if poles is None:
        Lt, err_poles = lqr_gain(A.T, C.T, Q, R, what=f"{what} (dual pair: not detectable)")
        return Lt.T, err_poles
    wanted = np.asarray(poles, dtype=complex).ravel()
    if wanted.size != A.shape[0]:
        raise DesignError(f"{what}: {A.shape[0]} observer poles are needed; got {wanted.size}")
    if np.any(np.abs(wanted) >= 1.0):
        raise DesignError(
            f"{what}: observer poles must lie inside the unit circle; got {wanted.tolist()}"
        )
    _check_stabilizable(A.T, C.T, f"{what} (dual pair: not detectable)")
    import control

    try:
        if len(np.unique(np.round(wanted, 12))) == wanted.size:
            Lt = control.place(A.T, C.T, wanted)
        else:
            Lt = control.acker(A.T, C.T, wanted)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise DesignError(f"pole placement failed for {what}: {exc}") from exc
    L = np.asarray(Lt, dtype=float).reshape(-1, A.shape[0]).T
    return L, np.linalg.eigvals(A - L @ C)


@dataclass(frozen=True)
class NMSSDesign:
    """The NMSS disturbance-observer repetitive controller's design (paper secs. 2 and 3).

    ``observer_gain`` and ``observer_poles`` are the paper's K_ob, designed on the pair
    (A_d, C_m B_m C_d) = (A_d, b1 C_d). The observer actually implemented uses the
    measurement row ``measurement_row`` (H) and gain ``implemented_gain`` (L):

    - ``paper``: H = b1 C_d and L = K_ob, as printed (eq. (15)).
    - ``exact``: H = C_d sum_i b_i A_d^(1-i) (the whole numerator acting on the disturbance
      history) and L = b1 M^-1 K_ob with M = sum_i b_i A_d^(1-i), so that
      A_d - L H = M^-1 (A_d - b1 K_ob C_d) M has exactly the paper's observer poles.
    """

    plant: DiscretePlant
    internal_model: InternalModel
    variant: str
    weights: Weights
    A_m: np.ndarray = field(repr=False)
    B_m: np.ndarray = field(repr=False)
    C_m: np.ndarray = field(repr=False)
    state_feedback_gain: np.ndarray
    state_feedback_poles: np.ndarray
    A_d: np.ndarray = field(repr=False)
    C_d: np.ndarray = field(repr=False)
    observer_gain: np.ndarray
    observer_poles: np.ndarray
    measurement_row: np.ndarray = field(repr=False)
    implemented_gain: np.ndarray = field(repr=False)


@single_threaded
def design_nmss(
    plant: DiscretePlant,
    internal_model: InternalModel,
    *,
    weights: Weights = Weights(),
    variant: str = "exact",
    observer_poles=None,
    state_feedback: NMSSDesign | None = None,
) -> NMSSDesign:
    """Design K by LQR on (A_m, B_m) and K_ob on (A_d, b1 C_d) (paper secs. 4.2-4.3, 5.2).

    Parameters
    ----------
    observer_poles : sequence of complex, optional
        Place the observer poles here instead of LQR on the dual with the observer weights.
    state_feedback : NMSSDesign, optional
        An earlier design of the same plant and weights objects, whose state feedback K (which does
        not depend on the internal model) is taken instead of solving its Riccati equation
        again: a re-design for another internal model then solves only the observer's.
    """
    if variant not in VARIANTS:
        raise DesignError(f"variant {variant!r} is unknown; known: {', '.join(VARIANTS)}")
    if variant == "paper" and plant.input_delay:
        raise DesignError(
            f"variant 'paper' needs C_m B_m = b1 != 0 at one sample, but input_delay = "
            f"{plant.input_delay} makes it 0; use variant 'exact'"
        )
    A_m, B_m, C_m = plant.nmss_matrices()
    if state_feedback is not None:
        if state_feedback.plant is not plant or state_feedback.weights is not weights:
            raise DesignError(
                "state_feedback must be a design of the same plant and weights (the same objects)"
            )
        K, sf_poles = state_feedback.state_feedback_gain, state_feedback.state_feedback_poles
    else:
        K, sf_poles = lqr_gain(
            A_m, B_m, weights.state_weight, weights.input_weight, what="the NMSS model (A_m, B_m)"
        )
    A_d, C_d = internal_model.matrices()
    if internal_model.realization == "companion" and internal_model.order > 1:
        internal_model.check_roots()
    b1 = plant.b[0]
    K_ob, ob_poles = observer_gain(
        A_d,
        b1 * C_d,
        Q=weights.observer_state_weight,
        R=weights.observer_input_weight,
        poles=observer_poles,
        what="the disturbance observer (A_d, C_m B_m C_d)",
    )
    if variant == "paper":
        H, L = b1 * C_d, K_ob
    else:
        blocks = _diagonal_blocks(A_d) if A_d.shape[0] > DOUBLING_THRESHOLD else None
        if blocks is None:
            M = _numerator_on_history(plant, A_d)
            cond = np.linalg.cond(M)
        else:
            M, cond = _numerator_on_blocks(plant, A_d, blocks)
        if not math.isfinite(cond) or cond > 1e10:
            raise DesignError(
                "the plant has a zero at (or next to) a mode of the internal model "
                f"(B(e^jw) = 0, condition of B(A_d^-1) = {cond:.3g}): that disturbance "
                "mode cannot be seen at the output and cannot be rejected"
            )
        H = C_d @ M
        if blocks is None:
            L = b1 * np.linalg.solve(M, K_ob)
        else:
            L = b1 * np.vstack([np.linalg.solve(M[i:j, i:j], K_ob[i:j]) for i, j in blocks])
    return NMSSDesign(
        plant=plant,
        internal_model=internal_model,
        variant=variant,
        weights=weights,
        A_m=A_m,
        B_m=B_m,
        C_m=C_m,
        state_feedback_gain=K,
        state_feedback_poles=sf_poles,
        A_d=A_d,
        C_d=C_d,
        observer_gain=K_ob,
        observer_poles=ob_poles,
        measurement_row=H,
        implemented_gain=L,
    )


def _numerator_on_history(plant: DiscretePlant, A_d: np.ndarray) -> np.ndarray:
    """M = sum_i b_i A_d^(1-i) over the delayed numerator: sum_i b_i mu(k-i+1) = C_d M p(k)."""
    inv = np.linalg.inv(A_d)
    M = np.zeros_like(A_d)
    power = np.eye(A_d.shape[0])
    for bi in plant.delayed_b:
        M += bi * power
        power = power @ inv
    return M


def _diagonal_blocks(A: np.ndarray, largest: int = 8) -> list[tuple[int, int]] | None:
    """The diagonal blocks [i, j) of a block-diagonal A (the modal internal model's 1x1 and
    2x2 blocks), or None when A has a block larger than ``largest``.

    k ends a block when A[:k, k:] and A[k:, :k] are zero: when no row or column before k
    reaches k or beyond with a nonzero.
    """
    n = A.shape[0]
    nz = A != 0.0
    rows = np.arange(n)
    last_col = np.where(nz.any(axis=1), n - 1 - np.argmax(nz[:, ::-1], axis=1), rows)
    last_row = np.where(nz.any(axis=0), n - 1 - np.argmax(nz[::-1, :], axis=0), rows)
    reach = np.maximum.accumulate(np.maximum(np.maximum(last_col, last_row), rows))
    ends = np.flatnonzero(reach == rows) + 1
    starts = np.concatenate(([0], ends[:-1]))
    if np.any(ends - starts > largest):
        return None
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def _numerator_on_blocks(
    plant: DiscretePlant, A_d: np.ndarray, blocks: list[tuple[int, int]]
) -> tuple[np.ndarray, float]:
    """M of :func:`_numerator_on_history` for a block-diagonal A_d, block by block, and its
    2-norm condition number: M is block-diagonal too, so its singular values are those of
    its blocks (for the modal model, |B(e^jw)| for each mode w)."""
    M = np.zeros_like(A_d)
    smax, smin = 0.0, math.inf
    for i, j in blocks:
        Mb = _numerator_on_history(plant, A_d[i:j, i:j])
        M[i:j, i:j] = Mb
        sv = np.linalg.svd(Mb, compute_uv=False)
        smax, smin = max(smax, float(sv[0])), min(smin, float(sv[-1]))
    cond = math.inf if smin == 0.0 else smax / smin
    return M, cond


@dataclass(frozen=True)
class MinimalDesign:
    """The minimal-realization observer-based repetitive controller's design (paper sec. 5.1).

    u(k) = -K_p x_p^(k) - mu^(k), with x_F^ = [x_p^; p^] from the predictor observer
    x_F^(k+1) = A_F x_F^(k) + B_F u(k) + L (e(k) - C_F x_F^(k)).
    """

    plant: DiscretePlant
    internal_model: InternalModel
    weights: Weights
    A_p: np.ndarray = field(repr=False)
    B_p: np.ndarray = field(repr=False)
    C_p: np.ndarray = field(repr=False)
    state_feedback_gain: np.ndarray
    state_feedback_poles: np.ndarray
    A_F: np.ndarray = field(repr=False)
    B_F: np.ndarray = field(repr=False)
    C_F: np.ndarray = field(repr=False)
    C_d: np.ndarray = field(repr=False)
    observer_gain: np.ndarray
    observer_poles: np.ndarray


@single_threaded
def design_minimal(
    plant: DiscretePlant,
    internal_model: InternalModel,
    *,
    weights: Weights = Weights(),
    observer_poles=None,
) -> MinimalDesign:
    """Design K_p by LQR on (A_p, B_p) and the observer of (A_F, C_F) (paper sec. 5.1).

    A_F = [[A_p, B_p C_d], [0, A_d]], B_F = [B_p; 0], C_F = [C_p, 0]: the disturbance enters at
    the plant input, as in eq. (18).
    """
    A_p, B_p, C_p = plant.canonical_matrices()
    check_order(A_p.shape[0] + internal_model.order, "the minimal-realization observer (A_F, C_F)")
    K_p, sf_poles = lqr_gain(
        A_p, B_p, weights.state_weight, weights.input_weight, what="the minimal model (A_p, B_p)"
    )
    A_d, C_d = internal_model.matrices()
    if internal_model.realization == "companion" and internal_model.order > 1:
        internal_model.check_roots()
    r, nd = A_p.shape[0], A_d.shape[0]
    A_F = np.block([[A_p, B_p @ C_d], [np.zeros((nd, r)), A_d]])
    B_F = np.vstack((B_p, np.zeros((nd, 1))))
    C_F = np.hstack((C_p, np.zeros((1, nd))))
    L, ob_poles = observer_gain(
        A_F,
        C_F,
        Q=weights.observer_state_weight,
        R=weights.observer_input_weight,
        poles=observer_poles,
        what="the minimal-realization observer (A_F, C_F)",
    )
    return MinimalDesign(
        plant=plant,
        internal_model=internal_model,
        weights=weights,
        A_p=A_p,
        B_p=B_p,
        C_p=C_p,
        state_feedback_gain=K_p,
        state_feedback_poles=sf_poles,
        A_F=A_F,
        B_F=B_F,
        C_F=C_F,
        C_d=C_d,
        observer_gain=L,
        observer_poles=ob_poles,
    )
