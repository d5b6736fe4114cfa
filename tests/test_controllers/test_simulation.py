import numpy as np
import pytest
from scipy import signal

from controllers import (
    ConfigurationError,
    Controller,
    Limits,
    PlantSimulator,
    SimulationError,
    minimal_controller,
    nmss_controller,
    simulate_loop,
)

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
    with pytest.raises(ConfigurationError, match="needs an rng"):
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
