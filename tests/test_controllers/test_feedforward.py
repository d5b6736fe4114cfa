"""Reference feedforward (controllers.feedforward) and the plug-in RC on the loop's reference
(controllers.learning_rc), against independent computations: closed forms, scipy's lfilter as
the plant, python-control's frequency responses."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import lfilter

from controllers import (
    ConfigurationError,
    DiscretePlant,
    Limits,
    PIDController,
    feedforward_lowering,
)
from controllers.feedforward import (
    FeedforwardController,
    VelocityFeedforward,
    ZPETCFeedforward,
    low_frequency_inverse,
    zpetc_design,
)
from controllers.learning_rc import (
    ReferenceRepetitiveController,
    closed_loop_plant,
    learning_factor,
    lowpass_q,
)

# A non-minimum-phase plant: zeros at -1.5 (outside the unit circle) and 0.5, poles at 1 and
# 0.8, one extra sample of delay.
NMP = DiscretePlant(a=(-1.8, 0.8), b=(0.01, 0.01 * 1.0, -0.01 * 0.75), dt=0.01, input_delay=1)
# Its zeros: roots of 1 + z^-1 - 0.75 z^-2 -> z^2 + z - 0.75 = (z + 1.5)(z - 0.5).
# A minimum-phase, integrating plant like the rig's axes.
MP = DiscretePlant(a=(-1.6, 0.6), b=(2e-4, 1e-4), dt=0.01)


def _plant_output(plant: DiscretePlant, u: np.ndarray) -> np.ndarray:
    """y of eq. (1) driven by u, by scipy's lfilter (independent of the project's code)."""
    num = np.concatenate(([0.0] * (1 + plant.input_delay), plant.b))
    return lfilter(num, np.concatenate(([1.0], plant.a)), u)


def _smooth_reference(n: int = 600) -> np.ndarray:
    t = np.arange(n) / n
    return 0.01 * (1 - np.cos(2 * np.pi * t)) + 0.003 * (1 - np.cos(6 * np.pi * t))


def _run(ff, r: np.ndarray) -> np.ndarray:
    p = ff.preview
    rr = np.concatenate((r, np.full(p, r[-1])))
    return np.array([ff.step(rr[k : k + p + 1].tolist()) for k in range(r.size)])


def test_zpetc_splits_the_zeros_and_needs_the_preview_of_its_delay_and_kept_zeros():
    d = zpetc_design(NMP)
    assert [round(abs(z), 12) for z in d.kept_zeros] == [1.5]
    assert [round(z.real, 12) for z in d.cancelled_zeros] == [0.5]
    # d = 1 + input_delay = 2, s = 1 kept zero
    assert d.preview == 3
    assert d.uncancelled == pytest.approx((1.0, 1.5))


def test_zpetc_phase_is_zero_at_every_frequency_and_its_gain_error_has_the_closed_form():
    d = zpetc_design(NMP)
    w = np.linspace(1e-3, np.pi, 400)
    product = NMP.frequency_response(w) * d.frequency_response(w)
    assert np.max(np.abs(product.imag)) < 1e-9
    assert np.all(product.real > 0)
    # |B_u(e^jw)|^2 / B_u(1)^2 with B_u = 1 + 1.5 z^-1: (1 + 2.25 + 3 cos w) / 6.25
    closed = 1 - (3.25 + 3 * np.cos(w)) / 6.25
    assert np.allclose(1 - product.real, closed, atol=1e-9)
    assert np.allclose(d.gain_error(w), closed, atol=1e-12)
    assert (
        abs(1 - (NMP.frequency_response(np.array([1e-7])) * d.frequency_response([1e-7]))[0]) < 1e-6
    )


def test_zpetc_of_a_minimum_phase_plant_is_its_exact_inverse_in_time():
    r = _smooth_reference()
    ff = ZPETCFeedforward(MP)
    assert ff.design.kept_zeros == ()
    y = _plant_output(MP, _run(ff, r))
    assert np.max(np.abs(y - r)) < 1e-12 * np.max(np.abs(r)) + 1e-15


def test_zpetc_of_a_nonminimum_phase_plant_outputs_the_zero_phase_filtered_reference():
    """G F = B_u(q^-1) B_u(q) / B_u(1)^2: with B_u = 1 + 1.5 q^-1 the output is the centred
    FIR (1.5 r(k-1) + 3.25 r(k) + 1.5 r(k+1)) / 6.25 of the reference, exactly."""
    r = np.concatenate((np.zeros(20), _smooth_reference(2000), np.full(20, 0.0)))
    y = _plant_output(NMP, _run(ZPETCFeedforward(NMP), r))
    expected = (1.5 * r[:-2] + 3.25 * r[1:-1] + 1.5 * r[2:]) / 6.25
    assert np.max(np.abs(y[1:-1] - expected)) < 1e-12
    # a plain inverse would be unstable: the zero at -1.5 is a pole of 1/G
    assert max(abs(z) for z in np.roots(NMP.b)) > 1


def test_zpetc_follows_the_sequence_as_planned_when_the_plan_is_revised():
    """Each preview's newest sample enters once: the plant's output is the planned sequence,
    the revisions of earlier samples are not integrated."""
    rng = np.random.default_rng(3)
    r = _smooth_reference(400)
    ff = ZPETCFeedforward(MP)
    planned, u = [], []
    for k in range(r.size - 1):
        future = [r[k] + 1e-5 * rng.standard_normal(), r[k + 1] + 1e-5 * rng.standard_normal()]
        if k == 0:
            future[0] = r[0]
            planned.append(future[0])
        planned.append(future[1])
        u.append(ff.step(future))
    y = _plant_output(MP, np.array(u))
    assert np.max(np.abs(y - np.array(planned[:-1]))) < 1e-12


def test_velocity_feedforward_is_the_low_frequency_inverse():
    c0, c1, c2 = low_frequency_inverse(MP)
    # Independent: 1/G(e^{jw}) at a small w is c0 + c1 (jw/T) + c2 (jw/T)^2 + O(w^3)
    T = MP.dt
    w = np.array([1e-3])
    inv = 1 / MP.frequency_response(w)[0]
    s = 1j * w[0] / T
    assert abs(c0) < 1e-9
    assert c1 == pytest.approx((inv / s).real, rel=1e-5)
    assert c2 == pytest.approx(((inv - c1 * s) / s**2).real, rel=1e-3)
    # A ramp r = v t needs u = c1 v: the velocity constant's inverse
    ff = VelocityFeedforward(MP)
    u = _run(ff, 0.05 * np.arange(50) * T)
    assert u[10] == pytest.approx(c1 * 0.05, rel=1e-9)


def _pid():
    """A PI of about 3 Hz crossover on MP (velocity constant 0.075 m/s per V)."""
    return PIDController(kp=250.0, ki=1200.0, dt=0.01, limits=Limits(-10, 10))


def test_the_feedback_sees_its_own_share_of_the_saturated_command():
    inner = _pid()
    c = FeedforwardController(inner, ZPETCFeedforward(MP))
    r = _smooth_reference(300) * 200  # a big move: the sum saturates
    rr = np.concatenate((r, [r[-1]]))
    saturated = 0
    for k in range(r.size):
        c.set_preview([rr[k], rr[k + 1]])
        ua = c.step(0.0, r[k])
        i = c.internals
        assert -10 <= ua <= 10
        assert inner.internals.applied + c.feedforward_command == pytest.approx(ua, abs=1e-12)
        saturated += i.saturated
    assert saturated > 0


def test_without_a_feedforward_signal_the_wrapper_is_the_feedback():
    class Zero:
        kind, preview = "zero", 1

        def reset(self):
            pass

        def step(self, future):
            return 0.0

    a, b = _pid(), _pid()
    c = FeedforwardController(b, Zero())
    for k in range(200):
        y, r = 1e-4 * math.sin(k / 7), 1e-3 * math.cos(k / 11)
        assert c.step(y, r) == a.step(y, r)


def test_a_preview_of_the_wrong_length_is_refused():
    with pytest.raises(ConfigurationError, match=r"needs r\(k\) .. r\(k \+ 1\), 2 samples; got 3"):
        ZPETCFeedforward(MP).step([0.0, 0.0, 0.0])
    with pytest.raises(ConfigurationError, match=r"cancel_radius must be a number in \(0, 1\]"):
        zpetc_design(MP, cancel_radius=1.5)


def test_closed_loop_plant_is_minus_gc_over_one_minus_gc():
    pid = _pid()
    T = closed_loop_plant(MP, pid)
    w = np.linspace(0.01, 3.0, 50)
    C = pid.to_control()
    c = np.array([complex(C(np.exp(1j * x))) for x in w])
    g = MP.frequency_response(w)
    assert np.allclose(T.frequency_response(w), -g * c / (1 - g * c), rtol=1e-8)


def test_plugin_rc_learning_factor_is_at_most_a_half_up_to_the_cutoff_and_below_one():
    pid = _pid()
    rc = ReferenceRepetitiveController(pid, MP, period=200)
    q = rc.q
    harmonics = 2 * np.pi * np.arange(1, 101) / 200
    qw = np.array(
        [sum(qi * math.cos(x * (i - len(q) // 2)) for i, qi in enumerate(q)) for x in harmonics]
    )
    band = harmonics[qw >= 0.5]
    assert band.size >= 15  # 10 Hz of the 2 s cycle: 20 harmonics
    f = learning_factor(MP, pid, q=q, gain=rc.gain, lead=0, omega=band)
    assert np.max(f) <= 0.5 + 1e-12
    assert rc.peak_learning_factor < 1
    assert 0 < rc.gain <= 1


def _rc_cycles(rc, N: int = 200, cycles: int = 12) -> np.ndarray:
    """Per-cycle RMS error of ``rc`` on MP (lfilter as the plant), a periodic reference."""
    r = np.tile(_smooth_reference(N), cycles)
    num = np.concatenate(([0.0], MP.b))
    den = np.concatenate(([1.0], MP.a))
    zi = np.zeros(max(len(num), len(den)) - 1)
    y, e = 0.0, np.empty(r.size)
    for k in range(r.size):
        u = rc.step(y, r[k])
        e[k] = y - r[k]
        out, zi = lfilter(num, den, [u], zi=zi)
        y = float(out[0])
    return np.sqrt(np.mean(e.reshape(-1, N) ** 2, axis=1))


def test_plugin_rc_learns_a_periodic_reference_on_its_model():
    """Noise-free on its model: the error falls by about the learning factor (0.5) a cycle;
    the PID alone learns nothing."""
    rc = ReferenceRepetitiveController(_pid(), MP, period=200)
    rms = _rc_cycles(rc)
    assert np.all(rms[2:6] < 0.5 * rms[1:5])  # cycle 1 holds the start, learned from 2 on
    assert rms[9] < 0.5**6 * rms[0]
    alone = _rc_cycles(_pid())  # the same loop without the memory learns nothing
    assert alone[9] == pytest.approx(alone[1], rel=0.05)
    assert rms[0] == pytest.approx(alone[0], rel=1e-3)  # cycle 1: the memory nearly empty
    assert lowpass_q(10.0, 0.01) == pytest.approx(rc.q)


def _parabola(n: int, r0: float = 0.3, alpha: float = 0.01, beta: float = 0.002):
    """r(k) = r0 + alpha k + beta k^2: a start away from 0 and a constant acceleration."""
    return [r0 + alpha * k + beta * k * k for k in range(n)]


def _first_order():
    # y(k+1) = 0.5 y(k) + u(k): no integrator, no zero; its exact inverse is
    # u(k) = r(k+1) - 0.5 r(k).
    return DiscretePlant(a=[-0.5], b=[1.0], dt=0.01)


@pytest.mark.parametrize("kind", ["zpetc", "velocity"])
def test_feedforward_inverts_a_plant_without_integrator_from_a_non_zero_start(kind):
    # ZPETC is the exact inverse of a plant without zeros; the velocity feedforward's
    # c0 r + c1 r' + c2 r'' with 1 / G(e^{sT}) = e^{sT} - 0.5 = 0.5 + T s + T^2 s^2 / 2 + ...
    # (c0, c1, c2 = 0.5, T, T^2 / 2) is exact on a parabola too (its third derivative is 0,
    # and its central differences are exact): both give r(k+1) - 0.5 r(k). The velocity
    # feedforward's first step assumes the reference was at rest before it (r(-1) = r(0)).
    from controllers.feedforward import low_frequency_inverse, make_feedforward

    plant = _first_order()
    if kind == "velocity":
        np.testing.assert_allclose(
            low_frequency_inverse(plant, 2), [0.5, plant.dt, plant.dt**2 / 2], rtol=1e-12
        )
    ff = make_feedforward(kind, plant)
    r = _parabola(60 + ff.preview)
    u = [ff.step(r[k : k + ff.preview + 1]) for k in range(60)]
    exact = [r[k + 1] - 0.5 * r[k] for k in range(60)]
    first = 1 if kind == "velocity" else 0
    np.testing.assert_allclose(u[first:], exact[first:], rtol=1e-12)
    # The plant at y = r(first) then follows the reference: y(k+1) = r(k+1).
    y = r[first]
    for k in range(first, 60):
        y = 0.5 * y + u[k]
        assert y == pytest.approx(r[k + 1], rel=1e-12)


def test_zpetc_options_and_edge_cases_follow_the_cancel_radius_rule():
    # 0 < cancel_radius <= 1: 0 is refused, 1 accepted; a zero exactly at the radius is kept
    # (only |z| < cancel_radius is cancelled).
    with pytest.raises(
        ConfigurationError, match=r"cancel_radius must be a number in \(0, 1\]; got 0"
    ):
        zpetc_design(MP, cancel_radius=0)
    assert zpetc_design(MP, cancel_radius=1.0).kept_zeros == ()
    at = DiscretePlant(a=[-0.5], b=[1.0, -0.5], dt=0.01)  # its zero: z = 0.5
    assert zpetc_design(at, cancel_radius=0.5).kept_zeros == (0.5 + 0j,)
    assert zpetc_design(at, cancel_radius=0.51).cancelled_zeros == (0.5 + 0j,)
    # The generator passes its radius on: NMP's zero at 0.5 is kept with a radius of 0.4.
    ff = ZPETCFeedforward(NMP, cancel_radius=0.4)
    assert sorted(round(z.real, 12) for z in ff.design.kept_zeros) == [-1.5, 0.5]
    assert ff.preview == 2 + 2
    # A constant numerator has no zeros at all.
    d = zpetc_design(_first_order())
    assert d.cancelled_zeros == () and d.kept_zeros == () and d.uncancelled == (1.0,)
    assert d.dt == 0.01


def test_zpetc_of_a_first_order_numerator_with_its_zero_outside():
    # B = 1 + 2 q^-1 (zero at -2), kept: B_u = B, B_a = b1 = 1, s = 1, preview 2; then
    # G F = B_u(q^-1) B_u(q) / B_u(1)^2 = (2 q^-1 + 5 + 2 q) / 9, unity at DC.
    plant = DiscretePlant(a=[-0.5], b=[1.0, 2.0], dt=0.01)
    d = zpetc_design(plant)
    assert d.kept_zeros == pytest.approx((-2.0 + 0j,)) and d.denominator == (1.0,)
    assert d.preview == 2
    w = np.linspace(1e-3, np.pi, 50)
    product = plant.frequency_response(w) * d.frequency_response(w)
    np.testing.assert_allclose(product, (5 + 4 * np.cos(w)) / 9, atol=1e-12)


def test_zpetc_starts_at_rest_on_a_non_zero_reference():
    # Without integrator G(1) = B(1) / A(1) = 2.5 / 0.5: at rest on r0 the feedforward is
    # r0 A(1) / B(1) = 0.2 r0 from the first step, with no jump.
    plant = DiscretePlant(a=[-0.5], b=[2.0, 0.5], dt=0.01)
    ff = ZPETCFeedforward(plant)
    u = [ff.step([3.0] * (ff.preview + 1)) for _ in range(5)]
    np.testing.assert_allclose(u, 0.6, rtol=1e-12)


def test_feedforward_memory_stays_bounded():
    # The filter keeps a fixed history, however long it runs.
    for ff in (ZPETCFeedforward(NMP), ZPETCFeedforward(MP)):
        ff.step([0.0] * (ff.preview + 1))
        sizes = tuple(len(x) for x in ff.state())
        for k in range(50):
            ff.step([0.01 * k] * (ff.preview + 1))
        assert tuple(len(x) for x in ff.state()) == sizes
        ff.load(ff.state())  # and after a restore
        for k in range(50):
            ff.step([0.01 * k] * (ff.preview + 1))
        assert tuple(len(x) for x in ff.state()) == sizes


def test_velocity_feedforward_first_step_holds_the_past_at_the_first_reference():
    # r(-1) = r(0): with the first-order plant's c = (0.5, T, T^2 / 2), u(0) = 0.5 r0 +
    # (r1 - r0) / 2 + (r1 - r0) / 2 = r1 - 0.5 r0, the exact inverse from rest.
    ff = VelocityFeedforward(_first_order())
    assert ff.step([0.2, 0.5]) == pytest.approx(0.5 - 0.1, rel=1e-12)


def test_velocity_feedforward_state_is_the_last_two_planned_samples():
    """Its documented state, ((s(k - 1), s(k)),) before a step: after the first step on the
    preview (r0, r1), S = (r0, r1); after the next, on (r1', r2), (r1, r2)."""
    lowered = feedforward_lowering.velocity_program((1.0, 0.1, 0.01), 0.01)
    assert (lowered.memories, lowered.sizes) == (("S",), (2,))
    ff = VelocityFeedforward(_first_order())
    ff.step([0.2, 0.5])
    assert ff.state() == ((0.2, 0.5),)
    ff.step([0.4, 0.7])  # the plan revised: s(k) stays as it entered
    assert ff.state() == ((0.5, 0.7),)


@pytest.mark.parametrize(
    "num, den, preview",
    [((1.0, 0.5), (1.0, -0.5), 3), ((0.5, 0.25, 0.125, 0.0625, 0.03125), (1.0,), 1)],
    ids=["preview beyond the numerator", "numerator beyond the preview"],
)
def test_zpetc_memories_are_the_planned_sequence_and_the_past_outputs(num, den, preview):
    """ZPETCFeedforward's documented state (S, U): S its numerator's length and at least the
    preview + 1 (the least that holds both), U the denominator's order; the first step's S is
    the preview preceded by r(k) at rest."""
    lowered = feedforward_lowering.zpetc_program(num, den, preview)
    ns = max(len(num), preview + 1)
    assert lowered.memories == ("S", "U")
    assert lowered.sizes == (ns, len(den) - 1)
    with pytest.raises(ValueError, match=r"^a ZPETC's preview is a count of samples; got -1$"):
        feedforward_lowering.zpetc_program(num, den, -1)


def test_zpetc_first_step_plans_the_preview_after_its_first_sample_at_rest():
    """The planned sequence after the first step: the preview r(k) .. r(k + p), preceded by
    r(k) as long as S has room (the numerator's length and at least p + 1)."""
    ff = ZPETCFeedforward(MP)  # N = A: three coefficients, one sample of preview
    assert (ff.preview, ff.memory_size) == (1, 3)
    ff.step([0.1, 0.2])
    assert ff.state()[0] == (0.1, 0.1, 0.2)


def test_low_frequency_inverse_counts_the_input_delay_as_lead():
    # y(k+1+1) = 0.5 y(k+1) + u(k): 1 / G(e^{sT}) = e^{2sT} - 0.5 e^{sT}
    # = 0.5 + 1.5 T s + 1.75 T^2 s^2 + ...
    plant = DiscretePlant(a=[-0.5], b=[1.0], dt=0.01, input_delay=1)
    np.testing.assert_allclose(low_frequency_inverse(plant), [0.5, 0.015, 1.75e-4], rtol=1e-12)


def test_bad_feedforward_inputs_name_the_value_and_the_rule():
    from controllers import NonFiniteMeasurementError
    from controllers.feedforward import make_feedforward

    with pytest.raises(
        NonFiniteMeasurementError,
        match=r"^zpetc feedforward: non-finite reference nan in its preview; "
        r"its state is unchanged$",
    ):
        ZPETCFeedforward(MP).step([0.0, float("nan")])
    with pytest.raises(
        ConfigurationError, match=r"feedforward 'spline' is unknown; known: none, velocity, zpetc"
    ):
        make_feedforward("spline", MP)

    class HalfLimits:
        saturation_lower = -1.0

    with pytest.raises(
        ConfigurationError,
        match=r"needs a built-in feedback controller \(a LinearController or the plug-in RC\); "
        r"got a HalfLimits",
    ):
        FeedforwardController(HalfLimits(), VelocityFeedforward(MP))


def _previews(r, p):
    rr = np.concatenate((r, np.full(p, r[-1])))
    return [rr[k : k + p + 1].tolist() for k in range(r.size)]


def test_feedforward_controller_adds_the_generator_to_the_feedback():
    # Unsaturated: the command, u~ and applied are the feedback's plus u_ff(k) of the same
    # generator fed the same previews; the rest is the feedback's.
    c = FeedforwardController(_pid(), ZPETCFeedforward(MP))
    assert c.feedforward_command == 0.0 and c.internals == c.inner.internals  # at rest
    alone = ZPETCFeedforward(MP)
    r = _smooth_reference(100)
    y = 1e-4 * np.sin(np.arange(r.size) / 5)
    for k, future in enumerate(_previews(r, 1)):
        c.set_preview(future)
        ua = c.step(y[k], r[k])
        uff = alone.step(future)
        i, f = c.inner.internals, c.internals
        assert c.feedforward_command == pytest.approx(uff, abs=1e-15)
        assert ua == f.applied == pytest.approx(i.applied + uff, abs=1e-12)
        assert f.command == pytest.approx(i.command + uff, abs=1e-12)
        assert f.u_tilde == pytest.approx(i.u_tilde + uff, abs=1e-12)
        assert f.error == i.error == pytest.approx(y[k] - r[k], abs=1e-15)
        assert (f.disturbance_estimate, f.saturated, f.fault, f.predicted_error) == (
            i.disturbance_estimate,
            i.saturated,
            i.fault,
            i.predicted_error,
        )
    c.reset()
    assert c.feedforward_command == 0.0 and c.internals == c.inner.internals


def test_feedforward_controller_holds_the_reference_without_a_matching_preview():
    # No preview, or one that does not start at the step's reference: r(k) held over it.
    for given in (None, [0.5, 0.7]):
        c = FeedforwardController(_pid(), ZPETCFeedforward(MP))
        alone = ZPETCFeedforward(MP)
        for k in range(5):
            if given is not None:
                c.set_preview(given)
            c.step(0.0, 0.1 * k)
            assert c.feedforward_command == pytest.approx(alone.step([0.1 * k] * 2), abs=1e-15)
    # A matching preview is used, and only for one step.
    c = FeedforwardController(_pid(), ZPETCFeedforward(MP))
    alone = ZPETCFeedforward(MP)
    c.set_preview([0.0, 0.3])
    c.step(0.0, 0.0)
    assert c.feedforward_command == pytest.approx(alone.step([0.0, 0.3]), abs=1e-15)
    c.step(0.0, 0.3)
    assert c.feedforward_command == pytest.approx(alone.step([0.3, 0.3]), abs=1e-15)


def test_feedforward_controller_tracks_with_the_feedbacks_share_of_the_applied_command():
    # Another controller drives the actuator with u_act: the feedback tracks u_act - u_ff(k),
    # so it ends in the state of a bare feedback tracked with that share.
    c = FeedforwardController(_pid(), ZPETCFeedforward(MP))
    bare, alone = _pid(), ZPETCFeedforward(MP)
    for k in range(20):
        y, r, ua = 1e-4 * k, 1e-3 * k, 0.5 * math.sin(k / 3)
        c.set_preview([r, r + 1e-3])
        c.track(y, r, ua)
        uff = alone.step([r, r + 1e-3])
        bare.track(y, r, ua - uff)
        assert c.feedforward_command == pytest.approx(uff, abs=1e-15)
        assert c.internals.applied == pytest.approx(ua, abs=1e-12)
    assert c.inner.state == pytest.approx(bare.state, abs=1e-12)
    assert c.step(2e-3, 2e-2) - c.feedforward_command == pytest.approx(
        bare.step(2e-3, 2e-2), abs=1e-12
    )


@pytest.mark.parametrize("make", [lambda: ZPETCFeedforward(NMP), lambda: VelocityFeedforward(MP)])
def test_feedforward_controller_snapshot_restores_feedback_and_generator(make):
    c = FeedforwardController(_pid(), make())
    p = c.preview
    r = _smooth_reference(60)
    previews = _previews(r, p)
    fresh = c.snapshot()  # before the first step: the generator not started

    def run(ks):
        out = []
        for k in ks:
            c.set_preview(previews[k])
            out.append((c.step(1e-4 * k, r[k]), c.feedforward_command, tuple(c.internals)))
        return out

    first = run(range(30))
    middle = c.snapshot()
    rest = run(range(30, 60))
    c.restore(middle)
    assert c.feedforward_command == first[-1][1] and tuple(c.internals) == first[-1][2]
    assert run(range(30, 60)) == rest
    c.restore(fresh)
    assert run(range(30)) == first


def test_feedforward_controller_refuses_a_foreign_snapshot():
    a = FeedforwardController(_pid(), ZPETCFeedforward(MP))
    b = FeedforwardController(_pid(), ZPETCFeedforward(MP))
    with pytest.raises(ConfigurationError, match=r"snapshot of 'Feedforward#[0-9a-f]+' cannot be"):
        a.restore(b.snapshot())
    with pytest.raises(ConfigurationError, match=r"snapshot of 'tuple' cannot be restored"):
        a.restore((1, 2))
    with pytest.raises(ConfigurationError, match="cannot be restored into this controller"):
        a.restore(a.inner.snapshot())


def test_feedforward_controller_passes_the_feedbacks_attributes_and_period_on():
    inner = _pid()
    inner.set_period = lambda samples: None  # a variable-period feedback's hook
    c = FeedforwardController(inner, VelocityFeedforward(MP))
    assert c.set_period is inner.set_period
    assert c.gains == inner.gains and c.kernel_spec is inner.kernel_spec
    assert c.dt == 0.01 and c.limits == Limits(-10, 10) and c.on_nonfinite == "raise"
    assert not hasattr(FeedforwardController(_pid(), VelocityFeedforward(MP)), "set_period")
    # Half-built (no inner yet, as during unpickling): a plain AttributeError, no recursion.
    with pytest.raises(AttributeError, match="inner"):
        getattr(FeedforwardController.__new__(FeedforwardController), "gains")  # noqa: B009


def test_a_zpetc_step_taken_back_leaves_the_filter_as_it_was():
    """ZPETCFeedforward.undo takes back the step made since mark: the state as before it,
    and the next steps as if it had not been made (also for the very first step)."""
    ff, twin = ZPETCFeedforward(NMP), ZPETCFeedforward(NMP)
    p = ff.preview
    r = [0.01 * math.sin(0.3 * k) for k in range(40 + p)]
    first = ff.mark()
    ff.step(r[0 : p + 1])
    ff.undo(first)
    assert ff.state() == twin.state() == (None, None)
    for k in range(20):
        ff.step(r[k : k + p + 1])
        twin.step(r[k : k + p + 1])
    before = ff.state()
    mark = ff.mark()
    ff.step([1e3] * (p + 1))
    ff.undo(mark)
    assert ff.state() == before
    for k in range(20, 40):
        assert ff.step(r[k : k + p + 1]) == twin.step(r[k : k + p + 1])


@pytest.mark.parametrize("make", [ZPETCFeedforward, VelocityFeedforward])
def test_a_generator_s_step_refused_undone_or_reloaded_leaves_its_state_as_it_was(make):
    """A non-finite preview is refused with the state unchanged; a step taken back by undo,
    and a state loaded from state(), continue as the twin that never left them."""
    from controllers import NonFiniteMeasurementError

    ff, twin = make(MP), make(MP)
    p = ff.preview
    r = [0.01 * math.sin(0.2 * k) for k in range(60 + p)]
    for k in range(30):
        assert ff.step(r[k : k + p + 1]) == twin.step(r[k : k + p + 1])
    before = ff.state()
    with pytest.raises(NonFiniteMeasurementError):
        ff.step([math.nan] * (p + 1))
    assert ff.state() == before
    mark = ff.mark()
    ff.step([1.0] * (p + 1))
    ff.undo(mark)
    assert ff.state() == before
    with pytest.raises(RuntimeError):
        ff.undo(mark)  # the one step is taken back already
    fresh = make(MP)
    fresh.load(ff.state())
    assert fresh.state() == before
    for k in range(30, 60):
        u = twin.step(r[k : k + p + 1])
        assert ff.step(r[k : k + p + 1]) == u == fresh.step(r[k : k + p + 1])
