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
        with pytest.raises(TypeError) as info:
            call(measurement, 1.0)
        assert str(info.value).startswith(
            f"a controller step takes real numbers; got measurement = {measurement!r} "
            f"({type(measurement).__name__})"
        )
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


def _nmss(**kw):
    from controllers import nmss_controller

    from .cases import CS2, CS2_DC, CS2_LIMITS

    return nmss_controller(CS2, CS2_DC, limits=kw.pop("limits", CS2_LIMITS), **kw)


@pytest.mark.parametrize("reference", [np.array([1.0]), "1.0", None])
def test_a_bad_reference_is_named(reference):
    c = _nmss()
    c.step(0.5, 0.0)
    before = c.snapshot()
    for call in (c.step, c.advance):
        with pytest.raises(TypeError) as info:
            call(0.5, reference)
        assert str(info.value).startswith(
            f"a controller step takes real numbers; got reference = {reference!r} "
            f"({type(reference).__name__})"
        )
    assert c.snapshot() == before


def test_advance_takes_numpy_floats_and_ints_as_step_does():
    a, b = _nmss(), _nmss()
    for y, r in ((np.float64(0.25), 0), (1, 2), (np.float32(0.5), np.float64(1.0))):
        assert a.advance(y, r) == b.advance(float(y), float(r))
        assert a.step(y, r) == b.step(float(y), float(r)) and a.internals == b.internals


def test_limits_are_floats_and_must_be_ordered():
    from controllers import ConfigurationError, Limits

    limits = Limits(-1, np.float32(0.5))
    assert (limits.lower, limits.upper) == (-1.0, 0.5)
    assert type(limits.lower) is float and type(limits.upper) is float
    for lower, upper in ((1.0, 1.0), (2, 1)):
        with pytest.raises(ConfigurationError) as info:
            Limits(lower, upper)
        assert str(info.value) == (
            f"lower limit must be below upper limit; got lower = {float(lower)}, "
            f"upper = {float(upper)}"
        )
    assert [limits.clip(u) for u in (-3.0, -1.0, 0.25, 0.5, 7.0)] == [-1.0, -1.0, 0.25, 0.5, 0.5]
    # integer limits: the saturated command is still a float, as the Internals say
    c = _nmss(limits=Limits(-1, 1))
    applied = c.step(-50.0, 0.0)
    assert applied == 1.0 and type(applied) is float and c.internals.saturated


def test_a_controller_starts_and_resets_with_no_past_and_the_command_nearest_zero():
    from controllers import Internals, Limits

    for limits, held in ((Limits(-2.5, 2.5), 0.0), (Limits(0.5, 2.0), 0.5), (Limits(-3, -1), -1.0)):
        c = _nmss(limits=limits)
        initial = Internals(0.0, held, held, held, 0.0, False, False, 0.0)
        assert c.internals == initial and c.state == (0.0,) * c.state_size
        assert all(type(x) is type(y) for x, y in zip(c.internals, initial, strict=True))
        c.step(0.3, 1.0)
        c.reset()
        assert c.internals == initial and c.state == (0.0,) * c.state_size


def test_the_controller_is_configured_as_asked():
    from controllers import ConfigurationError, PIDController

    from .cases import CS2

    assert _nmss().dt == CS2.dt and PIDController(kp=1.0, dt=0.01).dt == 0.01
    with pytest.raises(ConfigurationError) as info:
        PIDController(kp=1.0, dt=0.01, on_nonfinite="ignore")
    assert str(info.value) == "on_nonfinite 'ignore' is unknown; known: raise, hold"
    with pytest.raises(ConfigurationError) as info:
        _nmss(limits=(-1.0, 1.0))
    assert str(info.value) == "limits must be a Limits; got (-1.0, 1.0)"


def test_the_kernel_is_named_after_the_controller(monkeypatch):
    import linecache

    from controllers import PIDController
    from controllers.kernel import KERNELS_VARIABLE

    monkeypatch.setenv(KERNELS_VARIABLE, "python")  # the Python kernel, with a file name
    for c in (_nmss(), PIDController(kp=1.0, dt=0.01)):
        filename = c.kernel.__code__.co_filename
        assert filename.startswith(f"<{type(c).__name__} kernel ")
        assert "".join(linecache.getlines(filename)) == c.kernel_source


