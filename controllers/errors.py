"""Exceptions of the ``controllers`` package.

Every exception derives from :class:`ControllersError` and from the built-in
exception a caller would expect, so ``except ValueError`` still catches bad input.
"""

from __future__ import annotations

__all__ = [
    "ConfigurationError",
    "ControllersError",
    "DesignError",
    "ModelError",
    "NonFiniteCommandError",
    "NonFiniteMeasurementError",
    "SimulationError",
    "UnstableLoopError",
]


class ControllersError(Exception):
    """Base class of every error raised by ``controllers``."""


class ConfigurationError(ControllersError, ValueError):
    """A controller option is out of its range (limits, policies, names)."""


class ModelError(ControllersError, ValueError):
    """A plant or internal-model description breaks a rule (coefficients, period, roots)."""


class DesignError(ControllersError, ValueError):
    """A controller cannot be designed from the given model and weights."""


class UnstableLoopError(DesignError):
    """The loop as implemented (plant model plus controller) is not asymptotically stable.

    Attributes
    ----------
    analysis : controllers.analysis.LoopAnalysis
        The analysis that found the loop unstable, so nothing computed is lost.
    """

    def __init__(self, message: str, analysis) -> None:
        super().__init__(message)
        self.analysis = analysis


class NonFiniteMeasurementError(ControllersError, FloatingPointError):
    """A controller was given a non-finite measurement or reference and is set to raise."""


class NonFiniteCommandError(ControllersError, FloatingPointError):
    """A controller's step would give a non-finite command or state from finite inputs (a
    measurement so large that the arithmetic overflows), and the step was refused: the state
    is as it was before it. Raised by a compiled kernel, and by a controller set to raise.

    A sibling of :class:`NonFiniteMeasurementError` with the same bases: ``except
    FloatingPointError`` (or ``ControllersError``) catches both.
    """


class SimulationError(ControllersError, RuntimeError):
    """A closed-loop simulation stopped on a fault.

    Attributes
    ----------
    partial : controllers.simulation.LoopResult
        The samples simulated before the fault.
    """

    def __init__(self, message: str, partial) -> None:
        super().__init__(message)
        self.partial = partial
