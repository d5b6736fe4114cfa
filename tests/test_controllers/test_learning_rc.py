"""The plug-in RC on the loop's reference (controllers.learning_rc) sample by sample, against
the module docstring's equations written out with a separate inner PID and learning filter;
its Q filter, its learning gain's rule, its options, snapshots and non-finite policy."""

import math

import numpy as np
import pytest

from controllers import (
    ConfigurationError,
    DesignError,
    DiscretePlant,
    Limits,
    NonFiniteMeasurementError,
    PIDController,
)
from controllers.feedforward import FeedforwardController, VelocityFeedforward, ZPETCFeedforward
from controllers.learning_rc import (
    ReferenceRepetitiveController,
    closed_loop_plant,
    learning_factor,
    learning_gain,
    lowpass_q,
)

MP = DiscretePlant(a=(-1.6, 0.6), b=(2e-4, 1e-4), dt=0.01)  # as in test_feedforward
NMP = DiscretePlant(a=(-1.8, 0.8), b=(0.01, 0.01, -0.0075), dt=0.01, input_delay=1)


def _pid(policy="raise"):
    return PIDController(kp=250.0, ki=1200.0, dt=0.01, limits=Limits(-10, 10), on_nonfinite=policy)


def _by_hand(samples, *, N, kr, m, q, plant=MP, tracking=False):
    """The module docstring step by step: e(k) = y(k) - r(k); Le = L e by a separate ZPETC of
    the closed loop (Le(k - p) known at step k); v(k) = sum_i q_i [v(k-N+i-h) -
    kr Le(k-N+i-h+m)]; a separate PID steps on y - (r + v); while it saturates the memory
    keeps only its Q-filtered part. Per sample: the 8 internals."""
    inner = _pid()
    L = ZPETCFeedforward(closed_loop_plant(plant, _pid()))
    p, h = L.preview, len(q) // 2
    V, LE, E, out = {}, {}, {}, []
    for k, sample in enumerate(samples):
        y, r = sample[:2]
        e = y - r
        E[k] = e
        LE[k - p] = L.step([E.get(t, 0.0) for t in range(k - p, k + 1)])
        held = sum(qi * V.get(k - N + i - h, 0.0) for i, qi in enumerate(q))
        learned = -sum(qi * kr * LE.get(k - N + i - h + m, 0.0) for i, qi in enumerate(q))
        v = held + learned
        if tracking:
            inner.track(y, r + v, sample[2])
        else:
            inner.step(y, r + v)
        i = inner.internals
        V[k] = held if i.saturated else v
        out.append((e, i.command, i.applied, i.u_tilde, 0.0, i.saturated, i.fault, e, V[k]))
    return out


def _samples(n, seed=2, amplitude=0.05):
    rng = np.random.default_rng(seed)
    y = amplitude * rng.standard_normal(n)
    r = 0.03 * np.sin(2 * np.pi * np.arange(n) / 9)  # a reference: e = y - r, not y
    return [(float(a), float(b)) for a, b in zip(y, r, strict=True)]


