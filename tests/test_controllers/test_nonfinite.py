"""Non-finite values never enter a controller's state (issue 11, item 5).

A measurement of 1e308 is finite, but the step's arithmetic overflows: the command or the
next state would be inf or NaN. The controller's on_nonfinite policy then applies exactly as
to a NaN measurement. Every check compares against a twin controller that never saw the
bad value, or that saw a NaN measurement instead.
"""

import math
import re

import numpy as np
import pytest

from controllers import (
    ConfigurationError,
    DiscretePlant,
    Internals,
    Limits,
    NonFiniteCommandError,
    NonFiniteMeasurementError,
    PIDController,
    PlugInRepetitiveController,
    SimulationError,
    Snapshot,
    minimal_controller,
    nmss_controller,
    simulate_loop,
)

from .cases import CS2, CS2_DC, CS2_LIMITS
from .test_simulation import Stepwise

AXIS = DiscretePlant(a=[-1.0], b=[0.001], dt=0.01)  # as in test_baselines


def _nmss(**kw):
    return nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS, **kw)


def _paper(**kw):
    return nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS, variant="paper", **kw)


def _minimal(**kw):
    return minimal_controller(CS2, CS2_DC, limits=CS2_LIMITS, **kw)


def _pid(**kw):
    return PIDController(kp=200.0, ki=400.0, dt=0.01, limits=Limits(-10, 10), **kw)


def _plugin(**kw):
    inner = PIDController(kp=200.0, ki=400.0, dt=0.01)
    return PlugInRepetitiveController(inner, period=20, gain=100.0, lead=1, **kw)


BUILDERS = {"nmss": _nmss, "paper": _paper, "minimal": _minimal, "pid": _pid, "plugin": _plugin}
WARM = np.sin(0.3 * np.arange(40)) * 0.2  # measurements that leave every state non-zero


def _pair(kind, **kw):
    """Two identical controllers after the same 40 samples."""
    a, b = BUILDERS[kind](**kw), BUILDERS[kind](**kw)
    for y in WARM:
        a.step(float(y), 1.0)
        b.step(float(y), 1.0)
    return a, b


def _same_future(a, b, steps=30):
    """Both controllers give the same commands and internals from here on."""
    for k in range(steps):
        y = 0.1 * math.cos(0.2 * k)
        assert a.step(y, 1.0) == b.step(y, 1.0)
        assert a.internals == b.internals


@pytest.mark.parametrize("kind", sorted(BUILDERS))
def test_an_overflowing_measurement_raises_and_leaves_the_state_alone(kind):
    c, twin = _pair(kind)
    before = c.snapshot().values
    with pytest.raises(NonFiniteCommandError, match=r"measurement = 1e\+308.*overflows") as info:
        c.step(1e308, 1.0)
    if kind != "plugin":  # the hint at the policy, for the linear controllers
        assert str(info.value).endswith(
            "(configure on_nonfinite='hold' to hold the last command instead)"
        )
    assert c.snapshot().values == before
    _same_future(c, twin)


@pytest.mark.parametrize("kind", sorted(BUILDERS))
def test_an_overflowing_measurement_is_held_like_a_missing_one(kind):
    # "hold": the same as a NaN measurement, which the twin gets.
    c, twin = _pair(kind, on_nonfinite="hold")
    held = c.internals.applied
    assert c.step(1e308, 1.0) == held
    assert twin.step(math.nan, 1.0) == held
    assert c.internals.fault and c.internals == twin.internals
    assert _values(c) == _values(twin)
    assert all(math.isfinite(x) for x in _values(c))
    _same_future(c, twin)
    assert not c.internals.fault


@pytest.mark.parametrize("kind", sorted(BUILDERS))
def test_a_nan_reference_is_a_missing_measurement(kind):
    c, twin = _pair(kind)
    before = c.snapshot().values
    with pytest.raises(NonFiniteMeasurementError, match="reference = nan") as info:
        c.step(0.1, math.nan)
    if kind != "plugin":
        assert str(info.value).endswith(
            "the controller state is unchanged "
            "(configure on_nonfinite='hold' to hold the last command instead)"
        )
    assert c.snapshot().values == before
    _same_future(c, twin)
    held, twin = _pair(kind, on_nonfinite="hold")
    assert held.step(0.1, math.nan) == twin.step(math.nan, 1.0)
    assert held.internals == twin.internals and held.internals.fault


def test_a_state_that_would_overflow_with_a_finite_command():
    # kp = 0, ki dt = 10: u = -(I(k) + D(k)) stays finite, but I(k+1) = I(k) + 10 e
    # overflows for e = 1e308. Two samples of e = 0.5 first: u = 0, then -5; I = 10.
    def build(policy):
        c = PIDController(kp=0.0, ki=1000.0, dt=0.01, on_nonfinite=policy)
        c.step(0.5, 0.0)
        c.step(0.5, 0.0)
        return c

    c, twin = build("raise"), build("raise")
    before = c.state
    with pytest.raises(NonFiniteCommandError, match=r"u = -10\.0 or next state .* \[2\]"):
        c.step(1e308, 0.0)
    assert c.state == before
    _same_future(c, twin)
    h = build("hold")
    assert h.step(1e308, 0.0) == -5.0  # the last applied command, held
    assert h.internals.fault and all(math.isfinite(x) for x in h.state)