def test_track_with_the_controllers_own_command_is_a_step():
    # Tracking the command the controller itself applies keeps the same memory as stepping
    # it: the same state and the same signals, saturated or not.
    stepped, tracked = _nmss(), _nmss()
    saturated = 0
    for k in range(60):
        y, r = 0.2 * np.sin(0.3 * k), 0.1 * k
        applied = stepped.step(y, r)
        tracked.track(y, r, applied)
        assert tracked.internals == stepped.internals and tracked.state == stepped.state
        saturated += stepped.internals.saturated
    assert 0 < saturated < 60


def test_flags_and_values_round_trip_through_snapshot_and_resume():
    from controllers import Internals

    c = _nmss(on_nonfinite="hold")
    for _ in range(20):
        c.step(-5.0, 0.0)  # saturated
    c.step(float("nan"), 0.0)  # a fault
    assert c.internals.saturated and c.internals.fault
    snap, state, last = c.snapshot(), c.state, c.internals
    c.step(0.1, 0.0)
    c.restore(snap)
    assert c.internals == last and c.state == state
    assert type(c.internals.saturated) is bool and type(c.internals.fault) is bool
    c.resume(list(state), last._replace(saturated=np.True_, fault=np.True_))
    assert c.internals == last and isinstance(c.internals, Internals)
    assert type(c.internals.saturated) is bool and type(c.internals.fault) is bool


def test_a_subclass_with_its_own_step_is_advanced_through_it():
    from controllers import PIDController

    class Counted(PIDController):
        def step(self, measurement, reference):
            self.calls = getattr(self, "calls", 0) + 1
            return super().step(measurement, reference)

    class OwnAdvance(Counted):  # its own step and its own advance: both kept
        def step(self, measurement, reference):
            return super().step(measurement, reference)

        def advance(self, measurement, reference):
            return "own"

    c, plain = Counted(kp=2.0, ki=1.0, dt=0.01), PIDController(kp=2.0, ki=1.0, dt=0.01)
    assert c.advance(0.1, 1.0) == plain.advance(0.1, 1.0) and c.calls == 1
    assert OwnAdvance(kp=1.0, dt=0.01).advance(0.1, 1.0) == "own"


def test_to_control_is_the_state_space_as_a_python_control_system():
    # Second method: python-control's response of the system to an error sequence is the
    # unsaturated command that stepping the kernel gives.
    import control

    c = _nmss()
    system = c.to_control()
    for got, want in zip(control.ssdata(system), c.state_space(), strict=True):
        np.testing.assert_array_equal(got, want)
    assert system.dt == c.dt and system.input_labels == ["e"] and system.output_labels == ["u"]
    e = np.sin(0.7 * np.arange(30)) + 0.5
    s, commands = [0.0] * c.state_size, []
    for ek in e:
        commands.append(c.kernel(s, float(ek), -np.inf, np.inf, False).command)
    response = control.forced_response(system, T=np.arange(30) * c.dt, U=e)
    np.testing.assert_allclose(response.outputs, commands, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("method", ["step", "advance"])
def test_a_bool_is_refused_beside_a_float(method):
    """A bool measurement or reference is refused even where the difference is a float
    (True - 0.5), the state unchanged."""
    from controllers import nmss_controller

    from .cases import CS2, CS2_DC, CS2_LIMITS

    c = nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS)
    c.step(0.1, 0.0)
    before = c.snapshot()
    for args in ((True, 0.5), (0.5, False), (np.bool_(True), 0.5)):
        with pytest.raises(TypeError, match="bool"):
            getattr(c, method)(*args)
    assert c.snapshot().values == before.values
    assert c.step(1.0, 0.5) == c.internals.applied  # floats step as ever


def test_the_held_step_keeps_u_tilde_the_command_plus_the_estimate():
    """When even the model's prediction would overflow the state, the held step's signals
    keep eq. (2)'s u~ = u + mu^ (the command held, the estimate as it was)."""
    from controllers import nmss_controller

    from .cases import CS2, CS2_DC, CS2_LIMITS

    c = nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS, on_nonfinite="hold")
    for k in range(30):
        c.step(0.3 * math.sin(0.2 * k), 1.0)
    c.resume(c.state, c.internals._replace(predicted_error=1.7e308))
    c.step(math.nan, 1.0)
    i = c.internals
    assert i.fault and i.disturbance_estimate != 0.0
    assert i.u_tilde == i.command + i.disturbance_estimate
