"""The servo drives, the default ([rig] drive = "servo", models/gantry-servo.xml): force ratings,
small signal against the published models, the I^2 t fold-back, the DAC, and a run."""

import csv
import json
import math

import mujoco
import numpy as np
import pytest

from gantry_sim.cli import main
from gantry_sim.config.scenario import load_scenario, scenario_from_document
from gantry_sim.identification.linearize import axis_frequency_response
from gantry_sim.rig.axis_models import AXIS_MODELS
from gantry_sim.rig.mjcf import AXES, SCENE, SERVO_SCENE
from gantry_sim.rig.physics import GantryPhysics
from gantry_sim.rig.servo import (
    DAC_LSB,
    DRIVE_UNITS,
    DRIVES,
    ServoDrive,
    ThermalLimit,
    combine_stats,
    drive_figures,
    quantize,
)

FREQS = np.geomspace(0.5, 40.0, 40)


@pytest.fixture(scope="module")
def servo():
    return GantryPhysics(SERVO_SCENE)


def _mujoco_alone():
    model = mujoco.MjModel.from_xml_path(str(SERVO_SCENE))
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    mujoco.mj_resetDataKeyframe(model, data, key)
    return model, data


def _pair(model, axis):
    name = mujoco.mj_name2id
    act = mujoco.mjtObj.mjOBJ_ACTUATOR
    return name(model, act, f"{axis}_drive"), name(model, act, f"{axis}_drive_i")


def test_full_command_from_home_stays_within_each_peak_rating():
    # MuJoCo alone: +10 V on every drive for 50 ms from the home keyframe. X's and Y's
    # demands are far above their ratings (kv Kvc 10 V is 54 kN on X): their totals reach the
    # rating and must stay there.
    model, data = _mujoco_alone()
    data.ctrl[:] = 10.0
    peak = dict.fromkeys(AXES, 0.0)
    for _ in range(50):
        mujoco.mj_step(model, data)
        for a in AXES:
            p, i = _pair(model, a)
            total = abs(data.actuator_force[p] + data.actuator_force[i])
            assert total <= DRIVES[a].peak_force_n * (1 + 1e-9), (a, total)
            peak[a] = max(peak[a], total)
    for a in AXES:
        p, _ = _pair(model, a)
        demand = model.actuator_gainprm[p, 0] * 10.0  # kv Kvc 10 V, before any motion
        if demand > DRIVES[a].peak_force_n:  # X and Y: the clamp holds them at their rating
            assert peak[a] == pytest.approx(DRIVES[a].peak_force_n, rel=1e-6), a
        else:  # Z: 1192 N asked of its 1255 N; the lag's first step gives less
            assert 0.5 * demand < peak[a] <= demand, a


def test_force_clamp_gives_the_axis_exactly_its_peak_force_in_momentum():
    # Second method: with the carriage's friction off, the only external force along X on the
    # X axis's bodies (carriage, frame, bridge, absorber and the Y and Z axes they carry) is
    # the drive's; clamped, its impulse over 30 ms is F_peak t.
    model, data = _mujoco_alone()
    carriage = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "x_carriage")
    dof = model.jnt_dofadr[carriage]
    model.dof_frictionloss[dof] = 0.0
    model.dof_damping[dof] = 0.0
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "x_carriage")
    p, i = _pair(model, "x")
    data.ctrl[p] = data.ctrl[i] = 10.0
    steps = 30
    mujoco.mj_step(model, data, nstep=steps)
    mujoco.mj_forward(model, data)
    mujoco.mj_subtreeVel(model, data)
    momentum = model.body_subtreemass[body] * data.subtree_linvel[body][0]
    assert momentum == pytest.approx(DRIVES["x"].peak_force_n * steps * model.opt.timestep, 1e-6)


def test_each_peak_rating_is_the_mjcf_drive_lines_force_range(servo):
    m = servo.model
    for a in AXES:
        p, i = servo.actuator_indices(a)
        tendon = m.actuator_trnid[p, 0]
        assert m.actuator_trnid[i, 0] == tendon
        assert tuple(m.tendon_actfrcrange[tendon]) == (
            -DRIVES[a].peak_force_n,
            DRIVES[a].peak_force_n,
        )
        assert DRIVES[a].peak_force_n <= 3000.0
        assert DRIVES[a].continuous_force_n < DRIVES[a].peak_force_n


@pytest.mark.parametrize("axis", AXES)
def test_small_signal_matches_the_published_model(servo, axis):
    # X: G_x in absolute units; Y and Z: their shapes with the chosen velocity constants,
    # which the PI loop's integral makes the axis's exact DC gain. Coulomb friction is off in
    # the linearization (gantry_sim.identification.linearize).
    got = axis_frequency_response(axis, FREQS, servo)
    want = AXIS_MODELS[axis].response(FREQS)
    ratio = got / want
    assert np.max(np.abs(20 * np.log10(np.abs(ratio)))) < 1.0
    assert np.max(np.abs(np.angle(ratio, deg=True))) < 5.0


def test_no_body_lighter_than_a_part_and_no_damper_stiffer_than_its_loop(servo):
    m = servo.model
    for a in AXES:
        p, _ = servo.actuator_indices(a)
        kv = -m.actuator_biasprm[p, 2]
        for j in range(m.njnt):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or ""
            if name.startswith(f"{a}_"):
                assert m.body_mass[m.jnt_bodyid[j]] >= 0.02, name
                if not name.endswith("_carriage"):
                    assert m.dof_damping[m.jnt_dofadr[j]] <= kv, name


