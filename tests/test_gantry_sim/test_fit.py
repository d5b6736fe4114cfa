"""The transfer-function fitter on known models."""

import math

import numpy as np
import pytest

from gantry_sim.identification.fit import (
    FitError,
    candidate_orders,
    fit_transfer_function,
    noise_floor,
    select_order,
)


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


def test_a_pole_below_the_tested_band_is_refused():
    # A mode at 9.5 Hz (60 rad/s) seen only from 20 to 40 Hz: the fit puts its poles where no
    # frequency tested them, which the data cannot support.
    zeros, poles, _ = CASES["2nd order lightly damped"]
    f = np.geomspace(20, 40, 12)
    with pytest.raises(FitError, match=r"cannot support 2 poles and 0 zeros: .* below the lowest"):
        fit_transfer_function(f, response(zeros, poles, 1e3, f), poles=2, zeros=0, integrator=False)


def test_an_order_beyond_the_datas_is_stable_and_fits():
    # A 2nd-order response fitted with 7 poles and 5 zeros: the extra poles pair with zeros
    # (they cancel), every pole in the left half-plane, the data fitted exactly.
    zeros, poles, _ = CASES["2nd order lightly damped"]
    f = np.geomspace(0.5, 40, 12)
    fit = fit_transfer_function(
        f, response(zeros, poles, 1e3, f), poles=7, zeros=5, integrator=False
    )
    assert np.all(fit.poles.real < 0)
    assert fit.max_error_db < 1e-3 and fit.max_error_deg < 1e-2


@pytest.mark.parametrize("seed", range(6))
def test_every_order_is_stable_even_on_data_of_no_model(seed):
    """Stable by construction: random complex data, which no stable model fits, gives
    poles in the left half-plane at every candidate order (the integrator at the origin)."""
    rng = np.random.default_rng(seed)
    f = np.geomspace(0.5, 40, 30)
    H = (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)) * np.exp(
        rng.uniform(-3, 3, f.size)
    )
    for poles, zeros in candidate_orders():
        try:
            fit = fit_transfer_function(f, H, poles=poles, zeros=zeros)
        except FitError as exc:
            assert "cannot support" in str(exc) or "converge" in str(exc)
            continue
        moving = fit.poles[1:]
        assert fit.poles[0] == 0 and np.all(moving.real < 0), (poles, zeros, moving)


@pytest.mark.parametrize(
    "name", ["3rd order with integrator", "5th order with integrator", "8th order lightly damped"]
)
@pytest.mark.parametrize("noise", [0.0, 0.01])
def test_the_order_chosen_is_the_true_one(name, noise):
    """select_order on data of a known model, exact or with 1 % complex noise (and that
    noise as the points' standard deviation): the model's own order, fitted on every
    frequency."""
    zeros, poles, integrator = CASES[name]
    H = response(zeros, poles, 1e3, F)
    rng = np.random.default_rng(1)
    H = H * (1 + noise * (rng.standard_normal(F.size) + 1j * rng.standard_normal(F.size)))
    std = noise * math.sqrt(2) * np.abs(H) if noise else None
    choice = select_order(F, H, integrator=integrator, std=std)
    assert (choice.poles, choice.zeros) == (len(poles), len(zeros))
    assert len(choice.candidates) == len(candidate_orders(integrator=integrator))
    assert choice.held_out == tuple(F[1:-1:3])  # every third, the band's ends fitted
    chosen = next(c for c in choice.candidates if (c.poles, c.zeros) == (len(poles), len(zeros)))
    best = min(c.held_out_rms for c in choice.candidates if c.supported)
    assert chosen.supported and chosen.held_out_rms <= 2 * best + 1e-3
    # Fewer coefficients than the true order's do not fit within twice the best.
    for c in choice.candidates:
        if c.supported and c.coefficients < chosen.coefficients:
            assert c.held_out_rms > 2 * best, c


def test_the_noise_floor_is_the_noises_own_residual():
    """Complex noise of relative size r: r / sqrt(2) nepers of log-magnitude and r / sqrt(2)
    rad of phase, one standard deviation each; the RMS of the two in dB and deg / 5."""
    H = np.array([1.0 + 1.0j, 2.0, -3.0j])
    r = 0.01
    db, deg = 20 / math.log(10) * r / math.sqrt(2), 180 / math.pi * r / math.sqrt(2) / 5
    assert noise_floor(r * np.abs(H), H) == pytest.approx(math.sqrt((db**2 + deg**2) / 2))
    # and the noise of a measured one: 1 % noise on many points, the residual of the truth
    rng = np.random.default_rng(0)
    truth = np.exp(1j * rng.uniform(0, 6, 20000))
    noisy = truth * (
        1 + r / math.sqrt(2) * (rng.standard_normal(20000) + 1j * rng.standard_normal(20000))
    )
    q = truth / noisy
    measured = np.sqrt(
        np.mean(np.concatenate((20 * np.log10(np.abs(q)), np.angle(q, deg=True) / 5)) ** 2)
    )
    assert measured == pytest.approx(noise_floor(r * np.abs(truth), truth), rel=0.03)


def test_no_supported_candidate_is_refused_naming_why():
    zeros, poles, _ = CASES["2nd order lightly damped"]
    f = np.geomspace(20, 40, 12)
    with pytest.raises(FitError, match=r"no candidate order is supported by the data: .* below"):
        select_order(
            f, response(zeros, poles, 1e3, f), candidates=[(2, 0), (2, 1)], integrator=False
        )


def test_an_order_of_the_wrong_type_is_refused():
    with pytest.raises(FitError, match=r"the number of poles must be a whole number; got 3\.0"):
        fit_transfer_function(F, np.ones(F.size), poles=3.0, zeros=1)
    with pytest.raises(FitError, match="the number of zeros must be a whole number; got True"):
        fit_transfer_function(F, np.ones(F.size), poles=3, zeros=True)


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
