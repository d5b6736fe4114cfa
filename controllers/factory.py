"""Design, build and check a controller in one call.

Each factory designs the controller, analyses the loop as implemented around the design
model, and refuses a loop that is not asymptotically stable unless ``allow_unstable=True``.
The analysis is kept on the controller as ``controller.analysis``.
"""

from __future__ import annotations

from .analysis import LoopAnalysis, analyse_loop
from .base import Limits, LinearController
from .design import Weights, design_minimal, design_nmss
from .errors import UnstableLoopError
from .internal_model import InternalModel
from .minimal import MinimalObserverRepetitiveController
from .nmss import NMSSRepetitiveController
from .plant import DiscretePlant
from .threads import single_threaded

__all__ = ["minimal_controller", "nmss_controller"]


def _checked(controller: LinearController, plant: DiscretePlant, allow_unstable: bool, what: str):
    analysis: LoopAnalysis = analyse_loop(plant, controller)
    controller.analysis = analysis
    if not analysis.stable and not allow_unstable:
        raise UnstableLoopError(
            f"the implemented {what} loop is unstable: spectral radius "
            f"{analysis.spectral_radius:.4f} >= 1 (pass allow_unstable=True to build it anyway)",
            analysis,
        )
    return controller


@single_threaded(scipy=False)
def nmss_controller(
    plant: DiscretePlant,
    internal_model: InternalModel,
    *,
    weights: Weights = Weights(),
    variant: str = "exact",
    limits: Limits = Limits(),
    on_nonfinite: str = "raise",
    anti_windup: bool = True,
    observer_poles=None,
    allow_unstable: bool = False,
    state_feedback=None,
) -> NMSSRepetitiveController:
    """An NMSS disturbance-observer repetitive controller, designed and checked
    (``state_feedback``: an earlier design whose K to reuse, see
    :func:`controllers.design.design_nmss`)."""
    design = design_nmss(
        plant,
        internal_model,
        weights=weights,
        variant=variant,
        observer_poles=observer_poles,
        state_feedback=state_feedback,
    )
    controller = NMSSRepetitiveController(
        design, limits=limits, on_nonfinite=on_nonfinite, anti_windup=anti_windup
    )
    return _checked(controller, plant, allow_unstable, f"NMSS ({variant})")


@single_threaded(scipy=False)
def minimal_controller(
    plant: DiscretePlant,
    internal_model: InternalModel,
    *,
    weights: Weights = Weights(),
    limits: Limits = Limits(),
    on_nonfinite: str = "raise",
    anti_windup: bool = True,
    observer_poles=None,
    allow_unstable: bool = False,
) -> MinimalObserverRepetitiveController:
    """A minimal-realization observer repetitive controller, designed and checked."""
    design = design_minimal(plant, internal_model, weights=weights, observer_poles=observer_poles)
    controller = MinimalObserverRepetitiveController(
        design, limits=limits, on_nonfinite=on_nonfinite, anti_windup=anti_windup
    )
    return _checked(controller, plant, allow_unstable, "minimal-realization")