def test_thermal_limit_folds_back_at_its_closed_form_time():
    drive = ServoDrive("test", 1000.0, 300.0, 1.0, 100.0)
    dt = 1e-4
    for force in (1000.0, 700.0):
        limit = ThermalLimit(drive)
        want = (1000.0**2 - 300.0**2) * 1.0 / (force**2 - 300.0**2)
        t = 0.0
        while not limit.folded:
            limit.update(force, dt)
            t += dt
            assert t < 2 * want, f"no fold-back at {force} N after twice its closed-form time"
        assert t == pytest.approx(want, abs=2 * dt)
        assert limit.limit == 300.0
        # Cooling at no force: heat falls at F_c^2 per second, released at 90 % of the budget.
        cool, want_cool = 0.0, 0.1 * drive.thermal_capacity / 300.0**2
        while limit.folded:
            limit.update(0.0, dt)
            cool += dt
            assert cool < 2 * want_cool, "no release after twice the closed-form cooling time"
        assert cool == pytest.approx(want_cool, abs=2 * dt)
        assert limit.limit == 1000.0


def test_the_heat_is_the_integral_above_the_continuous_rating_however_small():
    # E = integral of (F^2 - F_c^2) dt: 1 N above a 300 N rating for 1 ms is 0.601 N^2 s,
    # well under 1 N^2 s, and it is kept (the heat is floored at 0, nowhere else).
    drive = ServoDrive("test", 1000.0, 300.0, 1.0, 100.0)
    limit = ThermalLimit(drive)
    limit.update(301.0, 1e-3)
    assert limit.heat == pytest.approx((301.0**2 - 300.0**2) * 1e-3, rel=1e-12)
    assert limit.use == pytest.approx(0.601 / ((1000.0**2 - 300.0**2) * 1.0), rel=1e-12)
    assert not limit.folded and limit.limit == 1000.0


def test_the_heat_accounted_without_fold_back_follows_the_same_integral_and_never_folds():
    # accumulate: the heat of the force limit turned off; the same E = integral of
    # (F^2 - F_c^2) dt, never below 0, and never a fold-back whatever the heat.
    drive = ServoDrive("test", 1000.0, 300.0, 1.0, 100.0)
    fc2 = 300.0**2
    limit = ThermalLimit(drive)
    limit.accumulate(301.0, 1e-3)  # a small heat, kept
    assert limit.heat == pytest.approx((301.0**2 - fc2) * 1e-3, rel=1e-12)
    limit.reset()
    limit.accumulate(1000.0, 0.5)  # 455,000 N^2 s: half the budget of 910,000 N^2 s
    assert limit.heat == pytest.approx((1000.0**2 - fc2) * 0.5, rel=1e-12)
    limit.accumulate(1000.0, 1.5)  # twice the budget: still no fold-back
    assert limit.heat == pytest.approx((1000.0**2 - fc2) * 2.0, rel=1e-12)
    assert limit.heat > limit.capacity
    assert limit.folded is False and limit.limit == 1000.0
    limit.accumulate(0.0, 2.0)  # cooling at F_c^2 per second
    assert limit.heat == pytest.approx((1000.0**2 - fc2) * 2.0 - 2.0 * fc2, rel=1e-12)
    limit.accumulate(0.0, 100.0)  # cooled far past cold: floored at 0
    assert limit.heat == 0.0 and limit.use == 0.0


def test_the_fold_back_comes_on_reaching_the_budget_and_releases_on_reaching_its_level():
    # Exact binary figures: F_p = 3 N, F_c = 1 N, t_p = 1 s: a budget of 8 N^2 s, released
    # at half of it (4 N^2 s). At 3 N for 1 s the heat reaches the budget exactly: folded.
    # At no force it falls at F_c^2 = 1 N^2/s: after 4 s exactly at the release level,
    # which releases ("until E falls back to release of that budget").
    limit = ThermalLimit(ServoDrive("test", 3.0, 1.0, 1.0, 1.0), release=0.5)
    assert limit.update(3.0, 1.0) == 1.0
    assert limit.heat == 8.0 and limit.folded is True
    assert limit.update(0.0, 3.0) == 1.0  # 5 N^2 s: still above the release level
    assert limit.folded is True
    assert limit.update(0.0, 1.0) == 3.0
    assert limit.heat == 4.0 and limit.folded is False and limit.limit == 3.0


def test_a_budget_under_one_newton_squared_second_still_folds_back():
    # F_p = 1 N, F_c = 0.5 N, t_p = 1 s: a budget of 0.75 N^2 s (a small rating a sweep may
    # set); at the peak force it is used up after exactly 1 s.
    limit = ThermalLimit(ServoDrive("test", 1.0, 0.5, 1.0, 1.0))
    assert limit.capacity == 0.75
    assert limit.update(1.0, 0.5) == 1.0 and not limit.folded
    assert limit.update(1.0, 0.5) == 0.5 and limit.folded


