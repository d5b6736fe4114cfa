"""The MJCF gantry: axis dynamics against the rig's models, and model hygiene."""

import mujoco
import numpy as np
import pytest

from gantry_sim.identification.linearize import axis_frequency_response
from gantry_sim.rig.axis_models import AXIS_MODELS
from gantry_sim.rig.mjcf import MODEL_DIR
from gantry_sim.rig.physics import GantryPhysics

FREQS = np.geomspace(0.5, 40.0, 40)


@pytest.fixture(scope="module")
def physics():
    return GantryPhysics()


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_axis_matches_its_reference_model(physics, axis):
    # Within 1 dB and 5 degrees from 0.5 to 40 Hz (X: G_x, the rig's X model of
    # models/README.md; Y, Z: the student project's shapes with the velocity constants of
    # gantry_sim/rig/axis_models.py).
    got = axis_frequency_response(axis, FREQS, physics)
    want = AXIS_MODELS[axis].response(FREQS)
    ratio = got / want
    assert np.max(np.abs(20 * np.log10(np.abs(ratio)))) < 1.0
    assert np.max(np.abs(np.angle(ratio, deg=True))) < 5.0


def test_frequency_response_refuses_frequencies_past_nyquist(physics):
    with pytest.raises(ValueError, match="must lie in"):
        axis_frequency_response("x", [2000.0], physics)


@pytest.mark.parametrize("scene", ["scene.xml", "gantry.xml"])
def test_scene_steps_60_s_of_random_controls_without_warnings(scene):
    model = mujoco.MjModel.from_xml_path(str(MODEL_DIR / scene))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    lo, hi = model.actuator_ctrlrange.T
    steps_per_change = round(0.05 / model.opt.timestep)
    for _ in range(int(60.0 / 0.05)):
        data.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data, nstep=steps_per_change)
    assert data.time == pytest.approx(60.0)
    assert all(w.number == 0 for w in data.warning), [w.number for w in data.warning]
    assert np.all(np.isfinite(data.qpos))


def test_every_element_is_named_and_home_exists():
    model = mujoco.MjModel.from_xml_path(str(MODEL_DIR / "scene.xml"))
    kinds = {
        "body": (mujoco.mjtObj.mjOBJ_BODY, model.nbody),
        "joint": (mujoco.mjtObj.mjOBJ_JOINT, model.njnt),
        "actuator": (mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu),
        "sensor": (mujoco.mjtObj.mjOBJ_SENSOR, model.nsensor),
    }
    for kind, (obj, count) in kinds.items():
        for i in range(1 if kind == "body" else 0, count):  # body 0 is the world
            assert mujoco.mj_id2name(model, obj, i), f"{kind} {i} has no name"
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home") >= 0
    for axis in "xyz":
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{axis}_drive") >= 0
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, f"{axis}_position") >= 0


def test_conveyor_carries_a_part_at_its_speed(physics):
    physics.reset()
    physics.place_at_arrival(0)
    second = physics.substeps(1.0)
    physics.step(second)  # the part picks up the belt's speed
    x0 = physics.part_position(0)[0]
    physics.step(second)
    speed = (physics.part_position(0)[0] - x0) / 1.0
    assert speed == pytest.approx(0.0575, rel=0.01)  # the rig's conveyor speed


def test_grasp_keeps_the_part_where_it_was(physics):
    physics.reset()
    physics.place_at_arrival(1)
    physics.step(physics.substeps(0.2))
    before = physics.part_position(1) - physics.gripper_position()
    physics.grasp(1)
    physics.set_drive("z", 1.0)  # lift
    physics.step(physics.substeps(0.2))
    after = physics.part_position(1) - physics.gripper_position()
    assert physics.position("z") > 0.002
    np.testing.assert_allclose(after, before, atol=5e-4)  # no snap to the compile-time pose
    physics.release(1)
    physics.set_drive("z", 0.0)
    physics.step(physics.substeps(0.5))
    assert physics.part_position(1)[2] < physics.gripper_position()[2] - 0.005  # it fell


def test_controllers_saturate_at_the_actuators_range(physics):
    # The drive limits are read from the MJCF's text without compiling it; the compiled model
    # must agree, and every controller kind must saturate there.
    from gantry_sim.design.kinds import KINDS, build_controller, drive_limits

    for axis in "xyz":
        limits = drive_limits(axis)
        assert physics.drive_range(axis) == (limits.lower, limits.upper)
        for kind in KINDS:
            c = build_controller(kind, axis)
            assert (c.limits.lower, c.limits.upper) == physics.drive_range(axis)


