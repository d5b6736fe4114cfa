"""Small gaps left open: the errors name what is wrong, the state is restored."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers import ModelError
from gantry_sim.rig.physics import GantryPhysics


def test_a_variable_period_controller_refuses_a_period_beyond_its_bound():
    from gantry_sim.design.kinds import build_controller

    c = build_controller("nmss", "x", period="belt")
    with pytest.raises(ModelError, match=r"must be at most 1e\+06 samples"):
        c.set_period(1e300)
    c.set_period(210.0)  # still usable


def test_a_physics_diverging_on_every_axis_names_them_all():
    ph = GantryPhysics()
    ph.data.qvel[:] = np.nan
    exc = ph._divergence(ph._warning_counts())
    assert "on axes x, y, z" in str(exc)


def test_reset_restores_the_belts_speed():
    ph = GantryPhysics()
    nominal = ph.belt_speed()
    ph.set_belt_speed(nominal * 3)
    ph.reset()
    assert ph.belt_speed() == nominal


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ('[belt]\nkind = "step"\nat_s = 3.0\n', "belt.change is required by a 'step' belt"),
        ('[belt]\nkind = "wobble"\nperiod_s = 3.0\n', "belt.change is required by a 'wobble'"),
        (
            '[belt]\nkind = "wobble"\nchange = 0.1\nperiod_s = 1e-9\n',
            "belt.period_s must be at least 1 s",
        ),
        (
            '[belt]\nkind = "ramp"\nchange = 0.1\nduration_s = 1e-9\n',
            "belt.duration_s must be at least 0.01 s",
        ),
    ],
)
def test_a_belt_that_would_not_change_as_said_is_refused(tmp_path, text, needle):
    from gantry_sim.config.scenario import ScenarioError, load_scenario

    path = tmp_path / "belt.toml"
    path.write_text("[scenario]\ncycles = 2\n" + text)
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    assert needle in str(caught.value)


def test_an_entry_point_named_as_a_built_in_is_named_in_the_notes(tmp_path, monkeypatch):
    from gantry_sim.config.scenario import load_scenario
    from gantry_sim.design.names import ENTRY_POINT_GROUP
    from gantry_sim.runs.gantry import plan_gantry

    info = tmp_path / "shadow-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: shadow\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\npid = shadow:factory\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    plan = plan_gantry(load_scenario("pick-and-place"), cycles=1, controllers=["x=pid"])
    assert plan.kinds["x"] == "pid"
    (note,) = plan.notes
    assert "registers controller kind 'pid'" in note and "shadow:factory" in note
    assert "the built-in 'pid' is used" in note


@pytest.mark.parametrize(("u", "d"), [(float("nan"), 0.0), (0.0, float("inf"))])
def test_a_plant_simulator_refuses_a_non_finite_input(u, d):
    from controllers import DiscretePlant, NonFiniteCommandError, PlantSimulator

    sim = PlantSimulator(DiscretePlant(a=[-0.5], b=[1.0], dt=1.0))
    sim.advance(1.0)
    before = sim.output
    with pytest.raises(NonFiniteCommandError, match="the input must be finite"):
        sim.advance(u, d)
    assert sim.output == before
    assert math.isfinite(sim.advance(0.0))


def test_a_frequency_response_gives_the_physics_back_as_it_was():
    from gantry_sim.identification.sine_test import SineTest, estimate_frequency_response
    from gantry_sim.rig.axis_rig import IDEAL

    ph = GantryPhysics()
    for a in "xyz":
        ph.set_axis_rig(a, IDEAL[a])
    loss, damping = ph.model.dof_frictionloss.copy(), ph.model.dof_damping.copy()
    assert not ph.has_rate_forces
    estimate_frequency_response("x", SineTest(freq_hz=(1.0, 2.0)), physics=ph)  # the rig's effects
    assert not ph.has_rate_forces
    assert np.array_equal(ph.model.dof_frictionloss, loss)
    assert np.array_equal(ph.model.dof_damping, damping)


def test_friction_force_is_the_friction_rows_alone_while_a_part_is_held():
    from gantry_sim.rig.axis_rig import RIG

    ph = GantryPhysics()
    for a in "xyz":
        ph.set_axis_rig(a, RIG[a])
    ph.grasp(0)  # a weld to the gripper: its share acts on the carriages too
    ph.set_drive("z", 0.5)
    ph.set_drive("x", 0.5)
    ph.step(50)
    for a in "xyz":
        bound = RIG[a].coulomb_n + RIG[a].stribeck_n
        assert abs(ph.friction_force(a)) <= bound * (1 + 1e-9), a
    dof = ph._carriage_dof["z"]
    # The weld's share is in qfrc_constraint, not in the friction force.
    assert ph.data.qfrc_constraint[dof] != pytest.approx(ph.friction_force("z"))
