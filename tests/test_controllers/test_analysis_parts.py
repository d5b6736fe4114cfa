"""Pieces of controllers.analysis against closed forms: the closed loop's responses from the
controller's and the plant's parts, the bisection of brackets, the small-gain figures of a
synthetic loop, and the JSON forms of the results."""

import json
import math
import warnings

import numpy as np
import pytest

from controllers import nmss_controller
from controllers.analysis import (
    HarmonicAnalysis,
    LoopShapes,
    RobustStability,
    closed_loop,
    multiplicative_error,
    robust_stability,
)
from controllers.analysis.loop import _parts_agree, _responses_from_parts
from controllers.analysis.margins import _bisect
from controllers.large_loop import LargeController

from .cases import CS1_MM, CS2, CS2_DC


def test_responses_from_the_parts_are_the_closed_loops():
    # The O(n) path (C(z) from LargeController, G from the plant) against the resolvent of
    # the closed loop, on a small controller where both apply: S, T, PS and CS agree.
    c = nmss_controller(CS2, CS2_DC)
    loop = closed_loop(CS2, c)
    fast = LargeController(c)
    w = np.linspace(0.013, 3.1, 57)
    got = _responses_from_parts(fast, CS2, w)
    want = loop.resolvent_responses(w)
    for key in ("S", "T", "PS", "CS"):
        np.testing.assert_allclose(got[key], want[key], rtol=1e-8, atol=1e-10)
    assert _parts_agree(loop, fast, CS2)
    assert not _parts_agree(loop, fast, CS1_MM)  # the parts of another plant disagree


def test_responses_from_the_parts_at_the_plants_pole_are_the_limits():
    # Where G(z) is infinite (CS1's integrator at z = 1) and C finite: S = 0, T = 1,
    # PS = -1 / C (the limit of G S as G grows), CS = 0; where both are: PS = CS = 0.
    w = np.array([0.0, 0.4])
    with np.errstate(divide="ignore", invalid="ignore"):
        G = CS1_MM.frequency_response(w)
    assert not np.isfinite(G[0])
    r = _responses_from_parts(lambda z: np.array([2.0 - 1j, 3.0]), CS1_MM, w)
    assert r["S"][0] == 0 and r["T"][0] == 1 and r["CS"][0] == 0
    assert r["PS"][0] == pytest.approx(-1.0 / (2.0 - 1j), rel=1e-15)
    L = -3.0 * G[1]
    assert r["PS"][1] == pytest.approx(G[1] / (1 + L), rel=1e-13)
    both = _responses_from_parts(lambda z: np.array([np.inf, 3.0], dtype=complex), CS1_MM, w)
    assert both["PS"][0] == 0 and both["CS"][0] == 0 and both["S"][0] == 0
    assert both["T"][0] == 1
    # Where C(z) is infinite and G finite: S = PS = 0, T = 1, CS = -1 / G.
    G2 = CS2.frequency_response(w)
    at_c = _responses_from_parts(lambda z: np.array([np.inf, 3.0], dtype=complex), CS2, w)
    assert at_c["S"][0] == 0 and at_c["PS"][0] == 0 and at_c["T"][0] == 1
    assert at_c["CS"][0] == pytest.approx(-1.0 / G2[0], rel=1e-15)
    zero = _responses_from_parts(lambda z: np.zeros(z.size, dtype=complex), CS1_MM, w[1:])
    assert zero["T"][0] == 0 and zero["S"][0] == 1  # no controller: L = 0


def test_bisect_finds_every_bracketed_root_to_its_tolerance():
    brackets = [(1.0, 2.0), (4.0, 5.0), (7.5, 8.0)]
    roots = _bisect(np.cos, brackets)
    want = np.array([0.5, 1.5, 2.5]) * math.pi
    assert np.all(np.abs(roots - want) <= 1e-13 + 8 * np.finfo(float).eps * want)
    assert _bisect(np.cos, []).size == 0
    coarse = _bisect(np.cos, brackets, xtol=1e-3)
    assert np.all(np.abs(coarse - want) <= 1e-3 + 1e-12)
    assert np.any(np.abs(coarse - want) > 1e-9)  # it stops at its tolerance


