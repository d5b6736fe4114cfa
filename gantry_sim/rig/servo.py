"""The servo drives, the axes' default drives (``[rig] drive = "servo"``).

Each axis's drive is a servo amplifier in velocity mode, as on the rig: the command (V,
+-10 V, through a 16-bit DAC) sets a velocity demand through the amplifier's velocity
constant; a PI velocity loop produces the motor force, limited to the motor's and
amplifier's peak rating, and an I^2 t fold-back enforces the continuous rating.

Where the MJCF can, MuJoCo does it inside its step (``models/gantry-servo.xml``): the PI
loop is two actuators fed the same command, ``<axis>_drive`` (proportional part,
``kv (Kvc u - v)``) and ``<axis>_drive_i`` (integral part, ``ki (Kvc integral(u) - q)``),
both on the axis's drive tendon, whose ``actuatorfrcrange`` clamps their total to the peak
force. What the MJCF cannot do :class:`gantry_sim.rig.physics.GantryPhysics` does after every
physics step, in C (:mod:`gantry_sim.rig.native`; its Python loop is the reference): the
I^2 t fold-back (it lowers the tendon's force range), the anti-windup clamp of the integral
part and the force statistics. The DAC's quantization acts on each command as it is set.
The loops are fitted so that the 0.5 ms physics step resolves them (models/README.md).

Sources of every figure: models/README.md ("The servo drives").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from ..drives import DEFAULT_DRIVE, DRIVE_KINDS

__all__ = [
    "DAC_BITS",
    "DEFAULT_DRIVE",
    "DRIVES",
    "DRIVE_KINDS",
    "Z_ROTOR_INERTIA_KG_M2",
    "Z_SCREW_EFFICIENCY",
    "Z_SCREW_LEAD_M",
    "DriveWindow",
    "ServoDrive",
    "ThermalLimit",
    "combine_stats",
    "drive_figures",
    "quantize",
]

DAC_BITS = 16  # the command's DAC: 16 bits over the +-10 V range
_DAC_RANGE = (-10.0, 10.0)
DAC_LSB = (_DAC_RANGE[1] - _DAC_RANGE[0]) / 2**DAC_BITS  # V per count: 0.305 mV


def quantize(volts: float) -> float:
    """The DAC's output for a command of ``volts``: the nearest of its 2^16 codes
    (-32768 ... 32767 counts of :data:`DAC_LSB`), the range's ends clamped."""
    if volts - volts != 0.0:  # NaN or infinite: left to the drive's own check
        return volts
    code = round(volts / DAC_LSB)
    if code > _CODE_MAX:  # comparisons, not min(max()): called three times a period
        code = _CODE_MAX
    elif code < _CODE_MIN:
        code = _CODE_MIN
    return code * DAC_LSB


_CODE_MIN, _CODE_MAX = -(2 ** (DAC_BITS - 1)), 2 ** (DAC_BITS - 1) - 1  # the DAC's codes


@dataclass(frozen=True)
class ServoDrive:
    """One axis's motor and amplifier ratings (forces along the axis, N).

    ``peak_force_n`` is the MJCF's drive tendon ``actuatorfrcrange`` (checked by the tests);
    ``continuous_force_n`` the rating the I^2 t fold-back enforces; ``peak_time_s`` how long
    the peak force may last from cold; ``force_constant_n_per_a`` the motor's force per
    ampere (the current a force needs)."""

    motor: str
    peak_force_n: float
    continuous_force_n: float
    peak_time_s: float
    force_constant_n_per_a: float

    @property
    def thermal_capacity(self) -> float:
        """The I^2 t budget above the continuous rating, N^2 s: (F_p^2 - F_c^2) t_p."""
        return (self.peak_force_n**2 - self.continuous_force_n**2) * self.peak_time_s

    def current_a(self, force_n: float) -> float:
        return force_n / self.force_constant_n_per_a


# Z: a 100 W AC servo motor (Yaskawa SGM7J-01A: 0.318 N m rated, 1.11 N m peak, 0.413 N m/A,
# rotor inertia 0.0395e-4 kg m^2) on a 5 mm lead ball screw of 90 % efficiency:
# F = 2 pi eta T / lead.
Z_ROTOR_INERTIA_KG_M2 = 0.0395e-4
Z_SCREW_LEAD_M = 0.005
Z_SCREW_EFFICIENCY = 0.9
_SCREW = 2 * math.pi * Z_SCREW_EFFICIENCY / Z_SCREW_LEAD_M  # N per N m
DRIVES: dict[str, ServoDrive] = {
    "x": ServoDrive("iron-core linear motor", 1000.0, 300.0, 1.0, 100.0),
    "y": ServoDrive("iron-core linear motor", 300.0, 100.0, 1.0, 50.0),
    "z": ServoDrive(
        "100 W AC servo motor on a 5 mm ball screw",
        round(1.11 * _SCREW, 1),
        round(0.318 * _SCREW, 1),
        1.0,
        round(0.413 * _SCREW, 1),
    ),
}


