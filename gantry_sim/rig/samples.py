"""What the gantry environment returns and raises: each period's samples, the rig's events.

:meth:`gantry_sim.rig.env.GantryEnv.step` returns a :class:`Sample` per control period, with
each axis's :class:`AxisSample` and the period's events (the task's and the rig's
:class:`RigEvent`); a non-finite drive input raises :class:`DriveInputError`.
"""

from __future__ import annotations

from typing import NamedTuple

from .task import TaskEvent

__all__ = ["AxisSample", "DriveInputError", "RigEvent", "Sample"]


class AxisSample(NamedTuple):
    """One axis in one control period.

    ``position`` is the true (noise-free) position the sensor read before the effects,
    ``measurement`` what the controller was given; ``disturbance`` the volts the effects added
    to the drive input, which received ``applied + disturbance``. The remaining fields are the
    controller's :class:`controllers.Internals` of the period (``controller_error`` is its
    e(k), the model's prediction when it held its command on a fault).
    """

    reference: float  # m
    measurement: float  # m
    position: float  # m
    disturbance: float  # V
    controller_error: float  # m
    command: float  # V, before saturation
    applied: float  # V, sent to the drive
    u_tilde: float  # V
    disturbance_estimate: float  # V at the drive
    saturated: bool
    fault: bool
    predicted_error: float  # m

    @property
    def error(self) -> float:
        """Tracking error: true position - reference (m)."""
        return self.position - self.reference


class DriveInputError(RuntimeError):
    """A non-finite drive input (the controller's command plus the effects' volts) reached
    the environment, whose axis's controller is set to raise on non-finite values."""

    def __init__(self, message: str, axis: str, time: float) -> None:
        super().__init__(message)
        self.axis = axis
        self.time = time


class RigEvent(NamedTuple):
    """An event of the rig itself: ``kind`` ``"end_stop"`` when ``axis``'s carriage reached
    an end stop of its travel at ``time`` (s); with servo drives, ``"force_limit"`` when its
    motor force reached its limit, ``"fold_back"`` when the I^2 t fold-back lowered that
    limit to the continuous rating."""

    time: float
    kind: str
    axis: str


class Sample(NamedTuple):
    """What :meth:`gantry_sim.rig.env.GantryEnv.step` returns: period ``index``, its ``time``
    (s), each axis's :class:`AxisSample` by name, and the events of the period (after its
    physics): the task's (:class:`gantry_sim.rig.task.TaskEvent`) and the rig's
    (:class:`RigEvent`)."""

    index: int
    time: float
    axes: dict[str, AxisSample]
    events: tuple[TaskEvent, ...]
