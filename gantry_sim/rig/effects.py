"""Effects on the gantry's control period: what the environment composes around the loop.

An effect acts through hooks that :class:`gantry_sim.rig.env.GantryEnv` calls at defined
points of each control period k (time t = k dt), in this order:

1. ``begin_period(env, k, t)``: before the sensors are read (a payload change, a controller
   switch taking effect).
2. ``measure(j, k, value) -> value``: the measurement of axis number ``j`` (in
   :data:`gantry_sim.rig.mjcf.AXES` order) before its controller sees it (sensor noise).
3. ``drive(axis, t) -> volts``: added to the axis's drive input after its controller's
   applied command (an input disturbance); the sum is what the drive receives.
4. ``end_period(env, k, sample)``: after every controller has stepped, with the period's
   :class:`gantry_sim.rig.env.AxisSample` values, before the physics (incoming controllers
   following the loop, switch records).

Then the physics advances one control period and the task handles its events. An effect
implements the hooks it needs; :meth:`Effect.reset` is called by ``env.reset`` with the
run's seed. Effects act in the order the environment was given them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from controllers import Controller

from ..drives import drive_kind
from .mjcf import AXES

if TYPE_CHECKING:
    from .env import GantryEnv, Sample

__all__ = [
    "DEFAULT_NOISE_STD",
    "SERVO_NOISE_STD",
    "Effect",
    "InputDisturbance",
    "PayloadChange",
    "SensorNoise",
    "Switch",
    "SwitchRecord",
    "default_noise_std",
]

# m: the position sensors' default noise on each kind of drive (gantry_sim.drives): the
# paper's 0.01 mm on the ideal-damper drives (the scenarios' pick-and-place-noisy adds it on
# the servo drives), none on the servo drives (the encoder's count alone).
DEFAULT_NOISE_STD = drive_kind("ideal-damper").noise_std_m
SERVO_NOISE_STD = drive_kind("servo").noise_std_m


def default_noise_std(drive: str) -> float:
    """The position sensors' default noise (m) with drive kind ``drive``
    (:data:`gantry_sim.drives.DRIVE_CATALOGUE`)."""
    return drive_kind(drive).noise_std_m


class Effect:
    """Base of the effects. Override only the hooks the effect needs: the environment calls
    a hook only where a subclass defines it."""

    def reset(self, env: GantryEnv, seed: int) -> None:
        """Return to the start of a run of seed ``seed``."""

    def begin_period(self, env: GantryEnv, k: int, t: float) -> None:
        """Before the sensors of period ``k`` are read."""

    def measure(self, j: int, k: int, value: float) -> float:
        """The measurement of axis ``j`` at period ``k``, from ``value``."""
        return value

    def drive(self, axis: str, t: float) -> float:
        """Volts added to ``axis``'s drive input at time ``t``."""
        return 0.0

    def end_period(self, env: GantryEnv, k: int, sample: Sample) -> None:
        """After every controller stepped in period ``k``, before the physics."""

    @classmethod
    def hooks(cls) -> frozenset[str]:
        """The hooks this effect's class overrides."""
        names = ("reset", "begin_period", "measure", "drive", "end_period")
        return frozenset(n for n in names if getattr(cls, n) is not getattr(Effect, n))


class SensorNoise(Effect):
    """White Gaussian noise on each position sensor, ``std`` m (one value, or per axis; a
    missing axis has none). The noise is ``numpy.random.default_rng(seed)``'s standard normal
    draws, one row of one value per axis each period: the same seed, the same bits."""

    BLOCK = 1024  # periods of noise drawn at a time (the draws do not depend on it)

    def __init__(self, std: float | Mapping[str, float] = DEFAULT_NOISE_STD) -> None:
        if isinstance(std, Mapping):
            unknown = sorted(set(std) - set(AXES))
            if unknown:
                raise ValueError(f"noise of unknown axis {unknown[0]!r}; known: {', '.join(AXES)}")
            values = [std.get(a, 0.0) for a in AXES]
        else:
            values = [std] * len(AXES)
        self.std: tuple[float, ...] = ()
        for a, s in zip(AXES, values, strict=True):
            if isinstance(s, bool) or not isinstance(s, (int, float)):
                raise TypeError(f"noise standard deviation of axis {a} must be a number; got {s!r}")
            if not (math.isfinite(s) and s >= 0):
                raise ValueError(f"noise standard deviation of axis {a} must be >= 0; got {s}")
            self.std += (float(s),)
        self._rng = np.random.default_rng(0)
        self._rows: list[list[float]] = []
        self._start = self._end = 0

    def reset(self, env: GantryEnv, seed: int) -> None:
        self._rng = np.random.default_rng(seed)
        self._rows, self._start, self._end = [], 0, 0

    def measure(self, j: int, k: int, value: float) -> float:
        return value + self.std[j] * self.row(k)[j]

    def row(self, k: int) -> list[float]:
        """The standard normal draws of period ``k``, one per axis (periods read in order)."""
        if k >= self._end:
            self._draw(k)
        return self._rows[k - self._start]

    def _draw(self, k: int) -> None:
        # Periods are read in order; numpy fills an array draw by draw, so blocks drawn one
        # after another hold the same values as one draw of the whole run.
        while self._end <= k:
            self._start = self._end
            self._rows = self._rng.standard_normal((self.BLOCK, len(AXES))).tolist()
            self._end = self._start + self.BLOCK


