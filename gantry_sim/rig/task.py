"""The pick-and-place task: periodic per-axis references synchronised with the conveyor, and
the grasp, release and counting of parts.

One cycle (default 2 s, 200 samples at 100 Hz), after the rig's trajectories (reference
README sec. 4): the gripper leaves the bin (all axes at 0) lifted by ``lift``, crosses to the
conveyor, comes down onto the part and, for ``match_window`` seconds around ``pick_time``,
moves along X at the conveyor's speed while it takes the part from the moving belt; it then
returns, lifted, and releases the part over the bin at the end of the cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .mjcf import AXES

__all__ = [
    "CONTROL_DT",
    "DEFAULT_HARMONICS",
    "TaskCounts",
    "TaskError",
    "TaskEvent",
    "TaskRunner",
    "TaskSpec",
    "duration_samples",
    "quintic",
]

CONTROL_DT = 0.01  # s: the rig's control period, 100 Hz (paper sec. 4.1)
# The harmonics of the cycle the axes' controllers hold in their internal model, DC besides:
# 0.5 to 5 Hz of the 2 s cycle (the sine tests measure each of them).
DEFAULT_HARMONICS = 10


def duration_samples(duration: float, dt: float) -> int:
    """The control periods a run of ``duration`` seconds lasts: rounded up to whole periods
    (a duration of 0.005 s at 0.01 s is one period), within a relative 1e-9 of a whole number
    taken as that number (0.3 s is 30 periods, not 31). 0 for a duration <= 0."""
    x = duration / dt
    if not x > 0:
        return 0
    n = round(x)
    return n if n >= 1 and abs(x - n) <= 1e-9 * n else math.ceil(x)


class TaskError(RuntimeError):
    """The task cannot go on (no part left to bring in)."""


def quintic(t: np.ndarray, t0: float, t1: float, p0, p1) -> np.ndarray:
    """Position on [t0, t1] of the quintic with boundary (position, velocity, acceleration)
    ``p0`` and ``p1``, each a tuple (x, v, a)."""
    c0, c1, c2, c3, c4, c5 = _quintic_coefficients(t0, t1, p0, p1)
    s = np.asarray(t) - t0
    # Horner's rule in multiplications and additions only (as CycleProfile): the same bits on
    # every CPU, where a power may go through libm or SIMD code that differs in its last bit.
    return c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5))))


@dataclass(frozen=True)
class TaskSpec:
    """A pick-and-place cycle. Positions are axis coordinates (m) relative to home.

    Defaults are the rig's: conveyor 0.0575 m/s, pick 28.75 mm along X and 150 mm across
    (Y), 10 mm lift, 2 s cycle (the rig's trajectories, from the student project of
    models/README.md).
    """

    conveyor_speed: float = 0.0575
    cycle_period: float = 2.0
    control_dt: float = CONTROL_DT
    pick_x: float = 0.02875
    pick_y: float = 0.15
    lift: float = 0.01
    pick_time: float = 1.0
    match_window: float = 0.1
    capture_radius: float = 0.004  # m: a part this close to the gripper at the pick is taken

    def __post_init__(self) -> None:
        for name in (
            "conveyor_speed",
            "cycle_period",
            "control_dt",
            "lift",
            "match_window",
            "capture_radius",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(f"task {name} must be a number; got {value!r}")
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"task {name} must be a positive number; got {value}")
        n = self.cycle_period / self.control_dt
        if abs(n - round(n)) > 1e-9 * n or round(n) < 4:
            raise ValueError(
                f"task cycle_period {self.cycle_period} s must be a whole number (>= 4) of "
                f"control periods of {self.control_dt} s"
            )
        w = self.match_window / 2
        if not (w < self.pick_time < self.cycle_period - w):
            raise ValueError(
                f"task pick_time {self.pick_time} s must leave half the match window "
                f"({w} s) on each side inside the cycle of {self.cycle_period} s"
            )

    @property
    def samples_per_cycle(self) -> int:
        return round(self.cycle_period / self.control_dt)

    @property
    def part_spacing(self) -> float:
        """The parts' spacing on the belt (m): what the belt carries in one nominal cycle."""
        return self.conveyor_speed * self.cycle_period

    def profile(self) -> CycleProfile:
        """The cycle's references as functions of the time into the cycle (s)."""
        return CycleProfile(self)

    def references(self) -> dict[str, np.ndarray]:
        """One cycle of per-axis references at the control period, samples 0..N-1 (m)."""
        N = self.samples_per_cycle
        t = np.arange(N) * self.control_dt
        T, v, w = self.cycle_period, self.conveyor_speed, self.match_window / 2
        t1, t2 = self.pick_time - w, self.pick_time + w
        rest = (0.0, 0.0, 0.0)
        x = np.empty(N)
        a, b, c = t < t1, (t >= t1) & (t <= t2), t > t2
        x[a] = quintic(t[a], 0.0, t1, rest, (self.pick_x - v * w, v, 0.0))
        x[b] = self.pick_x + v * (t[b] - self.pick_time)
        x[c] = quintic(t[c], t2, T, (self.pick_x + v * w, v, 0.0), rest)
        y = np.empty(N)
        at_pick = (self.pick_y, 0.0, 0.0)
        y[a] = quintic(t[a], 0.0, t1, rest, at_pick)
        y[b] = self.pick_y
        y[c] = quintic(t[c], t2, T, at_pick, rest)
        z = np.zeros(N)
        top = (self.lift, 0.0, 0.0)
        for lo, hi in ((0.0, t1), (t2, T)):
            mid = (lo + hi) / 2
            up = (t >= lo) & (t < mid)
            down = (t >= mid) & (t <= hi)
            z[up] = quintic(t[up], lo, mid, rest, top)
            z[down] = quintic(t[down], mid, hi, top, rest)
        return {"x": x, "y": y, "z": z}


