import dataclasses
import math

import numpy as np
import pytest

from controllers import (
    ConfigurationError,
    DiscretePlant,
    InternalModel,
    Limits,
    NMSSRepetitiveController,
    NonFiniteMeasurementError,
    PlantSimulator,
    UnstableLoopError,
    design_nmss,
    nmss_controller,
)

from .cases import CS1_D, CS1_M, CS1_MM, CS2, CS2_DC, CS2_LIMITS

# Numerators of one and two coefficients: no past intermediate control in the data vector,
# and exactly one (the shortest histories the controller keeps).
B1 = DiscretePlant(a=(-1.5, 0.7), b=(0.5,), dt=0.5)
B2 = DiscretePlant(a=(-1.5, 0.7), b=(1.0, 0.5), dt=0.5)


def paper_algorithm(design, errors, lo, hi):
    """The paper's five-step algorithm with eq. (15), in matrix form (sec. 3), as printed.

    The data vector's past intermediate controls are u_act(k-i) + mu^(k-i).
    """
    A_m, B_m, C_m = design.A_m, design.B_m[:, 0], design.C_m[0]
    K = design.state_feedback_gain[0]
    A_d, C_d, K_ob = design.A_d, design.C_d[0], design.observer_gain[:, 0]
    n = design.plant.n
    CmBm = C_m @ B_m
    F = A_d - CmBm * np.outer(K_ob, C_d)
    x = np.zeros(A_m.shape[0])
    q = np.zeros(A_d.shape[0])
    out = []
    for e in errors:
        x[1:n] = x[0 : n - 1].copy()
        x[0] = e
        p = q + K_ob * e  # step 1
        mu = C_d @ p
        u = -K @ x - mu  # step 2
        ua = min(max(u, lo), hi)  # step 3
        q = F @ q + F @ K_ob * e - K_ob * (C_m @ A_m @ x + CmBm * ua)  # step 4, eq. (15)
        x[n + 1 :] = x[n:-1].copy()
        if x.size > n:
            x[n] = ua + mu
        out.append((u, ua, mu))
    return np.array(out)


def exact_direct_form(design, errors, lo, hi, predictions=False):
    """The exact realization written the other way round: the observer in direct form.

    p^(k) = A_d p^(k-1) + L (z(k) - H p^(k-1)), z(k) = e(k) + sum a_i e(k-i) - sum b_i u(k-i),
    and the data vector's past intermediate controls u_act(k-i) + C_d A_d^-i p^(k). With
    ``predictions``, each sample also gives the model's prediction of the next error: z(k+1)
    predicted as H p^(k), e^(k+1) = H p^(k) - sum a_i e(k+1-i) + sum b_i u(k+1-i).
    """
    a, b = np.array(design.plant.a), np.array(design.plant.delayed_b)
    K = design.state_feedback_gain[0]
    A_d, C_d = design.A_d, design.C_d[0]
    H, L = design.measurement_row[0], design.implemented_gain[:, 0]
    n, mb = a.size, b.size
    inv = np.linalg.inv(A_d)
    e_hist = np.zeros(n + 1)  # e(k), ..., e(k-n)
    u_hist = np.zeros(mb)  # u(k-1), ..., u(k-mb)
    p = np.zeros(A_d.shape[0])
    out = []
    for e in errors:
        e_hist = np.concatenate(([e], e_hist[:-1]))
        z = e_hist[0] + a @ e_hist[1:] - b @ u_hist
        p = A_d @ p + L * (z - H @ p)
        mu = C_d @ p
        past = [u_hist[i - 1] + C_d @ np.linalg.matrix_power(inv, i) @ p for i in range(1, mb)]
        x_hat = np.concatenate((e_hist[:n], past))
        u = -K @ x_hat - mu
        ua = min(max(u, lo), hi)
        u_hist = np.concatenate(([ua], u_hist[:-1]))
        if predictions:
            out.append((u, ua, mu, H @ p - a @ e_hist[:n] + b @ u_hist))
        else:
            out.append((u, ua, mu))
    return np.array(out)


def _run(controller, errors):
    out = []
    for e in errors:
        controller.step(e, 0.0)
        i = controller.internals
        out.append((i.command, i.applied, i.disturbance_estimate))
    return np.array(out)