def test_windows_of_drive_statistics_combine_into_those_of_the_whole_run():
    # (steps, sum of F^2, peak |F|, steps at the limit, peak I2t use) per window: counts and
    # sums add, peaks are the larger; small peaks (under 1) stay as they are.
    w1 = {"x": (10, 2.5, 0.4, 3, 0.2), "y": (10, 1.0, 0.3, 0, 0.1)}
    w2 = {"x": (30, 4.0, 0.7, 5, 0.05), "y": (30, 2.0, 0.2, 1, 0.3)}
    out = combine_stats([w1, w2])
    assert out == {"x": (40, 6.5, 0.7, 8, 0.2), "y": (40, 3.0, 0.3, 1, 0.3)}
    assert combine_stats([w1]) == w1
    assert combine_stats([]) == {}


def test_the_drive_figures_are_the_statistics_over_the_ratings():
    # 100 steps, sum F^2 = 100 * 30^2 (RMS 30 N), peak 45 N, 25 steps at the limit, I2t use
    # 0.4; ratings 120 N peak, 60 N continuous, 15 N/A.
    ratings = {"x": ServoDrive("test", 120.0, 60.0, 1.0, 15.0)}
    stats = {"x": (100, 100 * 30.0**2, 45.0, 25, 0.4)}
    events = {"force_limit": {"x": 3}, "fold_back": {"x": 1}}
    fig = drive_figures(stats, events, ratings)["x"]
    assert set(fig) == set(DRIVE_UNITS)  # every figure a run reports, named as documented
    assert fig["peak_force_n"] == 45.0
    assert fig["rms_force_n"] == pytest.approx(30.0, rel=1e-15)
    assert fig["at_limit_fraction"] == 0.25
    assert fig["continuous_use"] == pytest.approx(0.5, rel=1e-15)
    assert fig["thermal_peak_use"] == 0.4
    assert fig["peak_rating_n"] == 120.0 and fig["continuous_rating_n"] == 60.0
    assert fig["peak_current_a"] == 3.0  # 45 N at 15 N/A
    assert fig["force_limit_events"] == 3 and fig["fold_back_events"] == 1
    # Without ratings, the default drives'; an axis without events has none of them.
    d = DRIVES["y"]
    default = drive_figures({"y": (4, 4 * 20.0**2, 20.0, 0, 0.0)}, {"force_limit": {"x": 2}})
    fig = default["y"]
    assert fig["peak_rating_n"] == d.peak_force_n
    assert fig["continuous_rating_n"] == d.continuous_force_n
    assert fig["continuous_use"] == pytest.approx(20.0 / d.continuous_force_n, rel=1e-15)
    assert fig["peak_current_a"] == pytest.approx(20.0 / d.force_constant_n_per_a, rel=1e-15)
    assert fig["force_limit_events"] == 0 and fig["fold_back_events"] == 0
    only_fold_backs = drive_figures(stats, {"fold_back": {"x": 2}}, ratings)["x"]
    assert only_fold_backs["force_limit_events"] == 0 and only_fold_backs["fold_back_events"] == 2
    # No steps (a run stopped at once): no force, nothing at the limit; no events asked for.
    empty = drive_figures({"x": (0, 0.0, 0.0, 0, 0.0)}, None, ratings)["x"]
    assert empty["rms_force_n"] == 0.0 and empty["at_limit_fraction"] == 0.0
    assert "force_limit_events" not in empty and "fold_back_events" not in empty


def test_below_the_continuous_rating_the_limit_never_folds_back():
    limit = ThermalLimit(ServoDrive("test", 1000.0, 300.0, 1.0, 100.0))
    for _ in range(100_000):
        limit.update(299.0, 1e-3)
    assert not limit.folded and limit.heat == 0.0


def test_fold_back_on_the_rig_against_an_end_stop(servo):
    # +10 V on X: the carriage runs into its end stop and the loop pushes at its peak force.
    # The heat the test sums from the reported forces says when the fold-back comes; after it
    # the force stays within the continuous rating.
    servo.reset()
    for a in AXES:
        servo.set_drive(a, 0.0)
    servo.set_drive("x", 10.0)
    drive = DRIVES["x"]
    h = servo.timestep
    heat, folded_at, after = 0.0, None, []
    for k in range(round(1.6 / h)):
        limit_before = servo.force_limit("x")
        servo.step(1)
        f = servo.motor_force("x")
        assert abs(f) <= limit_before * (1 + 1e-9)
        heat = max(0.0, heat + (f * f - drive.continuous_force_n**2) * h)
        if folded_at is None and heat >= drive.thermal_capacity:
            folded_at = k
        if servo.folded_back()[0]:
            after.append(abs(f))
            if folded_at is None:
                pytest.fail("folded back before the heat reached the budget")
    assert folded_at is not None and after
    assert servo.force_limit("x") == drive.continuous_force_n
    assert max(after[1:]) <= drive.continuous_force_n * (1 + 1e-9)
    servo.reset()


def test_dac_has_16_bits_over_plus_minus_10_volts(servo):
    assert DAC_LSB == 20.0 / 65536
    rng = np.random.default_rng(1)
    for v in rng.uniform(-12, 12, 200):
        code = min(max(math.floor(v * 65536 / 20 + 0.5), -32768), 32767)
        assert quantize(v) == pytest.approx(code * 20 / 65536, abs=1e-15)
    servo.set_drive("y", 1e-4)  # a third of a count: the DAC gives 0 V
    p, i = servo.actuator_indices("y")
    assert servo.data.ctrl[p] == servo.data.ctrl[i] == 0.0
    servo.set_drive("y", 2e-4)  # two thirds: one count
    assert servo.data.ctrl[p] == servo.data.ctrl[i] == DAC_LSB
    servo.set_drive("y", 10.0)
    assert servo.data.ctrl[p] == 32767 * DAC_LSB
    servo.set_drive("y", 0.0)


