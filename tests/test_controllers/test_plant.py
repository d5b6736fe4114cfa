import math

import numpy as np
import pytest
from scipy import signal

from controllers import DiscretePlant, ModelError

from .cases import CS1_MM, CS2


def test_case_study_2_nmss_matrices_equal_the_printed_ones():
    # Paper sec. 5.2.
    A_m, B_m, C_m = CS2.nmss_matrices()
    np.testing.assert_array_equal(
        A_m,
        [
            [1.9, -1.15, 0.225, -0.4, 0.03],
            [1, 0, 0, 0, 0],
            [0, 1, 0, 0, 0],
            [0, 0, 0, 0, 0],
            [0, 0, 0, 1, 0],
        ],
    )
    np.testing.assert_array_equal(B_m, [[1], [0], [0], [1], [0]])
    np.testing.assert_array_equal(C_m, [[1, 0, 0, 0, 0]])


def test_case_study_2_minimal_matrices_equal_the_printed_ones():
    # Paper sec. 5.1, eqs. (18)-(19).
    A_p, B_p, C_p = CS2.canonical_matrices()
    np.testing.assert_array_equal(A_p, [[1.9, -1.15, 0.225], [1, 0, 0], [0, 1, 0]])
    np.testing.assert_array_equal(B_p, [[1], [0], [0]])
    np.testing.assert_array_equal(C_p, [[1, -0.4, 0.03]])


@pytest.mark.parametrize("n,m", [(1, 1), (2, 4), (4, 2), (7, 7)])
def test_nmss_realization_reproduces_the_difference_equation(n, m):
    rng = np.random.default_rng(n * 10 + m)
    a = 0.3 * rng.standard_normal(n)
    b = np.concatenate(([1.0], 0.3 * rng.standard_normal(m - 1)))
    plant = DiscretePlant(a=a, b=b, dt=0.1)
    A, B, C = plant.nmss_matrices()
    assert A.shape == (n + m - 1, n + m - 1)
    u = rng.standard_normal(60)
    # Second method: the difference equation (1) by scipy's lfilter (one-sample delay).
    y_ref = signal.lfilter(np.concatenate(([0.0], b)), np.concatenate(([1.0], a)), u)
    x = np.zeros(n + m - 1)
    y = []
    for uk in u:
        y.append(float((C @ x)[0]))
        x = A @ x + B[:, 0] * uk
    np.testing.assert_allclose(y, y_ref, atol=1e-12)


def test_input_delay_shifts_the_response():
    plant = DiscretePlant(a=[-0.5], b=[2.0], dt=0.01, input_delay=2)
    assert plant.delayed_b == (0.0, 0.0, 2.0)
    w = np.array([0.1, 1.0])
    base = DiscretePlant(a=[-0.5], b=[2.0], dt=0.01)
    np.testing.assert_allclose(
        plant.frequency_response(w), base.frequency_response(w) * np.exp(-2j * w)
    )


def test_transfer_function_matches_frequency_response():
    w = np.linspace(0.01, 3.0, 7)
    resp = CS1_MM.transfer_function()(np.exp(1j * w))
    np.testing.assert_allclose(resp, CS1_MM.frequency_response(w), rtol=1e-10)


@pytest.mark.parametrize(
    "kwargs,needle",
    [
        ({"a": [0.5], "b": [0.0, 1.2], "dt": 1.0}, "b[0] (b1) must be non-zero"),
        ({"a": [], "b": [1.0], "dt": 1.0}, "a must hold at least one coefficient"),
        ({"a": [0.5], "b": [], "dt": 1.0}, "b must hold at least one coefficient"),
        ({"a": [math.nan], "b": [1.0], "dt": 1.0}, "a must be finite"),
        ({"a": [0.5], "b": [math.inf], "dt": 1.0}, "b must be finite"),
        ({"a": [0.5], "b": [1.0], "dt": 0.0}, "dt must be a positive finite"),
        ({"a": [0.5], "b": [1.0], "dt": 1.0, "input_delay": -1}, "input_delay must be >= 0"),
        ({"a": [0.5], "b": [1.0], "dt": 1.0, "input_delay": 1.5}, "whole number"),
        ({"a": ["x"], "b": [1.0], "dt": 1.0}, "a must be a sequence of numbers"),
    ],
)
def test_bad_plants_are_refused_with_the_value_and_the_rule(kwargs, needle):
    with pytest.raises(ModelError) as info:
        DiscretePlant(**kwargs)
    assert needle in str(info.value)
    assert isinstance(info.value, ValueError)


# --- from_control: the documented conversion rules -----------------------------------------


