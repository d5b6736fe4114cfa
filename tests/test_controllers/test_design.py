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