def test_the_servo_drives_are_the_default_and_the_ideal_damper_opt_in():
    assert GantryPhysics().servo and GantryPhysics().path.name == "scene-servo.xml"
    default = load_scenario("pick-and-place")
    assert default.drive == "servo" and default.noise_std == 0.0  # the encoder's count
    assert load_scenario("pick-and-place-noisy").noise_std == 10e-6  # the paper's
    doc = {"rig": {"drive": "servo"}, "noise": {"std": 2e-6}}
    assert scenario_from_document(doc, "s").noise_std == 2e-6
    damper = scenario_from_document({"rig": {"drive": "ideal-damper"}}, "s")
    assert damper.drive == "ideal-damper" and damper.noise_std == 10e-6
    assert not GantryPhysics(SCENE).servo
    with pytest.raises(ValueError, match="drive"):
        scenario_from_document({"rig": {"drive": "linear-motor"}}, "s")


@pytest.fixture(scope="module")
def servo_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("servo") / "run"
    assert main(["run", "pick-and-place", "--cycles", "4", "--out", str(d)]) == 0
    return json.loads((d / "summary.json").read_text()), [
        json.loads(line) for line in (d / "cycles.jsonl").read_text().splitlines()
    ]


def test_a_servo_run_places_every_arriving_part(servo_run):
    summary, _ = servo_run
    task = summary["task"]
    assert task["parts_missed"] == 0
    # the last cycle's part is still on its way to the bin when the run ends
    assert task["parts_placed"] == task["parts_arrived"] - 1


def test_reported_forces_are_within_the_ratings_and_add_up_over_cycles(servo_run):
    summary, cycles = servo_run
    assert summary["drive"] == "servo"
    for a in AXES:
        fig = summary["drives"][a]
        assert 0 < fig["rms_force_n"] <= fig["peak_force_n"] <= DRIVES[a].peak_force_n
        assert fig["peak_rating_n"] == DRIVES[a].peak_force_n
        per_cycle = [c["drives"][a] for c in cycles]
        # Second method: the run's peak is the cycles' largest, its RMS over equal cycles the
        # root of their mean square.
        assert fig["peak_force_n"] == max(c["peak_force_n"] for c in per_cycle)
        rms = math.sqrt(np.mean([c["rms_force_n"] ** 2 for c in per_cycle]))
        assert fig["rms_force_n"] == pytest.approx(rms, rel=1e-12)
        assert fig["continuous_use"] == pytest.approx(rms / DRIVES[a].continuous_force_n)


def test_reaching_the_force_limit_is_an_event(tmp_path):
    # A 6 V step into X's drive (a demand of 0.49 m/s) at 0.5 s: the loop accelerates the axis
    # at its peak force, an event in the summary and the events file.
    path = tmp_path / "limit.toml"
    path.write_text(
        '[scenario]\ncycles = 1\n[rig]\ndrive = "servo"\n'
        '[axes.x]\ncontroller = "pid"\n'
        'disturbance = { kind = "step", amplitude = 6.0, start_s = 0.5 }\n'
    )
    out = tmp_path / "run"
    main(["run", str(path), "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["drives"]["x"]["force_limit_events"] >= 1
    assert summary["drives"]["x"]["at_limit_fraction"] > 0
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    first = next(e for e in events if e["kind"] == "force_limit")
    assert first["axis"] == "x" and first["time_s"] >= 0.5


def test_a_servo_sweep_reports_the_motor_forces_as_its_run_does(tmp_path):
    # The sweep's results.csv has each axis's motor force columns (a servo sweep only); with
    # no sensor noise its one case is the run of the same scenario: the same figures.
    spec = tmp_path / "sweep.toml"
    spec.write_text('[sweep]\nscenario = "pick-and-place"\ncycles = 1\n')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "sweep"), "--no-plots"]) == 0
    with open(tmp_path / "sweep" / "results.csv", newline="") as f:
        (row,) = list(csv.DictReader(f))
    assert main(["run", "pick-and-place", "--cycles", "1", "--out", str(tmp_path / "run")]) == 0
    drives = json.loads((tmp_path / "run" / "summary.json").read_text())["drives"]
    for a in AXES:
        for name in ("peak_force_n", "rms_force_n", "at_limit_fraction", "continuous_use"):
            assert float(row[f"{name}_{a}"]) == pytest.approx(drives[a][name], rel=1e-12), (a, name)


def test_an_ideal_damper_sweep_has_no_motor_force_columns():
    from gantry_sim.sweep.results import DRIVE_FIGURES, columns

    class Spec:  # the columns of a sweep of a scenario on the ideal-damper drives
        grid_keys = parameter_names = ()

        @staticmethod
        def point_scenario(point):
            return scenario_from_document({"rig": {"drive": "ideal-damper"}}, "s")

    assert not set(DRIVE_FIGURES) & set(columns(Spec))


def test_the_ideal_damper_drives_report_no_motor_forces():
    ph = GantryPhysics(SCENE)
    ph.step(10)
    assert ph.take_drive_stats() == {} and ph.at_force_limits() == ()


