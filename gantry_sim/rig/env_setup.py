"""What the gantry environment makes of its arguments before a run.

:class:`gantry_sim.rig.env.GantryEnv` checks its controllers (:func:`check_controllers`,
:func:`check_controller`), its references (:func:`cycle_references`), its rig
(:func:`axis_rigs`) and its belt (:func:`checked_belt`), and composes its effects' hooks
(:func:`effect_hooks`) into each axis's :class:`Lane` of the per-period loop;
:func:`takes_preview` says which controllers it gives the reference's preview.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import NamedTuple

import numpy as np

from controllers import Controller
from controllers.feedforward import FeedforwardController

from .axis_rig import AxisRig, drive_rig
from .belt import BeltProfile
from .effects import Effect
from .mjcf import AXES
from .task import TaskSpec

__all__ = [
    "EffectHooks",
    "Lane",
    "axis_rigs",
    "check_controller",
    "check_controllers",
    "checked_belt",
    "cycle_references",
    "effect_hooks",
    "summed_drive",
    "takes_preview",
]


def takes_preview(controller: object) -> bool:
    """Whether the environment gives ``controller`` the reference's preview before each of
    its steps: a :class:`controllers.feedforward.FeedforwardController` (or a subclass), or
    any controller with a ``set_preview(future)`` method and an int ``preview`` p, which then
    receives r(k) .. r(k + p) (a wrapper of a feedforward controller passes it on)."""
    if isinstance(controller, FeedforwardController):
        return True
    preview = getattr(controller, "preview", None)
    return (
        callable(getattr(controller, "set_preview", None))
        and isinstance(preview, int)
        and not isinstance(preview, bool)
        and preview >= 0
    )


def check_controller(axis: str, c: object, task: TaskSpec) -> None:
    """Check that ``c`` can drive ``axis`` in ``task``.

    Raises
    ------
    TypeError
        If ``c`` is not a :class:`controllers.Controller`.
    ValueError
        If ``c`` is designed for another control period than the task's, or (its
        ``designed_for_axis``) for another axis.
    """
    if not isinstance(c, Controller):
        raise TypeError(
            f"the {axis} controller must be a controllers.Controller; got {type(c).__name__}"
        )
    if abs(c.dt - task.control_dt) > 1e-12:
        raise ValueError(
            f"the {axis} controller is designed for {c.dt} s but the task runs at "
            f"{task.control_dt} s"
        )
    designed = c.__dict__.get("designed_for_axis") if hasattr(c, "__dict__") else None
    if isinstance(designed, str) and axis in AXES and designed != axis:
        raise ValueError(
            f"the {axis} controller was designed for axis {designed} (its model and "
            f"limits); design one for axis {axis}"
        )


def check_controllers(
    controllers: Mapping[str, Controller], effects: Sequence[Effect], task: TaskSpec
) -> None:
    """Check the environment's controllers, one per axis of :data:`~gantry_sim.rig.mjcf.AXES`
    and each its own instance, and those its ``effects`` switch in (:func:`check_controller`).

    Raises
    ------
    TypeError
        If an effect is not an :class:`~gantry_sim.rig.effects.Effect`, or a controller not
        a :class:`controllers.Controller`.
    ValueError
        If the axes are not :data:`~gantry_sim.rig.mjcf.AXES`, two axes share one controller
        instance, or a controller does not fit its axis or the task.
    """
    if set(controllers) != set(AXES):
        raise ValueError(f"controllers must be given for axes {AXES}; got {sorted(controllers)}")
    seen: dict[int, str] = {}
    for axis in AXES:
        c = controllers[axis]
        if id(c) in seen:
            raise ValueError(
                f"axes {seen[id(c)]} and {axis} are given the same controller instance "
                f"({type(c).__name__}); each axis needs its own (a controller holds one "
                "loop's state)"
            )
        seen[id(c)] = axis
    for axis, c in controllers.items():
        check_controller(axis, c, task)
    for e in effects:
        if not isinstance(e, Effect):
            raise TypeError(f"effects must be gantry_sim.rig.effects.Effect; got {e!r}")
        if hasattr(e, "controller"):
            check_controller(getattr(e, "axis", "?"), e.controller, task)


def cycle_references(
    task: TaskSpec, references: Mapping[str, np.ndarray] | None
) -> dict[str, list[float]]:
    """Each axis's one-cycle reference (m, ``task.samples_per_cycle`` samples): the task's,
    or the one ``references`` gives.

    Raises
    ------
    ValueError
        If a reference is given for an unknown axis, or is not one cycle of finite samples.
    """
    N = task.samples_per_cycle
    refs = {a: r.tolist() for a, r in task.references().items()}
    for a, r in (references or {}).items():
        r = np.asarray(r, dtype=float)
        if a not in AXES or r.shape != (N,) or not np.all(np.isfinite(r)):
            raise ValueError(f"reference of axis {a!r} must be {N} finite samples (one cycle)")
        refs[a] = r.tolist()
    return refs


def axis_rigs(drive: str, rig: Mapping[str, AxisRig] | None) -> dict[str, AxisRig]:
    """Each axis's :class:`~gantry_sim.rig.axis_rig.AxisRig`: the one ``rig`` gives, else
    the drives' own (:func:`~gantry_sim.rig.axis_rig.drive_rig` of drive kind ``drive``).

    Raises
    ------
    TypeError
        If ``rig`` is not a mapping, or one of its values not an AxisRig.
    ValueError
        If ``rig`` names an unknown axis.
    """
    rigs = dict(drive_rig(drive))
    if rig is not None and not isinstance(rig, Mapping):
        raise TypeError(f"rig must be a mapping of axis name to AxisRig; got {rig!r}")
    for a, r in (rig or {}).items():
        if a not in AXES:
            raise ValueError(f"rig of unknown axis {a!r}; known: {', '.join(AXES)}")
        if not isinstance(r, AxisRig):
            raise TypeError(f"the rig of axis {a} must be an AxisRig; got {type(r).__name__}")
        rigs[a] = r
    return rigs


def checked_belt(belt: BeltProfile | None, task: TaskSpec, references: object) -> BeltProfile:
    """The conveyor's speed over time: ``belt``, or by default constant at the task's
    ``conveyor_speed``.

    Raises
    ------
    TypeError
        If ``belt`` is not a :class:`~gantry_sim.rig.belt.BeltProfile`.
    ValueError
        If its nominal speed is not the task's, or it varies while ``references`` (the
        environment's own references, when any are given) replace the task's.
    """
    if belt is None:
        belt = BeltProfile(speed_m_s=task.conveyor_speed)
    if not isinstance(belt, BeltProfile):
        raise TypeError(f"belt must be a BeltProfile; got {type(belt).__name__}")
    if not math.isclose(belt.speed_m_s, task.conveyor_speed, rel_tol=1e-12):
        raise ValueError(
            f"the belt's nominal speed {belt.speed_m_s} m/s must be the task's "
            f"conveyor_speed {task.conveyor_speed} m/s"
        )
    if references and belt.varies:
        raise ValueError(
            "references cannot be given with a belt whose speed varies: the task then "
            "follows the belt, its references the cycle's at the belt's phase"
        )
    return belt


def summed_drive(axis: str, drives: Sequence[Callable]) -> Callable[[float], float] | None:
    """One function of time for an axis's drive hooks ``drive(axis, t)`` (V): None when
    there is none, the hook itself, or their sum."""
    if not drives:
        return None
    if len(drives) == 1:
        (drive,) = drives
        return lambda t: drive(axis, t)
    return lambda t: sum(d(axis, t) for d in drives)


class EffectHooks(NamedTuple):
    """The hooks of an environment's effects (:meth:`gantry_sim.rig.effects.Effect.hooks`),
    each in the effects' order: only the hooks each effect overrides."""

    resets: tuple[Callable, ...]  # reset(env, seed)
    begin: tuple[Callable, ...]  # begin_period(env, k, t)
    end: tuple[Callable, ...]  # end_period(env, k, sample)
    measure: tuple[Callable, ...]  # measure(j, k, y), after the first effect's (inline)
    drives: dict[str, Callable[[float], float] | None]  # per axis, summed_drive's


