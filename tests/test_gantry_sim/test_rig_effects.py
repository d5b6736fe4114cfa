"""The rig's nonlinear effects (gantry_sim.rig.axis_rig) against independent expectations:
the carriages' Coulomb, Stribeck and viscous friction as MuJoCo applies them, the force ripple
at the physics rate, the encoders' resolution in the loop, the ideal plant, and the scenario
tables that set them."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import pytest

from gantry_sim import GantryEnv, default_controllers
from gantry_sim.cli import main
from gantry_sim.config.scenario import ScenarioError, load_scenario
from gantry_sim.rig.axis_rig import (
    IDEAL,
    RIG,
    RIG_FIELDS,
    AxisRig,
    carriage_friction,
    servo_rig,
)
from gantry_sim.rig.mjcf import AXES, SCENE, SERVO_SCENE
from gantry_sim.rig.physics import GantryPhysics

# The horizontal axes, driven straight by their velocity servos (Z's drive acts on a tendon).
HORIZONTAL = ("x", "y")


@pytest.fixture(scope="module")
def physics():
    # The ideal-damper drives (gantry.xml), whose force kf u - kv v is known in closed form,
    # so that the friction MuJoCo applies can be read off it. The servo drives' friction is
    # the same MuJoCo frictionloss on the same joints (test_servo_drive.py).
    return GantryPhysics(SCENE)


@pytest.fixture(scope="module")
def controllers():
    return default_controllers()


def _only(physics: GantryPhysics, axis: str, rig: AxisRig) -> GantryPhysics:
    """``physics`` with ``rig`` on ``axis`` and no effect on the others, at home."""
    for a in AXES:
        physics.set_axis_rig(a, IDEAL[a])
    physics.set_axis_rig(axis, rig)
    physics.reset()
    return physics


def _servo(physics: GantryPhysics, axis: str) -> tuple[float, float]:
    """The axis's velocity servo, force = kf * u - kv * v: (kf, kv) from its actuator's
    gainprm and biasprm in the compiled model."""
    m = physics.model
    i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{axis}_drive")
    assert m.actuator_biastype[i] == mujoco.mjtBias.mjBIAS_AFFINE
    kf, kv = float(m.actuator_gainprm[i, 0]), -float(m.actuator_biasprm[i, 2])
    assert kf > 0 and kv > 0 and m.actuator_biasprm[i, 0] == m.actuator_biasprm[i, 1] == 0
    return kf, kv


def kv_of(physics: GantryPhysics, axis: str) -> float:
    """The damping kv (N s/m) of ``axis``'s velocity servo."""
    return _servo(physics, axis)[1]


def _carriage(model: mujoco.MjModel, axis: str) -> tuple[int, int]:
    """The (qpos address, dof address) of ``axis``'s carriage joint."""
    j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{axis}_carriage")
    return int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j])


# --- friction --------------------------------------------------------------------------------


@pytest.mark.parametrize("axis", HORIZONTAL)
@pytest.mark.parametrize("volts", [0.5, -0.5])
def test_a_sliding_carriage_feels_exactly_its_coulomb_friction(physics, axis, volts):
    coulomb = carriage_friction(axis)[0]
    ph = _only(physics, axis, AxisRig(coulomb_n=coulomb))
    ph.set_drive(axis, volts)
    checked = 0
    for k in range(200):
        ph.step(1)
        v = ph.carriage_velocity(axis)
        if k >= 20:  # sliding at its steady speed by now
            assert abs(v) > 1e-3 and math.copysign(1.0, v) == math.copysign(1.0, volts)
            expected = -coulomb * math.copysign(1.0, v)
            assert ph.friction_force(axis) == pytest.approx(expected, rel=1e-9)
            checked += 1
    assert checked == 180
    # What the friction does to the motion, read from the speeds alone: at its steady speed
    # the carriage's drive force kf u is taken by the servo's damping kv v and the friction,
    # so the friction slows it by coulomb / kv against the same drive without friction
    # (measured: within 6e-5 of coulomb on X, 3e-10 on Y).
    sliding = ph.carriage_velocity(axis)
    free = _only(physics, axis, AxisRig())
    free.set_drive(axis, volts)
    free.step(200)
    slowed_by = kv_of(physics, axis) * (free.carriage_velocity(axis) - sliding)
    assert slowed_by == pytest.approx(math.copysign(coulomb, volts), rel=1e-3)


