"""The PID, plug-in repetitive and minimal-realization observer baselines."""

import dataclasses
import re

import numpy as np
import pytest

from controllers import (
    ConfigurationError,
    DiscretePlant,
    InternalModel,
    Limits,
    MinimalObserverRepetitiveController,
    NonFiniteMeasurementError,
    PIDController,
    PlugInRepetitiveController,
    analyse_loop,
    design_minimal,
    simulate_loop,
)

from .cases import CS2, CS2_DC, CS2_LIMITS

# An integrating axis like the gantry's: y(k+1) = y(k) + 0.001 u(k) (1 mm per volt-sample).
AXIS = DiscretePlant(a=[-1.0], b=[0.001], dt=0.01)


def test_pid_tracks_a_step_without_steady_state_error_under_a_constant_disturbance():
    c = PIDController(kp=200.0, ki=400.0, dt=0.01)
    assert analyse_loop(AXIS, c).stable
    r = simulate_loop(AXIS, c, steps=1500, reference=0.01, disturbance=0.5)
    assert abs(r.error[-1]) < 1e-9  # the integrator removes the disturbance's offset


def test_pid_back_calculation_limits_windup():
    def run(kt):
        c = PIDController(kp=200.0, ki=400.0, dt=0.01, tracking_gain=kt, limits=Limits(-1, 1))
        return simulate_loop(AXIS, c, steps=2000, reference=0.05)

    wound, guarded = run(0.0), run(1.0)
    assert wound.saturated[:40].all()  # without back-calculation the drive stays saturated
    # Overshoot: the error above zero once the output has passed the reference.
    assert np.max(guarded.error) < 0.5 * np.max(wound.error)
    assert abs(guarded.error[-1]) < 1e-6


def test_pid_derivative_acts_on_the_error_rate():
    c = PIDController(kp=0.0, kd=1.0, dt=0.01, derivative_filter=1e-9)
    c.step(0.0, 0.0)
    assert c.step(0.01, 0.0) == pytest.approx(-1.0)  # -(kd * de/dt) = -(0.01 / 0.01)


def test_plugin_rc_learns_a_periodic_disturbance():
    inner = PIDController(kp=200.0, ki=400.0, dt=0.01)
    rc = PlugInRepetitiveController(inner, period=50, gain=100.0, lead=1)
    k = np.arange(50 * 40)
    mu = 0.5 * np.sin(2 * np.pi * k / 50) + 0.2 * np.sin(2 * np.pi * 3 * k / 50)
    with_rc = simulate_loop(AXIS, rc, steps=k.size, disturbance=mu)
    alone = simulate_loop(
        AXIS, PIDController(kp=200.0, ki=400.0, dt=0.01), steps=k.size, disturbance=mu
    )

    def last_period_rms(res):
        return np.sqrt(np.mean(res.error[-50:] ** 2))

    assert last_period_rms(with_rc) < 0.05 * last_period_rms(alone)


@pytest.mark.parametrize(
    "kwargs,needle",
    [
        ({"period": 3, "gain": 1.0}, "period must be a whole number >= 4"),
        ({"period": 10, "gain": -1.0}, "gain must be finite and >= 0"),
        ({"period": 10, "gain": 1.0, "lead": 10}, "lead must be in [0, 9]"),
        # Q of 5 taps (h = 2): a lead of 9 would read e(k+1).
        ({"period": 10, "gain": 1.0, "lead": 9, "q_filter": (0.1, 0.2, 0.4, 0.2, 0.1)}, "[0, 8]"),
        ({"period": 10, "gain": 1.0, "q_filter": (0.5, 0.5)}, "symmetric, of odd length"),
    ],
)
def test_bad_plugin_rc_options_are_refused(kwargs, needle):
    with pytest.raises(ConfigurationError) as info:
        PlugInRepetitiveController(PIDController(kp=1.0, dt=0.01), **kwargs)
    assert needle in str(info.value)


def test_bad_pid_gains_are_refused():
    with pytest.raises(ConfigurationError, match="kp must be finite and >= 0"):
        PIDController(kp=-1.0, dt=0.01)


