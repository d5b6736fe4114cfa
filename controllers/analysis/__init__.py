"""Closed-loop analysis of a loop as implemented: plant model plus controller, linear, unsaturated.

The controller's linear model comes from its own compiled step
(:meth:`controllers.base.LinearController.state_space`), not from the design equations, so a
realization that breaks the separation principle shows up here. The signs (the error, the loop,
the exogenous signals and S, T, PS, CS) are those of :data:`SIGN_CONVENTIONS`, their one
statement.

One module per concern:

- :mod:`.loop`: the closed loop's poles (:func:`analyse_loop`), its state matrix
  (:func:`closed_loop_matrix`) and state space with the exogenous signals
  (:func:`closed_loop`), the open loop as python-control sees it (:func:`loop_to_control`),
  the plant's and the controller's frequency responses;
- :mod:`.margins`: the gain, phase and delay margins and the sensitivity peak
  (:func:`stability_margins`), the modulus margin min |1 + L| (:func:`modulus_margin`);
- :mod:`.shapes`: L, S, T, PS and CS on a grid (:func:`loop_shapes`);
- :mod:`.noise`: the H2 norm of T (:func:`noise_gain`, a discrete Lyapunov equation) and its
  share in a band (:func:`band_power`);
- :mod:`.harmonics`: each harmonic's notch (depth, width in period error) and learning factor
  per cycle (:func:`harmonic_analysis`);
- :mod:`.robust`: the small-gain margin against another model of the plant
  (:func:`robust_stability`).
"""

# Each ``_x as _x``: a private helper re-exported for the tests, which check it on its own.
from .harmonics import HarmonicAnalysis, harmonic_analysis
from .loop import (
    SIGN_CONVENTIONS,
    ClosedLoop,
    LoopAnalysis,
    analyse_loop,
    closed_loop,
    closed_loop_matrix,
    controller_response,
    loop_to_control,
    plant_response,
)
from .margins import LoopMargins, modulus_margin, stability_margins
from .noise import band_power, band_powers, noise_gain
from .robust import RobustStability, multiplicative_error, robust_stability
from .shapes import LoopShapes, loop_shapes

__all__ = [
    "SIGN_CONVENTIONS",
    "ClosedLoop",
    "HarmonicAnalysis",
    "LoopAnalysis",
    "LoopMargins",
    "LoopShapes",
    "RobustStability",
    "analyse_loop",
    "band_power",
    "band_powers",
    "closed_loop",
    "closed_loop_matrix",
    "controller_response",
    "harmonic_analysis",
    "loop_shapes",
    "loop_to_control",
    "modulus_margin",
    "multiplicative_error",
    "noise_gain",
    "plant_response",
    "robust_stability",
    "stability_margins",
]
