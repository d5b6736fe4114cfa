"""The steppable environment: stepping it by hand gives run_gantry's series bit for bit; the
effects act at their points of the period; a run restarts with reset."""

import numpy as np
import pytest

from controllers import NonFiniteMeasurementError
from gantry_sim import GantryEnv, build_controller, default_controllers, run_gantry
from gantry_sim.config import load_scenario
from gantry_sim.rig import (
    AXES,
    Effect,
    InputDisturbance,
    PayloadChange,
    Switch,
    TaskSpec,
)
from gantry_sim.rig.servo import quantize

FIELDS = ("reference", "measurement", "command", "applied", "disturbance_estimate", "u_tilde")


def _effects():
    sc = load_scenario("disturbance-rejection")
    return sc, [
        *(InputDisturbance(a, f) for a, f in sc.disturbances.items()),
        PayloadChange(3.0, 0.05),
        Switch("x", 2.5, build_controller("pid", "x"), name="nmss -> pid", kind="pid"),
    ]


def test_stepping_by_hand_gives_run_gantrys_series_bit_for_bit():
    sc, effects = _effects()
    steps = 4 * TaskSpec().samples_per_cycle
    run = run_gantry(
        default_controllers(),
        cycles=4,
        seed=5,
        disturbances=sc.disturbances,
        payload=(3.0, 0.05),
        switches=[effects[-1]],
    )
    _, effects = _effects()  # fresh controllers for the switch
    env = GantryEnv(default_controllers(), effects=effects, seed=5)
    samples = [env.step() for _ in range(steps)]
    for a in AXES:
        series = run.axes[a]
        for f in FIELDS:
            np.testing.assert_array_equal(
                [getattr(s.axes[a], f) for s in samples], getattr(series, f)
            )
        np.testing.assert_array_equal([s.axes[a].error for s in samples], series.error)
        np.testing.assert_array_equal([s.axes[a].disturbance for s in samples], series.disturbance)
        np.testing.assert_array_equal([s.axes[a].saturated for s in samples], series.saturated)
    np.testing.assert_array_equal([s.time for s in samples], run.time)
    events = [e for s in samples for e in s.events]
    assert events == run.events and len(events) > 8
    assert env.switches == run.switches and env.switches[0].name == "nmss -> pid"
    assert env.controllers["x"] is effects[-1].controller


def test_reset_starts_the_same_run_again_and_a_new_seed_another():
    # The seed draws the sensor noise (none by default on the servo drives).
    env = GantryEnv(default_controllers(), seed=1, noise_std=10e-6)
    first = [env.step().axes["y"].measurement for _ in range(300)]
    env.reset()
    again = [env.step().axes["y"].measurement for _ in range(300)]
    env.reset(seed=2)
    other = [env.step().axes["y"].measurement for _ in range(300)]
    assert first == again
    assert first != other
    assert env.index == 300 and env.time == pytest.approx(3.0)


class _Probe(Effect):
    """Logs the hooks in the order the environment calls them, offsets the Y measurement by
    1 mm and adds 0.25 V to the Z drive."""

    def __init__(self):
        self.calls = []

    def reset(self, env, seed):
        self.calls.append(("reset", seed))

    def begin_period(self, env, k, t):
        self.calls.append(("begin", k))

    def measure(self, j, k, value):
        self.calls.append(("measure", AXES[j]))
        return value + (1e-3 if AXES[j] == "y" else 0.0)

    def drive(self, axis, t):
        self.calls.append(("drive", axis))
        return 0.25 if axis == "z" else 0.0

    def end_period(self, env, k, sample):
        self.calls.append(("end", k, sample.index))


