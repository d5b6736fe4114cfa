"""The paper's sec. 5.5 claim, measured (issue 15 item 3): a deadbeat observer for the
minimal realization (all observer poles at zero) "does not provide early detection of the
disturbance and does not reduce the maximum deviation of the response", and "the measurement
noise is more amplified in the control signal"."""

import numpy as np
import pytest

from gantry_sim.paper.case_studies import (
    CASE_STUDY_2_DESIGNS,
    CASE_STUDY_2_STEPS,
    case_study_2,
    case_study_2_designs,
    noise_to_command,
)


@pytest.fixture(scope="module")
def metrics():
    return case_study_2(seed=0)[0]


def test_the_deadbeat_observer_has_every_pole_at_zero(metrics):
    poles = np.array(
        [complex(*p) for p in metrics["noise_free"]["minimal_deadbeat"]["observer_poles"]]
    )
    assert poles.size == 4  # plant order 3 and the DC mode
    # acker on a fourfold pole: zero to the fourth root of double precision.
    assert np.max(np.abs(poles)) < 1e-3
    # The paper's two designs keep their LQR observers.
    lqr = [complex(*p) for p in metrics["noise_free"]["minimal"]["observer_poles"]]
    assert max(map(abs, lqr)) > 0.1


def test_no_earlier_detection_and_no_smaller_peak(metrics):
    for scenario in ("noise_free", "noisy"):
        m = metrics[scenario]
        assert set(m) == set(CASE_STUDY_2_DESIGNS)
        # The estimate moves at sample 302 as with the LQR observer; the NMSS one at 301.
        assert m["nmss"]["disturbance_detected_sample"] == 301
        assert m["minimal"]["disturbance_detected_sample"] == 302
        assert m["minimal_deadbeat"]["disturbance_detected_sample"] == 302
        assert m["minimal_deadbeat"]["peak_sample"] == m["minimal"]["peak_sample"] == 302
        assert m["nmss"]["peak_sample"] == 301
    nf = metrics["noise_free"]
    # The same maximum deviation, 5.00, as the LQR observer (the NMSS design: 2.00).
    assert nf["minimal_deadbeat"]["peak_abs_error"] == pytest.approx(5.0, abs=1e-9)
    assert nf["minimal_deadbeat"]["peak_abs_error"] == pytest.approx(
        nf["minimal"]["peak_abs_error"], abs=1e-9
    )
    assert nf["nmss"]["peak_abs_error"] == pytest.approx(2.0, abs=1e-9)
    # With noise: within the noise of 5, not near the NMSS's 2.
    assert abs(metrics["noisy"]["minimal_deadbeat"]["peak_abs_error"] - 5.0) < 0.05
    # Both minimal designs saturate three samples after the jump: the limits set the peak.
    assert nf["minimal"]["saturated_samples_after_jump"] == 3
    assert nf["minimal_deadbeat"]["saturated_samples_after_jump"] == 3


def test_the_noise_is_more_amplified_in_the_command(metrics):
    alone = metrics["noise_alone"]
    assert alone["samples"] == [0, CASE_STUDY_2_STEPS - 1]
    amp = {d: alone[d]["noise_amplification"] for d in CASE_STUDY_2_DESIGNS}
    h2 = {d: alone[d]["noise_amplification_h2"] for d in CASE_STUDY_2_DESIGNS}
    assert amp == pytest.approx(
        {"nmss": 6.286, "minimal": 7.507, "minimal_deadbeat": 21.887}, abs=1e-3
    )
    assert h2 == pytest.approx(
        {"nmss": 6.213, "minimal": 7.454, "minimal_deadbeat": 21.598}, abs=1e-3
    )
    # The measured ratio is the H2 norm within the sampling error of 600 samples.
    for d in CASE_STUDY_2_DESIGNS:
        assert amp[d] == pytest.approx(h2[d], rel=0.05)
        assert alone[d]["noise_alone_saturated_samples"] == 0  # the linear loop's figures
        assert metrics["noisy"][d]["noise_amplification"] == amp[d]
    # Deadbeat: about three times the LQR observer's amplification, 3.5 times the NMSS's.
    assert h2["minimal_deadbeat"] > 2.5 * h2["minimal"] > 2.5 * h2["nmss"]
    # Detection: the NMSS command answers the measurement in the same sample, the minimal
    # designs (whichever observer) one sample later.
    delays = {d: alone[d]["detection_delay_samples"] for d in CASE_STUDY_2_DESIGNS}
    assert delays == {"nmss": 0, "minimal": 1, "minimal_deadbeat": 1}


def _h2_noise_to_command(plant, controller) -> float:
    """The H2 norm of the loop from the measurement noise v to the command u, from the state
    space of the loop (the controller's own linear model, e = y + v, and the plant in its
    canonical form), by the discrete Lyapunov equation: the variance of u per unit variance
    of white v, sqrt(C P C' + D D') with P = A P A' + B B'."""
    from scipy.linalg import solve_discrete_lyapunov

    A_p, B_p, C_p = plant.canonical_matrices()
    A_c, B_c, C_c, D_c = controller.state_space()
    A = np.block([[A_p + B_p @ D_c @ C_p, B_p @ C_c], [B_c @ C_p, A_c]])
    B = np.vstack([B_p @ D_c, B_c])
    C = np.hstack([D_c @ C_p, C_c])
    assert np.max(np.abs(np.linalg.eigvals(A))) < 1.0
    P = solve_discrete_lyapunov(A, B @ B.T)
    return float(np.sqrt((C @ P @ C.T + D_c @ D_c.T)[0, 0]))


def test_noise_amplification_is_the_h2_norm_of_the_loop_from_noise_to_command():
    # An independent computation of noise_to_command's H2 figure (which sums the squares of
    # an impulse response simulated over 3000 samples): the loop's state space and its
    # Lyapunov equation. The two agree to 1e-13 here; 1e-9 allows for LAPACK's last bits.
    # The 600-sample figure is a sample of the same variance: within its sampling error.
    from gantry_sim.paper.case_studies import CASE_STUDY_2_PLANT

    for name, build in case_study_2_designs().items():
        h2 = _h2_noise_to_command(CASE_STUDY_2_PLANT, build())
        measured = noise_to_command(build(), seed=3)
        assert measured["noise_amplification_h2"] == pytest.approx(h2, rel=1e-9), name
        # 600 samples of a process whose correlation dies within a few samples: the RMS is
        # within a few percent of the H2 norm (measured: 0.07 to 1.3 % off for seeds 0 and 3).
        assert measured["noise_amplification"] == pytest.approx(h2, rel=0.05), name
    # The paper's claim in numbers: the deadbeat observer's loop passes 21.6 times the noise
    # to the command, the LQR observer's 7.45, the NMSS's 6.21.
    h2 = {
        n: _h2_noise_to_command(CASE_STUDY_2_PLANT, b()) for n, b in case_study_2_designs().items()
    }
    assert h2 == pytest.approx(
        {"nmss": 6.213, "minimal": 7.454, "minimal_deadbeat": 21.598}, abs=1e-3
    )


def test_the_units_name_every_quantity(metrics):
    units = metrics["units"]
    for scenario in ("noise_free", "noisy"):
        for entry in metrics[scenario].values():
            for key in entry:
                if key not in ("state_feedback_gain", "observer_gain"):
                    assert key in units, key
    for d in CASE_STUDY_2_DESIGNS:
        assert set(metrics["noise_alone"][d]) <= set(units)
