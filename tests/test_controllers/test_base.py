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


@pytest.mark.parametrize("backend", ["c", "python"])
def test_numpy_float64_inputs_step_as_floats_do(monkeypatch, backend):
    """Measurements read from a numpy array (numpy float64) step as Python floats do, bit for
    bit, on both kernels, and come out as floats (on the C kernels: the C path, not the Python
    kernel it hands other types to)."""
    import numpy as np

    from controllers import Limits, PIDController
    from controllers.kernel import KERNELS_VARIABLE

    monkeypatch.setenv(KERNELS_VARIABLE, backend)
    runs = []
    for convert in (float, np.float64):
        c = PIDController(kp=2.0, ki=0.5, kd=0.1, dt=0.01, limits=Limits(-1.0, 1.0))
        rng = np.random.default_rng(0)
        out = []
        for k in range(200):
            y, r = convert(rng.normal(0.0, 0.5)), convert(np.sin(0.05 * k))
            if k % 50 == 49:
                c.track(y, r, convert(0.25))
                out.append((c.internals.applied, *c.internals))
            else:
                out.append((c.step(y, r), *c.internals))
        runs.append(out)
        assert all(type(x) is float for x in c.internals[:5]), [type(x) for x in c.internals]
    assert np.array(runs[0]).tobytes() == np.array(runs[1]).tobytes()
