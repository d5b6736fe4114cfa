"""A gantry run's plan: its length, seed, each axis's controller and the scheduled switches,
the scenario's choices with the command line's overrides applied, and the settings each
controller is designed with."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

from ..config.scenario import MAX_RUN_SAMPLES, Scenario
from ..design.catalogue import FEEDFORWARD_NAMES
from ..design.kinds import (
    DEFAULT_FEEDFORWARD,
    FEEDFORWARD_OPTION,
    KINDS,
    build_controller,
    build_plugin,
    check_kind,
    is_builtin,
    resolve_factory,
    shadowed_plugin,
)
from ..design.names import DEFAULT_MODEL
from ..rig.mjcf import AXES
from ..rig.task import duration_samples
from .overrides import OverrideError, parse_controller, parse_switch

__all__ = [
    "GantryPlan",
    "PlannedSwitch",
    "controller_settings",
    "controllers_as_run",
    "design_controller",
    "feedforward_of",
    "plan_gantry",
]

_HARMONIC_KINDS = ("nmss", "nmss-paper", "minimal")


class PlannedSwitch(NamedTuple):
    """A controller switch a run's plan holds: ``axis`` hands over at ``at_s`` (s) to a
    controller of ``kind``."""

    axis: str
    at_s: float
    kind: str


class _Candidate(NamedTuple):
    """A switch while the plan is made: given on the command line (else in the file), with
    the feedforward given for its kind (or None)."""

    axis: str
    at_s: float
    kind: str
    given: bool
    feedforward: str | None


@dataclass(frozen=True)
class GantryPlan:
    """What a gantry run will do: the scenario with the overrides applied."""

    scenario: Scenario
    cycles: int | None
    duration_s: float | None
    seed: int
    kinds: dict[str, str]  # axis -> the kind that drives it from the start
    switches: tuple[PlannedSwitch, ...]  # in time order
    notes: tuple[str, ...] = ()  # what the overrides made moot (said at the run's start)
    # axis -> feedforward given on the command line (AXIS=KIND+FEEDFORWARD) for its kind
    feedforward: dict[str, str] = field(default_factory=dict)
    # index into switches -> the feedforward given for that switch's kind
    # (AXIS=KIND+FEEDFORWARD@SECONDS)
    switch_feedforward: dict[int, str] = field(default_factory=dict)

    @property
    def steps(self) -> int:
        task = self.scenario.task
        if self.cycles is not None:
            return self.cycles * task.samples_per_cycle
        return duration_samples(self.duration_s, task.control_dt)  # rounded up


def plan_gantry(
    scenario: Scenario,
    *,
    cycles: int | None = None,
    seed: int | None = None,
    controllers: Sequence[str] = (),
    switches: Sequence[str] = (),
) -> GantryPlan:
    """The scenario's run with ``cycles``, ``seed`` and the ``AXIS=KIND`` controller and
    ``AXIS=KIND@SECONDS`` switch overrides applied. Raises ValueError (OverrideError) naming
    the offending value."""
    if cycles is not None and (isinstance(cycles, bool) or not isinstance(cycles, int)):
        raise ValueError(f"cycles must be a whole number; got {cycles!r}")
    if cycles is not None and cycles < 1:
        raise ValueError(f"cycles must be at least 1; got {cycles}")
    n = scenario.task.samples_per_cycle
    if cycles is not None and cycles * n > MAX_RUN_SAMPLES:
        raise ValueError(
            f"--cycles must be at most {MAX_RUN_SAMPLES // n} (a run of at most "
            f"{MAX_RUN_SAMPLES} samples); got {cycles}"
        )
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ValueError(f"seed must be a whole number >= 0; got {seed!r}")
    kinds = dict(scenario.controllers)
    given: dict[str, str] = {}
    feedforward: dict[str, str] = {}
    for item in controllers:
        text, ff = _feedforward_suffix(item)
        axis, kind = parse_controller(text, AXES, tuple(KINDS), check_kind)
        if axis in given:
            raise ValueError(
                f"--controller {given[axis]} and --controller {item} both set axis {axis}'s "
                "controller: give one per axis"
            )
        given[axis] = item
        kinds[axis] = kind
        if ff is not None:
            if not is_builtin(kind):
                raise OverrideError(
                    f"{item!r}: feedforward is an option of the built-in kinds; {kind!r} is a "
                    "plug-in (its factory reads its own params)"
                )
            feedforward[axis] = ff
    # (axis, time, kind, given on the command line, feedforward given), in time order
    planned = [_Candidate(a, float(at), k, False, None) for a, at, k in scenario.switches]
    for item in switches:
        head, at_sign, when = item.rpartition("@")
        text, ff = _feedforward_suffix(head, item) if at_sign else (item, None)
        axis, kind, at = parse_switch(f"{text}{at_sign}{when}", AXES, tuple(KINDS), check_kind)
        if ff is not None and not is_builtin(kind):
            raise OverrideError(
                f"{item!r}: feedforward is an option of the built-in kinds; {kind!r} is a "
                "plug-in (its factory reads its own params)"
            )
        planned.append(_Candidate(axis, at, kind, True, ff))
    for kind in {*kinds.values(), *(s.kind for s in planned)}:
        if not is_builtin(kind):
            resolve_factory(kind)  # a module that cannot be imported is bad input (PluginError)
    planned.sort(key=lambda s: s.at_s)
    task = scenario.task
    overridden = cycles is not None
    if cycles is None:
        length_s = (
            scenario.cycles * task.cycle_period
            if scenario.cycles is not None
            else scenario.duration_s
        )
    else:
        length_s = cycles * task.cycle_period
    notes: list[str] = [
        note
        for kind in sorted({*kinds.values(), *(s.kind for s in planned)})
        if (note := shadowed_plugin(kind)) is not None
    ]

    def outside(what: str, at: float, given: bool) -> None:
        """A time after the run: refused when given so (on the command line, or in a file
        whose own length it exceeds); noted when --cycles shortened the file's run."""
        message = f"{what} at {at} s is not inside the run, which lasts {length_s} s"
        if given or not overridden:
            raise ValueError(message)
        notes.append(f"{message}: it does not happen")

    for i, (axis, at, kind, given, _) in enumerate(planned):
        if at >= length_s:
            outside(f"the switch of axis {axis} to {kind}", at, given=given)
        for axis2, at2, kind2, *_ in planned[i + 1 :]:
            if axis2 == axis and abs(at2 - at) < task.control_dt:
                raise ValueError(
                    f"axis {axis} is switched to {kind} at {at} s and to {kind2} at {at2} s: "
                    f"two switches of one axis in one control period ({task.control_dt} s) "
                    "conflict"
                )
    kept = [entry for entry in planned if entry.at_s < length_s]
    inside = tuple(PlannedSwitch(e.axis, e.at_s, e.kind) for e in kept)
    switch_feedforward = {i: e.feedforward for i, e in enumerate(kept) if e.feedforward is not None}
    if scenario.payload is not None and scenario.payload[0] >= length_s:
        outside("the payload change", scenario.payload[0], given=False)
    for axis, d in scenario.disturbances.items():
        if d.start_s >= length_s:
            outside(f"the disturbance of axis {axis}", d.start_s, given=False)
    if cycles is None:
        cycles, duration = scenario.cycles, scenario.duration_s
    else:
        duration = None
    return GantryPlan(
        scenario=scenario,
        cycles=cycles,
        duration_s=duration,
        seed=scenario.seed if seed is None else seed,
        kinds=kinds,
        switches=inside,
        notes=tuple(notes),
        feedforward=feedforward,
        switch_feedforward=switch_feedforward,
    )


