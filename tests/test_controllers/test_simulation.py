import linecache

import numpy as np
import pytest
from scipy import signal

from controllers import (
    ConfigurationError,
    Controller,
    Limits,
    PIDController,
    PlantSimulator,
    SimulationError,
    minimal_controller,
    nmss_controller,
    simulate_loop,
)
from controllers.base import LinearController
from controllers.kernel import Clip, KernelSpec, Linear

from .cases import CS1_D, CS1_MM, CS2, CS2_DC, CS2_LIMITS


class Stepwise(Controller):
    """Wraps a controller so that simulate_loop steps it sample by sample (no fused kernel)."""

    def __init__(self, inner):
        self.inner = inner
        self.dt, self.limits, self.on_nonfinite = inner.dt, inner.limits, inner.on_nonfinite

    def reset(self):
        self.inner.reset()

    def step(self, measurement, reference):
        return self.inner.step(measurement, reference)

    def track(self, measurement, reference, applied):
        self.inner.track(measurement, reference, applied)

    @property
    def internals(self):
        return self.inner.internals

    def snapshot(self):
        return self.inner.snapshot()

    def restore(self, snapshot):
        self.inner.restore(snapshot)


def test_plant_simulator_matches_lfilter():
    rng = np.random.default_rng(0)
    u = rng.standard_normal(200)
    mu = rng.standard_normal(200)
    sim = PlantSimulator(CS1_MM)
    y = [sim.output]
    for uk, mk in zip(u, mu, strict=True):
        y.append(sim.advance(uk, mk))
    ref = signal.lfilter(
        np.concatenate(([0.0], CS1_MM.b)), np.concatenate(([1.0], CS1_MM.a)), u + mu
    )
    np.testing.assert_allclose(y[:-1], ref, rtol=1e-12, atol=1e-12)


def test_plant_simulator_clips_its_input():
    sim = PlantSimulator(CS2, limits=Limits(-0.5, 0.5))
    assert sim.advance(3.0) == 0.5  # y(1) = b1 * sat(u(0))


def test_plant_simulator_noise_is_seeded():
    a = PlantSimulator(CS2, noise_std=0.1, rng=np.random.default_rng(7))
    b = PlantSimulator(CS2, noise_std=0.1, rng=np.random.default_rng(7))
    assert [a.measure() for _ in range(5)] == [b.measure() for _ in range(5)]
    with pytest.raises(
        ConfigurationError, match=r"^noise_std > 0 needs an rng \(numpy\.random\.Generator\)$"
    ):
        PlantSimulator(CS2, noise_std=0.1)


@pytest.mark.parametrize("kind", ["nmss", "nmss-paper", "minimal"])
def test_fused_loop_equals_stepping_bit_for_bit(kind):
    build = {
        "nmss": lambda: nmss_controller(CS1_MM, CS1_D, limits=Limits(-0.3, 0.3)),
        "nmss-paper": lambda: nmss_controller(
            CS2, CS2_DC, limits=Limits(-1.0, 1.0), variant="paper"
        ),
        "minimal": lambda: minimal_controller(CS2, CS2_DC, limits=Limits(-1.0, 1.0)),
    }[kind]
    plant = CS1_MM if kind == "nmss" else CS2
    r = np.sin(np.arange(800) * 2 * np.pi / 200) * 10.0
    kw = dict(steps=800, reference=r, disturbance=lambda k: float(k >= 300), noise_std=0.01, seed=5)
    fused_controller = build()
    fused = simulate_loop(plant, fused_controller, **kw)
    stepped_controller = build()
    stepped = simulate_loop(plant, Stepwise(stepped_controller), **kw)
    for name in ("output", "measurement", "command", "applied", "u_tilde", "disturbance_estimate"):
        np.testing.assert_array_equal(getattr(fused, name), getattr(stepped, name), err_msg=name)
    assert fused.saturated.any()
    assert fused_controller.internals == stepped_controller.internals
    assert fused_controller.snapshot().values == stepped_controller.snapshot().values


