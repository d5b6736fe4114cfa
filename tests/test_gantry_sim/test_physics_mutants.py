"""GantryPhysics's settings and readings that the other physics tests leave aside (found by
mutation testing, scripts/mutation.py), each against an independent expectation: the servo
drives' effects turned off, the physics step's rules, a copy's scene and step, the open
loop's checks, the end stops, the payload, the conveyor, the parts, the servo scene's
checks, and the drive statistics against the forces read step by step, on both physics
backends."""

from __future__ import annotations

import math
import re

import mujoco
import numpy as np
import pytest

from gantry_sim.rig import native
from gantry_sim.rig.mjcf import AXES, MODEL_DIR, SCENE, SERVO_SCENE
from gantry_sim.rig.physics import MIN_TIMESTEP, GantryPhysics, PhysicsDivergence
from gantry_sim.rig.servo import DAC_LSB, DRIVES

BACKENDS = ["native", "python"] if native._cphysics is not None else ["python"]
OBJ = mujoco.mjtObj


def _physics(monkeypatch, backend: str, path=SERVO_SCENE, **kwargs) -> GantryPhysics:
    monkeypatch.setenv(native.PHYSICS_VARIABLE, backend)
    ph = GantryPhysics(path, **kwargs)
    assert ph.physics_backend == backend
    return ph


def _id(model, kind, name: str) -> int:
    i = mujoco.mj_name2id(model, kind, name)
    assert i >= 0, name
    return i


# --- the servo drives' effects (set_drive_effects) ----------------------------------------


@pytest.mark.parametrize("given", [{"force_limit": 1}, {"dac": "no"}, {"force_limit": None}])
def test_the_drive_effects_are_turned_on_or_off_by_true_or_false_only(given):
    ph = GantryPhysics(SERVO_SCENE)
    ((name, value),) = given.items()
    with pytest.raises(
        TypeError, match=rf"^{name} must be True or False; got {re.escape(repr(value))}$"
    ):
        ph.set_drive_effects(**given)
    assert ph.drive_effects == {"force_limit": True, "dac": True}


def test_the_ideal_damper_drives_have_no_drive_effect_to_turn_off():
    ph = GantryPhysics(SCENE)
    message = r"^scene\.xml has the ideal-damper drives: no force limit or DAC to turn off$"
    for given in ({"force_limit": False}, {"dac": False}, {"force_limit": False, "dac": False}):
        with pytest.raises(ValueError, match=message):
            ph.set_drive_effects(**given)
    ph.set_drive_effects(force_limit=True, dac=True)  # nothing to change: taken
    assert ph.drive_effects == {"force_limit": True, "dac": True}


def test_without_the_dac_a_servo_drive_takes_its_command_as_given():
    # A third of a DAC count: 0 V through the DAC, the command itself without it, into both
    # actuators of the PI loop; a reset keeps the setting.
    ph = GantryPhysics(SERVO_SCENE)
    ph.set_drive_effects(dac=False)
    assert ph.drive_effects == {"force_limit": True, "dac": False}
    ph.reset()
    for a in AXES:
        p, i = ph.actuator_indices(a)
        ph.set_drive(a, 1e-4)
        assert ph.data.ctrl[p] == ph.data.ctrl[i] == 1e-4, a
    ph.set_drive_effects()  # both on again
    ph.set_drive("y", 1e-4)
    p, i = ph.actuator_indices("y")
    assert ph.data.ctrl[p] == ph.data.ctrl[i] == 0.0
    ph.set_drive("y", 2e-4)
    assert ph.data.ctrl[p] == ph.data.ctrl[i] == DAC_LSB


@pytest.mark.parametrize("backend", BACKENDS)
def test_without_the_force_limit_the_loop_pushes_past_the_peak_rating_and_never_folds(
    monkeypatch, backend
):
    # +10 V on X from rest: the PI loop's force exceeds the 1 kN peak rating at once, and
    # against the end stop it stays there; the heat above the continuous rating is still
    # accounted for (the budget's share, from the forces read step by step, passes 1), but
    # the limit never folds back and no step is at a force limit. A reset keeps the setting.
    ph = _physics(monkeypatch, backend)
    ph.set_drive_effects(force_limit=False)
    ph.reset()
    assert ph.drive_effects == {"force_limit": False, "dac": True}
    drive, h = DRIVES["x"], ph.timestep
    ph.set_drive("x", 10.0)
    heat, peak_use, forces = 0.0, 0.0, []
    for _ in range(round(0.6 / h)):
        ph.step(1)
        f = ph.motor_force("x")
        forces.append(f)
        heat = max(0.0, heat + (f * f - drive.continuous_force_n**2) * h)
        peak_use = max(peak_use, heat / drive.thermal_capacity)
        assert ph.at_force_limits() == (False, False, False)
    assert forces[0] > drive.peak_force_n and max(forces) > 2 * drive.peak_force_n
    assert peak_use > 1.0 and ph.folded_back() == (False, False, False)
    assert ph.force_limit("x") == drive.peak_force_n
    steps, f2, peak, at_limit, use = ph.take_drive_stats()["x"]
    assert (steps, at_limit) == (len(forces), 0)
    assert peak == max(abs(f) for f in forces)
    assert f2 == pytest.approx(sum(f * f for f in forces), rel=1e-12)
    assert use == pytest.approx(peak_use, rel=1e-9)
    ph.set_drive_effects()  # on again: clamped to the peak rating
    ph.set_drive("x", 10.0)
    ph.step(1)
    assert ph.motor_force("x") == pytest.approx(drive.peak_force_n, rel=1e-9)
    assert ph.at_force_limits()[0]