def _quintic_coefficients(t0: float, t1: float, p0, p1) -> tuple[float, ...]:
    """The coefficients c0..c5 of :func:`quintic`'s polynomial in s = t - t0.

    The boundary conditions' closed-form solution, in scalar IEEE arithmetic (no LAPACK, whose
    last bits depend on the CPU and the BLAS kernel): with T = t1 - t0, h = x1 - x0,

        c3 = (20 h - (8 v1 + 12 v0) T - (3 a0 - a1) T^2) / (2 T^3)
        c4 = (-30 h + (14 v1 + 16 v0) T + (3 a0 - 2 a1) T^2) / (2 T^4)
        c5 = (12 h - 6 (v1 + v0) T + (a1 - a0) T^2) / (2 T^5)
    """
    T = float(t1) - float(t0)
    x0, v0, a0 = (float(c) for c in p0)
    x1, v1, a1 = (float(c) for c in p1)
    h = x1 - x0
    T2 = T * T  # products, not powers (a power goes through libm)
    T3 = T2 * T
    c3 = (20.0 * h - (8.0 * v1 + 12.0 * v0) * T - (3.0 * a0 - a1) * T2) / (2.0 * T3)
    c4 = (-30.0 * h + (14.0 * v1 + 16.0 * v0) * T + (3.0 * a0 - 2.0 * a1) * T2) / (2.0 * T3 * T)
    c5 = (12.0 * h - 6.0 * (v1 + v0) * T + (a1 - a0) * T2) / (2.0 * T3 * T2)
    return (x0, v0, a0 / 2.0, c3, c4, c5)


class ProfilePiece(NamedTuple):
    """One polynomial piece of :class:`CycleProfile`'s reference of an axis."""

    start: float  # the piece's first time into the cycle (s)
    end: float  # its last (s)
    origin: float  # the time its polynomial's s = t - origin counts from (s)
    coefficients: tuple[float, ...]  # c0..c5 of the polynomial in s (m, m/s, ...)