@pytest.mark.parametrize("axis", HORIZONTAL)
def test_a_carriage_at_rest_sticks_under_a_drive_below_its_coulomb_level(physics, axis):
    coulomb = carriage_friction(axis)[0]
    kf, kv = _servo(physics, axis)
    ph = _only(physics, axis, AxisRig(coulomb_n=coulomb))
    force = 0.5 * coulomb  # the drive's force at rest, kf u
    ph.set_drive(axis, force / kf)
    ph.step(500)
    creep = force / kv  # the speed it would reach with no friction at all
    assert abs(ph.carriage_velocity(axis)) < 0.01 * creep
    assert ph.friction_force(axis) == pytest.approx(-force, rel=0.01)


@pytest.mark.parametrize("axis", HORIZONTAL)
@pytest.mark.parametrize("ratio", [2.0, 3.0, 40.0])
def test_sliding_friction_follows_the_stribeck_curve(physics, axis, ratio):
    """Once sliding, MuJoCo's friction is F_c + F_s exp(-(v/v_s)^2) at the velocity v at the
    start of the step; at |v| >> v_s it is F_c."""
    fc, fs, vs = RIG[axis].coulomb_n, RIG[axis].stribeck_n, RIG[axis].stribeck_velocity_m_s
    assert fs > 0
    kf, kv = _servo(physics, axis)
    ph = _only(physics, axis, AxisRig(coulomb_n=fc, stribeck_n=fs, stribeck_velocity_m_s=vs))
    target = ratio * vs
    ph.set_drive(axis, (fc + fs * math.exp(-(ratio**2)) + kv * target) / kf)
    for _ in range(300):
        v0 = ph.carriage_velocity(axis)
        ph.step(1)
    assert ph.carriage_velocity(axis) == pytest.approx(target, rel=0.01)
    expected = -(fc + fs * math.exp(-((v0 / vs) ** 2)))
    assert ph.friction_force(axis) == pytest.approx(expected, rel=1e-9)
    if ratio >= 10:
        assert ph.friction_force(axis) == pytest.approx(-fc, rel=1e-9)


@pytest.mark.parametrize("axis", HORIZONTAL)
def test_breakaway_from_rest_needs_coulomb_plus_stribeck(physics, axis):
    fc, fs, vs = RIG[axis].coulomb_n, RIG[axis].stribeck_n, RIG[axis].stribeck_velocity_m_s
    kf, kv = _servo(physics, axis)
    rig = AxisRig(coulomb_n=fc, stribeck_n=fs, stribeck_velocity_m_s=vs)
    ph = _only(physics, axis, rig)
    assert ph.model.dof_frictionloss[_carriage(ph.model, axis)[1]] == fc + fs  # at rest
    force = fc + 0.5 * fs  # above the Coulomb level, below the breakaway
    ph.set_drive(axis, force / kf)
    ph.step(500)
    assert abs(ph.carriage_velocity(axis)) < 0.01 * force / kv
    assert ph.friction_force(axis) == pytest.approx(-force, rel=0.01)
    # Sliding slowly, at half the Stribeck velocity: the friction is the curve's.
    ph = _only(physics, axis, rig)
    target = 0.5 * vs
    ph.set_drive(axis, (fc + fs * math.exp(-0.25) + kv * target) / kf)
    for _ in range(300):
        v0 = ph.carriage_velocity(axis)
        ph.step(1)
    expected = -(fc + fs * math.exp(-((v0 / vs) ** 2)))
    assert ph.friction_force(axis) == pytest.approx(expected, rel=0.01)


@pytest.mark.parametrize("axis", HORIZONTAL)
@pytest.mark.parametrize("damping", [0.0, 20.0, 5e4, 3e5])
def test_viscous_friction_sets_the_steady_speed_of_the_servo(physics, axis, damping):
    """With no Coulomb friction, the steady speed under a constant drive u is
    kf u / (kv + b): the servo's force balances the viscous friction b v."""
    kf, kv = _servo(physics, axis)
    ph = _only(physics, axis, AxisRig(viscous_ns_per_m=damping))
    _, dof = _carriage(ph.model, axis)
    assert ph.model.dof_damping[dof] == damping
    u = 0.3
    ph.set_drive(axis, u)
    ph.step(600)  # the flexible modes have died out
    assert ph.carriage_velocity(axis) == pytest.approx(kf * u / (kv + damping), rel=1e-6)
    assert ph.friction_force(axis) == 0.0


