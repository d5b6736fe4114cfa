"""Repetitive controllers for a gantry robot's axes: design, implementation, analysis.

Implements the NMSS disturbance-observer repetitive controller with anti-windup of
"Disturbance Observer Based Repetitive Control System with Non-minimal State Space
Realization and Anti-windup Mechanism", its minimal-realization baseline (sec. 5.1), a PID
and a plug-in repetitive controller as further baselines (the plug-in on the loop's
reference through a ZPETC learning filter, ``ReferenceRepetitiveController``), reference
feedforward for any of them (Tomizuka's ZPETC and a velocity/acceleration feedforward,
``FeedforwardController``), the NMSS controller with an internal
model that follows a period set at run time (``VariablePeriodNMSS``), the
closed-loop analysis of the loop as implemented (poles, margins), and a discrete plant
simulator. Depends on numpy and scipy; python-control is imported only where it is the
method (observer pole placement, the loop's frequency response for its margins) or the
interface (a plant's ``DiscretePlant.from_control`` and ``DiscretePlant.to_control``, a
controller's ``to_control``, a loop's ``loop_to_control``).
"""

from .analysis import (
    LoopAnalysis,
    LoopMargins,
    analyse_loop,
    closed_loop_matrix,
    loop_to_control,
    stability_margins,
)
from .base import Controller, Internals, Limits, LinearController, Snapshot
from .design import (
    VARIANTS,
    MinimalDesign,
    NMSSDesign,
    Weights,
    design_minimal,
    design_nmss,
    lqr_gain,
    observer_gain,
)
from .errors import (
    ConfigurationError,
    ControllersError,
    DesignError,
    ModelError,
    NonFiniteCommandError,
    NonFiniteMeasurementError,
    SimulationError,
    UnstableLoopError,
)
from .factory import minimal_controller, nmss_controller
from .feedforward import (
    FEEDFORWARD_KINDS,
    FeedforwardController,
    VelocityFeedforward,
    ZPETCFeedforward,
    zpetc_design,
)
from .internal_model import REALIZATIONS, InternalModel
from .learning_rc import ReferenceRepetitiveController
from .minimal import MinimalObserverRepetitiveController
from .nmss import NMSSRepetitiveController
from .pid import PIDController
from .plant import DiscretePlant
from .plugin_rc import PlugInRepetitiveController
from .simulation import LoopResult, PlantSimulator, simulate_loop
from .variable_period import PeriodCacheInfo, VariablePeriodNMSS

__all__ = [
    "FEEDFORWARD_KINDS",
    "REALIZATIONS",
    "VARIANTS",
    "ConfigurationError",
    "Controller",
    "ControllersError",
    "DesignError",
    "DiscretePlant",
    "FeedforwardController",
    "InternalModel",
    "Internals",
    "Limits",
    "LinearController",
    "LoopAnalysis",
    "LoopMargins",
    "LoopResult",
    "MinimalDesign",
    "MinimalObserverRepetitiveController",
    "ModelError",
    "NMSSDesign",
    "NMSSRepetitiveController",
    "NonFiniteCommandError",
    "NonFiniteMeasurementError",
    "PIDController",
    "PeriodCacheInfo",
    "PlantSimulator",
    "PlugInRepetitiveController",
    "ReferenceRepetitiveController",
    "SimulationError",
    "Snapshot",
    "UnstableLoopError",
    "VariablePeriodNMSS",
    "VelocityFeedforward",
    "Weights",
    "ZPETCFeedforward",
    "analyse_loop",
    "closed_loop_matrix",
    "design_minimal",
    "design_nmss",
    "loop_to_control",
    "lqr_gain",
    "minimal_controller",
    "nmss_controller",
    "observer_gain",
    "simulate_loop",
    "stability_margins",
    "zpetc_design",
]