def test_hold_keeps_the_state_when_even_the_prediction_overflows():
    c = PIDController(kp=2.0, dt=0.01, on_nonfinite="hold")
    c.resume([0.0, 0.0, 0.0], Internals(0.0, 2.0, 2.0, 2.0, 0.0, False, False, 1.7e308))
    # The PID's prediction is its last error, 1.7e308: the step from it overflows (u = -2 e).
    assert c.step(math.nan, 0.0) == 2.0
    assert c.state == (0.0, 0.0, 0.0)
    # The prediction stood in for the error, the last command held (u~ = u + mu^, mu^ = 0).
    assert c.internals == Internals(1.7e308, 2.0, 2.0, 2.0, 0.0, False, True, 1.7e308)


@pytest.mark.parametrize("kind", sorted(BUILDERS))
def test_track_replaces_an_overflowing_measurement_and_refuses_a_nan_command(kind):
    c, twin = _pair(kind)
    before = c.snapshot().values
    with pytest.raises(
        NonFiniteCommandError,
        match=r"applied command must be finite; got nan; the controller state is unchanged$",
    ):
        c.track(0.1, 1.0, math.nan)
    assert c.snapshot().values == before
    c.track(1e308, 1.0, 0.5)
    twin.track(math.nan, 1.0, 0.5)
    assert c.internals == twin.internals and c.internals.fault
    assert c.internals.applied == 0.5
    _same_future(c, twin)


def _flat(values):
    for v in values:
        if isinstance(v, Snapshot):
            yield from _flat(v.values)
        elif isinstance(v, tuple):
            yield from _flat(v)
        else:
            yield float(v)


def _values(c) -> tuple[float, ...]:
    """Every number of a controller's snapshot, without the owners (which name the object)."""
    return tuple(_flat(c.snapshot().values))


def _malformed_linear(c):
    """Snapshots of ``c`` broken one way each, with what the error names."""
    good = c.snapshot()
    n = c.state_size
    v = good.values
    owner = re.escape(f"{type(c).__name__}[{n}]#")  # the controller's kind and size named
    return [
        (_pid().snapshot(), "snapshot of 'PIDController.* cannot be restored into"),
        (Snapshot("someone#1", v), f"^snapshot of 'someone#1' cannot be restored into '{owner}"),
        ((good.owner, v), "^snapshot of 'tuple' cannot be restored into"),  # not a Snapshot
        (Snapshot(good.owner, v[:-1]), f"tuple of {n} states and 8 internals"),
        (Snapshot(good.owner, (*v, 0.0)), f"tuple of {n} states and 8 internals"),
        (Snapshot(good.owner, list(v)), f"tuple of {n} states"),
        (Snapshot(good.owner, (math.nan, *v[1:])), r"snapshot state\[0\] must be finite"),
        (Snapshot(good.owner, (*v[:n], math.inf, *v[n + 1 :])), "internals.error must be finite"),
        (Snapshot(good.owner, ("0.5", *v[1:])), r"snapshot state\[0\] must be a real number"),
        (Snapshot(good.owner, (True, *v[1:])), r"state\[0\] must be a real number"),
        (Snapshot(good.owner, (*v[: n + 5], 1.0, *v[n + 6 :])), "saturated must be a bool"),
        (Snapshot(good.owner, (*v[: n + 7], None)), "predicted_error must be a real number"),
    ]


@pytest.mark.parametrize("kind", ["nmss", "paper", "minimal", "pid"])
def test_a_malformed_snapshot_is_refused_and_changes_nothing(kind):
    c, twin = _pair(kind)
    before = c.snapshot().values
    for snapshot, needle in _malformed_linear(c):
        with pytest.raises(ConfigurationError, match=needle):
            c.restore(snapshot)
        assert c.snapshot().values == before
    _same_future(c, twin)


def test_a_malformed_plugin_snapshot_is_refused_and_changes_nothing():
    c, twin = _pair("plugin")
    good = c.snapshot()
    inner, v, e, internals = good.values
    bad_inner = Snapshot(inner.owner, (math.nan, *inner.values[1:]))
    cases = [
        (_plugin().snapshot(), "cannot be restored into"),
        (Snapshot(good.owner, good.values[:3]), "must be a tuple"),
        (Snapshot(good.owner, (bad_inner, v, e, internals)), r"state\[0\] must be finite"),
        (Snapshot(good.owner, (c.inner.snapshot().owner, v, e, internals)), "cannot be restored"),
        (Snapshot(good.owner, (inner, v[1:], e, internals)), f"memory must be a tuple of {len(v)}"),
        (Snapshot(good.owner, (inner, v, (math.inf, *e[1:]), internals)), "must be finite"),
        (Snapshot(good.owner, (inner, v, e, list(internals))), "internals must be a tuple"),
        (Snapshot(good.owner, (inner, v, e, internals[:-1])), "internals must hold 8 values"),
    ]
    before = good.values
    for snapshot, needle in cases:
        with pytest.raises(ConfigurationError, match=needle):
            c.restore(snapshot)
        assert c.snapshot().values == before
    _same_future(c, twin)