def test_friction_opposes_the_z_carriage_too(physics):
    """Z's drive acts on a tendon; its carriage's friction is still -F_c sign(v) once
    sliding."""
    coulomb = carriage_friction("z")[0]
    ph = _only(physics, "z", AxisRig(coulomb_n=coulomb))
    ph.set_drive("z", 2.0)
    for _ in range(100):
        ph.step(1)
    assert ph.carriage_velocity("z") > 1e-3
    assert ph.friction_force("z") == pytest.approx(-coulomb, rel=1e-9)


# --- force ripple ------------------------------------------------------------------------------


@pytest.mark.parametrize("axis", AXES)
def test_the_ripple_force_is_the_sine_of_the_position_at_the_start_of_the_step(physics, axis):
    amplitude, pitch = 4.0, 0.017
    ph = _only(physics, axis, AxisRig(ripple_n=amplitude, ripple_pitch_m=pitch))
    qadr, _ = _carriage(ph.model, axis)
    lo, hi = ph.travel(axis)
    pushes = []  # (the force expected, the speed one step gives the carriage from rest)
    for q in (0.0, 0.3 * lo, 0.001, 0.00425, 0.0123, 0.2 * hi, 0.7 * hi):
        ph.reset()
        ph.data.qpos[qadr] = q
        mujoco.mj_forward(ph.model, ph.data)
        assert ph.carriage_position(axis) == q
        ph.step(1)
        expected = amplitude * math.sin(2 * math.pi * q / pitch)
        assert ph.ripple_force(axis) == pytest.approx(expected, rel=1e-12, abs=1e-12)
        pushes.append((expected, ph.carriage_velocity(axis)))
    # The force acts on the carriage: at rest with no drive (where it stays without the
    # ripple), one step leaves it moving at a speed proportional to the force, whatever the
    # position (the same linear dynamics from rest at every position).
    per_newton = [v / f for f, v in pushes if abs(f) > 1e-3 * amplitude]
    assert len(per_newton) >= 5 and per_newton[0] > 0
    assert per_newton == pytest.approx([per_newton[0]] * len(per_newton), rel=1e-6)
    assert all(abs(v) < 1e-12 for f, v in pushes if abs(f) <= 1e-3 * amplitude)


@pytest.mark.parametrize("axis", HORIZONTAL)
def test_the_ripple_follows_a_moving_carriage_step_by_step(physics, axis):
    rig = RIG[axis]
    assert rig.ripple_n > 0
    kf, kv = _servo(physics, axis)
    ph = _only(physics, axis, rig)
    ph.set_drive(axis, 0.08 * kv / kf)  # about 0.08 m/s: 32 mm, more than a pitch, in 0.4 s
    _assert_the_ripple_follows_the_carriage(ph, axis, rig, 400)


def _assert_the_ripple_follows_the_carriage(ph, axis, rig, steps):
    """Step by step, the ripple force is the sine of the position at the step's start; the
    carriage crossed more than a pitch (the ripple took both signs, near its amplitude); the
    other axes have none."""
    seen = []
    for _ in range(steps):
        q = ph.carriage_position(axis)
        ph.step(1)
        expected = rig.ripple_n * math.sin(2 * math.pi * q / rig.ripple_pitch_m)
        assert ph.ripple_force(axis) == pytest.approx(expected, rel=1e-12, abs=1e-12)
        seen.append(ph.ripple_force(axis))
    assert max(seen) > 0.9 * rig.ripple_n and min(seen) < -0.9 * rig.ripple_n
    assert all(ph.ripple_force(a) == 0.0 for a in AXES if a != axis)


def test_no_ripple_force_when_the_ripple_is_off(physics):
    # Stribeck on, ripple off: forces are updated each step, but no ripple is applied.
    ph = _only(physics, "x", AxisRig(coulomb_n=10.0, stribeck_n=3.0))
    assert ph.has_rate_forces
    ph.set_drive("x", 0.2)
    for _ in range(100):
        ph.step(1)
        assert ph.ripple_force("x") == 0.0
    ph = _only(physics, "x", IDEAL["x"])
    assert not ph.has_rate_forces
    ph.set_drive("x", 0.2)
    ph.step(100)
    assert [ph.ripple_force(a) for a in AXES] == [0.0, 0.0, 0.0]


