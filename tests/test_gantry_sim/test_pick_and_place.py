"""The closed loop on the MuJoCo gantry: pick and place, determinism, faults."""

import math

import mujoco
import numpy as np
import pytest

from gantry_sim.design.kinds import reference_nmss_controller
from gantry_sim.rig.mjcf import AXES, SCENE
from gantry_sim.rig.physics import GantryPhysics
from gantry_sim.rig.run import GantryRunError, run_gantry


def _controllers(**options):
    return {a: reference_nmss_controller(a, **options) for a in AXES}


@pytest.fixture(scope="module")
def thirty_cycles():
    return run_gantry(_controllers(), cycles=30, seed=0)


@pytest.mark.slow
def test_thirty_cycles_pick_every_part_after_the_fifth(thirty_cycles):
    run = thirty_cycles
    assert run.counts.arrived == 30
    picks = [e for e in run.events if e.kind == "picked"]
    places = [e for e in run.events if e.kind == "placed"]
    cycle = run.task.cycle_period
    # Every cycle after the first 5 picks its part from the moving belt and places it
    # (the last part is still in the gripper when the run ends).
    for c in range(5, 30):
        assert any(c * cycle <= e.time < (c + 1) * cycle for e in picks), f"cycle {c}: no pick"
    for c in range(5, 29):
        assert any((c + 1) * cycle <= e.time < (c + 2) * cycle for e in places), f"cycle {c}"
    assert run.counts.missed == 0


# docs/explanation/performance.md ("Gantry"): in 30 cycles on the servo drives with the
# encoders' counts alone, "the per-cycle RMS tracking error falls from about 2300, 2000 and
# 1200 um in the first cycle to about 5.6, 8.4 and 19 um (X, Y, Z)". The margins: the runs
# amplify last-bit differences of LAPACK across CPUs and BLAS kernels to up to 0.5 % of a
# figure, and the figures are rounded (to 50 um: up to 2 %, and to 0.1 um: up to 1 %, of
# them); measured here: 2315, 2028, 1189 um and 5.59, 8.37, 19.33 um (the median of the last
# 10 cycles).
README_FIRST_CYCLE_UM = {"x": 2300.0, "y": 2000.0, "z": 1200.0}
README_LEVEL_UM = {"x": 5.6, "y": 8.4, "z": 19.0}


@pytest.mark.slow
@pytest.mark.parametrize(
    "axis",
    [
        "x",
        "y",
        "z",
    ],
)
def test_per_cycle_error_falls_as_the_readme_says(thirty_cycles, axis):
    rms = thirty_cycles.axes[axis].rms_by_cycle(thirty_cycles.task.samples_per_cycle) * 1e6
    assert rms[0] == pytest.approx(README_FIRST_CYCLE_UM[axis], rel=0.025)
    assert np.median(rms[-10:]) == pytest.approx(README_LEVEL_UM[axis], rel=0.065)
    # The fall from the first cycle to the last: the stated ratio (about 430 times on X, 270
    # on Y, 63 on Z) less 3 %, 0.5 % for the CPUs and the rest for its figures' rounding
    # (measured: 424, 271 and 62 times).
    ratio = README_FIRST_CYCLE_UM[axis] / README_LEVEL_UM[axis]
    assert rms[0] / rms[-1] >= 0.97 * ratio


@pytest.mark.slow
@pytest.mark.parametrize("axis", AXES)
def test_per_cycle_error_falls_while_learning_and_stays(thirty_cycles, axis):
    rms = thirty_cycles.axes[axis].rms_by_cycle(thirty_cycles.task.samples_per_cycle)
    # Below a fiftieth of the first cycle's by the last (measured: 424, 271 and 62 times).
    assert rms[-1] <= rms[0] / 50
    floor = np.median(rms[-10:])
    # Falls cycle by cycle while learning (above twice the final level), then stays at the
    # level set by the harmonics above the internal model's tenth.
    learning = np.flatnonzero(rms > 2 * floor)
    assert learning.size and np.all(np.diff(rms[: learning[-1] + 2]) < 0)
    assert np.all(rms[learning[-1] + 1 :] < 2 * floor)
    # The saturation limits are never reached in the task (drive +-10 V).
    assert not thirty_cycles.axes[axis].saturated.any()