# --- the drive statistics, step by step ---------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_drive_statistics_are_those_of_the_forces_read_step_by_step(monkeypatch, backend):
    """take_drive_stats against the motor forces read after each physics step: per axis the
    steps, the sum of F^2, the peak |F|, the steps at the limit in force at the start of the
    step and the peak share of the I^2 t budget (the heat summed from the forces), through
    a fold-back of X (rated 600 N peak, 150 N continuous) and on the other axes; each call
    starts a new window."""
    ph = _physics(monkeypatch, backend)
    ph.set_rig_parameter("x.peak_force", 600.0)
    ph.set_rig_parameter("x.continuous_force", 150.0)
    ph.reset()
    assert ph.take_drive_stats() == {a: (0, 0.0, 0.0, 0, 0.0) for a in AXES}
    assert ph.at_force_limits() == ph.folded_back() == (False, False, False)
    ratings = ph.drive_ratings()
    h = ph.timestep
    heat = dict.fromkeys(AXES, 0.0)
    for window, (steps, volts) in enumerate(((2800, (-10.0, 0.5, -0.5)), (300, (0.0, -1.0, 0.5)))):
        for a, v in zip(AXES, volts, strict=True):
            ph.set_drive(a, v)
        forces = {a: [] for a in AXES}
        at = dict.fromkeys(AXES, 0)
        use = dict.fromkeys(AXES, 0.0)
        for _ in range(steps):
            limits = {a: ph.force_limit(a) for a in AXES}
            ph.step(1)
            for k, a in enumerate(AXES):
                f = ph.motor_force(a)
                forces[a].append(f)
                if abs(f) >= limits[a] * (1 - 1e-9):
                    at[a] += 1
                    assert ph.at_force_limits()[k]
                d = ratings[a]
                heat[a] = max(0.0, heat[a] + (f * f - d.continuous_force_n**2) * h)
                use[a] = max(use[a], heat[a] / d.thermal_capacity)
        stats = ph.take_drive_stats()
        for a in AXES:
            n, f2, peak, at_limit, peak_use = stats[a]
            assert (n, at_limit) == (steps, at[a]), (window, a)
            assert peak == max(abs(f) for f in forces[a]), (window, a)
            assert f2 == pytest.approx(sum(f * f for f in forces[a]), rel=1e-12), (window, a)
            assert peak_use == pytest.approx(use[a], rel=1e-9, abs=1e-15), (window, a)
        if window == 0:
            assert ph.folded_back() == (True, False, False)
            assert ph.force_limit("x") == pytest.approx(150.0)
            assert 0 < stats["x"][3] < steps and stats["x"][4] >= 1.0
    # a window without a physics step is empty
    assert ph.take_drive_stats() == {a: (0, 0.0, 0.0, 0, 0.0) for a in AXES}


# --- the physics step ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        (1, "timestep must be a finite float (s); got 1"),
        ("0.001", "timestep must be a finite float (s); got '0.001'"),
        (math.nan, "timestep must be a finite float (s); got nan"),
        (math.inf, "timestep must be a finite float (s); got inf"),
        (9e-7, "timestep must be at least 1e-06 s; got 9e-07"),
        (-1e-3, "timestep must be at least 1e-06 s; got -0.001"),
    ],
)
def test_a_physics_step_must_be_a_finite_float_of_at_least_a_microsecond(bad, message):
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        GantryPhysics(SCENE, timestep=bad)


def test_the_physics_step_given_replaces_the_mjcfs():
    assert GantryPhysics(SCENE, timestep=MIN_TIMESTEP).timestep == MIN_TIMESTEP  # the finest
    ph = GantryPhysics(SERVO_SCENE, timestep=2.5e-4)
    assert ph.timestep == ph.model.opt.timestep == 2.5e-4
    assert ph.substeps(0.01) == 40
    ph.step(ph.substeps(0.01))
    assert ph.time == pytest.approx(0.01, rel=1e-12)
    mjcf = mujoco.MjModel.from_xml_path(str(SERVO_SCENE)).opt.timestep
    assert GantryPhysics(SERVO_SCENE).timestep == mjcf == 5e-4


def test_a_control_period_is_a_whole_number_of_physics_steps():
    ph = GantryPhysics(SERVO_SCENE)  # 0.5 ms
    assert ph.substeps(0.01) == 20
    assert ph.substeps(5e-4) == 1  # one step
    assert ph.substeps(0.01 * (1 + 1e-10)) == 20  # within the tolerance, 1e-9 of the count
    for bad in (0.0104, 2.5e-4, 0.0):
        with pytest.raises(ValueError) as info:
            ph.substeps(bad)
        assert str(info.value) == (
            f"the control period {bad} s must be a whole multiple of the physics timestep "
            "0.0005 s (set in scene-servo.xml)"
        )
    given = GantryPhysics(SCENE, timestep=3e-3)
    with pytest.raises(
        ValueError, match=r"timestep 0\.003 s \(given as GantryPhysics's timestep\)$"
    ):
        given.substeps(0.01)


