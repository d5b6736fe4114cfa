"""A plug-in controller for gantry-sim: a lead-lag with integral action.

    C(s) = kp (1 + wi / s) (1 + s / wz) / (1 + s / wp),   wz = wc / sqrt(ratio), wp = wc sqrt(ratio)

the lead centred on the crossover wc (its phase boost asin((ratio - 1) / (ratio + 1)), 37 deg
for ratio 4), the integrator's corner wi = wc / integral_ratio, and kp such that the loop
gain is 1 at wc on the axis's design model. Discretized by Tustin at the control period.
With the project's sign (e = y - r):

    v(k)   = lead-lag filter of e(k)
    u(k)   = -kp (v(k) + I(k)),   u_act(k) = u(k) clipped to the drive limits
    I(k+1) = I(k) + wi dt v(k) - tracking_gain (u_act(k) - u(k)) / kp   (back-calculation)

``track`` sets the integrator so that the command equals the applied one: a switch to this
controller is bumpless.

Run it on an axis by its import path (the directory holding this file on PYTHONPATH):

    PYTHONPATH=examples gantry-sim run pick-and-place --controller x=lead_lag:factory

or from a scenario, ``controller = "lead_lag:factory"`` with ``params = { crossover_hz = 3.0 }``.
"""

from __future__ import annotations

import math

import numpy as np

from controllers import (
    ConfigurationError,
    Controller,
    DiscretePlant,
    Internals,
    Limits,
    NonFiniteMeasurementError,
    Snapshot,
)

__all__ = ["LeadLagController", "factory"]

DEFAULTS = {"crossover_hz": 3.0, "lead_ratio": 4.0, "integral_ratio": 5.0, "tracking_gain": 1.0}


class LeadLagController(Controller):
    """A lead-lag with integral action and back-calculation anti-windup (module docstring).

    Parameters
    ----------
    kp : float
        Gain, command units per unit of error (> 0).
    wz, wp, wi : float
        Lead zero, lead pole and integrator corner, rad/s (> 0, wz < wp).
    dt : float
        Control period, s.
    limits : controllers.Limits
        The drive limits.
    tracking_gain : float
        Back-calculation gain (>= 0; 1 sheds the excess in one step).
    """

    def __init__(
        self,
        *,
        kp: float,
        wz: float,
        wp: float,
        wi: float,
        dt: float,
        limits: Limits = Limits(),
        tracking_gain: float = 1.0,
    ) -> None:
        for name, v in (("kp", kp), ("wz", wz), ("wp", wp), ("wi", wi), ("dt", dt)):
            if not (math.isfinite(v) and v > 0):
                raise ConfigurationError(f"lead-lag {name} must be finite and > 0; got {v}")
        if not wz < wp:
            raise ConfigurationError(f"lead-lag zero {wz} must be below its pole {wp} (rad/s)")
        if not (math.isfinite(tracking_gain) and tracking_gain >= 0):
            raise ConfigurationError(f"lead-lag tracking_gain must be >= 0; got {tracking_gain}")
        self.kp, self.wz, self.wp, self.wi = kp, wz, wp, wi
        self.dt = dt
        self.limits = limits
        self.on_nonfinite = "raise"
        self.tracking_gain = tracking_gain
        # Tustin, s = (2 / dt) (1 - z^-1) / (1 + z^-1): v(k) = b0 e(k) + b1 e(k-1) - a1 v(k-1).
        c = 2.0 / dt
        den = 1.0 + c / wp
        self._b0, self._b1 = (1.0 + c / wz) / den, (1.0 - c / wz) / den
        self._a1 = (1.0 - c / wp) / den
        self.reset()

    def reset(self) -> None:
        self._e1 = self._v1 = self._i = 0.0
        self._internals = Internals(0.0, 0.0, 0.0, 0.0, 0.0, False, False, 0.0)

    def _filter(self, e: float) -> float:
        return self._b0 * e + self._b1 * self._e1 - self._a1 * self._v1

    def step(self, measurement: float, reference: float) -> float:
        e = measurement - reference
        if not math.isfinite(e):
            raise NonFiniteMeasurementError(
                f"non-finite input to the lead-lag: measurement = {measurement}, "
                f"reference = {reference}; the state is unchanged"
            )
        v = self._filter(e)
        u = -self.kp * (v + self._i)
        ua = self.limits.clip(u)
        self._i += self.wi * self.dt * v - self.tracking_gain * (ua - u) / self.kp
        self._e1, self._v1 = e, v
        self._internals = Internals(e, u, ua, u, 0.0, ua != u, False, e)
        return ua

    def track(self, measurement: float, reference: float, applied: float) -> None:
        """Follow the loop while another controller drives it with ``applied``: the integrator
        takes the value that makes this controller's command equal ``applied``."""
        e = measurement - reference
        if not (math.isfinite(e) and math.isfinite(applied)):
            return
        v = self._filter(e)
        self._i = -applied / self.kp - v + self.wi * self.dt * v
        self._e1, self._v1 = e, v
        self._internals = Internals(e, applied, applied, applied, 0.0, False, False, e)

    @property
    def internals(self) -> Internals:
        return self._internals

    def snapshot(self) -> Snapshot:
        return Snapshot(self._owner(), (self._e1, self._v1, self._i))

    def restore(self, snapshot: Snapshot) -> None:
        if not isinstance(snapshot, Snapshot) or snapshot.owner != self._owner():
            raise ConfigurationError("a snapshot of another controller")
        values = snapshot.values
        if len(values) != 3 or not all(math.isfinite(v) for v in values):
            raise ConfigurationError(f"a lead-lag snapshot is 3 finite values; got {values}")
        self._e1, self._v1, self._i = (float(v) for v in values)

    def _owner(self) -> str:
        return f"LeadLagController({self.kp!r}, {self.wz!r}, {self.wp!r}, {self.wi!r})"


