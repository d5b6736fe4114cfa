"""Anti-windup (paper sec. 3): the internal model is driven by the applied command."""

import numpy as np
import pytest

from controllers import (
    Limits,
    NonFiniteCommandError,
    NonFiniteMeasurementError,
    PlantSimulator,
    minimal_controller,
    nmss_controller,
)

from .cases import CS1_D, CS1_MM, CS2, CS2_DC

PINNED = (50, 550)  # samples during which the disturbance exceeds what the actuator can give


def _pinned_run(build, plant, model, limits, disturbance, reference, steps):
    """Run the loop, tracking the largest controller state and the error after release."""
    c = build(plant, model, limits=limits)
    sim = PlantSimulator(plant, limits=limits)
    errors, largest = [], 0.0
    for k in range(steps):
        r = reference(k)
        try:
            if not np.isfinite(sim.output):
                raise NonFiniteMeasurementError
            ua = c.step(sim.output, r)
        except (NonFiniteMeasurementError, NonFiniteCommandError):
            # Wound up past floating point (the plant's output or the controller's state):
            # treat as unbounded.
            errors += [np.inf] * (steps - k)
            return np.array(errors), np.inf
        errors.append(sim.output - r)
        largest = max(largest, float(np.max(np.abs(c.snapshot().values))))
        sim.advance(ua, disturbance(k))
    return np.array(errors), largest


def _settling(errors, tol):
    bad = np.flatnonzero(np.abs(errors) >= tol)
    return int(bad[-1] + 1) if bad.size else 0


BUILDERS = {
    "nmss-exact": lambda **kw: lambda p, m, limits: nmss_controller(p, m, limits=limits, **kw),
    "nmss-paper": lambda **kw: (
        lambda p, m, limits: nmss_controller(p, m, limits=limits, variant="paper", **kw)
    ),
    "minimal": lambda **kw: lambda p, m, limits: minimal_controller(p, m, limits=limits, **kw),
}


@pytest.mark.parametrize("kind", sorted(BUILDERS))
def test_long_saturation_stays_bounded_and_recovers_without_overshoot(kind):
    # Case study 2 plant, u in [-1, 1], a disturbance of -1.5 for 500 samples: the actuator
    # is pinned at +1 (steady state needs 1.54), the output drifts to -12.6.
    limits = Limits(-1.0, 1.0)

    def mu(k):
        return -1.5 if PINNED[0] <= k < PINNED[1] else 0.0

    args = (CS2, CS2_DC, limits, mu, lambda k: 1.0, 1500)
    with_aw, states_aw = _pinned_run(BUILDERS[kind](), *args)
    without, states_no = _pinned_run(BUILDERS[kind](anti_windup=False), *args)
    after_aw, after_no = with_aw[PINNED[1] :], without[PINNED[1] :]
    assert with_aw[PINNED[1]] < -10.0  # really pinned: the error is large at release
    # Bounded: the states stay of the order of the signals (|e| <= 14), while the loop whose
    # internal model integrates the unsaturated command winds up by orders of magnitude.
    assert states_aw < 30.0
    assert states_no > 100 * states_aw
    # Recovery: overshoot (error of the opposite sign after release) and settling to 1 %.
    assert np.max(after_aw) < 1.0
    assert _settling(after_aw, 0.01) <= 20
    assert np.max(after_no) > 10.0
    assert _settling(after_no, 0.01) > 200


def test_periodic_saturation_of_the_x_axis_model_recovers():
    # Case study 1 model (mm), D with DC and the 2 s fundamental: a sine reference of 20 mm
    # whose tracking needs about 0.8 V, against limits of +-0.05 V, for 5 periods; then one of
    # 0.5 mm, which needs about 0.02 V.
    limits = Limits(-0.05, 0.05)

    def r(k):
        amp = 20.0 if k < 1000 else 0.5
        return amp * np.sin(2 * np.pi * k / 200)

    def mu(k):
        return 0.0

    build = BUILDERS["nmss-exact"]
    with_aw, states_aw = _pinned_run(build(), CS1_MM, CS1_D, limits, mu, r, 3000)
    without, states_no = _pinned_run(build(anti_windup=False), CS1_MM, CS1_D, limits, mu, r, 3000)
    assert states_no > 20 * states_aw
    last = slice(2800, 3000)
    assert np.max(np.abs(with_aw[last])) < 1e-3 * 0.5
    assert np.max(np.abs(without[last])) > 100 * np.max(np.abs(with_aw[last]))
