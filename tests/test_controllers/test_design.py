import subprocess
import sys

import numpy as np
import pytest

from controllers import (
    DesignError,
    DiscretePlant,
    InternalModel,
    Weights,
    design_minimal,
    design_nmss,
    lqr_gain,
    observer_gain,
)

from .cases import CS1_D, CS1_M, CS1_MM, CS2, CS2_DC

TEN_HARMONICS = InternalModel(
    period=200, harmonics=tuple(range(1, 11)), dc=True, realization="modal"
)


def _sorted(poles):
    poles = np.asarray(poles, dtype=complex).ravel()
    return poles[np.lexsort((np.imag(poles), np.real(poles)))]


def assert_printed(actual, printed, decimals=4):
    """``actual`` rounds to the paper's printed digits: real and imaginary parts each."""
    actual, printed = _sorted(actual), _sorted(printed)
    half = 0.5 * 10.0**-decimals + 1e-12
    assert np.all(np.abs(actual.real - printed.real) <= half), (actual, printed)
    assert np.all(np.abs(actual.imag - printed.imag) <= half), (actual, printed)


def test_case_study_2_minimal_design_matches_the_paper():
    # Paper sec. 5.1: K_p, its poles, the observer gain and its poles, 4 decimals.
    d = design_minimal(CS2, CS2_DC)
    np.testing.assert_array_equal(
        np.round(d.state_feedback_gain.ravel(), 4), [1.3819, -0.9361, 0.1921]
    )
    assert_printed(d.state_feedback_poles, [0.1479 + 0.3553j, 0.1479 - 0.3553j, 0.2224])
    gain = d.observer_gain.ravel()
    assert round(gain[0], 2) == 2.39  # printed to two decimals
    np.testing.assert_array_equal(np.round(gain[1:], 4), [0.9411, -0.0846, 0.5177])
    assert_printed(d.observer_poles[np.abs(d.observer_poles - 0.499) < 1e-3], [0.499], 3)
    assert_printed(
        d.observer_poles[np.abs(d.observer_poles - 0.499) >= 1e-3],
        [0.3386, 0.0257 + 0.1872j, 0.0257 - 0.1872j],
    )


@pytest.mark.parametrize("variant", ["exact", "paper"])
def test_case_study_2_nmss_design_matches_the_paper(variant):
    # Paper sec. 5.2.
    d = design_nmss(CS2, CS2_DC, variant=variant)
    np.testing.assert_array_equal(
        np.round(d.state_feedback_gain.ravel(), 4), [1.2087, -0.8638, 0.1819, -0.3146, 0.0243]
    )
    assert_printed(d.state_feedback_poles, [0.3230 + 0.2965j, 0.3230 - 0.2965j, 0.3599, 0, 0])
    assert round(d.observer_gain.item(), 4) == 0.9161
    assert_printed(d.observer_poles, [0.0839])


def test_exact_observer_has_the_paper_observer_poles():
    # A_d - L H = M^-1 (A_d - b1 K_ob C_d) M: same eigenvalues as the paper's design.
    model = InternalModel(period=200, harmonics=(1,), dc=True)
    d = design_nmss(CS1_MM, model, variant="exact")
    implemented = np.linalg.eigvals(d.A_d - d.implemented_gain @ d.measurement_row)
    np.testing.assert_allclose(_sorted(implemented), _sorted(d.observer_poles), atol=1e-9)


def test_observer_pole_placement_places_the_poles():
    A = np.array([[1.0]])
    L, poles = observer_gain(A, [[0.5]], poles=[0.2])
    np.testing.assert_allclose(L, [[1.6]])
    np.testing.assert_allclose(poles, [0.2])
    model = InternalModel(period=20, harmonics=(1,), dc=True)
    d = design_nmss(CS2, model, observer_poles=[0.0, 0.0, 0.0])  # deadbeat, repeated
    np.testing.assert_allclose(np.abs(d.observer_poles), 0.0, atol=1e-5)