@pytest.mark.parametrize("realization", ["companion", "modal"])
@pytest.mark.parametrize(
    "plant,model",
    [(CS2, CS2_DC), (CS1_MM, CS1_D), (B1, CS2_DC), (B2, CS2_DC)],
    ids=["cs2", "cs1", "b1", "b2"],
)
def test_paper_variant_is_the_printed_algorithm(plant, model, realization):
    model = InternalModel(
        period=model.period, harmonics=model.harmonics, dc=True, realization=realization
    )
    design = design_nmss(plant, model, variant="paper")
    errors = np.random.default_rng(1).standard_normal(300)
    got = _run(NMSSRepetitiveController(design, limits=Limits(-1.0, 1.0)), errors)
    want = paper_algorithm(design, errors, -1.0, 1.0)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(
    "plant,model",
    [(CS2, CS2_DC), (CS1_MM, CS1_D), (B1, CS2_DC), (B2, CS2_DC)],
    ids=["cs2", "cs1", "b1", "b2"],
)
def test_exact_variant_matches_its_direct_form(plant, model):
    design = design_nmss(plant, model, variant="exact")
    errors = np.random.default_rng(2).standard_normal(300)
    got = _run(NMSSRepetitiveController(design, limits=Limits(-1.0, 1.0)), errors)
    want = exact_direct_form(design, errors, -1.0, 1.0)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("plant,model", [(CS2, CS2_DC), (CS1_MM, CS1_D)], ids=["cs2", "cs1"])
def test_exact_variant_predicts_the_next_error_from_its_observer(plant, model):
    # The prediction a held step uses in place of a missing sample: the observer's z(k+1),
    # H p^(k), less the known part of the model's equation, after every sample (saturated too).
    design = design_nmss(plant, model, variant="exact")
    c = NMSSRepetitiveController(design, limits=Limits(-1.0, 1.0))
    errors = np.random.default_rng(6).standard_normal(200)
    got = [c.advance(float(e), 0.0).predicted_error for e in errors]
    want = exact_direct_form(design, errors, -1.0, 1.0, predictions=True)[:, 3]
    assert np.std(want) > 0.1  # the errors move it: a wrong sign or scale shows
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


def test_the_controller_reports_its_design_variant_and_sample_time():
    design = design_nmss(CS1_MM, CS1_D, variant="paper")
    c = NMSSRepetitiveController(design)
    assert c.design is design and c.variant == "paper"
    assert c.dt == 0.01 and c.anti_windup is True


@pytest.mark.parametrize(
    "plant,variant,field,change",
    [
        # K of n - 1 entries on a numerator of one coefficient: e(k-n+1)'s gain missing
        (B1, "exact", "state_feedback_gain", lambda x: x[:, :-1]),
        # K with one entry more than the data vector's past controls
        (CS2, "exact", "state_feedback_gain", lambda x: np.hstack((x, [[0.5]]))),
        # the disturbance output one entry short of the internal model's states
        (CS2, "paper", "C_d", lambda x: x[:, :-1]),
        # the observer's measurement row one entry short
        (CS2, "exact", "measurement_row", lambda x: x[:, :-1]),
    ],
    ids=["K-short", "K-long", "C_d-short", "H-short"],
)
def test_a_design_whose_rows_miss_the_data_vector_is_refused(plant, variant, field, change):
    # Refused when built, not truncated into a controller that ignores a state or a gain.
    design = design_nmss(plant, InternalModel(period=10, harmonics=(1,), dc=True), variant=variant)
    bad = dataclasses.replace(design, **{field: change(getattr(design, field))})
    with pytest.raises(ValueError, match=r"zip\(\) argument 2 is (shorter|longer)"):
        NMSSRepetitiveController(bad)


def test_case_study_1_literal_loop_is_unstable_and_refused():
    # Reference README sec. 2: b in mm, paper weights, literal realization: radius about 1.19.
    with pytest.raises(UnstableLoopError) as info:
        nmss_controller(CS1_MM, CS1_D, variant="paper")
    assert 1.18 < info.value.analysis.spectral_radius < 1.20
    assert "1.194" in str(info.value)
    c = nmss_controller(CS1_MM, CS1_D, variant="paper", allow_unstable=True)
    assert c.analysis.spectral_radius == info.value.analysis.spectral_radius


def _close_to_any(values, targets, tol):
    return all(np.min(np.abs(np.asarray(targets) - v)) < tol for v in values)