@pytest.mark.parametrize("path", [SCENE, SERVO_SCENE])
@pytest.mark.parametrize("backend", BACKENDS)
def test_after_a_step_the_sensors_read_the_state_the_step_left(monkeypatch, backend, path):
    # MuJoCo's own forward pass of the state after the steps gives the position sensors'
    # readings (mj_step leaves them at the state before its last timestep).
    ph = _physics(monkeypatch, backend, path)
    for a, v in zip(AXES, (2.0, -1.5, 1.0), strict=True):
        ph.set_drive(a, v)
    steps = 0
    for n in (1, 7, 40):
        ph.step(n)
        steps += n
        assert ph.time == pytest.approx(steps * ph.timestep, rel=1e-12)
        d = mujoco.MjData(ph.model)
        d.qpos[:], d.qvel[:], d.act[:] = ph.data.qpos, ph.data.qvel, ph.data.act
        mujoco.mj_forward(ph.model, d)
        assert ph.positions() == d.sensordata.tolist()
        assert [ph.position(a) for a in AXES] == d.sensordata.tolist()
        assert abs(ph.positions()[0]) > 0


def _assert_mujoco_error(ph, advance) -> None:
    """``advance`` with an integrator MuJoCo does not know raises a PhysicsDivergence with no
    axis, naming MuJoCo's message; the physics is then reset with the integrator restored."""
    good = ph.model.opt.integrator
    ph.model.opt.integrator = 99
    with pytest.raises(PhysicsDivergence) as info:
        advance()
    exc = info.value
    assert exc.axis is None and exc.time == ph.time
    assert str(exc).startswith(f"MuJoCo stopped the physics at t = {ph.time:.4f} s: ")
    assert "invalid integrator" in str(exc)
    ph.model.opt.integrator = good
    ph.reset()


@pytest.mark.parametrize("path", [SCENE, SERVO_SCENE])
@pytest.mark.parametrize("backend", BACKENDS)
def test_a_mujoco_error_in_a_step_is_a_divergence_with_no_axis(monkeypatch, backend, path):
    # test_native_physics.py's, in this process: an integrator MuJoCo does not know.
    ph = _physics(monkeypatch, backend, path)
    ph.step(4)
    _assert_mujoco_error(ph, lambda: ph.step(3))
    ph.step(3)
    assert ph.time == pytest.approx(3 * ph.timestep)


# --- copies --------------------------------------------------------------------------------


class _Marked(GantryPhysics):
    """A subclass: its copies must be of it."""


def test_a_copy_keeps_its_class_its_scene_and_its_physics_step_at_home():
    ph = _Marked(SCENE, timestep=2.5e-4)
    ph.set_drive("x", 2.0)
    ph.step(100)
    twin = ph.copy()
    assert type(twin) is _Marked and twin.path == ph.path == SCENE and not twin.servo
    assert twin.timestep == 2.5e-4 and twin.time == 0.0 and ph.time > 0
    with pytest.raises(ValueError, match=r"\(given as GantryPhysics's timestep\)$"):
        twin.substeps(0.0101)
    home = GantryPhysics(SCENE)
    np.testing.assert_array_equal(twin.data.qpos, home.data.qpos)
    assert twin.positions() == home.positions()
    mjcf = GantryPhysics(SERVO_SCENE).copy()  # the MJCF's own step, named as such
    assert mjcf.timestep == 5e-4
    with pytest.raises(ValueError, match=r"\(set in scene-servo\.xml\)$"):
        mjcf.substeps(0.0101)


# --- the open loop -------------------------------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_open_loop_refuses_controls_of_another_shape(monkeypatch, backend):
    ph = _physics(monkeypatch, backend)
    nu = ph.model.nu
    for bad in (np.zeros(nu), np.zeros((4, nu + 1)), np.zeros((4, nu - 1)), np.zeros((2, 3, nu))):
        message = f"controls must be (steps, {nu}); got {bad.shape}"
        with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
            ph.open_loop(bad)
    assert ph.time == 0.0
    # any array-like of whole rows, of integers too: the readings of the same floats
    twin = ph.copy()
    out = ph.open_loop([[1] * nu] * 3)
    assert out.shape == (3, ph.model.nsensordata) and ph.time == pytest.approx(3 * ph.timestep)
    assert out.tobytes() == twin.open_loop(np.ones((3, nu))).tobytes()


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_open_loop_that_diverges_raises_naming_the_axis(monkeypatch, backend):
    # Y's head spring far past stability (test_pick_and_place.py's): the sequence stops
    # with a PhysicsDivergence naming Y and the time the physics stopped at.
    ph = _physics(monkeypatch, backend, SCENE)
    joint = _id(ph.model, OBJ.mjOBJ_JOINT, "y_head")
    ph.model.jnt_stiffness[joint] *= 1e9
    controls = np.zeros((20, ph.model.nu))
    controls[:, ph.actuator_index("y")] = 1.0
    with pytest.raises(PhysicsDivergence) as info:
        ph.open_loop(controls)
    exc = info.value
    assert exc.axis == "y" and exc.time == ph.time > 0
    assert str(exc).startswith(f"physics diverged at t = {ph.time:.4f} s on axis y (")


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_mujoco_error_in_an_open_loop_is_a_divergence(monkeypatch, backend):
    # An integrator MuJoCo does not know: mju_error inside mj_step, caught and raised as a
    # PhysicsDivergence with no axis, naming MuJoCo's message.
    ph = _physics(monkeypatch, backend)
    _assert_mujoco_error(ph, lambda: ph.open_loop(np.zeros((5, ph.model.nu))))
    assert ph.open_loop(np.zeros((5, ph.model.nu))).shape == (5, ph.model.nsensordata)


# --- the end stops, the payload, the conveyor, the parts -------------------------------------


