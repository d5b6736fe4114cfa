"""What the benchmarks share: the best of repeated timings, a controller's per-step cost,
the step kernels' switch, the spreads they report and the environment of the commands they
time in fresh processes."""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import NamedTuple

import numpy as np

from controllers import LinearController
from controllers.kernel import KERNELS_VARIABLE

__all__ = [
    "StepCost",
    "best",
    "kernels",
    "per_step_us",
    "source_root",
    "spread",
    "this_code_environment",
    "value_range",
]


def best(fn: Callable[[], object], repeats: int) -> float:
    """The shortest wall time of ``repeats`` calls of ``fn``, s: the usual way to reduce the
    noise of a shared machine.

    Parameters
    ----------
    fn : callable
        What is timed, called with no arguments (its result is dropped).
    repeats : int
        How many times it is called (at least 1, else the result is ``inf``).
    """
    shortest = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        shortest = min(shortest, time.perf_counter() - t0)
    return shortest


def _numpy_step(controller: LinearController) -> Callable[[float], float]:
    """Baseline: the same controller as numpy matrix products, the usual way to write it:
    u = C x + D e, u_act = sat(u), x' = A_s x + B_e e + B_u u_act."""
    A_s, B_e, B_u, C, D = controller.saturated_state_space()
    B_e, B_u, C, D = B_e[:, 0], B_u[:, 0], C[0], D[0, 0]
    x = np.zeros(A_s.shape[0])
    lo, hi = controller.limits.lower, controller.limits.upper

    def step(e: float) -> float:
        nonlocal x
        u = float(C @ x + D * e)
        ua = min(max(u, lo), hi)
        x = A_s @ x + B_e * e + B_u * ua
        return ua

    return step


class StepCost(NamedTuple):
    """A controller's per-step cost (:func:`per_step_us`), microseconds.

    Attributes
    ----------
    step_us : float
        Its own ``step(error, reference)``.
    numpy_step_us : float or None
        The same controller as numpy matrix products (the baseline), for a
        :class:`controllers.LinearController`; None for any other controller.
    """

    step_us: float
    numpy_step_us: float | None


def per_step_us(controller, steps: int, repeats: int, *, numpy: bool = False) -> StepCost:
    """The per-step cost of ``controller``, and of its numpy baseline, the best of repeats.

    The controller steps through ``steps`` small random errors (seeded, the same every
    call), its reference 0; its state is not reset between repeats.

    Parameters
    ----------
    controller : controller
        Anything with ``step(error, reference)``; a :class:`controllers.LinearController` is
        timed against its numpy baseline as well.
    steps : int
        Steps a repeat.
    repeats : int
        Repeats, the best of which is taken.
    numpy : bool
        Give the errors as numpy float64 scalars (as read from a numpy array) instead of
        Python floats.

    Returns
    -------
    StepCost
        Microseconds a step, the controller's and the baseline's (None when it has none).
    """
    errors = (1e-4 * np.random.default_rng(0).standard_normal(steps)).tolist()
    if numpy:  # measurements as read from a numpy array: numpy float64 scalars
        errors = list(np.array(errors))
    step = controller.step

    def ours():
        for e in errors:
            step(e, 0.0)

    if not isinstance(controller, LinearController):
        return StepCost(best(ours, repeats) / steps * 1e6, None)
    base_step = _numpy_step(controller)

    def baseline():
        for e in errors:
            base_step(e)

    return StepCost(best(ours, repeats) / steps * 1e6, best(baseline, repeats) / steps * 1e6)


@contextlib.contextmanager
def kernels(backend: str) -> Iterator[None]:
    """Controllers built inside run ``backend``'s step kernels (:data:`KERNELS_VARIABLE`,
    :func:`controllers.kernel.kernel_backend`); the variable is restored on leaving.

    Parameters
    ----------
    backend : {"c", "python"}
        The kernels: the C extension's or the generated Python ones.
    """
    before = os.environ.get(KERNELS_VARIABLE)
    os.environ[KERNELS_VARIABLE] = backend
    try:
        yield
    finally:
        if before is None:
            del os.environ[KERNELS_VARIABLE]
        else:
            os.environ[KERNELS_VARIABLE] = before


def value_range(values) -> list[float]:
    """``[min, max]`` of ``values`` as floats: a figure's spread over the repeats."""
    v = np.asarray(values, dtype=float)
    return [float(v.min()), float(v.max())]


def spread(values) -> dict:
    """``{"median", "min", "max"}`` of ``values`` as floats: a figure over the repeats."""
    v = np.asarray(values, dtype=float)
    return {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max())}


def source_root() -> str:
    """The directory this process imports ``gantry_sim`` from (a checkout or site-packages):
    put first on the commands' PYTHONPATH, so that they run the code being measured."""
    return str(Path(__file__).resolve().parents[2])  # .../gantry_sim/bench/common.py


def this_code_environment() -> dict[str, str]:
    """This process's environment with :func:`source_root` first on its PYTHONPATH: the
    environment of a command that runs the code being measured."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [source_root(), env.get("PYTHONPATH")]))
    return env