class ThermalLimit:
    """An I^2 t fold-back: the force limit is the peak rating until the heat above the
    continuous rating, E = integral of (F^2 - F_c^2) dt (never below 0), reaches
    (F_p^2 - F_c^2) t_p; it is then the continuous rating until E falls back to ``release``
    of that budget. From cold at a constant |F| = F > F_c the fold-back comes after
    t = (F_p^2 - F_c^2) t_p / (F^2 - F_c^2). A peak rating at or below the continuous one
    (a sweep's ``a.peak_force``, ``a.continuous_force``) leaves nothing to fold back: the limit
    is the peak rating throughout (``capacity`` is then infinite, ``use`` 0)."""

    def __init__(self, drive: ServoDrive, release: float = 0.9) -> None:
        self.release = release
        self.rate(drive)
        self.reset()

    def rate(self, drive: ServoDrive) -> None:
        """Take the ratings of ``drive`` from now on (the heat so far kept: :meth:`reset`
        starts cold)."""
        self.drive = drive
        capacity = drive.thermal_capacity
        self.capacity = capacity if capacity > 0.0 else math.inf
        self._fc2 = drive.continuous_force_n**2

    def reset(self) -> None:
        self.heat = 0.0  # N^2 s above the continuous rating
        self.folded = False

    @property
    def continuous_squared(self) -> float:
        """F_c^2 (N^2), as the heat's update uses it."""
        return self._fc2

    @property
    def limit(self) -> float:
        """The force limit now (N)."""
        return self.drive.continuous_force_n if self.folded else self.drive.peak_force_n

    @property
    def use(self) -> float:
        """The share of the I^2 t budget used now (1: folded back)."""
        return self.heat / self.capacity

    def accumulate(self, force_n: float, dt: float) -> None:
        """Account for ``force_n`` applied for ``dt`` s without folding back (the drive's
        force limit turned off: ``GantryPhysics.set_drive_effects``)."""
        heat = self.heat + (force_n * force_n - self._fc2) * dt
        self.heat = heat if heat > 0.0 else 0.0

    def update(self, force_n: float, dt: float) -> float:
        """Account for ``force_n`` applied for ``dt`` s; return the limit from now on."""
        heat = self.heat + (force_n * force_n - self._fc2) * dt
        self.heat = heat if heat > 0.0 else 0.0
        if self.folded:
            if self.heat <= self.release * self.capacity:
                self.folded = False
        elif self.heat >= self.capacity:
            self.folded = True
        return self.limit


class DriveWindow(NamedTuple):
    """A servo drive's statistics over a window of physics steps
    (``GantryPhysics.take_drive_stats``)."""

    steps: int  # physics steps in the window
    force_squared: float  # sum of F^2 over them (N^2)
    peak_force: float  # peak |F| (N)
    steps_at_limit: int  # steps with |F| at the force limit
    peak_use: float  # peak share of the I^2 t budget (1: folded back)


def combine_stats(windows) -> dict[str, DriveWindow]:
    """The statistics of consecutive windows (``GantryPhysics.take_drive_stats``) as one."""
    out: dict[str, DriveWindow] = {}
    empty = DriveWindow(0, 0.0, 0.0, 0, 0.0)
    for w in windows:
        for a, new in w.items():
            new, o = DriveWindow(*new), out.get(a, empty)
            out[a] = DriveWindow(
                o.steps + new.steps,
                o.force_squared + new.force_squared,
                max(o.peak_force, new.peak_force),
                o.steps_at_limit + new.steps_at_limit,
                max(o.peak_use, new.peak_use),
            )
    return out


def drive_figures(
    stats: dict[str, DriveWindow],
    events: dict[str, dict[str, int]] | None = None,
    ratings: dict[str, ServoDrive] | None = None,
):
    """Per axis, what a run reports of its motor force: peak and RMS (N), the fraction of
    physics steps at the force limit, the continuous rating's use (RMS over the rating),
    the I^2 t budget's peak use (1: folded back), the ratings, and with ``events`` (kind ->
    axis -> count) the times the force limit was reached and the drive folded back.
    ``ratings``: each axis's drive (default :data:`DRIVES`; a physics whose ratings a sweep
    changed: ``GantryPhysics.drive_ratings()``)."""
    out = {}
    ratings = DRIVES if ratings is None else ratings
    for a, (n, f2, peak, at, use) in stats.items():
        d = ratings[a]
        rms = math.sqrt(f2 / n) if n else 0.0
        fig = {
            "peak_force_n": peak,
            "rms_force_n": rms,
            "at_limit_fraction": at / n if n else 0.0,
            "continuous_use": rms / d.continuous_force_n,
            "thermal_peak_use": use,
            "peak_rating_n": d.peak_force_n,
            "continuous_rating_n": d.continuous_force_n,
            "peak_current_a": d.current_a(peak),
        }
        if events is not None:
            fig["force_limit_events"] = events.get("force_limit", {}).get(a, 0)
            fig["fold_back_events"] = events.get("fold_back", {}).get(a, 0)
        out[a] = fig
    return out


DRIVE_UNITS = {
    "peak_force_n": "N",
    "rms_force_n": "N",
    "at_limit_fraction": "1 (fraction of physics steps)",
    "continuous_use": "1 (RMS force over the continuous rating)",
    "thermal_peak_use": "1 (share of the I2t budget; 1: folded back)",
    "peak_rating_n": "N",
    "continuous_rating_n": "N",
    "peak_current_a": "A",
    "force_limit_events": "times reached",
    "fold_back_events": "times",
}