@dataclass(frozen=True)
class InputDisturbance(Effect):
    """``volts(t)`` added to ``axis``'s drive input: a disturbance at the plant input."""

    axis: str
    volts: Callable[[float], float]

    def __post_init__(self) -> None:
        if self.axis not in AXES:
            raise ValueError(f"disturbance axis {self.axis!r} is unknown; known: {', '.join(AXES)}")
        if not callable(self.volts):
            raise TypeError(f"disturbance of axis {self.axis} must be a function of time")

    def drive(self, axis: str, t: float) -> float:
        return self.volts(t)


@dataclass(frozen=True)
class PayloadChange(Effect):
    """At ``time`` (s), ``mass`` kg is added to the gripper, unbalanced: its weight loads the
    Z drive and its inertia all three axes."""

    time: float
    mass: float

    def __post_init__(self) -> None:
        for name in ("time", "mass"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise TypeError(f"payload {name} must be a number; got {v!r}")
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"payload {name} must be >= 0; got {v}")

    def begin_period(self, env: GantryEnv, k: int, t: float) -> None:
        if k == round(self.time / env.task.control_dt):
            env.physics.set_payload(self.mass)


@dataclass(frozen=True)
class SwitchRecord:
    axis: str
    time: float
    name: str
    command_jump: float  # |u_act(k) - u_act(k-1)| at the switch, V
    # Did the incoming controller track the loop until its turn? False for a Switch with
    # bumpless=False, and for a controller that cannot track (``tracks`` False: a plug-in
    # without track()), which starts cold.
    bumpless: bool = True
    # The controller kind switched in (Switch.kind; "" when the switch names none)
    kind: str = ""


@dataclass(eq=False)
class Switch(Effect):
    """At ``time`` (s), ``axis`` hands over to ``controller``. Until then the incoming
    controller tracks the loop (its memory follows the applied command), so the handover is
    bumpless; ``bumpless=False`` starts it cold instead, for comparison. ``name`` is what the
    run's records call the switch (``"nmss -> pid"``), ``kind`` the controller kind switched in
    (what a recording's design documents are looked up by)."""

    axis: str
    time: float
    controller: Controller
    name: str = ""
    bumpless: bool = True
    kind: str = ""  # the kind switched in, as a run's plan names it ("" when not named)
    _switched_at: int | None = field(default=None, init=False, repr=False)
    _last_applied: float = field(default=0.0, init=False, repr=False)

    def __post_init__(self) -> None:
        if self.axis not in AXES:
            raise ValueError(f"switch axis {self.axis!r} is unknown; known: {', '.join(AXES)}")
        if not isinstance(self.controller, Controller):
            raise TypeError(
                f"the controller switched in on {self.axis} must be a controllers.Controller; "
                f"got {type(self.controller).__name__}"
            )

    def reset(self, env: GantryEnv, seed: int) -> None:
        self.controller.reset()
        self._switched_at = None
        self._last_applied = 0.0

    def begin_period(self, env: GantryEnv, k: int, t: float) -> None:
        if self._switched_at is None and t >= self.time - 1e-12:
            env.set_controller(self.axis, self.controller)
            self._switched_at = k

    def end_period(self, env: GantryEnv, k: int, sample: Sample) -> None:
        s = sample.axes[self.axis]
        if self._switched_at == k:
            jump = abs(s.applied - self._last_applied) if k else abs(s.applied)
            tracked = self.bumpless and getattr(self.controller, "tracks", True) is not False
            env.record_switch(
                SwitchRecord(self.axis, sample.time, self.name, jump, tracked, self.kind)
            )
        elif self._switched_at is None and self.bumpless:
            # The incoming controller follows the loop until its turn.
            self.controller.track(s.measurement, s.reference, s.applied)
        self._last_applied = s.applied