class CycleProfile:
    """The task's one-cycle references at any time into the cycle: the same pieces as
    :meth:`TaskSpec.references`, for a cycle that follows the belt (its phase need not fall
    on a sample)."""

    def __init__(self, spec: TaskSpec) -> None:
        T, v, w = spec.cycle_period, spec.conveyor_speed, spec.match_window / 2
        t1, t2 = spec.pick_time - w, spec.pick_time + w
        rest = (0.0, 0.0, 0.0)
        at_pick = (spec.pick_y, 0.0, 0.0)
        top = (spec.lift, 0.0, 0.0)
        self.period = T
        # Per axis: pieces (start, end, start of s, coefficients), in time order.
        x = [
            (0.0, t1, 0.0, _quintic_coefficients(0.0, t1, rest, (spec.pick_x - v * w, v, 0.0))),
            (t1, t2, spec.pick_time, (spec.pick_x, v, 0.0, 0.0, 0.0, 0.0)),
            (t2, T, t2, _quintic_coefficients(t2, T, (spec.pick_x + v * w, v, 0.0), rest)),
        ]
        y = [
            (0.0, t1, 0.0, _quintic_coefficients(0.0, t1, rest, at_pick)),
            (t1, t2, t1, (spec.pick_y, 0.0, 0.0, 0.0, 0.0, 0.0)),
            (t2, T, t2, _quintic_coefficients(t2, T, at_pick, rest)),
        ]
        z = []
        for lo, hi in ((0.0, t1), (t2, T)):
            mid = (lo + hi) / 2
            z.append((lo, mid, lo, _quintic_coefficients(lo, mid, rest, top)))
            z.append((mid, hi, mid, _quintic_coefficients(mid, hi, top, rest)))
        z.insert(2, (t1, t2, t1, (0.0,) * 6))
        self._pieces = tuple(tuple(ProfilePiece(*p) for p in axis) for axis in (x, y, z))

    def __call__(self, tau: float) -> tuple[float, float, float]:
        """(x, y, z) references (m) at ``tau`` s into the cycle, 0 <= tau <= period."""
        out = []
        for pieces in self._pieces:
            piece = pieces[-1]
            for p in pieces:
                if tau <= p.end:
                    piece = p
                    break
            s = tau - piece.origin
            c0, c1, c2, c3, c4, c5 = piece.coefficients
            out.append(c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5)))))
        x, y, z = out
        return (x, y, z)


@dataclass(frozen=True)
class TaskEvent:
    time: float
    kind: str  # "arrived", "picked", "placed", "missed"
    part: int  # the part's body slot (recycled: a parked part is fed again)
    number: int = 0  # the part's number, 1 for the first to arrive


@dataclass
class TaskCounts:
    arrived: int = 0
    picked: int = 0
    placed: int = 0
    missed: int = 0


