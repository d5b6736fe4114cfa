"""Robustness sweeps (issue 13): the spec and its errors, the cases' seeds and draws, the rig
parameters of the compiled model, determinism across workers and backends, resume after an
interrupt, faults isolated (a case that raises, a worker killed), the directory's rules, an
unreachable scheduler, the worst cases recorded."""

from __future__ import annotations

import contextlib
import csv
import io
import itertools
import json
import math
import os
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import kstest, truncnorm

from gantry_sim.cli import main
from gantry_sim.sweep.results import COUNTS, DRIVE_FIGURES, FIGURES, read_results
from gantry_sim.sweep.spec import PARAMETERS, SweepError, load_sweep

ROOT = Path(__file__).resolve().parents[2]
PLUGINS = ROOT / "tests" / "data" / "plugins"

SMALL = """
[sweep]
scenario = "pick-and-place"
cycles = 1
seed = 7
[grid]
"axes.x.controller" = ["nmss", "pid"]
[monte_carlo]
samples = 2
[monte_carlo.parameters]
"x.drive_gain" = { distribution = "uniform", low = 0.8, high = 1.2, relative = true }
"y.mass" = { distribution = "normal", mean = 1, std = 0.1, low = 0.8, high = 1.2, relative = true }
"noise.std" = { distribution = "choice", values = [5e-6, 10e-6] }
"""


