"""Write ``models/gantry-servo.xml``: ``models/gantry.xml`` with the servo drives' figures.

The servo drives' figures (``models/servo-figures.json``, fitted by
:func:`.mechanics_fit.fit_servo`) are written into the ideal-damper gantry through
:mod:`xml.etree.ElementTree`, the comments kept: the fitted masses, stiffnesses and dampings
of the flexible bodies, Z's rotor inertia (``armature``) and friction, one drive line
(a fixed tendon whose ``actuatorfrcrange`` is the motor's peak force,
:data:`gantry_sim.rig.servo.DRIVES`) per axis, the PI velocity loop's two actuators per axis,
and the servo scene's physics step (:data:`.axis_mechanics.SERVO_TIMESTEP`). Figures are
written with six significant digits.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from ..rig.servo import DRIVES
from .axis_mechanics import SERVO_TIMESTEP, TOPOLOGY

__all__ = [
    "BodyFigures",
    "ServoFigures",
    "read_servo_figures",
    "servo_mjcf",
    "write_servo",
]

# The servo scene's comments: its header (before <mujoco>), its physics step's note, the note on
# the drive lines and the one on the actuators (each comment's text, between <!-- and -->).
SERVO_HEADER = """
  The gantry of gantry.xml with servo drives (the default, [rig] drive = "servo"): each axis a
  servo amplifier in velocity mode, a PI velocity loop whose force is clamped to the motor's
  peak rating (gantry_sim.rig.servo). Written by scripts/fit_axis_mechanics.py (its servo
  write mode, see its docstring) from gantry.xml and models/servo-figures.json: edit those,
  not this file. Masses, stiffnesses, dampings and loop gains are fitted to the rig's axis
  models; models/README.md ("The servo drives") lists each with its source.
"""
STEP_NOTE = (
    " 0.5 ms, implicitfast: the step resolves the velocity loops (each loop's time constant\n"
    "       over its carriage is at least two steps) and the figures converge: a run at a 4 times\n"
    "       finer step gives the same errors and motor forces within a few per cent (gantry-sim\n"
    "       study convergence). No auto-reset: a diverging run must stop with an error, never\n"
    "       restart silently. Sleep: bodies at rest (the parked parts) are skipped until moved,\n"
    "       which changes no result (tested). "
)
LINES_NOTE = " The drives' lines: Z's acts on the carriage and, weakly, the quill. "
ACTUATORS_NOTE = (
    " Servo amplifiers in velocity mode (gantry_sim.rig.servo): the command u (V) sets\n"
    "         the velocity demand Kvc u; a PI velocity loop, the proportional part <axis>_drive,\n"
    "         kv (Kvc u - v), after a first-order lag on Y and Z standing for the drive's delay,\n"
    "         and the integral part <axis>_drive_i, ki (Kvc integral(u) - q), both on the axis's\n"
    "         drive tendon, whose actuatorfrcrange clamps their sum to the peak force rating. "
)
# gantry.xml's comments that the servo scene replaces: its physics step's note, and the note
# on Z's drive line (which the drive lines replace).
_GANTRY_STEP_NOTE = " 1 ms, implicitfast:"
_GANTRY_LINE_NOTE = " The Z drive"
# The measured bodies that carry another axis (the MJCF's nesting): X's bridge carries Y,
# Y's head carries Z.
_CARRIES = {"x_bridge": "y", "y_head": "z"}


class BodyFigures(NamedTuple):
    """A flexible body's figures: its own mass (kg; None keeps gantry.xml's), its joint's
    stiffness (N/m) and damping (N s/m)."""

    mass: float | None
    stiffness: float
    damping: float


@dataclass(frozen=True)
class ServoFigures:
    """One axis's servo figures: the PI loop's ``kv`` (N s/m) and ``ki`` (N/m), the velocity
    constant ``kvc`` ((m/s)/V), the drive lag (s, 0: none), each flexible body's figures by
    MJCF name, and the carriage's ``armature`` (kg), ``frictionloss`` (N) and the drive line's
    coefficient on the quill, each None where gantry.xml's stays."""

    kv: float
    ki: float
    kvc: float
    lag: float
    bodies: dict[str, BodyFigures]
    armature: float | None = None
    frictionloss: float | None = None
    quill_coef: float | None = None


