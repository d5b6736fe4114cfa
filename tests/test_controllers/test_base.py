"""The controllers' step (controllers.base.Controller): what it takes."""

import math

import numpy as np
import pytest


@pytest.mark.parametrize("measurement", [np.array([0.98]), np.array(0.5), "0.5", None, [0.5]])
def test_a_step_takes_real_numbers_only(measurement):
    # an array or a string is refused naming it, and the state is left as it was: the
    # controller's own snapshot still restores (an array in the state would be refused there)
    from controllers import nmss_controller

    from .cases import CS2, CS2_DC, CS2_LIMITS

    c = nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS)
    c.step(0.5, 0.0)
    before = c.snapshot()
    for call in (c.step, c.advance):
        with pytest.raises(
            TypeError, match="a controller step takes real numbers; got measurement"
        ):
            call(measurement, 1.0)
    assert c.snapshot() == before
    c.restore(c.snapshot())
    assert math.isfinite(c.step(np.float64(0.25), 0))  # a numpy float and an int: taken