def test_loop_matches_python_control_input_output_response():
    # Second method: the same closed loop built and simulated by python-control.
    import control as ct

    c = nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS)
    kernel = c.kernel
    steps = 400

    def update(t, x, u, params):
        s = list(x)
        kernel(s, u[0] - u[1], -2.5, 2.5, False)
        return np.array(s)

    def output(t, x, u, params):
        return np.array([kernel(list(x), u[0] - u[1], -2.5, 2.5, False)[2]])

    ctrl = ct.nlsys(update, output, inputs=["y", "r"], outputs=["u"], states=c.state_size, dt=1)
    A, B, C, D = ct.ssdata(ct.tf2ss(CS2.transfer_function()))
    plant = ct.ss(A, B, C, D, dt=1, inputs=["v"], outputs=["y"])
    junction = ct.summing_junction(inputs=["u", "mu"], output="v", dt=1)
    loop = ct.interconnect([ctrl, plant, junction], inplist=["r", "mu"], outlist=["y", "u"], dt=1)
    mu = np.where(np.arange(steps) >= 150, 1.0, 0.0)
    mu[300:] = -1.0
    resp = ct.input_output_response(loop, np.arange(steps), np.vstack((np.ones(steps), mu)))
    ours = simulate_loop(
        CS2,
        nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS),
        steps=steps,
        reference=1.0,
        disturbance=mu,
    )
    np.testing.assert_allclose(ours.output, resp.outputs[0], atol=1e-12)
    np.testing.assert_allclose(ours.applied, resp.outputs[1], atol=1e-12)


def test_same_seed_same_bits_other_seed_differs():
    def run(seed):
        c = nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS)
        return simulate_loop(CS2, c, steps=300, reference=1.0, noise_std=0.01, seed=seed)

    a, b, other = run(11), run(11), run(12)
    np.testing.assert_array_equal(a.applied, b.applied)
    np.testing.assert_array_equal(a.measurement, b.measurement)
    assert not np.array_equal(a.applied, other.applied)


def test_divergence_stops_with_the_samples_before_it():
    # Without anti-windup the minimal loop winds up past floating point (see test_anti_windup).
    c = minimal_controller(CS2, CS2_DC, limits=Limits(-1.0, 1.0), anti_windup=False)
    mu = np.where((np.arange(1500) >= 50) & (np.arange(1500) < 550), -1.5, 0.0)
    with pytest.raises(SimulationError, match="stopped at sample") as info:
        simulate_loop(CS2, c, steps=1500, reference=1.0, disturbance=mu)
    partial = info.value.partial
    assert 550 < partial.output.size < 1500
    assert np.all(np.isfinite(partial.output))
    # The stepwise path reports the same fault at the same sample.
    c2 = minimal_controller(CS2, CS2_DC, limits=Limits(-1.0, 1.0), anti_windup=False)
    with pytest.raises(SimulationError) as info2:
        simulate_loop(CS2, Stepwise(c2), steps=1500, reference=1.0, disturbance=mu)
    assert info2.value.partial.output.size == partial.output.size


@pytest.mark.parametrize(
    "kwargs,needle",
    [
        ({"steps": 0}, "steps must be a positive whole number"),
        ({"steps": 10, "reference": np.ones(9)}, "reference must be a scalar or hold 10 samples"),
        ({"steps": 10, "disturbance": [np.nan] * 10}, "disturbance must be finite; sample 0"),
    ],
)
def test_bad_simulation_inputs_are_refused(kwargs, needle):
    c = nmss_controller(CS2, CS2_DC)
    with pytest.raises(ConfigurationError) as info:
        simulate_loop(CS2, c, **kwargs)
    assert needle in str(info.value)


@pytest.mark.parametrize("noise_std", [-0.1, np.nan, np.inf])
def test_plant_simulator_refuses_a_noise_level_that_is_not_finite_and_non_negative(noise_std):
    with pytest.raises(ConfigurationError) as info:
        PlantSimulator(CS2, noise_std=noise_std, rng=np.random.default_rng(0))
    assert str(info.value) == f"noise_std must be finite and >= 0; got {float(noise_std)}"


def test_plant_simulator_measures_the_output_plus_the_generators_noise():
    # y(k) + noise_std * the generator's next standard normal (a twin generator's draws).
    sim = PlantSimulator(CS2, noise_std=0.25, rng=np.random.default_rng(3))
    draws = np.random.default_rng(3).standard_normal(6)
    got = []
    for _ in range(3):
        sim.advance(1.0)
        got += [sim.measure() - sim.output, sim.measure() - sim.output]
    np.testing.assert_allclose(got, 0.25 * draws, rtol=1e-12)
    quiet = PlantSimulator(CS2)
    quiet.advance(1.0)
    assert quiet.measure() == quiet.output == CS2.b[0]  # y(1) = b1 u(0)


@pytest.mark.parametrize("u,mu", [(np.nan, 0.0), (np.inf, 0.0), (0.5, -np.inf), (0.5, np.nan)])
def test_plant_simulator_refuses_a_non_finite_input_unchanged(u, mu):
    from controllers import NonFiniteCommandError

    sim = PlantSimulator(CS2)
    sim.advance(1.0)
    before = list(sim._s)
    with pytest.raises(NonFiniteCommandError) as info:
        sim.advance(u, mu)
    assert str(info.value) == (
        f"advance: the input must be finite; got u = {u}, disturbance = {mu}; "
        "the plant's state is unchanged"
    )
    assert sim._s == before
    sim.reset()
    assert sim._s == [0.0] * len(sim.spec.state) and sim.output == 0.0