def test_set_axis_rig_with_ideal_clears_the_ripple_and_the_friction(physics):
    ph = _only(physics, "x", RIG["x"])
    for a in AXES:
        ph.set_axis_rig(a, RIG[a])
    ph.reset()
    ph.data.qpos[_carriage(ph.model, "x")[0]] = 0.006  # a quarter pitch: full ripple
    mujoco.mj_forward(ph.model, ph.data)
    ph.step(1)
    assert ph.ripple_force("x") == pytest.approx(RIG["x"].ripple_n, rel=1e-12)
    assert ph.has_rate_forces
    for a in AXES:
        ph.set_axis_rig(a, IDEAL[a])
        assert ph.ripple_force(a) == 0.0  # cleared at once
    assert not ph.has_rate_forces
    ph.set_drive("x", 0.3)
    for _ in range(50):
        ph.step(1)
        assert [ph.ripple_force(a) for a in AXES] == [0.0, 0.0, 0.0]
    for a in AXES:
        _, dof = _carriage(ph.model, a)
        assert ph.model.dof_frictionloss[dof] == 0.0 and ph.model.dof_damping[dof] == 0.0
    ph.reset()  # a reset does not bring the rig's effects back
    ph.step(10)
    assert [ph.ripple_force(a) for a in AXES] == [0.0, 0.0, 0.0]


# --- the encoders' resolution ------------------------------------------------------------------


def _measurements(controllers, rig, steps=150):
    env = GantryEnv(controllers, noise_std=0.0, rig=rig)
    return [env.step() for _ in range(steps)]


@pytest.mark.parametrize("scale", [1.0, 50.0])
def test_noise_free_measurements_are_whole_encoder_counts(controllers, scale):
    rig = {
        a: dataclasses.replace(RIG[a], encoder_resolution_m=RIG[a].encoder_resolution_m * scale)
        for a in AXES
    }
    moved = dict.fromkeys(AXES, 0)
    for s in _measurements(controllers, rig):
        for a in AXES:
            res = rig[a].encoder_resolution_m
            y, q = s.axes[a].measurement, s.axes[a].position
            n = round(y / res)
            assert abs(y - n * res) <= 1e-12 * max(abs(y), res)
            assert abs(y - q) <= 0.5 * res * (1 + 1e-9)
            moved[a] += n != 0
    assert all(moved.values())  # every axis left home: the counts were not all zero


def test_without_an_encoder_resolution_the_measurement_is_the_true_position(controllers):
    rig = {a: dataclasses.replace(RIG[a], encoder_resolution_m=0.0) for a in AXES}
    samples = _measurements(controllers, rig)
    for s in samples:
        for a in AXES:
            assert s.axes[a].measurement == s.axes[a].position
    assert any(s.axes["y"].position != 0.0 for s in samples)


# --- the ideal plant and the rig's defaults ----------------------------------------------------


def _run(controllers, steps=300, **kwargs):
    env = GantryEnv(controllers, **kwargs)
    return env, [env.step() for _ in range(steps)]


def test_the_ideal_rig_is_the_run_with_every_effect_zeroed(controllers):
    zeroed = {
        a: AxisRig(
            coulomb_n=0.0,
            viscous_ns_per_m=0.0,
            stribeck_n=0.0,
            stribeck_velocity_m_s=0.004,  # irrelevant once the Stribeck term is 0
            ripple_n=0.0,
            ripple_pitch_m=0.5,  # irrelevant once the ripple is 0
            encoder_resolution_m=0.0,
        )
        for a in AXES
    }
    assert all(r.ideal and not r.physics_rate for r in zeroed.values())
    env, ideal = _run(controllers, rig=IDEAL)
    _, explicit = _run(controllers, rig=zeroed)
    assert ideal == explicit  # bit for bit
    for a in AXES:
        _, dof = _carriage(env.physics.model, a)
        assert env.physics.model.dof_frictionloss[dof] == 0.0
        assert env.physics.model.dof_damping[dof] == 0.0
        assert not env.physics.has_rate_forces
    _, rig = _run(controllers)  # the rig's effects change the run
    assert rig != ideal
    assert load_scenario("pick-and-place-ideal").rig == IDEAL


