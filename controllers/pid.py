"""A discrete PID controller with anti-windup by back-calculation, a baseline to compare with.

With e(k) = y(k) - r(k) (the project's sign):

    u(k)   = -(Kp e(k) + I(k) + D(k))
    D(k)   = a D(k-1) + Kd (1 - a) (e(k) - e(k-1)) / dt,   a = exp(-dt / tf)
    I(k+1) = I(k) + Ki dt e(k) - Kt (u_act(k) - u(k))

The back-calculation term bleeds the integrator while the command is saturated. Runs as a
compiled kernel like the other linear controllers, so it can be analysed and snapshotted.
"""

from __future__ import annotations

import math

from .base import Limits, LinearController
from .errors import ConfigurationError
from .kernel import Clip, KernelSpec, Linear, Subtracted

__all__ = ["PIDController"]


class PIDController(LinearController):
    """PID with a first-order filtered derivative and back-calculation anti-windup.

    Parameters
    ----------
    kp, ki, kd : float
        The proportional, integral and derivative gains on the error: kp in units of the
        command per unit of error, ki the same per second (on the error's integral), kd the
        same times a second (on its rate).
    dt : float
        Sample time, s.
    derivative_filter : float
        Time constant tf of the derivative's low-pass filter, s (> 0).
    tracking_gain : float, optional
        Kt of the back-calculation; default 1 (an integrator that sheds the excess in one step
        when Ki dt is small against Kp).
    """

    def __init__(
        self,
        *,
        kp: float,
        ki: float = 0.0,
        kd: float = 0.0,
        dt: float,
        derivative_filter: float | None = None,
        tracking_gain: float = 1.0,
        limits: Limits = Limits(),
        on_nonfinite: str = "raise",
    ) -> None:
        for name, v in (("kp", kp), ("ki", ki), ("kd", kd), ("tracking_gain", tracking_gain)):
            if not (math.isfinite(v) and v >= 0):
                raise ConfigurationError(f"PID {name} must be finite and >= 0; got {v}")
        if not (math.isfinite(dt) and dt > 0):
            raise ConfigurationError(f"PID dt must be positive; got {dt}")
        tf = 2 * dt if derivative_filter is None else derivative_filter
        if not (math.isfinite(tf) and tf > 0):
            raise ConfigurationError(f"PID derivative_filter must be positive; got {tf}")
        self.gains = {
            "kp": kp,
            "ki": ki,
            "kd": kd,
            "derivative_filter": tf,
            "tracking_gain": tracking_gain,
        }
        a = math.exp(-dt / tf)
        g = kd * (1 - a) / dt
        rows = (
            Linear("d", [(a, "d1"), (g, "e"), (-g, "e1")]),
            Subtracted("ut", [(kp, "e"), (1.0, "i1"), (1.0, "d")]),
            Linear("mu", []),
            Linear("u", [(1.0, "ut")]),
            Clip("ua", "u", "lo", "hi"),
        )
        spec = KernelSpec(
            state=("e1", "d1", "i1"),
            rows=rows,
            next_state=(
                "e",
                "d",
                [(1.0, "i1"), (ki * dt, "e"), (-tracking_gain, "ua"), (tracking_gain, "u")],
            ),
            # Without a plant model, the best guess of the next error is the last one.
            prediction="e",
        )
        self._install(spec, dt=dt, limits=limits, on_nonfinite=on_nonfinite)
