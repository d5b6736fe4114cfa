"""Internal-model and analysis properties over random plants (hypothesis)."""

import math

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from controllers import (
    DiscretePlant,
    InternalModel,
    closed_loop_matrix,
    nmss_controller,
    simulate_loop,
)


@st.composite
def plants(draw):
    """Stabilizable plants with b1 != 0: poles inside 0.95, zeros anywhere within 1.5."""
    poles = []
    for _ in range(draw(st.integers(1, 3))):
        if draw(st.booleans()):
            poles.append(draw(st.floats(-0.95, 0.95)))
        else:
            r, th = draw(st.floats(0.1, 0.95)), draw(st.floats(0.1, 3.0))
            poles += [r * np.exp(1j * th), r * np.exp(-1j * th)]
    zeros = [draw(st.floats(-1.5, 1.5)) for _ in range(draw(st.integers(0, 3)))]
    sign = draw(st.sampled_from([-1.0, 1.0]))
    b1 = sign * draw(st.floats(0.2, 2.0))
    a = np.real(np.poly(poles))[1:]
    b = b1 * np.real(np.poly(zeros)) if zeros else np.array([b1])
    return DiscretePlant(a=a, b=b, dt=0.01, input_delay=draw(st.integers(0, 1)))


@st.composite
def internal_models(draw):
    period = draw(st.integers(8, 60))
    harmonics = draw(st.lists(st.integers(1, min(3, (period - 1) // 2)), unique=True, max_size=3))
    dc = draw(st.booleans()) or not harmonics
    realization = draw(st.sampled_from(["companion", "modal"]))
    return InternalModel(period=period, harmonics=tuple(harmonics), dc=dc, realization=realization)


def _design(plant, model):
    # Modes the plant's numerator (nearly) cancels cannot be seen at the output: excluded.
    num = np.abs(np.polyval(np.array(plant.b)[::-1], np.exp(-1j * np.array(model.omegas))))
    assume(np.all(num > 0.1 * abs(plant.b[0])))
    c = nmss_controller(plant, model, variant="exact")
    rho = c.analysis.spectral_radius
    assume(rho < 0.97)
    return c, rho


@settings(max_examples=60)
@given(plants(), internal_models(), st.integers(0, 2**31 - 1))
def test_modelled_periodic_disturbance_is_rejected_to_numerical_precision(plant, model, seed):
    c, rho = _design(plant, model)
    rng = np.random.default_rng(seed)
    settle = math.ceil(math.log(1e-13) / math.log(max(rho, 0.3))) + 50
    steps = settle + 2 * model.period
    k = np.arange(steps)
    mu = np.zeros(steps)
    for w in model.omegas:
        mu += rng.uniform(0.5, 2.0) * np.cos(w * k + rng.uniform(0, 2 * np.pi))
    result = simulate_loop(plant, c, steps=steps, disturbance=mu)
    peak = np.max(np.abs(result.error))
    tail = np.max(np.abs(result.error[-model.period :]))
    assert peak > 1e-3  # the disturbance did reach the output
    assert tail <= 1e-9 * max(peak, 1.0)
    # The estimate converges to the disturbance itself (exact realization).
    np.testing.assert_allclose(
        result.disturbance_estimate[-model.period :], mu[-model.period :], atol=1e-8
    )


@settings(max_examples=60)
@given(plants(), internal_models())
def test_analysed_poles_govern_the_simulated_loop(plant, model):
    c, rho = _design(plant, model)
    # A unit pulse of input disturbance at k = 0; u(0) = 0, so the closed-loop state at k = 1
    # is [B_p; 0] and e(k) = [C_p 0] A_cl^(k-1) [B_p; 0] from the analysed matrix.
    steps = 800
    result = simulate_loop(plant, c, steps=steps, disturbance=np.eye(1, steps)[0])
    A_cl = closed_loop_matrix(plant, c)
    _, B_p, C_p = plant.canonical_matrices()
    x = np.concatenate((B_p[:, 0], np.zeros(A_cl.shape[0] - B_p.shape[0])))
    C = np.concatenate((C_p[0], np.zeros(A_cl.shape[0] - C_p.shape[1])))
    predicted = []
    for _ in range(steps - 1):
        predicted.append(C @ x)
        x = A_cl @ x
    scale = np.max(np.abs(result.error))
    # Two evaluation orders of the same arithmetic: their rounding differences, amplified by
    # the loop's transient growth (a unit pulse gives errors up to about 2000 here, with the
    # companion form), stay below 1e-7 of the response's peak.
    np.testing.assert_allclose(result.error[1:], predicted, rtol=0, atol=1e-7 * scale)
    # And the simulated response decays at the rate the spectral radius predicts: envelope
    # ratio between two late windows, taken before the response reaches rounding level.
    if rho > 0.5:  # below, the horizon to rounding level is too short to measure a rate
        k2 = min(int(math.log(1e-12) / math.log(rho)), steps - 40)
        k1 = k2 // 3
        w = max(4, (k2 - k1) // 2)
        env1 = np.max(np.abs(result.error[k1 : k1 + w]))
        env2 = np.max(np.abs(result.error[k2 : k2 + w]))
        rate = (env2 / env1) ** (1.0 / (k2 - k1))
        # A rate from two windows carries the transient's polynomial factors: within 0.1.
        assert rate < rho + 0.1, (rate, rho)  # never slower than the analysis says
        poles, zeros = np.roots(np.r_[1.0, plant.a]), np.roots(plant.b) if len(plant.b) > 1 else []
        cancelled = any(np.min(np.abs(poles - z)) < 0.05 for z in zeros)
        if not cancelled:  # a cancelled plant pole is never excited and need not show
            assert rate > rho - 0.1, (rate, rho)


@settings(max_examples=60)
@given(plants(), internal_models())
def test_exact_loop_poles_are_state_feedback_and_observer_poles(plant, model):
    c, _ = _design(plant, model)
    d = c.design
    expected = np.concatenate((d.state_feedback_poles, d.observer_poles))
    A_cl = closed_loop_matrix(plant, c)
    norm = np.linalg.norm(A_cl, 2)
    # Backward error: each design pole is an exact eigenvalue of A_cl + E with
    # |E| = smallest singular value of A_cl - lambda I (robust to near-repeated poles).
    for p in expected:
        smallest = np.linalg.svd(A_cl - p * np.eye(A_cl.shape[0]), compute_uv=False)[-1]
        assert smallest <= 1e-9 * norm, (p, smallest)
    # Near-repeated poles make the forward error of eigenvalues about 1e-5 here.
    assert abs(c.analysis.spectral_radius - np.max(np.abs(expected))) <= 1e-4