def _shapes(f, G, T):
    n = len(f)
    return LoopShapes(f, G, np.zeros(n), np.zeros(n), 1 - T, T, np.zeros(n), np.zeros(n))


def test_robust_stability_of_a_synthetic_loop_is_its_definition():
    # G = 1 everywhere, |T| peaking at the third frequency, the error largest at the last:
    # margin = 1 / max |Delta T|, the figures where each maximum is.
    f = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    G = np.ones(5, dtype=complex)
    T = np.array([0.5, 0.9, 1.6, 0.4, 0.1], dtype=complex)
    delta = np.array([0.1, 0.3, 0.2, 0.1, 0.9])
    rs = robust_stability(_shapes(f, G, T), G * (1 + delta))
    np.testing.assert_allclose(multiplicative_error(G, G * (1 + delta)), delta, rtol=1e-15)
    dT = np.abs(delta * T)
    assert rs.margin == pytest.approx(1 / dT.max(), rel=1e-12)
    assert rs.margin_hz == f[np.argmax(dT)] == 3.0
    assert rs.max_relative_error == pytest.approx(0.9) and rs.max_relative_error_hz == 5.0
    assert rs.uniform_tolerance == pytest.approx(1 / 1.6) and rs.peak_t_hz == 3.0
    assert json.loads(json.dumps(rs.as_dict())) == {
        "margin": rs.margin,
        "margin_hz": 3.0,
        "max_relative_error": rs.max_relative_error,
        "max_relative_error_hz": 5.0,
        "uniform_tolerance": rs.uniform_tolerance,
        "peak_t_hz": 3.0,
    }


def test_robust_stability_against_the_nominal_plant_itself_is_unbounded():
    f = np.array([1.0, 2.0])
    G = np.array([1.0 + 1j, 0.5])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no division by zero on the way
        rs = robust_stability(_shapes(f, G, np.array([0.5, 1.2])), G.copy())
    assert rs.margin == math.inf and rs.max_relative_error == 0.0


def test_harmonic_analysis_as_dict_is_json_with_poles_as_pairs():
    ha = HarmonicAnalysis(
        h=2,
        frequency_hz=1.0,
        notch_db=None,
        notch_exact=True,
        notch_width=0.01,
        notch_width_range=(-0.01, None),
        learning_factor=0.25,
        pole=0.5 + 0.25j,
        own_pole=0.75 - 0.5j,
        own_factor=0.125,
        basis="harmonic",
    )
    d = json.loads(json.dumps(ha.as_dict(), allow_nan=False))
    assert d == {
        "h": 2,
        "frequency_hz": 1.0,
        "notch_db": None,
        "notch_exact": True,
        "notch_width": 0.01,
        "notch_width_range": [-0.01, None],
        "learning_factor": 0.25,
        "pole": [0.5, 0.25],
        "own_pole": [0.75, -0.5],
        "own_factor": 0.125,
        "basis": "harmonic",
    }
    assert ha.pole == 0.5 + 0.25j  # the result itself unchanged
    assert isinstance(RobustStability(1.0, 2.0, 3.0, 4.0, 5.0, 6.0).as_dict(), dict)