@pytest.mark.parametrize(
    "plant,model", [(CS1_MM, CS1_D), (CS2, CS2_DC), (CS1_M, CS1_D)], ids=["cs1-mm", "cs2", "cs1-m"]
)
def test_exact_loop_poles_are_those_of_the_two_designs(plant, model):
    c = nmss_controller(plant, model, variant="exact")
    d = c.design
    expected = np.concatenate((d.state_feedback_poles, d.observer_poles))
    # Every design pole is a pole of the implemented loop, and every pole of the loop away from
    # the origin is a design pole (the rest are deadbeat modes of duplicated delay lines).
    poles = c.analysis.poles
    big = expected[np.abs(expected) > 0.05]
    assert _close_to_any(big, poles, 1e-6)
    assert _close_to_any(poles[np.abs(poles) > 0.05], expected, 1e-6)
    assert c.analysis.spectral_radius == pytest.approx(np.max(np.abs(expected)), abs=1e-9)


def test_case_study_1_exact_radius():
    # Reference README sec. 2: about 0.73 (b in mm), about 0.9992 (b in m).
    assert nmss_controller(CS1_MM, CS1_D).analysis.spectral_radius == pytest.approx(
        0.7318, abs=1e-4
    )
    assert nmss_controller(CS1_M, CS1_D).analysis.spectral_radius == pytest.approx(0.9992, abs=1e-4)


def test_snapshot_and_restore_repeat_the_future_exactly():
    c = nmss_controller(CS1_MM, CS1_D, limits=Limits(-2.0, 2.0))
    rng = np.random.default_rng(3)
    for e in rng.standard_normal(50):
        c.step(e, 0.0)
    snap = c.snapshot()
    future = rng.standard_normal(40)
    first = [c.step(e, 0.0) for e in future]
    internals = c.internals
    c.restore(snap)
    second = [c.step(e, 0.0) for e in future]
    assert first == second
    assert c.internals == internals
    c.reset()
    assert c.step(0.0, 0.0) == 0.0


def test_snapshot_cannot_go_into_another_controller():
    a = nmss_controller(CS2, CS2_DC)
    b = nmss_controller(CS2, CS2_DC)
    with pytest.raises(ConfigurationError, match="cannot be restored"):
        b.restore(a.snapshot())


def test_non_finite_measurement_raises_and_leaves_the_state_alone():
    c = nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS)
    for k in range(20):
        c.step(0.1 * k, 1.0)
    before = c.snapshot().values
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(NonFiniteMeasurementError, match=r"measurement = (nan|inf|-inf)"):
            c.step(bad, 1.0)
    with pytest.raises(NonFiniteMeasurementError):
        c.step(0.0, math.nan)
    assert c.snapshot().values == before


def test_non_finite_measurement_can_hold_the_last_command():
    # Steady state, periodic disturbance in the model: the model's prediction is exact, so the
    # held step advances the internal model as a real measurement would have.
    c = nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS, on_nonfinite="hold")
    sim = PlantSimulator(CS2, limits=CS2_LIMITS)
    for _ in range(200):
        sim.advance(c.step(sim.output, 1.0), 0.5)
    last = c.internals
    held = c.step(math.nan, 1.0)
    assert held == last.applied
    i = c.internals
    assert i.fault and math.isfinite(i.error)
    assert i.error == pytest.approx(sim.output - 1.0, abs=1e-9)
    sim.advance(held, 0.5)
    ua = c.step(sim.output, 1.0)
    assert not c.internals.fault and math.isfinite(ua)


def test_bad_policy_and_limits_are_refused():
    with pytest.raises(ConfigurationError, match="known: raise, hold"):
        nmss_controller(CS2, CS2_DC, on_nonfinite="ignore")
    with pytest.raises(ConfigurationError, match="lower limit must be below upper limit"):
        Limits(2.5, -2.5)
    with pytest.raises(ConfigurationError, match=r"lower = 1\.0, upper = 1\.0"):
        Limits(1.0, 1.0)


@pytest.mark.parametrize("variant", ["exact", "paper"])
def test_saturated_state_space_reproduces_the_controller(variant):
    c = nmss_controller(CS2, CS2_DC, variant=variant, limits=Limits(-0.5, 0.5))
    A_s, B_e, B_u, C, D = c.saturated_state_space()
    x = np.zeros(c.state_size)
    for e in np.random.default_rng(4).standard_normal(200):
        u = (C @ x)[0] + D[0, 0] * e
        ua = min(max(u, -0.5), 0.5)
        x = A_s @ x + B_e[:, 0] * e + B_u[:, 0] * ua
        assert c.step(e, 0.0) == pytest.approx(ua, abs=1e-12)
    np.testing.assert_allclose(c.snapshot().values[: c.state_size], x, atol=1e-12)
