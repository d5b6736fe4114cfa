"""Closed-loop analysis of a loop as implemented: plant model plus controller, linear, unsaturated.

The controller's linear model comes from its own compiled step
(:meth:`controllers.base.LinearController.state_space`), not from the design equations, so a
realization that breaks the separation principle shows up here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import LinearController
from .plant import DiscretePlant

__all__ = ["LoopAnalysis", "analyse_loop", "closed_loop_matrix"]


@dataclass(frozen=True)
class LoopAnalysis:
    """Poles of the implemented closed loop.

    Attributes
    ----------
    poles : ndarray of complex, shape (n_plant + n_controller,)
        Eigenvalues of the closed-loop state matrix, sorted by decreasing magnitude.
    spectral_radius : float
        max |pole|; the loop is asymptotically stable when it is below 1.
    """

    poles: np.ndarray
    spectral_radius: float

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0


def closed_loop_matrix(plant: DiscretePlant, controller: LinearController) -> np.ndarray:
    """State matrix of [plant state; controller state] with the plant in the canonical form
    of eqs. (18)-(19) (input u, output e: the reference and disturbances are exogenous)."""
    A_p, B_p, C_p = plant.canonical_matrices()
    A_c, B_c, C_c, D_c = controller.state_space()
    return np.block([[A_p + B_p @ D_c @ C_p, B_p @ C_c], [B_c @ C_p, A_c]])


def analyse_loop(plant: DiscretePlant, controller: LinearController) -> LoopAnalysis:
    """Poles and spectral radius of ``controller`` closed around ``plant``."""
    poles = np.linalg.eigvals(closed_loop_matrix(plant, controller))
    poles = poles[np.argsort(-np.abs(poles), kind="stable")]
    return LoopAnalysis(poles=poles, spectral_radius=float(np.max(np.abs(poles))))
