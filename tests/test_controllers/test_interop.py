"""python-control in and out (issue 15, item 2): plants from and to python-control systems,
controllers and loops as python-control state spaces, with the project's sign convention."""

import math

import numpy as np
import pytest

from controllers import (
    DiscretePlant,
    InternalModel,
    Limits,
    ModelError,
    PIDController,
    PlugInRepetitiveController,
    analyse_loop,
    loop_to_control,
    minimal_controller,
    nmss_controller,
)

from .cases import CS1_D, CS1_M, CS1_MM, CS2, CS2_DC

control = pytest.importorskip("control")

DELAYED = DiscretePlant(a=CS2.a, b=CS2.b, dt=0.5, input_delay=2)
AXIS = DiscretePlant(a=[-1.0], b=[0.001], dt=0.01)  # as in test_baselines


@pytest.mark.parametrize(
    "plant", [CS2, CS1_MM, CS1_M, DELAYED], ids=["cs2", "cs1-mm", "cs1-m", "delay"]
)
def test_plant_round_trips_through_a_transfer_function_and_a_state_space(plant):
    G = plant.to_control()
    assert isinstance(G, control.TransferFunction) and G.dt == plant.dt
    assert DiscretePlant.from_control(G) == plant  # exact: the coefficients are copied
    # Through a state space the coefficients come back with rounding, the delay exactly.
    back = DiscretePlant.from_control(control.ss(G))
    assert back.input_delay == plant.input_delay and back.dt == plant.dt
    np.testing.assert_allclose(back.a, plant.a, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(back.b, plant.b, rtol=1e-9, atol=1e-15)


def test_a_continuous_plant_is_discretized_by_zero_order_hold():
    # ZOH of 1/(s(s+1)) at T, by hand: G(z) = ((T - 1 + E) z + (1 - E - T E)) / ((z - 1)(z - E)),
    # E = exp(-T); so a = (-(1 + E), E), b = (T - 1 + E, 1 - E - T E), no extra delay.
    T = 0.01
    E = math.exp(-T)
    b = (T + math.expm1(-T), -math.expm1(-T) - T * E)  # expm1: no cancellation at small T
    for sys in (control.c2d(control.tf([1], [1, 1, 0]), T), control.tf([1], [1, 1, 0])):
        p = DiscretePlant.from_control(sys, dt=T)
        assert p.dt == T and p.input_delay == 0
        np.testing.assert_allclose(p.a, (-(1 + E), E), rtol=1e-12)
        np.testing.assert_allclose(p.b, b, rtol=1e-9)
    p = DiscretePlant.from_control(control.ss(control.tf([1], [1, 1, 0])), dt=T)
    np.testing.assert_allclose(p.b, b, rtol=1e-9)


def test_leading_numerator_zeros_are_the_input_delay():
    # G = z^-3 (2 - z^-1) / (1 - 0.5 z^-1) = (2 z - 1) / (z^3 (z - 0.5)) with dt unspecified.
    G = control.tf([2.0, -1.0], [1.0, -0.5, 0.0, 0.0, 0.0], True)
    p = DiscretePlant.from_control(G, dt=0.1)
    assert p == DiscretePlant(a=[-0.5], b=[2.0, -1.0], dt=0.1, input_delay=2)


@pytest.mark.parametrize(
    "sys,dt,needle",
    [
        ("not a system", None, "takes a python-control TransferFunction or StateSpace; got str"),
        (control.tf([[[1]], [[1]]], [[[1, 0.5]], [[1, 0.5]]], 1.0), None, "must be SISO"),
        (control.tf([1], [1, 0.5], 0.1), 0.2, "dt = 0.1 s disagrees with dt = 0.2 s"),
        (control.tf([1, 0, 0], [1, 0.5], 0.1), None, "relative degree -1 (improper"),
        (control.tf([1, 0], [1, 0.5], 0.1), None, "relative degree 0 (direct feedthrough"),
        (control.tf([1], [1, 1]), None, "continuous-time system needs dt"),
        (control.tf([1], [1, 0.5], True), None, "sample time is unspecified"),
        (control.tf([0], [1, 0.5], 0.1), None, "the numerator is zero"),
    ],
)
def test_systems_that_are_not_a_plant_of_eq_1_are_refused_with_the_rule(sys, dt, needle):
    with pytest.raises(ModelError) as info:
        DiscretePlant.from_control(sys, dt=dt)
    assert needle in str(info.value)


def _controllers():
    cs1 = InternalModel(period=200, harmonics=(1, 2), dc=True, realization="modal")
    pid = PIDController(kp=200.0, ki=400.0, kd=2.0, dt=0.01)
    return [
        ("nmss-exact cs2", CS2, nmss_controller(CS2, CS2_DC)),
        ("nmss-paper cs2", CS2, nmss_controller(CS2, CS2_DC, variant="paper")),
        ("minimal cs2", CS2, minimal_controller(CS2, CS2_DC)),
        ("nmss-exact delay", DELAYED, nmss_controller(DELAYED, CS2_DC)),
        ("minimal delay", DELAYED, minimal_controller(DELAYED, CS2_DC)),
        ("nmss-exact cs1", CS1_MM, nmss_controller(CS1_MM, cs1)),
        ("minimal cs1", CS1_MM, minimal_controller(CS1_MM, CS1_D)),
        ("pid axis", AXIS, pid),
        ("plugin axis", AXIS, PlugInRepetitiveController(pid, period=20, gain=100.0, lead=1)),
    ]


CONTROLLERS = _controllers()


@pytest.mark.parametrize("name,plant,controller", CONTROLLERS, ids=[c[0] for c in CONTROLLERS])
def test_to_control_is_the_unsaturated_controller_from_e_to_u(name, plant, controller):
    C = controller.to_control()
    assert isinstance(C, control.StateSpace) and C.dt == controller.dt
    assert C.input_labels == ["e"] and C.output_labels == ["u"]
    # Second method: python-control's simulation of the system against stepping the
    # controller (unlimited, from rest) on the same errors.
    e = np.random.default_rng(3).standard_normal(150)
    controller.reset()
    stepped = [controller.step(float(x), 0.0) for x in e]
    response = control.forced_response(C, T=np.arange(e.size) * C.dt, U=e)
    np.testing.assert_allclose(
        response.outputs, stepped, rtol=1e-9, atol=1e-9 * np.max(np.abs(stepped))
    )
    controller.reset()


def _assert_same_poles(actual, expected, tol=1e-8):
    """Equal as sets: the characteristic polynomials agree, and each pole away from 0 has its
    partner within ``tol``. The NMSS designs' deadbeat poles, 0 repeated k times, any eigenvalue
    solver scatters by ~eps^(1/k) (up to 0.01 here); the polynomial is well conditioned."""
    actual, expected = np.sort_complex(actual), np.sort_complex(expected)
    assert actual.size == expected.size
    np.testing.assert_allclose(np.poly(actual), np.poly(expected), atol=1e-8)
    for p in expected[np.abs(expected) > 0.05]:
        assert np.min(np.abs(actual - p)) < tol, (p, actual)


@pytest.mark.parametrize(
    "name,plant,controller", CONTROLLERS[:-1], ids=[c[0] for c in CONTROLLERS[:-1]]
)
def test_the_sign_convention_closes_the_loop_of_analyse_loop(name, plant, controller):
    poles = analyse_loop(plant, controller).poles
    # The controller acts on e = y - r: around the plant's transfer function it is positive
    # feedback. python-control converts G to a state space of its own, whose rounding moves
    # the poles of the 7th-order case study 1 model by ~1e-8.
    direct = control.feedback(plant.to_control(), controller.to_control(), sign=1)
    _assert_same_poles(direct.poles(), poles, tol=1e-7)
    # The open loop L = -C G in the negative-feedback convention gives the same loop (through
    # python-control's state space too: case study 1's poles move by 1.3e-9 to 1.4e-8 across
    # the Haswell, Nehalem and Sandybridge OpenBLAS kernels).
    L = loop_to_control(plant, controller)
    assert L.dt == plant.dt and L.input_labels == ["r_minus_y"] and L.output_labels == ["y"]
    _assert_same_poles(control.feedback(L, 1).poles(), poles, tol=1e-7)
    # And it is the loop the simulation runs: the reference step response of feedback(L, 1)
    # is the output y of the simulated loop, unsaturated, from rest.
    controller.reset()
    from controllers import simulate_loop

    sim = simulate_loop(plant, controller, steps=80, reference=1.0, limits=Limits())
    T = control.feedback(L, 1)
    y = control.forced_response(T, T=np.arange(80) * plant.dt, U=np.ones(80)).outputs
    np.testing.assert_allclose(sim.output, y, atol=1e-9 * max(1.0, np.max(np.abs(y))))
    controller.reset()


def test_importing_controllers_does_not_import_python_control():
    import subprocess
    import sys

    code = (
        "import sys, controllers\n"
        "from controllers import DiscretePlant, PIDController, stability_margins\n"
        "print('control' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