def _spec(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def _sweep(capsys, spec: Path, out: Path, *args: str) -> tuple[int, str, str]:
    code = main(["sweep", str(spec), "--out", str(out), "--no-plots", *args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _rows(out: Path) -> list[dict]:
    with open(out / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


def _without_wall_times(out: Path) -> list[list[str]]:
    with open(out / "results.csv", newline="") as f:
        lines = list(csv.reader(f))
    wall = lines[0].index("wall_time_s")
    return [line[:wall] + line[wall + 1 :] for line in lines]


# --- The spec --------------------------------------------------------------------------------


def test_a_spec_is_read_into_its_cases(tmp_path):
    spec = load_sweep(_spec(tmp_path, SMALL))
    assert spec.n_points == 2 and spec.samples == 2 and spec.n_cases == 4
    assert spec.grid_keys == ("axes.x.controller",)
    assert spec.parameter_names == ("x.drive_gain", "y.mass", "noise.std")
    assert [spec.case(i).values["axes.x.controller"] for i in range(4)] == [
        "nmss",
        "nmss",
        "pid",
        "pid",
    ]
    assert spec.point_scenario(1).controllers["x"] == "pid"


def test_each_case_draws_from_its_own_spawned_seed(tmp_path):
    spec = load_sweep(_spec(tmp_path, SMALL))
    children = np.random.SeedSequence(7).spawn(spec.n_cases)
    for i, child in enumerate(children):
        rng = np.random.default_rng(child)
        case = spec.case(i)
        assert case.run_seed == int(rng.integers(2**62))
        assert case.draws["x.drive_gain"] == rng.uniform(0.8, 1.2)
        # The normal of mean 1 and std 0.1 truncated to [0.8, 1.2], drawn by its inverse CDF
        # from one uniform number: scipy's truncated normal's quantile of that number.
        quantile = truncnorm.ppf(rng.random(), -2.0, 2.0, loc=1.0, scale=0.1)
        assert case.draws["y.mass"] == pytest.approx(quantile, rel=1e-12)
        assert case.draws["noise.std"] == [5e-6, 10e-6][int(rng.integers(2))]
    # The same case, asked again or in another order, is the same.
    assert spec.case(3) == spec.case(3)
    assert len({spec.case(i).run_seed for i in range(4)}) == 4


@pytest.mark.parametrize(("low", "high"), [(0.8, 1.2), (0.95, None), (None, 1.02)])
def test_a_truncated_normal_draws_scipys_truncated_normal(low, high):
    from gantry_sim.sweep.spec import Distribution

    dist = Distribution("normal", low=low, high=high, mean=1.0, std=0.1)
    rng = np.random.default_rng(12)
    draws = np.array([dist.draw(rng) for _ in range(4000)])
    a = -np.inf if low is None else (low - 1.0) / 0.1
    b = np.inf if high is None else (high - 1.0) / 0.1
    # Inside the bounds and never on them (a clipped normal puts 2 % of its draws there).
    assert draws.min() > (-np.inf if low is None else low)
    assert draws.max() < (np.inf if high is None else high)
    # Kolmogorov-Smirnov against scipy's truncated normal; the seed is fixed, so this is one
    # deterministic check (here p = 0.29; the same draws from a normal clipped to the bounds
    # give p below 0.005).
    assert kstest(draws, truncnorm(a, b, loc=1.0, scale=0.1).cdf).pvalue > 0.01


def test_a_wildcard_grid_key_sets_every_axis_in_step(tmp_path):
    spec = load_sweep(
        _spec(
            tmp_path,
            """
            [sweep]
            scenario = "pick-and-place"
            [grid]
            "axes.*.controller" = ["minimal", "pid"]
            """,
        )
    )
    assert spec.n_cases == 2
    assert spec.point_scenario(1).controllers == {"x": "pid", "y": "pid", "z": "pid"}
    assert spec.case(0).values == {"axes.*.controller": "minimal"}


@pytest.mark.parametrize("path", sorted((ROOT / "examples" / "sweeps").glob("*.toml")))
def test_the_example_sweeps_are_valid(path):
    spec = load_sweep(path)
    # each sweeps something: random rigs, or a grid of more than one point
    assert spec.n_cases >= 2 and (spec.parameters or spec.samples == 1)


BAD = [
    # (text to replace, replacement, what the message names)
    ('"axes.x.controller"', '"axes.x.controllr"', 'grid."axes.x.controllr"'),
    ('"axes.x.controller"', '"axes.w.controller"', "unknown key axes.w"),
    ('= ["nmss", "pid"]', '= ["nmss", "lqg"]', 'grid."axes.x.controller"[1]'),
    ('= ["nmss", "pid"]', "= []", "must hold at least one value"),
    ('= ["nmss", "pid"]', '= "nmss"', "must be a list of the values to sweep"),
    ('"x.drive_gain"', '"x.drive_gian"', 'unknown parameter monte_carlo.parameters."x.drive_gian"'),
    ("low = 0.8, high = 1.2, relative", "low = 1.2, high = 0.8, relative", "bounds in order"),
    ("samples = 2", "samples = 0", "monte_carlo.samples must be positive"),
    ("samples = 2", "samples = 2.0", "monte_carlo.samples must be a whole number"),
    ("cycles = 1", 'cycles = "1"', "sweep.cycles must be a whole number"),
    ("seed = 7", "seed = 7\nworkers = 2", "unknown key sweep.workers"),
    ('"pick-and-place"', '"no-such-scenario"', "no such scenario file or built-in scenario"),
    (
        '"y.mass" = { distribution = "normal", mean = 1, std = 0.1, low = 0.8, high = 1.2, '
        "relative = true }",
        '"y.mass" = { distribution = "normal", mean = 1.0, std = 0.1 }',
        "must have relative = true",
    ),
    (
        "low = 0.8, high = 1.2, relative = true",
        "low = -0.2, high = 1.2, relative = true",
        'monte_carlo.parameters."x.drive_gain".low must be > 0',
    ),
    (
        '"noise.std" = { distribution = "choice", values = [5e-6, 10e-6] }',
        '"payload.mass_kg" = { distribution = "uniform", low = 0.5, high = 2.0, relative = true }',
        "the nominal payload.mass_kg is 0",
    ),
    ('"axes.x.controller" = ["nmss", "pid"]', '"scenario.seed" = [1, 2]', "cannot be swept"),
    ('[grid]\n"axes.x.controller" = ["nmss", "pid"]', "[grid]", "an empty grid"),
    ('"axes.x.controller"', '"noise.std.*"', "uses *, which stands for every key of a table"),
    # A spec key is named as such (not as gantry-sim run's --cycles).
    ("cycles = 1", "cycles = 100000000000", "sweep.cycles must be at most 500000"),
    (
        '"axes.x.controller" = ["nmss", "pid"]',
        '"switch.0.at_s" = [0.5]',
        "the scenario has no [[switch]] entry 0",
    ),
    # Draws that underflow to 0 and overflow to inf as floats: every case would fail.
    (
        '"noise.std" = { distribution = "choice", values = [5e-6, 10e-6] }',
        '"x.mass" = { distribution = "lognormal", median = 1.0, sigma = 1000, relative = true }',
        'monte_carlo.parameters."x.mass": a lognormal distribution of median 1.0 and sigma '
        "1000.0 draws from 0 to inf",
    ),
    # X's drive gain on the servo drives is its velocity constant Kvc, (m/s)/V: a factor of
    # 1e-323 times it is 0 as a float; one of 1e305 is finite, but not the actuators' gains.
    (
        "low = 0.8, high = 1.2, relative = true",
        "low = 1e-323, high = 1.2, relative = true",
        "which times the nominal 0.081024 (m/s)/V at grid point 0 (axes.x.controller = "
        '"nmss") is 0; every x.drive_gain must be a finite number > 0',
    ),
    (
        "low = 0.8, high = 1.2, relative = true",
        "low = 0.8, high = 1e305, relative = true",
        'monte_carlo.parameters."x.drive_gain": its factors reach 1e+305 (the distribution\'s '
        'extreme draws) at grid point 0 (axes.x.controller = "nmss"), which the compiled '
        "model cannot take: rig parameter x.drive_gain = 8.1024e+303 (m/s)/V would make the x "
        "servo drive's proportional part's gain kv Kvc 1.62048e+308 N/V and velocity bias "
        "-kv -20000 N s/m, its integral part's gain ki Kvc inf N/V",
    ),
    # A belt slower than the task can pick from: every case's row would be an error.
    (
        '"noise.std" = { distribution = "choice", values = [5e-6, 10e-6] }',
        '"belt.speed" = { distribution = "uniform", low = 0.1, high = 0.2, relative = true }',
        'monte_carlo.parameters."belt.speed" draws down to 0.1 (a factor) (0.00575 m/s): too '
        "slow for the task; the belt must run faster than 0.046 m/s",
    ),
    (
        '"noise.std" = { distribution = "choice", values = [5e-6, 10e-6] }',
        '"belt.speed" = { distribution = "uniform", low = 0.046, high = 0.06 }',
        "draws down to 0.046 m/s: too slow for the task; the belt must run faster than 0.046",
    ),
    (
        '"axes.x.controller" = ["nmss", "pid"]',
        '"axes.x.controller" = ["nmss", "pid"]\n"axes.*.controller" = ["minimal"]',
        'grid."axes.x.controller" and grid."axes.*.controller" both set the scenario\'s '
        "axes.x.controller",
    ),
    (
        '"axes.x.controller" = ["nmss", "pid"]',
        '"noise.std" = [1e-6, 2e-6]\nnoise = [{ std = 3e-6 }]',
        'grid."noise.std" and grid.noise both set the scenario\'s noise.std',
    ),
    (
        '"axes.x.controller" = ["nmss", "pid"]',
        '"scenario.cycles" = [2, 3]',
        'grid."scenario.cycles" sets the run\'s length, which sweep.cycles = 1 sets',
    ),
]


@pytest.mark.parametrize("old,new,needle", BAD, ids=[b[2][:40] for b in BAD])
def test_a_bad_spec_is_refused_before_any_case_runs_naming_the_file_and_key(
    tmp_path, capsys, old, new, needle
):
    assert old in SMALL, old
    path = _spec(tmp_path, SMALL.replace(old, new))
    out = tmp_path / "out"
    code, stdout, err = _sweep(capsys, path, out)
    assert code == 2
    assert err.startswith(f"gantry-sim sweep: {path}: "), err
    assert needle in err, err
    assert "Traceback" not in err and stdout == ""
    assert not out.exists()  # nothing ran, nothing was written
    with pytest.raises(SweepError):
        load_sweep(path)


IDEAL_DAMPER_SWEEP = """
[sweep]
scenario = "ideal.toml"
cycles = 1
[monte_carlo]
samples = 2
[monte_carlo.parameters]
"y.mass" = { distribution = "uniform", low = 0.9, high = 1.1, relative = true }
"""


@pytest.mark.parametrize(
    "parameter",
    [
        '"x.velocity_kv" = { distribution = "uniform", low = 0.8, high = 1.2, relative = true }',
        '"y.velocity_ki" = { distribution = "uniform", low = 0.0, high = 1.2, relative = true }',
        '"z.peak_force" = { distribution = "choice", values = [800.0] }',
        '"x.continuous_force" = { distribution = "uniform", low = 0.5, high = 1, relative = true }',
    ],
)
def test_a_servo_drive_parameter_on_the_ideal_damper_drives_is_refused(tmp_path, capsys, parameter):
    (tmp_path / "ideal.toml").write_text('[rig]\ndrive = "ideal-damper"\n')
    path = _spec(tmp_path, IDEAL_DAMPER_SWEEP + parameter + "\n")
    name = parameter.split('"')[1]
    out = tmp_path / "out"
    code, stdout, err = _sweep(capsys, path, out)
    assert code == 2 and stdout == "" and not out.exists()
    assert err.startswith(f"gantry-sim sweep: {path}: "), err
    assert (
        f'monte_carlo.parameters."{name}" exists only on the servo drives ([rig] drive = '
        '"servo"), and scenario ideal has [rig] drive = "ideal-damper": leave it out, or sweep '
        "a scenario on the servo drives"
    ) in err, err
    with pytest.raises(SweepError, match="exists only on the servo drives"):
        load_sweep(path)


def test_a_servo_drive_parameter_is_refused_at_a_grid_point_on_the_ideal_damper_drives(tmp_path):
    text = SMALL.replace(
        '"axes.x.controller" = ["nmss", "pid"]', '"rig.drive" = ["servo", "ideal-damper"]'
    ).replace(
        '"noise.std" =',
        '"x.peak_force" = { distribution = "choice", values = [500.0] }\n"noise.std" =',
    )
    with pytest.raises(
        SweepError,
        match=r'x.peak_force" exists only on the servo drives.*at grid point 1 '
        r'\(rig.drive = "ideal-damper"\)',
    ):
        load_sweep(_spec(tmp_path, text))
    # and on the servo drives it is a parameter as the others
    spec = load_sweep(_spec(tmp_path, text.replace(', "ideal-damper"]', "]")))
    assert spec.parameter_names == ("x.drive_gain", "y.mass", "x.peak_force", "noise.std")


def test_the_drive_gain_is_checked_in_the_unit_of_the_scenarios_drives(tmp_path):
    # On the ideal-damper drives x.drive_gain is the actuator's force per volt kf (N/V) of
    # models/gantry.xml, not the servo's Kvc: the nominal the products are checked with.
    text = SMALL.replace(
        '"axes.x.controller" = ["nmss", "pid"]',
        '"axes.x.controller" = ["nmss", "pid"]\n"rig.drive" = ["ideal-damper"]',
    ).replace("low = 0.8, high = 1.2, relative = true", "low = 0.8, high = 1e305, relative = true")
    with pytest.raises(SweepError, match=r"which times the nominal 25180.4 N/V at grid point 0 "):
        load_sweep(_spec(tmp_path, text))


def test_the_servo_loop_gains_are_checked_on_the_model_together(tmp_path):
    # Kvc and kv each 1e200: each alone leaves the actuators' gains finite, together kv Kvc
    # overflows.
    text = SMALL.replace(
        '"noise.std" = { distribution = "choice", values = [5e-6, 10e-6] }',
        '"x.velocity_kv" = { distribution = "uniform", low = 0.8, high = 1e200, relative = true }',
    ).replace(
        'low = 0.8, high = 1.2, relative = true }\n"y',
        'low = 0.8, high = 1e200, relative = true }\n"y',
    )
    with pytest.raises(SweepError) as info:
        load_sweep(_spec(tmp_path, text))
    assert (
        'the extreme draws monte_carlo.parameters."x.drive_gain" = 1e+200 (a factor), '
        'monte_carlo.parameters."x.velocity_kv" = 1e+200 (a factor) together at grid point 0'
    ) in str(info.value)
    assert "proportional part's gain kv Kvc inf N/V" in str(info.value)


def test_a_belt_just_faster_than_the_task_needs_is_accepted(tmp_path):
    from gantry_sim.sweep.spec import slowest_belt

    spec = load_sweep(
        _spec(
            tmp_path,
            """
            [sweep]
            scenario = "pick-and-place"
            [monte_carlo]
            samples = 1
            [monte_carlo.parameters]
            "belt.speed" = { distribution = "uniform", low = 0.0461, high = 0.1 }
            """,
        )
    )
    # (pick_x - where parts arrive) / pick_time, as gantry_sim.rig.task.TaskRunner has it.
    assert slowest_belt(spec.point_scenario(0)) == pytest.approx((0.02875 + 0.01725) / 1.0)


def test_the_scenario_of_a_sweep_without_a_grid_is_named_as_given(tmp_path, capsys):
    (tmp_path / "sc.toml").write_text(
        textwrap.dedent(
            """
            [axes.x]
            controller = "no_such_module_xyz:factory"
            [axes.y]
            controller = "nmss"
            [axes.z]
            controller = "nmss"
            """
        )
    )
    path = _spec(tmp_path, '[sweep]\nscenario = "sc.toml"\ncycles = 1\n')
    code, _, err = _sweep(capsys, path, tmp_path / "out")
    assert code == 2
    assert f"{path}: the scenario sc as given (the sweep has no [grid]): controller " in err
    assert "grid point" not in err and "()" not in err


def test_a_lognormal_that_stays_finite_and_positive_is_accepted(tmp_path):
    text = SMALL.replace(
        '"noise.std" = { distribution = "choice", values = [5e-6, 10e-6] }',
        '"x.friction" = { distribution = "lognormal", median = 1.0, sigma = 50, relative = true }',
    )
    spec = load_sweep(_spec(tmp_path, text))
    lo, hi = dict(spec.parameters)["x.friction"].extremes()
    assert 0 < lo < 1e-100 and 1e100 < hi < np.inf
    # and the bound: exp(6 sigma) overflows for sigma above about 118
    text = text.replace("sigma = 50", "sigma = 120")
    with pytest.raises(SweepError, match=r"x.friction.*draws from \S+ to inf.*a smaller sigma"):
        load_sweep(_spec(tmp_path, text))


def test_the_perturbable_parameters_are_those_the_guide_documents():
    readme = (ROOT / "docs" / "guides" / "sweeps.md").read_text()
    for name in PARAMETERS:
        axis, _, what = name.partition(".")
        documented = f"`x.{what}`" if axis in ("x", "y", "z") else f"`{name}`"
        assert documented in readme, name


# --- The rig's parameters on the compiled model -------------------------------------------


def test_rig_parameters_are_set_by_name_and_restored_bit_for_bit():
    from gantry_sim.rig.physics import GantryPhysics
    from gantry_sim.rig.servo import DRIVES

    ph = GantryPhysics()  # the servo drives: every rig parameter
    m = ph.model
    arrays = (
        "body_mass",
        "body_inertia",
        "jnt_stiffness",
        "dof_damping",
        "actuator_gainprm",
        "actuator_biasprm",
        "tendon_actfrcrange",
    )
    before = {k: getattr(m, k).copy() for k in arrays}
    # The servo's drive gain is its velocity constant Kvc: the proportional gain kv Kvc
    # (1620.48 N/V) over kv (20000 N s/m), in (m/s)/V (models/gantry-servo.xml).
    assert ph.rig_parameter("x.drive_gain").tolist() == [1620.48 / 20000.0]
    assert ph.rig_parameter_unit("x.drive_gain") == "(m/s)/V"
    assert ph.rig_parameter("x.velocity_kv").tolist() == [20000.0]
    assert ph.rig_parameter("x.velocity_ki").tolist() == [2.98949e06]
    assert ph.rig_parameter("x.peak_force").tolist() == [1000.0]
    assert ph.rig_parameter("x.continuous_force").tolist() == [300.0]
    assert len(ph.rig_parameter("x.mass")) == 4 and len(ph.rig_parameter("x.stiffness")) == 3
    assert ph.rig_parameters == ph.RIG_PARAMETERS and len(ph.RIG_PARAMETERS) == 24
    ph.set_payload(0.05)
    for name in ph.rig_parameters:
        ph.scale_rig_parameter(name, 1.3)
        np.testing.assert_allclose(ph.rig_parameter(name), 1.3 * ph.nominal_rig_parameter(name))
    for a in "xyz":
        assert ph.force_limit(a) == pytest.approx(1.3 * DRIVES[a].peak_force_n)
    # The gripper's payload rides on its scaled mass.
    gripper = ph.rig_parameter("z.mass")[0]
    assert m.body_mass[ph._gripper_body] == pytest.approx(gripper + 0.05)
    ph.restore_rig_parameters()
    ph.set_payload(0.0)
    for k in arrays:
        np.testing.assert_array_equal(getattr(m, k), before[k], err_msg=k)
    for (a, *_, thermal), w, w0 in zip(ph._servo, ph._windup, GantryPhysics()._windup, strict=True):
        assert thermal.drive == DRIVES[a] and thermal.capacity == DRIVES[a].thermal_capacity
        assert w == w0  # the anti-windup's gains too
    for name in ph.rig_parameters:
        np.testing.assert_array_equal(ph.rig_parameter(name), ph.nominal_rig_parameter(name))
    with pytest.raises(ValueError, match="must be finite and > 0"):
        ph.set_rig_parameter("y.mass", 0.0)
    with pytest.raises(ValueError, match="must be finite and > 0"):
        ph.set_rig_parameter("x.peak_force", -1.0)
    with pytest.raises(ValueError, match="unknown"):
        ph.rig_parameter("w.mass")


def test_the_ideal_damper_drives_have_the_rig_parameters_but_the_servos_own():
    from gantry_sim.rig.physics import SCENE, GantryPhysics

    ph = GantryPhysics(SCENE)
    assert set(ph.rig_parameters) == set(ph.RIG_PARAMETERS) - ph.SERVO_RIG_PARAMETERS
    # its drive gain: the actuator's force per volt kf (models/gantry.xml)
    assert ph.rig_parameter("x.drive_gain").tolist() == [25180.4]
    assert ph.rig_parameter_unit("x.drive_gain") == "N/V"
    for name in sorted(ph.SERVO_RIG_PARAMETERS):
        with pytest.raises(ValueError, match="exists only on the servo drives"):
            ph.scale_rig_parameter(name, 1.1)


def test_a_case_without_draws_is_the_run_gantry_sim_run_makes(tmp_path):
    """The worker builds the environment as runs.gantry does: the same figures, bit for bit."""
    from gantry_sim.config.scenario import load_scenario
    from gantry_sim.runs.gantry import gantry_summary, plan_gantry, run_plan
    from gantry_sim.sweep.worker import CaseRunner

    spec = load_sweep(
        _spec(
            tmp_path,
            """
            [sweep]
            scenario = "disturbance-rejection"
            cycles = 2
            seed = 1
            """,
        )
    )
    runner = CaseRunner(spec)
    row, timings = runner.run(0)
    assert row["status"] == "ok", row["message"]
    plan = plan_gantry(load_scenario("disturbance-rejection"), cycles=2, seed=spec.case(0).run_seed)
    summary = gantry_summary(plan, run_plan(plan), wall_s=0.0)
    for a in ("x", "y", "z"):
        fig = summary["axes"][a]
        assert row[f"last_cycle_rms_error_{a}"] == fig["rms_error_by_cycle"][-1]
        assert row[f"max_abs_error_{a}"] == fig["max_abs_error"]
        assert row[f"max_abs_command_{a}"] == fig["max_abs_command"]
        assert row[f"saturated_fraction_{a}"] == fig["saturated_fraction"]
    assert row["parts_placed"] == summary["task"]["parts_placed"]
    # Run again in the same worker, after another case: the same row.
    runner.run(0)
    again, _ = runner.run(0)
    assert {k: v for k, v in again.items() if k != "wall_time_s"} == {
        k: v for k, v in row.items() if k != "wall_time_s"
    }
    assert timings["loop_s"] > 0 and timings["wall_s"] >= timings["loop_s"]


def test_perturbations_change_the_rig_and_not_the_controllers(tmp_path):
    from gantry_sim.sweep.worker import CaseRunner

    spec = load_sweep(
        _spec(
            tmp_path,
            """
            [sweep]
            scenario = "pick-and-place"
            cycles = 1
            [monte_carlo]
            samples = 2
            [monte_carlo.parameters]
            "x.mass" = { distribution = "choice", values = [0.8, 1.25], relative = true }
            "x.friction" = { distribution = "choice", values = [0.5, 1.5], relative = true }
            "belt.speed" = { distribution = "choice", values = [0.9, 1.1], relative = true }
            """,
        )
    )
    runner = CaseRunner(spec)
    ph = runner.physics
    nominal = ph.nominal_rig_parameter("x.mass")
    for i in range(2):
        case = spec.case(i)
        prepared = runner.prepare(i)
        np.testing.assert_allclose(ph.rig_parameter("x.mass"), nominal * case.draws["x.mass"])
        sc = prepared.plan.scenario
        base = spec.point_scenario(0)
        assert sc.rig["x"].coulomb_n == base.rig["x"].coulomb_n * case.draws["x.friction"]
        assert sc.belt.speed(1.0) == pytest.approx(base.belt.speed_m_s * case.draws["belt.speed"])
        assert sc.task == base.task  # the task plans for the nominal belt
        # The controllers are the nominal design, reused.
        assert prepared.env.controllers["x"] is runner.prepare(0).env.controllers["x"]
    ph.restore_rig_parameters()
    np.testing.assert_array_equal(ph.rig_parameter("x.mass"), nominal)


# --- Running sweeps ---------------------------------------------------------------------------


def test_a_sweep_writes_its_rows_and_statistics(tmp_path, capsys):
    path = _spec(tmp_path, SMALL)
    out = tmp_path / "out"
    code, stdout, err = _sweep(capsys, path, out, "--workers", "2")
    assert code == 0, err
    assert "4 cases: ok 4" in stdout
    header, rows = read_results(out / "results.csv")
    assert header == [
        "case",
        "status",
        "axes.x.controller",
        "x.drive_gain",
        "y.mass",
        "noise.std",
        *FIGURES,
        *COUNTS,
        *DRIVE_FIGURES,  # the servo drives' motor forces (the default drives)
        "kind_x",
        "kind_y",
        "kind_z",
        "feedforward_x",
        "feedforward_y",
        "feedforward_z",
        "wall_time_s",
        "message",
    ]
    assert [int(r["case"]) for r in rows] == [0, 1, 2, 3]  # in case order once complete
    # What drove each axis: the grid's kind on x, the scenario's on y and z, as run.
    assert [r["kind_x"] for r in rows] == [r["axes.x.controller"] for r in rows]
    assert {(r["kind_y"], r["kind_z"]) for r in rows} == {("nmss", "nmss")}
    assert {r["feedforward_y"] for r in rows} == {"none"}  # the NMSS's default
    assert all(r["status"] == "ok" and r["message"] == "" for r in rows)
    assert all(float(r["last_cycle_rms_error_x"]) > 0 for r in rows)
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["cases"] == 4 and summary["complete"] and summary["status"]["ok"] == 4
    assert summary["spec"]["sweep"]["scenario"] == "pick-and-place"
    p0, p1 = summary["points"]
    assert p0["values"] == {"axes.x.controller": "nmss"} and p1["done"] == 2
    rms = [float(r["last_cycle_rms_error_x"]) for r in rows[:2]]
    assert p0["figures"]["last_cycle_rms_error_x"]["median"] == pytest.approx(np.median(rms))
    assert p0["figures"]["last_cycle_rms_error_x"]["max"] == max(rms)
    assert p0["figures"]["last_cycle_rms_error_x"]["p90"] == pytest.approx(np.percentile(rms, 90))
    # The motor force's statistics too (a servo sweep's figures).
    peaks = [float(r["peak_force_n_y"]) for r in rows[:2]]
    assert p0["figures"]["peak_force_n_y"]["max"] == max(peaks)
    assert p0["figures"]["peak_force_n_y"]["median"] == pytest.approx(np.median(peaks))
    # One cycle: its part arrived and was picked, and is still in the gripper at the end, in
    # every case; so every case of both points placed every part there was to place.
    assert [[int(r[k]) for k in COUNTS] for r in rows] == [[1, 1, 0, 0]] * 4
    assert [p["placed_every_part"] for p in summary["points"]] == [1.0, 1.0]
    status = json.loads((out / "status.json").read_text())
    assert status["state"] == "complete" and status["kind"] == "sweep"
    # A finished directory is never started afresh; --resume has nothing left to run.
    code, _, err = _sweep(capsys, path, out)
    assert code == 2 and "holds a sweep" in err and "--resume" in err
    code, stdout, err = _sweep(capsys, path, out, "--resume")
    assert code == 0 and "(0 run now" in stdout
    # --resume with another spec is refused, naming where they differ.
    other = _spec(tmp_path, SMALL.replace("seed = 7", "seed = 8"), "other.toml")
    code, _, err = _sweep(capsys, other, out, "--resume")
    assert code == 2 and "differ at spec.sweep.seed" in err


def test_a_directory_of_another_command_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "pick-and-place", "--cycles", "1", "--out", str(out)]) == 0
    capsys.readouterr()
    code, _, err = _sweep(capsys, _spec(tmp_path, SMALL), out)
    assert code == 2 and "holds the output of another gantry-sim command" in err
    assert (out / "summary.json").exists()


def test_a_case_that_raises_gets_its_row_and_the_sweep_goes_on(tmp_path, capsys, monkeypatch):
    monkeypatch.syspath_prepend(str(PLUGINS))
    (tmp_path / "step_fault.py").write_text(
        textwrap.dedent(
            """
            from gantry_sim.design.kinds import pid_for

            class Faulty:
                def __init__(self, plant, limits):
                    self._pid = pid_for(plant, limits=limits)
                    self.dt, self.limits, self.k = self._pid.dt, self._pid.limits, 0
                def reset(self):
                    self.k = 0
                    self._pid.reset()
                def step(self, measurement, reference):
                    self.k += 1
                    if self.k == 50:
                        raise RuntimeError("the plug-in gave up")
                    return self._pid.step(measurement, reference)
                @property
                def internals(self):
                    return self._pid.internals

            def factory(*, axis, plant, limits, params):
                return Faulty(plant, limits)
            """
        )
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    path = _spec(
        tmp_path,
        SMALL.replace('["nmss", "pid"]', '["duck_plugins:raises", "nmss", "step_fault:factory"]'),
    )
    out = tmp_path / "out"
    code, _, err = _sweep(capsys, path, out, "--workers", "2")
    assert code == 0, err
    rows = _rows(out)
    assert [r["status"] for r in rows] == ["error", "error", "ok", "ok", "error", "error"]
    assert "the factory raised ValueError: no design for x" in rows[0]["message"]
    assert (
        "at t = 0.49 s: plug-in controller 'step_fault:factory' on axis x: step() raised "
        "RuntimeError: the plug-in gave up" in rows[4]["message"]
    )
    assert rows[0]["last_cycle_rms_error_x"] == "" and rows[2]["last_cycle_rms_error_x"] != ""
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["status"] == {"ok": 2, "error": 4, "diverged": 0, "failed": 0}
    assert summary["points"][0]["figures"]["last_cycle_rms_error_x"] is None


def test_a_worker_that_dies_is_replaced_and_its_case_retried_once_then_failed(
    tmp_path, capsys, monkeypatch
):
    (tmp_path / "killer.py").write_text(
        "import os\n\n\ndef factory(*, axis, plant, limits, params):\n    os._exit(3)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    path = _spec(
        tmp_path,
        SMALL.replace('["nmss", "pid"]', '["nmss", "killer:factory", "pid"]').replace(
            "samples = 2", "samples = 1"
        ),
    )
    out = tmp_path / "out"
    code, _, err = _sweep(capsys, path, out, "--workers", "2")
    assert code == 0, err
    rows = _rows(out)
    assert [r["status"] for r in rows] == ["ok", "failed", "ok"]
    assert "died (exit code 3), twice" in rows[1]["message"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# The three tests below measure the README's "reported within 10 s" with the real deadline
# (backends.CONNECT_TIMEOUT_S = 6 s, plus the start-up: 6 to 7.6 s measured on the 2-core
# development machine under load), so they are slow tests; the fast ones after them check the
# same paths under a deadline of 1 s with a generous bound.
@pytest.mark.slow
def test_an_unreachable_scheduler_is_reported_within_10_s(tmp_path, capsys):
    pytest.importorskip("distributed")
    out = tmp_path / "out"
    t0 = time.perf_counter()
    code, _, err = _sweep(
        capsys, _spec(tmp_path, SMALL), out, "--scheduler", f"tcp://127.0.0.1:{_free_port()}"
    )
    assert time.perf_counter() - t0 < 10
    assert code == 1 and "cannot reach the Dask scheduler" in err
    assert not out.exists()  # nothing ran: the directory it made is removed again


@contextlib.contextmanager
def _server(answer: bytes | None):
    """A TCP server on 127.0.0.1 that is not a Dask scheduler: it accepts connections and
    writes ``answer`` (then keeps them open), or never says anything (``None``)."""
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen()
    listener.settimeout(0.2)
    stop = threading.Event()
    held = []

    def serve():
        while not stop.is_set():
            try:
                conn, _ = listener.accept()
            except OSError:
                continue
            held.append(conn)
            if answer is not None:
                with contextlib.suppress(OSError):
                    conn.sendall(answer)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield f"tcp://127.0.0.1:{listener.getsockname()[1]}"
    finally:
        stop.set()
        thread.join(2)
        for c in held:
            c.close()
        listener.close()


@pytest.mark.slow
def test_a_server_that_is_not_a_dask_scheduler_is_reported_within_10_s(tmp_path, capsys):
    """Dask's own handshake waits for ever on a server that never answers (an HTTP server):
    the sweep asks the scheduler's identity under a deadline."""
    pytest.importorskip("distributed")
    out = tmp_path / "out"
    with _server(None) as address:
        t0 = time.perf_counter()
        code, _, err = _sweep(capsys, _spec(tmp_path, SMALL), out, "--scheduler", address)
        took = time.perf_counter() - t0
    assert took < 10, took
    assert code == 1, err
    assert f"cannot reach the Dask scheduler at {address}: something accepts connections " in err
    assert "Traceback" not in err
    assert not out.exists()


@pytest.mark.slow
def test_a_server_that_answers_garbage_is_reported_at_once_without_noise(tmp_path):
    """Bytes that Dask reads as a frame of exabytes (a proxy's answer): a MemoryError in its
    handshake, reported as the scheduler that cannot be reached; no "Exception ignored" from
    a half-made Client when the process ends. An existing --out is left as it was."""
    pytest.importorskip("distributed")
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    spec = _spec(tmp_path, SMALL)
    with _server(b"HTTP/1.0 400 Bad Request\r\n\r\n") as address:
        t0 = time.perf_counter()
        args = ["sweep", str(spec), "--out", str(out), "--no-plots", "--scheduler", address]
        proc = subprocess.run(
            [sys.executable, "-m", "gantry_sim", *args],
            capture_output=True,
            text=True,
            timeout=60,
        )
        took = time.perf_counter() - t0
    assert took < 10, took
    assert proc.returncode == 1, proc.stderr
    assert f"cannot reach the Dask scheduler at {address}: something " in proc.stderr
    assert "Exception ignored" not in proc.stderr and "Traceback" not in proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]  # no lock file left


@pytest.mark.parametrize("server", ["silent", "none", "garbage"])
def test_the_scheduler_deadline_is_kept(tmp_path, capsys, monkeypatch, server):
    """The sweep gives up on a scheduler it cannot reach, a server that never answers and one
    that answers garbage by its deadline (set to 1 s here): the bound, 5 s, is far below what
    Dask alone would wait (its connect timeout, 30 s, or for ever on a silent server)."""
    pytest.importorskip("distributed")
    # The imports, 2 to 3 s the first time, are not timed.
    import distributed.comm
    import distributed.scheduler  # noqa: F401

    from gantry_sim.sweep import backends

    monkeypatch.setattr(backends, "CONNECT_TIMEOUT_S", 1)
    out = tmp_path / "out"
    load_sweep(_spec(tmp_path, SMALL))
    answer = {"silent": None, "garbage": b"HTTP/1.0 400 Bad Request\r\n\r\n"}
    with contextlib.ExitStack() as stack:
        if server == "none":
            address = f"tcp://127.0.0.1:{_free_port()}"
        else:
            address = stack.enter_context(_server(answer[server]))
        t0 = time.perf_counter()
        code, _, err = _sweep(capsys, _spec(tmp_path, SMALL), out, "--scheduler", address)
        took = time.perf_counter() - t0
    assert code == 1 and f"cannot reach the Dask scheduler at {address}" in err, err
    assert took < 5, took
    assert not out.exists()


@pytest.mark.parametrize(
    "address",
    [
        "garbage",
        "tcp://",
        "tcp://host",
        "tcp://:8786",
        "tcp://host:0",
        "tcp://host:99999",
        "host:8786",
        "udp://host:8786",
        "tcp://host:8786/x",
        "local",
        "local:x",
    ],
)
def test_a_malformed_scheduler_address_is_refused_at_once(tmp_path, capsys, address):
    out = tmp_path / "out"
    t0 = time.perf_counter()
    code, _, err = _sweep(capsys, _spec(tmp_path, SMALL), out, "--scheduler", address)
    assert time.perf_counter() - t0 < 2
    assert code == 2, err
    assert "local:N" in err and repr(address) in err, err
    if not address.startswith("local:"):
        assert "tcp://HOST:PORT" in err, err
    assert not out.exists()


def test_scheduler_addresses_are_parsed():
    from gantry_sim.sweep.backends import parse_scheduler

    assert parse_scheduler("local:3") == (None, 3)
    assert parse_scheduler("tcp://10.0.0.2:8786") == ("tcp://10.0.0.2:8786", None)
    assert parse_scheduler("tcp://sched-1.example.org:1") == ("tcp://sched-1.example.org:1", None)
    assert parse_scheduler("tcp://[::1]:8786") == ("tcp://[::1]:8786", None)


def test_a_client_whose_constructor_raised_is_discarded_at_once():
    """Left alone, it lives on to the process's end, then its __del__ blocks for its timeout
    and prints "Exception ignored in Client.__del__ ... TimeoutError"."""
    pytest.importorskip("distributed")
    code = textwrap.dedent(
        """
        import distributed
        from gantry_sim.sweep.backends import _discard_client
        try:
            distributed.Client("garbage", timeout=60, set_as_default=False)
        except ValueError as exc:
            _discard_client(exc)
        print("done")
        """
    )
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout == "done\n", proc.stderr
    assert "Exception ignored" not in proc.stderr and "Traceback" not in proc.stderr
    # Kept, the client would block the process's end for its timeout, 60 s; discarded, the
    # process takes its start-up and imports (3.3 s measured under load): 30 s is headroom.
    assert time.perf_counter() - t0 < 30


def test_a_missing_dask_is_bad_input_naming_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed: ImportError
    out = tmp_path / "out"
    code, _, err = _sweep(capsys, _spec(tmp_path, SMALL), out, "--scheduler", "local:2")
    assert code == 2, err
    assert 'python -m pip install -e ".[cluster]"' in err
    assert not out.exists()


def test_scheduler_and_options_are_checked(tmp_path, capsys):
    path = _spec(tmp_path, SMALL)
    for args, needle in (
        (("--scheduler", "local:0"), "local:N needs N"),
        (("--scheduler", "local:2", "--workers", "2"), "--workers sets the local process pool"),
        (("--record-worst", "2"), "--record-worst needs --worst-by"),
        (("--record-worst", "1", "--worst-by", "rms"), "--worst-by must be a figure"),
        (
            ("--worst-by", "last_cycle_rms_error_x"),
            "--worst-by ranks the cases --record-worst K records",
        ),
        (("--workers", "100000"), "--workers must be at most 4 per core"),
    ):
        code, _, err = _sweep(capsys, path, tmp_path / "out", *args)
        assert code == 2 and needle in err, (args, err)


def test_the_worst_case_by_a_motor_force_figure_is_recorded_and_reproduced(tmp_path, capsys):
    # --worst-by refused the servo drives' columns (peak_force_n_x, ...), which results.csv
    # has on those drives.
    path = _spec(
        tmp_path,
        SMALL.replace('["nmss", "pid"]', '["nmss"]'),
    )
    out = tmp_path / "out"
    code, _, err = _sweep(
        capsys, path, out, "--workers", "1", "--record-worst", "1", "--worst-by", "peak_force_n_y"
    )
    assert code == 0, err
    rows = _rows(out)
    worst = max(rows, key=lambda r: float(r["peak_force_n_y"]))
    (entry,) = json.loads((out / "sweep.json").read_text())["worst"]["cases"]
    assert entry["case"] == int(worst["case"]) and entry["figure"] == "peak_force_n_y"
    assert entry["reproduced"], entry


def test_a_motor_force_figure_on_the_ideal_damper_drives_cannot_rank_the_worst(tmp_path, capsys):
    (tmp_path / "ideal.toml").write_text('[rig]\ndrive = "ideal-damper"\n')
    path = _spec(tmp_path, IDEAL_DAMPER_SWEEP)
    out = tmp_path / "out"
    code, stdout, err = _sweep(
        capsys, path, out, "--record-worst", "1", "--worst-by", "peak_force_n_x"
    )
    assert code == 2 and stdout == "" and not out.exists(), err
    assert "--worst-by peak_force_n_x: a figure of the servo drives" in err, err
    assert len(err.strip().splitlines()) == 1


# --- Determinism, resume, recordings (slow) -----------------------------------------------------


@pytest.mark.slow
def test_the_same_spec_gives_the_same_results_on_1_and_2_workers_and_dask(tmp_path, capsys):
    path = _spec(tmp_path, SMALL)
    runs = [("1", ("--workers", "1")), ("2", ("--workers", "2"))]
    try:
        import distributed  # noqa: F401

        runs.append(("dask", ("--scheduler", "local:2")))
    except ImportError:
        pass
    results = {}
    for name, args in runs:
        code, _, err = _sweep(capsys, path, tmp_path / name, *args)
        assert code == 0, (name, err)
        results[name] = _without_wall_times(tmp_path / name)
    first = results["1"]
    assert len(first) == 1 + 4
    for name, lines in results.items():
        assert lines == first, name
    if "dask" not in results:
        pytest.skip(
            "dask is not installed: the Dask backend was not compared (pip install -e .[cluster])"
        )


@pytest.mark.slow
def test_an_interrupted_sweep_keeps_its_rows_and_resume_runs_the_rest(tmp_path, capsys):
    path = _spec(
        tmp_path, SMALL.replace("samples = 2", "samples = 5").replace("cycles = 1", "cycles = 2")
    )
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gantry_sim",
            "sweep",
            str(path),
            "--out",
            str(out),
            "--workers",
            "1",
            "--no-plots",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        text=True,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        _, rows = read_results(out / "results.csv")
        if len(rows) >= 2:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "interrupted by SIGINT" in err and "--resume" in err
    _, kept = read_results(out / "results.csv")
    assert 2 <= len(kept) < 10
    status = json.loads((out / "status.json").read_text())
    assert status["state"] == "stopped"
    assert not json.loads((out / "sweep.json").read_text())["complete"]
    code, stdout, err = _sweep(capsys, path, out, "--resume", "--workers", "2")
    assert code == 0, err
    assert f"({10 - len(kept)} run now" in stdout
    whole = tmp_path / "whole"
    assert _sweep(capsys, path, whole, "--workers", "2")[0] == 0
    assert _without_wall_times(out) == _without_wall_times(whole)


@pytest.mark.slow
def test_a_sweep_runs_from_a_script_read_from_stdin(tmp_path):
    """The workers do not re-run the parent's __main__ (multiprocessing's default, which a
    script from stdin, a notebook or a script without a __main__ guard breaks)."""
    path = _spec(tmp_path, SMALL.replace("samples = 2", "samples = 1"))
    script = textwrap.dedent(
        f"""
        from gantry_sim.sweep.backends import ProcessPool
        from gantry_sim.sweep.run import SweepDirectory, run_sweep
        from gantry_sim.sweep.spec import load_sweep

        spec = load_sweep({str(path)!r})
        directory = SweepDirectory({str(tmp_path / "out")!r}, command="stdin")
        directory.acquire(spec, resume=False)
        outcome = run_sweep(spec, directory, ProcessPool(spec, 2), plots=False)
        print(outcome.status)
        """
    )
    run = subprocess.run(
        [sys.executable, "-"], input=script, capture_output=True, text=True, timeout=120
    )
    assert run.returncode == 0, run.stderr
    assert "'ok': 2" in run.stdout, run.stdout + run.stderr


@pytest.mark.slow
def test_the_worst_cases_are_recorded_and_reproduce_their_rows(tmp_path, capsys):
    path = _spec(tmp_path, SMALL)
    out = tmp_path / "out"
    code, _, err = _sweep(
        capsys,
        path,
        out,
        "--workers",
        "2",
        "--record-worst",
        "2",
        "--worst-by",
        "last_cycle_rms_error_x",
    )
    assert code == 0, err
    rows = _rows(out)
    worst = sorted(rows, key=lambda r: -float(r["last_cycle_rms_error_x"]))[:2]
    summary = json.loads((out / "sweep.json").read_text())
    entries = summary["worst"]["cases"]
    assert [e["case"] for e in entries] == [int(r["case"]) for r in worst]
    for e in entries:
        assert e["reproduced"], e
        assert e["recording"]["verified"], e
        assert Path(e["recording"]["path"]).is_file()
        run = json.loads((Path(e["directory"]) / "summary.json").read_text())
        assert run["sweep_case"]["case"] == e["case"]


@pytest.mark.slow
def test_a_dask_worker_that_dies_fails_its_case_after_one_retry(tmp_path, capsys, monkeypatch):
    pytest.importorskip("distributed")
    (tmp_path / "killer.py").write_text(
        "import os\n\n\ndef factory(*, axis, plant, limits, params):\n    os._exit(3)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))  # the local cluster's workers take it
    path = _spec(
        tmp_path,
        SMALL.replace('["nmss", "pid"]', '["nmss", "killer:factory"]').replace(
            "samples = 2", "samples = 1"
        ),
    )
    out = tmp_path / "out"
    code, _, err = _sweep(capsys, path, out, "--scheduler", "local:2")
    assert code == 0, err
    rows = _rows(out)
    assert [r["status"] for r in rows] == ["ok", "failed"]
    assert "died, 2 times (Dask KilledWorker" in rows[1]["message"]


@pytest.mark.slow
def test_a_reidentified_design_identifies_each_perturbed_rig(tmp_path):
    from gantry_sim.sweep.worker import CaseRunner

    spec = load_sweep(
        _spec(
            tmp_path,
            """
            [sweep]
            scenario = "pick-and-place"
            cycles = 1
            design = "reidentified"
            [monte_carlo]
            samples = 1
            [monte_carlo.parameters]
            "x.drive_gain" = { distribution = "choice", values = [1.5], relative = true }
            """,
        )
    )
    runner = CaseRunner(spec)
    prepared = runner.prepare(0)
    plant = prepared.env.controllers["x"].design.plant
    from gantry_sim.design.kinds import design_model

    nominal = design_model("x")
    w = np.array([1e-3])
    ratio = abs(plant.frequency_response(w)[0]) / abs(nominal.frequency_response(w)[0])
    assert ratio == pytest.approx(1.5, rel=0.05)  # the identified model sees the drive gain
    from gantry_sim.sweep.worker import simulate

    figures = simulate(prepared.env, prepared.plan.steps)
    assert 0 < figures["last_cycle_rms_error_x"] < 1e-2


# --- what the review found ------------------------------------------------------------------


def test_a_case_on_a_varying_belt_runs_the_controllers_gantry_sim_run_runs(tmp_path):
    # The belt-following NMSS, the default of nmss under a varying belt, in a sweep as in a run.
    from controllers import VariablePeriodNMSS
    from gantry_sim.config.scenario import load_scenario
    from gantry_sim.runs.gantry import build_env, plan_gantry
    from gantry_sim.sweep.worker import CaseRunner

    spec = load_sweep(_spec(tmp_path, '[sweep]\nscenario = "belt-speed-step"\ncycles = 1\n'))
    swept = CaseRunner(spec).prepare(0).env.controllers
    run = build_env(plan_gantry(load_scenario("belt-speed-step"), cycles=1)).controllers
    for a in ("x", "y", "z"):
        assert isinstance(run[a], VariablePeriodNMSS)
        assert type(swept[a]) is type(run[a])


def test_placed_every_part_allows_the_parts_still_on_their_way():
    from gantry_sim.sweep.results import placed_every_part

    def row(arrived, picked, placed, missed):
        return {"status": "ok", **dict(zip(COUNTS, (arrived, picked, placed, missed), strict=True))}

    assert placed_every_part(row(10, 10, 9, 0))  # the last part in the gripper
    assert placed_every_part(row(11, 10, 10, 0))  # one on the belt before its pick
    assert placed_every_part(row(11, 10, 9, 0))
    assert not placed_every_part(row(10, 10, 9, 1))  # one missed
    assert not placed_every_part(row(12, 10, 10, 0))  # two not picked
    assert not placed_every_part(row(10, 10, 8, 0))  # two picked, not placed
    assert not placed_every_part({**row(10, 10, 9, 0), "status": "error"})


def test_a_row_carries_the_figures_and_the_wall_time_it_is_given(tmp_path):
    from gantry_sim.sweep.results import case_row

    spec = load_sweep(_spec(tmp_path, SMALL))
    case = spec.case(1)
    figures = {name: 0.5 for name in (*FIGURES, *COUNTS)}
    figures |= {"peak_force_n_x": 812.5, "continuous_use_z": 0.25, "kind_y": "pid"}
    row = case_row(spec, case, "ok", figures, 1.25, "")
    assert row["case"] == 1 and row["status"] == "ok" and row["message"] == ""
    assert row["wall_time_s"] == 1.25
    assert row["peak_force_n_x"] == 812.5 and row["continuous_use_z"] == 0.25
    assert row["kind_y"] == "pid"
    assert all(row[name] == 0.5 for name in (*FIGURES, *COUNTS))
    assert {k: row[k] for k in case.values} == case.values
    assert {k: row[k] for k in case.draws} == case.draws
    # A case that is not ok has no figures: empty cells, named still.
    failed = case_row(spec, case, "error", {}, 0.5, "boom")
    assert all(failed[name] is None for name in (*FIGURES, *COUNTS))
    assert failed["wall_time_s"] == 0.5 and failed["message"] == "boom"


@pytest.mark.parametrize("bad", ["inf", "-inf", "nan", " 1.5", "1.5 ", "1_000.0"])
def test_a_figure_must_be_a_plain_finite_number_to_be_resumed(tmp_path, bad):
    # check_results: "figures that are not numbers (an ok case's)": finite, written as repr
    # writes them (no spaces, no digit separators, which float() would read).
    from gantry_sim.sweep.results import case_row, cell, check_results, columns

    spec = load_sweep(_spec(tmp_path, SMALL))
    header = columns(spec)
    figures = {name: 1.0 for name in FIGURES} | dict.fromkeys(COUNTS, 3)
    row = case_row(spec, spec.case(0), "ok", figures, 0.75, "")
    path = tmp_path / "results.csv"

    def write(**cells):
        values = [cells.get(c, cell(row.get(c))) for c in header]
        with open(path, "w", newline="") as f:
            csv.writer(f, lineterminator="\n").writerows([header, values])

    write()
    check_results(spec, path)  # the row as written: accepted
    write(last_cycle_rms_error_x="1.5e-06")
    check_results(spec, path)
    write(last_cycle_rms_error_x=bad)
    with pytest.raises(ValueError, match="last_cycle_rms_error_x") as info:
        check_results(spec, path)
    assert repr(bad) in str(info.value) and "is not a finite number" in str(info.value)
    write(wall_time_s=bad)
    with pytest.raises(ValueError, match="wall_time_s"):
        check_results(spec, path)


# --- results.csv read back, checked and written; sweep.json's statistics -------------------


def test_read_results_keeps_every_whole_row_of_a_damaged_file(tmp_path):
    # read_results: a torn last line and rows of the wrong width are dropped, a case seen
    # twice keeps its first row; every other whole row is kept, wherever the bad ones are.
    path = tmp_path / "results.csv"
    path.write_bytes(
        b"case,status,message\n"
        b"0,ok,first\n"
        b"1,ok\n"  # too few cells
        b"2,ok\rstray,two\n"  # cut in two by a stray carriage return: neither part is a row
        b"x,ok,not a case\n"
        b"3,ok,three\n"
        b"0,error,seen twice\n"
        b'4,ok,"across\r\nlines"\n'  # a quoted cell keeps its line break as written
        b"5,ok,five\n"
        b"6,ok,torn \xc3"  # torn in its last cell, inside a two-byte character
    )
    header, rows = read_results(path)
    assert header == ["case", "status", "message"]
    assert rows == [
        {"case": "0", "status": "ok", "message": "first"},
        {"case": "3", "status": "ok", "message": "three"},
        {"case": "4", "status": "ok", "message": "across\r\nlines"},
        {"case": "5", "status": "ok", "message": "five"},
    ]
    assert read_results(tmp_path / "missing.csv") == (None, [])


def test_check_results_accepts_what_a_sweep_writes_and_names_the_first_bad_line(tmp_path):
    # check_results' rules, each against a file written with the csv module: the rows of a
    # case that is not ok (no figures, a wall time of 0), a drive figure left empty, a grid
    # value with a line break in it, a torn last line; and the first bad line named.
    from gantry_sim.sweep.results import case_row, cell, check_results, columns

    text = SMALL.replace(
        '"axes.x.controller" = ["nmss", "pid"]',
        '"scenario.description" = ["across\\r\\nlines", "plain"]',
    )
    spec = load_sweep(_spec(tmp_path, text))
    header = columns(spec)
    figures = {name: 1.0 for name in (*FIGURES, *DRIVE_FIGURES)} | dict.fromkeys(COUNTS, 3)
    ok = case_row(spec, spec.case(0), "ok", figures, 0.75, "")
    error = case_row(spec, spec.case(1), "error", {}, 0.0, "")  # its last cell empty
    torn = case_row(spec, spec.case(2), "ok", figures, 0.5, "")
    path = tmp_path / "results.csv"

    def line(row, **cells):
        out = io.StringIO()
        values = [cells.get(c, cell(row.get(c))) for c in header]
        csv.writer(out, lineterminator="\n").writerow(values)
        return out.getvalue()

    def write(*lines, head=None):
        head = ",".join(header) if head is None else head
        path.write_bytes((head + "\n" + "".join(lines)).encode("utf-8"))

    def refused(needle):
        with pytest.raises(ValueError) as info:
            check_results(spec, path)
        assert needle in str(info.value), str(info.value)
        return str(info.value)

    assert spec.case(0).values == {"scenario.description": "across\r\nlines"}
    write(line(ok), line(error), line(torn)[:20])
    check_results(spec, path)
    write(line(ok, peak_force_n_x=""))  # a drive figure that was not finite
    check_results(spec, path)
    write(line(ok, peak_force_n_x="", continuous_use_z="lots"))
    refused("line 2: continuous_use_z = 'lots' is not a finite number")
    write(line(ok), line(error, status="banana"), line(torn)[:20])
    refused("line 3: status 'banana'")
    write(line(ok), line(error, last_cycle_rms_error_x="1.0"))
    refused("line 3: last_cycle_rms_error_x = '1.0'; a case that is not ok has no figures")
    write(line(ok, wall_time_s="-0.5"))
    refused("wall_time_s = '-0.5' is not a number >= 0")
    # another seed's draw: the message gives the spec's own value for the case
    drawn = spec.case(0).draws["x.drive_gain"]
    write(line(ok, **{"x.drive_gain": repr(drawn * 1.01)}))
    message = refused(f"is not case 0's {repr(drawn)!r}")
    assert message.endswith(" (the row is not of this sweep: another spec or seed)")
    write(head="a,b")
    assert refused("line 1: the header 'a,b'").endswith(f"{','.join(header)!r}")
    write(line(ok).replace(",ok,", ",o\rk,", 1))  # a stray carriage return splits the row
    refused("line 2: ")
    path.write_bytes(b"\xff\xfe" + ",".join(header).encode())
    assert refused("is not UTF-8 text").startswith(str(path))


def test_a_results_file_writes_one_line_per_row_and_reads_them_back(tmp_path):
    # Cells as results.py's docstring gives them: empty for None and non-finite floats,
    # true/false, exact floats (repr), JSON for a table; a row is one line of the csv
    # dialect (quoted where it holds a comma or a quote); the file in case order once done.
    from gantry_sim.sweep.results import ResultsFile

    header = (
        "case",
        "status",
        "last_cycle_rms_error_x",
        "parts_placed",
        "flag",
        "value",
        "message",
    )
    path = tmp_path / "results.csv"
    f = ResultsFile(path, header, resume=True)  # nothing to resume: a new file
    head = b"case,status,last_cycle_rms_error_x,parts_placed,flag,value,message\n"
    assert path.read_bytes() == head and f.rows == [] and f.done == set()
    third = 0.1 + 0.2
    f.append(
        dict(
            case=2,
            status="ok",
            last_cycle_rms_error_x=third,
            parts_placed=3,
            flag=True,
            value={"b": 1, "a": [0.5]},
            message="",
        )
    )
    f.append(
        dict(case=0, status="error", last_cycle_rms_error_x=None, flag=False, message='boom, "x"')
    )
    f.append(
        dict(
            case=1,
            status="diverged",
            last_cycle_rms_error_x=math.nan,
            value=-math.inf,
            parts_placed=0,
            message="x",
        )
    )
    lines = [
        b'2,ok,0.30000000000000004,3,true,"{""a"":[0.5],""b"":1}",\n',
        b'0,error,,,false,,"boom, ""x"""\n',
        b"1,diverged,,0,,,x\n",
    ]
    assert path.read_bytes() == head + b"".join(lines)
    assert f.done == {0, 1, 2}
    fd = f._fd
    with open(path, newline="") as g:
        assert float(next(csv.DictReader(g))["last_cycle_rms_error_x"]) == third  # exactly
    f.finish()
    assert path.read_bytes() == head + lines[1] + lines[2] + lines[0]
    assert [r["case"] for r in f.rows] == ["0", "1", "2"]
    with pytest.raises(OSError):  # finish closed the file it appended to
        os.fstat(fd)
    f.close()  # twice: nothing
    # Resumed: its rows read back and the file rewritten as it was; appends go on.
    again = ResultsFile(path, header, resume=True)
    assert again.done == {0, 1, 2} and again.rows == f.rows
    assert path.read_bytes() == head + lines[1] + lines[2] + lines[0]
    again.append(dict(case=3, status="failed", message="died"))
    again.close()
    assert path.read_bytes().endswith(b"\n3,failed,,,,,died\n")
    # Not resumed: a new file, its header alone.
    fresh = ResultsFile(path, header, resume=False)
    assert path.read_bytes() == head
    os.close(fresh._fd)  # its descriptor gone already: closing it raises nothing
    fresh.close()
    # Resumed before it is complete: its whole rows in the order they were appended (only a
    # complete sweep is put in case order), the torn last line gone.
    path.write_bytes(head + lines[0] + lines[1] + b"1,diverg")
    partial = ResultsFile(path, header, resume=True)
    partial.close()
    assert path.read_bytes() == head + lines[0] + lines[1]
    assert [r["case"] for r in partial.rows] == ["2", "0"]
    # Another sweep's columns are refused, naming both.
    path.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError) as info:
        ResultsFile(path, header, resume=True)
    assert str(info.value) == (
        f"{path} has the columns a, b, not this sweep's case, status, last_cycle_rms_error_x, "
        "parts_placed, flag, value, message"
    )
    assert path.read_text() == "a,b\n1,2\n"  # untouched


def test_the_statistics_of_a_grid_point_are_those_of_its_ok_cases(tmp_path):
    # Per grid point (case i is sample i % samples of point i // samples): its values, the
    # cases done by status, the median, 90th percentile (linear between order statistics,
    # numpy's default: 1 + 0.9 (3 - 1) = 2.8 of 1 and 3) and maximum of each figure over its
    # ok cases with a finite value, and the fraction of its cases done that placed every
    # part; a point without a case done has none.
    from gantry_sim.sweep.results import columns, figure_names, statistics

    spec = load_sweep(_spec(tmp_path, SMALL.replace("samples = 2", "samples = 3")))
    empty = dict.fromkeys(columns(spec), "")

    def row(case, status, **cells):
        return {**empty, "case": str(case), "status": status, **cells}

    counts = dict(zip(COUNTS, ("1", "1", "0", "0"), strict=True))  # placed every part
    rows = [
        row(0, "ok", last_cycle_rms_error_x="1.0", max_abs_error_x="2.5", **counts),
        row(
            1,
            "ok",
            last_cycle_rms_error_x="3.0",
            max_abs_error_x="inf",
            parts_arrived="2",
            parts_picked="2",
            parts_placed="0",
            parts_missed="0",
        ),
        row(2, "error", last_cycle_rms_error_x="100.0", message="boom"),
        row(5, "diverged"),
        {"case": "4", "status": "ok"},  # a row without the figures' cells has none of them
    ]
    p0, p1 = statistics(spec, rows)
    assert p0["point"] == 0 and p1["point"] == 1
    assert p0["values"] == {"axes.x.controller": "nmss"}
    assert p1["values"] == {"axes.x.controller": "pid"}
    assert p0["cases"] == p1["cases"] == 3
    assert p0["done"] == 3 and p1["done"] == 2
    assert p0["status"] == {"ok": 2, "error": 1, "diverged": 0, "failed": 0}
    assert p1["status"] == {"ok": 1, "error": 0, "diverged": 1, "failed": 0}
    assert p0["placed_every_part"] == pytest.approx(1 / 3) and p1["placed_every_part"] == 0.0
    assert list(p0["figures"]) == list(figure_names(spec))
    assert p0["figures"]["last_cycle_rms_error_x"] == {
        "median": 2.0,
        "p90": pytest.approx(2.8),
        "max": 3.0,
    }
    assert p0["figures"]["max_abs_error_x"] == {"median": 2.5, "p90": 2.5, "max": 2.5}
    assert p0["figures"]["parts_arrived"] == {
        "median": 1.5,
        "p90": pytest.approx(1.9),
        "max": 2.0,
    }
    assert p0["figures"]["last_cycle_rms_error_y"] is None  # no ok case has it
    assert all(v is None for v in p1["figures"].values())
    # A point none of whose cases is done yet.
    (only,) = statistics(
        load_sweep(_spec(tmp_path, '[sweep]\nscenario = "pick-and-place"\ncycles = 1\n')), []
    )
    assert only["done"] == 0 and only["placed_every_part"] is None
    assert only["status"] == dict.fromkeys(("ok", "error", "diverged", "failed"), 0)


def _signal_after(monkeypatch, owner, name, sig, when):
    """``owner.name`` sends ``sig`` to this process right after doing its work, the first
    time ``when(self)`` holds: a signal at a chosen moment of the sweep, deterministically."""
    original = getattr(owner, name)
    sent = []

    def wrapped(self, *args, **kwargs):
        result = original(self, *args, **kwargs)
        if not sent and when(self):
            sent.append(sig)
            os.kill(os.getpid(), sig)
        return result

    monkeypatch.setattr(owner, name, wrapped)
    return sent


@pytest.mark.parametrize(
    ("backend", "sig", "code"),
    [("pool", signal.SIGTERM, 143), ("pool", signal.SIGINT, 130), ("dask", signal.SIGTERM, 143)],
)
def test_a_signal_just_after_the_last_row_leaves_a_complete_sweep(
    tmp_path, capsys, monkeypatch, backend, sig, code
):
    from gantry_sim.sweep.results import ResultsFile

    if backend == "dask":
        pytest.importorskip("dask.distributed")
    path = _spec(tmp_path, SMALL.replace("samples = 2", "samples = 1"))
    out = tmp_path / "out"
    sent = _signal_after(monkeypatch, ResultsFile, "append", sig, lambda f: len(f.rows) == 2)
    options = ["--workers", "2"] if backend == "pool" else ["--scheduler", "local:1"]
    code_ = main(["sweep", str(path), "--out", str(out), "--no-plots", *options])
    err = capsys.readouterr().err
    assert sent and code_ == code, err
    assert "Traceback" not in err and f"interrupted by {sig.name}; 2 of 2 cases" in err
    assert read_status_state(out) == "complete"
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["done"] == 2 and summary["complete"] is True
    assert [r["case"] for r in _rows(out)] == ["0", "1"]  # sorted: the sweep was finished


def test_a_signal_while_the_plots_are_drawn_waits_for_them(tmp_path, capsys, monkeypatch):
    pytest.importorskip("matplotlib")
    from gantry_sim.sweep import plots

    original = plots.write_plots

    def drawing(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)
        return original(*args, **kwargs)

    monkeypatch.setattr(plots, "write_plots", drawing)
    path = _spec(tmp_path, SMALL.replace("samples = 2", "samples = 1"))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "2"]) == 143
    assert "Traceback" not in capsys.readouterr().err
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["complete"] is True and summary["plots"]
    assert all((out / p).is_file() for p in summary["plots"])
    assert read_status_state(out) == "complete"


def read_status_state(out: Path) -> str:
    from gantry_sim.output.rundir import read_status

    return read_status(out)["state"]


def _descendants(pid: int) -> set[int]:
    found, todo = set(), [pid]
    while todo:
        p = todo.pop()
        for task in Path(f"/proc/{p}/task").glob("*"):
            with contextlib.suppress(OSError):
                for child in (task / "children").read_text().split():
                    if int(child) not in found:
                        found.add(int(child))
                        todo.append(int(child))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_the_pools_processes_die_with_a_sweep_killed_outright(tmp_path):
    path = _spec(
        tmp_path, SMALL.replace("samples = 2", "samples = 6").replace("cycles = 1", "cycles = 3")
    )
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "gantry_sim", "sweep", str(path), "--out", str(out),
         "--workers", "2", "--no-plots"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
    )  # fmt: skip
    helpers: set[int] = set()
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            helpers |= _descendants(proc.pid)
            _, rows = read_results(out / "results.csv")
            if rows and len(helpers) >= 4:  # the tracker, the forkserver, two workers
                break
            time.sleep(0.05)
        assert rows and len(helpers) >= 4, helpers
        proc.kill()
        proc.wait()
        # Like `| cat`: the pipe ends once every process holding it is gone.
        reader = threading.Thread(target=proc.stdout.read, daemon=True)
        reader.start()
        reader.join(30)
        assert not reader.is_alive(), "a helper still holds the sweep's stdout"
        assert _wait(lambda: not any(_alive(p) for p in helpers), 10), [
            p for p in helpers if _alive(p)
        ]
    finally:
        for p in helpers:  # only the processes this test started
            with contextlib.suppress(OSError):
                os.kill(p, signal.SIGKILL)