def test_the_refined_eigenpair_has_both_eigenvectors():
    # A non-normal matrix of known eigenvalues, V diag(lambda) V^-1: from an estimate 1e-9
    # off, the eigenvalue to rounding, unit right and left eigenvectors (A v = p v,
    # u^H A = p u^H); from the exact eigenvalue of a triangular matrix (M exactly singular)
    # the same.
    from controllers.analysis.harmonics import _refined

    rng = np.random.default_rng(3)
    lam = np.array([0.9, -0.5, 0.3 + 0.4j, 0.3 - 0.4j, 0.1, -0.8j, 0.8j, 0.6])
    V = rng.normal(size=(8, 8)) + 1j * rng.normal(size=(8, 8))
    A = V @ np.diag(lam) @ np.linalg.inv(V)
    scale = np.linalg.norm(A)
    for true in lam[:4]:
        p, v, u = _refined(A, true + 1e-9)
        assert abs(p - true) < 1e-12
        assert np.linalg.norm(v) == pytest.approx(1.0) and np.linalg.norm(u) == pytest.approx(1.0)
        assert np.linalg.norm(A @ v - p * v) < 1e-11 * scale
        assert np.linalg.norm(np.conj(u) @ A - p * np.conj(u)) < 1e-11 * scale
    T = np.array([[0.5, 1.0, 2.0], [0.0, 0.9, -1.0], [0.0, 0.0, -0.3]])
    p, v, u = _refined(T, 0.9)
    assert abs(p - 0.9) < 1e-12
    assert (
        np.linalg.norm(T @ v - p * v) < 1e-10
        and np.linalg.norm(np.conj(u) @ T - p * np.conj(u)) < 1e-10
    )


def test_band_powers_of_several_bands_are_each_bands_own():
    # One closed loop for several bands: each the band_power of that band alone, at the same
    # number of points; the default is 513 points; an empty or reversed band is refused.
    from controllers.analysis import band_power, band_powers

    c = nmss_controller(CS2, CS2_DC)
    bands = [(0.0, 0.4), (0.4, 1.3), (1.3, math.pi)]
    got = band_powers(CS2, c, bands, points=101)
    want = [band_power(CS2, c, lo, hi, points=101) for lo, hi in bands]
    np.testing.assert_allclose(got, want, rtol=1e-14)
    assert band_power(CS2, c, 0.4, 1.3) == band_powers(CS2, c, [(0.4, 1.3)], points=513)[0]
    assert band_power(CS2, c, 0.4, 1.3, points=41) != band_power(CS2, c, 0.4, 1.3)
    assert band_powers(CS2, c, []) == []
    assert band_powers(CS2, c, [(0.4, 1.3)]) == [band_power(CS2, c, 0.4, 1.3)]
    for lo, hi in ((1.0, 1.0), (1.0, 0.5), (-0.1, 1.0), (0.0, 3.2)):
        with pytest.raises(ValueError, match=r"^the band must satisfy 0 <= lo < hi <= pi; got lo"):
            band_powers(CS2, c, [(lo, hi)])


def test_a_closed_loop_evaluated_from_its_parts_gives_the_resolvents_responses():
    import dataclasses

    c = nmss_controller(CS2, CS2_DC)
    loop = closed_loop(CS2, c)
    fast = dataclasses.replace(loop, fast=(LargeController(c), CS2))
    w = np.linspace(0.02, 3.0, 31)
    got, want = fast.responses(w), loop.responses(w)
    for key in ("S", "T", "PS", "CS"):
        np.testing.assert_allclose(got[key], want[key], rtol=1e-8, atol=1e-10)


def test_a_large_controllers_closed_loop_is_evaluated_from_its_parts():
    # The plug-in RC of period 40 has 85 states (above the 64 of a large controller): its
    # closed loop takes the O(n) path, which gives the resolvent's responses, and its
    # C(z) is that of its state space.
    from controllers import DiscretePlant, PIDController, PlugInRepetitiveController
    from controllers.analysis import controller_response

    axis = DiscretePlant(a=[-1.0], b=[0.001], dt=0.01)
    c = PlugInRepetitiveController(
        PIDController(kp=200.0, ki=400.0, dt=0.01), period=40, gain=100.0, lead=1
    )
    assert c.state_size > 64
    loop = closed_loop(axis, c)
    assert loop.fast is not None
    w = np.linspace(0.011, 3.1, 23) + 0.5 * math.pi / 40  # off the memory's poles
    got, want = loop.responses(w), loop.resolvent_responses(w)
    for key in ("S", "T", "PS", "CS"):
        np.testing.assert_allclose(got[key], want[key], rtol=1e-7, atol=1e-10)
    A, B, C, D = c.state_space()
    z = np.exp(1j * w)
    direct = [complex((C @ np.linalg.solve(zi * np.eye(A.shape[0]) - A, B) + D)[0, 0]) for zi in z]
    np.testing.assert_allclose(controller_response(c, w), direct, rtol=1e-8)