def test_a_carriage_is_at_its_end_stop_at_or_past_either_end_of_its_travel():
    ph = GantryPhysics(SCENE)
    m = ph.model
    assert ph.at_end_stops() == (False, False, False)
    for a in AXES:
        j = _id(m, OBJ.mjOBJ_JOINT, f"{a}_carriage")
        adr = int(m.jnt_qposadr[j])
        lo, hi = (float(v) for v in m.jnt_range[j])
        assert ph.travel(a) == (lo, hi) and lo < 0 < hi
        at_stop = [(lo, True), (hi, True), (lo - 1e-3, True), (hi + 1e-3, True)]
        within = [(lo + 1e-6, False), (hi - 1e-6, False), (0.0, False)]
        for q, at in at_stop + within:
            ph.data.qpos[adr] = q
            assert ph.at_end_stops() == tuple(b == a and at for b in AXES), (a, q)
            assert ph.carriage_position(a) == q
        ph.data.qpos[adr] = 0.0


@pytest.mark.parametrize("bad", [-0.1, -math.inf, math.inf, math.nan])
def test_a_payload_must_be_a_finite_mass_of_at_least_zero(bad):
    ph = GantryPhysics(SCENE)
    with pytest.raises(ValueError, match=f"^payload mass must be >= 0 kg; got {bad}$"):
        ph.set_payload(bad)


def test_a_payload_adds_its_mass_to_the_gripper_and_leaves_its_weight_unbalanced():
    # The gripper's gravity compensation still balances the carriage's own weight only.
    ph = GantryPhysics(SCENE)
    model = mujoco.MjModel.from_xml_path(str(SCENE))
    g = _id(model, OBJ.mjOBJ_BODY, "z_carriage")
    base = float(model.body_mass[g])
    assert model.body_gravcomp[g] == 1.0
    ph.set_payload(0.25)
    assert ph.model.body_mass[g] == base + 0.25
    assert ph.model.body_mass[g] * ph.model.body_gravcomp[g] == pytest.approx(base, rel=1e-12)
    ph.set_payload(0.0)
    assert (ph.model.body_mass[g], ph.model.body_gravcomp[g]) == (base, 1.0)


def test_the_belt_runs_at_the_speed_set_until_a_reset_restores_the_mjcfs():
    ph = GantryPhysics(SCENE)
    model = mujoco.MjModel.from_xml_path(str(SCENE))
    mjcf = float(model.geom_surfacevel[_id(model, OBJ.mjOBJ_GEOM, "conveyor_belt"), 0])
    assert ph.belt_speed() == ph.nominal_belt_speed == mjcf > 0
    ph.set_belt_speed(0.1)
    assert ph.belt_speed() == 0.1 and ph.nominal_belt_speed == mjcf
    ph.reset()
    assert ph.belt_speed() == mjcf


def test_each_ideal_damper_drive_is_its_named_actuator():
    ph = GantryPhysics(SCENE)
    for a in AXES:
        i = _id(ph.model, OBJ.mjOBJ_ACTUATOR, f"{a}_drive")
        assert ph.actuator_index(a) == i and ph.actuator_indices(a) == (i,)
        ph.set_drive(a, 0.3)
        assert ph.data.ctrl[i] == 0.3  # no DAC on these drives
    servo = GantryPhysics(SERVO_SCENE)
    for a in AXES:
        assert servo.actuator_index(a) == _id(servo.model, OBJ.mjOBJ_ACTUATOR, f"{a}_drive")


def test_a_part_placed_at_arrival_sits_there_moving_at_its_speed_until_parked():
    ph = GantryPhysics(SCENE)
    m = ph.model
    arrival = m.site_pos[_id(m, OBJ.mjOBJ_SITE, "part_arrival")]
    np.testing.assert_array_equal(ph.arrival_position(), arrival)
    np.testing.assert_array_equal(
        ph.bin_position(), m.site_pos[_id(m, OBJ.mjOBJ_SITE, "bin_center")]
    )
    compiled = mujoco.MjModel.from_xml_path(str(SCENE))
    for i in (0, 2):
        body = _id(m, OBJ.mjOBJ_BODY, f"part_{i}")
        joint = _id(m, OBJ.mjOBJ_JOINT, f"part_{i}_free")
        q, v = int(m.jnt_qposadr[joint]), int(m.jnt_dofadr[joint])
        ph.place_at_arrival(i, offset=0.03, speed=0.05)
        np.testing.assert_allclose(
            ph.part_position(i), arrival + np.array([0.03, 0.0, 0.0]), atol=1e-12
        )
        np.testing.assert_array_equal(ph.data.qpos[q + 3 : q + 7], [1.0, 0.0, 0.0, 0.0])
        np.testing.assert_array_equal(ph.data.qvel[v : v + 6], [0.05, 0, 0, 0, 0, 0])
        assert m.body_gravcomp[body] == 0.0  # under gravity, on the belt
        ph.place_at_arrival(i)  # at the spot, at rest
        np.testing.assert_allclose(ph.part_position(i), arrival, atol=1e-12)
        np.testing.assert_array_equal(ph.data.qvel[v : v + 6], 0.0)
        ph.data.qvel[v : v + 6] = 0.1
        ph.park(i)  # where the MJCF puts it, floating
        np.testing.assert_array_equal(ph.data.qpos[q : q + 3], compiled.body_pos[body])
        np.testing.assert_array_equal(ph.data.qvel[v : v + 6], 0.0)
        assert m.body_gravcomp[body] == 1.0


