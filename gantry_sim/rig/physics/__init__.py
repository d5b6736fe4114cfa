"""The MuJoCo gantry, :class:`GantryPhysics`: the one package that knows MuJoCo indices.

Everything else asks by axis name (``"x"``, ``"y"``, ``"z"``) or part number, the way
dm_control's suites give their ``Physics`` named accessors. The class is made of parts, a
module each: the core, the model, the step and the axes' readings (:mod:`.core`), the servo
drives (:mod:`.drives`), the rig's effects (:mod:`.effects`), the rig parameters on the
model (:mod:`.rig_parameters`; their catalogue is :mod:`gantry_sim.rig.parameters`) and the
scene, its parts and its poses for the recordings (:mod:`.scene`).
"""

from ..mjcf import AXES, MODEL_DIR, SCENE, SERVO_SCENE
from ..parameters import MAX_RATING_N, MIN_RATING_N
from .core import MIN_TIMESTEP, GantryPhysics, PhysicsDivergence

__all__ = [
    "AXES",
    "MAX_RATING_N",
    "MIN_RATING_N",
    "MIN_TIMESTEP",
    "MODEL_DIR",
    "SCENE",
    "SERVO_SCENE",
    "GantryPhysics",
    "PhysicsDivergence",
]