@pytest.mark.parametrize("steps", [True, 2.5, -3, 0.0])
def test_steps_must_be_a_positive_whole_number(steps):
    with pytest.raises(ConfigurationError) as info:
        simulate_loop(CS2, nmss_controller(CS2, CS2_DC), steps=steps)
    assert str(info.value) == f"steps must be a positive whole number; got {steps!r}"


@pytest.mark.parametrize("stepwise", [False, True])
def test_the_loop_result_is_the_plant_driven_by_the_applied_commands(stepwise):
    # Replayed on a PlantSimulator with the run's limits: the applied commands plus the
    # disturbance give the output; the measurement is it plus the seeded noise; the error,
    # the reference and the saturation flags are what their names say.
    steps, seed = 300, 4
    c = nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS)
    run = simulate_loop(
        CS2,
        Stepwise(c) if stepwise else c,
        steps=steps,
        reference=lambda k: 3.0 if k < 150 else -3.0,
        disturbance=0.25,
        limits=Limits(-1.0, 1.5),  # the plant's own, narrower than the controller's
        noise_std=0.01,
        seed=seed,
    )
    sim = PlantSimulator(CS2, limits=Limits(-1.0, 1.5))
    y = [sim.output] + [sim.advance(u, 0.25) for u in run.applied[:-1]]
    np.testing.assert_array_equal(run.output, y)
    noise = 0.01 * np.random.default_rng(seed).standard_normal(steps)
    np.testing.assert_array_equal(run.measurement, run.output + noise)
    np.testing.assert_array_equal(run.reference, np.where(np.arange(steps) < 150, 3.0, -3.0))
    np.testing.assert_array_equal(run.disturbance, np.full(steps, 0.25))
    np.testing.assert_array_equal(run.error, run.output - run.reference)
    np.testing.assert_array_equal(run.saturated, run.applied != run.command)
    assert run.applied.max() == 2.5 and run.saturated.any()  # the controller's limits
    # u~ = u + mu^ (eq. (2)), to rounding: the kernel forms u = u~ - mu^
    np.testing.assert_allclose(run.u_tilde, run.command + run.disturbance_estimate, atol=1e-12)
    assert np.abs(run.disturbance_estimate).max() > 0.1
    assert c.internals.applied == run.applied[-1]  # the controller continues from its last step


def test_plant_simulator_keeps_its_configuration_and_names_its_update():
    limits = Limits(-0.5, 0.5)
    sim = PlantSimulator(CS2, limits=limits, noise_std=0.25, rng=np.random.default_rng(0))
    assert sim.plant is CS2 and sim.limits == limits and sim.noise_std == 0.25
    # the generated update is registered under its own file name, for tracebacks
    filename = sim._advance.__code__.co_filename
    assert filename.startswith("<PlantSimulator ") and filename.endswith(">")
    assert "".join(linecache.getlines(filename)) == sim.source


@pytest.mark.parametrize("stepwise", [False, True])
def test_a_plant_output_that_overflows_stops_the_run_with_the_samples_before(stepwise):
    # A controller whose state and commands stay finite (u = -1e-3 e) and one disturbance
    # of 1.7e308 at sample 10: y(11) = b1 (u + mu) = 1.7e308, then y(12) = 1.9 y(11) + ...
    # overflows. Samples 0..11 are kept; the fused run is replayed and stops the same way.
    mu = np.zeros(30)
    mu[10] = 1.7e308
    c = PIDController(kp=1e-3, dt=1.0)
    with pytest.raises(SimulationError) as info:
        simulate_loop(CS2, Stepwise(c) if stepwise else c, steps=30, disturbance=mu)
    assert str(info.value) == (
        "closed-loop simulation stopped at sample 12 of 30: "
        "the plant output became inf at sample 12"
    )
    partial = info.value.partial
    assert partial.output.size == partial.command.size == 12
    assert partial.output[11] == 1.7e308 and np.all(partial.output[:11] == 0.0)
    assert all(np.isfinite(c.state))


class Proportional(LinearController):
    """A linear controller of the user's own kernel: u = -k e; its state, the last error."""

    def __init__(self, k, limits):
        rows = (Linear("ut", [(-k, "e")]), Linear("mu", []), Linear("u", [(1.0, "ut")]))
        spec = KernelSpec(
            state=("e1",), rows=(*rows, Clip("ua", "u", "lo", "hi")), next_state=("e",)
        )
        self._install(spec, dt=1.0, limits=limits, on_nonfinite="raise")


