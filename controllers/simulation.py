"""A discrete simulator of transfer-function plants of eq. (1), alone or in closed loop.

The plant takes the applied input u_act(k) (clipped to its own input limits), adds the input
disturbance mu(k) (eq. (2)), and its measured output is y(k) plus seeded white noise:

    y(k+1) = -sum_i a_i y(k-i+1) + sum_i b_i (u_act + mu)(k-d-i+1),   y_meas(k) = y(k) + v(k).

The update is straight-line Python compiled from the coefficients, like the controllers; a
closed loop with a :class:`controllers.base.LinearController` runs as one fused kernel.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .base import Controller, Internals, Limits, LinearController
from .errors import ConfigurationError, ControllersError, NonFiniteCommandError, SimulationError
from .kernel import KernelSpec, Linear, compile_loop, compile_plant
from .plant import DiscretePlant

__all__ = ["LoopResult", "PlantSimulator", "SimulationError", "simulate_loop"]


def _plant_spec(plant: DiscretePlant) -> KernelSpec:
    a, b = plant.a, plant.delayed_b
    ys = [f"y{i}" for i in range(len(a))]  # y(k), ..., y(k-n+1)
    vs = [f"v{i}" for i in range(len(b))]  # u~(k), ..., u~(k-m'+1)
    output = [(-ai, y) for ai, y in zip(a, ys, strict=True)]
    output += [(bi, v) for bi, v in zip(b, vs, strict=True)]
    return KernelSpec(
        state=(*ys, *vs[1:]),
        rows=(Linear("v0", [(1.0, "u"), (1.0, "mu")]), Linear("y", output)),
        next_state=("y", *ys[:-1], *vs[:-1]),
    )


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
        self.spec = _plant_spec(plant)
        self.source, self._advance = compile_plant(
            self.spec, limits.lower, limits.upper, "PlantSimulator"
        )
        self.reset()

    def reset(self) -> None:
        """All past outputs and inputs zero."""
        self._s = [0.0] * len(self.spec.state)

    @property
    def output(self) -> float:
        """The current output y(k), noise-free."""
        return self._s[0]

    def measure(self) -> float:
        """y(k) plus one fresh noise sample."""
        if self.noise_std:
            return self._s[0] + self.noise_std * float(self._rng.standard_normal())
        return self._s[0]

    def advance(self, u: float, disturbance: float = 0.0) -> float:
        """Apply u(k) (clipped) plus mu(k) and return y(k+1). A non-finite ``u`` or
        ``disturbance`` raises :class:`NonFiniteCommandError` and leaves the plant as it was
        (it never reaches the plant)."""
        if u - u != 0.0 or disturbance - disturbance != 0.0:  # NaN or infinite
            raise NonFiniteCommandError(
                f"advance: the input must be finite; got u = {u}, disturbance = {disturbance}; "
                "the plant's state is unchanged"
            )
        return self._advance(self._s, u, disturbance)


@dataclass(frozen=True)
class LoopResult:
    """Time series of a closed-loop run, one entry per sample k = 0..K-1 (arrays of float).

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
        raise ConfigurationError(
            f"{name} must be a scalar or hold {steps} samples; got shape {arr.shape}"
        )
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise ConfigurationError(f"{name} must be finite; sample {bad[0]} is {arr[bad[0]]}")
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
    """Run ``controller`` on ``plant`` for ``steps`` samples, the plant from rest.

    At each sample k: measure y(k) + v(k), step the controller with r(k), apply its command
    (clipped to the plant's input limits, by default the controller's) plus mu(k).
    The controller continues from its current state. Noise comes from
    ``numpy.random.default_rng(seed)``: the same seed gives the same bits.

    A :class:`controllers.base.LinearController` runs fused with the plant in one compiled
    kernel. A run in which that kernel meets a non-finite value (a plant output, a command,
    the controller's final state) is discarded and replayed by stepping the controller, so
    that its ``on_nonfinite`` policy decides, exactly as for any other controller: a
    non-finite command is never applied (``"raise"`` stops the run before that sample,
    ``"hold"`` applies the last command instead).

    Raises
    ------
    SimulationError
        When the plant output becomes non-finite or the controller raises; its ``partial``
        attribute holds the samples before the fault.
    """
    if isinstance(steps, bool) or int(steps) != steps or steps < 1:
        raise ConfigurationError(f"steps must be a positive whole number; got {steps!r}")
    steps = int(steps)
    r = _series("reference", reference, steps)
    mu = _series("disturbance", disturbance, steps)
    noise = np.zeros(steps)
    if noise_std:
        noise = float(noise_std) * np.random.default_rng(seed).standard_normal(steps)
    limits = limits or controller.limits
    if isinstance(controller, LinearController):
        columns, fault = _run_fused(controller, plant, limits, r, mu, noise)
    else:
        sim = PlantSimulator(plant, limits=limits)
        columns, fault = _run_stepwise(controller, sim, r, mu, noise)
    result = _result(r, mu, noise, columns)
    if fault is not None:
        raise SimulationError(
            f"closed-loop simulation stopped at sample {result.output.size} of {steps}: {fault}",
            result,
        )
    return result