def _wait(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


# --- --resume over a damaged directory ----------------------------------------------------------


@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory):
    """A complete sweep of SMALL (4 cases) and its spec, made once."""
    root = tmp_path_factory.mktemp("finished")
    path = _spec(root, SMALL)
    out = root / "out"
    assert main(["sweep", str(path), "--out", str(out), "--no-plots", "--workers", "2"]) == 0
    return path, out


def _damaged(tmp_path, finished, damage):
    import shutil

    path, out = finished
    copy = tmp_path / "out"
    shutil.copytree(out, copy)
    damage(copy)
    before = {p.name: (p.read_bytes() if p.is_file() else None) for p in copy.iterdir()}
    return path, copy, before


def _edit_csv(name_or_cell, value, row=1):
    def damage(out):
        lines = (out / "results.csv").read_text().splitlines()
        head = lines[0].split(",")
        cells = lines[row].split(",")
        cells[head.index(name_or_cell)] = value
        lines[row] = ",".join(cells)
        (out / "results.csv").write_text("\n".join(lines) + "\n")

    return damage


def _other_seed(out):
    lines = (out / "results.csv").read_text().splitlines()
    head = lines[0].split(",")
    cells = lines[1].split(",")
    j = head.index("x.drive_gain")
    cells[j] = repr(float(cells[j]) * 1.01)
    lines[1] = ",".join(cells)
    (out / "results.csv").write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize(
    ("damage", "needle"),
    [
        (lambda out: (out / "results.csv").write_text("a,b\n1,2\n"), "line 1: the header 'a,b'"),
        (_edit_csv("case", "999"), "line 2: case '999' is not a case of this sweep (0 to 3)"),
        (_edit_csv("case", "-1"), "line 2: case '-1' is not a case of this sweep"),
        (
            lambda out: (out / "results.csv").write_text(
                (t := (out / "results.csv").read_text()) + t.splitlines()[1] + "\n"
            ),
            "line 6: case 0 has a row already",
        ),
        (_edit_csv("status", "banana"), "line 2: status 'banana' is not one of ok, error"),
        (
            _edit_csv("last_cycle_rms_error_x", "notanumber"),
            "last_cycle_rms_error_x = 'notanumber' is not a finite",
        ),
        (_edit_csv("parts_placed", "1.5"), "parts_placed = '1.5' is not a whole number"),
        (_other_seed, "x.drive_gain = "),
        # the last case is 3: one past it is not a case
        (_edit_csv("case", "4"), "line 2: case '4' is not a case of this sweep (0 to 3)"),
        # a grid value that is not the case's own (case 0 is at the point nmss)
        (_edit_csv("axes.x.controller", "pid"), "axes.x.controller = 'pid' is not case 0's"),
        # a case that is not ok carries no figures
        (_edit_csv("status", "error"), "a case that is not ok has no figures"),
        (_edit_csv("peak_force_n_x", "notanumber"), "peak_force_n_x = 'notanumber' is not"),
        (_edit_csv("wall_time_s", "-1.0"), "wall_time_s = '-1.0' is not a number >= 0"),
        (_edit_csv("wall_time_s", "soon"), "wall_time_s = 'soon' is not a number >= 0"),
        (
            lambda out: (out / "results.csv").write_text(
                (t := (out / "results.csv").read_text().splitlines())[0]
                + "\n"
                + t[1]
                + ",extra\n"
                + "\n".join(t[2:])
                + "\n"
            ),
            "cells; a row has",
        ),
        (lambda out: (out / "sweep.json").write_text("[1, 2]"), "holds a list, not a table"),
        (
            lambda out: ((out / "results.csv").unlink(), os.mkfifo(out / "results.csv")),
            "results.csv is not a regular file",
        ),
    ],
)
def test_resume_refuses_a_damaged_directory_and_leaves_it_as_it_was(
    tmp_path, capsys, finished_sweep, damage, needle
):
    path, out, before = _damaged(tmp_path, finished_sweep, damage)
    code, _, err = _sweep(capsys, path, out, "--resume", "--workers", "1")
    assert code == 2, err
    assert needle in err and "Traceback" not in err
    after = {p.name: (p.read_bytes() if p.is_file() else None) for p in out.iterdir()}
    assert after == before  # nothing rewritten: not the rows, not the status
    assert json.loads((out / "status.json").read_text())["state"] == "complete"