def effect_hooks(effects: Sequence[Effect]) -> EffectHooks:
    """The hooks of ``effects`` as the per-period loop calls them. The first effect is the
    sensor noise, whose ``measure`` the loop applies inline: its hook is left out. An
    effect's ``drive`` acts on its ``axis`` (every axis when it has none)."""
    hooks = [(e, e.hooks()) for e in effects]
    drives = {
        a: [e.drive for e, h in hooks if "drive" in h and getattr(e, "axis", a) == a] for a in AXES
    }
    return EffectHooks(
        resets=tuple(e.reset for e, h in hooks if "reset" in h),
        begin=tuple(e.begin_period for e, h in hooks if "begin_period" in h),
        end=tuple(e.end_period for e, h in hooks if "end_period" in h),
        measure=tuple(e.measure for e, h in hooks[1:] if "measure" in h),
        drives={a: summed_drive(a, drives[a]) for a in AXES},
    )


class Lane(NamedTuple):
    """One axis as the per-period loop reads it, in :data:`~gantry_sim.rig.mjcf.AXES`
    order."""

    index: int  # the axis's place in AXES
    axis: str
    reference: list[float]  # the one-cycle reference (m)
    encoder_resolution: float  # m per count; 0 for none
    measure: tuple[Callable, ...]  # the effects' measure hooks after the noise
    drive: Callable[[float], float] | None  # the effects' drive volts over time