def _run_fused(controller: LinearController, plant: DiscretePlant, limits: Limits, r, mu, noise):
    """Controller and plant kernels fused: the same arithmetic as stepping, without calls.

    The kernel checks only the plant output in its loop (it stops when that is not finite);
    the commands and the final controller state are checked after it. If anything was not
    finite the run is replayed step by step (:func:`_run_stepwise`) from the controller's
    state before it, which the fused run did not touch.
    """
    spec = _plant_spec(plant)
    _, run = compile_loop(controller.kernel_spec, spec, "closed loop")
    cs = list(controller.state)
    ps = [0.0] * len(spec.state)  # the plant from rest
    columns, last = run(
        cs,
        ps,
        r.tolist(),
        mu.tolist(),
        noise.tolist(),
        controller.limits.lower,
        controller.limits.upper,
        limits.lower,
        limits.upper,
    )
    if len(columns[0]) == r.size and _all_finite(columns[1]) and _all_finite(cs):
        controller.resume(cs, Internals(*last))
        return columns, None
    return _run_stepwise(controller, PlantSimulator(plant, limits=limits), r, mu, noise)


def _all_finite(values: list[float]) -> bool:
    """Every entry finite: one sum, entry by entry only if the sum is not finite."""
    z = sum(values)
    return z - z == 0.0 or all(map(math.isfinite, values))


def _run_stepwise(controller: Controller, sim: PlantSimulator, r, mu, noise):
    step, advance = controller.step, sim.advance
    ys: list[float] = []
    rows: list[Internals] = []
    fault = None
    y = 0.0
    try:
        for rk, mk, vk in zip(r.tolist(), mu.tolist(), noise.tolist(), strict=True):
            ua = step(y + vk, rk)
            rows.append(controller.internals)
            ys.append(y)
            y = advance(ua, mk)
            if not math.isfinite(y):
                fault = f"the plant output became {y} at sample {len(ys)}"
                break
    except (ArithmeticError, ControllersError) as exc:
        fault = str(exc)
    signals = list(zip(*rows, strict=True))[1:5] if rows else [(), (), (), ()]
    return (ys, *signals), fault


def _result(r, mu, noise, columns) -> LoopResult:
    y, u, ua, ut, mh = (np.array(c, dtype=float) for c in columns)
    k = y.size
    return LoopResult(
        reference=r[:k],
        disturbance=mu[:k],
        output=y,
        measurement=y + noise[:k],
        error=y - r[:k],
        command=u,
        applied=ua,
        u_tilde=ut,
        disturbance_estimate=mh,
        saturated=ua != u,
    )