def test_placing_or_parking_a_part_touches_its_own_free_joint_only():
    # A free joint has 7 positions (position, quaternion) and 6 velocities (MuJoCo's rule):
    # placing or parking part i writes those of part_<i>_free and leaves every other part's
    # state, and the axes', as they were, the next part's first velocity too.
    ph = GantryPhysics(SCENE)
    m = ph.model
    assert len(ph.parts) > 1
    for i in range(len(ph.parts)):
        joint = _id(m, OBJ.mjOBJ_JOINT, f"part_{i}_free")
        q, v = int(m.jnt_qposadr[joint]), int(m.jnt_dofadr[joint])
        own_q, own_v = np.arange(q, q + 7), np.arange(v, v + 6)
        for move in (ph.park, ph.place_at_arrival):
            ph.data.qvel[:] = 0.25
            qpos = ph.data.qpos.copy()
            move(i)
            np.testing.assert_array_equal(ph.data.qvel[own_v], 0.0)
            np.testing.assert_array_equal(np.delete(ph.data.qvel, own_v), 0.25, err_msg=str(i))
            np.testing.assert_array_equal(
                np.delete(ph.data.qpos, own_q), np.delete(qpos, own_q), err_msg=str(i)
            )


def test_a_grasp_welds_the_part_and_a_release_frees_it():
    ph = GantryPhysics(SCENE)
    weld = _id(ph.model, OBJ.mjOBJ_EQUALITY, "grasp_1")
    ph.place_at_arrival(1)
    assert ph.data.eq_active[weld] == 0
    ph.grasp(1)
    assert ph.data.eq_active[weld] == 1
    assert ph.model.eq_data[weld, 0:3].tolist() == [0.0, 0.0, 0.0]
    ph.release(1)
    assert ph.data.eq_active[weld] == 0
    ph.grasp(1)
    ph.reset()  # grasps off
    assert not ph.data.eq_active.any()


# --- the servo scene's checks ---------------------------------------------------------------


def _servo_scene(tmp_path, old: str, new: str, *more: str):
    """The servo scene with its gantry's text ``old`` replaced by ``new`` (and each further
    pair of ``more`` likewise), in ``tmp_path``."""
    text = (MODEL_DIR / "gantry-servo.xml").read_text()
    edits = (old, new, *more)
    for before, after in zip(edits[::2], edits[1::2], strict=True):
        assert text.count(before) == 1, before
        text = text.replace(before, after)
    (tmp_path / "gantry-servo.xml").write_text(text)
    scene = tmp_path / "scene-servo.xml"
    scene.write_text(SERVO_SCENE.read_text())
    return scene


@pytest.mark.parametrize(
    ("old", "new", "axis"),
    [
        (
            '<general name="x_drive_i" tendon="x_drive_line"',
            '<general name="x_drive_j" tendon="x_drive_line"',
            "x",
        ),
        (
            '<general name="y_drive_i" tendon="y_drive_line"',
            '<general name="y_drive_i" tendon="x_drive_line"',
            "y",
        ),
        (
            '<general name="z_drive" tendon="z_drive_line"',
            '<general name="z_drive" joint="z_carriage"',
            "z",
        ),
        (
            'name="x_drive_line" actuatorfrclimited="true"',
            'name="x_drive_line" actuatorfrclimited="false"',
            "x",
        ),
        (  # the last actuator, on Z's tendon, misnamed: Z has no integral part
            '<general name="z_drive_i" tendon="z_drive_line"',
            '<general name="z_drive_j" tendon="z_drive_line"',
            "z",
        ),
    ],
)
def test_a_servo_drive_must_be_its_two_actuators_on_one_force_limited_tendon(
    tmp_path, old, new, axis
):
    scene = _servo_scene(tmp_path, old, new)
    message = (
        f"scene-servo.xml: the servo drive of axis {axis} must be the actuators {axis}_drive "
        f"and {axis}_drive_i on one force-limited tendon"
    )
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        GantryPhysics(scene)


@pytest.mark.parametrize("frcrange", ["-300 250", "-250 300", "-250 250"])
def test_a_servo_drive_tendons_force_range_must_be_its_peak_rating(tmp_path, frcrange):
    old = 'name="y_drive_line" actuatorfrclimited="true" actuatorfrcrange="-300 300"'
    scene = _servo_scene(tmp_path, old, old.replace("-300 300", frcrange))
    lo, hi = (float(v) for v in frcrange.split())
    message = (
        f"scene-servo.xml: the y drive tendon's actuatorfrcrange {lo} {hi} N must be the "
        "drive's peak rating +-300.0 N (gantry_sim.rig.servo)"
    )
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        GantryPhysics(scene)
    assert GantryPhysics(_servo_scene(tmp_path, old, old)).servo  # the shipped range: taken


def test_a_servo_drives_integral_part_may_be_the_scenes_first_actuator(tmp_path):
    # Actuator id 0 is an actuator like any other: X's integral part first of all is still
    # X's servo drive, which drives as the shipped scene's; with the other axes' integral
    # parts absent, the scene is refused naming Y, not taken for the ideal-damper drives.
    lines = (MODEL_DIR / "gantry-servo.xml").read_text().splitlines()
    p_line, i_line = (
        next(line for line in lines if f'<general name="{n}"' in line)
        for n in ("x_drive", "x_drive_i")
    )
    first = (p_line + "\n" + i_line, i_line + "\n" + p_line)
    ph = GantryPhysics(_servo_scene(tmp_path, *first))
    shipped = GantryPhysics(SERVO_SCENE)
    assert ph.servo and ph.actuator_indices("x") == (1, 0)
    assert shipped.actuator_indices("x") == (0, 1)
    for physics in (ph, shipped):
        physics.set_drive("x", 2.0)
        physics.step(20)
    np.testing.assert_allclose(ph.positions(), shipped.positions(), rtol=1e-9, atol=1e-15)
    assert ph.motor_force("x") == pytest.approx(shipped.motor_force("x"), rel=1e-9)
    alone = tmp_path / "alone"
    alone.mkdir()
    edits = [*first]
    for a in ("y", "z"):
        edits += [f'<general name="{a}_drive_i"', f'<general name="{a}_drive_j"']
    message = (
        "scene-servo.xml: the servo drive of axis y must be the actuators y_drive and "
        "y_drive_i on one force-limited tendon"
    )
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        GantryPhysics(_servo_scene(alone, *edits))