def test_an_in_memory_run_reports_the_streamed_runs_forces(tmp_path):
    from gantry_sim.runs.gantry import plan_gantry, run_plan

    result = run_plan(plan_gantry(load_scenario("pick-and-place"), cycles=1))
    assert main(["run", "pick-and-place", "--cycles", "1", "--out", str(tmp_path)]) == 0
    streamed = json.loads((tmp_path / "summary.json").read_text())["drives"]
    for a in AXES:
        for name, value in result.drives[a].items():
            assert value == pytest.approx(streamed[a][name], rel=1e-12), (a, name)


def test_the_velocity_loops_integrator_is_held_within_the_force_limit():
    """Anti-windup: while X is at its 1 kN limit (+10 V from rest for 50 ms), the integral
    part's own force ki (Kvc integral(u) - q), from the integral actuator's activation and the
    drive line's length, stays within the limit; so once the command is removed the carriage
    stops short of the integral of the velocity demand (Kvc 10 V 0.05 s = 40.5 mm), which an
    integrator left to wind up would recover in full."""
    ph = GantryPhysics(SERVO_SCENE)
    ph.reset()
    m, d = ph.model, ph.data
    _, i = ph.actuator_indices("x")
    gain, bias = m.actuator_gainprm[i, 0], m.actuator_biasprm[i, 1]
    ph.set_drive("x", 10.0)
    for _ in range(50):
        ph.step(1)
        assert ph.at_force_limits()[0]
        length = d.ten_length[m.actuator_trnid[i, 0]]  # the drive line's, now (step() reads it)
        fi = gain * d.act[m.actuator_actadr[i]] + bias * length
        assert abs(fi) <= DRIVES["x"].peak_force_n * (1 + 1e-9)
    ph.set_drive("x", 0.0)
    ph.step(2000)
    demand = float(m.actuator_gainprm[i, 0] / -bias) * 10.0 * 0.05  # Kvc u t
    assert demand == pytest.approx(0.0405, rel=1e-3)
    assert ph.position("x") < demand - 5e-3


# --- The servo drives' rig parameters (a sweep's Monte Carlo parameters) --------------------


def _drive_arrays(ph, axis):
    p, i = _pair(ph.model, axis)
    m = ph.model
    return (
        float(m.actuator_gainprm[p, 0]),
        float(m.actuator_biasprm[p, 2]),
        float(m.actuator_gainprm[i, 0]),
        float(m.actuator_biasprm[i, 1]),
    )


SERVO_ARRAYS = ("actuator_gainprm", "actuator_biasprm", "tendon_actfrcrange")


@pytest.mark.parametrize("axis", AXES)
def test_the_drive_gain_scales_both_parts_command_gain_and_leaves_the_loop_gains(axis):
    ph = GantryPhysics(SERVO_SCENE)
    gain, bias, gain_i, bias_i = _drive_arrays(ph, axis)
    name = f"{axis}.drive_gain"
    # Kvc: the proportional part's gain kv Kvc over kv, in (m/s)/V
    assert ph.rig_parameter(name).tolist() == [gain / -bias]
    assert ph.rig_parameter_unit(name) == "(m/s)/V"
    ph.scale_rig_parameter(name, 1.25)
    g, b, gi, bi = _drive_arrays(ph, axis)
    assert g == pytest.approx(1.25 * gain, rel=1e-15)
    assert gi == pytest.approx(1.25 * gain_i, rel=1e-15)
    assert (b, bi) == (bias, bias_i)  # kv and ki unchanged
    assert ph.rig_parameter(f"{axis}.velocity_kv").tolist() == [-bias]
    assert ph.rig_parameter(f"{axis}.velocity_ki").tolist() == [-bias_i]
    ph.set_rig_parameter(name, 0.1)  # an absolute Kvc: 0.1 (m/s)/V
    g, b, gi, bi = _drive_arrays(ph, axis)
    assert g / -b == pytest.approx(0.1, rel=1e-15) and gi / -bi == pytest.approx(0.1, rel=1e-4)
    ph.restore_rig_parameters()
    assert _drive_arrays(ph, axis) == (gain, bias, gain_i, bias_i)


@pytest.mark.parametrize("axis", AXES)
def test_the_velocity_loop_gains_scale_their_part_and_keep_the_velocity_constant(axis):
    ph = GantryPhysics(SERVO_SCENE)
    before = {k: getattr(ph.model, k).copy() for k in SERVO_ARRAYS}
    gain, bias, gain_i, bias_i = _drive_arrays(ph, axis)
    ph.scale_rig_parameter(f"{axis}.velocity_kv", 0.7)
    g, b, gi, bi = _drive_arrays(ph, axis)
    assert g == pytest.approx(0.7 * gain, rel=1e-15) and b == pytest.approx(0.7 * bias, rel=1e-15)
    assert g / -b == pytest.approx(gain / -bias, rel=1e-15)  # Kvc unchanged
    assert (gi, bi) == (gain_i, bias_i)
    assert ph.rig_parameter(f"{axis}.velocity_kv") == pytest.approx(0.7 * -bias)
    ph.scale_rig_parameter(f"{axis}.velocity_ki", 1.6)
    g2, b2, gi, bi = _drive_arrays(ph, axis)
    assert (g2, b2) == (g, b)
    assert gi == pytest.approx(1.6 * gain_i, rel=1e-15) and bi == pytest.approx(1.6 * bias_i)
    # the anti-windup holds the integral part's force with its new gains
    _, gain_w, bias_w, _ = ph._windup[AXES.index(axis)]
    assert (gain_w, bias_w) == (gi, bi)
    ph.set_rig_parameter(f"{axis}.velocity_ki", 0.0)  # no integral part
    assert _drive_arrays(ph, axis)[2:] == (0.0, 0.0)
    ph.restore_rig_parameters()
    for k in SERVO_ARRAYS:
        np.testing.assert_array_equal(getattr(ph.model, k), before[k], err_msg=k)
    assert ph._windup == GantryPhysics(SERVO_SCENE)._windup