def _check(got, expected):
    for g, x in zip(got, expected, strict=True):
        assert g[5:7] == x[5:7]
        np.testing.assert_allclose(g[:5] + g[7:], x[:5] + x[7:], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(
    "plant,N,m,q",
    [
        (MP, 12, 0, (0.25, 0.5, 0.25)),
        (MP, 12, 1, (0.1, 0.2, 0.4, 0.2, 0.1)),
        (NMP, 10, 2, (0.25, 0.5, 0.25)),  # a kept zero: a preview of 3
    ],
)
def test_reference_rc_steps_are_the_module_equations(plant, N, m, q):
    kw = {} if m == 0 else {"lead": m}  # no lead by default
    c = ReferenceRepetitiveController(_pid(), plant, period=N, gain=0.6, q_filter=q, **kw)
    samples = _samples(10 * N)
    expected = _by_hand(samples, N=N, kr=0.6, m=m, q=q, plant=plant)
    got = []
    for y, r in samples:
        ua = c.step(y, r)
        assert ua == c.internals.applied
        got.append((*c.internals, c.learned_reference))
    assert any(g[5] for g in got) and not all(g[5] for g in got)  # saturated at times
    _check(got, expected)
    c.reset()
    assert c.internals == _pid().internals and c.learned_reference == 0.0
    assert [(*c.advance(y, r), c.learned_reference) for y, r in samples] == got


def test_reference_rc_with_the_largest_lead_reads_the_newest_filtered_error():
    # lead = N - h - p: the tap of q_2h reads Le(k - p), the filter's output of this step.
    q = (0.25, 0.5, 0.25)
    p = ZPETCFeedforward(closed_loop_plant(MP, _pid())).preview
    N, m = 8, 8 - 1 - p
    c = ReferenceRepetitiveController(_pid(), MP, period=N, gain=0.05, lead=m, q_filter=q)
    samples = _samples(80)
    expected = _by_hand(samples, N=N, kr=0.05, m=m, q=q)
    _check([(*c.advance(y, r), c.learned_reference) for y, r in samples], expected)
    with pytest.raises(ConfigurationError, match=rf"lead must be a whole number in \[0, {m}\]"):
        ReferenceRepetitiveController(_pid(), MP, period=N, gain=0.05, lead=m + 1, q_filter=q)


def test_reference_rc_tracks_the_applied_command():
    N, m, q = 12, 1, (0.25, 0.5, 0.25)
    c = ReferenceRepetitiveController(_pid(), MP, period=N, gain=0.6, lead=m, q_filter=q)
    rng = np.random.default_rng(8)
    samples = [
        (y, r, float(a)) for (y, r), a in zip(_samples(100), rng.uniform(-12, 12, 100), strict=True)
    ]
    expected = _by_hand(samples, N=N, kr=0.6, m=m, q=q, tracking=True)
    got = []
    for y, r, a in samples:
        assert c.track(y, r, a) is None
        got.append((*c.internals, c.learned_reference))
    assert any(g[5] for g in got)
    _check(got, expected)


def test_reference_rc_holds_on_a_non_finite_measurement_when_its_inner_does():
    # The inner's policy: raise (nothing changes), or the last error stands in, fault flagged.
    c = ReferenceRepetitiveController(_pid(), MP, period=12, gain=0.6, q_filter=(1.0,))
    c.step(0.01, 0.0)
    before = c.snapshot().values
    with pytest.raises(NonFiniteMeasurementError, match="the controller state is unchanged"):
        c.step(math.nan, 0.0)
    assert c.snapshot().values == before
    held = ReferenceRepetitiveController(_pid("hold"), MP, period=12, gain=0.6, q_filter=(1.0,))
    held.step(0.01, 0.0)
    last = held.internals.applied
    assert held.step(math.nan, 0.0) == last  # the inner PID holds its command
    assert held.internals.fault and held.internals.error == 0.01
    held.track(math.nan, 0.0, 1.0)
    assert held.internals.fault
    # A finite measurement on which the inner PID's step overflows is a fault too.
    held.step(1e308, 0.0)
    assert held.internals.fault


def test_reference_rc_snapshot_restores_its_memories():
    c = ReferenceRepetitiveController(_pid(), MP, period=12, gain=0.6, q_filter=(0.25, 0.5, 0.25))
    samples = _samples(60)
    fresh = c.snapshot()

    def run(part):
        return [(c.step(y, r), tuple(c.internals), c.learned_reference) for y, r in part]

    first = run(samples[:30])
    middle = c.snapshot()
    rest = run(samples[30:])
    c.restore(middle)
    assert tuple(c.internals) == first[-1][1]
    assert run(samples[30:]) == rest
    c.restore(fresh)
    assert run(samples[:30]) == first
    other = ReferenceRepetitiveController(_pid(), MP, period=12, gain=0.6, q_filter=(1.0,))
    with pytest.raises(ConfigurationError, match=r"snapshot of 'ReferenceRC#[0-9a-f]+' cannot be"):
        c.restore(other.snapshot())
    with pytest.raises(ConfigurationError, match=r"snapshot of 'tuple' cannot be restored"):
        c.restore((1, 2))


def test_reference_rc_inside_a_feedforward_saturates_the_sum():
    # The feedforward wrapper shifts the limits the step saturates to: those of the inner PID.
    c = ReferenceRepetitiveController(_pid(), MP, period=12, gain=0.6, q_filter=(1.0,))
    assert (c.saturation_lower, c.saturation_upper) == (-10.0, 10.0)
    c.saturation_lower, c.saturation_upper = -3.0, 4.0
    assert (c.inner.saturation_lower, c.inner.saturation_upper) == (-3.0, 4.0)
    f = FeedforwardController(
        ReferenceRepetitiveController(_pid(), MP, period=12, gain=0.6, q_filter=(1.0,)),
        VelocityFeedforward(MP),
    )
    for y in (1.0, -1.0):  # far from the reference: the PID alone would ask for -+250
        assert f.step(y, 0.0) == (-10.0 if y > 0 else 10.0)


def test_reference_rc_options_are_checked():
    pid = _pid()
    cases = [
        ({"inner": object()}, "must be a LinearController"),
        ({"period": 3}, "period must be a whole number >= 4"),
        ({"period": True}, "period must be a whole number >= 4"),
        ({"period": 12.5}, "period must be a whole number >= 4"),
        ({"q_filter": (0.5, 0.5)}, "symmetric, of odd length"),
        ({"q_filter": (0.2, 0.5, 0.3)}, "symmetric, of odd length"),
        ({"q_filter": (0.3, 0.6, 0.3)}, "summing to at most 1"),
        ({"lead": -1}, "lead must be a whole number"),
        ({"lead": 0.5}, "lead must be a whole number"),
        ({"lead": True}, "lead must be a whole number"),
        ({"gain": -0.1}, "gain must be finite and >= 0"),
        ({"gain": math.inf}, "gain must be finite and >= 0"),
        ({"gain": True}, "gain must be finite and >= 0"),
        ({"gain": "1"}, "gain must be finite and >= 0"),
    ]
    for kw, needle in cases:
        args = {"inner": pid, "plant": MP, "period": 12, "gain": 0.5, "q_filter": (1.0,), **kw}
        with pytest.raises(ConfigurationError, match=needle):
            ReferenceRepetitiveController(args.pop("inner"), args.pop("plant"), **args)
    # The boundaries are accepted: period 4, gain 0 (the memory never learns), lead 0, Q = 1.
    c = ReferenceRepetitiveController(pid, MP, period=4, gain=0, lead=0, q_filter=(0.2, 0.5, 0.2))
    assert (c.period, c.gain, c.lead, c.q) == (4, 0.0, 0, [0.2, 0.5, 0.2])
    assert c.peak_learning_factor == pytest.approx(0.9)  # |Q| at DC: nothing learned
    # ||Q (1 - kr L T)||_inf must be below 1: L T = 1 on MP (all its zeros cancelled), so
    # with Q = 1 a gain of 2.5 gives 1.5, and no gain at all gives Q(1) = 1.
    with pytest.raises(
        DesignError,
        match=r"= 1\.5 on the design model, not below 1 \(the memory "
        r"would diverge\); choose a smaller gain$",
    ):
        ReferenceRepetitiveController(pid, MP, period=12, gain=2.5, q_filter=(1.0,))
    with pytest.raises(DesignError, match="not below 1"):
        ReferenceRepetitiveController(pid, MP, period=40, gain=0.0)
    # A Q summing to 1 up to rounding is accepted.
    c = ReferenceRepetitiveController(pid, MP, period=12, gain=0.5, q_filter=(0.0, 1 + 1e-12, 0.0))
    assert c.q == [0.0, 1 + 1e-12, 0.0]


def test_lowpass_q_is_a_normalized_hann_windowed_sinc():
    # The taps, written out with math: 2 fc sinc(2 fc n) (0.5 + 0.5 cos(pi n / (h + 1))),
    # scaled to sum to 1.
    for cutoff, dt, half in ((10.0, 0.01, 15), (3.0, 0.002, 4), (20.0, 0.01, 1), (0.5, 0.1, 3)):
        fc = cutoff * dt
        raw = [
            (2 * fc if n == 0 else math.sin(2 * math.pi * fc * n) / (math.pi * n))
            * (0.5 + 0.5 * math.cos(math.pi * n / (half + 1)))
            for n in range(-half, half + 1)
        ]
        q = lowpass_q(cutoff, dt, half) if half != 15 else lowpass_q(cutoff, dt)
        assert len(q) == 2 * half + 1 and q == q[::-1]
        np.testing.assert_allclose(q, np.array(raw) / sum(raw), rtol=1e-12, atol=1e-15)
        assert sum(q) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize(
    "args,needle",
    [
        ((0.0, 0.01), "between 0 and the Nyquist frequency 50.0 Hz; got 0.0"),
        ((50.0, 0.01), "Nyquist frequency 50.0 Hz"),
        ((math.nan, 0.01), "Nyquist"),
        ((10.0, 0.01, 0), "half-length must be a whole number >= 1; got 0"),
        ((10.0, 0.01, 1.5), "half-length must be a whole number >= 1"),
    ],
)
def test_lowpass_q_refuses_a_cutoff_outside_the_band_and_a_bad_length(args, needle):
    with pytest.raises(ConfigurationError, match=needle):
        lowpass_q(*args)


def test_learning_gain_is_the_smallest_on_its_grid_that_meets_the_target():
    # Second method: learning_factor at the harmonics inside Q's band, for each kr on the grid.
    pid, q, N = _pid(), lowpass_q(10.0, 0.01), 200
    harmonics = 2 * np.pi * np.arange(1, N // 2 + 1) / N
    qw = np.array([sum(qi * math.cos(x * (i - 15)) for i, qi in enumerate(q)) for x in harmonics])
    band = harmonics[qw >= 0.5]
    dense = np.linspace(1e-4, np.pi, 4096)

    grid = [0.05 * i for i in range(1, 21)]
    omega = np.concatenate((band, dense))
    factors = [learning_factor(MP, pid, q=q, gain=g, lead=0, omega=omega) for g in grid]
    for target in (0.5, 0.3):
        kr = learning_gain(MP, pid, q=q, lead=0, period=N, target=target)
        meets = [np.max(f[: band.size]) <= target and np.max(f[band.size :]) < 1 for f in factors]
        assert kr == pytest.approx(grid[meets.index(True)], abs=1e-12)
        if target == 0.5:  # the default target, and the controller's default gain
            assert learning_gain(MP, pid, q=q, lead=0, period=N) == kr
            assert ReferenceRepetitiveController(pid, MP, period=N).gain == kr
    # Too small a target on the non-minimum-phase plant (L T not 1): refused, naming the grid's
    # best gain and its worst factor in the band.
    best = min(
        (np.max(learning_factor(NMP, pid, q=q, gain=g, lead=0, omega=band)), g)
        for g in [0.05 * i for i in range(1, 21)]
    )
    with pytest.raises(DesignError) as info:
        learning_gain(NMP, pid, q=q, lead=0, period=N, target=0.01)
    assert "at or below 0.01 up to Q's cut-off" in str(info.value)
    assert f"the best, kr = {best[1]:.2f}".rstrip("0") in str(info.value)
    assert f"gives {best[0]:.3g}" in str(info.value)


def test_learning_factor_is_q_times_one_minus_kr_l_t():
    # At a frequency: |Q(e^jw)| |1 - kr e^{jwm} L T| with L T from the ZPETC of the loop.
    pid, q = _pid(), (0.25, 0.5, 0.25)
    T = closed_loop_plant(MP, pid)
    L = ZPETCFeedforward(T).design
    w = np.array([0.05, 0.3, 1.0, 2.5])
    qw = 0.5 + 0.5 * np.cos(w)
    lt = L.frequency_response(w) * T.frequency_response(w)
    got = learning_factor(MP, pid, q=q, gain=0.7, lead=2, omega=w)
    np.testing.assert_allclose(got, np.abs(qw * (1 - 0.7 * np.exp(2j * w) * lt)), rtol=1e-10)


def test_closed_loop_plant_of_a_delayed_plant_keeps_its_delay():
    # T = -G C / (1 - G C): with a P controller (C = -2) and G = 0.1 q^-3 / (1 - 0.5 q^-1),
    # T = 0.2 q^-3 / (1 - 0.5 q^-1 + 0.2 q^-3), its first sample 3 samples late.
    pid = PIDController(kp=2.0, dt=0.01)
    plant = DiscretePlant(a=[-0.5], b=[0.1], dt=0.01, input_delay=2)
    T = closed_loop_plant(plant, pid)
    assert T.input_delay == 2 and T.dt == 0.01
    w = np.linspace(0.01, 3.0, 40)
    z = np.exp(-1j * w)
    np.testing.assert_allclose(
        T.frequency_response(w), 0.2 * z**3 / (1 - 0.5 * z + 0.2 * z**3), rtol=1e-9
    )


def test_reference_rc_memories_stay_bounded():
    # However long it runs, the controller keeps a period and Q's reach of memory.
    c = ReferenceRepetitiveController(_pid(), MP, period=12, gain=0.6, q_filter=(0.25, 0.5, 0.25))
    sizes = [len(x) for x in c.snapshot().values[1:4]]
    for y, r in _samples(50):
        c.step(y, r)
    assert [len(x) for x in c.snapshot().values[1:4]] == sizes
    c.restore(c.snapshot())
    for y, r in _samples(50):
        c.step(y, r)
    assert [len(x) for x in c.snapshot().values[1:4]] == sizes


def test_peak_learning_factor_is_the_maximum_over_the_frequencies():
    # Second method: learning_factor on a grid 50 times finer; with a lead of 4 samples the
    # peak is inside the band, not at DC. The controller's grid of 4096 frequencies up to
    # Nyquist finds it to within its spacing squared (about 1e-7).
    pid, q = _pid(), (0.25, 0.5, 0.25)
    c = ReferenceRepetitiveController(pid, MP, period=40, gain=0.1, lead=4, q_filter=q)
    w = np.linspace(1e-4, np.pi, 200001)
    f = learning_factor(MP, pid, q=q, gain=0.1, lead=4, omega=w)
    assert 0.05 < w[np.argmax(f)] < 1.0  # the peak is where the band's lead turns the phase
    assert c.peak_learning_factor == pytest.approx(np.max(f), rel=3e-7)


@pytest.mark.parametrize(
    "plant,q,N,lead,target",
    [
        (MP, (0.25, 0.5, 0.25), 4, 0, 0.5),  # one harmonic in the band, Q(pi / 2) = 0.5
        (NMP, (1.0,), 8, 0, 0.5),  # every harmonic in the band, L T not 1
        (NMP, (0.25, 0.5, 0.25), 9, 1, 0.5),  # an odd period, a lead
        (MP, (0.25, 0.5, 0.25), 8, 1, 0.7),  # a lead the gain must make up for
        (MP, lowpass_q(10.0, 0.01), 40, 2, 0.7),
        (NMP, (0.1, 0.2, 0.4, 0.2, 0.1), 8, 0, 0.5),  # |L T| not 1
    ],
)
def test_learning_gain_follows_its_rule_on_short_periods(plant, q, N, lead, target):
    # The rule, with Q(w) = sum q_i cos(w (i - h)) and learning_factor: the smallest kr of
    # 0.05, ..., 1 with |F| <= target at the harmonics 2 pi i / N (i = 1 .. N // 2) where
    # Q >= 0.5 - 1e-12, and |F| < 1 up to Nyquist.
    pid, h = _pid(), len(q) // 2
    harmonics = 2 * np.pi * np.arange(1, N // 2 + 1) / N
    qw = np.array([sum(qi * math.cos(x * (i - h)) for i, qi in enumerate(q)) for x in harmonics])
    band = harmonics[qw >= 0.5 - 1e-12]
    dense = np.linspace(1e-4, np.pi, 4096)
    grid = [0.05 * i for i in range(1, 21)]
    ok = [
        np.max(learning_factor(plant, pid, q=q, gain=g, lead=lead, omega=band)) <= target
        and np.max(learning_factor(plant, pid, q=q, gain=g, lead=lead, omega=dense)) < 1
        for g in grid
    ]
    if any(ok):
        got = learning_gain(plant, pid, q=q, lead=lead, period=N, target=target)
        assert got == pytest.approx(grid[ok.index(True)], abs=1e-12)
    else:
        with pytest.raises(DesignError, match="no learning gain"):
            learning_gain(plant, pid, q=q, lead=lead, period=N, target=target)


def test_closed_loop_plant_has_no_trailing_zero_coefficients_and_keeps_a_weak_plant():
    # The PID's state space carries a derivative-filter state even with kd = 0: the products
    # have trailing zero coefficients, which T (eq. (1) form, its degrees the loop's) drops.
    for plant in (MP, DiscretePlant(a=[-0.5], b=[1e-9], dt=0.01, input_delay=2)):
        pid = PIDController(kp=2.0, dt=0.01)
        T = closed_loop_plant(plant, pid)
        assert T.b[0] != 0 and T.b[-1] != 0 and T.a[-1] != 0
    # The weak plant, 1e-9 q^-3 / (1 - 0.5 q^-1): T = 2e-9 q^-3 / (1 - 0.5 q^-1 + 2e-9 q^-3).
    assert T.input_delay == 2
    w = np.linspace(0.01, 3.0, 40)
    z = np.exp(-1j * w)
    np.testing.assert_allclose(
        T.frequency_response(w), 2e-9 * z**3 / (1 - 0.5 * z + 2e-9 * z**3), rtol=1e-9
    )


@pytest.mark.parametrize("policy", ["raise", "hold"])
def test_an_overflowing_error_never_enters_the_memory(policy):
    """A finite measurement so large that the learning filter overflows (1e308) leaves no
    infinity in the plug-in RC's memory: refused with the state unchanged ("raise"), or held
    as a fault ("hold"); either way the next steps are as without it."""
    import math

    from controllers import DiscretePlant, Limits, NonFiniteCommandError, PIDController
    from controllers.learning_rc import ReferenceRepetitiveController

    mp = DiscretePlant(a=(-1.6, 0.6), b=(2e-4, 1e-4), dt=0.01)

    def made():
        pid = PIDController(
            kp=250.0, ki=1200.0, dt=0.01, limits=Limits(-10, 10), on_nonfinite=policy
        )
        c = ReferenceRepetitiveController(pid, mp, period=12, gain=0.6, q_filter=(1.0,))
        for k in range(3):
            c.step(0.01 * k, 0.0)
        return c

    c, clean = made(), made()
    before = repr(c.snapshot().values)
    if policy == "raise":
        with pytest.raises(NonFiniteCommandError, match="state is unchanged"):
            c.step(1e308, 0.0)
        assert repr(c.snapshot().values) == before
    else:
        c.step(1e308, 0.0)
        assert c.internals.fault
        clean.step(math.nan, 0.0)  # a held step: the same as a non-finite measurement
    _, v, le, e, _, _ = c.snapshot().values
    assert all(math.isfinite(x) for x in (*le, *v, *e))
    for k in range(200):
        y = 0.001 * math.sin(0.1 * k)
        assert c.step(y, 0.0) == clean.step(y, 0.0)
        assert not c.internals.fault


def test_a_refused_step_leaves_the_memory_and_the_feedforward_as_they_were():
    """A step the feedback refuses (a bool, a non-finite measurement under "raise") changes
    nothing: not the plug-in RC's memory, not a feedforward generator's state."""
    import math

    from controllers import DiscretePlant, Limits, NonFiniteMeasurementError, PIDController
    from controllers.learning_rc import ReferenceRepetitiveController

    mp = DiscretePlant(a=(-1.6, 0.6), b=(2e-4, 1e-4), dt=0.01)
    pid = PIDController(kp=250.0, ki=1200.0, dt=0.01, limits=Limits(-10, 10))
    rc = ReferenceRepetitiveController(pid, mp, period=12, gain=0.6, q_filter=(1.0,))
    for k in range(5):
        rc.step(0.01 * k, 0.0)
    before = repr(rc.snapshot().values)
    with pytest.raises(TypeError, match="bool"):
        rc.step(True, 0.0)
    assert repr(rc.snapshot().values) == before
    for generator in (ZPETCFeedforward(mp), VelocityFeedforward(mp)):
        inner = PIDController(kp=40.0, ki=5.0, dt=0.01, limits=Limits(-10.0, 10.0))
        c = FeedforwardController(inner, generator)
        for k in range(5):
            c.set_preview([0.001 * (k + j) for j in range(c.preview + 1)])
            c.step(0.001 * k, 0.001 * k)
        before = repr(c.snapshot().values)
        for bad, error in ((math.nan, NonFiniteMeasurementError), (True, TypeError)):
            c.set_preview([0.005] * (c.preview + 1))
            with pytest.raises(error):
                c.step(bad, 0.005)
            assert repr(c.snapshot().values) == before, (type(generator).__name__, bad)


def test_track_refuses_a_bool_as_step_does():
    from controllers import Limits, PIDController

    c = PIDController(kp=1.0, dt=0.01, limits=Limits(-1.0, 1.0))
    with pytest.raises(TypeError, match="bool"):
        c.track(True, 0.0, 0.0)


@pytest.mark.parametrize("bad", ["1", np.array([0.98]), None, True])
@pytest.mark.parametrize("method", ["step", "track"])
def test_reference_rc_refuses_a_step_of_no_real_number_as_its_inner_does(bad, method):
    """A string, an array, None or a bool is refused with the linear controllers' TypeError,
    naming the value, and nothing of it enters the memory."""
    c = ReferenceRepetitiveController(_pid(), MP, period=12, gain=0.6, q_filter=(0.25, 0.5, 0.25))
    for y, r in _samples(20):
        c.step(y, r)
    before = c.snapshot().values
    args = (bad, 0.0) if method == "step" else (bad, 0.0, 0.0)
    with pytest.raises(TypeError, match=r"a controller step takes real numbers; got measurement"):
        getattr(c, method)(*args)
    assert c.snapshot().values == before


@pytest.mark.parametrize("values", [None, (), (1, 2), "values"])
def test_reference_rc_refuses_a_snapshot_of_other_values_by_name(values):
    from controllers import Snapshot

    c = ReferenceRepetitiveController(_pid(), MP, period=12, gain=0.6, q_filter=(0.25, 0.5, 0.25))
    before = c.snapshot()
    with pytest.raises(ConfigurationError, match="snapshot values must be"):
        c.restore(Snapshot(before.owner, values))
    assert c.snapshot().values == before.values