def test_from_control_normalizes_by_the_leading_denominator_coefficient():
    import control

    # 2 / (2 z - 1) = 1 z^-1 / (1 - 0.5 z^-1): a_i = D_i / D_0, b = N / D_0.
    plant = DiscretePlant.from_control(control.tf([2.0], [2.0, -1.0], 0.1))
    assert plant.a == pytest.approx((-0.5,))
    assert plant.b == pytest.approx((1.0,))
    assert plant.input_delay == 0


def test_from_control_zero_threshold_is_relative_to_the_largest_coefficient():
    import control

    # N = 1e-8 z^2 + 1000 z - 500: the head 1e-8 is below 1e-10 * 1000, so zero; the plant
    # is strictly proper with b = (1000, -500) / D_0.
    big = control.tf([1e-8, 1000.0, -500.0], [1.0, -0.5, 0.1], 1.0)
    plant = DiscretePlant.from_control(big)
    assert plant.b == pytest.approx((1000.0, -500.0))
    # N = 1e-12 z + 1e-3: the head is 1e-9 of the largest, above the threshold: a real
    # (tiny) direct feedthrough, refused.
    small = control.tf([1e-12, 1e-3], [1.0, -0.5], 1.0)
    with pytest.raises(ModelError, match="direct feedthrough"):
        DiscretePlant.from_control(small)


def test_from_control_refuses_an_unspecified_timebase():
    import control

    sys = control.tf([1.0], [1.0, -0.5], None)  # dt = None: neither continuous nor discrete
    for dt in (None, 0.1):
        with pytest.raises(ModelError, match=r"timebase is unspecified \(dt = None\)"):
            DiscretePlant.from_control(sys, dt)


def test_from_control_messages_state_the_rule():
    import control

    with pytest.raises(ModelError, match=r"^a continuous-time system needs dt \(s\)"):
        DiscretePlant.from_control(control.tf([1.0], [1.0, 1.0]))
    with pytest.raises(ModelError, match=r"unspecified \(dt = True\); pass dt$"):
        DiscretePlant.from_control(control.tf([1.0], [1.0, -0.5], True))
    with pytest.raises(ModelError, match=r"^the numerator is zero: the plant has no input$"):
        DiscretePlant.from_control(control.tf([0.0], [1.0, -0.5], 1.0))
    # (z - 0.5) / (z - 0.2): numerator and denominator both of degree 1.
    with pytest.raises(ModelError, match=r"numerator of degree 1, denominator of degree 1\)$"):
        DiscretePlant.from_control(control.tf([1.0, -0.5], [1.0, -0.2], 1.0))


def test_plant_fields_are_normalized_to_float_dt_and_int_delay():
    # Documented types: dt a float of seconds, input_delay whole samples (an int).
    plant = DiscretePlant(a=[-0.5], b=[1.0], dt=1, input_delay=2.0)
    assert type(plant.dt) is float and plant.dt == 1.0
    assert type(plant.input_delay) is int and plant.input_delay == 2
    assert plant.delayed_b == (0.0, 0.0, 1.0)
    with pytest.raises(ModelError, match=r"^dt must be a number of seconds; got dt = 'soon'"):
        DiscretePlant(a=[-0.5], b=[1.0], dt="soon")


def test_from_control_refuses_an_object_that_is_not_a_python_control_system():
    with pytest.raises(
        ModelError,
        match=r"^from_control takes a python-control TransferFunction or StateSpace; got list$",
    ):
        DiscretePlant.from_control([1.0, -0.5])


def test_from_control_refuses_a_mimo_system_naming_its_inputs_and_outputs():
    import control

    two_inputs = control.ss([[0.5]], [[1.0, 2.0]], [[1.0]], [[0.0, 0.0]], 0.1)
    with pytest.raises(
        ModelError,
        match=r"^the plant must be SISO \(one input, one output\); got 2 inputs and 1 outputs$",
    ):
        DiscretePlant.from_control(two_inputs)
    two_outputs = control.ss([[0.5]], [[1.0]], [[1.0], [2.0]], [[0.0], [0.0]], 0.1)
    with pytest.raises(ModelError, match=r"got 1 inputs and 2 outputs$"):
        DiscretePlant.from_control(two_outputs)


def test_from_control_discretizes_a_continuous_system_by_zero_order_hold():
    import control

    # 1 / (s + 1) held over dt: (1 - e^-dt) / (z - e^-dt), so a1 = -e^-dt, b1 = 1 - e^-dt.
    dt = 0.1
    plant = DiscretePlant.from_control(control.tf([1.0], [1.0, 1.0]), dt)
    assert plant.a == pytest.approx((-math.exp(-dt),), rel=1e-12)
    assert plant.b == pytest.approx((1.0 - math.exp(-dt),), rel=1e-12)
    assert plant.dt == dt and plant.input_delay == 0


