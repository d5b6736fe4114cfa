"""The axes' drive kinds, the catalogue a scenario's ``[rig] drive`` names: for each, its MJCF
scene, its sensors' default noise and what it is. Everything else that depends on the drive
is derived from these records: the scene's path (:func:`gantry_sim.rig.mjcf.drive_scene`),
the default rig (:func:`gantry_sim.rig.axis_rig.drive_rig`), a physics' own kind
(:attr:`gantry_sim.rig.physics.GantryPhysics.drive`). Kept free of MuJoCo: the command line's
parser reads it.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "DEFAULT_DRIVE",
    "DRIVE_CATALOGUE",
    "DRIVE_KINDS",
    "DriveKind",
    "drive_kind",
    "drives_text",
]


@dataclass(frozen=True)
class DriveKind:
    """One kind of axis drive.

    Attributes
    ----------
    name : what a scenario's ``[rig] drive`` and ``--drive`` say.
    scene : the MJCF scene (a file of ``models/``) whose axes have these drives.
    servo : are they servo amplifiers (force-limited PI velocity loops with a DAC and an I^2 t
        fold-back, :mod:`gantry_sim.rig.servo`)?
    noise_std_m : the position sensors' default noise (m).
    summary : what they are, in a line.
    """

    name: str
    scene: str
    servo: bool
    noise_std_m: float
    summary: str


DRIVE_CATALOGUE: dict[str, DriveKind] = {
    d.name: d
    for d in (
        DriveKind(
            "servo",
            "scene-servo.xml",
            True,
            # none: the measurement is the encoder's count alone (models/README.md, "The
            # servo drives")
            0.0,
            "servo amplifiers in velocity mode: force-limited PI velocity loops "
            "(models/gantry-servo.xml)",
        ),
        DriveKind(
            "ideal-damper",
            "scene.xml",
            False,
            # the paper's 0.01 mm of electrical noise (its case study)
            10e-6,
            "a force proportional to the command less a stiff velocity feedback, with no "
            "force limit (models/gantry.xml)",
        ),
    )
}
DRIVE_KINDS: tuple[str, ...] = tuple(DRIVE_CATALOGUE)
DEFAULT_DRIVE = "servo"


def drive_kind(name: str) -> DriveKind:
    """The catalogue's record of drive kind ``name``; an unknown name raises ValueError."""
    if not isinstance(name, str):
        raise TypeError(f"a drive kind is a name (str); got {name!r}")
    try:
        return DRIVE_CATALOGUE[name]
    except KeyError:
        raise ValueError(
            f"drive kind {name!r} is unknown; known: {', '.join(DRIVE_KINDS)}"
        ) from None


def drives_text(quote: str = '"') -> str:
    """The drive kinds in a sentence, from the catalogue: the configuration reference's and
    the command line's help. ``quote`` wraps each name (a backtick and a quote for the
    reference's Markdown)."""
    parts = []
    for d in DRIVE_CATALOGUE.values():
        default = " (the default)" if d.name == DEFAULT_DRIVE else ""
        noise = (
            f"the position sensors' default noise {d.noise_std_m * 1e6:g} um"
            if d.noise_std_m
            else "no position sensor noise by default"
        )
        parts.append(f"{quote}{d.name}{quote[::-1]}{default}: {d.summary}, {noise}")
    return "; or ".join(parts)