def test_segments_split_the_band_at_the_poles_on_the_unit_circle():
    from controllers.analysis.margins import _segments

    poles = np.array([np.exp(0.5j), np.exp(-0.5j), 1.0, 0.5, np.exp(2.0j) * (1 - 1e-9)])
    segments = _segments(poles, 256)
    assert len(segments) == 3  # (0, 0.5), (0.5, 2.0), (2.0, pi)
    for (lo, hi), th in zip(((0.0, 0.5), (0.5, 2.0), (2.0, math.pi)), segments, strict=True):
        assert np.all((th > lo) & (th < hi)) and th.size >= 32
        assert th.min() - lo < 1e-6 and hi - th.max() < 1e-6  # clustered towards the ends
    far = _segments(np.array([0.5, 0.9 * np.exp(1j)]), 256)
    assert len(far) == 1 and far[0].min() > 0 and far[0].max() < math.pi


def _holds(th, points, tol=1e-12):
    """Whether the grid ``th`` holds each of ``points`` (to ``tol``)."""
    return bool(np.all(np.min(np.abs(th[:, None] - np.asarray(points)[None, :]), axis=0) < tol))


def test_segments_hold_their_share_of_the_points_evenly_spaced_and_clustered_at_the_ends():
    """The rule of _segments: a segment of width w holds max(32, round(points w / pi))
    evenly spaced points inside it, and points towards each end down to 1e-7 w from it,
    never the end itself."""
    from controllers.analysis.margins import _segments

    for points, n in ((1000, 1000), (10, 32)):  # no pole on the circle: (0, pi) whole
        (th,) = _segments(np.array([0.5]), points)
        even = np.arange(1, n + 1) * math.pi / (n + 1)
        assert _holds(th, even), points
        assert th.min() == pytest.approx(1e-7 * math.pi, rel=1e-9)
        assert math.pi - th.max() == pytest.approx(1e-7 * math.pi, rel=1e-6)
    lo, hi = 1.0, 2.5  # the poles at +-1 rad and 2.5 rad on the circle
    poles = np.exp(1j * np.array([1.0, -1.0, 2.5]))
    first, middle, last = _segments(poles, 600)
    n = round(600 * (hi - lo) / math.pi)
    assert _holds(middle, lo + (hi - lo) * np.arange(1, n + 1) / (n + 1))
    assert middle.min() == pytest.approx(lo + 1e-7 * (hi - lo), rel=1e-12)
    assert hi - middle.max() == pytest.approx(1e-7 * (hi - lo), rel=1e-6)
    assert first.max() < 1.0 < middle.min() and middle.max() < 2.5 < last.min()