# --- divergences the axes did not cause alone ------------------------------------------------


def test_a_part_thrown_off_names_the_axis_moving_most():
    # A part on the conveyor given a velocity past MuJoCo's bound (1e10): a divergence of no
    # axis's, whose state stays finite and small; the message names the axis whose velocity
    # or acceleration is the largest, and that value.
    ph = GantryPhysics(SCENE)
    ph.place_at_arrival(0)
    ph.set_drive("y", 0.01)
    ph.step(10)
    ph.data.qvel[ph.parts[0]["dof"] + 2] = 1e11
    with pytest.raises(PhysicsDivergence) as info:
        ph.step(1)
    d = ph.data
    size = {
        a: float(np.max(np.abs(np.concatenate((d.qvel[ph.axis_dofs(a)], d.qacc[ph.axis_dofs(a)])))))
        for a in AXES
    }
    worst = max(AXES, key=size.get)
    assert worst == "y" and 0 < size["y"] < 1 and sorted(size.values())[1] < size["y"]
    exc = info.value
    assert exc.axis == "y"
    assert str(exc) == (
        f"physics diverged at t = {ph.time:.4f} s on axis y (badqvel; largest velocity or "
        f"acceleration of that axis: {size['y']:.3g})"
    )


@pytest.mark.parametrize(
    ("broken", "warnings"),
    [
        (("x",), ("badqvel",)),
        (("z",), ("badqpos", "badqvel")),
        (("y", "z"), ("badqvel",)),
        (("x", "z"), ("badqpos", "badqvel")),
    ],
)
@pytest.mark.parametrize("backend", BACKENDS)
def test_one_non_finite_axis_is_blamed_and_several_are_named_together(
    monkeypatch, backend, broken, warnings
):
    # The state MuJoCo flags (its warnings counted once each) with an infinite velocity on
    # the axes ``broken`` only: one such axis is the divergence's, its largest value inf; two
    # are named together, each a non-finite state.
    ph = _physics(monkeypatch, backend, SCENE)
    ph.step(10)
    for a in broken:
        ph.data.qvel[ph.axis_dofs(a)[-1]] = math.inf
    for w in warnings:
        ph.data.warning[getattr(mujoco.mjtWarning, f"mjWARN_{w.upper()}")].number += 1
    with pytest.raises(PhysicsDivergence) as info:
        ph.step(0)
    exc = info.value
    assert exc.time == ph.time == pytest.approx(0.01)
    head = "physics diverged at t = 0.0100 s on "
    what = ", ".join(warnings)
    if len(broken) == 1:
        assert exc.axis == broken[0]
        assert str(exc) == (
            head + f"axis {broken[0]} ({what}; largest velocity or acceleration of that axis: inf)"
        )
    else:
        assert exc.axis in broken
        assert str(exc) == head + f"axes {', '.join(broken)} ({what}; each a non-finite state)"


# --- the servo drives' actuators, products of their parameters ---------------------------------


def test_a_servo_parameter_must_leave_each_gain_of_the_drive_finite_and_nonzero():
    """The servo drive's actuators are the products of Kvc, kv and ki (each ratio to its
    nominal value times the compiled model's): a value whose product overflows or underflows
    to zero is refused naming it, the parts' gains and biases and the rule; any finite
    nonzero product is taken, however small."""
    ph = GantryPhysics(SERVO_SCENE)
    rule = r"each must be a finite number, nonzero \(the integral part's unless ki is 0\)$"
    with pytest.raises(ValueError) as info:
        ph.set_rig_parameter("x.drive_gain", 1e308)
    assert re.match(
        r"rig parameter x\.drive_gain = 1e\+308 \(m/s\)/V would make the x servo drive's "
        r"proportional part's gain kv Kvc inf N/V and velocity bias -kv -20000 N s/m, its "
        r"integral part's gain ki Kvc inf N/V and position bias -ki -2\.98949e\+06 N/m: ",
        str(info.value),
    )
    assert re.search(rule, str(info.value))
    # Small but nonzero products: taken (Kvc a millionth of its nominal: kv Kvc 1.6e-3 N/V).
    ph.scale_rig_parameter("x.drive_gain", 1e-6)
    p, i = ph.actuator_indices("x")
    assert 0 < ph.model.actuator_gainprm[p, 0] < 1 and 0 < ph.model.actuator_gainprm[i, 0] < 1
    ph.restore_rig_parameters()
    # Without the integral part, the proportional part's gain still must not vanish (kv and
    # Kvc small: their product underflows).
    ph.set_rig_parameter("x.velocity_ki", 0.0)
    ph.scale_rig_parameter("x.velocity_kv", 1e-200)
    with pytest.raises(ValueError, match=r"gain kv Kvc 0 N/V .*" + rule):
        ph.scale_rig_parameter("x.drive_gain", 1e-200)
    ph.restore_rig_parameters()
    # With it, the integral part's gain alone underflowing (kv large, ki and Kvc small) is refused.
    ph.scale_rig_parameter("x.velocity_kv", 1e10)
    ph.scale_rig_parameter("x.velocity_ki", 1e-30)
    with pytest.raises(
        ValueError, match=r"its integral part's gain ki Kvc 0 N/V and position bias"
    ):
        ph.scale_rig_parameter("x.drive_gain", 1e-300)
    assert ph.model.actuator_gainprm[i, 0] > 0  # nothing changed


