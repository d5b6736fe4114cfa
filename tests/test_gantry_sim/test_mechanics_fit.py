"""The axis mechanics fit (gantry_sim.identification.axis_mechanics, .mechanics_fit) and the
servo MJCF written from its figures (.servo_mjcf): the lumped axes' responses against closed
forms, the shipped figures against the published models, a quick fit, and gantry-servo.xml
regenerated from the shipped gantry.xml and servo-figures.json."""

import json
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest

from gantry_sim.identification.axis_mechanics import (
    SERVO_ARMATURE,
    TOPOLOGY,
    Axis,
    Body,
    ServoAxis,
    Topology,
)
from gantry_sim.identification.mechanics_fit import (
    FIT_BAND_HZ,
    FIT_FREQUENCIES_HZ,
    fit_servo,
)
from gantry_sim.identification.servo_mjcf import read_servo_figures, servo_mjcf, write_servo
from gantry_sim.rig.axis_models import AXIS_MODELS
from gantry_sim.rig.servo import DRIVES

# The checkout's models (servo-figures.json is not packaged).
MODELS = Path(__file__).resolve().parents[2] / "models"
FIGURES = MODELS / "servo-figures.json"
W = 2 * np.pi * np.geomspace(0.1, 200.0, 60)  # rad/s

# The continuous fits' accuracy over 0.5-40 Hz as models/README.md states it ("The servo
# drives", bodies), dB and degrees, each to half a unit of its last printed digit.
README_ACCURACY = {"x": (0.0585, 0.455), "y": (0.135, 0.665), "z": (0.0625, 0.145)}


def _one_body(lag: float = 0.0) -> Topology:
    return Topology(bodies=(Body("c_carriage", None, 7.0),), measured=0, lag=lag)


def test_one_body_ideal_damper_is_kf_over_s_m_s_plus_kv():
    m, kv, kf, lag = 7.0, 3.0e3, 250.0, 0.8e-3
    axis = Axis(_one_body(lag))
    s = 1j * W
    expected = kf / (s * (m * s + kv)) / (1 + s * lag)
    got = axis.response(np.log([kv, kf]), W)
    np.testing.assert_allclose(got, expected, rtol=1e-12)


def test_one_body_servo_axis_is_the_pi_loop_closed_form():
    # m s^2 x = kv (Kvc L u - s x) + ki (Kvc u / s - x), with the armature in m.
    m, kv, ki, kvc, armature, lag = 7.0, 3.0e3, 4.0e5, 0.05, 1.5, 0.7e-3
    axis = ServoAxis(_one_body(lag), kvc, armature)
    s = 1j * W
    mc = m + armature
    expected = kvc * (kv / (1 + s * lag) + ki / s) / (mc * s * s + kv * s + ki)
    got = axis.response(np.log([kv, ki]), W)
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    # DC velocity gain: the loop's integral makes it Kvc exactly.
    w0 = np.array([1e-4])
    assert abs(axis.response(np.log([kv, ki]), w0)[0] * 1j * w0[0]) == pytest.approx(kvc)


def test_two_bodies_on_a_spring_are_the_closed_form():
    # Carriage m0 (velocity servo) carrying m1 on k, d; measured body 1:
    # x1 / x0 = (d s + k) / (m1 s^2 + d s + k), m0 s^2 x0 = kf u - kv s x0 - m1 s^2 x1.
    m0, m1, k, d, kv, kf = 5.0, 2.0, 4.0e5, 30.0, 2.0e3, 100.0
    topology = Topology(
        bodies=(Body("c_carriage", None, m0), Body("c_head", 0, m1)), measured=1, lag=0.0
    )
    axis = Axis(topology)
    s = 1j * W
    t = (d * s + k) / (m1 * s * s + d * s + k)
    x0 = kf / (m0 * s * s + kv * s + m1 * s * s * t)
    got = axis.response(np.log([kv, kf, k, d]), W)
    np.testing.assert_allclose(got, x0 * t, rtol=1e-10)


