"""The axes' drive kinds a scenario's ``[rig] drive`` names, and the default one.

``"servo"`` (the default): servo amplifiers in velocity mode, force-limited PI velocity loops
(models/gantry-servo.xml, :mod:`gantry_sim.rig.servo`); ``"ideal-damper"``: the earlier
drives of models/gantry.xml, a force proportional to the command less a stiff velocity
feedback, with no force limit. Kept free of MuJoCo: the command line's parser reads it.
"""

from __future__ import annotations

__all__ = ["DEFAULT_DRIVE", "DRIVE_KINDS"]

DRIVE_KINDS = ("servo", "ideal-damper")
DEFAULT_DRIVE = "servo"