def test_same_seed_same_bits_other_seed_differs():
    noisy = {"noise_std": 10e-6}  # the seed draws the sensor noise (none by default)
    a = run_gantry(_controllers(), cycles=2, seed=3, **noisy)
    b = run_gantry(_controllers(), cycles=2, seed=3, **noisy)
    c = run_gantry(_controllers(), cycles=2, seed=4, **noisy)
    for axis in AXES:
        np.testing.assert_array_equal(a.axes[axis].measurement, b.axes[axis].measurement)
        np.testing.assert_array_equal(a.axes[axis].applied, b.axes[axis].applied)
        assert not np.array_equal(a.axes[axis].measurement, c.axes[axis].measurement)
    assert a.events == b.events


def _series_equal(a, b):
    for axis in AXES:
        for field in a.axes[axis].__dataclass_fields__:
            np.testing.assert_array_equal(
                getattr(a.axes[axis], field), getattr(b.axes[axis], field), err_msg=field
            )
    assert a.events == b.events


def test_sleeping_parked_parts_change_no_result():
    # The model lets bodies at rest sleep (the parked parts): a run must be the same, bit for
    # bit, as one with sleeping disabled, and the parked parts must really be asleep.
    physics = GantryPhysics()
    asleep = []

    class Watch(GantryPhysics):
        def step(self, n):
            super().step(n)
            asleep.append([int(self.data.body_awake[p["body"]]) for p in self.parts])

    watched = Watch()
    with_sleep = run_gantry(_controllers(), cycles=2, seed=5, physics=watched)
    flags = physics.model.opt.enableflags
    assert flags & int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    physics.model.opt.enableflags = flags & ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    without = run_gantry(_controllers(), cycles=2, seed=5, physics=physics)
    _series_equal(with_sleep, without)
    np.testing.assert_array_equal(with_sleep.scene["position"], without.scene["position"])
    asleep = np.array(asleep)
    sleeping = int(mujoco.mjtSleepState.mjS_ASLEEP)
    # Parts 1-3 stay parked all run: asleep after their first few steps, to the end.
    assert np.all(asleep[5:, 1:] == sleeping)
    # Part 0 is awake from its arrival (t = 0.2 s) until it is parked in the bin again; parked
    # at 2.12 s, it falls asleep, and wakes when it is put on the belt again at 2.2 s.
    assert np.all(asleep[20:200, 0] != sleeping)
    assert asleep[219, 0] == sleeping
    assert np.all(asleep[220:400, 0] != sleeping)


@pytest.mark.parametrize("drive", ["servo", "ideal-damper"])
def test_replayed_physics_reproduces_the_run(drive):
    # The benchmark's baseline steps the run's drive inputs and task events with no
    # controller: it must be the same physics, bit for bit, on either drive (the servo's:
    # its DAC, I^2 t fold-back and anti-windup, its rig's ripple and Stribeck forces).
    from gantry_sim.bench import replay_physics

    physics = GantryPhysics() if drive == "servo" else GantryPhysics(SCENE)
    assert physics.servo == (drive == "servo")
    run = run_gantry(_controllers(), cycles=2, seed=2, physics=physics)
    assert physics.has_rate_forces  # the drives' rig, every effect on
    final = (physics.qpos.copy(), physics.data.qvel.copy(), physics.data.act.copy())
    stats = physics.take_drive_stats()

    def limits():
        return [physics.force_limit(a) for a in AXES] if physics.servo else []

    before = limits()
    events = replay_physics(run, physics)
    np.testing.assert_array_equal(physics.qpos, final[0])
    np.testing.assert_array_equal(physics.data.qvel, final[1])
    np.testing.assert_array_equal(physics.data.act, final[2])
    assert physics.take_drive_stats() == stats
    assert limits() == before
    assert events == run.events


