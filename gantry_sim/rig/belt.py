"""The conveyor belt: its speed over time, where it has carried the parts, and its encoder.

On a conveyor line the belt sets the pace: parts are put on it at a fixed spacing upstream of
the pick, so they reach the pick at the rate the belt's speed sets, and a cycle lasts the part
spacing over the belt speed. :class:`BeltProfile` is the belt's speed over time (constant, a
step at a time, a ramp, a sinusoidal wobble); :class:`Belt` follows a run: the belt's true
travel (the integral of its speed, exact for every profile) and what an encoder on the belt
reads of it (rounded to its resolution), and the speed measured from those readings.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

__all__ = [
    "BELT_KEYS",
    "BELT_KINDS",
    "MAX_BELT_ENCODER_M",
    "SPEED_WINDOW_S",
    "TRACKER_BANDWIDTH_HZ",
    "Belt",
    "BeltChange",
    "BeltProfile",
    "speed_changes",
]

BELT_KINDS = ("constant", "step", "ramp", "wobble")
# The keys each kind uses (besides kind, speed_m_s and encoder_resolution_m).
BELT_KEYS = {
    "constant": (),
    "step": ("change", "at_s"),
    "ramp": ("change", "at_s", "duration_s"),
    "wobble": ("change", "at_s", "period_s"),
}
SPEED_WINDOW_S = 0.5  # s: the belt's speed is measured from its encoder over this long
TRACKER_BANDWIDTH_HZ = 2.0  # the belt position tracker's natural frequency
# The belt encoder's count at most: its speed, measured over 0.5 s, is then read to 2 mm/s
# at worst (3.5 % of the rig's 0.0575 m/s; the default 10 um reads it to 0.035 %).
MAX_BELT_ENCODER_M = 1e-3


def _number(name: str, value, *, positive: bool = False, minimum: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"belt {name} must be a number; got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"belt {name} must be finite; got {v}")
    if positive and not v > 0:
        raise ValueError(f"belt {name} must be > 0; got {v}")
    if minimum is not None and v < minimum:
        raise ValueError(f"belt {name} must be >= {minimum}; got {v}")
    return v


@dataclass(frozen=True)
class BeltProfile:
    """The belt's surface speed along X over time (m/s).

    Parameters
    ----------
    kind : {"constant", "step", "ramp", "wobble"}
        ``constant``: ``speed_m_s`` throughout. ``step``: ``speed_m_s``, then from ``at_s``
        on ``speed_m_s * (1 + change)``. ``ramp``: ``speed_m_s`` until ``at_s``, then linear
        over ``duration_s`` to ``speed_m_s * (1 + change)``, held. ``wobble``:
        ``speed_m_s * (1 + change * sin(2 pi (t - at_s) / period_s))`` from ``at_s`` on.
    speed_m_s : float
        The nominal speed (> 0).
    change : float
        Relative change of the speed (the step's or ramp's size, the wobble's amplitude);
        the speed must stay positive (|change| < 1).
    at_s, duration_s, period_s : float
        When the change starts (s, >= 0); the ramp's duration and the wobble's period (s, > 0).
    encoder_resolution_m : float
        Resolution of the belt's position encoder (m, >= 0; 0 reads the belt exactly): 10 um by
        default, a 5000-line encoder read on four edges on a 60 mm roller (models/README.md).
    """

    kind: str = "constant"
    speed_m_s: float = 0.0575
    change: float = 0.0
    at_s: float = 0.0
    duration_s: float = 1.0
    period_s: float = 30.0
    encoder_resolution_m: float = 1e-5

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or self.kind not in BELT_KINDS:
            raise ValueError(f"belt kind must be one of {', '.join(BELT_KINDS)}; got {self.kind!r}")
        object.__setattr__(self, "speed_m_s", _number("speed_m_s", self.speed_m_s, positive=True))
        object.__setattr__(self, "change", _number("change", self.change))
        if not -1 < self.change < 1:
            raise ValueError(
                f"belt change must lie strictly between -1 and 1 (the belt must keep moving "
                "forward); "
                f"got {self.change}"
            )
        object.__setattr__(self, "at_s", _number("at_s", self.at_s, minimum=0.0))
        for name in ("duration_s", "period_s"):
            object.__setattr__(self, name, _number(name, getattr(self, name), positive=True))
        object.__setattr__(
            self,
            "encoder_resolution_m",
            _number("encoder_resolution_m", self.encoder_resolution_m, minimum=0.0),
        )
        if self.encoder_resolution_m > MAX_BELT_ENCODER_M:
            raise ValueError(
                f"belt encoder_resolution_m must be at most {MAX_BELT_ENCODER_M} m (the belt's "
                f"speed is measured from its counts over {SPEED_WINDOW_S} s); got "
                f"{self.encoder_resolution_m}"
            )
        if not math.isfinite(self.speed_m_s * (1 + abs(self.change))):
            raise ValueError(f"belt speed_m_s must be finite at its fastest; got {self.speed_m_s}")

    @property
    def varies(self) -> bool:
        """Does the speed ever differ from the nominal one?"""
        return self.kind != "constant" and self.change != 0.0

    @property
    def fastest(self) -> float:
        """The highest speed the belt reaches (m/s)."""
        if self.kind == "constant":
            return self.speed_m_s
        if self.kind == "wobble":
            return self.speed_m_s * (1 + abs(self.change))
        return self.speed_m_s * max(1.0, 1 + self.change)

    @property
    def slowest(self) -> float:
        """The lowest speed the belt reaches (m/s)."""
        if self.kind == "constant":
            return self.speed_m_s
        if self.kind == "wobble":
            return self.speed_m_s * (1 - abs(self.change))
        return self.speed_m_s * min(1.0, 1 + self.change)

    def speed(self, t: float) -> float:
        """The belt's speed (m/s) at time ``t`` (s)."""
        v, c, t0 = self.speed_m_s, self.change, self.at_s
        if self.kind == "constant" or t < t0:
            return v
        if self.kind == "step":
            return v * (1 + c)
        if self.kind == "ramp":
            return v * (1 + c * min(1.0, (t - t0) / self.duration_s))
        return v * (1 + c * math.sin(2 * math.pi * (t - t0) / self.period_s))

    def travel(self, t: float) -> float:
        """The belt's travel (m) from time 0 to ``t``: the exact integral of :meth:`speed`."""
        v, c, t0 = self.speed_m_s, self.change, self.at_s
        if self.kind == "constant" or t <= t0:
            return v * t
        s = t - t0
        if self.kind == "step":
            return v * t0 + v * (1 + c) * s
        if self.kind == "ramp":
            d = self.duration_s
            if s <= d:
                return v * t0 + v * (s + c * s * s / (2 * d))
            return v * t0 + v * (d + c * d / 2) + v * (1 + c) * (s - d)
        p = self.period_s
        return v * t + v * c * p / (2 * math.pi) * (1 - math.cos(2 * math.pi * s / p))

    def mean_speed(self, t0: float, t1: float) -> float:
        """The belt's mean speed (m/s) over [t0, t1]."""
        return (self.travel(t1) - self.travel(t0)) / (t1 - t0)


@dataclass(frozen=True)
class BeltChange:
    """A change of the belt's speed: when it starts (s), the speed before and the speed it
    goes to (m/s; a wobble's: its mean), and a sentence saying so."""

    time: float
    speed_from: float
    speed_to: float
    text: str
    kind: str = "belt_speed"


def speed_changes(profile: BeltProfile) -> list[BeltChange]:
    """The changes of the belt's speed over a run: a step's, a ramp's start and end, a
    wobble's start (none for a constant belt, or a change of 0)."""
    if not profile.varies:
        return []
    v, c, t0 = profile.speed_m_s, profile.change, profile.at_s
    to = v * (1 + c)
    pct = f"{100 * c:+.3g} %"
    if profile.kind == "step":
        return [
            BeltChange(t0, v, to, f"belt speed steps {1e3 * v:.4g} -> {1e3 * to:.4g} mm/s ({pct})")
        ]
    if profile.kind == "ramp":
        d = profile.duration_s
        return [
            BeltChange(
                t0,
                v,
                to,
                f"belt speed ramps {1e3 * v:.4g} -> {1e3 * to:.4g} mm/s ({pct}) over {d:g} s",
            ),
            BeltChange(t0 + d, to, to, f"belt speed ramp ends at {1e3 * to:.4g} mm/s"),
        ]
    return [
        BeltChange(
            t0,
            v,
            v,
            f"belt speed wobbles {1e3 * v:.4g} mm/s +- {100 * abs(c):.3g} % "
            f"over {profile.period_s:g} s",
        )
    ]


class Belt:
    """The belt during a run: its true travel and its encoder's readings.

    ``update(t)`` at each control period; then ``position`` (m, true), ``reading`` (m, the
    encoder's count times its resolution), ``estimate`` (m: the belt's position from the
    counts, an alpha-beta tracker of :data:`TRACKER_BANDWIDTH_HZ`, critically damped, on the
    centre of each count: the task's phase; a count alone is a staircase, 10 um steps that
    made the Y reference 18 um RMS off the exact cam, the tracker 4 um) and
    ``measured_speed`` (m/s, from the readings over the last ``window`` periods: the speed a
    belt encoder gives; the nominal speed until ``window`` periods have passed, as fewer
    counts would measure it coarsely).
    """

    def __init__(self, profile: BeltProfile, dt: float, window: int | None = None) -> None:
        self.profile = profile
        self.dt = dt
        self.window = window or max(1, round(SPEED_WINDOW_S / dt))
        self.reset()

    def reset(self) -> None:
        self._readings: list[float] = []
        self.time = 0.0
        self.position = 0.0
        self.reading = 0.0
        self.estimate = 0.0
        self._speed_estimate = self.profile.speed_m_s
        self.measured_speed = self.profile.speed_m_s

    @property
    def estimate_speed(self) -> float:
        """The speed at which ``estimate`` moves (m/s): the tracker's velocity, or with an
        exact encoder (resolution 0) the measured speed."""
        if self.profile.encoder_resolution_m == 0.0:
            return self.measured_speed
        return self._speed_estimate

    def read(self, position: float) -> float:
        q = self.profile.encoder_resolution_m
        return position if q == 0.0 else math.floor(position / q) * q

    def update(self, t: float) -> None:
        first = not self._readings
        self.time = t
        self.position = self.profile.travel(t)
        self.reading = self.read(self.position)
        q = self.profile.encoder_resolution_m
        if q == 0.0:
            self.estimate = self.reading
        elif first:
            self.estimate = self.reading + q / 2
        else:  # the alpha-beta tracker on the count's centre
            dt = self.dt
            predicted = self.estimate + self._speed_estimate * dt
            residual = self.reading + q / 2 - predicted
            w = 2 * math.pi * TRACKER_BANDWIDTH_HZ * dt
            self.estimate = predicted + 2 * w * residual
            self._speed_estimate += w * w * residual / dt
        r = self._readings
        r.append(self.reading)
        if len(r) > self.window + 1:
            del r[0]
        if len(r) > self.window:  # a full window: until then, the nominal speed
            speed = (r[-1] - r[0]) / (self.window * self.dt)
            if speed > 0:  # a belt crawling below one count per window keeps the last
                self.measured_speed = speed