@pytest.mark.parametrize("axis", AXES)
def test_the_ratings_set_the_thermal_limit_and_the_tendons_force_range(axis):
    ph = GantryPhysics(SERVO_SCENE)
    m = ph.model
    _, _, _, tendon, thermal = ph._servo[AXES.index(axis)]
    nominal = DRIVES[axis]
    before = {k: getattr(m, k).copy() for k in SERVO_ARRAYS}
    ph.scale_rig_parameter(f"{axis}.peak_force", 0.6)
    peak = 0.6 * nominal.peak_force_n
    assert ph.force_limit(axis) == pytest.approx(peak)
    assert m.tendon_actfrcrange[tendon].tolist() == [-ph.force_limit(axis), ph.force_limit(axis)]
    ph.set_rig_parameter(f"{axis}.continuous_force", 100.0)
    rated = ph.drive_ratings()[axis]
    assert rated.peak_force_n == pytest.approx(peak) and rated.continuous_force_n == 100.0
    assert thermal.drive is rated
    assert thermal.capacity == pytest.approx((peak**2 - 100.0**2) * nominal.peak_time_s)
    ph.reset()  # a reset keeps them: the limit starts at the new peak rating
    assert ph.force_limit(axis) == pytest.approx(peak)
    assert m.tendon_actfrcrange[tendon].tolist() == [-ph.force_limit(axis), ph.force_limit(axis)]
    ph.restore_rig_parameters()
    assert thermal.drive == nominal and thermal.capacity == nominal.thermal_capacity
    assert ph.rig_parameter(f"{axis}.peak_force").tolist() == [nominal.peak_force_n]
    for k in SERVO_ARRAYS:
        np.testing.assert_array_equal(getattr(m, k), before[k], err_msg=k)


def test_the_fold_back_on_the_rig_follows_the_ratings_set():
    # X against its end stop at +10 V, on a drive rated 600 N peak and 150 N continuous:
    # clamped to 600 N, then folded back to 150 N when the heat reaches its smaller budget.
    ph = GantryPhysics(SERVO_SCENE)
    ph.scale_rig_parameter("x.peak_force", 0.6)
    ph.scale_rig_parameter("x.continuous_force", 0.5)
    drive = ph.drive_ratings()["x"]
    assert (drive.peak_force_n, drive.continuous_force_n) == pytest.approx((600.0, 150.0))
    ph.reset()
    ph.set_drive("x", 10.0)
    h = ph.timestep
    heat, folded_at, peak = 0.0, None, 0.0
    for k in range(round(2.0 / h)):
        before = heat
        ph.step(1)
        f = ph.motor_force("x")
        peak = max(peak, abs(f))
        heat = max(0.0, heat + (f * f - drive.continuous_force_n**2) * h)
        if folded_at is None and ph.folded_back()[0]:
            # when the heat of the reported forces reaches the 600 N, 150 N drive's budget
            folded_at = k
            assert before < drive.thermal_capacity <= heat * (1 + 1e-9)
    assert peak == pytest.approx(600.0, rel=1e-9)
    assert folded_at is not None
    assert ph.force_limit("x") == pytest.approx(150.0)
    assert abs(ph.motor_force("x")) <= 150.0 * (1 + 1e-9)


def test_a_peak_rating_at_or_below_the_continuous_one_never_folds_back():
    limit = ThermalLimit(ServoDrive("test", 300.0, 300.0, 1.0, 100.0))
    for _ in range(10_000):
        limit.update(300.0, 1e-3)
    assert not limit.folded and limit.limit == 300.0 and limit.use == 0.0
    ph = GantryPhysics(SERVO_SCENE)
    ph.scale_rig_parameter("x.peak_force", 0.2)  # 200 N, below the continuous 300 N
    ph.reset()
    ph.set_drive("x", 10.0)
    ph.step(1500)
    assert not ph.folded_back()[0] and ph.force_limit("x") == pytest.approx(200.0)
    assert ph.take_drive_stats()["x"][4] == 0.0  # no I2t budget to use