def test_an_interrupt_while_recording_the_worst_leaves_them_stopped(tmp_path, capsys, monkeypatch):
    from gantry_sim.output.stream import SeriesWriter

    path = _spec(tmp_path, SMALL.replace("samples = 2", "samples = 1"))
    out = tmp_path / "out"
    # The sweep's cases run in the workers; the recordings here: the first chunk sends it.
    sent = _signal_after(monkeypatch, SeriesWriter, "append", signal.SIGTERM, lambda w: True)
    argv = ["sweep", str(path), "--out", str(out), "--no-plots", "--workers", "2"]
    code = main([*argv, "--record-worst", "2", "--worst-by", "last_cycle_rms_error_x"])
    err = capsys.readouterr().err
    assert sent and code == 143, err
    assert "interrupted by SIGTERM while recording the worst cases" in err
    assert "Traceback" not in err
    cases = sorted(p for p in (out / "worst").iterdir() if p.is_dir())
    assert len(cases) == 1  # the second was not started
    # Its one cycle was whole when the signal came: its directory says complete, not running.
    assert read_status_state(cases[0]) == "complete"
    summary = json.loads((cases[0] / "summary.json").read_text())
    assert summary["complete"] is True and summary["sim_time_s"] == pytest.approx(2.0)
    assert (out / "worst" / f"{cases[0].name}.rrd").is_file()
    assert read_status_state(out) == "complete"