@pytest.mark.parametrize("start", [0, 8])
@pytest.mark.parametrize("kind", ["nmss", "pid", "proportional"])
@pytest.mark.parametrize("stepwise", [False, True])
def test_a_controller_that_refuses_a_sample_stops_the_run_with_its_reason(start, kind, stepwise):
    # From sample ``start`` on the reference is 1e308: the step overflows and raises (the
    # proportional controller's u = -10 e is infinite while its state, the last error, and
    # its applied command stay finite). The samples before are those of a run that stops
    # there, with the plant's own limits.
    def build():
        if kind == "pid":
            return PIDController(kp=10.0, dt=1.0, limits=CS2_LIMITS)
        if kind == "proportional":
            return Proportional(10.0, CS2_LIMITS)
        return nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS)

    plant_limits = Limits(-0.5, 0.5)
    c = build()
    r = np.where(np.arange(20) < start, 1.0, 1e308)
    with pytest.raises(SimulationError) as info:
        simulate_loop(
            CS2, Stepwise(c) if stepwise else c, steps=20, reference=r, limits=plant_limits
        )
    message = str(info.value)
    assert message.startswith(f"closed-loop simulation stopped at sample {start} of 20: ")
    assert "reference = 1e+308 overflows: non-finite command" in message
    partial = info.value.partial
    assert partial.output.size == partial.applied.size == partial.u_tilde.size == start
    if start:
        clean = simulate_loop(CS2, build(), steps=start, reference=1.0, limits=plant_limits)
        np.testing.assert_array_equal(partial.output, clean.output)
        np.testing.assert_array_equal(partial.applied, clean.applied)
        assert np.abs(clean.applied).max() > 0.5  # the plant's limits bind


def test_defaults_a_loop_at_rest_stays_at_rest():
    # No reference, no disturbance, no noise: the plant from rest stays there; one sample is
    # a run too.
    for steps in (1, 25):
        run = simulate_loop(CS2, nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS), steps=steps)
        for name in ("reference", "disturbance", "output", "measurement", "command"):
            np.testing.assert_array_equal(getattr(run, name), np.zeros(steps), err_msg=name)


def test_series_of_integers_are_taken_as_floats_and_bad_samples_named():
    run = simulate_loop(CS2, nmss_controller(CS2, CS2_DC), steps=5, reference=np.arange(5))
    np.testing.assert_array_equal(run.reference, [0.0, 1.0, 2.0, 3.0, 4.0])
    assert run.reference.dtype == np.float64 and run.disturbance.dtype == np.float64
    run = simulate_loop(CS2, nmss_controller(CS2, CS2_DC), steps=5, disturbance=lambda k: k)
    assert run.disturbance.dtype == np.float64 and run.disturbance[4] == 4.0
    with pytest.raises(ConfigurationError) as info:
        simulate_loop(CS2, nmss_controller(CS2, CS2_DC), steps=5, disturbance=[0, 0, 0, np.inf, 1])
    assert str(info.value) == "disturbance must be finite; sample 3 is inf"


class BangBang(Controller):
    """A controller of the user's own (not a LinearController): +-1 by the error's sign, as ints."""

    def __init__(self):
        self.dt, self.limits, self.on_nonfinite = 1.0, Limits(-1.0, 1.0), "raise"
        self.reset()

    def reset(self):
        self._last = (0.0, 0, 0, 0, 0.0, False, False, 0.0)

    def step(self, measurement, reference):
        u = -1 if measurement > reference else 1
        self._last = (measurement - reference, u, u, u, 0.0, False, False, 0.0)
        return u

    def track(self, measurement, reference, applied):
        self.step(measurement, reference)

    @property
    def internals(self):
        from controllers import Internals

        return Internals(*self._last)

    def snapshot(self):
        return self._last

    def restore(self, snapshot):
        self._last = snapshot


def test_any_controller_runs_stepwise_and_its_series_are_floats():
    run = simulate_loop(CS2, BangBang(), steps=60, reference=1.0)
    for name in ("output", "command", "applied", "u_tilde", "disturbance_estimate"):
        assert getattr(run, name).dtype == np.float64, name
    sim = PlantSimulator(CS2, limits=Limits(-1.0, 1.0))
    y = [sim.output] + [sim.advance(u) for u in run.applied[:-1]]
    np.testing.assert_array_equal(run.output, y)
    np.testing.assert_array_equal(run.applied, np.where(run.output > 1.0, -1.0, 1.0))
