"""A discrete simulator of transfer-function plants of eq. (1), alone or in closed loop.

The plant takes the applied input u_act(k) (clipped to its own input limits), adds the input
disturbance mu(k) (eq. (2)), and its measured output is y(k) plus seeded white noise:

    y(k+1) = -sum_i a_i y(k-i+1) + sum_i b_i (u_act + mu)(k-d-i+1),   y_meas(k) = y(k) + v(k).

The update is straight-line Python compiled from the coefficients, like the controllers.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .base import Controller, Limits, linear_expression
from .errors import ConfigurationError
from .plant import DiscretePlant

__all__ = ["LoopResult", "PlantSimulator", "simulate_loop"]


class PlantSimulator:
    """Step a :class:`DiscretePlant` one sample at a time.

    Parameters
    ----------
    plant : DiscretePlant
    limits : Limits
        Input limits of the actuator; the applied input is clipped to them.
    noise_std : float
        Standard deviation of the white output-measurement noise.
    rng : numpy.random.Generator, optional
        Source of the noise; required when ``noise_std > 0`` so that results are seeded.
    """

    def __init__(
        self,
        plant: DiscretePlant,
        *,
        limits: Limits = Limits(),
        noise_std: float = 0.0,
        rng: np.random.Generator | None = None,
    ) -> None:
        noise_std = float(noise_std)
        if not (math.isfinite(noise_std) and noise_std >= 0.0):
            raise ConfigurationError(f"noise_std must be finite and >= 0; got {noise_std}")
        if noise_std > 0.0 and rng is None:
            raise ConfigurationError("noise_std > 0 needs an rng (numpy.random.Generator)")
        self.plant = plant
        self.limits = limits
        self.noise_std = noise_std
        self._rng = rng
        a, b = plant.a, plant.delayed_b
        ys = [f"y{i}" for i in range(len(a))]  # y(k), ..., y(k-n+1)
        vs = [f"v{i}" for i in range(len(b))]  # u~(k), ..., u~(k-m'+1)
        state = ys + vs[1:]
        body = linear_expression(
            [(-ai, y) for ai, y in zip(a, ys, strict=True)]
            + [(bi, v) for bi, v in zip(b, vs, strict=True)]
        )
        src = (
            "def advance(s, v0):\n"
            f"    {', '.join(state)}, = s\n"
            f"    y = {body}\n"
            f"    s[:] = (y, {', '.join((ys[:-1] + vs[:-1]))},)\n"
            "    return y\n"
        ).replace("(y, ,)", "(y,)")
        namespace: dict = {}
        exec(compile(src, "<PlantSimulator>", "exec"), namespace)
        self._advance = namespace["advance"]
        self._size = len(state)
        self.reset()

    def reset(self) -> None:
        """All past outputs and inputs zero."""
        self._s = [0.0] * self._size
        self.output = 0.0

    def measure(self) -> float:
        """y(k) plus one fresh noise sample."""
        if self.noise_std:
            return self.output + self.noise_std * float(self._rng.standard_normal())
        return self.output

    def advance(self, u: float, disturbance: float = 0.0) -> float:
        """Apply u(k) (clipped) plus mu(k) and return y(k+1)."""
        self.output = self._advance(self._s, self.limits.clip(u) + disturbance)
        return self.output


@dataclass(frozen=True)
class LoopResult:
    """Time series of a closed-loop run, one entry per sample k = 0..steps-1 (arrays of float).

    ``output`` is the true y(k), ``measurement`` y(k) + noise, ``error`` the true y(k) - r(k);
    the others are the controller's internals at k (see :class:`controllers.base.Internals`).
    """

    reference: np.ndarray
    disturbance: np.ndarray
    output: np.ndarray
    measurement: np.ndarray
    error: np.ndarray
    command: np.ndarray
    applied: np.ndarray
    u_tilde: np.ndarray
    disturbance_estimate: np.ndarray
    saturated: np.ndarray


def _series(name: str, value, steps: int) -> np.ndarray:
    if callable(value):
        value = [value(k) for k in range(steps)]
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(steps, float(arr))
    if arr.shape != (steps,):
        raise ConfigurationError(f"{name} must be a scalar or hold {steps} samples; got shape {arr.shape}")
    return arr


def simulate_loop(
    plant: DiscretePlant,
    controller: Controller,
    *,
    steps: int,
    reference: float | np.ndarray | Callable[[int], float] = 0.0,
    disturbance: float | np.ndarray | Callable[[int], float] = 0.0,
    limits: Limits | None = None,
    noise_std: float = 0.0,
    seed: int | None = None,
) -> LoopResult:
    """Run ``controller`` on ``plant`` for ``steps`` samples from rest.

    The plant's input limits default to the controller's. Noise comes from
    ``numpy.random.default_rng(seed)``: the same seed gives the same bits.
    """
    if isinstance(steps, bool) or int(steps) != steps or steps < 1:
        raise ConfigurationError(f"steps must be a positive whole number; got {steps!r}")
    steps = int(steps)
    r = _series("reference", reference, steps)
    mu = _series("disturbance", disturbance, steps)
    rng = np.random.default_rng(seed)
    noise = noise_std * rng.standard_normal(steps) if noise_std else np.zeros(steps)
    sim = PlantSimulator(plant, limits=limits or controller.limits, noise_std=0.0)
    y = np.empty(steps)
    out = np.empty((steps, 6))
    step = controller.step
    advance = sim.advance
    rl, ml, nl = r.tolist(), mu.tolist(), noise.tolist()
    rows = []
    yk = 0.0
    ys = []
    for k in range(steps):
        ys.append(yk)
        step(yk + nl[k], rl[k])
        rows.append(controller.internals)
        yk = advance(rows[-1][2], ml[k])
    y[:] = ys
    out[:] = [row[:6] for row in rows]
    return LoopResult(
        reference=r,
        disturbance=mu,
        output=y,
        measurement=y + noise,
        error=y - r,
        command=out[:, 1],
        applied=out[:, 2],
        u_tilde=out[:, 3],
        disturbance_estimate=out[:, 4],
        saturated=out[:, 5].astype(bool),
    )
