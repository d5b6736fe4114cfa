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


def test_suspect_modes_take_the_modes_the_svd_test_takes_at_the_circle():
    # design._check_stabilizable tests every mode with |lambda| >= 1 - 1e-9 by SVD; above the
    # threshold the suspects must come from the same modes, the boundary one included.
    edge = 1.0 - 1e-9
    A = np.diag([edge, 0.5])
    found = suspect_modes(A, np.array([[0.0], [1.0]]))
    np.testing.assert_array_equal(found, [edge])


def test_suspect_modes_reach_threshold_is_strict():
    # Documented: a suspect when |w^H B| is *below* loose * scale. A = diag(2, 0.5) has the
    # left eigenvector e1 at z = 2, so |w^H B| = B[0]; loose = 0.25 and scale 2 give the
    # threshold 0.5 exactly.
    A = np.diag([2.0, 0.5])
    assert suspect_modes(A, np.array([[0.5], [1.0]]), loose=0.25).size == 0
    np.testing.assert_array_equal(suspect_modes(A, np.array([[0.49], [1.0]]), loose=0.25), [2.0])


def test_suspect_modes_conditioning_threshold_is_strict():
    # Documented: a suspect when |w^H v| < loose. A diagonal A has |w^H v| = 1 exactly, so at
    # loose = 1 no mode is ill-conditioned (nor unreached: |w^H B| = 2 = the scale; nor
    # repeated: 2 and -2 are 4 apart, above 1 * 2).
    A = np.diag([2.0, -2.0])
    assert suspect_modes(A, np.array([[2.0], [2.0]]), loose=1.0).size == 0


def test_suspect_modes_flag_ill_conditioned_eigenvalues_among_others():
    # A bidiagonal block with eigenvalues 2, 2 + 1e-4, 2 + 2e-4 (ones above the diagonal) is
    # nearly defective: each |w^H v| is about 1e-8, below loose, though the eigenvalues are
    # 1e-4 apart (above loose * scale = 3e-6) and the input reaches them. The well-conditioned
    # mode at 3 beside them is no suspect.
    from scipy.linalg import eig

    delta = 1e-4
    A = np.diag([2.0, 2.0 + delta, 2.0 + 2 * delta, 3.0])
    A[0, 1] = A[1, 2] = 1.0
    B = np.ones((4, 1))
    lam, vl, vr = eig(A, left=True, right=True)
    conditioning = np.abs(np.sum(vl.conj() * vr, axis=0))
    assert np.all(conditioning[np.abs(lam - 3.0) > 0.5] < 1e-6)  # the premise, by LAPACK
    found = suspect_modes(A, B)
    np.testing.assert_allclose(np.sort(found.real), [2.0, 2.0 + delta, 2.0 + 2 * delta])


def test_suspect_modes_gap_within_the_tolerance_is_inclusive():
    # Documented: a suspect when another eigenvalue lies *within* loose * scale. With
    # loose = 0.25 and scale 4 (B's entries) the tolerance is 1 exactly, and the modes 2 and 3
    # are exactly 1 apart: both are suspects (each is reached and well-conditioned).
    A = np.diag([2.0, 3.0])
    found = suspect_modes(A, np.array([[4.0], [4.0]]), loose=0.25)
    np.testing.assert_array_equal(np.sort(found.real), [2.0, 3.0])


def test_suspect_modes_find_two_nearly_equal_complex_pairs():
    # Two rotation-like blocks with the eigenvalues 2 +- j and 2 + 1e-8 +- j: each mode has
    # another 1e-8 away, so all four are suspects, though sorted by real part the close
    # partners are not neighbours (2 + j, 2 - j, 2 + 1e-8 + j, 2 + 1e-8 - j).
    d = 1e-8
    A = np.zeros((4, 4))
    A[:2, :2] = [[2.0, -1.0], [1.0, 2.0]]
    A[2:, 2:] = [[2.0 + d, -1.0], [1.0, 2.0 + d]]
    found = suspect_modes(A, np.ones((4, 1)))
    assert found.size == 4
    np.testing.assert_allclose(np.sort_complex(found), [2 - 1j, 2 + 1j, 2 + d - 1j, 2 + d + 1j])