# --- the rig parameters' rules --------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "value", "rule"),
    [
        ("x.mass", 0.0, "> 0"),
        ("y.mass", math.inf, "> 0"),
        ("z.drive_gain", math.nan, "> 0"),
        ("y.velocity_kv", 0.0, "> 0"),
        ("x.peak_force", -1.0, "> 0"),
        ("y.stiffness", -1.0, "> 0"),
        ("x.stiffness", 0.0, "> 0"),  # no rest position: the frame would drift on its damper
        ("z.damping", -1e-9, ">= 0"),
        ("x.velocity_ki", -1.0, ">= 0"),
        ("x.stiffness", math.nan, "> 0"),
    ],
)
def test_a_rig_parameter_out_of_its_range_is_refused_naming_its_rule(name, value, rule):
    ph = GantryPhysics(SERVO_SCENE)
    before = ph.rig_parameter(name)
    message = f"rig parameter {name} must be finite and {rule}; got [{value}"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}"):
        ph.set_rig_parameter(name, value)
    np.testing.assert_array_equal(ph.rig_parameter(name), before)


@pytest.mark.parametrize("name", ["y.damping", "x.damping", "z.velocity_ki"])
def test_a_damping_or_an_integral_gain_may_be_zero(name):
    ph = GantryPhysics(SERVO_SCENE)
    ph.set_rig_parameter(name, 0.0)
    assert not ph.rig_parameter(name).any() and ph.rig_parameter(name).size >= 1
    ph.step(20)


def test_a_rig_parameter_is_read_back_as_floats_whatever_was_given():
    ph = GantryPhysics(SERVO_SCENE)
    for name, value in (("y.peak_force", 250), ("x.mass", 3), ("z.velocity_ki", 0)):
        ph.set_rig_parameter(name, value)
        got = ph.rig_parameter(name)
        assert got.dtype == np.float64 and got.tolist() == [float(value)] * got.size, name


def test_the_ideal_damper_drive_gain_is_its_actuators_force_per_volt():
    ph = GantryPhysics(SCENE)
    model = mujoco.MjModel.from_xml_path(str(SCENE))
    for a in AXES:
        kf = float(model.actuator_gainprm[_id(model, OBJ.mjOBJ_ACTUATOR, f"{a}_drive"), 0])
        assert ph.rig_parameter(f"{a}.drive_gain").tolist() == [kf]
        assert ph.rig_parameter_unit(f"{a}.drive_gain") == "N/V"
        ph.scale_rig_parameter(f"{a}.drive_gain", 1.25)  # kf alone: its velocity feedback kept
        i = ph.actuator_index(a)
        assert ph.model.actuator_gainprm[i, 0] == pytest.approx(1.25 * kf, rel=1e-15)
        np.testing.assert_array_equal(ph.model.actuator_biasprm[i], model.actuator_biasprm[i])


def test_the_grippers_mass_is_read_without_its_payload():
    ph = GantryPhysics(SCENE)
    nominal = ph.rig_parameter("z.mass")
    model = mujoco.MjModel.from_xml_path(str(SCENE))
    g = _id(model, OBJ.mjOBJ_BODY, "z_carriage")
    assert float(model.body_mass[g]) in nominal.tolist()
    ph.set_payload(0.5)
    np.testing.assert_array_equal(ph.rig_parameter("z.mass"), nominal)
    assert ph.model.body_mass[g] == model.body_mass[g] + 0.5


@pytest.mark.parametrize("path", [SCENE, SERVO_SCENE])
def test_restoring_the_rig_parameters_gives_the_compiled_model_back(path):
    ph = GantryPhysics(path)
    model = mujoco.MjModel.from_xml_path(str(path))
    for name in ph.rig_parameters:
        ph.scale_rig_parameter(name, 0.8)
    arrays = ("body_mass", "body_inertia", "jnt_stiffness", "dof_damping", "actuator_gainprm")
    arrays += ("actuator_biasprm", "tendon_actfrcrange")
    assert any(not np.array_equal(getattr(ph.model, k), getattr(model, k)) for k in arrays)
    ph.restore_rig_parameters()
    for k in arrays:
        np.testing.assert_array_equal(getattr(ph.model, k), getattr(model, k), err_msg=k)
    for name in ph.rig_parameters:
        np.testing.assert_array_equal(ph.rig_parameter(name), ph.nominal_rig_parameter(name))


