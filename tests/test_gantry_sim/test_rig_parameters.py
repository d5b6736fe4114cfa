"""The rig parameters' catalogue (gantry_sim.rig.parameters) and every layer derived from it:
the physics' registry and checks, the sweep's parameters, the reference's and the guide's
text. The physics and the sweep apply one rule for every parameter."""

import math
import re
from pathlib import Path

import pytest

from gantry_sim.config.descriptions import DESCRIPTIONS
from gantry_sim.drives import DRIVE_KINDS, drive_kind
from gantry_sim.rig.mjcf import AXES, drive_scene
from gantry_sim.rig.parameters import (
    MAX_RATING_N,
    MIN_RATING_N,
    RIG_PARAMETER_CATALOGUE,
    RIG_PARAMETERS,
    SERVO_LOOP_PARAMETERS,
    SERVO_RIG_PARAMETERS,
    rig_parameter_record,
)
from gantry_sim.rig.physics import GantryPhysics
from gantry_sim.sweep.spec import PARAMETERS, PHYSICS_PARAMETERS, SweepError, load_sweep

ROOT = Path(__file__).resolve().parents[2]
# Factors of the nominal values: out of every domain, at its edge, inside, not finite.
FACTORS = (-1.0, -0.0, 0.0, 1e-3, 0.5, 1.0, 2.0, math.inf, -math.inf, math.nan)


@pytest.fixture(scope="module", params=DRIVE_KINDS)
def physics(request):
    return GantryPhysics(drive_scene(request.param))


def test_the_physics_registry_is_the_catalogue():
    assert GantryPhysics.RIG_PARAMETERS == RIG_PARAMETERS
    assert GantryPhysics.SERVO_RIG_PARAMETERS == SERVO_RIG_PARAMETERS
    assert GantryPhysics.SERVO_LOOP_PARAMETERS == SERVO_LOOP_PARAMETERS
    assert RIG_PARAMETERS == tuple(f"{a}.{p.name}" for a in AXES for p in RIG_PARAMETER_CATALOGUE)


def test_the_sweeps_rig_parameters_are_the_catalogues():
    assert frozenset(RIG_PARAMETERS) == PHYSICS_PARAMETERS <= set(PARAMETERS)
    for name in RIG_PARAMETERS:
        record, p = rig_parameter_record(name), PARAMETERS[name]
        assert p.domain is record.domain, name
        assert p.servo_only == record.servo_only and p.factor == record.several, name
        assert p.unit == ("1" if record.several else record.unit), name
        assert p.what == record.describe(name.partition(".")[0]), name
        if not record.several:
            for drive in DRIVE_KINDS:
                assert p.unit_on(drive) == record.unit_on(drive_kind(drive).servo), name


def test_each_physics_has_the_catalogues_parameters_of_its_drives_in_their_units(physics):
    servo = physics.servo
    assert physics.rig_parameters == tuple(
        n for n in RIG_PARAMETERS if servo or not rig_parameter_record(n).servo_only
    )
    for name in physics.rig_parameters:
        assert physics.rig_parameter_unit(name) == rig_parameter_record(name).unit_on(servo)
        # the nominal rig obeys the rules
        nominal = physics.nominal_rig_parameter(name)
        assert all(PARAMETERS[name].admits(float(v)) for v in nominal), name


@pytest.mark.parametrize("name", RIG_PARAMETERS)
def test_the_physics_and_the_sweep_apply_one_rule(physics, name):
    """Every factor of the nominal values the sweep admits (its domain check, of each value
    it makes) the compiled model takes, and every one it refuses the model refuses."""
    if name not in physics.rig_parameters:  # the servo drives' own, on the ideal-damper drives
        with pytest.raises(ValueError, match="exists only on the servo drives"):
            physics.set_rig_parameter(name, 1.0)
        return
    nominal = physics.nominal_rig_parameter(name)
    try:
        for factor in FACTORS:
            values = nominal * factor
            sweep = all(PARAMETERS[name].admits(float(v)) for v in values)
            try:
                physics.set_rig_parameter(name, values)
                model = True
            except ValueError:
                model = False
            assert model == sweep, (name, factor, values.tolist())
    finally:
        physics.restore_rig_parameters()


def test_a_stiffness_factor_of_zero_is_refused_by_both_layers():
    ph = GantryPhysics()
    with pytest.raises(ValueError, match=r"x.stiffness must be finite and > 0"):
        ph.scale_rig_parameter("x.stiffness", 0.0)
    assert not PARAMETERS["x.stiffness"].admits(0.0)
    assert PARAMETERS["x.damping"].admits(0.0) and PARAMETERS["x.velocity_ki"].admits(0.0)


@pytest.mark.parametrize("value", [MIN_RATING_N / 2, MAX_RATING_N])
def test_a_rating_out_of_the_catalogues_limits_is_refused_by_both_layers(tmp_path, value):
    ph = GantryPhysics()
    with pytest.raises(
        ValueError, match=r"the I\^2 t budget squares the ratings.*\[1e-06, 1e\+150"
    ):
        ph.set_rig_parameter("y.continuous_force", value)
    path = tmp_path / "sweep.toml"
    path.write_text(
        '[sweep]\nscenario = "pick-and-place"\ncycles = 1\n[monte_carlo]\nsamples = 2\n'
        "[monte_carlo.parameters]\n"
        f'"y.continuous_force" = {{ distribution = "choice", values = [{value!r}] }}\n'
    )
    with pytest.raises(SweepError, match=r"y.continuous_force.*cannot take.*\[1e-06, 1e\+150"):
        load_sweep(path)


def _sweep_names(text: str) -> list[str]:
    """The parameter names a text gives in code, ``x.`` standing for every axis."""
    out = []
    for name in re.findall(r"`([a-z_]+\.[a-z_]+)`", text):
        axis, _, what = name.partition(".")
        out += [f"{a}.{what}" for a in AXES] if axis == "x" else [name]
    return out


def test_the_references_parameters_are_the_sweeps():
    text = DESCRIPTIONS["sweep"]["monte_carlo.parameters"]
    listed = text.partition(") and its distribution")[0]
    assert sorted(_sweep_names(listed)) == sorted(PARAMETERS)
    servo = listed.partition("servo drives only")[2].partition(";")[0]
    assert set(_sweep_names(servo)) == {n for n, p in PARAMETERS.items() if p.servo_only}


def test_the_guides_table_gives_each_parameters_unit():
    guide = (ROOT / "docs" / "guides" / "sweeps.md").read_text()
    rows = re.findall(r"^\| `([a-z_]+\.[a-z_]+)` \| ([^|]+) \|", guide, re.MULTILINE)
    units = {}
    for name, unit in rows:
        for n in _sweep_names(f"`{name}`"):
            units[n] = unit.strip()
    assert sorted(units) == sorted(PARAMETERS)
    for name, p in PARAMETERS.items():
        assert units[name] == ("factor only" if p.factor else p.units), name


def test_an_unknown_name_has_no_record():
    for name in ("w.mass", "x.friction", "x", "x.mass.kg", "noise.std"):
        with pytest.raises(KeyError):
            rig_parameter_record(name)
