"""``gantry-sim study``: the rig-effects and belt-speed studies (gantry_sim.paper.rig_studies)
and the command's handling of its arguments."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gantry_sim.cli import main
from gantry_sim.paper.rig_studies import belt_speed_study, reversals, rig_effects_study
from gantry_sim.rig.mjcf import AXES
from gantry_sim.rig.servo import DRIVES
from tests.figures import assert_drawn


def test_reversals_are_where_the_velocity_changes_sign():
    # One cycle of a cosine: the axis turns at its top (sample 50) and, the cycle taken as
    # periodic, at its bottom (sample 0).
    n = 100
    r = -np.cos(2 * np.pi * np.arange(n) / n)
    assert reversals(r).tolist() == [0, 50]
    # A dwell at the top (the Y axis during the pick): one reversal, inside the dwell.
    r = np.concatenate((np.linspace(0, 1, 40), np.ones(20), np.linspace(1, 0, 40)))
    at = reversals(r)
    assert len(at) == 2 and 40 <= at[1] <= 60


def test_the_task_reverses_x_and_y_twice_a_cycle():
    from gantry_sim.rig.task import TaskSpec

    refs = TaskSpec().references()
    for a in ("x", "y"):
        assert len(reversals(refs[a])) == 2


def test_rig_effects_study_rows():
    metrics, series = rig_effects_study(cycles=2, kinds=("nmss", "pid"), at_cycles=(1, 2, 30))
    rows = metrics["rows"]
    plants = ("ideal", "friction", "ripple", "encoder", "force limit", "DAC", "rig")
    assert [(r["kind"], r["noise_std_m"], r["plant"]) for r in rows] == [
        (k, n, p) for k in ("nmss", "pid") for n in (0.0, 10e-6) for p in plants
    ]
    for r in rows:
        assert set(r["reversal_error_x"]) == {"1", "2"}  # cycle 30 is past the run
        for a in ("x", "y"):
            assert all(np.isfinite(v) and v > 0 for v in r[f"reversal_error_{a}"].values())
    by = {(r["kind"], r["plant"], r["noise_std_m"]): r for r in rows}
    # The PID learns nothing: from cycle 2 on its reversal error is above the NMSS's, which
    # is still learning.
    pid, nmss = by[("pid", "rig", 0.0)], by[("nmss", "rig", 0.0)]
    assert pid["reversal_error_x"]["2"] > nmss["reversal_error_x"]["2"]
    # The task needs far less than the motors' ratings (the PID's X drive about 160 N of its
    # 1 kN peak): with the force limit on or off it never reaches it, and the run is the same.
    lim, free = by[("pid", "force limit", 0.0)]["drives"], by[("pid", "ideal", 0.0)]["drives"]
    for a in AXES:
        assert lim[a]["at_limit_fraction"] == free[a]["at_limit_fraction"] == 0.0
        assert lim[a]["peak_force_n"] == free[a]["peak_force_n"] < DRIVES[a].peak_force_n
    for r in rows:
        if r["plant"] in ("force limit", "rig"):
            for a in AXES:
                peak = r["drives"][a]["peak_force_n"]
                assert peak <= DRIVES[a].peak_force_n * (1 + 1e-9), (r["kind"], r["plant"], a)
    # The 16-bit DAC alone moves the NMSS's X error by less than 1 % (one count is 0.3 mV).
    ideal, dac = by[("nmss", "ideal", 0.0)], by[("nmss", "DAC", 0.0)]
    assert dac["last_cycle_rms_x"] == pytest.approx(ideal["last_cycle_rms_x"], rel=0.01)
    assert len(series) == len(rows)


@pytest.mark.slow
def test_belt_speed_study_favours_the_belt_following_nmss():
    metrics, _ = belt_speed_study(scenarios=("belt-speed-step",))
    rows = {r["controller"]: r for r in metrics["rows"]}
    follow, fixed = rows["nmss, period from the belt"], rows["nmss, fixed period"]
    for a in ("x", "y"):
        assert follow[f"steady_rms_{a}"] < 40e-6
        assert fixed[f"steady_rms_{a}"] > 10 * follow[f"steady_rms_{a}"]
    assert follow["parts_missed"] == 0


def test_the_study_command_writes_its_metrics(tmp_path):
    out = tmp_path / "study"
    assert main(["study", "rig-effects", "--cycles", "1", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["cycles"] == 1 and len(metrics["rows"]) == 5 * 2 * 7  # kinds, noises, plants
    assert_drawn(out / "rig-effects.png")
    # A second computation of one row: the NMSS on the rig with all its effects, the noise
    # off, is the default pick-and-place run as `gantry-sim run` makes it, to the bit.
    assert main(["run", "pick-and-place", "--cycles", "1", "--out", str(tmp_path / "run")]) == 0
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    (row,) = [
        r
        for r in metrics["rows"]
        if (r["kind"], r["plant"], r["noise_std_m"]) == ("nmss", "rig", 0.0)
    ]
    for a in AXES:
        assert row[f"last_cycle_rms_{a}"] == summary["axes"][a]["rms_error_by_cycle"][-1]
        for figure in ("peak_force_n", "rms_force_n", "at_limit_fraction"):
            assert row["drives"][a][figure] == summary["drives"][a][figure], (a, figure)
    assert row["parts_placed"] == summary["task"]["parts_placed"]


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--cycles", "1001"], "--cycles must be at most 1000"),
        (["--cycles", "0"], "must be at least 1"),
        (["--out", "/dev/null"], "is not a directory"),
    ],
)
def test_bad_study_arguments_are_refused_before_any_run(tmp_path, capsys, args, needle):
    argv = ["study", "rig-effects", "--out", str(tmp_path / "o"), *args]
    try:
        code = main(argv)
    except SystemExit as exc:  # refused by the argument parser
        code = exc.code
    assert code == 2
    assert needle in capsys.readouterr().err


def test_a_study_does_not_write_into_a_run_directory(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["run", "pick-and-place", "--cycles", "1", "--out", str(run)]) == 0
    before = sorted(p.name for p in run.iterdir())
    assert main(["study", "rig-effects", "--out", str(run)]) == 2
    assert "holds a gantry-sim run" in capsys.readouterr().err
    assert sorted(p.name for p in run.iterdir()) == before