def _theta(name: str, figures: dict) -> np.ndarray:
    """The parameter vector of axis ``name``'s shipped figures (servo-figures.json)."""
    f = figures[name]
    bodies = TOPOLOGY[name].bodies
    theta = [np.log(f["kv"]), np.log(f["ki"])]
    theta += [np.log(f["masses"][b.name]) for b in bodies if b.mass is None]
    for b in bodies[1:]:
        theta += [np.log(v) for v in f["springs"][b.name]]
    if TOPOLOGY[name].drive_tendon:
        theta.append(f["quill_coef"])  # the coefficient is the log of exp(theta)
    return np.array(theta)


@pytest.mark.parametrize("name", ["x", "y", "z"])
def test_shipped_servo_figures_reproduce_the_published_models(name):
    figures = json.loads(FIGURES.read_text())
    axis = ServoAxis(TOPOLOGY[name], figures[name]["kvc"], SERVO_ARMATURE[name])
    assert figures[name].get("armature", 0.0) == pytest.approx(SERVO_ARMATURE[name], abs=0.005)
    f = FIT_FREQUENCIES_HZ
    band = (f >= FIT_BAND_HZ[0]) & (f <= FIT_BAND_HZ[1])
    q = axis.response(_theta(name, figures), 2 * np.pi * f[band]) / AXIS_MODELS[name].response(
        f[band]
    )
    db = np.max(np.abs(20 * np.log10(np.abs(q))))
    deg = np.max(np.abs(np.angle(q, deg=True)))
    max_db, max_deg = README_ACCURACY[name]
    assert db <= max_db and deg <= max_deg, (db, deg)


def _z_figures(result) -> list[float]:
    p = result.axis.unpack(result.theta)
    return [p.kv, p.ki, p.masses[1], p.stiffness[1], p.damping[1], p.drive[1]]


def _shipped_z() -> list[float]:
    z = json.loads(FIGURES.read_text())["z"]
    return [z["kv"], z["ki"], z["masses"]["z_quill"], *z["springs"]["z_quill"], z["quill_coef"]]


def test_a_quick_fit_of_z_reaches_the_documented_accuracy():
    # Two starts reach it; the optimum is flat, so the figures differ from the shipped ones
    # (the fit's 30 starts) by up to 0.1 %.
    result = fit_servo("z", trials=2)
    max_db, max_deg = README_ACCURACY["z"]
    assert result.db <= max_db and result.deg <= max_deg, (result.db, result.deg)
    assert result.axis.kvc == pytest.approx(json.loads(FIGURES.read_text())["z"]["kvc"], rel=1e-4)
    np.testing.assert_allclose(_z_figures(result), _shipped_z(), rtol=3e-3)
    assert "axis z (servo): fit over 0.5-40 Hz: 0.062 dB" in result.report()


@pytest.mark.slow
def test_the_fit_of_z_gives_the_shipped_figures():
    """The fit as the script runs it (30 starts, seed 0) gives servo-figures.json's Z figures
    to their six digits."""
    np.testing.assert_allclose(_z_figures(fit_servo("z")), _shipped_z(), rtol=1e-5)


# --- gantry-servo.xml, regenerated ----------------------------------------------------------

# The compiled model's arrays that the servo figures and the drive lines set, compared by name
# (the whole compiled model is compared byte for byte as well).
FIELDS = (
    "body_mass",
    "body_inertia",
    "body_gravcomp",
    "jnt_stiffness",
    "jnt_range",
    "dof_damping",
    "dof_frictionloss",
    "dof_armature",
    "actuator_trntype",
    "actuator_trnid",
    "actuator_dyntype",
    "actuator_dynprm",
    "actuator_gaintype",
    "actuator_gainprm",
    "actuator_biastype",
    "actuator_biasprm",
    "actuator_ctrlrange",
    "actuator_actearly",
    "tendon_actfrclimited",
    "tendon_actfrcrange",
    "wrap_objid",
    "wrap_prm",
    "eq_type",
    "eq_obj1id",
    "eq_obj2id",
    "eq_active0",
)