@pytest.mark.parametrize(
    "weights,needle",
    [
        (Weights(state_weight=-1.0), "positive semidefinite"),
        (Weights(input_weight=0.0), "positive definite"),
        (Weights(observer_input_weight=-0.1), "positive definite"),
        (Weights(state_weight=np.ones((2, 2))), "scalar or a (5, 5) matrix"),
        (
            Weights(state_weight=np.array([[1.0, 2.0], [0.0, 1.0]]) * np.ones((5, 5))[:2, :2]),
            "(5, 5)",
        ),
    ],
)
def test_bad_weights_are_refused(weights, needle):
    with pytest.raises(DesignError) as info:
        design_nmss(CS2, CS2_DC, weights=weights)
    assert needle in str(info.value)


def _dlqr_gain(A, B, Q, R):
    import control

    n, m = B.shape
    Q = Q * np.eye(n) if np.ndim(Q) == 0 else Q
    R = R * np.eye(m) if np.ndim(R) == 0 else R
    return control.dlqr(A, B, Q, R)[0]


def _assert_gain(K, expected):
    np.testing.assert_allclose(K, expected, rtol=1e-12, atol=1e-12 * np.max(np.abs(expected)))


@pytest.mark.parametrize(
    "plant,internal_model",
    [
        (CS1_MM, CS1_D),
        (CS1_M, CS1_D),
        (CS2, CS2_DC),
        (CS1_MM, TEN_HARMONICS),
        (CS1_M, TEN_HARMONICS),
        (CS2, TEN_HARMONICS),
    ],
    ids=["cs1-mm", "cs1-m", "cs2", "cs1-mm-10h", "cs1-m-10h", "cs2-10h"],
)
def test_lqr_gains_are_python_controls_dlqr(plant, internal_model):
    w = Weights()
    nmss = design_nmss(plant, internal_model, weights=w)
    _assert_gain(
        nmss.state_feedback_gain, _dlqr_gain(nmss.A_m, nmss.B_m, w.state_weight, w.input_weight)
    )
    b1_C_d = plant.b[0] * nmss.C_d
    expected = _dlqr_gain(nmss.A_d.T, b1_C_d.T, w.observer_state_weight, w.observer_input_weight)
    _assert_gain(nmss.observer_gain, expected.T)
    minimal = design_minimal(plant, internal_model, weights=w)
    _assert_gain(
        minimal.state_feedback_gain,
        _dlqr_gain(minimal.A_p, minimal.B_p, w.state_weight, w.input_weight),
    )
    expected = _dlqr_gain(
        minimal.A_F.T, minimal.C_F.T, w.observer_state_weight, w.observer_input_weight
    )
    _assert_gain(minimal.observer_gain, expected.T)


def test_lqr_poles_are_those_of_the_closed_loop():
    # An independent statement of the optimal closed loop's poles: the n stable generalized
    # eigenvalues of the symplectic pencil of the discrete Riccati equation,
    # [[A, 0], [-Q, I]] - z [[I, B R^-1 B'], [0, A']] (its eigenvalues come in pairs z, 1/z),
    # computed without the gain.
    from scipy.linalg import eig

    A, B, _ = CS2.nmss_matrices()
    n = A.shape[0]
    K, poles = lqr_gain(A, B, 1.0, 1.0)
    Q, R = np.eye(n), np.eye(B.shape[1])
    M = np.block([[A, np.zeros((n, n))], [-Q, np.eye(n)]])
    L = np.block([[np.eye(n), B @ np.linalg.solve(R, B.T)], [np.zeros((n, n)), A.T]])
    z = eig(M, L, right=False)
    stable = z[np.isfinite(z) & (np.abs(z) < 1.0)]
    assert stable.size == n
    # CS2's NMSS model has a double pole at 0 (the input history) that the LQR keeps: a
    # defective eigenvalue, computed to about sqrt(eps) = 1.5e-8; the others, simple and well
    # apart, agree to 1e-12 here (1e-10 allowed: LAPACK's last bits differ across CPUs).
    for got in (poles, np.linalg.eigvals(A - B @ K)):  # as returned, and those of the gain
        np.testing.assert_allclose(_sorted(got), _sorted(stable), atol=1e-7)
        np.testing.assert_allclose(
            _sorted(got[np.abs(got) > 1e-3]), _sorted(stable[np.abs(stable) > 1e-3]), atol=1e-10
        )
    assert np.max(np.abs(poles)) < 1.0