def moderate_pair():
    """Two inputs, a dense unstable A, a full Q and an R of the size of B'XB."""
    rng = np.random.default_rng(3)
    n = 8
    A = rng.normal(size=(n, n)) / np.sqrt(n) * 1.3
    assert np.max(np.abs(np.linalg.eigvals(A))) > 1.0
    B = rng.normal(size=(n, 2))
    M = rng.normal(size=(n, n))
    return A, B, M @ M.T / n, np.array([[2.0, 0.3], [0.3, 1.0]])


def test_doubling_solves_a_moderately_weighted_pair_as_scipy_does():
    # X, K = (R + B'XB)^-1 B'XA and the poles eig(A - B K) are scipy's QZ solution's within
    # 1e-9.
    from scipy.linalg import solve_discrete_are

    A, B, Q, R = moderate_pair()
    X, K, poles = solve_dare_doubling(A, B, Q, R)
    P = solve_discrete_are(A, B, Q, R)
    assert np.linalg.norm(X - P) <= 1e-9 * np.linalg.norm(P)
    K_scipy = np.linalg.solve(B.T @ P @ B + R, B.T @ P @ A)
    assert np.linalg.norm(K - K_scipy) <= 1e-9 * np.linalg.norm(K_scipy)
    np.testing.assert_allclose(
        np.sort_complex(poles), np.sort_complex(np.linalg.eigvals(A - B @ K_scipy)), atol=1e-9
    )


def test_doubling_alone_solves_a_well_conditioned_pair(monkeypatch):
    # Documented: the Newton steps refine the doubling's X only when Q is large against
    # B R^-1 B' (W_k ill-conditioned); at moderate weights the iteration alone reaches the
    # 1e-8 residual, in its dozen n x n products per step, and no Stein equation is summed.
    import controllers.riccati as riccati

    def no_newton_step(F, M):
        raise AssertionError("a Newton step was taken")

    monkeypatch.setattr(riccati, "_stein_by_doubling", no_newton_step)
    A, B, Q, R = moderate_pair()
    X, _, _ = solve_dare_doubling(A, B, Q, R)
    K = np.linalg.solve(B.T @ X @ B + R, B.T @ X @ A)
    residual = A.T @ X @ A - A.T @ X @ B @ K + Q - X
    assert np.linalg.norm(residual) <= 1e-8 * np.linalg.norm(X)


def test_doubling_of_a_scalar_pair_with_a_tiny_weight_is_the_closed_form():
    # x = a^2 x - a^2 x^2 / (r + x) + q, i.e. x^2 + (r (1 - a^2) - q) x - q r = 0: at a = 2,
    # r = 1, q = 1e-12 the stabilizing root is about 3, far above q, and the residual is
    # relative to it (to q alone it would be above 1e-8 by rounding).
    a, r, q = 2.0, 1.0, 1e-12
    p = r * (1 - a * a) - q
    x = (-p + np.sqrt(p * p + 4 * q * r)) / 2
    X, K, poles = solve_dare_doubling(
        np.array([[a]]), np.array([[1.0]]), q * np.eye(1), r * np.eye(1)
    )
    np.testing.assert_allclose(X, [[x]], rtol=1e-12)
    np.testing.assert_allclose(K, [[a * x / (r + x)]], rtol=1e-12)
    np.testing.assert_allclose(poles, [a - a * x / (r + x)], rtol=1e-12)