def test_a_sweep_of_the_ratings_runs_and_its_rows_follow_them(tmp_path, capsys):
    # The PID on X reaches about 120 N in pick-and-place: within the 1000 N rating, but at
    # 0.08 of it (80 N) its force is at the limit for part of the run. The continuous use is
    # over the case's own continuous rating. Both sweeps' one case has the same seed.
    def sweep(name, parameters):
        spec = tmp_path / f"{name}.toml"
        spec.write_text(
            '[sweep]\nscenario = "pick-and-place"\ncycles = 1\n'
            '[grid]\n"axes.x.controller" = ["pid"]\n' + parameters
        )
        out = tmp_path / name
        assert main(["sweep", str(spec), "--out", str(out), "--no-plots", "--workers", "1"]) == 0
        with open(out / "results.csv", newline="") as f:
            (row,) = list(csv.DictReader(f))
        assert row["status"] == "ok", row["message"]
        return row

    nominal = sweep("nominal", "")
    rated = sweep(
        "rated",
        "[monte_carlo]\nsamples = 1\n[monte_carlo.parameters]\n"
        '"x.peak_force" = { distribution = "choice", values = [0.08], relative = true }\n'
        '"x.continuous_force" = { distribution = "choice", values = [150.0] }\n',
    )
    capsys.readouterr()
    assert (rated["x.peak_force"], rated["x.continuous_force"]) == ("0.08", "150.0")
    assert float(nominal["at_limit_fraction_x"]) == 0.0
    assert 80.0 < float(nominal["peak_force_n_x"]) < 1000.0
    assert float(rated["at_limit_fraction_x"]) > 0.0
    assert float(rated["peak_force_n_x"]) == pytest.approx(80.0, rel=1e-9)
    assert float(rated["continuous_use_x"]) == pytest.approx(
        float(rated["rms_force_n_x"]) / 150.0, rel=1e-12
    )
    assert float(nominal["continuous_use_x"]) == pytest.approx(
        float(nominal["rms_force_n_x"]) / DRIVES["x"].continuous_force_n, rel=1e-12
    )
    assert rated["last_cycle_rms_error_x"] != nominal["last_cycle_rms_error_x"]


def test_the_velocity_loop_is_a_pi_on_the_moving_mass_below_the_first_mode(servo):
    # Closed form: well below its first mode an axis moves as one rigid body, so the loop is
    # (kv + ki / s) / (M s + d) with M the whole moving mass along the drive line (Z: its
    # rotor's reflected inertia too) and d the joints' viscous damping.
    from gantry_sim.identification.linearize import velocity_loop_response

    m = servo.model
    for a in AXES:
        p, i = servo.actuator_indices(a)
        kv, ki = -m.actuator_biasprm[p, 2], -m.actuator_biasprm[i, 1]
        carriage = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{a}_carriage")
        body = m.jnt_bodyid[carriage]
        mass = m.body_subtreemass[body] + m.dof_armature[m.jnt_dofadr[carriage]]
        damping = m.dof_damping[m.jnt_dofadr[carriage]]
        s = 2j * math.pi * 0.5
        want = (kv + ki / s) / (mass * s + damping)
        got = velocity_loop_response(a, [0.5], servo)[0]
        assert abs(got / want - 1) < 0.01, (a, got, want)


def test_the_default_physics_step_resolves_every_velocity_loop(servo):
    """Done when: the loops' crossovers and margins from the MJCF; no per-step gain that only
    implicit integration keeps stable. At each crossover the step advances the loop's phase
    by at most 0.5 rad, the loop's gain over the carriage per step kv h / m_c is at most 0.5
    (explicit integration of kv alone is stable below 2), and each loop keeps a phase margin
    of at least 60 degrees with no sensitivity peak."""
    from gantry_sim.identification.linearize import velocity_loop_margins, velocity_loop_response

    m, h = servo.model, servo.timestep
    before = servo.data.qpos.copy()
    for a in AXES:
        margins = velocity_loop_margins(a, servo)
        # a second computation: the last fall of |L| through 1 on a grid five times denser
        # than the function's, then on a grid 2000 times finer across that fall (steps of
        # 2e-7 relative), and the phase margin and sensitivity peak read there
        f = np.geomspace(1.0, 5000.0, 20001)
        L = velocity_loop_response(a, f, servo)
        k = np.flatnonzero((np.abs(L[:-1]) >= 1) & (np.abs(L[1:]) < 1))[-1]
        fine = np.geomspace(f[k], f[k + 1], 2001)
        Lf = velocity_loop_response(a, fine, servo)
        j = np.flatnonzero((np.abs(Lf[:-1]) >= 1) & (np.abs(Lf[1:]) < 1))[-1]
        assert margins.crossover_hz == pytest.approx(fine[j], rel=1e-6)
        assert margins.phase_margin_deg == pytest.approx(180 + np.angle(Lf[j], deg=True), abs=0.01)
        assert margins.sensitivity_peak_db == pytest.approx(
            np.max(-20 * np.log10(np.abs(1 + L))), abs=0.01
        )
        assert 2 * math.pi * margins.crossover_hz * h <= 0.5, (a, margins)
        assert margins.phase_margin_deg >= 60.0 and margins.sensitivity_peak_db <= 0.1, margins
        p, _ = servo.actuator_indices(a)
        carriage = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{a}_carriage")
        mc = m.body_mass[m.jnt_bodyid[carriage]] + m.dof_armature[m.jnt_dofadr[carriage]]
        assert -m.actuator_biasprm[p, 2] * h / mc <= 0.5 + 1e-9, a
    np.testing.assert_array_equal(servo.data.qpos, before)  # the physics's state untouched


