"""The plug-in repetitive controller (controllers.plugin_rc) sample by sample, against the
module docstring's equations written out in numpy, and its options, snapshots and
non-finite policy."""

import math
import re

import numpy as np
import pytest

from controllers import (
    ConfigurationError,
    Internals,
    Limits,
    NonFiniteCommandError,
    PIDController,
    PlugInRepetitiveController,
    Snapshot,
)

KP, KI, DT = 2.0, 50.0, 0.01


def _pid(limits=Limits(), tracking_gain=1.0):
    return PIDController(kp=KP, ki=KI, dt=DT, limits=limits, tracking_gain=tracking_gain)


def _by_hand(samples, *, N, kr, m, q, limits, inner_limits, tracking=False):
    """The module docstring step by step: e(k) = y(k) - r(k),
    v(k) = sum_i q_i [v(k-N+i-h) - kr e(k-N+m+i-h)], u = u_fb + v, u_act = clip(u) (or the
    applied command when tracking), and the memory keeps u_act - u_fb when saturated. The
    inner PID of pid.py: u_fb = -(Kp e + I), I(k+1) = I + Ki dt e - Kt (u_fb,act - u_fb), its
    actuator share clipped to its own limits (when tracking: pinned to u_act - v).
    Per sample: the 8 internals, with mu^ = -v (u = u_fb - mu^)."""
    h = len(q) // 2
    V, E, integral, out = {}, {}, 0.0, []
    for k, sample in enumerate(samples):
        y, r = sample[:2]
        e = y - r
        E[k] = e
        v = sum(
            qi * (V.get(k - N + i - h, 0.0) - kr * E.get(k - N + m + i - h, 0.0))
            for i, qi in enumerate(q)
        )
        u_fb = -(KP * e + integral)
        inner_applied = sample[2] - v if tracking else inner_limits.clip(u_fb)
        integral += KI * DT * e - (inner_applied - u_fb)
        u = u_fb + v
        ua = sample[2] if tracking else limits.clip(u)
        V[k] = ua - u_fb if ua != u else v
        out.append((e, u, ua, u, -v, ua != u, False, e))
    return out


def _samples(n, seed=2):
    rng = np.random.default_rng(seed)
    y = 0.4 * rng.standard_normal(n)
    r = 0.3 * np.sin(2 * np.pi * np.arange(n) / 7)  # a reference: e = y - r, not y
    return [(float(a), float(b)) for a, b in zip(y, r, strict=True)]


@pytest.mark.parametrize(
    "N,m,q",
    [
        (10, 0, (0.25, 0.5, 0.25)),  # no lead (the default): e(k-N-h) is read
        (10, 9, (0.25, 0.5, 0.25)),  # the largest lead, m = N - h: e(k) itself is read
        (8, 3, (0.1, 0.2, 0.4, 0.2, 0.1)),
        (4, 3, (1.0,)),  # the shortest period, Q = 1
    ],
)
def test_plugin_rc_steps_are_the_module_equations(N, m, q):
    limits, inner_limits = Limits(-0.6, 0.7), Limits(-0.5, 0.5)
    kw = {} if m == 0 else {"lead": m}
    c = PlugInRepetitiveController(
        _pid(inner_limits), period=N, gain=0.8, q_filter=q, limits=limits, **kw
    )
    samples = _samples(12 * N)
    expected = _by_hand(samples, N=N, kr=0.8, m=m, q=q, limits=limits, inner_limits=inner_limits)
    got = [tuple(c.advance(y, r)) for y, r in samples]
    assert any(g[5] for g in got) and not all(g[5] for g in got)  # saturated at times
    for g, x in zip(got, expected, strict=True):
        assert g[5:7] == x[5:7]
        np.testing.assert_allclose(g[:5] + g[7:], x[:5] + x[7:], rtol=1e-12, atol=1e-12)
    # The internals at rest, after a reset, are those of a controller that saw nothing.
    c.reset()
    assert c.internals == Internals(0.0, 0.0, 0.0, 0.0, 0.0, False, False, 0.0)
    assert [tuple(c.advance(y, r)) for y, r in samples] == got