def test_the_rig_defaults_are_the_mjcfs_carriage_friction(controllers):
    # The default drives are the servo drives: their scene's friction is servo_rig()'s.
    for scene, rig in ((SERVO_SCENE, servo_rig()), (SCENE, RIG)):
        model = mujoco.MjModel.from_xml_path(str(scene))  # compiled here, independently
        physics = GantryPhysics(scene)
        env = GantryEnv(controllers, physics=physics)  # the rig's effects by default
        for a in AXES:
            _, dof = _carriage(model, a)
            assert rig[a].coulomb_n == model.dof_frictionloss[dof] > 0
            assert rig[a].viscous_ns_per_m == model.dof_damping[dof] > 0
            assert env.rig[a] == rig[a]
            # In the environment: the damping as in the MJCF, the friction loss at rest with
            # the Stribeck excess.
            assert env.physics.model.dof_damping[dof] == model.dof_damping[dof]
            assert env.physics.model.dof_frictionloss[dof] == rig[a].coulomb_n + rig[a].stribeck_n
        if scene == SCENE:
            assert all(
                carriage_friction(a) == (model.dof_frictionloss[dof], model.dof_damping[dof])
                for a in AXES
                for dof in [_carriage(model, a)[1]]
            )
    assert load_scenario("pick-and-place").rig == servo_rig()


def test_an_axis_missing_from_the_rig_mapping_keeps_the_rigs(controllers):
    env = GantryEnv(controllers, rig={"x": IDEAL["x"]})
    rig = servo_rig()  # the default drives'
    assert env.rig == {"x": IDEAL["x"], "y": rig["y"], "z": rig["z"]}


@pytest.mark.parametrize(
    ("field", "value", "error"),
    [
        ("coulomb_n", -1.0, ValueError),
        ("ripple_pitch_m", 0.0, ValueError),
        ("stribeck_velocity_m_s", 0.0, ValueError),
        ("encoder_resolution_m", math.inf, ValueError),
        ("viscous_ns_per_m", math.nan, ValueError),
        ("ripple_n", True, TypeError),
        ("stribeck_n", "3", TypeError),
    ],
)
def test_bad_axis_rig_figures_are_refused_naming_the_field(field, value, error):
    with pytest.raises(error, match=f"rig {field} must be"):
        AxisRig(**{field: value})


# --- scenario tables ---------------------------------------------------------------------------

GOOD = "[scenario]\ncycles = 1\n"


def _load(tmp_path, text):
    path = tmp_path / "rig.toml"
    path.write_text(GOOD + text)
    return load_scenario(path)