def test_a_mass_takes_its_inertia_along_and_the_gripper_keeps_its_payload():
    # z.mass: each body on a joint of Z (z_*), in model order; the gripper (z_carriage) among
    # them carries the payload on top of its own mass, unbalanced.
    ph = GantryPhysics(SCENE)
    model = mujoco.MjModel.from_xml_path(str(SCENE))
    names = [mujoco.mj_id2name(model, OBJ.mjOBJ_JOINT, j) or "" for j in range(model.njnt)]
    bodies = sorted({int(model.jnt_bodyid[j]) for j, n in enumerate(names) if n.startswith("z_")})
    g = _id(model, OBJ.mjOBJ_BODY, "z_carriage")
    assert g in bodies and len(bodies) > 1
    np.testing.assert_array_equal(ph.nominal_rig_parameter("z.mass"), model.body_mass[bodies])
    ph.set_payload(0.5)
    ph.scale_rig_parameter("z.mass", 1.3)
    for b in bodies:
        own = 1.3 * float(model.body_mass[b])
        np.testing.assert_allclose(
            ph.model.body_inertia[b], 1.3 * model.body_inertia[b], rtol=1e-15
        )
        if b == g:
            assert ph.model.body_mass[b] == pytest.approx(own + 0.5, rel=1e-15)
            assert ph.model.body_mass[b] * ph.model.body_gravcomp[b] == pytest.approx(
                own, rel=1e-12
            )
        else:
            assert ph.model.body_mass[b] == pytest.approx(own, rel=1e-15)
    np.testing.assert_allclose(
        ph.rig_parameter("z.mass"), 1.3 * model.body_mass[bodies], rtol=1e-15
    )
    ph.scale_rig_parameter("x.mass", 1.1)  # another axis's: the gripper as it was
    assert ph.model.body_mass[g] == pytest.approx(1.3 * float(model.body_mass[g]) + 0.5, rel=1e-15)
    ph.set_payload(0.0)
    ph.scale_rig_parameter("z.mass", 0.9)  # no payload: the gripper's own mass alone
    assert ph.model.body_mass[g] == pytest.approx(0.9 * float(model.body_mass[g]), rel=1e-15)
    assert ph.model.body_gravcomp[g] == 1.0


def test_an_unknown_rig_parameter_is_refused_naming_those_known():
    ph = GantryPhysics(SCENE)
    known = ", ".join(
        f"{a}.{p}" for a in AXES for p in ("drive_gain", "mass", "stiffness", "damping")
    )
    message = f"rig parameter 'x.spring' is unknown; known: {known}"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        ph.rig_parameter("x.spring")
    message = (
        "rig parameter 'y.velocity_kv' exists only on the servo drives ([rig] drive = "
        '"servo"); scene.xml has the ideal-damper drives'
    )
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        ph.set_rig_parameter("y.velocity_kv", 1.0)
    assert GantryPhysics(SERVO_SCENE).rig_parameter("y.velocity_kv").size == 1


@pytest.mark.parametrize("path", [SCENE, SERVO_SCENE])
def test_an_axis_stiffness_and_damping_are_its_flexible_joints(path):
    # every joint of the axis (x_*, y_*, z_*) but its carriage, in model order
    ph = GantryPhysics(path)
    model = mujoco.MjModel.from_xml_path(str(path))
    for a in AXES:
        names = [mujoco.mj_id2name(model, OBJ.mjOBJ_JOINT, j) or "" for j in range(model.njnt)]
        flexible = [
            j for j, n in enumerate(names) if n.startswith(f"{a}_") and n != f"{a}_carriage"
        ]
        assert flexible, a
        np.testing.assert_array_equal(
            ph.rig_parameter(f"{a}.stiffness"), model.jnt_stiffness[flexible]
        )
        dofs = [int(model.jnt_dofadr[j]) for j in flexible]
        np.testing.assert_array_equal(ph.rig_parameter(f"{a}.damping"), model.dof_damping[dofs])


def test_a_rating_set_with_the_force_limit_off_leaves_the_force_unbounded():
    ph = GantryPhysics(SERVO_SCENE)
    ph.set_drive_effects(force_limit=False)
    ph.set_rig_parameter("x.peak_force", 800.0)
    assert ph.drive_ratings()["x"].peak_force_n == 800.0
    ph.set_drive("x", 10.0)
    ph.step(1)
    assert ph.motor_force("x") > 1000.0 and not ph.at_force_limits()[0]
    ph.set_drive_effects()  # on: the new rating is the limit
    ph.set_drive("x", 10.0)
    ph.step(1)
    assert ph.motor_force("x") == pytest.approx(800.0, rel=1e-9)


def test_an_unknown_axis_gets_no_rig_effects():
    from gantry_sim.rig.axis_rig import RIG

    ph = GantryPhysics(SCENE)
    with pytest.raises(ValueError, match=r"^axis 'w' is unknown; known: x, y, z$"):
        ph.set_axis_rig("w", RIG["x"])
    assert not ph.has_rate_forces


def test_an_axis_rig_sets_its_carriages_friction_and_damping_at_once():
    # Before any reset or step: frictionloss Coulomb plus the Stribeck excess (the level at
    # rest), damping the viscous coefficient, on the carriage's dof alone.
    from gantry_sim.rig.axis_rig import AxisRig

    ph = GantryPhysics(SCENE)
    model = mujoco.MjModel.from_xml_path(str(SCENE))
    dof = int(model.jnt_dofadr[_id(model, OBJ.mjOBJ_JOINT, "y_carriage")])
    ph.set_axis_rig("y", AxisRig(coulomb_n=4.0, stribeck_n=1.5, viscous_ns_per_m=7.0))
    assert ph.model.dof_frictionloss[dof] == 5.5 and ph.model.dof_damping[dof] == 7.0
    others = [k for k in range(model.nv) if k != dof]
    np.testing.assert_array_equal(ph.model.dof_frictionloss[others], model.dof_frictionloss[others])
    np.testing.assert_array_equal(ph.model.dof_damping[others], model.dof_damping[others])