def test_plugin_rc_tracks_the_applied_command_into_its_memory():
    # Another controller drives the actuator: the memory keeps u_act - u_fb whenever u_act
    # differs from the plug-in RC's own command, and the inner PID tracks u_act - v.
    N, m, q = 10, 2, (0.25, 0.5, 0.25)
    c = PlugInRepetitiveController(_pid(), period=N, gain=0.8, lead=m, limits=Limits(-1, 1))
    rng = np.random.default_rng(4)
    samples = [
        (y, r, float(a)) for (y, r), a in zip(_samples(80), rng.uniform(-1, 1, 80), strict=True)
    ]
    expected = _by_hand(
        samples, N=N, kr=0.8, m=m, q=q, limits=None, inner_limits=None, tracking=True
    )
    for (y, r, a), x in zip(samples, expected, strict=True):
        assert c.track(y, r, a) is None
        np.testing.assert_allclose(tuple(c.internals)[:5], x[:5], rtol=1e-12, atol=1e-12)
        assert c.internals.saturated == x[5]
    with pytest.raises(NonFiniteCommandError, match="the controller state is unchanged"):
        c.track(0.0, 0.0, math.inf)


def test_plugin_rc_without_gain_is_its_inner_controller():
    # kr = 0: the memory stays empty and the commands are the inner PID's.
    c = PlugInRepetitiveController(_pid(), period=10, gain=0.0)
    alone = _pid()
    for y, r in _samples(60):
        assert c.step(y, r) == alone.step(y, r)
    assert c.state_space()[3] == pytest.approx(alone.state_space()[3])


@pytest.mark.parametrize("q", [(0.2, 0.5, 0.3), (0.3, 0.6, 0.3), (0.1, 2.0, 0.1)])
def test_plugin_rc_refuses_an_asymmetric_or_amplifying_q(q):
    with pytest.raises(ConfigurationError, match="symmetric, of odd length, summing to at most 1"):
        PlugInRepetitiveController(_pid(), period=10, gain=1.0, q_filter=q)


def test_plugin_rc_accepts_a_q_summing_to_one_up_to_rounding():
    c = PlugInRepetitiveController(_pid(), period=10, gain=1.0, q_filter=(0.0, 1.0 + 1e-12, 0.0))
    assert c.q == [0.0, 1.0 + 1e-12, 0.0]


@pytest.mark.parametrize(
    "kwargs,needle",
    [
        ({"lead": -1}, "[0, 9]"),
        ({"lead": 1.5}, "[0, 9]"),
        ({"lead": 10, "q_filter": (1.0,)}, "[0, 9]"),  # h = 0: below the period still
    ],
)
def test_plugin_rc_lead_must_be_a_whole_number_below_the_period(kwargs, needle):
    with pytest.raises(ConfigurationError, match=re.escape(needle)):
        PlugInRepetitiveController(_pid(), period=10, gain=1.0, **kwargs)


def test_plugin_rc_state_space_with_the_largest_lead_is_the_stepped_controller():
    # Second method: x(k+1) = A x + B e, u = C x + D e iterated in numpy against the steps.
    c = PlugInRepetitiveController(_pid(), period=6, gain=0.7, lead=5)
    A, B, C, D = c.state_space()
    x = np.zeros(c.state_size)
    for e in np.random.default_rng(7).standard_normal(40):
        u = float((C @ x)[0] + D[0, 0] * e)
        x = A @ x + B[:, 0] * e
        assert c.step(float(e), 0.0) == pytest.approx(u, rel=1e-12, abs=1e-12)


def _run(c, samples):
    return [(c.step(y, r), tuple(c.internals)) for y, r in samples]


def test_plugin_rc_snapshot_restores_the_memories():
    c = PlugInRepetitiveController(_pid(), period=10, gain=0.8, lead=1, limits=Limits(-1, 1))
    samples = _samples(60)
    fresh = c.snapshot()  # before the first step
    first = _run(c, samples[:30])
    middle = c.snapshot()
    rest = _run(c, samples[30:])
    c.restore(middle)
    assert tuple(c.internals) == first[-1][1]
    assert _run(c, samples[30:]) == rest
    c.restore(fresh)
    assert _run(c, samples[:30]) == first
    c.restore(c.snapshot())  # and again: the restored memories keep their lengths
    assert _run(c, samples[30:]) == rest