@pytest.mark.parametrize(
    "kwargs,needle",
    [
        ({"kp": 1.0, "ki": -1.0}, "PID ki must be finite and >= 0; got -1.0"),
        ({"kp": 1.0, "kd": float("nan")}, "PID kd must be finite and >= 0; got nan"),
        ({"kp": 1.0, "tracking_gain": -0.5}, "PID tracking_gain must be finite and >= 0; got -0.5"),
        ({"kp": 1.0, "dt": 0.0}, "PID dt must be positive; got 0.0"),
        ({"kp": 1.0, "dt": float("inf")}, "PID dt must be positive; got inf"),
        ({"kp": 1.0, "derivative_filter": 0.0}, "PID derivative_filter must be positive; got 0.0"),
        (
            {"kp": 1.0, "derivative_filter": float("inf")},
            "PID derivative_filter must be positive; got inf",
        ),
    ],
)
def test_bad_pid_options_name_the_value_and_the_rule(kwargs, needle):
    with pytest.raises(ConfigurationError, match=re.escape(needle)):
        PIDController(**{"dt": 0.01, **kwargs})


def test_pid_reports_its_gains_and_sample_time():
    c = PIDController(kp=1.5, ki=2.5, kd=0.25, dt=0.01, derivative_filter=0.03, tracking_gain=0.5)
    assert c.gains == {
        "kp": 1.5,
        "ki": 2.5,
        "kd": 0.25,
        "derivative_filter": 0.03,
        "tracking_gain": 0.5,
    }
    assert c.dt == 0.01


def test_pid_defaults_are_a_proportional_controller():
    # ki = kd = 0 by default: the command is -kp e at every sample, whatever the history.
    c = PIDController(kp=2.0, dt=0.01)
    assert [c.step(y, 0.0) for y in (1.0, 1.0, -0.5, 0.25)] == pytest.approx(
        [-2.0, -2.0, 1.0, -0.5], abs=1e-15
    )


def test_pid_integrator_adds_ki_dt_e_a_sample():
    # kp = 0: u(0) = -I(0) = 0, then I(k+1) = I(k) + ki dt e(k) while unsaturated.
    c = PIDController(kp=0.0, ki=4.0, dt=0.01)
    assert [c.step(0.5, 0.0) for _ in range(4)] == pytest.approx(
        [0.0, -0.02, -0.04, -0.06], abs=1e-15
    )


def test_pid_derivative_is_first_order_filtered():
    # A step of the error e0 at k = 0 (e(-1) = 0): D(k) = kd (1 - a) e0 / dt * a^k with
    # a = exp(-dt / tf), so u(k) = -D(k); back to zero, D jumps by -kd (1 - a) e0 / dt.
    dt, tf, kd, e0 = 0.01, 0.02, 0.5, 0.01
    c = PIDController(kp=0.0, kd=kd, dt=dt, derivative_filter=tf)
    a = np.exp(-dt / tf)
    step = kd * (1 - a) * e0 / dt
    got = [c.step(e0, 0.0) for _ in range(4)]
    assert got == pytest.approx([-step * a**k for k in range(4)], rel=1e-12)
    assert c.step(0.0, 0.0) == pytest.approx(-(step * a**4 - step), rel=1e-12)


def test_pid_default_derivative_filter_is_two_samples():
    # tf = 2 dt unless given (recorded in gains): the first sample of an error step is
    # -kd (1 - exp(-1/2)) e0 / dt.
    c = PIDController(kp=0.0, kd=1.0, dt=0.01)
    assert c.gains["derivative_filter"] == pytest.approx(0.02)
    assert c.step(0.01, 0.0) == pytest.approx(-(1 - np.exp(-0.5)), rel=1e-12)


def test_pid_back_calculation_sheds_the_excess_with_the_default_gain_of_one():
    # kp = 1, ki = 0, u in [-1, 1]: e = 5 gives u = -5, u_act = -1, so I(1) = -Kt (u_act - u)
    # = -4 with Kt = 1; then e = 3.5 gives u = -(3.5 + I(1)) = 0.5, inside the limits.
    c = PIDController(kp=1.0, dt=0.01, limits=Limits(-1.0, 1.0))
    assert c.step(5.0, 0.0) == -1.0
    assert c.step(3.5, 0.0) == pytest.approx(0.5, abs=1e-15)