def test_scene_poses_are_the_kinematics_of_each_state_given():
    """The world pose of every scene body for each recorded state: at home, the poses MuJoCo
    computes for the physics's own state (unit quaternions); a state of another shape is
    refused naming the shape it must have."""
    ph = GantryPhysics()
    mujoco.mj_forward(ph.model, ph.data)
    ids = [mujoco.mj_name2id(ph.model, mujoco.mjtObj.mjOBJ_BODY, b) for b in ph.scene_bodies()]
    pos, quat = ph.scene_poses(np.array([ph.qpos.copy()]))
    np.testing.assert_allclose(pos[0], ph.data.xpos[ids], rtol=0, atol=1e-12)
    np.testing.assert_allclose(quat[0], ph.data.xquat[ids], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(quat[0], axis=1), 1.0, rtol=1e-12)
    nq = ph.model.nq
    for bad in (ph.qpos.copy(), np.zeros((2, nq + 1))):
        with pytest.raises(ValueError, match=rf"qpos must be \(K, {nq}\); got shape"):
            ph.scene_poses(bad)


def test_an_unknown_axis_has_no_dofs():
    with pytest.raises(ValueError, match=r"^axis 'w' is unknown; known: x, y, z$"):
        GantryPhysics().axis_dofs("w")


def test_scene_geometry_lists_every_box_and_cylinder_as_the_model_has_it():
    # Read back against the compiled model geom by geom: only boxes and cylinders, each with
    # its body's and its own name, its kind and its size, pose and colour as MuJoCo holds them.
    ph = GantryPhysics()
    m, obj, geom = ph.model, mujoco.mjtObj, mujoco.mjtGeom
    kinds = {int(geom.mjGEOM_BOX): "box", int(geom.mjGEOM_CYLINDER): "cylinder"}
    wanted = [g for g in range(m.ngeom) if int(m.geom_type[g]) in kinds]
    listed = ph.scene_geometry()
    assert len(listed) == len(wanted) > 0
    assert {e["kind"] for e in listed} == {"box", "cylinder"}
    for g, entry in zip(wanted, listed, strict=True):
        assert set(entry) == {"body", "name", "kind", "size", "pos", "quat", "rgba"}
        assert entry["kind"] == kinds[int(m.geom_type[g])]
        assert entry["name"] == (mujoco.mj_id2name(m, obj.mjOBJ_GEOM, g) or f"geom_{g}")
        assert entry["body"] == mujoco.mj_id2name(m, obj.mjOBJ_BODY, int(m.geom_bodyid[g]))
        for key in ("size", "pos", "quat", "rgba"):
            np.testing.assert_array_equal(entry[key], getattr(m, f"geom_{key}")[g])


def test_each_axis_has_the_dofs_of_every_joint_named_after_it():
    # axis_dofs: the axis's joints, its carriage and the flexible bodies it carries, are the
    # joints named <axis>_... in the MJCF (y_absorber_a and y_absorber_b too).
    ph = GantryPhysics()
    m, joint = ph.model, mujoco.mjtObj.mjOBJ_JOINT
    names = [mujoco.mj_id2name(m, joint, j) for j in range(m.njnt)]
    for a in ("x", "y", "z"):
        expected = [int(m.jnt_dofadr[j]) for j, n in enumerate(names) if n.startswith(f"{a}_")]
        assert ph.axis_dofs(a) == expected, a
    for n in ("y_absorber_a", "y_absorber_b"):
        assert int(m.jnt_dofadr[names.index(n)]) in ph.axis_dofs("y")


def test_the_scene_bodies_are_those_with_geometry_but_the_world():
    # scene_bodies: the moving bodies that carry geometry, so never the world (body 0), whose
    # geoms (the floor) do not move; in these scenes every other body carries a geom.
    ph = GantryPhysics()
    m, body = ph.model, mujoco.mjtObj.mjOBJ_BODY
    with_geoms = sorted({int(b) for b in m.geom_bodyid} - {0})
    assert ph.scene_bodies() == [mujoco.mj_id2name(m, body, b) for b in with_geoms]
    assert "world" not in ph.scene_bodies()
    pos, _ = ph.scene_poses(ph.qpos.copy()[None, :])
    assert pos.shape == (1, len(with_geoms), 3)