@pytest.mark.parametrize("name", ["x.peak_force", "y.continuous_force"])
@pytest.mark.parametrize("value", [1e150, 1e160, 1e200, 9e-7, 1e-300, 5e-324])
def test_a_rating_whose_square_overflows_or_underflows_is_refused_naming_it(name, value):
    ph = GantryPhysics(SERVO_SCENE)
    before = ph.drive_ratings()
    rule = r"must lie in \[1e-06, 1e\+150\) N"
    with pytest.raises(ValueError, match=rf"rig parameter {name} = .* {rule}"):
        ph.set_rig_parameter(name, [value])
    assert ph.drive_ratings() == before  # nothing changed
    ph.set_rig_parameter(name, [1e149])  # taken, and the drive steps with it
    ph.reset()
    ph.step(20)
    assert all(math.isfinite(ph.motor_force(a)) for a in AXES)


def test_a_drive_at_the_smallest_rating_is_at_its_limit_nearly_always():
    # A peak rating of a micronewton (the smallest taken): any command saturates the drive,
    # so nearly every physics step is at the force limit (a rating of 5e-324 N, accepted
    # before, reported 0.005: the limit's flag compared subnormal numbers).
    from gantry_sim.rig.servo import drive_figures

    ph = GantryPhysics(SERVO_SCENE)
    ph.set_rig_parameter("x.peak_force", [1e-6])
    ph.set_rig_parameter("x.continuous_force", [1e-6])
    ph.reset()
    ph.take_drive_stats()
    ph.set_drive("x", 1.0)
    ph.step(50)
    stats = ph.take_drive_stats()
    fig = drive_figures(stats, ratings=ph.drive_ratings())["x"]
    assert fig["at_limit_fraction"] > 0.95, fig
    assert fig["peak_force_n"] <= 1e-6 * (1 + 1e-9), fig


def test_a_fold_back_is_an_event_of_the_summary_and_comes_after_the_budget(tmp_path, monkeypatch):
    # A plug-in that commands a constant 8 V on X (a velocity demand the axis cannot meet
    # against its end stop): the drive holds its peak force until the I^2 t budget is used
    # up. X's budget is (F_p^2 - F_c^2) t_p = (1000^2 - 300^2) 1 N^2 s, used at most at
    # (F_p^2 - F_c^2) N^2 per second (at the peak force, the most the drive delivers): no
    # fold-back sooner than t_p = 1 s after the force limit is first reached. The summary
    # counts it, the budget's peak use is 1, and the limit is then the continuous rating.
    (tmp_path / "push_plugin.py").write_text(
        "from controllers.base import Internals\n"
        "from gantry_sim.design.kinds import pid_for\n\n\n"
        "class Push:\n"
        "    def __init__(self, plant, limits):\n"
        "        pid = pid_for(plant, limits=limits)\n"
        "        self.dt, self.limits = pid.dt, pid.limits\n"
        "        self.internals = Internals(0.0, 8.0, 8.0, 8.0, 0.0, False, False, 0.0)\n\n"
        "    def reset(self):\n        pass\n\n"
        "    def step(self, measurement, reference):\n        return 8.0\n\n\n"
        "def factory(*, axis, plant, limits, params):\n    return Push(plant, limits)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    path = tmp_path / "push.toml"
    path.write_text(
        '[scenario]\ncycles = 2\n[rig]\ndrive = "servo"\n'
        '[axes.x]\ncontroller = "push_plugin:factory"\n'
    )
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out)]) == 0
    x = json.loads((out / "summary.json").read_text())["drives"]["x"]
    assert x["fold_back_events"] == 1 and x["force_limit_events"] >= 1
    assert x["thermal_peak_use"] == pytest.approx(1.0, abs=0.01)
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    fold = next(e for e in events if e["kind"] == "fold_back")
    limit = next(e for e in events if e["kind"] == "force_limit")
    assert fold["axis"] == "x" and fold["time_s"] >= limit["time_s"] + 1.0 - 1e-9
    # Before the fold-back the drive reached its peak rating; after it (in the second cycle,
    # from 2 s), held at the continuous rating, the heat neither grows nor falls back to the
    # release level: the force stays within the continuous rating.
    assert x["peak_force_n"] == pytest.approx(DRIVES["x"].peak_force_n, rel=1e-9)
    assert fold["time_s"] < 2.0
    cycles = [json.loads(line) for line in (out / "cycles.jsonl").read_text().splitlines()]
    assert cycles[1]["drives"]["x"]["peak_force_n"] <= DRIVES["x"].continuous_force_n * (1 + 1e-9)


def test_each_drive_feeds_its_named_actuators_and_reports_its_units():
    # The ideal-damper drive's input is its one actuator <axis>_drive, whose command gain is a
    # force per volt; the servo drive's feeds <axis>_drive and <axis>_drive_i, whose command
    # gain is the velocity constant Kvc. The other parameters' units are the drives' alike.
    for scene, names, gain_unit in (
        (SCENE, ("{a}_drive",), "N/V"),
        (SERVO_SCENE, ("{a}_drive", "{a}_drive_i"), "(m/s)/V"),
    ):
        ph = GantryPhysics(scene)
        for a in AXES:
            ids = tuple(
                mujoco.mj_name2id(ph.model, mujoco.mjtObj.mjOBJ_ACTUATOR, n.format(a=a))
                for n in names
            )
            assert ph.actuator_indices(a) == ids, (scene, a)
            assert ph.rig_parameter_unit(f"{a}.drive_gain") == gain_unit
            assert ph.rig_parameter_unit(f"{a}.mass") == "kg"
            assert ph.rig_parameter_unit(f"{a}.damping") == "N s/m"
