"""Large designs: a structured doubling solver of the discrete Riccati equation, a PBH
eigenvector test of stabilizability, and the size limit of a design.

scipy's ``solve_discrete_are`` solves the Riccati equation by a QZ decomposition of a 2n
pencil: it is what :func:`controllers.design.lqr_gain` uses up to
:data:`DOUBLING_THRESHOLD` states (python-control's ``dlqr`` gains to the last bit), but at
an observer of a few hundred states it takes seconds. Above the threshold the design uses
:func:`solve_dare_doubling` instead, whose cost is a dozen or so n x n products and solves
per iteration, in about 15 iterations for the gantry's internal models; and one
eigendecomposition with left eigenvectors (:func:`suspect_modes`) in place of one SVD of
[A - lambda I, B] per mode on the unit circle.

Even so the cost grows as the cube of the order: :data:`MAX_ORDER` bounds the order of any
Riccati equation (and so of an internal model) that a design solves.
"""

from __future__ import annotations

import numpy as np

from .errors import DesignError

__all__ = [
    "DOUBLING_THRESHOLD",
    "MAX_HARMONICS",
    "MAX_MODEL_ORDER",
    "MAX_ORDER",
    "ORDER_RULE",
    "check_order",
    "solve_dare_doubling",
    "suspect_modes",
]

# Above this many states, lqr_gain solves by doubling and tests stabilizability by
# eigenvectors. Measured single-threaded on this 2-core machine under load (about 11 on 2
# cores), on the modal internal model's dual pair: scipy's QZ 0.13 s at 65 states, 0.9 s at
# 129, 3.7 s at 201, 29.8 s at 401; the doubling solver 0.03, 0.15, 0.56 and 2.8 s. Every
# design of the gantry and of the paper (observers of at most ~41 states) stays below it,
# on scipy's path, to the last bit.
DOUBLING_THRESHOLD = 128

# The largest internal model: `scripts/bench_design.py` measures `gantry-sim design` of case
# study 1 end to end (read, design, controller, loop analysis, margins): 2.9 s at 150
# harmonics with DC (order 301), 6.2 s with the largest input delay; a 200-harmonic design's
# Riccati equation alone costs about 3 times the 150-harmonic one (the cube of the order).
MAX_HARMONICS = 150
MAX_MODEL_ORDER = 2 * MAX_HARMONICS + 1
# The largest Riccati equation of a design: the minimal realization's observer of an internal
# model at the limit and a plant of up to 100 states, or the NMSS model of the largest plant
# (100 coefficients each side, input delay 100: 299 states).
MAX_ORDER = MAX_MODEL_ORDER + 100
ORDER_RULE = (
    "the design solves a Riccati equation of that order, whose cost grows as the cube of "
    "the order (over 5 s beyond the limit on a loaded 2-core machine)"
)

# Maximum doubling iterations: each squares the closed loop's spectral radius, so 60
# iterations cover radii up to 1 - 1e-17.
_MAX_ITERATIONS = 60
# Relative Riccati residual a doubling solution must reach.
_RESIDUAL_TOL = 1e-8
# Newton steps that may refine a doubling solution short of it (near the solution each
# squares its error; from further off, 5 to 6 were needed on random pairs at Q = 1e12 I).
_NEWTON_STEPS = 12


def check_order(order: int, what: str, *, limit: int = MAX_ORDER) -> None:
    """Refuse a Riccati equation (or an internal model) of more than ``limit`` states.

    Raises
    ------
    DesignError
        Naming ``what``, its order, the limit and the reason.
    """
    if order > limit:
        raise DesignError(
            f"{what} has {order} states; a design takes at most {limit} "
            f"(at most {MAX_HARMONICS} harmonics with DC, internal-model order "
            f"{MAX_MODEL_ORDER}): {ORDER_RULE}"
        )


