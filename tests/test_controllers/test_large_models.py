"""Large internal models: the doubling Riccati solver, the PBH eigenvector test, the
block-diagonal numerator, the large loop's frequency response and closed loop, the
eigenpair refinement of the harmonic analysis, and the size limit.

Each against an independent expectation: scipy's QZ solver and the equation's residual, the
SVD rank test on every mode, the separation principle's poles, a direct solve of the
controller's resolvent, and the limit's own constants.
"""

import math

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from controllers import (
    DesignError,
    DiscretePlant,
    InternalModel,
    ModelError,
    design_nmss,
    lqr_gain,
    nmss_controller,
    observer_gain,
)
from controllers.large_loop import LargeLoopResponse
from controllers.riccati import (
    DOUBLING_THRESHOLD,
    MAX_HARMONICS,
    MAX_MODEL_ORDER,
    MAX_ORDER,
    solve_dare_doubling,
    suspect_modes,
)
from controllers.threads import single_threaded

from .independent_margins import independent_margins, loop_response
from .test_margins import assert_margins_agree

# Case study 1's printed model, b in m per volt.
CS1 = DiscretePlant(
    a=[-1.5314, 0.9717, -0.3821, -0.0056, -0.0557, 0.0036, -0.0005],
    b=[x * 1e-3 for x in (0.5174, -0.0108, 0.2863, 0.1053, -0.0816, 0.0081, -0.0006)],
    dt=0.01,
)


def modal(harmonics: int, period: int = 1000) -> InternalModel:
    return InternalModel(
        period=period, harmonics=tuple(range(1, harmonics + 1)), realization="modal"
    )


