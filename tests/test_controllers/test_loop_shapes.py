"""Loop shapes, harmonics, noise gain and robust stability of :mod:`controllers.analysis`,
each against a second computation: python-control's frequency response of the loop, the
controller's own compiled step run in closed loop, Parseval's integral, closed forms."""

import math

import numpy as np
import pytest

from controllers import DiscretePlant, InternalModel, PlantSimulator, nmss_controller
from controllers.analysis import (
    band_power,
    closed_loop,
    closed_loop_matrix,
    harmonic_analysis,
    loop_shapes,
    loop_to_control,
    modulus_margin,
    noise_gain,
    robust_stability,
    stability_margins,
)

from .cases import CS1_MM, CS2, CS2_DC
from .independent_margins import loop_response

control = pytest.importorskip("control")

N = 200
CS1_3H = InternalModel(period=N, harmonics=(1, 2, 3), dc=True, realization="modal")


@pytest.fixture(scope="module")
def cs1():
    return nmss_controller(CS1_MM, CS1_3H)


def _not_harmonic(freq_hz, dt, period=N, tol=1e-3):
    """Grid points away from the internal model's frequencies (there L is infinite)."""
    k = freq_hz * dt * period
    return np.abs(k - np.round(k)) > tol


def test_shapes_agree_with_python_controls_loop(cs1):
    f = np.geomspace(0.01, 50, 400)
    sh = loop_shapes(CS1_MM, cs1, f)
    keep = _not_harmonic(f, CS1_MM.dt)
    # L from python-control's state space of the loop, a second route.
    Lc = loop_to_control(CS1_MM, cs1)(np.exp(2j * np.pi * f[keep] * CS1_MM.dt))
    np.testing.assert_allclose(sh.L[keep], Lc, rtol=1e-8)
    # And from the independent numpy evaluation of the margins' tests.
    np.testing.assert_allclose(
        sh.L[keep], loop_response(CS1_MM, cs1)(2 * np.pi * f[keep] * CS1_MM.dt), rtol=1e-8
    )
    # The closed-loop responses against L, G and C: S (1 + L) = 1, T = L S, PS = G S, CS = C S.
    S = sh.S[keep]
    np.testing.assert_allclose(S * (1 + sh.L[keep]), 1.0, atol=1e-8)
    np.testing.assert_allclose(sh.T[keep], sh.L[keep] * S, rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(sh.PS[keep], sh.G[keep] * S, rtol=1e-7, atol=1e-15)
    np.testing.assert_allclose(sh.CS[keep], sh.C[keep] * S, rtol=1e-7, atol=1e-12)


def test_s_vanishes_at_the_internal_models_frequencies(cs1):
    f = np.array([0.5, 1.0, 1.5])
    sh = loop_shapes(CS1_MM, cs1, f)
    assert np.all(np.abs(sh.S) < 1e-9)
    np.testing.assert_allclose(sh.T, 1.0, atol=1e-9)


def test_a_state_space_plant_gives_the_plants_shapes(cs1):
    f = np.geomspace(0.05, 50, 50)
    a = loop_shapes(CS1_MM, cs1, f)
    b = loop_shapes(CS1_MM.canonical_matrices(), cs1, f)
    np.testing.assert_allclose(b.S, a.S, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(b.G, a.G, rtol=1e-10)


def test_frequencies_beyond_nyquist_are_refused(cs1):
    with pytest.raises(ValueError, match=r"\[0, 50\] Hz"):
        loop_shapes(CS1_MM, cs1, np.array([1.0, 60.0]))


def test_modulus_margin_is_the_sensitivity_peaks_inverse(cs1):
    f = np.linspace(0.001, 50, 20001)
    mm, at = modulus_margin(loop_shapes(CS1_MM, cs1, f))
    m = stability_margins(CS1_MM, cs1)
    # stability_margins refines the peak between grid points: the grid's is at most it.
    assert mm >= 10 ** (-m.sensitivity_peak_db / 20) - 1e-12
    assert mm == pytest.approx(10 ** (-m.sensitivity_peak_db / 20), rel=1e-3)
    assert at == pytest.approx(m.sensitivity_peak_hz, abs=2 * (f[1] - f[0]))
    # min |1 + L| directly, from the independent L.
    L = loop_response(CS1_MM, cs1)(2 * np.pi * f * CS1_MM.dt)
    assert mm == pytest.approx(np.nanmin(np.abs(1 + L[np.isfinite(L)])), rel=1e-9)


def _impulse_energy(plant, controller, steps):
    """sum y(k)^2 of the true output after a unit noise impulse at k = 0, from the
    controller's compiled step and the plant's difference equation (not its state space)."""
    sim = PlantSimulator(plant)
    controller.reset()
    total = 0.0
    for k in range(steps):
        y = sim.output
        controller.step(y + (1.0 if k == 0 else 0.0), 0.0)
        sim.advance(controller.internals.applied)
        total += y * y
    return total


@pytest.mark.parametrize(
    ("plant", "build"),
    [
        (CS2, lambda: nmss_controller(CS2, CS2_DC)),
        (CS1_MM, lambda: nmss_controller(CS1_MM, CS1_3H)),
    ],
    ids=["cs2", "cs1-3h"],
)
def test_noise_gain_is_the_impulse_responses_energy_and_parsevals_integral(plant, build):
    c = build()
    g = noise_gain(plant, c)
    assert g**2 == pytest.approx(_impulse_energy(plant, c, 3000), rel=1e-8)
    assert g**2 == pytest.approx(band_power(plant, c, 0.0, math.pi, points=40001), rel=1e-6)


def test_noise_gain_of_an_unstable_loop_is_refused():
    c = nmss_controller(
        CS1_MM, InternalModel(period=200, harmonics=(1,)), variant="paper", allow_unstable=True
    )
    with pytest.raises(ValueError, match="not stable"):
        noise_gain(CS1_MM, c)


def test_bands_partition_the_noise_power():
    c = nmss_controller(CS2, CS2_DC)
    whole = band_power(CS2, c, 0.0, math.pi, points=20001)
    parts = sum(band_power(CS2, c, lo, hi, points=4001) for lo, hi in ((0, 1.0), (1.0, math.pi)))
    assert parts == pytest.approx(whole, rel=1e-6)


@pytest.fixture(scope="module")
def slow():
    """Case study 1 with its observer's measurement weighted up: narrow notches, slow
    learning (the notch poles near the unit circle)."""
    from controllers import Weights

    return nmss_controller(CS1_MM, CS1_3H, weights=Weights(observer_input_weight=1e4))


def test_notch_width_is_where_s_reaches_minus_20_db(slow):
    found = harmonic_analysis(CS1_MM, slow, N, (1, 2, 3))
    L = loop_response(CS1_MM, slow)
    for ha in found:
        assert ha.notch_exact and ha.notch_db is None
        assert ha.notch_width is not None, ha
        for sign, d in zip((-1, 1), ha.notch_width_range, strict=True):
            if d is None:  # |S| stays below -20 dB on that side to a 50 % period error
                w = 2 * np.pi * ha.h / N / (1 + sign * np.geomspace(1e-6, 0.5, 2000))
                assert np.all(np.abs(1 / (1 + L(w))) < 0.1)
                continue
            w = 2 * np.pi * ha.h / N / (1 + d)
            assert abs(1 / (1 + L(w)[0])) == pytest.approx(0.1, rel=1e-6)
            # Nearer the harmonic, |S| is below -20 dB.
            w_in = 2 * np.pi * ha.h / N / (1 + 0.5 * d)
            assert abs(1 / (1 + L(w_in)[0])) < 0.1
        assert ha.notch_width == min(abs(d) for d in ha.notch_width_range if d is not None)


def test_notch_depth_off_the_internal_models_frequency(cs1):
    """A cycle 1 % longer than the internal model's: the notch is not exact, its depth is
    |S| at the cycle's harmonic."""
    (ha,) = harmonic_analysis(CS1_MM, cs1, 202.0, (1,))
    assert not ha.notch_exact
    L = loop_response(CS1_MM, cs1)(np.array([2 * np.pi / 202]))[0]
    assert ha.notch_db == pytest.approx(20 * np.log10(abs(1 / (1 + L))), abs=1e-9)


def _fourier_ratios(plant, controller, r, cycles):
    """|E_{c+1}(h)| / |E_c(h)| of the error, e = y - r, of the controller's own compiled step
    around the plant's difference equation, from rest, h = 1 and 3."""
    sim = PlantSimulator(plant)
    controller.reset()
    e = []
    for k in range(cycles * N):
        y = sim.output
        controller.step(y, r[k % N])
        sim.advance(controller.internals.applied)
        e.append(y - r[k % N])
    E = np.array(e).reshape(cycles, N)
    k = np.arange(N)
    out = {}
    for h in (1, 3):
        F = np.abs(E @ np.exp(-2j * np.pi * h * k / N))
        out[h] = F[1:] / F[:-1]
    return out


def test_learning_factor_is_the_fourier_coefficients_decay(slow):
    """The slow loop: the ratio of the harmonic's Fourier coefficient in successive cycles
    settles at |p|^N of the dominant pole harmonic_analysis finds."""
    c = slow
    r = np.sin(2 * np.pi * np.arange(N) / N) + 0.3 * np.sign(np.sin(2 * np.pi * np.arange(N) / N))
    ratios = _fourier_ratios(CS1_MM, c, r, 12)
    found = harmonic_analysis(CS1_MM, c, N, (1, 3), excitation=r)
    for ha in found:
        settled = ratios[ha.h][6:10]
        assert np.ptp(settled) < 0.02 * settled.mean(), (ha.h, settled)  # it has settled
        assert ha.learning_factor == pytest.approx(settled.mean(), rel=0.02), ha
        # The dominant pole is one of the loop's.
        A = closed_loop_matrix(CS1_MM, c)
        assert np.linalg.svd(A - ha.pole * np.eye(A.shape[0]), compute_uv=False)[-1] < 1e-9
    assert all(ha.basis == "excitation" for ha in found)


def test_without_a_reference_the_harmonic_alone_drives_the_loop(slow):
    for ha in harmonic_analysis(CS1_MM, slow, N, (1, 3)):
        assert ha.basis == "harmonic"
        r = np.cos(2 * np.pi * ha.h * np.arange(N) / N)
        settled = _fourier_ratios(CS1_MM, slow, r, 12)[ha.h][6:10]
        assert ha.learning_factor == pytest.approx(settled.mean(), rel=0.02), (ha, settled)


def test_a_period_of_no_whole_samples_takes_the_notchs_own_pole(slow):
    for ha in harmonic_analysis(CS1_MM, slow, 200.5, (1, 3)):
        assert ha.basis == "own pole" and ha.pole == ha.own_pole
        # The pole nearest e^{j h w0} among the closed loop's eigenvalues (LAPACK's, apart
        # from the analysis's inverse iteration), and its decay over 200.5 samples.
        poles = np.linalg.eigvals(closed_loop_matrix(CS1_MM, slow))
        target = np.exp(2j * np.pi * ha.h / 200.5)
        nearest = poles[np.argmin(np.abs(poles - target))]
        assert abs(ha.own_pole - nearest) < 1e-9
        assert ha.learning_factor == pytest.approx(abs(nearest) ** 200.5, rel=1e-6)


def test_an_unstable_loops_error_grows_per_cycle():
    c = nmss_controller(
        CS1_MM, InternalModel(period=N, harmonics=(1,)), variant="paper", allow_unstable=True
    )
    (ha,) = harmonic_analysis(CS1_MM, c, N, (1,))
    radius = np.max(np.abs(np.linalg.eigvals(closed_loop_matrix(CS1_MM, c))))
    assert radius > 1
    assert ha.learning_factor == pytest.approx(radius**N, rel=1e-6)


def test_harmonic_analysis_refuses_a_period_too_short(cs1):
    with pytest.raises(ValueError, match="twice the highest harmonic"):
        harmonic_analysis(CS1_MM, cs1, 5.0, (3,))


def test_robust_stability_of_a_uniform_gain_error_is_its_closed_form(cs1):
    """G' = (1 + eps) G: Delta = eps at every frequency, so the margin is
    1 / (eps max |T|) and the uniform tolerance 1 / max |T|."""
    eps = 0.05
    other = DiscretePlant(a=CS1_MM.a, b=tuple((1 + eps) * b for b in CS1_MM.b), dt=CS1_MM.dt)
    f = np.geomspace(0.01, 50, 3000)
    sh = loop_shapes(CS1_MM, cs1, f)
    rs = robust_stability(sh, loop_shapes(other, cs1, f).G)
    # max |T|, T = L / (1 + L), from a second computation of L (independent_margins.py)
    with np.errstate(all="ignore"):
        L = loop_response(CS1_MM, cs1)(2 * np.pi * f * CS1_MM.dt)
    t_max = np.max(np.abs(np.where(np.isfinite(L), L / (1 + L), 1.0)))
    assert rs.max_relative_error == pytest.approx(eps, rel=1e-9)
    assert rs.uniform_tolerance == pytest.approx(1 / t_max, rel=1e-12)
    assert rs.margin == pytest.approx(1 / (eps * t_max), rel=1e-9)


def test_closed_loop_matrix_is_the_closed_loops(cs1):
    np.testing.assert_array_equal(closed_loop(CS1_MM, cs1).A, closed_loop_matrix(CS1_MM, cs1))