@pytest.mark.parametrize("kind", ["nmss", "minimal", "pid"])
def test_a_malformed_resume_is_refused_and_changes_nothing(kind):
    c, twin = _pair(kind)
    before = c.snapshot().values
    s, last = list(c.state), c.internals
    cases = [
        ((s[:-1], last), f"state must hold {c.state_size} values"),
        ((5.0, last), "state must be a sequence of numbers"),
        (([math.nan, *s[1:]], last), r"state\[0\] must be finite"),
        ((["x", *s[1:]], last), r"state\[0\] must be a real number"),
        ((s, tuple(last)), "internals must be an Internals"),
        ((s, last._replace(applied=math.inf)), "internals.applied must be finite"),
        ((s, last._replace(fault=0)), "internals.fault must be a bool"),
    ]
    for args, needle in cases:
        with pytest.raises(ConfigurationError, match=needle):
            c.resume(*args)
        assert c.snapshot().values == before
    _same_future(c, twin)


@pytest.mark.parametrize("policy", ["raise", "hold"])
def test_the_fused_loop_never_applies_a_non_finite_command(policy):
    # From sample 20 the reference is 1e308: the error -1e308 overflows the NMSS step.
    r = np.where(np.arange(60) < 20, 1.0, 1e308)
    fused, stepped = _nmss(on_nonfinite=policy), _nmss(on_nonfinite=policy)
    clean = simulate_loop(CS2, _nmss(), steps=20, reference=1.0)
    if policy == "raise":
        with pytest.raises(SimulationError, match="sample 20 of 60: the step with") as info:
            simulate_loop(CS2, fused, steps=60, reference=r)
        partial = info.value.partial
        assert partial.applied.size == 20
        np.testing.assert_array_equal(partial.applied, clean.applied)
        with pytest.raises(SimulationError) as again:
            simulate_loop(CS2, Stepwise(stepped), steps=60, reference=r)
        np.testing.assert_array_equal(again.value.partial.applied, partial.applied)
    else:
        res = simulate_loop(CS2, fused, steps=60, reference=r)
        assert np.all(np.isfinite(res.applied)) and np.all(np.isfinite(res.command))
        np.testing.assert_array_equal(res.applied[:20], clean.applied)
        assert np.all(res.applied[20:] == clean.applied[-1])  # held from sample 20 on
        ref = simulate_loop(CS2, Stepwise(stepped), steps=60, reference=r)
        np.testing.assert_array_equal(res.applied, ref.applied)
        np.testing.assert_array_equal(res.output, ref.output)
    # Either way the controller ends as stepping left it, its state finite.
    assert fused.snapshot().values == stepped.snapshot().values
    assert all(math.isfinite(x) for x in fused.state)


ADVANCE_INPUTS = [0.05, math.nan, 1e308, -0.02, math.inf, 0.01]  # finite, missing, overflowing


@pytest.mark.parametrize("policy", ["raise", "hold"])
@pytest.mark.parametrize("kind", sorted(BUILDERS))
def test_advance_is_step_then_internals_on_good_and_bad_measurements(kind, policy):
    # Controller.advance (the environment's one call a sample) against step and internals,
    # sample by sample on a twin: the same internals, the same errors, the same states.
    c, twin = _pair(kind, on_nonfinite=policy)
    for y in ADVANCE_INPUTS:
        try:
            expected, error = (twin.step(y, 1.0), twin.internals), None
        except (NonFiniteCommandError, NonFiniteMeasurementError) as exc:
            expected, error = None, type(exc)
        if error is None:
            got = c.advance(y, 1.0)
            assert got == expected[1] and got.applied == expected[0]
        else:
            with pytest.raises(error):
                c.advance(y, 1.0)
        assert _values(c) == _values(twin)
    _same_future(c, twin)


def test_advance_goes_through_an_instances_own_step():
    # A step wrapped on the instance (instrumentation) is not bypassed by advance.
    c, calls = _nmss(), []
    step = c.step

    def counted(measurement, reference):
        calls.append(measurement)
        return step(measurement, reference)

    c.step = counted
    assert c.advance(0.1, 1.0) == c.internals and calls == [0.1]


def test_the_plugins_inner_controller_signals_no_fault_on_good_samples():
    # The plug-in RC steps its inner controller aside and commits it: a good sample is no
    # fault for the inner controller either; a missing one is the plug-in's own fault.
    c = _plugin(on_nonfinite="hold")
    for y in WARM:
        c.step(float(y), 1.0)
        assert not c.inner.internals.fault and not c.internals.fault
    c.step(math.nan, 1.0)
    assert c.internals.fault