def rotations(omegas) -> np.ndarray:
    """Block-diagonal 2x2 rotations by each angle (modes on the unit circle)."""
    A = np.zeros((2 * len(omegas), 2 * len(omegas)))
    for i, w in enumerate(omegas):
        A[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = [
            [math.cos(w), -math.sin(w)],
            [math.sin(w), math.cos(w)],
        ]
    return A


def riccati_residual(A, B, Q, R, X) -> float:
    """Relative residual of X = A'XA - A'XB (R + B'XB)^-1 B'XA + Q."""
    F = A.T @ X @ B
    res = A.T @ X @ A - F @ np.linalg.solve(R + B.T @ X @ B, F.T) + Q - X
    return float(np.linalg.norm(res) / np.linalg.norm(X))


@single_threaded
def svd_unstabilizable(A, B) -> list[complex]:
    """The modes |lambda| >= 1 failing the PBH rank test by one SVD each (the small path)."""
    n = A.shape[0]
    scale = max(1.0, np.max(np.abs(A)), np.max(np.abs(B)))
    bad = []
    for lam in np.linalg.eigvals(A):
        if abs(lam) >= 1.0 - 1e-9:
            s = np.linalg.svd(np.hstack((A - lam * np.eye(n), B)), compute_uv=False)
            if s[n - 1] < 1e-9 * scale:
                bad.append(lam)
    return bad


def test_doubling_matches_scipy_on_the_observer_of_70_harmonics():
    # The observer's dual pair (A_d', (b1 C_d)') of 141 states, the paper's Q = I, R = 0.1.
    A_d, C_d = modal(70).matrices()
    A, B = A_d.T, (CS1.b[0] * C_d).T
    n = A.shape[0]
    Q, R = np.eye(n), 0.1 * np.eye(1)
    X, K, poles = solve_dare_doubling(A, B, Q, R)
    P = solve_discrete_are(A, B, Q, R)
    assert np.linalg.norm(X - P) <= 1e-9 * np.linalg.norm(P)
    assert riccati_residual(A, B, Q, R, X) < 1e-12
    K_scipy = np.linalg.solve(B.T @ P @ B + R, B.T @ P @ A)
    assert np.linalg.norm(K - K_scipy) <= 1e-8 * np.linalg.norm(K_scipy)
    assert np.max(np.abs(poles)) < 1.0
    np.testing.assert_allclose(
        np.sort_complex(poles), np.sort_complex(np.linalg.eigvals(A - B @ K)), atol=1e-10
    )


def test_doubling_matches_scipy_on_a_random_unstable_pair():
    # Two inputs, a dense A with eigenvalues outside the unit circle, a full Q.
    rng = np.random.default_rng(7)
    n = 60
    A = rng.normal(size=(n, n)) / math.sqrt(n) * 1.2
    assert np.max(np.abs(np.linalg.eigvals(A))) > 1.0
    B = rng.normal(size=(n, 2))
    M = rng.normal(size=(n, n))
    Q = M @ M.T / n
    R = np.array([[1.0, 0.2], [0.2, 0.5]])
    X, _, poles = solve_dare_doubling(A, B, Q, R)
    P = solve_discrete_are(A, B, Q, R)
    assert np.linalg.norm(X - P) <= 1e-9 * np.linalg.norm(P)
    assert riccati_residual(A, B, Q, R, X) < 1e-10
    assert np.max(np.abs(poles)) < 1.0


def test_doubling_refuses_an_unstabilizable_pair():
    # The mode at z = 2 is not reached by the input: no stabilizing solution exists.
    A = np.diag([2.0, 0.5])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(DesignError, match="doubling") as info:
        solve_dare_doubling(A, B, np.eye(2), np.eye(1), what="the test pair")
    assert "the test pair" in str(info.value)


def test_lqr_gain_above_the_threshold_agrees_with_scipy():
    A_d, C_d = modal(80).matrices()  # 161 states, above the threshold
    assert A_d.shape[0] > DOUBLING_THRESHOLD
    L, poles = observer_gain(A_d, CS1.b[0] * C_d, Q=1.0, R=0.1)
    A, B = A_d.T, (CS1.b[0] * C_d).T
    P = solve_discrete_are(A, B, np.eye(A.shape[0]), 0.1 * np.eye(1))
    K = np.linalg.solve(B.T @ P @ B + 0.1, B.T @ P @ A)
    assert np.linalg.norm(L - K.T) <= 1e-8 * np.linalg.norm(K)
    assert np.max(np.abs(poles)) < 1.0


def test_suspect_modes_find_an_unreachable_mode_as_the_svd_test_does():
    omegas = [2 * math.pi * h / 400 for h in range(1, 71)]
    A = rotations(omegas)
    B = np.ones((A.shape[0], 1))
    B[20:22] = 0.0  # the 11th rotation is not reached
    bad = svd_unstabilizable(A, B)
    assert len(bad) == 2  # its conjugate pair, by the SVD test
    found = suspect_modes(A, B)
    for lam in bad:
        assert np.min(np.abs(found - lam)) < 1e-9
    with pytest.raises(DesignError, match="the rotations is not stabilizable") as info:
        lqr_gain(A, B, 1.0, 1.0, what="the rotations")
    assert any(f"z = {complex(np.round(lam, 6))}" in str(info.value) for lam in bad)


def test_a_repeated_mode_with_one_input_is_found_unstabilizable():
    # The same rotation twice: two independent left eigenvectors of one eigenvalue, so some
    # combination of them annihilates any single input, though each one alone may not.
    omegas = [2 * math.pi * h / 400 for h in range(1, 70)]
    omegas.append(omegas[5])
    A = rotations(omegas)
    B = np.ones((A.shape[0], 1))
    assert A.shape[0] > DOUBLING_THRESHOLD
    assert svd_unstabilizable(A, B)  # the SVD test's verdict
    assert np.min(np.abs(suspect_modes(A, B) - np.exp(1j * omegas[5]))) < 1e-9
    with pytest.raises(DesignError, match="not stabilizable"):
        lqr_gain(A, B, 1.0, 1.0)


def test_a_reachable_large_model_has_no_suspect_mode():
    A_d, C_d = modal(70).matrices()
    assert A_d.shape[0] > DOUBLING_THRESHOLD
    assert svd_unstabilizable(A_d.T, C_d.T) == []
    assert suspect_modes(A_d.T, C_d.T).size == 0


def test_large_exact_design_has_the_poles_of_the_separate_designs():
    # 100 harmonics (observer order 201, above the threshold): the doubling solver, the PBH
    # eigenvector test and the block-diagonal M. The exact variant's loop has exactly
    # eig(A_m - B_m K) and eig(A_d - b1 K_ob C_d) as poles.
    c = nmss_controller(CS1, modal(100))
    d = c.design
    assert c.analysis.stable
    expected = np.concatenate(
        (
            np.linalg.eigvals(d.A_m - d.B_m @ d.state_feedback_gain),
            np.linalg.eigvals(d.A_d - CS1.b[0] * d.observer_gain @ d.C_d),
        )
    )
    assert np.max(np.abs(expected)) < 1.0
    poles = c.analysis.poles
    # Each expected pole is matched among the loop's (the plant's canonical states add
    # cancelled ones). Near z = 0 the shift registers make a defective cluster, whose
    # computed eigenvalues scatter by eps^(1/k): there only the count is compared.
    for p in expected[np.abs(expected) > 0.05]:
        assert np.min(np.abs(poles - p)) < 1e-6
    assert np.sum(np.abs(poles) <= 0.05) >= np.sum(np.abs(expected) <= 0.05)
    # M as a whole, against the block-by-block one the design used.
    inv = np.linalg.inv(d.A_d)
    M = sum(bi * np.linalg.matrix_power(inv, i) for i, bi in enumerate(CS1.delayed_b))
    np.testing.assert_allclose(d.measurement_row, d.C_d @ M, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(
        d.implemented_gain, CS1.b[0] * np.linalg.solve(M, d.observer_gain), rtol=1e-9
    )


def test_large_design_refuses_a_plant_zero_on_a_mode():
    # B(z) = 1 - 2 cos(w) z^-1 + z^-2 vanishes at the 30th harmonic of the period.
    w = 2 * math.pi * 30 / 1000
    plant = DiscretePlant(a=[-0.5], b=[1.0, -2 * math.cos(w), 1.0], dt=0.01)
    with pytest.raises(DesignError, match="zero at"):
        design_nmss(plant, modal(100))


def test_large_loop_response_matches_a_direct_solve():
    c = nmss_controller(CS1, modal(40, period=200))  # 93 controller states
    fast = LargeLoopResponse(CS1, c)
    assert fast.verified()
    theta = np.random.default_rng(3).uniform(0.01, math.pi - 0.01, 400)
    ours = fast(theta / CS1.dt)
    reference = loop_response(CS1, c)(theta)
    np.testing.assert_allclose(ours, reference, rtol=1e-8)
    # Its poles are the loop's: the controller's and the plant's.
    A, _, _, _ = c.state_space()
    expected = np.concatenate((np.linalg.eigvals(A), np.roots([1.0, *CS1.a])))
    for p in expected:
        assert np.min(np.abs(fast.poles - p)) < 1e-6


def test_closed_loop_of_a_large_controller_matches_its_resolvent():
    # The closed loop's S, T, PS and CS from C(z) and G(z) (O(n) per frequency) against the
    # dense resolvent of the closed-loop state space, a second computation.
    from controllers.analysis import closed_loop

    c = nmss_controller(CS1, modal(40, period=200))  # 93 controller states: the fast route
    loop = closed_loop(CS1, c)
    assert loop.fast is not None
    theta = np.random.default_rng(5).uniform(0.01, math.pi - 0.01, 300)
    fast, dense = loop.responses(theta), loop.resolvent_responses(theta)
    for key in ("S", "T", "PS", "CS"):
        scale = np.max(np.abs(dense[key]))
        np.testing.assert_allclose(fast[key], dense[key], rtol=1e-7, atol=1e-9 * scale)
    # At a harmonic of the internal model C is (nearly) infinite: S and PS vanish, T is 1
    # and CS is -1 / G, the limits, up to rounding on both routes.
    w = np.array([2 * math.pi * 7 / 200])
    G = CS1.frequency_response(w)[0]
    for at in (loop.responses(w), loop.resolvent_responses(w)):
        assert abs(at["S"][0]) < 1e-9 and abs(at["PS"][0]) < 1e-9 * abs(G)
        assert abs(at["T"][0] - 1) < 1e-9
        assert abs(at["CS"][0] + 1.0 / G) < 1e-6 * abs(1.0 / G)


def test_the_noise_bands_of_a_loop_at_the_limits_add_up_to_its_noise_gain():
    # 150 harmonics at period 400 with the largest input delay (100): the analysis of such a
    # loop took minutes (a dense solve of ~420 states at each of ~40 000 frequencies); the
    # closed loop now takes the fast route. Its harmonics' noise bands tile [0, pi], so by
    # Parseval they add up to the H2 norm from the Lyapunov equation, a second method.
    from controllers.analysis import band_powers, closed_loop, noise_gain

    plant = DiscretePlant(a=list(CS1.a), b=list(CS1.b), dt=CS1.dt, input_delay=100)
    c = nmss_controller(plant, modal(MAX_HARMONICS, period=400))
    assert closed_loop(plant, c).fast is not None
    w0 = 2 * math.pi / 400
    bands = [(0.0, 0.5 * w0)] + [((h - 0.5) * w0, (h + 0.5) * w0) for h in range(1, 200)]
    bands.append((199.5 * w0, math.pi))
    total = sum(band_powers(plant, c, bands, points=257))
    assert total == pytest.approx(noise_gain(plant, c) ** 2, rel=1e-3)


def test_closed_loop_parts_at_an_infinite_controller_response_are_the_limits():
    # Where C(z) is infinite (a pole of the internal model exactly on the grid), S = PS = 0,
    # T = 1 and CS = -1 / G (the limits of C S as C grows), not NaN.
    from controllers.analysis.loop import _responses_from_parts

    w = np.array([0.3, 0.5])
    G = CS1.frequency_response(w)
    r = _responses_from_parts(lambda z: np.array([complex(np.inf, 0.0), 2.0 + 1j]), CS1, w)
    assert r["S"][0] == 0 and r["PS"][0] == 0 and r["T"][0] == 1
    assert r["CS"][0] == pytest.approx(-1.0 / G[0], rel=1e-15)
    L = -(2.0 + 1j) * G[1]  # the finite one: the formulas
    assert r["S"][1] == pytest.approx(1 / (1 + L), rel=1e-14)
    assert r["T"][1] == pytest.approx(L / (1 + L), rel=1e-14)
    assert r["CS"][1] == pytest.approx((2.0 + 1j) / (1 + L), rel=1e-14)


def test_the_refined_eigenpair_is_the_matrix_s_own():
    # A non-normal matrix of known eigenvalues, V diag(lambda) V^-1: the refinement from an
    # estimate 1e-9 off returns the eigenvalue to rounding, with right and left eigenvectors.
    from controllers.analysis.harmonics import _refined

    rng = np.random.default_rng(11)
    n = 60
    lam = np.concatenate((0.9 * np.exp(1j * rng.uniform(0, math.pi, n // 2)), []))
    lam = np.concatenate((lam, lam.conj()))
    V = rng.normal(size=(n, n)) + 1j * rng.normal(size=(n, n))
    A = V @ np.diag(lam) @ np.linalg.inv(V)
    for true in lam[:5]:
        p, v, u = _refined(A, true + 1e-9)
        assert abs(p - true) < 1e-11
        assert np.linalg.norm(A @ v - p * v) < 1e-10 * np.linalg.norm(A)
        assert np.linalg.norm(np.conj(u) @ A - p * np.conj(u)) < 1e-10 * np.linalg.norm(A)


@pytest.mark.slow
def test_margins_of_a_large_loop_match_the_second_computation():
    from controllers import stability_margins

    plant = CS1
    c = nmss_controller(plant, modal(30, period=200))  # 73 states: the large-loop path
    assert c.state_size > 64
    assert_margins_agree(stability_margins(plant, c), independent_margins(plant, c, n=40_000))


def test_an_internal_model_over_the_limit_is_refused_naming_it():
    with pytest.raises(ModelError) as info:
        modal(MAX_HARMONICS + 1)
    text = str(info.value)
    assert f"order {2 * MAX_HARMONICS + 3}" in text
    assert f"at most {MAX_HARMONICS} harmonics" in text
    assert f"observer order {MAX_MODEL_ORDER}" in text and "Riccati" in text
    assert modal(MAX_HARMONICS).order == MAX_MODEL_ORDER  # the limit itself is accepted
    # Without DC, frequencies count as harmonics do.
    with pytest.raises(ModelError, match="at most"):
        InternalModel(
            period=1000, harmonics=tuple(range(1, MAX_HARMONICS + 2)), dc=False, frequencies=()
        )


def test_a_riccati_equation_over_the_limit_is_refused_naming_it():
    n = MAX_ORDER + 1
    with pytest.raises(DesignError) as info:
        lqr_gain(np.eye(n), np.ones((n, 1)), 1.0, 1.0, what="the big pair")
    text = str(info.value)
    assert f"the big pair has {n} states" in text and f"at most {MAX_ORDER}" in text
    with pytest.raises(DesignError, match=f"at most {MAX_ORDER}"):
        observer_gain(np.eye(n), np.ones((1, n)), poles=np.zeros(n))


def test_a_model_file_over_the_limit_is_refused_at_reading(tmp_path):
    from gantry_sim.config.model_file import ModelFileError, load_model_file

    path = tmp_path / "big.toml"
    path.write_text(
        '[plant]\npaper = "case-study-2"\n\n[internal_model]\nperiod = 1000\n'
        f'harmonics = {list(range(1, 200))}\nrealization = "modal"\n'
    )
    with pytest.raises(ModelFileError) as info:
        load_model_file(path)
    text = str(info.value)
    assert str(path) in text and "internal_model" in text
    assert f"at most {MAX_HARMONICS} harmonics" in text


class _StateSpace:
    """A stand-in controller of given (A, B, C, D): all LargeController reads of one."""

    def __init__(self, A, B, C, D):
        self.matrices = (A, B, C, D)
        self.state_size = A.shape[0]

    def state_space(self):
        return self.matrices


def _block(rng, n, radius):
    """A dense n x n block with spectral radius ``radius`` (one strongly connected part)."""
    M = rng.normal(size=(n, n))
    return M * (radius / np.max(np.abs(np.linalg.eigvals(M))))


def _layered(sizes, feeds, seed=1):
    """A block lower-triangular A of dense blocks of ``sizes``; ``feeds``: (j, i) pairs, block
    j feeding block i (j < i); B, C dense, D = 0.3."""
    rng = np.random.default_rng(seed)
    starts = np.concatenate(([0], np.cumsum(sizes)))
    n = int(starts[-1])
    A = np.zeros((n, n))
    for k, size in enumerate(sizes):
        s = slice(starts[k], starts[k + 1])
        A[s, s] = _block(rng, size, 0.9)
    for j, i in feeds:
        A[starts[i] : starts[i + 1], starts[j] : starts[j + 1]] = 0.3 * rng.normal(
            size=(sizes[i], sizes[j])
        )
    return _StateSpace(A, rng.normal(size=(n, 1)), rng.normal(size=(1, n)), np.array([[0.3]]))


def _direct(controller, z):
    A, B, C, D = controller.state_space()
    eye = np.eye(A.shape[0])
    return np.array([(C @ np.linalg.solve(zk * eye - A, B))[0, 0] + D[0, 0] for zk in z])


# Blocks: a diagonalized one of 20 states feeding later ones (its coordinates are needed), a
# direct one of 5 and one of 2 (levels 1, 2), one state fed from two levels, a terminal
# diagonalized block of 24 fed by the first and by the single state; and a variant ending
# with a direct block of 3 states.
LAYERED = {
    "diagonalized-last": ([20, 5, 2, 1, 24], [(0, 1), (1, 2), (0, 3), (2, 3), (3, 4), (0, 4)]),
    "direct-last": ([20, 2, 1, 3], [(0, 1), (1, 2), (0, 2), (2, 3), (0, 3)]),
}


@pytest.mark.parametrize("name", sorted(LAYERED))
def test_large_controller_of_any_block_structure_matches_a_direct_solve(name):
    from controllers.large_loop import LargeController

    sizes, feeds = LAYERED[name]
    c = _layered(sizes, feeds)
    fast = LargeController(c)
    assert fast.size == sum(sizes)
    rng = np.random.default_rng(4)
    z = np.concatenate(
        (
            np.exp(1j * rng.uniform(0, math.pi, 50)),
            rng.uniform(-2, 2, 10) + 1j * rng.normal(size=10),
        )
    )
    np.testing.assert_allclose(fast(z), _direct(c, z), rtol=1e-9)
    # Its poles are the eigenvalues of A, each once.
    A = c.state_space()[0]
    np.testing.assert_allclose(
        np.sort_complex(np.round(fast.poles, 9)),
        np.sort_complex(np.round(np.linalg.eigvals(A), 9)),
        atol=1e-8,
    )
    assert fast.verified()


def test_large_controller_verification_catches_a_wrong_response():
    # The fast evaluation off by 1e-6 of its value: a direct solve disagrees beyond 1e-8.
    from controllers.large_loop import LargeController

    c = _layered(*LAYERED["diagonalized-last"])
    fast = LargeController(c)
    assert fast.verified()
    A, B, C, D = c.state_space()
    fast.d += 1e-6 * np.max(np.abs(_direct(c, np.exp(1j * np.linspace(0.1, 3.0, 20)))))
    assert not fast.verified()
    assert fast.verified(tol=1e-3)
    # Where |C| < 1 the tolerance is 1e-8 absolute: an error of 1.5e-8 fails it, through the
    # loop response's verification (the same default tolerance) too.
    quiet = _StateSpace(A, B, 1e-3 * C, D)  # |C(z)| = 0.3 + O(1e-2)
    loop = LargeLoopResponse(DiscretePlant(a=[-0.5], b=[1.0], dt=0.01), quiet)
    assert loop.verified()
    loop.controller.d += 1.5e-8
    assert not loop.verified() and not loop.controller.verified()
    assert loop.verified(tol=1e-7)


def test_a_block_of_sixteen_states_is_solved_directly_even_with_a_repeated_pole():
    # The documented threshold: a level of at most 16 states is solved at each frequency, not
    # diagonalized. A companion block of (z - 0.5)^16 (one strongly connected block, one
    # Jordan block: no eigenvector basis) is then evaluated exactly.
    from controllers.large_loop import LargeController

    n = 16
    A = np.zeros((n, n))
    A[0, :] = -np.poly([0.5] * n)[1:]
    A[1:, :-1] = np.eye(n - 1)
    rng = np.random.default_rng(2)
    c = _StateSpace(A, rng.normal(size=(n, 1)), rng.normal(size=(1, n)), np.array([[0.3]]))
    fast = LargeController(c)
    z = np.exp(1j * np.linspace(0.1, 3.0, 20))
    np.testing.assert_allclose(fast(z), _direct(c, z), rtol=1e-9)
    assert fast.verified()


@pytest.mark.parametrize("band", [(0.0, 0.5), (2.75, math.pi)], ids=["low", "high"])
def test_large_controller_verification_looks_at_both_ends_of_the_band(band):
    # A fast evaluation wrong only at low frequencies (below 0.5 rad/sample, where a loop's
    # crossover is) or only near Nyquist (above 2.75) fails the check, as one wrong
    # everywhere does.
    from controllers.large_loop import LargeController

    class WrongInBand(LargeController):
        def __call__(self, z):
            value = super().__call__(z)
            theta = np.abs(np.angle(np.atleast_1d(z)))
            return np.where((band[0] <= theta) & (theta <= band[1]), value * (1 + 1e-6), value)

    c = _layered(*LAYERED["direct-last"])
    assert LargeController(c).verified()
    assert not WrongInBand(c).verified()


def test_large_controller_at_its_own_pole_is_infinite_without_a_warning():
    # A real pole of a one-state block (z = 0.5 here): C(z) is not finite there, quietly.
    import warnings

    from controllers.large_loop import LargeController

    c = _layered(*LAYERED["direct-last"])
    A = c.state_space()[0]
    pole = A[22, 22]  # the one-state block
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        value = LargeController(c)(np.array([pole]))
    assert not np.isfinite(value[0])


def test_large_loop_response_reports_the_controller_size_and_is_quiet_at_a_plant_pole():
    import warnings

    c = _layered(*LAYERED["diagonalized-last"])
    plant = DiscretePlant(a=[-1.0], b=[0.001], dt=0.01)  # a pole at z = 1: G(1) is infinite
    loop = LargeLoopResponse(plant, c)
    assert loop.size == 52
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        at_dc = loop(np.array([0.0]))
    assert not np.isfinite(at_dc[0])
    w = np.array([3.0, 30.0])
    expected = -_direct(c, np.exp(1j * w * plant.dt)) * plant.frequency_response(w * plant.dt)
    np.testing.assert_allclose(loop(w), expected, rtol=1e-9)
    assert loop.verified()


def test_a_controller_is_large_above_sixty_four_states():
    from controllers.large_loop import LARGE_LOOP, is_large

    class Sized:
        def __init__(self, n):
            self.state_size = n

    assert LARGE_LOOP == 64
    assert not is_large(Sized(64)) and is_large(Sized(65))
