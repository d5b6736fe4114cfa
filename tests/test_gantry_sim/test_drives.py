"""The drive kinds' catalogue (gantry_sim.drives): each record against the scene it names,
and everything derived from it."""

import pytest

from gantry_sim.cli.parser import build_parser
from gantry_sim.config.descriptions import DESCRIPTIONS
from gantry_sim.config.scenario import load_scenario
from gantry_sim.drives import DEFAULT_DRIVE, DRIVE_CATALOGUE, DRIVE_KINDS, drive_kind
from gantry_sim.rig.axis_rig import RIG, drive_rig, servo_rig
from gantry_sim.rig.effects import default_noise_std
from gantry_sim.rig.mjcf import drive_scene
from gantry_sim.rig.physics import GantryPhysics


@pytest.mark.parametrize("name", DRIVE_KINDS)
def test_each_drive_kind_is_the_scene_it_names(name):
    """The scene a record names compiles to a physics of that kind: servo drives (an
    ``<axis>_drive_i`` integral actuator on a force-limited tendon) exactly where the record
    says so."""
    record = drive_kind(name)
    physics = GantryPhysics(drive_scene(name))
    assert physics.servo == record.servo
    assert physics.drive == name
    assert drive_rig(name) == (servo_rig() if record.servo else RIG)
    assert default_noise_std(name) == record.noise_std_m


def test_the_default_physics_has_the_default_drive():
    assert GantryPhysics().drive == DEFAULT_DRIVE and DEFAULT_DRIVE in DRIVE_CATALOGUE


def test_a_scenario_takes_its_drives_defaults(tmp_path):
    """A scenario that names the ideal-damper drives and no noise gets that kind's noise and
    rig, as the catalogue gives them."""
    path = tmp_path / "s.toml"
    path.write_text('[rig]\ndrive = "ideal-damper"\n')
    sc = load_scenario(str(path))
    assert sc.drive == "ideal-damper"
    assert sc.noise_std == drive_kind("ideal-damper").noise_std_m
    assert sc.rig == dict(drive_rig("ideal-damper"))


def test_the_prose_names_every_kind_from_the_catalogue():
    """The configuration reference and the command line's help are written from the
    catalogue: every kind's name and summary is in both."""
    described = DESCRIPTIONS["scenario"]["rig.drive"]
    identify = next(
        sub
        for action in build_parser()._actions
        if hasattr(action, "choices") and isinstance(action.choices, dict)
        for name, sub in action.choices.items()
        if name == "identify"
    ).format_help()
    for record in DRIVE_CATALOGUE.values():
        assert f'`"{record.name}"`' in described and record.summary in described
        assert f'"{record.name}"' in " ".join(identify.split())


@pytest.mark.parametrize(
    ("value", "error", "needle"),
    [("servo-x", ValueError, "known: servo, ideal-damper"), (1, TypeError, "a name")],
)
def test_an_unknown_drive_kind_is_refused_by_name(value, error, needle):
    with pytest.raises(error, match=needle):
        drive_kind(value)
    with pytest.raises(error, match=needle):
        drive_scene(value)