def test_the_bare_inputs_loop_is_the_runs_physics_without_the_projects_work():
    # On the ideal rig (no ripple, no Stribeck level) and within the force limits (no
    # anti-windup, no fold-back), MuJoCo alone with the run's inputs is the run's physics.
    from gantry_sim.bench import bare_inputs_physics
    from gantry_sim.rig.axis_rig import IDEAL

    physics = GantryPhysics()
    run = run_gantry(_controllers(), cycles=2, seed=2, physics=physics, rig=IDEAL)
    assert not physics.has_rate_forces and not any(physics.folded_back())
    assert all(at == 0 for _, _, _, at, _ in physics.take_drive_stats().values())
    final = (physics.qpos.copy(), physics.data.qvel.copy(), physics.data.act.copy())
    events = bare_inputs_physics(run, physics)
    np.testing.assert_array_equal(physics.qpos, final[0])
    np.testing.assert_array_equal(physics.data.qvel, final[1])
    np.testing.assert_array_equal(physics.data.act, final[2])
    assert events == run.events


def test_scene_poses_follow_the_parts_through_their_events():
    physics = GantryPhysics()
    run = run_gantry(_controllers(), cycles=2, seed=0, physics=physics)
    body = run.scene["bodies"].index("part_0")
    position = run.scene["position"][:, body]
    dt = run.task.control_dt
    arrived = next(e for e in run.events if e.kind == "arrived" and e.part == 0)
    placed = next(e for e in run.events if e.kind == "placed" and e.part == 0)
    np.testing.assert_allclose(
        position[round(arrived.time / dt)], physics.arrival_position(), rtol=0, atol=1e-12
    )
    # Once placed, the part is parked again, at rest where the model keeps it.
    parked = physics.model.body_pos[physics.parts[0]["body"]]
    np.testing.assert_allclose(position[round(placed.time / dt)], parked, rtol=0, atol=1e-9)
    # Held between the pick and the release (t = 2 s), it moves with the gripper while the
    # gripper travels centimetres: the weld (MuJoCo's default softness) lets it sway 0.5 mm.
    picked = next(e for e in run.events if e.kind == "picked" and e.part == 0)
    held = slice(round(picked.time / dt) + 1, round(2.0 / dt))
    gripper = run.scene["position"][held, run.scene["bodies"].index("z_carriage")]
    offset = position[held] - gripper
    assert np.ptp(gripper, axis=0).max() > 0.02
    assert np.ptp(offset, axis=0).max() < 1e-3


def test_diverging_physics_stops_with_the_axis_and_the_time():
    physics = GantryPhysics(SCENE)  # its stiff drive excites the spring in the first period
    joint = mujoco.mj_name2id(physics.model, mujoco.mjtObj.mjOBJ_JOINT, "y_head")
    physics.model.jnt_stiffness[joint] *= 1e9  # an explicit spring far past stability
    with pytest.raises(GantryRunError) as info:
        run_gantry(_controllers(), cycles=1, physics=physics)
    message = str(info.value)
    assert "physics diverged" in message and "axis y" in message
    assert "t = 0.0" in message
    assert "t = 0.0100 s" in message  # the step from the first sample to the second
    # The partial run holds the one period the controllers completed (t = 0), the physics'
    # step after it diverged: one sample on every axis, finite, and the scene's pose of it.
    partial = info.value.partial
    np.testing.assert_array_equal(partial.time, [0.0])
    for a in AXES:
        series = partial.axes[a]
        assert series.error.size == series.applied.size == 1, a
        assert np.isfinite(series.measurement).all() and np.isfinite(series.applied).all(), a
    assert partial.scene["position"].shape[0] == 1


class DropOut(GantryPhysics):
    """The X sensor reads NaN for one control period at t = 0.5 s."""

    def position(self, axis):
        value = super().position(axis)
        if axis == "x" and abs(self.time - 0.5) < 1e-9:
            return math.nan
        return value


def test_non_finite_sensor_with_raising_controllers_stops_the_run():
    with pytest.raises(GantryRunError, match=r"controller fault at t = 0\.50 s.*measurement = nan"):
        run_gantry(_controllers(), cycles=1, physics=DropOut())


