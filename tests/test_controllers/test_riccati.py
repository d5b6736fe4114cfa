"""controllers.riccati: the doubling solver's contract beyond test_large_models."""

import numpy as np
import pytest

from controllers import DesignError
from controllers.riccati import MAX_ORDER, check_order, solve_dare_doubling, suspect_modes


def test_doubling_errors_name_the_plant_by_default():
    # `what` defaults to "the plant" in the signature; the mode at z = 2 is not reached by
    # the input, so no stabilizing solution exists and the error must say for what.
    A = np.diag([2.0, 0.5])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(DesignError, match=r"^LQR design failed for the plant: the doubling"):
        solve_dare_doubling(A, B, np.eye(2), np.eye(1))


def test_doubling_with_zero_q_and_a_stable_a_returns_the_zero_solution():
    # With Q = 0 and A stable, X = 0 solves X = A'XA - ... + Q and is stabilizing: K = 0.
    A = np.diag([0.5, -0.25])
    B = np.array([[1.0], [1.0]])
    X, K, poles = solve_dare_doubling(A, B, np.zeros((2, 2)), np.eye(1))
    np.testing.assert_array_equal(X, np.zeros((2, 2)))
    np.testing.assert_array_equal(K, np.zeros((1, 2)))
    np.testing.assert_allclose(np.sort(poles.real), [-0.25, 0.5])


@pytest.mark.parametrize("a", [1.5, 1.0])
def test_doubling_refuses_a_solution_that_does_not_stabilize(a):
    # With Q = 0 the iteration stops at X = 0, K = 0: the closed loop is A itself, of spectral
    # radius |a| >= 1 (a mode on the unit circle is not stabilized either).
    A = np.diag([a, 0.5])
    B = np.array([[1.0], [1.0]])
    with pytest.raises(DesignError, match=rf"not stabilizing \(closed-loop spectral radius {a:g} "):
        solve_dare_doubling(A, B, np.zeros((2, 2)), np.eye(1), what="the pair")


def rotation(angle: float, radius: float = 1.0) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return radius * np.array([[c, -s], [s, c]])


@pytest.mark.parametrize(
    "radius,reach,suspect",
    [
        # Entries of A below 1: the scale is 1, the threshold 1e-6.
        (1.0, 0.85e-6, True),
        (1.0, 1.2e-6, False),
        # Entries of A up to 10 / sqrt(2): the threshold grows to 1e-6 * 7.07.
        (10.0, 3e-6, True),
        (10.0, 8e-6, False),
    ],
)
def test_suspect_modes_threshold_is_loose_times_max_of_one_a_and_b(radius, reach, suspect):
    # Documented: a mode is a suspect when |w^H B| < loose * max(1, |A|, |B|). A rotation's
    # unit left eigenvectors are (1, -+i)/sqrt(2), so B = [c, 0]' has |w^H B| = c / sqrt(2).
    A = rotation(np.pi / 4, radius)
    B = np.array([[reach * np.sqrt(2.0)], [0.0]])
    found = suspect_modes(A, B)
    assert (found.size == 2) is suspect
    if suspect:
        np.testing.assert_allclose(np.sort(np.abs(found)), [radius, radius])


def test_suspect_modes_scale_counts_the_input_matrix():
    # The rotation block's left eigenvectors have no third component, so |w^H B| = c/sqrt(2)
    # = 1e-5 whatever B's third entry; that entry (100) raises the threshold to 1e-4.
    A = np.zeros((3, 3))
    A[:2, :2] = rotation(np.pi / 4)
    A[2, 2] = 0.5
    B = np.array([[1e-5 * np.sqrt(2.0)], [0.0], [100.0]])
    assert suspect_modes(A, B).size == 2


def test_suspect_modes_look_only_at_modes_on_or_outside_the_unit_circle():
    # The stable mode 0.5 is unreachable too, but a stable mode never needs the input.
    A = np.diag([0.5, 2.0])
    assert suspect_modes(A, np.array([[0.0], [1.0]])).size == 0
    # One unreachable unstable mode alone is found.
    found = suspect_modes(A, np.array([[1.0], [0.0]]))
    np.testing.assert_allclose(found, [2.0])


def test_suspect_modes_of_a_stable_matrix_is_an_empty_complex_array():
    found = suspect_modes(np.diag([0.5, -0.9]), np.zeros((2, 1)))
    assert found.shape == (0,)
    assert found.dtype == complex


def test_suspect_modes_flag_a_repeated_eigenvalue_one_input_cannot_steer():
    # A = 2 I with one input: [A - 2 I, B] has rank 1 < 2 (the PBH test fails), though each
    # of the computed left eigenvectors sees the input. The repeated eigenvalue is a suspect.
    A = 2.0 * np.eye(2)
    B = np.array([[1.0], [1.0]])
    s = np.linalg.svd(np.hstack((A - 2.0 * np.eye(2), B)), compute_uv=False)
    assert s[1] < 1e-12  # the SVD test's verdict
    np.testing.assert_allclose(suspect_modes(A, B), [2.0, 2.0])


def test_check_order_refuses_only_orders_above_the_limit():
    # Documented: refuse a Riccati equation of more than `limit` states.
    check_order(5, "the pair", limit=5)
    check_order(MAX_ORDER, "the pair")
    with pytest.raises(DesignError, match=r"^the pair has 6 states; a design takes at most 5 "):
        check_order(6, "the pair", limit=5)


@pytest.mark.parametrize("seed", range(12))
def test_doubling_solves_cheap_control_as_scipy_does(seed):
    # Q = 1e8 I against R = 1: I + G H is ill-conditioned (about 1e8), and the doubling's
    # X alone misses the 1e-8 residual (each of these 12 pairs did before the Newton
    # refinement). Refined, it is scipy's QZ solution within 1e-6 relative.
    from scipy.linalg import solve_discrete_are

    rng = np.random.default_rng(seed)
    n = 6
    A = rng.normal(size=(n, n)) / np.sqrt(n) * 1.3
    B = rng.normal(size=(n, 1))
    Q, R = 1e8 * np.eye(n), np.eye(1)
    X, K, poles = solve_dare_doubling(A, B, Q, R)
    P = solve_discrete_are(A, B, Q, R)
    assert np.linalg.norm(X - P) <= 1e-6 * np.linalg.norm(P)
    K_scipy = np.linalg.solve(B.T @ P @ B + R, B.T @ P @ A)
    assert np.linalg.norm(K - K_scipy) <= 1e-6 * np.linalg.norm(K_scipy)
    assert np.max(np.abs(poles)) < 1.0
