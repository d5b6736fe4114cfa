"""The transfer-function fitter on known models."""

import math

import numpy as np
import pytest

from gantry_sim.identification.fit import FitError, fit_transfer_function


def pair(wn, zeta):
    re = -zeta * wn
    im = wn * math.sqrt(1 - zeta**2)
    return [complex(re, im), complex(re, -im)]


def response(zeros, poles, gain, f):
    s = 2j * np.pi * f
    num = np.prod([s - z for z in zeros], axis=0) if zeros else np.ones_like(s)
    return gain * num / np.prod([s - p for p in poles], axis=0)


CASES = {
    # name: (zeros, poles, integrator)
    "2nd order lightly damped": ([], pair(60.0, 0.02), False),
    "3rd order with integrator": ([-40.0], [0.0, *pair(120.0, 0.2)], True),
    "4th order, two modes": ([-30.0], [*pair(50.0, 0.05), *pair(180.0, 0.1)], False),
    "5th order with integrator": (
        [*pair(90.0, 0.03)],
        [0.0, *pair(70.0, 0.1), *pair(200.0, 0.3)],
        True,
    ),
    "6th order": ([-20.0, -150.0], [-10.0, *pair(80.0, 0.04), *pair(150.0, 0.2), -400.0], False),
    "7th order, G_x": (
        [-113.43, complex(-15.14, 145.17), complex(-15.14, -145.17)],
        [0.0, *pair(106.06, 0.290), *pair(237.6, 0.480), *pair(783.7, 0.297)],
        True,
    ),
    "8th order lightly damped": (
        [-60.0, *pair(140.0, 0.02)],
        [-5.0, *pair(40.0, 0.01), *pair(100.0, 0.05), *pair(220.0, 0.1), -300.0],
        False,
    ),
}
F = np.geomspace(0.5, 60.0, 60)


@pytest.mark.parametrize("name", sorted(CASES))
def test_recovers_known_models_without_noise(name):
    zeros, poles, integrator = CASES[name]
    H = response(zeros, poles, 1e3, F)
    fit = fit_transfer_function(F, H, poles=len(poles), zeros=len(zeros), integrator=integrator)
    assert fit.max_error_db < 1e-4 and fit.max_error_deg < 1e-3
    # The poles inside the data's band, to 0.1 %.
    for p in poles:
        if 0 < abs(p) < 2 * np.pi * F.max():
            assert np.min(np.abs(fit.poles - p)) < 1e-3 * abs(p)


@pytest.mark.parametrize(
    "name", ["3rd order with integrator", "7th order, G_x", "8th order lightly damped"]
)
def test_noise_on_the_data_stays_at_the_noise_level(name):
    zeros, poles, integrator = CASES[name]
    H = response(zeros, poles, 1e3, F)
    rng = np.random.default_rng(1)
    noisy = H * (1 + 0.01 * (rng.standard_normal(F.size) + 1j * rng.standard_normal(F.size)))
    fit = fit_transfer_function(F, noisy, poles=len(poles), zeros=len(zeros), integrator=integrator)
    # 1 % complex noise is 0.06 dB and 0.4 degrees per point (one standard deviation); the fit
    # stays within 2.5 of them of the true model at every point, band edges included.
    q = fit.response(F) / H
    assert np.max(np.abs(20 * np.log10(np.abs(q)))) < 0.25
    assert np.max(np.abs(np.angle(q, deg=True))) < 1.5


def test_too_few_frequencies_for_the_order_are_refused():
    f = np.geomspace(1, 10, 5)
    with pytest.raises(FitError, match="5 frequencies give 10 real equations, not enough"):
        fit_transfer_function(f, response([], [0.0, -5.0], 1.0, f), poles=7, zeros=3)


def test_frequency_at_or_above_nyquist_is_refused():
    f = np.array([1.0, 10.0, 500.0])
    with pytest.raises(FitError, match=r"\[500.0\] Hz are at or above the Nyquist frequency 500"):
        fit_transfer_function(f, np.ones(3), poles=1, zeros=0, sample_rate=1000.0)


def test_an_order_the_data_cannot_support_is_refused():
    # A 2nd-order response fitted with 7 poles: the extra poles land unstable or out of band.
    zeros, poles, _ = CASES["2nd order lightly damped"]
    f = np.geomspace(0.5, 40, 12)
    with pytest.raises(FitError, match="cannot support"):
        fit_transfer_function(f, response(zeros, poles, 1e3, f), poles=7, zeros=5, integrator=False)


@pytest.mark.parametrize(
    "freq,resp,needle",
    [
        ([1.0, -2.0], [1.0, 1.0], "positive"),
        ([2.0, 1.0], [1.0, 1.0], "increasing"),
        ([1.0, 2.0], [1.0, np.nan], "finite"),
    ],
)
def test_bad_data_is_refused(freq, resp, needle):
    with pytest.raises(FitError, match=needle):
        fit_transfer_function(freq, resp, poles=1, zeros=0)
