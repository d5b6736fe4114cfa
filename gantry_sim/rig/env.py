"""The steppable gantry environment: one controller per axis, one control period per step.

In the manner of dm_control's ``Environment``: :class:`GantryEnv` owns the physics
(:class:`gantry_sim.rig.physics.GantryPhysics`), the task
(:class:`gantry_sim.rig.task.TaskRunner`) and the effects (:mod:`gantry_sim.rig.effects`);
:meth:`GantryEnv.reset` starts a run, :meth:`GantryEnv.step` advances exactly one control
period and returns what happened in it. Each period k (time t = k dt):

1. the effects' ``begin_period`` hooks (payload changes, controller switches);
2. per axis, in :data:`gantry_sim.rig.mjcf.AXES` order: the reference r(k) of the task's
   cycle, the position sensor read and passed through the effects' ``measure`` hooks (noise),
   the axis's controller stepped (a controller with reference feedforward, first given the
   reference's preview r(k) .. r(k + p) from the task's plan: the cycle's samples ahead, or
   the belt-following cam at the belt's extrapolated phase; :func:`takes_preview` says
   which controllers have one), its applied command plus the
   effects' ``drive`` volts set
   as the drive input (held for the period; MuJoCo clamps it to the actuator's ctrlrange);
3. the effects' ``end_period`` hooks, with the period's sample;
4. the physics stepped through one control period, then the task's events.

Anything that drives the gantry one sample at a time (a viewer, a learning agent, a
hardware-in-the-loop bridge, a test) steps the environment; :func:`gantry_sim.rig.run.
run_gantry` is the batch driver over it. What a step returns and raises is in
:mod:`gantry_sim.rig.samples`; the checks of the environment's arguments and the composition
of its effects' hooks, in :mod:`gantry_sim.rig.env_setup`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from math import remainder

import numpy as np

from controllers import Controller

from .axis_rig import AxisRig
from .belt import Belt, BeltProfile
from .effects import Effect, SensorNoise, SwitchRecord, default_noise_std
from .env_setup import (
    Lane,
    axis_rigs,
    check_controller,
    check_controllers,
    checked_belt,
    cycle_references,
    effect_hooks,
    takes_preview,
)
from .mjcf import AXES
from .physics import GantryPhysics
from .samples import AxisSample, DriveInputError, RigEvent, Sample
from .task import TaskCounts, TaskEvent, TaskRunner, TaskSpec

__all__ = [
    "PERIOD_UPDATE_PERIODS",
    "AxisSample",
    "DriveInputError",
    "GantryEnv",
    "RigEvent",
    "Sample",
    "takes_preview",
]

# The controllers following the belt are given its period every 10 control periods (0.1 s):
# its measured speed moves smoothly (an average over 0.5 s), and a controller re-designed at
# each new period then meets at most 10 new periods a second, however fast the belt changes
# (a 90 % step crossed 640 points of a 0.1 % grid within 0.5 s).
PERIOD_UPDATE_PERIODS = 10

_new = tuple.__new__


class GantryEnv:
    """The gantry rig in closed loop with one controller per axis, stepped one period at a time.

    Parameters
    ----------
    controllers : mapping of axis name to controllers.Controller
        One per axis of :data:`gantry_sim.rig.mjcf.AXES`, each designed for the task's control
        period.
    task : TaskSpec
        The pick-and-place cycle (its control period is the environment's step).
    noise_std : float or mapping of axis name to float, optional
        Standard deviation (m) of each position sensor's noise: a :class:`SensorNoise` effect,
        the first of the effects. Default: none on the servo drives, whose measurement is
        the encoder's count (:data:`~gantry_sim.rig.effects.SERVO_NOISE_STD`), the paper's
        10 um on the ideal-damper drives (:data:`~gantry_sim.rig.effects.DEFAULT_NOISE_STD`).
    effects : sequence of Effect
        Further effects, acting in this order (:mod:`gantry_sim.rig.effects`).
    references : mapping of axis name to array, optional
        Replaces the task's one-cycle reference of some axes (``task.samples_per_cycle``
        finite samples, m); the task's events keep their times.
    rig : mapping of axis name to AxisRig, optional
        Each axis's friction, force ripple and encoder resolution
        (:mod:`gantry_sim.rig.axis_rig`; default :data:`~gantry_sim.rig.axis_rig.RIG`, the
        rig's, with servo drives :func:`~gantry_sim.rig.axis_rig.servo_rig`;
        :data:`~gantry_sim.rig.axis_rig.IDEAL` is the models' linear plant). A missing
        axis keeps the rig's.
    belt : BeltProfile, optional
        The conveyor's speed over time (default: constant at ``task.conveyor_speed``). When it
        varies, the task follows the belt: each cycle's phase is the belt's travel as its
        encoder reads it over the part spacing (:class:`gantry_sim.rig.task.TaskRunner`), and
        every controller with a ``set_period`` method is given, every
        :data:`PERIOD_UPDATE_PERIODS` periods, the cycle's period in samples from the belt's
        measured speed.
    physics : GantryPhysics, optional
        The compiled MJCF to use (default: a new one of the packaged scene).
    seed : int
        Seed of the first run; :meth:`reset` may give another.

    Examples
    --------
    >>> from gantry_sim import GantryEnv, default_controllers
    >>> env = GantryEnv(default_controllers())
    >>> sample = env.reset()  # doctest: +SKIP
    >>> sample = env.step()
    >>> sample.axes["x"].error  # doctest: +SKIP
    """

    def __init__(
        self,
        controllers: Mapping[str, Controller],
        *,
        task: TaskSpec = TaskSpec(),
        noise_std: float | Mapping[str, float] | None = None,
        effects: Sequence[Effect] = (),
        references: Mapping[str, np.ndarray] | None = None,
        rig: Mapping[str, AxisRig] | None = None,
        belt: BeltProfile | None = None,
        physics: GantryPhysics | None = None,
        seed: int = 0,
    ) -> None:
        if not isinstance(task, TaskSpec):
            raise TypeError(f"task must be a TaskSpec; got {type(task).__name__}")
        check_controllers(controllers, effects, task)
        refs = cycle_references(task, references)
        self.physics = physics or GantryPhysics()
        rigs = axis_rigs(self.physics.drive, rig)
        belt = checked_belt(belt, task, references)
        self.task = task
        self.rig = rigs
        self.belt_profile = belt
        for a in AXES:
            self.physics.set_axis_rig(a, rigs[a])
        self._follows_belt = belt.varies
        self._substeps = self.physics.substeps(task.control_dt)
        self._initial = dict(controllers)
        if noise_std is None:  # the drives' own sensors: the encoder's count on the servo's
            noise_std = default_noise_std(self.physics.drive)
        self._noise = SensorNoise(noise_std)  # applied first, inline in the loop (its measure)
        self.effects: tuple[Effect, ...] = (self._noise, *effects)
        self._dt, self._N = task.control_dt, task.samples_per_cycle
        hooks = effect_hooks(self.effects)
        self._resets, self._begin, self._end = hooks.resets, hooks.begin, hooks.end
        self._lanes = [
            Lane(j, a, refs[a], rigs[a].encoder_resolution_m, hooks.measure, hooks.drives[a])
            for j, a in enumerate(AXES)
        ]
        # Every controller that follows the belt's period: those driving and those the
        # effects switch in (they track the loop, and follow the period, until their turn).
        followers = [*controllers.values(), *(getattr(e, "controller", None) for e in effects)]
        self._period_followers = tuple(
            {id(c): c.set_period for c in followers if hasattr(c, "set_period")}.values()
        )
        # Controllers with feedforward that effects switch in: given the reference's preview
        # while they track the loop, so that their feedforward is warm at the switch.
        self._tracked_previews = tuple(
            (AXES.index(e.axis), e.controller)
            for e in effects
            if takes_preview(getattr(e, "controller", None)) and getattr(e, "axis", None) in AXES
        )
        self._seed = seed
        self.reset(seed)

    # -- a run ----------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        """Start a run: the physics at its ``home`` keyframe, the task's parts parked, every
        controller (the initial ones and those the effects switch in) reset, the effects at
        their start with ``seed`` (default: the last run's)."""
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
                raise ValueError(f"seed must be a whole number >= 0; got {seed!r}")
            self._seed = seed
        self.physics.reset()
        belt = Belt(self.belt_profile, self.task.control_dt) if self._follows_belt else None
        self.physics.set_belt_speed(self.belt_profile.speed(0.0))
        self._runner = TaskRunner(self.task, self.physics, belt)
        self._controllers = [self._initial[a] for a in AXES]
        self._previewed = [takes_preview(c) for c in self._controllers]  # per axis
        for c in self._controllers:
            c.reset()
        self._switches: list[SwitchRecord] = []
        for reset in self._resets:
            reset(self, self._seed)
        self._k = 0
        self._pending: Sample | None = None
        self._stopped: str | None = None
        self._rig_events: list[RigEvent] = []
        self._at_stop = self.physics.at_end_stops()
        self._servo = self.physics.servo  # the servo drives' limits are events too
        if self._servo:
            self._at_limit = self._folded = (False,) * len(AXES)
        self._last = [None] * len(AXES)  # each axis's last AxisSample, for a held drive input

    def step(self) -> Sample:
        """Advance exactly one control period and return its :class:`Sample`.

        Raises what stops the run (``controllers.ControllersError`` from a controller,
        ``PhysicsDivergence``, ``TaskError``), after which the environment refuses to step
        until :meth:`reset`; :attr:`partial_sample` then holds the period's sample when the
        controllers had completed it.
        """
        if self._stopped is not None:
            raise RuntimeError(f"the run stopped ({self._stopped}); call reset() to start again")
        k = self._k
        dt = self._dt
        t = k * dt
        ph = self.physics
        try:
            for begin in self._begin:
                begin(self, k, t)
            phase = k % self._N
            set_drive = ph.set_drive
            controllers = self._controllers
            previewed = self._previewed
            last = self._last
            noise, std = self._noise.row(k), self._noise.std  # the sensors' noise this period
            now = self._follow_belt(k, t) if self._follows_belt else None
            positions = ph.positions()  # the sensors, read once: nothing moves in the loop
            axes = {}
            for j, a, ref, res, measure, drive in self._lanes:
                r = ref[phase] if now is None else now[j]
                true = positions[j]
                # The encoder's count, then the sensor's noise.
                if res and true - true == 0.0:  # a finite reading: to the nearest count
                    y = true - remainder(true, res) + std[j] * noise[j]
                else:
                    y = true + std[j] * noise[j]
                for m in measure:
                    y = m(j, k, y)
                c = controllers[j]
                if previewed[j]:
                    c.set_preview(self._preview(j, phase, c.preview, r))
                i = c.advance(y, r)
                d = drive(t) if drive is not None else 0.0
                u = i.applied + d
                if u - u != 0.0:  # NaN or infinite: it must not reach the drive
                    s = self._nonfinite_drive(j, c, t, u, _new(AxisSample, (r, y, true, d, *i)))
                    u = s.applied + s.disturbance
                else:
                    s = _new(AxisSample, (r, y, true, d, *i))
                set_drive(a, u)
                axes[a] = last[j] = s
            sample = self._pending = _new(Sample, (k, t, axes, ()))
            for j, c in self._tracked_previews:
                c.set_preview(self._preview(j, phase, c.preview, last[j].reference))
            for end in self._end:
                end(self, k, sample)
            events = self._runner.events
            n_events = len(events)
            ph.step(self._substeps)
            self._k = k + 1
            self._runner.update(k + 1)
            stops = ph.at_end_stops()
        except BaseException as exc:
            self._stopped = f"{type(exc).__name__} at t = {t:.2f} s"
            raise
        self._pending = None
        if self._servo and (
            ph.at_force_limits() != self._at_limit or ph.folded_back() != self._folded
        ):
            drives = self._drive_limits((k + 1) * dt)
        else:
            drives = ()
        if stops != self._at_stop:
            new = (*self._end_stops(stops, (k + 1) * dt), *drives)
        elif len(events) == n_events and not drives:
            return sample
        else:
            new = drives
        return _new(Sample, (k, t, axes, (*events[n_events:], *new)))

    def _preview(self, j: int, phase: int, samples: int, r: float) -> list[float]:
        """Axis ``j``'s reference r(k) .. r(k + samples) as the task plans it: the periodic
        cycle's samples ahead, or the belt-following cam at the belt's extrapolated phase."""
        if self._follows_belt:
            return [p[j] for p in self._runner.reference_preview(samples)]
        ref, N = self._lanes[j].reference, self._N
        return [r, *(ref[(phase + i) % N] for i in range(1, samples + 1))]

    def _follow_belt(self, k: int, t: float) -> tuple[float, float, float]:
        """The period's references from the belt's phase; every
        :data:`PERIOD_UPDATE_PERIODS` periods, the cycle's period measured from the belt,
        given to the controllers that follow it; the belt's speed over the period (its mean,
        so that the belt travels its exact distance)."""
        runner = self._runner
        if k % PERIOD_UPDATE_PERIODS == 0:
            period = runner.belt_period_samples
            for set_period in self._period_followers:
                set_period(period)
        self.physics.set_belt_speed(self.belt_profile.mean_speed(t, t + self._dt))
        return runner.reference_now

    @property
    def belt(self) -> Belt | None:
        """The belt during the run, when the task follows it (its speed varies)."""
        return self._runner.belt

    @property
    def cycle_period_samples(self) -> float:
        """The cycle's period (samples) now: measured from the belt when the task follows
        it, else the task's."""
        if self._follows_belt:
            return self._runner.belt_period_samples
        return float(self._N)

    def _end_stops(self, stops: tuple[bool, ...], t: float) -> tuple[RigEvent, ...]:
        """Record the axes whose carriage reached an end stop since the last period."""
        new = tuple(
            RigEvent(round(t, 10), "end_stop", a)
            for a, now, before in zip(AXES, stops, self._at_stop, strict=True)
            if now and not before
        )
        self._rig_events += new
        self._at_stop = stops
        return new

    def _drive_limits(self, t: float) -> tuple[RigEvent, ...]:
        """Record the servo drives that reached their force limit (``force_limit``) or folded
        back to their continuous rating (``fold_back``) in the last period."""
        ph = self.physics
        limits, folded = ph.at_force_limits(), ph.folded_back()
        new = tuple(
            RigEvent(round(t, 10), kind, a)
            for kind, flags, before in (
                ("force_limit", limits, self._at_limit),
                ("fold_back", folded, self._folded),
            )
            for a, now, was in zip(AXES, flags, before, strict=True)
            if now and not was
        )
        self._rig_events += new
        self._at_limit, self._folded = limits, folded
        return new

    def _nonfinite_drive(
        self, j: int, controller: Controller, t: float, u: float, sample: AxisSample
    ) -> AxisSample:
        """A non-finite drive input ``u`` for axis ``j``, whose period gave ``sample``: raise
        (the controller's policy ``raise``) or hold the last drive input and flag the
        sample's fault (``hold``)."""
        axis = AXES[j]
        if getattr(controller, "on_nonfinite", "raise") != "hold":
            raise DriveInputError(
                f"non-finite drive input {u} on axis {axis} at t = {t:.2f} s (applied command "
                f"{sample.applied}, effects' volts {sample.disturbance}); it was not applied",
                axis,
                t,
            )
        held = self._last[j]
        applied, d = (held.applied, held.disturbance) if held is not None else (0.0, 0.0)
        return sample._replace(disturbance=d, applied=applied, fault=True)

    # -- what effects and drivers read and change --------------------------------------------
    @property
    def partial_sample(self) -> Sample | None:
        """After a step that raised: its sample, if every controller had stepped."""
        return self._pending

    @property
    def index(self) -> int:
        """The number of periods stepped since :meth:`reset`."""
        return self._k

    @property
    def time(self) -> float:
        """Time of the next period (s)."""
        return self._k * self.task.control_dt

    @property
    def seed(self) -> int:
        return self._seed

    @property
    def controllers(self) -> dict[str, Controller]:
        """The controller driving each axis now."""
        return dict(zip(AXES, self._controllers, strict=True))

    def set_controller(self, axis: str, controller: Controller) -> None:
        """Hand ``axis`` over to ``controller`` from the coming period on."""
        if axis not in AXES:
            raise ValueError(f"axis {axis!r} is unknown; known: {', '.join(AXES)}")
        check_controller(axis, controller, self.task)
        if self._follows_belt and hasattr(controller, "set_period"):
            controller.set_period(self._runner.belt_period_samples)
        j = AXES.index(axis)
        self._controllers[j] = controller
        self._previewed[j] = takes_preview(controller)

    def record_switch(self, record: SwitchRecord) -> None:
        self._switches.append(record)

    @property
    def switches(self) -> list[SwitchRecord]:
        """Controller switches so far, in order."""
        return list(self._switches)

    @property
    def events(self) -> list[TaskEvent]:
        """The task's events so far."""
        return list(self._runner.events)

    @property
    def rig_events(self) -> list[RigEvent]:
        """The rig's events so far (end stops reached; servo drives at their force limit or
        folded back)."""
        return list(self._rig_events)

    def rig_events_since(self, n: int) -> list[RigEvent]:
        return self._rig_events[n:]

    def end_stop_hits(self) -> dict[str, int]:
        """How many times each axis reached an end stop so far."""
        return self.rig_event_counts("end_stop")

    def rig_event_counts(self, kind: str) -> dict[str, int]:
        """How many rig events of ``kind`` (``end_stop``; with servo drives ``force_limit``,
        ``fold_back``) each axis had so far."""
        hits = dict.fromkeys(AXES, 0)
        for e in self._rig_events:
            if e.kind == kind:
                hits[e.axis] += 1
        return hits

    @property
    def cycle_starts(self) -> list[int]:
        """The sample index at which each of the task's cycles started (0 first; a start at
        the samples run so far closes the last cycle): every ``samples_per_cycle`` samples,
        or where the belt's travel passed each part spacing when the task follows it."""
        return self._runner.cycle_starts

    def events_since(self, n: int) -> list[TaskEvent]:
        """The task's events after the first ``n``."""
        return self._runner.events[n:]

    def switches_since(self, n: int) -> list[SwitchRecord]:
        """The controller switches after the first ``n``."""
        return self._switches[n:]

    @property
    def counts(self) -> TaskCounts:
        """Parts arrived, picked, placed and missed so far."""
        return self._runner.counts