def test_slightly_asymmetric_weight_is_refused_as_dlqr_refuses_it():
    # Within _weight_matrix's tolerance, but above machine epsilon: dlqr's own test.
    Q = np.eye(5)
    Q[0, 1] = 1e-13
    with pytest.raises(DesignError, match=r"LQR design failed for .*: Q must be a symmetric"):
        design_nmss(CS2, CS2_DC, weights=Weights(state_weight=Q))


def test_non_symmetric_weight_is_refused():
    Q = np.eye(5)
    Q[0, 1] = 1.0
    with pytest.raises(DesignError, match="symmetric"):
        design_nmss(CS2, CS2_DC, weights=Weights(state_weight=Q))


def test_unstabilizable_plant_is_refused():
    # G = (z - 2) / (z (z - 2)): the unstable pole at 2 is cancelled and cannot be moved.
    plant = DiscretePlant(a=[-2.0], b=[1.0, -2.0], dt=1.0)
    with pytest.raises(DesignError, match=r"not stabilizable.*z = \(2"):
        design_nmss(plant, CS2_DC)


def test_plant_zero_on_a_mode_is_refused():
    # B(q^-1) = 1 - q^-1 has its zero at z = 1, the DC mode: a constant disturbance is invisible.
    plant = DiscretePlant(a=[-0.5], b=[1.0, -1.0], dt=1.0)
    with pytest.raises(DesignError, match="zero at"):
        design_nmss(plant, CS2_DC)


def test_unknown_variant_lists_the_known_ones():
    with pytest.raises(DesignError, match="known: exact, paper"):
        design_nmss(CS2, CS2_DC, variant="literal")


def test_paper_variant_refuses_an_input_delay():
    plant = DiscretePlant(a=CS2.a, b=CS2.b, dt=1.0, input_delay=1)
    with pytest.raises(DesignError, match="use variant 'exact'"):
        design_nmss(plant, CS2_DC, variant="paper")
    design_nmss(plant, CS2_DC, variant="exact")


def test_companion_form_with_twenty_harmonics_is_refused_with_the_remedy():
    from controllers import ModelError

    many = InternalModel(period=200, harmonics=tuple(range(1, 21)))
    with pytest.raises(ModelError, match="use realization='modal'"):
        design_nmss(CS1_MM, many)
    modal = InternalModel(period=200, harmonics=tuple(range(1, 21)), realization="modal")
    assert design_nmss(CS1_MM, modal).observer_poles.size == 41  # DC and 20 pairs


def test_designing_a_controller_imports_neither_python_control_nor_scipy_signal():
    code = (
        "import sys\n"
        "from controllers import DiscretePlant, InternalModel\n"
        "from controllers import minimal_controller, nmss_controller\n"
        "plant = DiscretePlant(a=(-1.9, 1.15, -0.225), b=(1.0, -0.4, 0.03), dt=1.0)\n"
        "nmss_controller(plant, InternalModel(dc=True))\n"
        "minimal_controller(plant, InternalModel(dc=True))\n"
        "print(sorted(m for m in ('control', 'scipy.signal', 'matplotlib') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize(
    "Q,needle",
    [
        # Entries within dlqr's own test's reach but asymmetric beyond 1e-10 relative, and an
        # asymmetry of 1e-9 next to a zero (beyond 1e-12 absolute).
        (np.diag([5.0] * 5) + np.outer(np.eye(5)[0], np.eye(5)[1]) * 1.0, "must be symmetric"),
        (None, "must be symmetric"),
        (np.full((5, 5), np.nan), "state weight Q must be finite; got [[nan"),
    ],
)
def test_asymmetric_or_non_finite_weights_are_refused_by_the_weight_check(Q, needle):
    if Q is None:
        Q = np.eye(5)
        Q[0, 1] = 1e-9
    else:
        Q = Q.copy()
        Q[1, 0] = Q[0, 1] * (1 + 1e-7)
    with pytest.raises(DesignError) as info:
        design_nmss(CS2, CS2_DC, weights=Weights(state_weight=Q))
    text = str(info.value)
    assert needle in text
    assert "LQR design failed" not in text  # the weight check's refusal, not dlqr's
    if "symmetric" in needle:
        assert text.startswith("state weight Q must be symmetric; got [[")