def test_doubling_refusal_raises_no_numpy_warning():
    # The unreached mode at z = 2 makes the iteration overflow; the caller gets the
    # DesignError alone, not RuntimeWarnings about the overflow on the way.
    import warnings

    A = np.diag([2.0, 0.5])
    B = np.array([[0.0], [1.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(DesignError, match=r"\(2 states\) did not converge in 60 iterations$"):
            solve_dare_doubling(A, B, np.eye(2), np.eye(1))


def test_doubling_without_the_unreached_nor_weighted_mode_is_refused_as_a_design_error():
    # The mode at 3 is neither reached by B nor weighted by Q: no stabilizing solution, and
    # A_k and G overflow there while H stays finite (the slow mode 0.999 keeps the iteration
    # going). The caller gets the documented DesignError, not scipy's complaint about
    # non-finite numbers.
    A = np.diag([2.0, 3.0, 0.999])
    B = np.array([[1.0], [0.0], [1.0]])
    Q = np.diag([0.0, 0.0, 1e-12])
    with pytest.raises(DesignError, match=r"^LQR design failed for the pair: the doubling "):
        solve_dare_doubling(A, B, Q, np.eye(1), what="the pair")


def test_doubling_of_a_scalar_pair_with_a_small_solution_is_the_closed_form():
    # a = 0.5, r = 1, q = 1e-6: x = 2 q r / (p + sqrt(p^2 + 4 q r)) with p = r (1 - a^2) - q
    # (the cancellation-free root), about 1.3e-6; the iteration stops on a step relative to
    # H, whatever H's size.
    a, r, q = 0.5, 1.0, 1e-6
    p = r * (1 - a * a) - q
    x = 2 * q * r / (p + np.sqrt(p * p + 4 * q * r))
    X, K, _ = solve_dare_doubling(np.array([[a]]), np.array([[1.0]]), q * np.eye(1), r * np.eye(1))
    np.testing.assert_allclose(X, [[x]], rtol=1e-13)
    np.testing.assert_allclose(K, [[a * x / (r + x)]], rtol=1e-13)


def test_doubling_residual_refusal_names_the_residual_and_the_tolerance(monkeypatch):
    # With the tolerance at 0 no X of this pair passes (its residual is rounding, above 0):
    # the Newton steps go on while the residual falls and the best X is refused, naming
    # its residual and the tolerance; its closed loop is stable, so no cause is added.
    import controllers.riccati as riccati

    monkeypatch.setattr(riccati, "_RESIDUAL_TOL", 0.0)
    A, B, Q, R = moderate_pair()
    with pytest.raises(
        DesignError,
        match=r"^LQR design failed for the pair: the doubling solution of the Riccati equation "
        r"\(8 states\) has a relative residual [0-9.e+-]+ above 0$",
    ):
        solve_dare_doubling(A, B, Q, R, what="the pair")


def test_doubling_residual_refusal_of_an_unstable_loop_says_no_newton_step_refines_it(
    monkeypatch,
):
    # A Newton step's Stein sum diverges when the closed loop of X is unstable (here made to,
    # as when a cheap-control X is too far off): the refusal then adds that cause.
    import controllers.riccati as riccati

    monkeypatch.setattr(riccati, "_RESIDUAL_TOL", 0.0)
    monkeypatch.setattr(riccati, "_stein_by_doubling", lambda F, M: None)
    A, B, Q, R = moderate_pair()
    with pytest.raises(
        DesignError,
        match=r"^LQR design failed for the pair: the doubling solution of the Riccati "
        r"equation \(8 states\) has a relative residual [0-9.e+-]+ above 0; its closed loop "
        r"is not stable, so no Newton step refines it$",
    ):
        solve_dare_doubling(A, B, Q, R, what="the pair")


def test_doubling_with_a_tiny_weight_on_an_unstable_pair_is_scipys_solution():
    # Q = 1e-12 I: stabilizing the unstable modes costs X of size about 1, far above Q; the
    # residual check is relative to the larger of |X| and |Q| (relative to |Q| alone the
    # rounding of X would fail it), and X is scipy's within 1e-9.
    from scipy.linalg import solve_discrete_are

    A, B, _, _ = moderate_pair()
    Q, R = 1e-12 * np.eye(A.shape[0]), np.eye(2)
    X, _, poles = solve_dare_doubling(A, B, Q, R)
    P = solve_discrete_are(A, B, Q, R)
    assert np.linalg.norm(X - P) <= 1e-9 * np.linalg.norm(P)
    assert np.max(np.abs(poles)) < 1.0


def test_doubling_beyond_the_refinement_reach_solves_or_refuses_without_warnings():
    # Q = 1e14 I against R = 1 is cheaper control than the Newton steps refine on every pair:
    # the solver must return a checked solution or raise its DesignError, and say nothing
    # else. (On this pair, with this machine's LAPACK, the doubling's X does not stabilize
    # and the Newton step's Stein sum overflows: the refusal names that cause.)
    import warnings

    rng = np.random.default_rng(3)
    n = 6
    A = rng.normal(size=(n, n)) / np.sqrt(n) * 1.3
    B = rng.normal(size=(n, 1))
    Q, R = 1e14 * np.eye(n), np.eye(1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            X, K, poles = solve_dare_doubling(A, B, Q, R)
        except DesignError as exc:
            assert str(exc).startswith("LQR design failed for the plant: the doubling ")
            return
    residual = A.T @ X @ A - A.T @ X @ B @ K + Q - X
    assert np.linalg.norm(residual) <= 1e-8 * np.linalg.norm(X)
    assert np.max(np.abs(poles)) < 1.0