def design(plant: DiscretePlant, *, limits: Limits, **options) -> LeadLagController:
    """A lead-lag for ``plant``: crossover ``crossover_hz`` (Hz), lead ``lead_ratio`` (wp / wz),
    integrator corner wc / ``integral_ratio``, gain 1 at the crossover on the model."""
    unknown = sorted(set(options) - set(DEFAULTS))
    if unknown:
        raise ValueError(
            f"the lead-lag takes no option {unknown[0]!r}; it takes {', '.join(DEFAULTS)}"
        )
    o = DEFAULTS | options
    for name, v in o.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"lead-lag option {name} must be a number; got {v!r}")
    if not 0 < o["crossover_hz"] < 0.5 / plant.dt:
        raise ValueError(f"crossover_hz must be in (0, {0.5 / plant.dt}); got {o['crossover_hz']}")
    if o["lead_ratio"] <= 1 or o["integral_ratio"] <= 0:
        raise ValueError("lead_ratio must be > 1 and integral_ratio > 0")
    wc = 2 * math.pi * o["crossover_hz"]
    r = math.sqrt(o["lead_ratio"])
    wz, wp, wi = wc / r, wc * r, wc / o["integral_ratio"]
    s = 1j * wc
    shape = (1 + wi / s) * (1 + s / wz) / (1 + s / wp)
    gain = abs(plant.frequency_response(np.array([wc * plant.dt]))[0] * shape)
    return LeadLagController(
        kp=1.0 / gain,
        wz=wz,
        wp=wp,
        wi=wi,
        dt=plant.dt,
        limits=limits,
        tracking_gain=o["tracking_gain"],
    )


def factory(*, axis: str, plant: DiscretePlant, limits: Limits, params: dict) -> Controller:
    """The gantry-sim plug-in entry: a lead-lag for ``axis`` designed from its ``plant``."""
    return design(plant, limits=limits, **params)
