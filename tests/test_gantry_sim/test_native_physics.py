"""The physics-rate work in C (gantry_sim.rig._cphysics, through gantry_sim.rig.native) against
the Python reference (GANTRY_PHYSICS=python): the same bits over a default run and under
stress, with the force limits and fold-back reached thousands of times; the choice of the
backend, and the MuJoCo it must match."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from gantry_sim.design.kinds import build_controller
from gantry_sim.rig import native
from gantry_sim.rig.axis_rig import RIG, servo_rig
from gantry_sim.rig.mjcf import AXES, SCENE, SERVO_SCENE
from gantry_sim.rig.physics import GantryPhysics
from gantry_sim.rig.physics import drives as servo_drives_module
from gantry_sim.rig.run import run_gantry

pytestmark = pytest.mark.skipif(
    native._cphysics is None, reason="the C extension gantry_sim.rig._cphysics is not built"
)


def _physics(monkeypatch, backend: str, path=SERVO_SCENE) -> GantryPhysics:
    monkeypatch.setenv(native.PHYSICS_VARIABLE, backend)
    ph = GantryPhysics(path)
    assert ph.physics_backend == backend
    return ph


def _state(ph: GantryPhysics) -> list[bytes]:
    d = ph.data
    return [
        a.tobytes() for a in (d.qpos, d.qvel, d.act, d.actuator_force, d.qfrc_applied, d.sensordata)
    ] + [ph.model.dof_frictionloss.tobytes(), ph.model.tendon_actfrcrange.tobytes()]


def _run_cli(tmp_path, backend: str, *args: str) -> tuple[bytes, dict]:
    out = tmp_path / backend
    env = {**os.environ, native.PHYSICS_VARIABLE: backend}
    cmd = [sys.executable, "-m", "gantry_sim", "run", "pick-and-place", "--out", str(out), *args]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    for key in ("wall_time_s", "setup_s", "loop_s", "realtime_factor"):
        summary.pop(key, None)
    return (out / "series.f64").read_bytes(), summary


def test_native_is_the_default_where_built(monkeypatch):
    monkeypatch.delenv(native.PHYSICS_VARIABLE, raising=False)
    assert native.physics_backend() == "native"
    assert GantryPhysics(SERVO_SCENE).physics_backend == "native"


@pytest.mark.slow
def test_a_default_run_gives_the_same_series_on_both_backends(tmp_path):
    """Done when: the native and the Python physics give the same series.f64 over a default
    run (``gantry-sim run pick-and-place``, its 30 cycles)."""
    native_series, native_summary = _run_cli(tmp_path, "native")
    python_series, python_summary = _run_cli(tmp_path, "python")
    assert len(native_series) > 0 and native_series == python_series
    assert native_summary == python_summary


def test_a_short_run_gives_the_same_series_on_both_backends(tmp_path):
    a = _run_cli(tmp_path, "native", "--cycles", "2")
    b = _run_cli(tmp_path, "python", "--cycles", "2")
    assert a == b


def test_under_stress_the_backends_agree_bit_for_bit(monkeypatch):
    """The drives' ratings with a peak time of 20 ms (an I^2 t budget 50 times smaller) under
    a seeded random command held over each 10 ms period, zero half the time: the force limit
    is reached and the drives fold back and release thousands of times; the two backends'
    states, limit flags, fold-backs and statistics stay bit for bit the same at every
    period."""
    short = {
        a: dataclasses.replace(d, peak_time_s=0.02) for a, d in servo_drives_module.DRIVES.items()
    }
    monkeypatch.setattr(servo_drives_module, "DRIVES", short)
    both = [_physics(monkeypatch, b) for b in ("native", "python")]
    rig = servo_rig()
    for ph in both:  # with the rig's force ripple and Stribeck level
        for a in AXES:
            ph.set_axis_rig(a, rig[a])
        ph.reset()
        assert ph.has_rate_forces
    steps = both[0].substeps(0.01)
    rng = np.random.default_rng(7)
    limit_periods = folds = 0
    last = (False,) * 3
    nat, ref = both
    for _ in range(8000):
        volts = rng.uniform(-10.0, 10.0, 3) * (rng.uniform(size=3) > 0.5)
        for ph in both:
            for a, v in zip(AXES, volts, strict=True):
                ph.set_drive(a, float(v))
            ph.step(steps)
        assert _state(nat) == _state(ref)
        assert nat.at_force_limits() == ref.at_force_limits()
        assert nat.folded_back() == ref.folded_back()
        assert [nat.force_limit(a) for a in AXES] == [ref.force_limit(a) for a in AXES]
        limit_periods += sum(nat.at_force_limits())
        folds += sum(f and not w for f, w in zip(nat.folded_back(), last, strict=True))
        last = nat.folded_back()
    stats = nat.take_drive_stats()
    assert stats == ref.take_drive_stats()
    heat = [(t.heat, t.use) for t in nat._thermals]
    assert heat == [(t.heat, t.use) for t in ref._thermals] and max(h for h, _ in heat) > 0
    assert limit_periods > 10000 and folds > 1000, (limit_periods, folds)
    assert sum(s[3] for s in stats.values()) > 100000  # physics steps at the force limit


def test_a_run_with_fold_backs_gives_the_same_series_on_both_backends(monkeypatch):
    # the PID on every axis, each drive at 0.02 of its peak rating and 0.05 of its continuous
    # one: the force limits and fold-back reached in a run
    runs = []
    for backend in ("native", "python"):
        ph = _physics(monkeypatch, backend)
        for a in AXES:
            ph.scale_rig_parameter(f"{a}.peak_force", 0.02)
            ph.scale_rig_parameter(f"{a}.continuous_force", 0.05)
        run = run_gantry({a: build_controller("pid", a) for a in AXES}, cycles=4, physics=ph)
        events = [(e.kind, e.axis) for e in run.rig_events]
        runs.append((run, events, ph.take_drive_stats()))
    (a, ea, sa), (b, eb, sb) = runs
    for ax in AXES:
        for col in ("measurement", "error", "command", "applied", "disturbance_estimate"):
            assert getattr(a.axes[ax], col).tobytes() == getattr(b.axes[ax], col).tobytes()
    assert ea == eb and sa == sb
    assert {k for k, _ in ea} >= {"force_limit", "fold_back"}, ea


def test_the_ideal_damper_scene_gives_the_same_bits(monkeypatch):
    # with the rig's ripple and Stribeck level: the C loop against _step_with_forces
    both = [_physics(monkeypatch, b, SCENE) for b in ("native", "python")]
    assert not both[0].servo
    for ph in both:
        for a in AXES:
            ph.set_axis_rig(a, RIG[a])
        ph.reset()
        assert ph.has_rate_forces
    rng = np.random.default_rng(3)
    for _ in range(200):
        volts = rng.uniform(-5.0, 5.0, 3)
        for ph in both:
            for a, v in zip(AXES, volts, strict=True):
                ph.set_drive(a, float(v))
            ph.step(ph.substeps(0.01))
        assert _state(both[0]) == _state(both[1])


@pytest.mark.parametrize("value", ["Native", "c", "1", " python"])
def test_a_bad_backend_is_refused_naming_it(monkeypatch, value):
    monkeypatch.setenv(native.PHYSICS_VARIABLE, value)
    with pytest.raises(ValueError, match=f"GANTRY_PHYSICS={value!r} is not a physics backend"):
        native.physics_backend()


def test_a_bad_backend_on_the_command_line_is_a_clear_error(tmp_path):
    env = {**os.environ, native.PHYSICS_VARIABLE: "fortran"}
    cmd = [sys.executable, "-m", "gantry_sim", "run", "pick-and-place", "--cycles", "1"]
    done = subprocess.run(
        [*cmd, "--out", str(tmp_path / "r")], env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 2, done.stderr
    assert "GANTRY_PHYSICS='fortran' is not a physics backend" in done.stderr
    assert "Traceback" not in done.stderr


def test_native_without_the_extension_is_an_error_not_a_fallback(monkeypatch):
    monkeypatch.setattr(native, "_cphysics", None)
    monkeypatch.setenv(native.PHYSICS_VARIABLE, "native")
    with pytest.raises(native.NativePhysicsError, match="was not built"):
        native.physics_backend()
    monkeypatch.delenv(native.PHYSICS_VARIABLE)
    assert native.physics_backend() == "python"


def test_a_mujoco_of_another_version_is_refused():
    """Done when: a MuJoCo version mismatch is refused clearly."""
    ours = mujoco.mj_versionString()
    with pytest.raises(native.NativePhysicsError) as info:
        native.mj_step_address("0.0.1")
    message = str(info.value)
    assert "needs MuJoCo 0.0.1" in message and f"is MuJoCo {ours}" in message
    assert "GANTRY_PHYSICS=python" in message
    assert native.mj_step_address() == native.mj_step_address(ours) != 0


def test_a_physics_against_another_mujoco_is_refused(monkeypatch):
    monkeypatch.delenv(native.PHYSICS_VARIABLE, raising=False)
    monkeypatch.setattr(mujoco, "mj_versionString", lambda: "0.0.1")
    with pytest.raises(native.NativePhysicsError, match=r"needs MuJoCo 0\.0\.1"):
        GantryPhysics(SERVO_SCENE)
    monkeypatch.setenv(native.PHYSICS_VARIABLE, "python")
    assert GantryPhysics(SERVO_SCENE).physics_backend == "python"  # the way out it names


def test_the_extensions_state_layout_is_the_modules():
    assert native._cphysics.STATE_COLUMNS == native.STATE_COLUMNS


def test_an_uninitialized_or_misconfigured_stepper_raises(monkeypatch):
    s = native._cphysics.Stepper.__new__(native._cphysics.Stepper)
    with pytest.raises(RuntimeError, match="not initialized"):
        s.step(1, 1e-3)
    ph = _physics(monkeypatch, "native")
    stepper = ph._stepper
    with pytest.raises(ValueError, match="a rate item has 7 entries"):
        stepper.configure([(0, 0, 1.0)], [], True)
    with pytest.raises(TypeError, match="must be a float"):
        stepper.configure([(0, 0, "1", 1.0, 1.0, 1.0, 1.0)], [], True)
    with pytest.raises(ValueError, match="index >= 0"):
        stepper.configure([(-1, 0, 1.0, 1.0, 1.0, 1.0, 1.0)], [], True)
    with pytest.raises(ValueError, match="a drive has 11 entries"):
        stepper.configure([], [(0, 1, 2)], True)
    with pytest.raises(ValueError, match="at most"):
        stepper.configure([(0, 0, 1.0, 1.0, 1.0, 1.0, 1.0)] * 1000, [], True)
    # every index within its array: no write outside MuJoCo's memory
    m = ph.model
    with pytest.raises(IndexError, match="must be below"):
        stepper.configure([(10**12, 0, 1.0, 1.0, 0.0, 0.0, 1.0)], [], True)
    with pytest.raises(IndexError, match="must be below"):
        stepper.configure([(0, m.nv, 1.0, 1.0, 0.0, 0.0, 1.0)], [], True)
    drive = [0, 1, 0, 0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.9, 0, 1.0]
    for k, bad in ((0, m.nu), (2, m.ntendon), (3, m.na), (11, m.nq)):
        wrong = list(drive)
        wrong[k] = bad
        with pytest.raises(IndexError, match="out of range"):
            stepper.configure([], [wrong], True)
    with pytest.raises(IndexError, match="rows"):
        stepper.configure([], [drive] * (ph._drive_state.shape[0] + 1), True)
    names = ("model", "data", "qpos", "qvel", "qfrc_applied", "dof_frictionloss")
    names += ("actuator_force", "tendon_actfrcrange", "act", "state")
    given = dict.fromkeys(names, 1) | {"mj_step": 1, "keep": (), "sizes": (1,) * 6}
    with pytest.raises(TypeError, match="address"):
        native._cphysics.Stepper(**(given | {"mj_step": "x"}))
    with pytest.raises(ValueError, match="sizes has 6 entries"):
        native._cphysics.Stepper(**(given | {"sizes": (1, 2)}))
    # a refused configuration leaves the stepper as it was: the physics still steps
    ph._configure_native()
    ph.step(10)


@pytest.mark.parametrize("backend", ["native", "python"])
def test_a_mujoco_error_in_the_step_is_a_divergence_not_the_end_of_the_process(backend):
    # mju_error inside mj_step (here: an integrator MuJoCo does not know) ends the process
    # unless it is caught; both backends raise PhysicsDivergence naming MuJoCo's message, and
    # the physics steps again once the model is right.
    script = (
        "from gantry_sim.rig.physics import GantryPhysics, PhysicsDivergence\n"
        "ph = GantryPhysics(); ph.step(20); good = ph.model.opt.integrator\n"
        "ph.model.opt.integrator = 99\n"
        "try:\n    ph.step(20)\nexcept PhysicsDivergence as exc:\n    print('caught:', exc)\n"
        "ph.model.opt.integrator = good; ph.reset(); ph.step(20)\n"
        "print('steps again', ph.physics_backend)\n"
    )
    env = {**os.environ, native.PHYSICS_VARIABLE: backend}
    done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "caught: MuJoCo stopped the physics at t = 0.0100 s" in done.stdout
    assert "invalid integrator" in done.stdout and f"steps again {backend}" in done.stdout


@pytest.mark.parametrize("backend", ["native", "python"])
def test_an_open_loop_sequence_is_step_by_step_to_the_bit(monkeypatch, backend):
    """GantryPhysics.open_loop (a frequency-response test's stepping) against setting the
    drive inputs and calling step(1) for each physics step: the same readings, the same
    state and the same drive statistics, bit for bit, with the rig's ripple and Stribeck
    friction on and a drive driven into its force limit."""
    rig = servo_rig()
    rng = np.random.default_rng(3)
    results = []
    for way in ("open loop", "step by step"):
        ph = _physics(monkeypatch, backend)
        for a in AXES:
            ph.set_axis_rig(a, rig[a])
        ph.reset()
        n = 600
        controls = np.zeros((n, ph.model.nu))
        for a in AXES:
            wave = rng.uniform(-1, 1) * np.sin(np.arange(n) * rng.uniform(0.01, 0.1))
            for u in ph.actuator_indices(a):
                controls[:, u] = wave
        controls[200:260, list(ph.actuator_indices("y"))] = 10.0  # the drive's full command
        rng = np.random.default_rng(3)  # the same controls for the second way
        if way == "open loop":
            readings = ph.open_loop(controls)
        else:
            readings = np.empty((n, ph.model.nsensordata))
            for k in range(n):
                readings[k] = ph.data.sensordata
                ph.data.ctrl[:] = controls[k]
                ph.step(1)
        results.append((readings.tobytes(), _state(ph), json.dumps(ph.take_drive_stats())))
    assert results[0] == results[1]
    stats = json.loads(results[0][2])
    assert stats["y"][3] > 0  # steps at Y's force limit (300 N), as the test meant


def test_the_open_loop_call_refuses_what_it_cannot_step():
    """The C open loop checks its buffers against the drive inputs and readings it was given
    (set_open_loop), and a re-initialized stepper refuses it until set again: no read or
    write outside the arrays."""
    ph = GantryPhysics()
    stepper, nu, ns = ph._stepper, ph.model.nu, ph.model.nsensordata
    h = ph.model.opt.timestep
    with pytest.raises(ValueError, match=f"whole rows of {nu} float64"):
        stepper.open_loop(np.zeros(nu + 1), np.zeros(ns), h)  # not whole rows
    with pytest.raises(ValueError, match=f"{ns} float64 per row"):
        stepper.open_loop(np.zeros((2, nu)), np.zeros((1, ns)), h)  # out too short
    with pytest.raises(TypeError):
        stepper.open_loop(np.zeros((2, nu)), b"\0" * (16 * ns), h)  # out read-only
    with pytest.raises(ValueError, match="readout has 3 addresses"):
        stepper.set_open_loop((1, 2), 1, nu, 1, ns)
    with pytest.raises(TypeError, match="address"):
        stepper.set_open_loop((1, 2, "x"), 1, nu, 1, ns)
    with pytest.raises(ValueError, match=">= 0"):
        stepper.set_open_loop((1, 2, 3), 1, -1, 1, ns)
    assert stepper.open_loop(np.zeros((3, nu)), np.zeros((3, ns)), h) == 3  # still set
    fresh = native._cphysics.Stepper.__new__(native._cphysics.Stepper)
    with pytest.raises(RuntimeError, match="not initialized"):
        fresh.open_loop(np.zeros((1, nu)), np.zeros((1, ns)), h)


def _configured(ph: GantryPhysics) -> GantryPhysics:
    """A rig far from the MJCF's: masses, a flexible mode's stiffness, a drive's ratings and
    velocity loop changed, the rig's ripple and Stribeck friction on, the DAC off."""
    ph.scale_rig_parameter("x.mass", 1.3)
    ph.scale_rig_parameter("y.stiffness", 0.7)
    ph.set_rig_parameter("y.peak_force", 250.0)
    ph.scale_rig_parameter("z.velocity_kv", 0.8)
    for a, r in servo_rig().items():
        ph.set_axis_rig(a, r)
    ph.set_drive_effects(force_limit=True, dac=False)
    return ph


def test_a_copy_steps_as_the_original_and_apart_from_it():
    """GantryPhysics.copy (what runs in threads side by side): from home, the copy's open
    loop gives the original's readings, state and drive statistics bit for bit, on a rig
    whose parameters and effects were all changed; stepping the copy leaves the original's
    state alone."""
    ph = _configured(GantryPhysics())
    twin = ph.copy()
    assert twin.model is not ph.model and twin.data is not ph.data
    for name in ph.rig_parameters:
        assert twin.rig_parameter(name).tobytes() == ph.rig_parameter(name).tobytes(), name
    n = 800
    controls = np.zeros((n, ph.model.nu))
    for k, a in enumerate(AXES):
        wave = 2.0 * np.sin(np.arange(n) * 0.02 * (k + 1))
        for u in ph.actuator_indices(a):
            controls[:, u] = wave
    controls[300:360, list(ph.actuator_indices("y"))] = 10.0  # into Y's lowered force limit
    ph.reset()
    before = _state(ph)
    readings = twin.open_loop(controls)
    assert _state(ph) == before  # the copy stepped, the original did not move
    assert ph.open_loop(controls).tobytes() == readings.tobytes()
    assert _state(ph) == _state(twin)
    assert ph.take_drive_stats() == twin.take_drive_stats()
    assert twin.drive_effects == ph.drive_effects == {"force_limit": True, "dac": False}
