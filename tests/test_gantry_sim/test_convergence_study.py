"""The convergence study (gantry_sim.paper.convergence_study): the default physics step's
figures against a step four times finer (the figures count only once converged), its
measurements against a second computation, and the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gantry_sim.cli import main
from gantry_sim.identification.linearize import axis_frequency_response
from gantry_sim.paper.convergence_study import (
    FINER,
    TOLERANCES,
    convergence_study,
    convergence_table,
    verdict,
)
from gantry_sim.rig.axis_models import AXIS_MODELS
from gantry_sim.rig.mjcf import AXES, SERVO_SCENE
from gantry_sim.rig.physics import GantryPhysics

DEFAULT = 5e-4  # s: the servo scene's step (models/gantry-servo.xml)


def _row(step, rms, peak, force):
    return {
        "timestep_s": step,
        "axes": {
            a: {"steady_rms_error": rms, "peak_force_n": peak, "rms_force_n": force} for a in AXES
        },
    }


def test_the_default_step_is_the_servo_scenes():
    assert GantryPhysics(SERVO_SCENE).timestep == DEFAULT


def test_verdict_is_the_relative_change_against_the_finer_step():
    rows = [_row(DEFAULT, 1.04, 109.0, 10.0), _row(DEFAULT / 4, 1.0, 100.0, 11.5)]
    v = verdict(rows, DEFAULT, DEFAULT / 4)
    x = v["axes"]["x"]
    assert x["steady_rms_error"]["change"] == pytest.approx(0.04)
    assert x["peak_force_n"]["change"] == pytest.approx(0.09)
    assert x["rms_force_n"]["change"] == pytest.approx(1.5 / 11.5)
    assert x["steady_rms_error"]["within"] and x["peak_force_n"]["within"]
    assert not x["rms_force_n"]["within"] and not v["within"]
    with pytest.raises(ValueError, match="no run at"):
        verdict(rows, DEFAULT, 1e-5)


@pytest.fixture(scope="module")
def study():
    return convergence_study(steps=(DEFAULT, DEFAULT / FINER), cycles=10)


def test_the_default_steps_figures_agree_with_a_step_four_times_finer(study):
    """Done when: each axis's steady RMS error within 5 %, its peak and RMS motor force
    within 10 %, of the run at a step 4 times finer."""
    v = study["verdict"]
    assert v["finer_step_s"] == DEFAULT / 4
    for a in AXES:
        for fig, tol in TOLERANCES.items():
            assert v["axes"][a][fig]["change"] <= tol, (a, fig, v["axes"][a][fig])
    assert v["within"]
    # the same parts placed at both steps, and no physics step at a force limit
    assert study["rows"][0]["parts_placed"] == study["rows"][1]["parts_placed"] >= 8
    for r in study["rows"]:
        assert all(r["axes"][a]["at_limit_fraction"] == 0.0 for a in AXES)


def test_the_small_signal_match_holds_at_both_steps(study):
    # X: G_x in absolute units within 1 dB and 5 deg from 0.5 to 40 Hz; Y and Z in shape
    for r in study["rows"]:
        for a in AXES:
            band = r["small_signal"][a]["0.5-40"]
            assert band["gain_db"] < 1.0 and band["phase_deg"] < 5.0, (r["timestep_s"], a)


def test_the_small_signal_gaps_are_the_linearizations_own():
    # a second computation on the study's grid, the finer step's physics built afresh
    physics = GantryPhysics(SERVO_SCENE, timestep=DEFAULT / FINER)
    f = np.geomspace(0.5, 40.0, 40)
    ratio = axis_frequency_response("y", f, physics) / AXIS_MODELS["y"].response(f)
    m = convergence_study(steps=(DEFAULT / FINER,), cycles=1)
    gap = m["rows"][0]["small_signal"]["y"]["0.5-40"]
    assert gap["gain_db"] == pytest.approx(np.max(np.abs(20 * np.log10(np.abs(ratio)))))
    assert gap["phase_deg"] == pytest.approx(np.max(np.abs(np.angle(ratio, deg=True))))
    assert 0.05 < gap["gain_db"] < 1.0  # neither zero nor out of the fit's band
    assert m["verdict"] is None  # no default-step run to compare


def test_the_figures_are_the_runs_own(study):
    # the default step's row against the same run by the run command's path
    from gantry_sim.config.scenario import load_scenario
    from gantry_sim.runs.gantry import plan_gantry, run_plan

    result = run_plan(plan_gantry(load_scenario("pick-and-place"), cycles=10))
    row = study["rows"][0]
    for a in AXES:
        e = result.axes[a].error[-5 * 200 :]
        assert row["axes"][a]["steady_rms_error"] == pytest.approx(
            float(np.sqrt(np.mean(e**2))), rel=1e-12
        )
        assert row["axes"][a]["peak_force_n"] == result.drives[a]["peak_force_n"]
        assert row["axes"][a]["rms_force_n"] == pytest.approx(result.drives[a]["rms_force_n"])
    assert row["parts_placed"] == result.counts.placed


def test_a_bad_step_is_refused_naming_it():
    with pytest.raises(ValueError, match=r"got -0\.001"):
        convergence_study(steps=(-1e-3,), cycles=1)
    with pytest.raises(ValueError, match="got 1"):
        convergence_study(steps=(1,), cycles=1)
    with pytest.raises(ValueError, match="timestep must be a finite float"):
        GantryPhysics(SERVO_SCENE, timestep=float("nan"))
    with pytest.raises(ValueError, match="at least 1e-06 s; got 1e-09"):
        GantryPhysics(SERVO_SCENE, timestep=1e-9)
    with pytest.raises(ValueError, match=r"given as GantryPhysics's timestep"):
        GantryPhysics(SERVO_SCENE, timestep=3e-3).substeps(0.01)
    # checked before any run: a step that does not divide the period, none, a repeat
    with pytest.raises(ValueError, match=r"divide the control period 0\.01 s .*got 0\.003"):
        convergence_study(steps=(5e-4, 3e-3), cycles=1)
    with pytest.raises(ValueError, match="non-empty tuple or list"):
        convergence_study(steps=(), cycles=1)
    with pytest.raises(ValueError, match="non-empty tuple or list"):
        convergence_study(steps="0.001", cycles=1)
    with pytest.raises(ValueError, match="must not repeat"):
        convergence_study(steps=(5e-4, 5e-4), cycles=1)
    # a numpy float is a float
    assert GantryPhysics(SERVO_SCENE, timestep=np.float64(2.5e-4)).substeps(0.01) == 40
    with pytest.raises(ValueError, match="a plain scenario on the servo drives"):
        convergence_study(steps=(DEFAULT,), cycles=1, scenario="disturbance-rejection")


def test_the_table_gives_every_step_and_the_verdict(study):
    text = convergence_table(study)
    assert "| 0.5 |" in text and "| 0.125 |" in text
    assert "All within tolerance." in text


def test_the_command_writes_the_table_and_metrics(tmp_path, capsys):
    code = main(["study", "convergence", "--out", str(tmp_path), "--cycles", "2"])
    out = capsys.readouterr().out
    assert code == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert [r["timestep_s"] for r in metrics["rows"]] == [1e-3, 5e-4, 2.5e-4, 1.25e-4, 5e-5]
    table = (tmp_path / "convergence.md").read_text()
    assert table in out and metrics["table"] == "convergence.md"
    # also against the finest step, with the same figures as a verdict computed here
    assert metrics["finest"] == verdict(metrics["rows"], 5e-4, 5e-5)
    assert "against the finest step (0.05 ms)" in table


def test_the_command_refuses_a_run_directory_as_out(tmp_path, capsys):
    (tmp_path / "status.json").write_text("{}")
    code = main(["study", "convergence", "--out", str(tmp_path), "--cycles", "2"])
    assert code != 0
    assert "holds a gantry-sim run" in capsys.readouterr().err
    assert not (tmp_path / "metrics.json").exists()
