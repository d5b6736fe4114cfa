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


def test_noise_amplification_is_the_rms_command_of_a_noise_alone_run():
    # An independent reading of the definition: the loop by hand, command RMS over std.
    from controllers import simulate_loop
    from gantry_sim.paper.case_studies import CASE_STUDY_2_PLANT

    for name, build in case_study_2_designs().items():
        run = simulate_loop(CASE_STUDY_2_PLANT, build(), steps=600, noise_std=0.01, seed=3)
        assert not run.saturated.any() and not run.reference.any() and not run.disturbance.any()
        expected = np.sqrt(np.mean(run.command**2)) / 0.01
        assert noise_to_command(build(), seed=3)["noise_amplification"] == pytest.approx(
            expected, rel=1e-12
        ), name


def test_the_units_name_every_quantity(metrics):
    units = metrics["units"]
    for scenario in ("noise_free", "noisy"):
        for entry in metrics[scenario].values():
            for key in entry:
                if key not in ("state_feedback_gain", "observer_gain"):
                    assert key in units, key
    for d in CASE_STUDY_2_DESIGNS:
        assert set(metrics["noise_alone"][d]) <= set(units)
