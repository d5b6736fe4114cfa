"""The PID and plug-in repetitive baselines."""

import numpy as np
import pytest

from controllers import (
    ConfigurationError,
    DiscretePlant,
    Limits,
    PIDController,
    PlugInRepetitiveController,
    analyse_loop,
    simulate_loop,
)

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