def test_semidefinite_weight_tolerance_scales_with_the_largest_entry():
    # Refused when the smallest eigenvalue is below -1e-12 max(1, max |Q_ij|).
    from controllers.design import _weight_matrix

    big = np.diag([1e4, -1e-9, 1.0])  # -1e-9 > -1e-8: rounding of a semidefinite matrix
    np.testing.assert_array_equal(_weight_matrix("Q", big, 3, definite=False), big)
    with pytest.raises(DesignError, match="Q must be positive semidefinite"):
        _weight_matrix("Q", np.diag([1e4, -2e-8, 1.0]), 3, definite=False)
    with pytest.raises(DesignError, match="Q must be positive semidefinite"):
        _weight_matrix("Q", np.diag([1.0, -1.5e-12, 1.0]), 3, definite=False)


def _smallest_pbh(A, B, lam):
    n = A.shape[0]
    return np.linalg.svd(np.hstack((A - lam * np.eye(n), B)), compute_uv=False)[n - 1]


@pytest.mark.parametrize(
    "A,B,lam,window,refused",
    [
        # Entries below 1: the threshold is 1e-9 (the scale's floor of 1).
        (np.full((2, 2), 0.6), [[0.5 + 1.2e-9], [-0.5]], 1.2, (0.6e-9, 1e-9), True),
        (np.full((2, 2), 0.6), [[0.5 + 2.1e-9], [-0.5]], 1.2, (1e-9, 2e-9), False),
        # The scale is the largest entry of A, or of B: 10 here, so 1e-8.
        (np.diag([10.0, 0.5]), [[5e-9], [1.0]], 10.0, (1e-9, 1e-8), True),
        (np.diag([1.5, 0.5]), [[5e-8], [10.0]], 1.5, (1e-9, 1e-8), True),
    ],
)
def test_stabilizability_threshold_is_relative_to_the_largest_entry(A, B, lam, window, refused):
    # PBH: refused when the smallest singular value of [A - lam I, B] is below
    # 1e-9 max(1, max |A_ij|, max |B_ij|).
    from controllers.design import _check_stabilizable

    A, B = np.asarray(A), np.asarray(B)
    assert window[0] < _smallest_pbh(A, B, lam) < window[1]
    if refused:
        with pytest.raises(DesignError, match="the pair is not stabilizable"):
            _check_stabilizable(A, B, "the pair")
    else:
        _check_stabilizable(A, B, "the pair")


def test_stabilizability_checks_the_modes_on_and_outside_the_unit_circle_only():
    from controllers.design import _check_stabilizable

    # An unreached mode at z = 1 exactly (an internal model's DC) is refused ...
    with pytest.raises(DesignError, match=r"mode at z = \(1\+0j\) \(\|z\| = 1 >= 1\)"):
        _check_stabilizable(np.diag([1.0, 0.5]), np.array([[0.0], [1.0]]), "the pair")
    # ... an unreached stable one is not.
    _check_stabilizable(np.diag([2.0, 0.5]), np.array([[1.0], [0.0]]), "the pair")
    # The mode is named to 6 decimals.
    with pytest.raises(
        DesignError, match=r"the mode at z = \(1\.234568\+0j\) \(\|z\| = 1\.23457 >= 1\)"
    ):
        _check_stabilizable(np.diag([1.2345678, 0.5]), np.array([[0.0], [1.0]]), "the pair")