def test_the_worst_directory_lists_only_the_last_recorded_cases(tmp_path, capsys):
    path = _spec(tmp_path, SMALL.replace("samples = 2", "samples = 1"))
    out = tmp_path / "out"
    argv = ["sweep", str(path), "--out", str(out), "--no-plots", "--workers", "2"]
    assert main([*argv, "--record-worst", "2", "--worst-by", "last_cycle_rms_error_x"]) == 0
    first = {p.name for p in (out / "worst").iterdir()}
    assert len(first) == 4  # both cases, each a directory and a recording
    assert main([*argv, "--resume", "--record-worst", "1", "--worst-by", "parts_placed"]) == 0
    capsys.readouterr()
    listed = json.loads((out / "sweep.json").read_text())["worst"]["cases"]
    names = {Path(e["directory"]).name for e in listed}
    assert {p.name for p in (out / "worst").iterdir()} == names | {f"{n}.rrd" for n in names}
    assert len(names) == 1


def test_a_full_disk_at_the_start_leaves_a_sweep_that_can_be_started_again(
    tmp_path, capsys, monkeypatch
):
    import errno

    from gantry_sim.sweep import run as sweep_run

    original = sweep_run.atomic_write_json

    def full(path, data):
        if Path(path).name == "sweep.json":
            raise OSError(errno.ENOSPC, "No space left on device")
        return original(path, data)

    monkeypatch.setattr(sweep_run, "atomic_write_json", full)
    path = _spec(tmp_path, SMALL.replace("samples = 2", "samples = 1"))
    out = tmp_path / "out"
    code, _, err = _sweep(capsys, path, out, "--workers", "1")
    assert code == 1 and "No space left on device" in err and "Traceback" not in err
    status = json.loads((out / "status.json").read_text())
    assert status["state"] == "stopped" and "could not start" in status["reason"]
    assert not (out / "results.csv").exists()
    monkeypatch.setattr(sweep_run, "atomic_write_json", original)
    code, _, err = _sweep(capsys, path, out, "--workers", "2")  # the disk has room again
    assert code == 0, err
    assert read_status_state(out) == "complete" and len(_rows(out)) == 2