def test_non_finite_sensor_with_holding_controllers_holds_and_flags():
    run = run_gantry(_controllers(on_nonfinite="hold"), cycles=1, physics=DropOut())
    x = run.axes["x"]
    k = 50
    assert x.fault[k] and not x.fault[k - 1] and not x.fault[k + 1]
    assert x.applied[k] == x.applied[k - 1]
    assert np.all(np.isfinite(x.applied))


def test_payload_loads_the_z_drive_and_is_rejected():
    # On the ideal-damper drives, where the command that holds a weight is in closed form (the
    # servo drives' integral action holds it with no steady change of the command).
    physics = GantryPhysics(SCENE)
    loaded = run_gantry(_controllers(), cycles=4, physics=physics, payload=(3.0, 0.05), seed=0)
    plain = run_gantry(_controllers(), cycles=4, physics=physics, seed=0)
    # Unbalanced 50 g: the Z command rises by what holds its weight through the drive's gain,
    # 0.05 kg * 9.81 m/s^2 / 19.4759 N/V = 0.025 V (models/gantry.xml).
    steady = slice(400, 800)
    shift = np.mean(loaded.axes["z"].applied[steady] - plain.axes["z"].applied[steady])
    assert shift == pytest.approx(0.05 * 9.81 / 19.4759, rel=0.1)
    assert np.max(np.abs(loaded.axes["z"].error[700:])) < 1e-4
    physics.reset()
    assert physics.model.body_gravcomp[physics._gripper_body] == 1.0


def test_a_divergence_names_its_axis_its_warnings_and_its_time():
    """Stepped directly, a spring far past stability on Y's head diverges in the first
    period: PhysicsDivergence carries the axis and the time, and its message names MuJoCo's
    warnings (lower case, without the mjWARN_ prefix) and the largest velocity or
    acceleration of that axis, read from the state MuJoCo left."""
    from gantry_sim.rig.physics import PhysicsDivergence

    physics = GantryPhysics(SCENE)
    joint = mujoco.mj_name2id(physics.model, mujoco.mjtObj.mjOBJ_JOINT, "y_head")
    physics.model.jnt_stiffness[joint] *= 1e9
    physics.set_drive("y", 1.0)
    with pytest.raises(PhysicsDivergence) as info:
        physics.step(physics.substeps(0.01))
    exc, d = info.value, physics.data
    assert exc.axis == "y" and exc.time == physics.time == pytest.approx(0.01)
    dofs = physics.axis_dofs("y")
    worst = np.max(np.abs(np.concatenate((d.qvel[dofs], d.qacc[dofs]))))
    assert np.isfinite(worst) and worst > 1e10
    assert str(exc) == (
        "physics diverged at t = 0.0100 s on axis y (badqacc, badqpos, badqvel; largest "
        f"velocity or acceleration of that axis: {worst:.3g})"
    )


def test_a_non_finite_state_on_every_axis_names_them_all():
    # A NaN velocity on X's carriage spreads through the coupled scene to every axis in one
    # step: no single axis to blame, each named, the warnings MuJoCo counted with them.
    from gantry_sim.rig.physics import PhysicsDivergence

    physics = GantryPhysics(SCENE)
    physics.step(10)
    physics.data.qvel[physics.axis_dofs("x")[0]] = math.nan
    with pytest.raises(PhysicsDivergence) as info:
        physics.step(1)
    exc = info.value
    assert str(exc) == (
        "physics diverged at t = 0.0110 s on axes x, y, z (badqacc, badqvel; each a "
        "non-finite state)"
    )
    assert exc.axis in AXES and exc.time == physics.time


def test_a_divergence_on_several_axes_blames_the_first_in_axis_order():
    # The documented rule (PhysicsDivergence): with Y and Z both non-finite, the axis is Y.
    physics = GantryPhysics(SCENE)
    for a in ("y", "z"):
        physics.data.qvel[physics.axis_dofs(a)] = math.nan
    exc = physics._divergence(physics._warning_counts())
    assert exc.axis == "y" and "on axes y, z" in str(exc)