def test_segments_cluster_around_a_pole_near_the_circle_and_not_one_farther():
    """A pole within 0.1 of the unit circle (not on it) adds points at its angle -+ 1e-7 ..
    0.05 rad, whatever the sign of its angle; one 0.1 or more away adds none, and a pole
    within 1e-6 of the circle is on it (a cut); two poles on the circle closer than 1e-6
    (a repeated pole, computed apart) leave no segment between them."""
    from controllers.analysis.margins import _segments

    (plain,) = _segments(np.array([0.0]), 256)
    for pole in (0.95 * np.exp(1.2j), 0.95 * np.exp(-1.2j), (1 - 2e-6) * np.exp(1.2j)):
        (th,) = _segments(np.array([pole]), 256)
        around = 1.2 + np.concatenate((-np.geomspace(1e-7, 0.05, 24), np.geomspace(1e-7, 0.05, 24)))
        assert _holds(th, around) and _holds(th, plain), pole
        assert th.size == plain.size + around.size, pole
    (far,) = _segments(np.array([0.89 * np.exp(1.2j), 1.11 * np.exp(2.0j)]), 256)
    np.testing.assert_array_equal(far, plain)
    on = _segments(np.array([(1 - 5e-7) * np.exp(1.2j), (1 + 5e-7) * np.exp(-2.0j)]), 256)
    assert len(on) == 3
    assert on[0].max() < 1.2 < on[1].min() and on[1].max() < 2.0 < on[2].min()
    repeated = _segments(np.exp(1j * np.array([1.2, 1.2 + 1e-7])), 256)
    assert len(repeated) == 2 and repeated[0].max() < 1.2 and repeated[1].min() > 1.2 + 1e-7
    # a pole at z = -1 (the Nyquist frequency) and at z = 1 are the band's own ends
    ends = _segments(np.array([1.0, -1.0]), 256)
    np.testing.assert_array_equal(ends[0], plain)


@pytest.mark.parametrize(("lo", "hi"), [(1.0, 2.0), (1.0, 1.01)])
def test_segments_drop_points_within_a_billionth_of_their_width_of_an_end(lo, hi):
    """A point that a pole near the circle puts within 1e-9 of the segment's width of its
    end (a pole on the circle, where L is infinite) is dropped; one 1e-8 of the width away
    is kept."""
    from controllers.analysis.margins import _segments

    width = hi - lo
    for gap, kept in ((1e-3 * 1e-9 * width, False), (10 * 1e-9 * width, True)):
        near = 0.95 * np.exp(1j * np.array([lo + 1e-7 + gap, hi - 1e-7 - gap]))
        poles = np.concatenate((np.exp(1j * np.array([lo, hi])), near))
        (_, middle, _) = _segments(poles, 256)
        assert np.all((middle > lo) & (middle < hi))
        close = np.abs(middle - lo) < 2 * gap, np.abs(middle - hi) < 2 * gap
        assert bool(close[0].any()) is kept and bool(close[1].any()) is kept, (gap, kept)


def test_a_state_space_plant_must_be_siso_with_a_square_a():
    from controllers.analysis import plant_response

    A, B, C = [[0.5, 0.1], [0.0, 0.2]], [[1.0], [0.0]], [[1.0, 1.0]]
    w = np.array([0.0, 1.0])
    z = np.exp(1j * w)
    want = [complex((np.array(C) @ np.linalg.solve(zi * np.eye(2) - A, B))[0, 0]) for zi in z]
    np.testing.assert_allclose(plant_response((A, B, C), w), want, rtol=1e-12)
    for bad in (
        ([[0.5, 0.1, 0.0], [0.0, 0.2, 0.0]], B, C),  # A not square
        (A, [[1.0, 0.0], [0.0, 1.0]], C),  # two inputs
        (A, B, [[1.0, 1.0], [0.0, 1.0]]),  # two outputs
    ):
        with pytest.raises(ValueError, match=r"^plant \(A, B, C\) must be SISO with A square"):
            plant_response(bad, w)
    with pytest.raises(TypeError, match=r"^plant must be a DiscretePlant or a state space"):
        plant_response(("A", "B", "C"), w)
    # An integrator, evaluated exactly at its pole z = 1 among other frequencies: infinite
    # there, 1 / (z - 1) elsewhere.
    w = np.array([1.0, 0.0, 2.0])
    with np.errstate(invalid="ignore"):  # inf times C
        got = plant_response(([[1.0]], [[1.0]], [[1.0]]), w)
    assert np.isinf(got[1])
    np.testing.assert_allclose(got[[0, 2]], 1 / (np.exp(1j * w[[0, 2]]) - 1), rtol=1e-12)
