"""The task's quintic segments: the closed-form coefficients against the boundary-condition
system solved by LAPACK (a second method), and the sampled references against the belt
cam's CycleProfile bit for bit (both evaluate the same coefficients by Horner's rule)."""

from __future__ import annotations

import numpy as np
import pytest

from gantry_sim.rig.task import CycleProfile, TaskSpec, _quintic_coefficients, quintic


@pytest.mark.parametrize("seed", range(5))
def test_quintic_coefficients_solve_the_boundary_conditions(seed):
    rng = np.random.default_rng(seed)
    t0, T = rng.uniform(-1.0, 1.0), rng.uniform(0.2, 3.0)
    p0, p1 = rng.normal(size=3), rng.normal(size=3)
    c = np.array(_quintic_coefficients(t0, t0 + T, p0, p1))
    M = np.array(
        [[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]]
    )
    c0, c1, c2 = p0[0], p0[1], p0[2] / 2
    rhs = [p1[0] - (c0 + c1 * T + c2 * T**2), p1[1] - (c1 + 2 * c2 * T), p1[2] - 2 * c2]
    assert c[:3] == pytest.approx([c0, c1, c2], rel=0, abs=0)
    np.testing.assert_allclose(c[3:], np.linalg.solve(M, rhs), rtol=1e-11)
    # And the boundary values themselves.
    x = quintic(np.array([t0, t0 + T]), t0, t0 + T, p0, p1)
    np.testing.assert_allclose(x, [p0[0], p1[0]], rtol=1e-12, atol=1e-12)


def test_rest_to_rest_is_the_textbook_quintic():
    # 10 s^3 - 15 s^4 + 6 s^5 of the normalised time, times the distance.
    c = _quintic_coefficients(0.0, 2.0, (0.0, 0.0, 0.0), (0.3, 0.0, 0.0))
    assert c == pytest.approx((0, 0, 0, 10 * 0.3 / 8, -15 * 0.3 / 16, 6 * 0.3 / 32), rel=1e-15)


def test_sampled_references_are_the_cycle_profile_bit_for_bit():
    spec = TaskSpec()
    refs = spec.references()
    profile = CycleProfile(spec)
    t = np.arange(spec.samples_per_cycle) * spec.control_dt
    cam = np.array([profile(float(tau)) for tau in t])
    for i, axis in enumerate("xyz"):
        assert np.array_equal(refs[axis], cam[:, i]), axis