def test_from_control_takes_the_given_dt_when_it_agrees_or_the_system_has_none():
    import control

    sys = control.tf([1.0], [1.0, -0.5], 0.1)
    # Within 1e-9 relative the given dt agrees; the system's own dt is kept.
    assert DiscretePlant.from_control(sys, 0.1 * (1 + 1e-10)).dt == 0.1
    with pytest.raises(
        ModelError, match=r"^the system's sample time dt = 0.1 s disagrees with dt = 0.2 s$"
    ):
        DiscretePlant.from_control(sys, 0.2)
    with pytest.raises(ModelError, match="disagrees"):
        DiscretePlant.from_control(sys, 0.1 * (1 + 1e-8))
    # dt = True (discrete, unspecified): the given dt, as a float.
    plant = DiscretePlant.from_control(control.tf([1.0], [1.0, -0.5], True), 0.25)
    assert type(plant.dt) is float and plant.dt == 0.25


def test_from_control_drops_the_trailing_zeros_of_a_shared_factor_of_z():
    import control

    # z / (z^2 - 0.5 z) = 1 / (z - 0.5): a = (-0.5, 0) and b = (1, 0) lose their tails.
    plant = DiscretePlant.from_control(control.tf([1.0, 0.0], [1.0, -0.5, 0.0], 1.0))
    assert plant.a == (-0.5,) and plant.b == (1.0,) and plant.input_delay == 0
    # (z + 0.5) / (z^2 (z - 0.5)) = z^-2 (1 + 0.5 z^-1) / (1 - 0.5 z^-1): the extra sample of
    # relative degree is the input delay, and only a's zero tail is dropped.
    delayed = DiscretePlant.from_control(control.tf([1.0, 0.5], [1.0, -0.5, 0.0, 0.0], 1.0))
    assert delayed.a == (-0.5,) and delayed.b == (1.0, 0.5) and delayed.input_delay == 1


def test_from_control_converts_a_state_space_system():
    import control

    # x(k+1) = 0.5 x + u, y = 2 x: G(z) = 2 / (z - 0.5), so a = (-0.5,) and b = (2,).
    plant = DiscretePlant.from_control(control.ss([[0.5]], [[1.0]], [[2.0]], [[0.0]], 0.1))
    assert plant.a == pytest.approx((-0.5,), abs=1e-14)
    assert plant.b == pytest.approx((2.0,), abs=1e-14)
    assert plant.dt == 0.1 and plant.input_delay == 0


def test_from_control_names_an_improper_plant_and_a_feedthrough():
    import control

    # (z^2 + 1) / (z - 0.5): numerator of degree 2 above the denominator's 1.
    with pytest.raises(
        ModelError,
        match=r"; got relative degree -1 \(improper: numerator of degree 2, denominator of "
        r"degree 1\)$",
    ):
        DiscretePlant.from_control(control.tf([1.0, 0.0, 1.0], [1.0, -0.5], 1.0))
    with pytest.raises(
        ModelError,
        match=r"^eq\. \(1\) needs a strictly proper plant \(y\(k\+1\) from u\(k\) at the latest\); "
        r"got relative degree 0 \(direct feedthrough: ",
    ):
        DiscretePlant.from_control(control.tf([1.0, -0.5], [1.0, -0.2], 1.0))


def test_plant_coefficients_are_normalized_to_tuples_of_floats():
    # A frozen dataclass a user hashes and compares: a list of ints gives the canonical plant.
    plant = DiscretePlant(a=[-1, 0.25], b=np.array([2, 1]), dt=0.1)
    assert plant.a == (-1.0, 0.25) and all(type(v) is float for v in plant.a)
    assert plant.b == (2.0, 1.0) and all(type(v) is float for v in plant.b)
    assert plant == DiscretePlant(a=(-1.0, 0.25), b=(2.0, 1.0), dt=0.1)
    assert hash(plant) == hash(DiscretePlant(a=(-1.0, 0.25), b=(2.0, 1.0), dt=0.1))


def test_transfer_function_is_in_the_lowest_powers_of_z_with_the_plant_dt():
    # b longer than a: G(z) = z^-1 (1 + 0.5 z^-1 + 0.2 z^-2) / (1 - 0.5 z^-1)
    # = (z^2 + 0.5 z + 0.2) / (z^3 - 0.5 z^2): three poles, 0, 0 and 0.5, and two zeros.
    plant = DiscretePlant(a=[-0.5], b=[1.0, 0.5, 0.2], dt=0.02)
    tf = plant.transfer_function()
    assert tf.dt == 0.02
    np.testing.assert_allclose(np.sort(tf.poles().real), [0.0, 0.0, 0.5], atol=1e-7)
    assert tf.zeros().size == 2
    z = np.exp(1j * np.array([0.3, 1.1]))
    expected = (z**2 + 0.5 * z + 0.2) / (z**3 - 0.5 * z**2)
    np.testing.assert_allclose(tf(z), expected, rtol=1e-12)