def _feedforward_suffix(item: str, given: str | None = None) -> tuple[str, str | None]:
    """``"x=nmss+zpetc"`` -> ``("x=nmss", "zpetc")``; ``"x=nmss"`` -> ``("x=nmss", None)``.
    The feedforward must be one of :data:`controllers.feedforward.FEEDFORWARD_NAMES`; an error
    names ``given`` (the whole option, default ``item``)."""
    head, plus, ff = item.rpartition("+")
    if not plus:
        return item, None
    if ff not in FEEDFORWARD_NAMES:
        raise OverrideError(
            f"{given or item!r}: the feedforward after '+' must be one of "
            f"{', '.join(FEEDFORWARD_NAMES)}; got {ff!r}"
        )
    return head, ff


def controller_settings(
    plan: GantryPlan, axis: str, kind: str, switch: int | None = None
) -> tuple[str, dict]:
    """The design model and options of a ``kind`` controller for ``axis`` under the plan's
    scenario: its ``params`` when the kind is the scenario's own for the axis (a plug-in's
    factory gets them as they are); for a built-in kind the axis's harmonics, for ``nmss``
    under a belt whose speed varies ``period = "belt"`` unless the params say, and the
    feedforward given with the kind (``AXIS=KIND+FEEDFORWARD``; for the controller the plan's
    ``switch``-th switch brings in, ``AXIS=KIND+FEEDFORWARD@SECONDS``; ``switch`` None: the
    one driving the axis from the start)."""
    sc = plan.scenario
    options = dict(sc.params.get(axis, {})) if kind == sc.controllers[axis] else {}
    if is_builtin(kind):
        if axis in sc.harmonics and kind in _HARMONIC_KINDS:
            options["harmonics"] = sc.harmonics[axis]
        if kind == "nmss" and sc.belt.varies:
            options.setdefault("period", "belt")  # the internal model follows the belt
        if switch is None and axis in plan.feedforward and kind == plan.kinds[axis]:
            options["feedforward"] = plan.feedforward[axis]  # AXIS=KIND+FEEDFORWARD
        elif switch is not None and switch in plan.switch_feedforward:
            options["feedforward"] = plan.switch_feedforward[switch]
    return sc.models.get(axis, DEFAULT_MODEL), options