def _compiled(path: Path) -> tuple[mujoco.MjModel, bytes]:
    model = mujoco.MjModel.from_xml_path(str(path))
    buffer = np.zeros(mujoco.mj_sizeModel(model), np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    return model, buffer.tobytes()


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    out = tmp_path_factory.mktemp("servo") / "gantry-servo.xml"
    assert write_servo(FIGURES, MODELS / "gantry.xml", out) == out
    shutil.copy(MODELS / "scene-servo.xml", out.parent / "scene-servo.xml")
    return out


def test_regenerated_gantry_servo_compiles_to_the_shipped_model(regenerated):
    model, raw = _compiled(regenerated)
    shipped, shipped_raw = _compiled(MODELS / "gantry-servo.xml")
    different = [f for f in FIELDS if not np.array_equal(getattr(model, f), getattr(shipped, f))]
    assert not different, different
    assert model.opt.timestep == shipped.opt.timestep == 0.0005
    assert model.opt.integrator == shipped.opt.integrator
    assert model.nu == shipped.nu == 6 and model.ntendon == shipped.ntendon == 6
    assert raw == shipped_raw  # every compiled array, bit for bit
    # and the scene that includes it
    assert (
        _compiled(regenerated.with_name("scene-servo.xml"))[1]
        == (_compiled(MODELS / "scene-servo.xml")[1])
    )
    # The comparison tells models apart: the ideal-damper gantry is another.
    assert _compiled(MODELS / "gantry.xml")[1] != raw


def test_regenerated_gantry_servo_is_the_shipped_file(regenerated):
    """gantry-servo.xml is written, never edited: the shipped file is what the writer writes
    from the shipped gantry.xml and servo-figures.json (regenerate with
    ``python scripts/fit_axis_mechanics.py --servo --write models/servo-figures.json``)."""
    assert regenerated.read_text() == (MODELS / "gantry-servo.xml").read_text()


def test_the_writer_keeps_gantry_xml_comments_and_writes_the_drive_lines():
    text = servo_mjcf(
        (MODELS / "gantry.xml").read_text(),
        read_servo_figures(FIGURES),
        {a: d.peak_force_n for a, d in DRIVES.items()},
    )
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    root = ET.fromstring(text, parser=parser)
    comments = [c.text for c in root.iter(ET.Comment)]
    assert any(c.startswith(" Conveyor: a static belt") for c in comments)
    assert any(c.startswith(" 0.5 ms, implicitfast") for c in comments)
    assert not any(c.startswith(" 1 ms, implicitfast") for c in comments)
    assert text.startswith("<!--\n  The gantry of gantry.xml with servo drives")
    lines = {t.get("name"): t for t in root.iterfind("tendon/fixed")}
    for a in "xyz":
        line = lines[f"{a}_drive_line"]
        peak = DRIVES[a].peak_force_n
        assert line.get("actuatorfrcrange") == f"-{peak:g} {peak:g}"
    assert [j.get("joint") for j in lines["z_drive_line"]] == ["z_carriage", "z_quill"]
    # The measured bodies keep what they carry in all: the bridge 15 kg, the head 4 kg.
    masses = {
        b.get("name"): float(b.find("inertial").get("mass"))
        for b in root.iter("body")
        if b.find("inertial") is not None  # the axes' bodies (the parts' mass is their geom's)
    }
    z = sum(masses[b] for b in ("z_carriage", "z_quill"))
    y = sum(masses[b] for b in ("y_carriage", "y_head", "y_absorber_a", "y_absorber_b")) + z
    assert masses["x_bridge"] + y == pytest.approx(15.0)
    assert masses["y_head"] + z == pytest.approx(4.0)


def test_the_writer_names_what_gantry_xml_lacks():
    figures = read_servo_figures(FIGURES)
    text = (MODELS / "gantry.xml").read_text().replace('name="x_frame"', 'name="x_fram"', 1)
    with pytest.raises(ValueError, match="x_frame"):
        servo_mjcf(text, figures, {a: d.peak_force_n for a, d in DRIVES.items()})