def test_pid_predicts_the_last_error():
    # No plant model: the prediction of e(k+1) is e(k) = y(k) - r(k).
    c = PIDController(kp=1.0, ki=1.0, dt=0.01)
    assert c.advance(0.75, 0.25).predicted_error == 0.5
    assert c.advance(-1.0, 0.5).predicted_error == -1.5


def _minimal_by_hand(design, errors, limits, anti_windup=True):
    """Paper sec. 5.1 step by step in numpy: u = -K_p x_p^ - mu^, mu^ = C_d p^, and the
    predictor observer x_F^(k+1) = A_F x_F^ + B_F u_drive + L (e - C_F x_F^), driven by the
    applied command (anti-windup) or the unsaturated one. Per sample: (u, u_act, mu^,
    C_F x_F^(k+1))."""
    r = design.state_feedback_gain.size
    x = np.zeros(design.A_F.shape[0])
    K_p, C_d = design.state_feedback_gain.ravel(), design.C_d.ravel()
    B_F, C_F, L = design.B_F.ravel(), design.C_F.ravel(), design.observer_gain.ravel()
    out = []
    for e in errors:
        mu = C_d @ x[r:]
        u = -K_p @ x[:r] - mu
        ua = min(max(u, limits.lower), limits.upper)
        x = design.A_F @ x + B_F * (ua if anti_windup else u) + L * (e - C_F @ x)
        out.append((u, ua, mu, C_F @ x))
    return np.array(out)


@pytest.mark.parametrize("anti_windup", [True, False, None], ids=["aw", "no-aw", "default"])
def test_minimal_controller_is_the_observer_of_sec_5_1(anti_windup):
    # Errors large enough to saturate CS2's +-2.5 often; the default is anti-windup.
    design = design_minimal(CS2, CS2_DC)
    kw = {} if anti_windup is None else {"anti_windup": anti_windup}
    c = MinimalObserverRepetitiveController(design, limits=CS2_LIMITS, **kw)
    assert c.design is design and c.dt == CS2.dt
    assert c.anti_windup is (anti_windup is not False)
    errors = 2.0 * np.random.default_rng(5).standard_normal(40)
    expected = _minimal_by_hand(design, errors, CS2_LIMITS, anti_windup is not False)
    got = []
    for e in errors:
        i = c.advance(float(e), 0.0)
        got.append((i.command, i.applied, i.disturbance_estimate, i.predicted_error))
    got = np.array(got)
    assert np.any(got[:, 0] != got[:, 1])  # saturated at times
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9)


def test_minimal_controller_raises_on_a_non_finite_measurement_by_default():
    c = MinimalObserverRepetitiveController(design_minimal(CS2, CS2_DC))
    assert c.on_nonfinite == "raise"
    with pytest.raises(NonFiniteMeasurementError):
        c.step(float("nan"), 0.0)


def test_minimal_controller_refuses_a_disturbance_output_that_misses_the_model_states():
    # C_d must have one entry per internal-model state (A_F's last rows): one short is refused,
    # not truncated to a partial disturbance estimate.
    design = design_minimal(CS2, InternalModel(period=10, harmonics=(1,), dc=True))
    bad = dataclasses.replace(design, C_d=design.C_d[:, :-1])
    with pytest.raises(ValueError, match="zip"):
        MinimalObserverRepetitiveController(bad)


def test_minimal_controller_refuses_a_gain_longer_than_the_observer_state():
    # K_p must have one entry per plant state of the observer (A_F's first rows): a K_p with
    # more entries than the whole observer state is refused, not cut to the states there are
    # (here with no internal-model state left for C_d, so that only the gain is wrong).
    design = design_minimal(CS2, CS2_DC)
    size = design.A_F.shape[0]
    K_p = np.ones((1, size + 1))
    bad = dataclasses.replace(design, state_feedback_gain=K_p, C_d=np.zeros((1, 0)))
    with pytest.raises(ValueError, match=r"zip\(\) argument 2 is shorter than argument 1"):
        MinimalObserverRepetitiveController(bad)