def feedforward_of(plan: GantryPlan, axis: str, kind: str, switch: int | None = None) -> str | None:
    """The feedforward a built-in ``kind`` runs with on ``axis`` under the plan (``none``,
    ``velocity`` or ``zpetc``: its option, else the kind's default), as the controller from
    the start or of the plan's ``switch``-th switch (:func:`controller_settings`); None for a
    plug-in, whose feedforward is its own."""
    if not is_builtin(kind):
        return None
    _, options = controller_settings(plan, axis, kind, switch)
    return options.get(FEEDFORWARD_OPTION, DEFAULT_FEEDFORWARD.get(kind, "none"))


def controllers_as_run(plan: GantryPlan) -> list[dict[str, dict]]:
    """What drives each axis after each of the plan's switches: entry j is, per axis, its
    ``kind`` and ``feedforward`` (:func:`feedforward_of`) once the first j switches are done
    (entry 0: from the start)."""
    now = {a: {"kind": k, "feedforward": feedforward_of(plan, a, k)} for a, k in plan.kinds.items()}
    out = [now]
    for i, (axis, _, kind) in enumerate(plan.switches):
        now = {
            **now,
            axis: {"kind": kind, "feedforward": feedforward_of(plan, axis, kind, i)},
        }
        out.append(now)
    return out


def design_controller(plan: GantryPlan, axis: str, kind: str, switch: int | None = None):
    """A controller of ``kind`` for ``axis`` with the scenario's settings for that axis, from
    the start or for the plan's ``switch``-th switch (:func:`controller_settings`)."""
    model, options = controller_settings(plan, axis, kind, switch)
    if not is_builtin(kind):
        return build_plugin(kind, axis, model=model, params=options)
    return build_controller(kind, axis, model=model, **options)