def test_a_foreign_plugin_snapshot_is_refused_with_its_owner_named():
    inner = _pid()
    a = PlugInRepetitiveController(inner, period=10, gain=1.0)
    b = PlugInRepetitiveController(inner, period=10, gain=1.0)  # even around the same inner
    with pytest.raises(ConfigurationError, match=r"snapshot of 'PlugInRC#[0-9a-f]+' cannot be"):
        a.restore(b.snapshot())
    with pytest.raises(ConfigurationError, match=r"snapshot of 'tuple' cannot be restored"):
        a.restore((1, 2))
    good = a.snapshot()
    inner_s, v, e, internals = good.values
    with pytest.raises(ConfigurationError, match=r"^plug-in RC snapshot values must be a tuple"):
        a.restore(Snapshot(good.owner, good.values[:3]))
    n = len(e)
    with pytest.raises(ConfigurationError, match=f"snapshot errors must be a tuple of {n}"):
        a.restore(Snapshot(good.owner, (inner_s, v, e[1:], internals)))
    with pytest.raises(ConfigurationError, match=r"snapshot memory\[0\] must be finite"):
        a.restore(Snapshot(good.owner, (inner_s, (math.nan, *v[1:]), e, internals)))


def _overflowing(policy, limits=Limits()):
    """A controller whose memory holds v(k-N..) = 1e308 and e(k-N..) = -1e308: kr e
    overflows, so every step's v(k) is inf."""
    c = PlugInRepetitiveController(
        _pid(), period=10, gain=100.0, limits=limits, on_nonfinite=policy
    )
    c.step(0.1, 0.0)
    inner_s, v, e, internals = c.snapshot().values
    c.restore(
        Snapshot(c.snapshot().owner, (inner_s, (1e308,) * len(v), (-1e308,) * len(e), internals))
    )
    return c


@pytest.mark.parametrize("limits", [Limits(), Limits(-1.0, 1.0)])
def test_a_step_whose_memory_overflows_raises_and_changes_nothing(limits):
    c = _overflowing("raise", limits)
    before = c.snapshot().values
    with pytest.raises(NonFiniteCommandError, match="overflows: non-finite command"):
        c.step(0.1, 0.0)
    assert c.snapshot().values == before


def test_hold_keeps_the_command_and_the_state_when_even_the_last_error_overflows():
    c = _overflowing("hold", Limits(-1.0, 1.0))
    last = c.internals
    before = c.snapshot().values
    assert c.step(0.2, 0.0) == last.applied
    i = c.internals
    assert i.fault and i.applied == i.command == i.u_tilde == last.applied
    assert not i.saturated and i.error == i.predicted_error == last.error
    assert i.disturbance_estimate == 0.0  # no memory output was applied
    assert c.snapshot().values[:3] == before[:3]  # the inner state and the memories
    c.restore(c.snapshot())  # the held step's internals are a valid snapshot's
    c.track(0.2, 0.0, 0.3)  # tracking: the applied command is the one held
    assert c.internals.applied == c.internals.command == 0.3 and c.internals.fault


def test_hold_on_a_fresh_controller_holds_the_command_at_rest():
    # Nothing applied yet: the held command is 0 clipped into the limits.
    for limits, held in ((Limits(-0.5, 0.5), 0.0), (Limits(0.2, 0.5), 0.2)):
        c = PlugInRepetitiveController(
            _pid(), period=10, gain=1.0, limits=limits, on_nonfinite="hold"
        )
        assert c.internals.applied == held
        assert c.step(math.nan, 0.0) == held
        assert c.internals.fault and c.internals.error == 0.0


def test_a_command_near_the_largest_float_is_not_an_overflow():
    # v(k) = 1e308 from the memory, u_fb about 0: u and the memory are finite (their sum
    # is not, which is no reason to refuse the step).
    c = PlugInRepetitiveController(_pid(), period=10, gain=0.0)
    inner_s, v, e, internals = c.snapshot().values
    c.restore(Snapshot(c.snapshot().owner, (inner_s, (1e308,) * len(v), e, internals)))
    assert c.step(0.0, 0.0) == pytest.approx(1e308)
    assert not c.internals.fault


def test_without_gain_and_filter_the_memory_is_an_exact_period_delay():
    # kr = 0, Q = 1: v(k) = v(k-N) exactly, however large the feedback command beside it.
    c = PlugInRepetitiveController(
        PIDController(kp=1e6, dt=DT), period=5, gain=0.0, q_filter=(1.0,)
    )
    inner_s, v, e, internals = c.snapshot().values
    memory = tuple(1e-10 * (k + 1) for k in range(len(v)))
    c.restore(Snapshot(c.snapshot().owner, (inner_s, memory, e, internals)))
    for k in range(15):
        c.step(1.0 + k, 0.0)
    assert c.snapshot().values[1] == memory