def test_the_rig_tables_are_read(tmp_path):
    RIG = servo_rig()  # the default drives' rig
    assert _load(tmp_path, "").rig == RIG
    assert _load(tmp_path, "[rig]\nideal = false\n").rig == RIG
    assert _load(tmp_path, "[rig]\nideal = true\n").rig == IDEAL
    over = "[axes.x.rig]\ncoulomb_n = 2.5\nripple_pitch_m = 0.01\n[axes.z.rig]\nripple_n = 1\n"
    sc = _load(tmp_path, over)
    assert sc.rig["x"] == dataclasses.replace(RIG["x"], coulomb_n=2.5, ripple_pitch_m=0.01)
    assert sc.rig["y"] == RIG["y"]
    assert sc.rig["z"] == dataclasses.replace(RIG["z"], ripple_n=1.0)
    sc = _load(tmp_path, "[rig]\nideal = true\n" + over)
    assert sc.rig["x"] == AxisRig(coulomb_n=2.5, ripple_pitch_m=0.01)
    assert sc.rig["y"] == IDEAL["y"]
    assert sc.rig["z"] == AxisRig(ripple_n=1.0)
    every = "".join(f"{name} = {i + 1}.5\n" for i, name in enumerate(RIG_FIELDS))
    sc = _load(tmp_path, "[axes.y.rig]\n" + every)
    assert sc.rig["y"] == AxisRig(**{name: i + 1.5 for i, name in enumerate(RIG_FIELDS)})


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[axes.x.rig]\nripple_pitch_m = 0\n", "axes.x.rig.ripple_pitch_m must be positive"),
        ("[axes.y.rig]\nstribeck_velocity_m_s = 0.0\n", "axes.y.rig.stribeck_velocity_m_s"),
        ("[axes.z.rig]\ncoulomb_n = -1.0\n", "axes.z.rig.coulomb_n must be >= 0"),
        ("[axes.x.rig]\nencoder_resolution_m = inf\n", "axes.x.rig.encoder_resolution_m"),
        ("[axes.x.rig]\nripple_n = true\n", "axes.x.rig.ripple_n must be a number"),
        ('[axes.x.rig]\nviscous_ns_per_m = "20"\n', "axes.x.rig.viscous_ns_per_m"),
        ("[axes.x.rig]\nfriction = 1.0\n", "unknown key axes.x.rig.friction"),
        ("[rig]\nideal = 1\n", "rig.ideal must be true or false; got 1"),
        ('[rig]\nideal = "yes"\n', "rig.ideal must be true or false"),
        ("[rig]\nideal = true\ncoulomb_n = 1.0\n", "unknown key rig.coulomb_n"),
    ],
)
def test_bad_rig_tables_name_the_key_path(tmp_path, capsys, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(GOOD + text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(path) in str(info.value) and needle in str(info.value)
    # From the command line: the message, no traceback.
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err


# --- the same effects on the servo drives, on both physics backends --------------------------


@pytest.fixture(params=["native", "python"])
def servo_physics(request, monkeypatch):
    # The servo drives' physics-rate loop (its ripple and Stribeck level before each step)
    # in C and in the Python reference.
    monkeypatch.setenv("GANTRY_PHYSICS", request.param)
    ph = GantryPhysics(SERVO_SCENE)
    assert ph.physics_backend == request.param
    return ph


@pytest.mark.parametrize("axis", HORIZONTAL)
def test_on_the_servo_drives_the_ripple_is_the_sine_of_the_position_step_by_step(
    servo_physics, axis
):
    rig = RIG[axis]
    ph = _only(servo_physics, axis, rig)
    ph.set_drive(axis, 2.0)  # the loop drives the carriage across more than a pitch
    _assert_the_ripple_follows_the_carriage(ph, axis, rig, 800)


@pytest.mark.parametrize("axis", HORIZONTAL)
def test_on_the_servo_drives_sliding_friction_follows_the_stribeck_curve(servo_physics, axis):
    # The friction MuJoCo applies in a step is F_c + F_s exp(-(v/v_s)^2) at the carriage's
    # velocity at the start of that step, whatever the speed.
    fc, fs, vs = RIG[axis].coulomb_n, RIG[axis].stribeck_n, RIG[axis].stribeck_velocity_m_s
    ph = _only(servo_physics, axis, AxisRig(coulomb_n=fc, stribeck_n=fs, stribeck_velocity_m_s=vs))
    _, dof = _carriage(ph.model, axis)
    ph.set_drive(axis, 0.5)
    levels = []
    for _ in range(400):
        v0 = ph.carriage_velocity(axis)
        ph.step(1)
        level = fc + fs * math.exp(-((v0 / vs) ** 2))
        assert ph.model.dof_frictionloss[dof] == pytest.approx(level, rel=1e-12)
        if abs(ph.carriage_velocity(axis)) > 1e-4:  # sliding: the friction is the level
            assert ph.friction_force(axis) == pytest.approx(-math.copysign(level, v0), rel=1e-6)
        levels.append(level)
    # The carriage went from rest (the breakaway level F_c + F_s) to well above v_s (F_c).
    assert levels[0] == pytest.approx(fc + fs, rel=1e-12)
    assert levels[-1] == pytest.approx(fc, rel=1e-3)


def test_each_carriages_friction_is_its_own_while_all_slide(physics):
    # Every axis with its Coulomb friction, X and Y sliding at once (opposite ways) and Z
    # held: friction_force reports each carriage's own friction-loss row, -coulomb sign(v) on
    # a sliding carriage, not the other carriages' rows nor the other constraints'.
    rigs = {a: AxisRig(coulomb_n=carriage_friction(a)[0]) for a in AXES}
    for a in AXES:
        physics.set_axis_rig(a, rigs[a])
    physics.reset()
    physics.set_drive("x", 0.5)
    physics.set_drive("y", -0.5)
    physics.step(100)
    for a in HORIZONTAL:
        v = physics.carriage_velocity(a)
        assert abs(v) > 1e-3
        expected = -rigs[a].coulomb_n * math.copysign(1.0, v)
        assert physics.friction_force(a) == pytest.approx(expected, rel=1e-9), a
    assert abs(physics.friction_force("z")) <= rigs["z"].coulomb_n * (1 + 1e-9)
    for a in AXES:
        physics.set_axis_rig(a, IDEAL[a])
    physics.reset()
