"""The belt's position tracker (gantry_sim.rig.belt.Belt.estimate, the task's phase under a
belt that varies) against the closed forms of an alpha-beta tracker: critically damped at
TRACKER_BANDWIDTH_HZ, w = 2 pi f dt, alpha = 2 w, beta = w^2, on the centre of each count.

With the estimate x and the speed estimate s updated from the residual r of the prediction,
r(k) = y(k) - x(k-1) - s(k-1) dt, x(k) = x(k-1) + s(k-1) dt + alpha r(k),
s(k) = s(k-1) + beta r(k) / dt, the residual's transfer function from the input y is

    R(z) / Y(z) = (z - 1)^2 / (z^2 - (2 - alpha - beta) z + (1 - alpha)),

and the error y - x = (1 - alpha) r: a type-2 loop. A ramp (constant speed) is tracked with no
error in the steady state; a step of the speed (a ramp added) leaves the residual
v dt (l1^m - l2^m) / (l1 - l2) m samples after it (l1, l2 the roots of the denominator); a
ramp of the speed (acceleration a) leaves a constant lag, the residual a dt^2 / beta."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gantry_sim.rig.belt import TRACKER_BANDWIDTH_HZ, Belt, BeltProfile

DT = 0.01
V = 0.0575  # the rig's belt, m/s
# A fine encoder (1 nm): the count's centre is the belt's position within 0.5 nm, so the
# tracker's own error (micrometres) is read to that.
FINE = 1e-9


def _run(profile: BeltProfile, seconds: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, true position, estimate) at each control period."""
    belt = Belt(profile, DT)
    n = round(seconds / DT)
    t = np.arange(n) * DT
    position, estimate = np.empty(n), np.empty(n)
    for k in range(n):
        belt.update(t[k])
        position[k], estimate[k] = belt.position, belt.estimate
    return t, position, estimate


def _gains() -> tuple[float, float]:
    assert TRACKER_BANDWIDTH_HZ == 2.0  # the tracker the task's phase was tuned with
    w = 2 * math.pi * TRACKER_BANDWIDTH_HZ * DT
    return 2 * w, w * w


def test_the_tracker_is_critically_damped_at_its_bandwidth():
    # Under z = 1 + s (s per sample), the denominator is s^2 + (alpha + beta) s + beta: the
    # natural frequency w, the damping ratio (alpha + beta) / (2 w) = 1 + w / 2 (1.06): real
    # poles, no oscillation: 0.82 and 0.91 (time constants of 5 and 11 samples).
    alpha, beta = _gains()
    w = math.sqrt(beta)
    assert w == pytest.approx(2 * math.pi * 2.0 * DT)
    poles = np.roots([1.0, -(2 - alpha - beta), 1 - alpha])
    assert np.all(np.isreal(poles)) and np.all((poles.real > 0.8) & (poles.real < 0.92))
    assert np.prod(1 - poles.real) == pytest.approx(w * w, rel=1e-12)
    assert np.sum(1 - poles.real) / (2 * w) == pytest.approx(1 + w / 2, rel=1e-12)


def test_a_constant_speed_is_tracked_without_error_in_the_steady_state():
    # The rig's 10 um encoder: the estimate follows the count's centre; over whole counts the
    # centre averages to the true position, so the mean error over the last 5 s is zero
    # within a small fraction of a count, and no estimate is off by more than a count.
    profile = BeltProfile("step", speed_m_s=V, change=0.02, at_s=1.0)  # 2 % faster from 1 s
    t, position, estimate = _run(profile, 12.0)
    late = t >= 7.0
    error = position[late] - estimate[late]
    assert abs(np.mean(error)) < 0.05 * profile.encoder_resolution_m
    assert np.max(np.abs(error)) < profile.encoder_resolution_m


def test_a_step_of_the_speed_leaves_the_closed_form_transient():
    alpha, beta = _gains()
    at_s, change = 2.0, 0.03
    profile = BeltProfile("step", speed_m_s=V, change=change, at_s=at_s, encoder_resolution_m=FINE)
    t, position, estimate = _run(profile, 6.0)
    l1, l2 = np.roots([1.0, -(2 - alpha - beta), 1 - alpha])
    m = np.arange(t.size) - round(at_s / DT)
    residual = np.where(
        m >= 0, V * change * DT * (l1 ** np.maximum(m, 0) - l2 ** np.maximum(m, 0)) / (l1 - l2), 0
    )
    expected = (1 - alpha) * residual
    # Before the step the nominal speed is the tracker's own: no error but the count's.
    np.testing.assert_allclose(position - estimate, expected, rtol=0, atol=FINE)
    # The transient is tens of micrometres (peak 39 um here), and gone within 2 s.
    assert np.max(expected) == pytest.approx(3.88e-5, rel=0.01)
    assert np.max(np.abs(position - estimate)[t >= at_s + 2.0]) < 2 * FINE


def test_a_ramp_of_the_speed_leaves_the_closed_form_lag():
    alpha, beta = _gains()
    change, duration = 0.03, 4.0
    profile = BeltProfile(
        "ramp",
        speed_m_s=V,
        change=change,
        at_s=1.0,
        duration_s=duration,
        encoder_resolution_m=FINE,
    )
    t, position, estimate = _run(profile, 8.0)
    accel = V * change / duration
    lag = (1 - alpha) * accel * DT**2 / beta  # 2.0 um
    during = (t >= 3.0) & (t <= 4.5)  # settled, before the ramp ends at 5 s
    np.testing.assert_allclose(position[during] - estimate[during], lag, rtol=1e-6, atol=FINE)
    assert lag == pytest.approx(2.04e-6, rel=0.01)
    # Once the speed holds again, the lag goes: zero steady-state error on the new ramp.
    assert np.max(np.abs(position - estimate)[t >= 7.0]) < 2 * FINE