@pytest.mark.parametrize("name", ["sweep.json", "results.csv", "status.json"])
def test_a_spec_named_as_a_file_the_sweep_writes_in_its_own_out_is_refused(name, tmp_path, capsys):
    """The spec would be read as the sweep's own file (and then overwritten): refused with
    the name, before anything runs, and the spec kept as it was."""
    spec = tmp_path / name
    text = (ROOT / "examples" / "sweeps" / "robustness-small.toml").read_text()
    spec.write_text(text)
    assert main(["sweep", str(spec), "--out", str(tmp_path), "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert f"the spec {spec} lies in --out {tmp_path}" in err and f"({name})" in err
    assert spec.read_text() == text and sorted(p.name for p in tmp_path.iterdir()) == [name]


def test_a_cell_with_a_carriage_return_reads_back_as_written(tmp_path):
    # A grid string may hold a lone "\r" (a scenario's description): the csv writer does not
    # quote it on its own, and a reader would end the row there, so that --resume refused the
    # sweep's own file. Its row is written quoted and is read back whole, as the csv module
    # reads it.
    from gantry_sim.sweep.results import ResultsFile, read_results

    header = ("case", "status", "scenario.description")
    path = tmp_path / "results.csv"
    f = ResultsFile(path, header, resume=True)
    f.append({"case": 0, "status": "ok", "scenario.description": "one\rtwo"})
    f.append({"case": 1, "status": "ok", "scenario.description": "plain"})
    f.finish()
    f.close()
    with open(path, newline="") as g:
        rows = list(csv.DictReader(g))
    assert [r["scenario.description"] for r in rows] == ["one\rtwo", "plain"]
    _, back = read_results(path)
    assert [r["scenario.description"] for r in back] == ["one\rtwo", "plain"]
    again = ResultsFile(path, header, resume=True)  # as --resume reopens it
    assert again.done == {0, 1}
    again.close()


def test_the_overviews_grid_point_labels_do_not_run_into_each_other():
    """Six grid points named by two values each (the robustness study's kinds and
    feedforward): their labels under the box plots, drawn, overlap nowhere."""
    from types import SimpleNamespace

    pytest.importorskip("matplotlib")
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from gantry_sim.sweep.plots import overview_figure

    points = [(k, f) for k in ("nmss", "pid", "plugin-rc") for f in ("none", "zpetc")]
    spec = SimpleNamespace(
        n_points=len(points),
        grid_keys=("axes.*.controller", "axes.*.params.feedforward"),
        point_values=lambda p: dict(zip(("controller", "feedforward"), points[p], strict=True)),
    )
    row = {"status": "ok", **{f"last_cycle_rms_error_{a}": "1e-5" for a in "xyz"}}
    fig = overview_figure(spec, {p: [row] for p in range(len(points))})
    FigureCanvasAgg(fig).draw()
    renderer = fig.canvas.get_renderer()
    bottom = fig.axes[-1]
    boxes = [t.get_window_extent(renderer) for t in bottom.get_xticklabels() if t.get_text()]
    assert [t.get_text() for t in bottom.get_xticklabels()][:2] == ["nmss, none", "nmss, zpetc"]
    assert len(boxes) == len(points)
    for left, right in itertools.pairwise(boxes):
        assert not left.overlaps(right), (left, right)
    top = fig.axes[0].get_xaxis().get_major_ticks()
    assert not any(t.label1.get_visible() for t in top)  # the labels under the last axis only