def solve_dare_doubling(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, *, what: str = "the plant"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stabilizing solution of X = A'XA - A'XB (R + B'XB)^-1 B'XA + Q by structured doubling.

    With A_0 = A, G_0 = B R^-1 B', H_0 = Q and W_k = I + G_k H_k:

        A_{k+1} = A_k W_k^-1 A_k
        G_{k+1} = G_k + A_k W_k^-1 G_k A_k'
        H_{k+1} = H_k + A_k' H_k W_k^-1 A_k

    H_k converges quadratically to X (A_k to 0 as (A - B K)^(2^k)). When Q is large against
    B R^-1 B', W_k is ill-conditioned and H_k's relative error about cond(W_k) times the
    machine epsilon; Newton (Hewer) steps then refine it while its residual falls, each a
    Stein equation summed by squared Smith iterations. The result is checked: the relative
    residual of the equation below 1e-8 and the closed loop A - B K stable.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    Q : ndarray, shape (n, n)
        Symmetric positive semidefinite.
    R : ndarray, shape (m, m)
        Symmetric positive definite.
    what : str
        What (A, B) is, for the error messages.

    Returns
    -------
    X : ndarray, shape (n, n)
        The stabilizing solution, symmetric.
    K : ndarray, shape (m, n)
        (R + B'XB)^-1 B'XA.
    poles : ndarray of complex, shape (n,)
        eig(A - B K), each inside the unit circle.

    Raises
    ------
    DesignError
        When the iteration does not converge, or its result fails the residual or the
        stability check.
    """
    from scipy.linalg import eigvals, lu_factor, lu_solve, solve

    n = A.shape[0]
    Ak = np.array(A, dtype=float)
    G = B @ solve(R, B.T, assume_a="pos")
    G = 0.5 * (G + G.T)
    H = 0.5 * (Q + Q.T)
    eye = np.eye(n)
    converged = False
    with np.errstate(all="ignore"):
        for _ in range(_MAX_ITERATIONS):
            lu = lu_factor(eye + G @ H, check_finite=False)
            WA = lu_solve(lu, Ak, check_finite=False)
            WG = lu_solve(lu, G, check_finite=False)
            step = Ak.T @ (H @ WA)
            G = G + Ak @ WG @ Ak.T
            G = 0.5 * (G + G.T)
            H = H + 0.5 * (step + step.T)
            Ak = Ak @ WA
            if not np.all(np.isfinite(H)):
                break
            if np.linalg.norm(step, 1) <= 1e-15 * np.linalg.norm(H, 1):
                converged = True
                break
    if not converged:
        raise DesignError(
            f"LQR design failed for {what}: the doubling iteration for the Riccati equation "
            f"({n} states) did not converge in {_MAX_ITERATIONS} iterations"
        )
    X = H
    K, relative = _gain_and_residual(A, B, Q, R, X)
    # W_k is as ill-conditioned as Q is large against B R^-1 B' (cheap control), and the
    # doubling's X then carries about cond(W) eps of relative error. Newton (Hewer) steps in
    # correction form remove it: with the closed loop F = A - B K, the correction
    # D = F' D F + residual(X), summed by squared Smith iterations. They go on while the
    # residual falls, and the best X is kept.
    best = (relative, X, K)
    unstable = False
    for _ in range(_NEWTON_STEPS):
        if best[0] <= _RESIDUAL_TOL:
            break
        _, X, K = best
        with np.errstate(all="ignore"):
            D = _stein_by_doubling(A - B @ K, _residual(A, B, Q, X, K))
            if D is None:  # the closed loop of this X is not stable: no correction sums
                unstable = True
                break
            X = X + 0.5 * (D + D.T)
            K, relative = _gain_and_residual(A, B, Q, R, X)
        if not relative < best[0]:
            break
        best = (relative, X, K)
    relative, X, K = best
    if not relative <= _RESIDUAL_TOL:
        cause = "; its closed loop is not stable, so no Newton step refines it" if unstable else ""
        raise DesignError(
            f"LQR design failed for {what}: the doubling solution of the Riccati equation "
            f"({n} states) has a relative residual {relative:.3g} above {_RESIDUAL_TOL:g}" + cause
        )
    poles = eigvals(A - B @ K)
    radius = float(np.max(np.abs(poles)))
    if not radius < 1.0:
        raise DesignError(
            f"LQR design failed for {what}: the doubling solution of the Riccati equation "
            f"({n} states) is not stabilizing (closed-loop spectral radius {radius:.6g} >= 1)"
        )
    return X, K, poles


def _residual(A, B, Q, X, K):
    """X's Riccati residual A'XA - A'XB K + Q - X, for K = (R + B'XB)^-1 B'XA."""
    return A.T @ X @ A - (A.T @ X @ B) @ K + Q - X


def _gain_and_residual(A, B, Q, R, X):
    """K = (R + B'XB)^-1 B'XA and X's relative Riccati residual."""
    from scipy.linalg import solve

    K = solve(B.T @ X @ B + R, B.T @ X @ A)
    scale = max(np.linalg.norm(X), np.linalg.norm(Q), np.finfo(float).tiny)
    return K, float(np.linalg.norm(_residual(A, B, Q, X, K)) / scale)


def _stein_by_doubling(F, M):
    """D = sum_k (F')^k M F^k, the solution of D = F'DF + M for a stable F, by squared
    Smith iterations (F^(2^k) -> 0); None when they do not converge."""
    D = np.array(M, dtype=float)
    Fk = np.array(F, dtype=float)
    for _ in range(_MAX_ITERATIONS):
        step = Fk.T @ D @ Fk
        D = D + step
        Fk = Fk @ Fk
        if not np.all(np.isfinite(D)):
            return None
        if np.linalg.norm(step, 1) <= 1e-16 * np.linalg.norm(D, 1):
            return D
    return None


def suspect_modes(A: np.ndarray, B: np.ndarray, *, loose: float = 1e-6) -> np.ndarray:
    """The modes |lambda| >= 1 of A that the input B may fail to move, by left eigenvectors.

    One eigendecomposition gives every eigenvalue lambda with its unit left eigenvector w;
    for a simple eigenvalue the PBH rank test fails exactly when w^H B = 0, and the smallest
    singular value of [A - lambda I, B] is at most |w^H B|. A mode is a suspect, to be
    confirmed by the SVD test, when |w^H B| is below ``loose`` times max(1, |A|, |B|) (a
    thousand times above the SVD test's 1e-9), when its eigenvalue is ill-conditioned
    (|w^H v| < ``loose`` with v its right eigenvector: a defective one), or when another
    eigenvalue lies within ``loose`` times that scale (a repeated eigenvalue, whose left
    eigenvectors are any basis of a subspace the input may not reach).

    Returns
    -------
    ndarray of complex
        The suspect eigenvalues.
    """
    from scipy.linalg import eig

    scale = max(1.0, float(np.max(np.abs(A))), float(np.max(np.abs(B))))
    lam, vl, vr = eig(A, left=True, right=True)
    outside = np.flatnonzero(np.abs(lam) >= 1.0 - 1e-9)
    if outside.size == 0:
        return np.zeros(0, dtype=complex)
    w = vl[:, outside]
    reach = np.linalg.norm(w.conj().T @ B, axis=1)
    conditioning = np.abs(np.sum(w.conj() * vr[:, outside], axis=0))
    order = np.argsort(lam.real, kind="stable")
    gaps = np.full(lam.size, np.inf)
    # Nearest other eigenvalue: sorting by the real part bounds the search to neighbours
    # whose real parts are within the tolerance.
    sorted_lam = lam[order]
    tol = loose * scale
    for i in range(sorted_lam.size):
        j = i + 1
        while j < sorted_lam.size and sorted_lam[j].real - sorted_lam[i].real <= tol:
            d = abs(sorted_lam[j] - sorted_lam[i])
            gaps[order[i]] = min(gaps[order[i]], d)
            gaps[order[j]] = min(gaps[order[j]], d)
            j += 1
    suspect = (reach < tol) | (conditioning < loose) | (gaps[outside] <= tol)
    return lam[outside[suspect]]