def read_servo_figures(path: str | Path) -> dict[str, ServoFigures]:
    """Each axis's figures from ``models/servo-figures.json`` at ``path``: per axis ``kv``,
    ``ki``, ``kvc``, ``lag``, the ``masses`` of the free bodies and the ``springs``
    (stiffness, damping) by joint, and Z's ``armature``, ``frictionloss`` and ``quill_coef``.
    The measured bodies (X's bridge, Y's head) keep the 15 kg and 4 kg they carry in all
    (:data:`.axis_mechanics.TOPOLOGY`): their own mass is that less the axes they carry.

    Raises
    ------
    OSError
        If the file cannot be read.
    KeyError, ValueError
        If the file is not JSON with the figures above.
    """
    fig = json.loads(Path(path).read_text())
    out = {}
    for a in TOPOLOGY:
        f = fig[a]
        fixed = {b.name: b.mass for b in TOPOLOGY[a].bodies}
        bodies = {}
        for b, (k, d) in f["springs"].items():
            mass = f["masses"].get(b)
            if b in _CARRIES:  # its own mass: all it carries less the axis mounted on it
                axis = _CARRIES[b]
                mass = fixed[b] - TOPOLOGY[axis].carried_mass(fig[axis]["masses"])
            bodies[b] = BodyFigures(mass, k, d)
        out[a] = ServoFigures(
            kv=f["kv"],
            ki=f["ki"],
            kvc=f["kvc"],
            lag=f["lag"],
            bodies=bodies,
            armature=f.get("armature"),
            frictionloss=f.get("frictionloss"),
            quill_coef=f.get("quill_coef"),
        )
    return out


def _g(x: float) -> str:
    return f"{x:.6g}"


def _named(root: ET.Element, tag: str, name: str) -> ET.Element:
    """The element ``tag`` called ``name`` anywhere under ``root``."""
    found = root.find(f".//{tag}[@name='{name}']")
    if found is None:
        raise ValueError(f"gantry.xml has no <{tag} name={name!r}>")
    return found


def _comment_at(parent: ET.Element, start: str) -> int:
    """The index in ``parent`` of its comment whose text starts with ``start``."""
    for i, child in enumerate(parent):
        if child.tag is ET.Comment and (child.text or "").startswith(start):
            return i
    raise ValueError(f"gantry.xml has no comment {start.strip()!r}... in <{parent.tag}>")


def _child(tag, attrs: dict[str, str], tail: str, text: str | None = None) -> ET.Element:
    element = ET.Element(tag, attrs)
    element.text, element.tail = text, tail
    return element


def _comment(text: str, tail: str) -> ET.Element:
    element = ET.Comment(text)
    element.tail = tail
    return element


def _drive_lines(figures: dict[str, ServoFigures], peak: dict[str, float]) -> list[ET.Element]:
    """Each axis's drive line: a fixed tendon on its carriage (and Z's quill)."""
    out = []
    for a, f in figures.items():
        line = _child(
            "fixed",
            {
                "name": f"{a}_drive_line",
                "actuatorfrclimited": "true",
                "actuatorfrcrange": f"-{peak[a]:g} {peak[a]:g}",
            },
            "\n    ",
            "\n      ",
        )
        joints = [(f"{a}_carriage", "1")]
        if f.quill_coef:
            joints.append(("z_quill", _g(f.quill_coef)))
        for j, (joint, coef) in enumerate(joints):
            last = j == len(joints) - 1
            line.append(
                _child("joint", {"joint": joint, "coef": coef}, "\n    " if last else "\n      ")
            )
        out.append(line)
    return out


def _actuators(figures: dict[str, ServoFigures]) -> list[ET.Element]:
    """Each axis's PI velocity loop: its proportional and integral actuators."""
    out = []
    for a, f in figures.items():
        lag = {"dyntype": "filterexact", "actearly": "true", "dynprm": _g(f.lag)} if f.lag else {}
        common = {"tendon": f"{a}_drive_line", "ctrlrange": "-10 10"}
        proportional = {"name": f"{a}_drive", **common, **lag, "gainprm": _g(f.kv * f.kvc)}
        proportional |= {"biastype": "affine", "biasprm": f"0 0 -{_g(f.kv)}"}
        integral = {"name": f"{a}_drive_i", **common, "dyntype": "integrator"}
        integral |= {"gainprm": _g(f.ki * f.kvc), "biastype": "affine"}
        integral["biasprm"] = f"0 -{_g(f.ki)} 0"
        out += [_child("general", proportional, "\n    "), _child("general", integral, "\n    ")]
    return out


