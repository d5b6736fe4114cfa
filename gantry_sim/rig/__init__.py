"""The simulated rig: the MJCF gantry and its facts (:mod:`.mjcf`, :mod:`.physics`, the one
package that knows MuJoCo indices, and the rig parameters' catalogue, :mod:`.parameters`),
the rig's published axis models (:mod:`.axis_models`), the pick-and-place task
(:mod:`.task`), the steppable environment (:mod:`.env`) and the effects it composes
(:mod:`.effects`), and batch runs over it (:mod:`.run`)."""

from .effects import (
    DEFAULT_NOISE_STD,
    Effect,
    InputDisturbance,
    PayloadChange,
    SensorNoise,
    Switch,
    SwitchRecord,
)
from .env import AxisSample, GantryEnv, Sample
from .mjcf import AXES
from .physics import GantryPhysics, PhysicsDivergence
from .run import AxisSeries, GantryRun, GantryRunError, Scene, run_gantry
from .task import CONTROL_DT, TaskCounts, TaskError, TaskEvent, TaskSpec

__all__ = [
    "AXES",
    "CONTROL_DT",
    "DEFAULT_NOISE_STD",
    "AxisSample",
    "AxisSeries",
    "Effect",
    "GantryEnv",
    "GantryPhysics",
    "GantryRun",
    "GantryRunError",
    "InputDisturbance",
    "PayloadChange",
    "PhysicsDivergence",
    "Sample",
    "Scene",
    "SensorNoise",
    "Switch",
    "SwitchRecord",
    "TaskCounts",
    "TaskError",
    "TaskEvent",
    "TaskSpec",
    "run_gantry",
]