@dataclass
class TaskRunner:
    """Runs the task's events on a :class:`gantry_sim.rig.physics.GantryPhysics` each sample."""

    spec: TaskSpec
    physics: object
    belt: object = None  # a gantry_sim.rig.belt.Belt: the cycle follows it (else the clock)
    counts: TaskCounts = field(default_factory=TaskCounts)
    events: list[TaskEvent] = field(default_factory=list)
    # The sample index at which each of the task's cycles starts (0 first); a start at the
    # run's length closes its last cycle. Clock cycles: every samples_per_cycle; a cycle that
    # follows the belt starts when the belt's estimated travel passes a part spacing.
    cycle_starts: list[int] = field(default_factory=lambda: [0])

    def __post_init__(self) -> None:
        ph = self.physics
        self._numbers: dict[int, int] = {}  # body slot -> the number of the part it carries
        self._state = ["parked"] * len(ph.parts)
        self._home = ph.gripper_position()
        arrival_x = ph.arrival_position()[0] - self._home[0]
        spec = self.spec
        travel = {a: ph.travel(a) for a in AXES}
        for name, axis, value in (
            ("pick_x", "x", spec.pick_x),
            ("pick_y", "y", spec.pick_y),
            ("lift", "z", spec.lift),
        ):
            lo, hi = travel[axis]
            if not lo < value < hi:
                raise ValueError(
                    f"task {name} {value} m lies outside the {axis} axis's travel, "
                    f"{lo} to {hi} m (its end stops in the MJCF)"
                )
        for axis, r in spec.references().items():
            lo, hi = travel[axis]
            if not (lo < float(r.min()) and float(r.max()) < hi):
                raise ValueError(
                    f"task: the {axis} reference runs from {float(r.min()):.4g} to "
                    f"{float(r.max()):.4g} m, outside the {axis} axis's travel, {lo} to {hi} m "
                    "(its end stops in the MJCF); a slower conveyor_speed, a shorter "
                    "match_window or a pick nearer home keeps it inside"
                )
        if spec.pick_x <= arrival_x:
            raise ValueError(
                f"task pick_x {spec.pick_x} m must lie downstream of where parts arrive on the "
                f"belt, {arrival_x:.5f} m along X"
            )
        slowest = spec.conveyor_speed
        if self.belt is not None:
            slowest = self.belt.profile.slowest
        lead = (spec.pick_x - arrival_x) / slowest
        if not lead < spec.pick_time and self.belt is not None:
            need = (spec.pick_x - arrival_x) / spec.pick_time
            raise ValueError(
                f"belt: its slowest speed {slowest:.5g} m/s (task conveyor_speed "
                f"{spec.conveyor_speed} m/s changed by belt.change {self.belt.profile.change}) "
                f"is too slow: a part would need {lead:.3f} s to ride from its arrival to the "
                f"pick, longer than pick_time {spec.pick_time} s; the belt must stay faster "
                f"than {need:.5g} m/s"
            )
        if not lead < spec.pick_time:
            fastest = (spec.pick_x - arrival_x) / spec.pick_time
            raise ValueError(
                f"task conveyor_speed {spec.conveyor_speed} m/s is too slow: a part needs "
                f"{lead:.3f} s to ride from its arrival ({arrival_x:.5f} m along X) to the "
                f"pick at {spec.pick_x} m, longer than pick_time {spec.pick_time} s; the "
                f"conveyor must run faster than {fastest:.5g} m/s (or the pick lie closer, or "
                "later in the cycle)"
            )
        dt = self.spec.control_dt
        self._N = spec.samples_per_cycle
        self._k_arrive = round((self.spec.pick_time - lead) / dt)
        self._k_pick = round(self.spec.pick_time / dt)
        self._bin = tuple(ph.bin_position()[:2].tolist())
        # A part on the belt this far along X (world) has passed the pick: missed.
        self._missed_beyond = float(self._home[0]) + self.spec.pick_x + 0.03
        if self.belt is not None:
            self._start_belt(arrival_x)

    # -- a cycle that follows the belt ------------------------------------------------------
    def _start_belt(self, arrival_x: float) -> None:
        """The cycle's phase is the belt's travel as estimated from its encoder's counts, over
        the part spacing: cycle c spans [c L, (c + 1) L), its pick at c L + pick_time v (the
        nominal cycle's pick). Parts are put on the belt at a fixed spacing L by a feeder
        upstream of the pick: part c when the belt's true travel reaches
        c L + pick_time v - (pick_x - arrival), at the arrival spot plus the travel since."""
        spec = self.spec
        self._profile = spec.profile()
        self._L = spec.part_spacing
        self._phase_pick = spec.pick_time / spec.cycle_period
        self._feed_offset = spec.pick_time * spec.conveyor_speed - (spec.pick_x - arrival_x)
        self._next_feed = 0  # the number of parts fed so far
        self._cycle = 0
        self._picked_cycle = -1
        self.belt.reset()
        self.belt.update(0.0)
        self.reference_now = self._profile(0.0)

    @property
    def phase(self) -> float:
        """The cycles done so far, from the belt's position as estimated from its encoder
        (belt-following task only)."""
        return self.belt.estimate / self._L

    @property
    def belt_period_samples(self) -> float:
        """The cycle's period (samples) from the belt's measured speed: part spacing over
        speed, over the control period."""
        return self._L / (self.belt.measured_speed * self.spec.control_dt)

    def reference_preview(self, samples: int) -> list[tuple[float, float, float]]:
        """The belt-following cycle's (x, y, z) references now and over the next ``samples``
        control periods (m): ``reference_now``, then the cam at the belt's phase extrapolated
        at the speed of its estimate (the task's plan, for a feedforward's preview)."""
        spec, belt = self.spec, self.belt
        phi = belt.estimate / self._L
        rate = belt.estimate_speed * spec.control_dt / self._L
        out = [self.reference_now]
        for i in range(1, samples + 1):
            ph = phi + i * rate
            out.append(self._profile((ph - math.floor(ph)) * spec.cycle_period))
        return out

    def _update_belt(self, k: int) -> None:
        ph, spec, state, belt = self.physics, self.spec, self._state, self.belt
        t = k * spec.control_dt
        belt.update(t)
        phi = belt.estimate / self._L
        cycle = math.floor(phi)
        if cycle > self._cycle:  # a new cycle: release over the bin
            self._cycle = cycle
            self.cycle_starts.append(k)
            for i, s in enumerate(state):
                if s == "held":
                    ph.release(i)
                    state[i] = "falling"
        while belt.position >= self._next_feed * self._L + self._feed_offset:
            free = [i for i, s in enumerate(state) if s == "parked"]
            if not free:
                raise TaskError(
                    f"no parked part left for the arrival at t = {t:.2f} s"
                    f" (all {len(state)} parts are on the belt, held or falling)"
                )
            since = belt.position - (self._next_feed * self._L + self._feed_offset)
            ph.place_at_arrival(free[0], offset=since, speed=belt.profile.speed(t))
            state[free[0]] = "on_belt"
            self._next_feed += 1
            self._log(k, "arrived", free[0])
        if phi - cycle >= self._phase_pick and self._picked_cycle < cycle:
            self._picked_cycle = cycle
            self._try_pick(k)
        self._check_parts(k)
        self.reference_now = self._profile((phi - cycle) * spec.cycle_period)

    def _try_pick(self, k: int) -> None:
        ph = self.physics
        grip = ph.gripper_position()
        for i, s in enumerate(self._state):
            if s == "on_belt":
                top = ph.part_position(i) + np.array([0.0, 0.0, 0.01])
                if np.linalg.norm(top - grip) <= self.spec.capture_radius:
                    ph.grasp(i)
                    self._state[i] = "held"
                    self._log(k, "picked", i)

    def _log(self, k: int, kind: str, part: int) -> None:
        if kind == "arrived":
            self._numbers[part] = self.counts.arrived + 1
        number = self._numbers.get(part, 0)
        self.events.append(TaskEvent(round(k * self.spec.control_dt, 10), kind, part, number))
        setattr(self.counts, kind, getattr(self.counts, kind) + 1)

    def update(self, k: int) -> None:
        """Handle the events due at sample ``k`` (time k * control_dt), after the physics."""
        if self.belt is not None:
            self._update_belt(k)
            return
        ph = self.physics
        state = self._state
        phase = k % self._N
        if phase == 0 and k > 0:
            self.cycle_starts.append(k)
            for i, s in enumerate(state):
                if s == "held":
                    ph.release(i)
                    state[i] = "falling"
        if phase == self._k_arrive:
            free = [i for i, s in enumerate(state) if s == "parked"]
            if not free:
                raise TaskError(
                    f"no parked part left for the arrival at t = {k * self.spec.control_dt:.2f} s"
                    f" (all {len(state)} parts are on the belt, held or falling)"
                )
            ph.place_at_arrival(free[0])
            state[free[0]] = "on_belt"
            self._log(k, "arrived", free[0])
        if phase == self._k_pick:
            self._try_pick(k)
        self._check_parts(k)

    def _check_parts(self, k: int) -> None:
        ph, state = self.physics, self._state
        # Every sample: a part on the belt that passed the pick or fell off is missed; a
        # falling part that landed is placed (in the bin) or missed (beside it).
        for i, s in enumerate(state):
            if s == "on_belt":
                x, _, z = ph.part_position(i).tolist()
                if x > self._missed_beyond or z < 0.05:
                    ph.park(i)
                    state[i] = "parked"
                    self._log(k, "missed", i)
            elif s == "falling":
                x, y, z = ph.part_position(i).tolist()
                if z < 0.04:  # landed: in the bin, or beside it
                    bx, by = self._bin
                    inside = abs(x - bx) < 0.06 and abs(y - by) < 0.06
                    ph.park(i)
                    state[i] = "parked"
                    self._log(k, "placed" if inside else "missed", i)