def test_stabilizability_of_a_large_pair_finds_an_unreached_mode():
    # Above the doubling threshold (70 rotations, 140 states) the suspect modes are tested.
    from controllers.design import _check_stabilizable
    from controllers.riccati import DOUBLING_THRESHOLD

    omegas = [2 * np.pi * h / 400 for h in range(1, 71)]
    A = np.zeros((140, 140))
    for i, w in enumerate(omegas):
        A[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = [[np.cos(w), -np.sin(w)], [np.sin(w), np.cos(w)]]
    assert A.shape[0] > DOUBLING_THRESHOLD
    B = np.ones((140, 1))
    _check_stabilizable(A, B, "the rotations")
    B[20:22] = 0.0  # the 11th rotation, at z = exp(+-j 2 pi 11 / 400), is not reached
    with pytest.raises(DesignError, match=r"the rotations is not stabilizable: the mode at z = "):
        _check_stabilizable(A, B, "the rotations")


def test_exact_measurement_row_of_the_dc_model_is_the_numerator_at_one():
    # A_d = 1: M = sum_i b_i = B(1) = 1 - 0.4 + 0.03 = 0.63, so H = 0.63 C_d and
    # L = b1 K_ob / 0.63.
    d = design_nmss(CS2, CS2_DC, variant="exact")
    np.testing.assert_allclose(d.measurement_row, 0.63 * d.C_d, rtol=1e-12)
    np.testing.assert_allclose(d.implemented_gain, 1.0 * d.observer_gain / 0.63, rtol=1e-12)


@pytest.mark.parametrize(
    "sizes,largest,expected",
    [
        ([1, 2, 2, 1, 3], 8, [(0, 1), (1, 3), (3, 5), (5, 6), (6, 9)]),
        ([2, 9], 8, None),  # a block larger than allowed
        ([2, 9], 9, [(0, 2), (2, 11)]),
        ([3], 2, None),
    ],
)
def test_diagonal_blocks_of_a_block_diagonal_matrix(sizes, largest, expected):
    # Blocks with only some entries nonzero: each block's first row reaches its last column
    # only, its last row its first column only (the extent is found from either side), and a
    # 1x1 block is zero.
    from controllers.design import _diagonal_blocks

    n = sum(sizes)
    A = np.zeros((n, n))
    start = 0
    for s in sizes:
        if s > 1:
            A[start, start + s - 1] = 1.0
            A[start + s - 1, start] = -2.0
        start += s
    assert _diagonal_blocks(A, largest) == expected
    # The same from one side only: the first row's reach, or the last column's.
    upper = np.triu(A)
    assert _diagonal_blocks(upper, largest) == expected
    assert _diagonal_blocks(np.tril(A), largest) == expected


def test_diagonal_blocks_default_to_at_most_eight():
    from controllers.design import _diagonal_blocks

    assert _diagonal_blocks(np.ones((8, 8))) == [(0, 8)]
    assert _diagonal_blocks(np.ones((9, 9))) is None


def test_numerator_on_blocks_is_the_whole_numerator_and_its_condition():
    # Block by block, against the whole M = sum_i b_i A_d^(1-i) and numpy's 2-norm condition.
    from controllers.design import _diagonal_blocks, _numerator_on_blocks, _numerator_on_history

    A_d, _ = TEN_HARMONICS.matrices()
    blocks = _diagonal_blocks(A_d)
    assert blocks is not None and len(blocks) == 11
    for plant in (CS1_MM, CS2, DiscretePlant(a=CS2.a, b=CS2.b, dt=1.0, input_delay=2)):
        M, cond = _numerator_on_blocks(plant, A_d, blocks)
        whole = _numerator_on_history(plant, A_d)
        np.testing.assert_allclose(M, whole, rtol=1e-12, atol=1e-14)
        assert cond == pytest.approx(np.linalg.cond(whole), rel=1e-9)
    # B(z) = 1 - z^-1 vanishes at DC: M's DC block is 0, the condition infinite.
    M, cond = _numerator_on_blocks(DiscretePlant(a=[-0.5], b=[1.0, -1.0], dt=1.0), A_d, blocks)
    assert M[0, 0] == 0.0 and cond == np.inf


# --- the weight and stabilizability rules at their boundaries ------------------------------


def test_semidefinite_weight_tolerance_is_inclusive():
    # Refused only *below* -1e-12 max(1, max |Q_ij|): an eigenvalue of exactly -1e-12 (the
    # scale 1) is rounding of a semidefinite weight, accepted.
    from controllers.design import _weight_matrix

    edge = np.diag([1.0, -1e-12, 1.0])
    np.testing.assert_array_equal(_weight_matrix("Q", edge, 3, definite=False), edge)


def test_stabilizability_threshold_is_strict():
    # Refused when the smallest singular value is *below* 1e-9 * scale. [A - 2 I, B] with
    # A = diag(2, 0.5), B = [2e-9, 0]' has orthogonal rows, singular values 1.5 and 2e-9:
    # exactly 1e-9 times the scale 2, so the mode at 2 counts as moved by the input.
    from controllers.design import _check_stabilizable

    A = np.diag([2.0, 0.5])
    B = np.array([[2e-9], [0.0]])
    assert _smallest_pbh(A, B, 2.0) == 2e-9
    _check_stabilizable(A, B, "the pair")


def test_stabilizability_counts_a_mode_within_1e_9_of_the_circle():
    # The modes tested are those with |lambda| >= 1 - 1e-9 (as the large path's suspects).
    from controllers.design import _check_stabilizable

    edge = 1.0 - 1e-9
    with pytest.raises(DesignError, match=r"the pair is not stabilizable: the mode at z = "):
        _check_stabilizable(np.diag([edge, 0.5]), np.array([[0.0], [1.0]]), "the pair")


def test_stabilizability_takes_one_svd_per_mode_up_to_the_threshold(monkeypatch):
    # Documented: up to DOUBLING_THRESHOLD states one SVD per mode on or outside the circle;
    # the eigenvector test (suspect_modes) only above it.
    import controllers.design as design
    from controllers.riccati import DOUBLING_THRESHOLD
    from controllers.threads import single_threaded

    calls = []
    real = design.suspect_modes
    monkeypatch.setattr(design, "suspect_modes", lambda A, B: calls.append(A.shape) or real(A, B))
    with single_threaded():  # a 129-state eigendecomposition, cheap on one thread
        for n in (DOUBLING_THRESHOLD, DOUBLING_THRESHOLD + 1):
            A = np.diag(np.full(n, 0.5))
            A[0, 0] = 1.5  # one unstable mode, reached by the input
            design._check_stabilizable(A, np.ones((n, 1)), "the pair")
    assert calls == [(DOUBLING_THRESHOLD + 1, DOUBLING_THRESHOLD + 1)]


# --- lqr_gain's contract: inputs, messages, the two solvers ---------------------------------


def _scalar_lqr(a, b, q, r):
    """The scalar DARE's positive root, b^2 p^2 + (r (1 - a^2) - q b^2) p - q r = 0, and its
    gain k = a b p / (b^2 p + r)."""
    c = r * (1.0 - a * a) - q * b * b
    p = (-c + np.sqrt(c * c + 4.0 * b * b * q * r)) / (2.0 * b * b)
    return a * b * p / (b * b * p + r)


def test_lqr_gain_of_a_scalar_plant_given_as_fractions_is_the_closed_form():
    # array_like of any numbers (here exact fractions, and integers) is designed on its float
    # values, without a warning.
    import warnings
    from fractions import Fraction

    k = _scalar_lqr(1.1, 2.0, 1.0, 0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        K, poles = lqr_gain([[Fraction(11, 10)]], [[Fraction(2)]], 1, Fraction(1, 2))
        K_int, _ = lqr_gain([[2]], [1], 1, 1)
    np.testing.assert_allclose(K, [[k]], rtol=1e-12)
    np.testing.assert_allclose(poles, [1.1 - 2.0 * k], rtol=1e-12)
    np.testing.assert_allclose(K_int, [[_scalar_lqr(2.0, 1.0, 1.0, 1.0)]], rtol=1e-12)


def test_lqr_gain_with_two_inputs_is_dlqrs_and_refuses_what_dlqr_refuses():
    A = np.array([[1.0, 0.1, 0.0], [0.0, 0.9, 0.2], [0.3, 0.0, 1.05]])
    B = np.array([[0.0, 1.0], [1.0, 0.0], [0.5, 0.5]])
    R = np.array([[2.0, 0.3], [0.3, 1.0]])
    K, poles = lqr_gain(A, B, 1.0, R)
    _assert_gain(K, _dlqr_gain(A, B, 1.0, R))
    np.testing.assert_allclose(_sorted(poles), _sorted(np.linalg.eigvals(A - B @ K)), atol=1e-12)
    # dlqr's symmetry test refuses M - M' of epsilon or more, on R as on Q: so does lqr_gain.
    eps = np.finfo(float).eps
    R_off = R.copy()
    R_off[0, 1] += 1e-13
    with pytest.raises(DesignError, match=r"^LQR design failed for the plant: R must be a sym"):
        lqr_gain(A, B, 1.0, R_off)
    Q_eps = np.eye(3)
    Q_eps[0, 1] = eps  # Q - Q' = eps exactly
    import control

    with pytest.raises(control.ControlArgument, match="Q must be a symmetric matrix"):
        control.dlqr(A, B, Q_eps, R)
    with pytest.raises(DesignError, match=r"^LQR design failed for the plant: Q must be a sym"):
        lqr_gain(A, B, Q_eps, R)


def test_lqr_gain_refusals_name_the_pair_and_the_weight():
    # Each refusal names ``what`` ("the plant" by default) or the weight, as documented.
    from controllers.riccati import MAX_ORDER

    with pytest.raises(DesignError, match=rf"^the plant has {MAX_ORDER + 1} states; a design"):
        lqr_gain(np.zeros((MAX_ORDER + 1, MAX_ORDER + 1)), np.ones(MAX_ORDER + 1), 1.0, 1.0)
    A, B = np.diag([2.0, 0.5]), np.array([[0.0], [1.0]])
    with pytest.raises(DesignError, match=r"^the plant is not stabilizable: the mode at z = "):
        lqr_gain(A, B, 1.0, 1.0)
    with pytest.raises(DesignError, match=r"^the pair is not stabilizable: the mode at z = "):
        lqr_gain(A, B, 1.0, 1.0, what="the pair")
    with pytest.raises(
        DesignError, match=r"^input weight R must be positive definite; its smallest eigenvalue"
    ):
        lqr_gain(np.eye(2), np.eye(2), 1.0, np.diag([1.0, 0.0]))


def test_lqr_gain_refuses_a_riccati_solution_that_does_not_stabilize(monkeypatch):
    """The docstring promises a DesignError when the Riccati equation has no stabilizing
    solution. With Q = 0 and a mode at z = 1 there is none, and scipy returns one that is not
    (here P = 0, K = 0, a pole at 1; how close to 1 depends on LAPACK's rounding). The check
    is tested on a solution that leaves the unstable mode at 2: scipy's solver replaced by
    one returning P = 0, a solution of the equation at Q = 0 that is not the stabilizing one."""
    import scipy.linalg

    A, B = np.diag([2.0, -0.9]), np.ones((2, 1))
    monkeypatch.setattr(scipy.linalg, "solve_discrete_are", lambda A, B, Q, R, s: 0 * A)
    with pytest.raises(DesignError) as caught:
        lqr_gain(A, B, np.zeros((2, 2)), 1.0)
    assert str(caught.value) == (
        "LQR design failed for the plant: the Riccati equation has no stabilizing solution "
        "(closed-loop spectral radius 2 >= 1: Q must see every mode on or outside the unit "
        "circle)"
    )
    monkeypatch.undo()
    _, poles = lqr_gain(A, B, 1.0, 1.0)
    assert np.max(np.abs(poles)) < 1.0


def test_lqr_gain_reports_scipys_failure_on_an_extreme_weight_without_warnings():
    # Q = 1e308 I overflows scipy's solver: a DesignError with scipy's reason, and no numpy
    # warning on the way.
    import warnings

    A, B = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[0.5], [1.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(DesignError, match=r"^LQR design failed for the plant: \w"):
            lqr_gain(A, B, 1e308, 1.0)


def test_lqr_gain_solves_by_doubling_above_the_threshold_only(monkeypatch):
    # Documented: scipy up to DOUBLING_THRESHOLD states, structured doubling above it. A
    # diagonal A with B = I decouples into scalar problems: the closed form, mode by mode.
    import controllers.design as design
    from controllers.riccati import DOUBLING_THRESHOLD
    from controllers.threads import single_threaded

    calls = []
    real = design.solve_dare_doubling
    monkeypatch.setattr(
        design, "solve_dare_doubling", lambda *a, **k: calls.append(a[0].shape) or real(*a, **k)
    )
    with single_threaded():
        for n in (DOUBLING_THRESHOLD, DOUBLING_THRESHOLD + 1):
            a = np.linspace(-1.2, 1.2, n)
            K, poles = lqr_gain(np.diag(a), np.eye(n), 1.0, 2.0)
            k = _scalar_lqr(a, 1.0, 1.0, 2.0)
            np.testing.assert_allclose(K, np.diag(k), rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(np.sort(poles.real), np.sort(a - k), atol=1e-9)
    assert calls == [(DOUBLING_THRESHOLD + 1, DOUBLING_THRESHOLD + 1)]
    # The doubling's refusal names the pair: Q = 0 leaves the mode at z = 1 unobserved by the
    # cost, so no stabilizing solution exists.
    n = DOUBLING_THRESHOLD + 1
    A = np.diag(np.linspace(-0.9, 0.9, n))
    A[0, 0] = 1.0
    with pytest.raises(DesignError, match=r"^LQR design failed for the pair: the doubling "):
        lqr_gain(A, np.ones((n, 1)), 0.0, 1.0, what="the pair")


# --- observer_gain's contract ----------------------------------------------------------------


def test_observer_gain_of_two_outputs_is_the_dual_closed_form():
    # A diagonal, C = I: the dual LQR decouples into scalar problems, l_i = k(a_i, 1, 1, 0.1).
    a = np.array([1.0, 0.5])
    L, poles = observer_gain(np.diag(a), np.eye(2), Q=1.0, R=0.1)
    l_i = _scalar_lqr(a, 1.0, 1.0, 0.1)
    np.testing.assert_allclose(L, np.diag(l_i), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.sort(poles.real), np.sort(a - l_i), atol=1e-12)


def test_observer_pole_placement_on_fractions_is_the_closed_form():
    # a - l c = 0.2 with a = 1, c = 1/2: l = 1.6, whatever numbers the matrices are given in.
    from fractions import Fraction

    L, poles = observer_gain([[Fraction(1)]], [[Fraction(1, 2)]], poles=[Fraction(1, 5)])
    np.testing.assert_allclose(L, [[1.6]], rtol=1e-12)
    np.testing.assert_allclose(poles, [0.2], atol=1e-12)


def test_observer_gain_refusals_name_the_observer():
    A, C = np.diag([2.0, 0.5]), np.array([[0.0, 1.0]])  # the mode at 2 is not seen
    needle = r"^the observer \(dual pair: not detectable\) is not stabilizable: the mode at z = "
    with pytest.raises(DesignError, match=needle):
        observer_gain(A, C, Q=1.0, R=0.1)
    with pytest.raises(DesignError, match=needle):
        observer_gain(A, C, poles=[0.1, 0.2])
    from controllers.riccati import MAX_ORDER

    big = MAX_ORDER + 1
    with pytest.raises(DesignError, match=rf"^the observer has {big} states; a design takes"):
        observer_gain(np.zeros((big, big)), np.ones(big), Q=1.0, R=0.1)
    with pytest.raises(DesignError, match=r"^the observer: 2 observer poles are needed; got 1$"):
        observer_gain(A, [[1.0, 1.0]], poles=[0.1])
    # On the unit circle is not inside it; the poles are listed as the complex numbers read.
    with pytest.raises(
        DesignError,
        match=r"^the observer: observer poles must lie inside the unit circle; got \[\(1\+0j\)",
    ):
        observer_gain(A, [[1.0, 1.0]], poles=[1.0, 0.5])
    with pytest.raises(DesignError, match="must lie inside the unit circle"):
        observer_gain(A, [[1.0, 1.0]], poles=[0.5, -1.5])


def test_minimal_design_matrices_poles_and_refusals_are_as_documented():
    # A_F = [[A_p, B_p C_d], [0, A_d]], B_F = [B_p; 0], C_F = [C_p, 0] (eq. (18)); observer
    # poles placed where asked; each refusal names the pair it concerns.
    from controllers import ModelError

    d = design_minimal(CS2, CS2_DC, observer_poles=[0.1, 0.2, 0.3, 0.4])
    r = d.A_p.shape[0]
    np.testing.assert_array_equal(d.B_F, np.vstack((d.B_p, np.zeros((1, 1)))))
    np.testing.assert_array_equal(d.C_F, np.hstack((d.C_p, np.zeros((1, 1)))))
    np.testing.assert_array_equal(d.A_F[:r, r:], d.B_p @ d.C_d)
    np.testing.assert_allclose(np.sort(d.observer_poles.real), [0.1, 0.2, 0.3, 0.4], atol=1e-9)
    with pytest.raises(
        DesignError,
        match=r"^the minimal-realization observer \(A_F, C_F\) \(dual pair: not detectable\)",
    ):
        design_minimal(DiscretePlant(a=[-0.5], b=[1.0, -1.0], dt=1.0), CS2_DC)
    many = InternalModel(period=200, harmonics=tuple(range(1, 21)))
    with pytest.raises(ModelError, match="use realization='modal'"):
        design_minimal(CS1_MM, many)