def servo_mjcf(gantry_xml: str, figures: dict[str, ServoFigures], peak: dict[str, float]) -> str:
    """The text of ``gantry-servo.xml``: ``gantry_xml`` (gantry.xml's text) with each axis's
    servo figures and its drive line's peak force ``peak`` (N) written in.

    Raises
    ------
    xml.etree.ElementTree.ParseError
        If ``gantry_xml`` is not XML.
    ValueError
        If it lacks a body, joint, tendon, comment or option the figures go into.
    """
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    root = ET.fromstring(gantry_xml, parser=parser)
    for a, f in figures.items():
        for body, b in f.bodies.items():
            if b.mass is not None:
                inertial = _named(root, "body", body).find("inertial")
                if inertial is None:
                    raise ValueError(f"gantry.xml's body {body!r} has no <inertial>")
                inertial.set("mass", _g(b.mass))
            joint = _named(root, "joint", body)
            joint.set("stiffness", _g(b.stiffness))
            joint.set("damping", _g(b.damping))
        carriage = _named(root, "joint", f"{a}_carriage")
        if f.armature:
            carriage.set("armature", _g(f.armature))
        if f.frictionloss is not None:
            carriage.set("frictionloss", _g(f.frictionloss))

    # The drive lines take the place of gantry.xml's Z drive line and its note.
    tendon = root.find("tendon")
    if tendon is None:
        raise ValueError("gantry.xml has no <tendon>")
    at = _comment_at(tendon, _GANTRY_LINE_NOTE)
    z_line = _named(tendon, "fixed", "z_drive_line")
    lines = _drive_lines(figures, peak)
    lines[-1].tail = z_line.tail
    tendon.remove(z_line)
    tendon.remove(tendon[at])
    tendon[at:at] = [_comment(LINES_NOTE, "\n    "), *lines]

    actuator = root.find("actuator")
    if actuator is None:
        raise ValueError("gantry.xml has no <actuator>")
    generals = _actuators(figures)
    generals[-1].tail = actuator[-1].tail if len(actuator) else "\n  "
    actuator[:] = [_comment(ACTUATORS_NOTE, "\n    "), *generals]

    # The servo scene's own physics step and its note (gantry.xml keeps its 1 ms).
    at = _comment_at(root, _GANTRY_STEP_NOTE)
    root[at].text = STEP_NOTE
    option = root.find("option")
    if option is None or option.get("timestep") != "0.001":
        raise ValueError('gantry.xml has no <option timestep="0.001">')
    option.set("timestep", f"{SERVO_TIMESTEP:g}")
    body = ET.tostring(root, encoding="unicode")
    return f"<!--{SERVO_HEADER}-->\n{body}\n"


def write_servo(
    figures_path: str | Path, gantry: str | Path | None = None, out: str | Path | None = None
) -> Path:
    """Write ``gantry-servo.xml`` from ``gantry.xml`` and the figures at ``figures_path``
    (:func:`read_servo_figures`), with the peak forces of :data:`gantry_sim.rig.servo.DRIVES`.

    Parameters
    ----------
    figures_path : str or Path
        ``servo-figures.json``.
    gantry : str or Path, optional
        ``gantry.xml`` (default: the packaged one, :data:`gantry_sim.rig.mjcf.GANTRY`).
    out : str or Path, optional
        The file written (default: ``gantry-servo.xml`` beside ``gantry``).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    OSError
        If a file cannot be read or written.
    ValueError
        If the figures or gantry.xml are not as :func:`servo_mjcf` needs.
    """
    from ..rig.mjcf import GANTRY

    gantry = Path(gantry) if gantry is not None else GANTRY
    out = Path(out) if out is not None else gantry.with_name("gantry-servo.xml")
    figures = read_servo_figures(figures_path)
    text = servo_mjcf(gantry.read_text(), figures, {a: DRIVES[a].peak_force_n for a in figures})
    out.write_text(text)
    return out