def test_effects_act_at_their_points_of_the_period():
    probe = _Probe()
    env = GantryEnv(default_controllers(), noise_std=0.0, effects=[probe], seed=4)
    assert probe.calls == [("reset", 4)]  # the environment starts its first run
    probe.calls.clear()
    sample = env.step()
    # Per axis: the sensor, then (after the controller) the drive; the end hook sees the period.
    assert probe.calls == [
        ("begin", 0),
        ("measure", "x"),
        ("drive", "x"),
        ("measure", "y"),
        ("drive", "y"),
        ("measure", "z"),
        ("drive", "z"),
        ("end", 0, 0),
    ]
    y, z = sample.axes["y"], sample.axes["z"]
    assert y.measurement == y.position + 1e-3  # noise off: the probe's offset alone
    assert z.disturbance == 0.25 and sample.axes["x"].disturbance == 0.0
    # The drive input received applied + disturbance: the Z carriage is pushed by 0.25 V,
    # through the servo drive's 16-bit DAC (its nearest code, 0.24994 V).
    assert env.physics.data.ctrl[env.physics.actuator_index("z")] == quantize(z.applied + 0.25)


def test_a_fault_stops_the_environment_until_reset():
    class Blind(Effect):
        def measure(self, j, k, value):
            return float("nan") if k == 5 and j == 1 else value

    env = GantryEnv(default_controllers(), effects=[Blind()])
    for _ in range(5):
        env.step()
    with pytest.raises(NonFiniteMeasurementError):
        env.step()
    assert env.partial_sample is None  # the Y controller did not complete the period
    with pytest.raises(RuntimeError, match="call reset"):
        env.step()
    env.reset()
    assert env.step().index == 0


def test_bad_construction_is_refused_with_the_rule():
    controllers = default_controllers()
    with pytest.raises(ValueError, match="controllers must be given for axes"):
        GantryEnv({"x": controllers["x"]})
    with pytest.raises(TypeError, match=r"must be a controllers\.Controller"):
        GantryEnv({**controllers, "z": object()})
    with pytest.raises(TypeError, match="effects must be"):
        GantryEnv(controllers, effects=[lambda t: 0.0])
    with pytest.raises(ValueError, match=r"designed for 0\.01 s but the task runs at 0\.02 s"):
        GantryEnv(controllers, task=TaskSpec(control_dt=0.02))
    with pytest.raises(ValueError, match="seed must be a whole number"):
        GantryEnv(controllers).reset(seed=-1)


class _NaNDrive(Effect):
    """Effects' volts that are not a number on the Y drive from period 3 on."""

    def drive(self, axis, t):
        return float("nan") if axis == "y" and t >= 0.03 - 1e-12 else 0.0


def test_a_non_finite_drive_input_never_reaches_the_drive():
    from gantry_sim.rig.env import DriveInputError

    env = GantryEnv(default_controllers(), effects=[_NaNDrive()])
    for _ in range(3):
        env.step()
    with pytest.raises(
        DriveInputError, match=r"non-finite drive input nan on axis y at t = 0\.03 s"
    ):
        env.step()
    assert np.all(np.isfinite(env.physics.data.ctrl))
    # With the controllers set to hold: the last drive input is held and the sample flagged.
    held = default_controllers(on_nonfinite="hold")
    env = GantryEnv(held, effects=[_NaNDrive()])
    samples = [env.step() for _ in range(10)]
    y = [s.axes["y"] for s in samples]
    assert not any(s.fault for s in y[:3]) and all(s.fault for s in y[3:])
    assert all(s.applied == y[2].applied for s in y[3:])
    assert np.all(np.isfinite(env.physics.data.ctrl))


def test_an_axis_driven_past_its_travel_hits_the_end_stop_and_is_reported(tmp_path):
    import json

    from gantry_sim.cli import main

    path = tmp_path / "push.toml"
    path.write_text(
        "[scenario]\ncycles = 2\n[axes.x]\n"
        'disturbance = { kind = "step", amplitude = 1e6, start_s = 0.5 }\n'
    )
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["end_stops"]["x"] >= 1 and summary["end_stops"]["y"] == 0
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    stops = [e for e in events if e["kind"] == "end_stop"]
    assert stops and stops[0]["axis"] == "x" and stops[0]["time_s"] > 0.5
    # The carriage is held at its travel: the measured position never goes far past it.
    from gantry_sim.output.stream import read_series

    _, axes = read_series(out)
    x_position = axes["x"].reference + axes["x"].error  # the true position, m
    assert np.max(x_position) < 0.35 + 0.01
