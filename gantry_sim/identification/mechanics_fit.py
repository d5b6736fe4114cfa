"""Fit the physical figures of the gantry's MJCF axes to the rig's published axis models.

Two fits of the lumped axes of :mod:`.axis_mechanics` to the models of
:data:`gantry_sim.rig.axis_models.AXIS_MODELS` (the rig's X model, the student project's Y and
Z: models/README.md), each over 0.3-100 Hz, weighted to 0.5-40 Hz, from random starts, the
best kept:

- :func:`fit`: the ideal-damper drives of ``models/gantry.xml``, the servo gain bounded to
  kv / mass <= 3e4 1/s, no body lighter than 50 g;
- :func:`fit_servo`: the servo drives of ``models/gantry-servo.xml`` (their figures in
  ``models/servo-figures.json``), with the bounds of a physical axis: kv / (moving mass) <=
  2 pi 300 Hz, the loop's time constant over the carriage at least two physics steps, its PI
  at least critically damped, each free mass within its axis's bounds, no structural damper
  stiffer than the loop's kv, each flexible mode at most 200 Hz and damped at a ratio of at
  least 0.02, Z's carriage carrying its rotor's reflected inertia.

:func:`refine_figures` then adjusts figures of the compiled MJCF so that the axis as
simulated (linearized at the scene's physics step) matches its model from 0.5 to 100 Hz;
nothing is written. ``scripts/fit_axis_mechanics.py`` is the command line (its ``--refine``
modes name the figures of the compiled model that :func:`refine_figures` adjusts).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.optimize import least_squares

from ..rig.axis_models import AXIS_MODELS
from .axis_mechanics import (
    SERVO_ARMATURE,
    SERVO_BANDWIDTH_HZ,
    SERVO_LOOP_TAU_S,
    SERVO_MASS_BOUNDS,
    SERVO_MODE_MAX_HZ,
    SERVO_MODE_MIN_ZETA,
    SERVO_STIFFNESS_MIN,
    TOPOLOGY,
    Axis,
    ServoAxis,
)

__all__ = [
    "FIT_BAND_HZ",
    "FIT_FREQUENCIES_HZ",
    "Figure",
    "FitResult",
    "fit",
    "fit_servo",
    "refine_figures",
]

FIT_FREQUENCIES_HZ = np.geomspace(0.3, 100, 150)  # the continuous fits' grid, Hz
FIT_BAND_HZ = (0.5, 40.0)  # the band the fits weigh fully and report their accuracy over, Hz


@dataclass(frozen=True)
class FitResult:
    """A continuous fit of one axis: the axis ``name``, its model ``axis`` and parameter
    vector ``theta`` (:mod:`.axis_mechanics`), and the largest gaps to the published model
    over :data:`FIT_BAND_HZ`, ``db`` in magnitude (dB) and ``deg`` in phase (degrees)."""

    name: str
    axis: Axis
    theta: np.ndarray
    db: float
    deg: float

    def report(self) -> str:
        """The fit's accuracy and figures as text, one line each."""
        axis, spec = self.axis, self.axis.topology
        p = axis.unpack(self.theta)
        lo, hi = FIT_BAND_HZ
        band = f"{lo:g}-{hi:g} Hz: {self.db:.3f} dB, {self.deg:.3f} deg"
        if isinstance(axis, ServoAxis):
            moving = p.masses.sum() + axis.armature
            lines = [
                f"axis {self.name} (servo): fit over {band}",
                f"  velocity constant {axis.kvc:.5g} (m/s)/V; kv = {p.kv:.6g} N s/m (kv / moving"
                f" mass {p.kv / moving:.4g} 1/s), ki = {p.ki:.6g} N/m (PI corner ki / kv "
                f"{p.ki / p.kv:.4g} 1/s), drive lag {spec.lag * 1e3:.3f} ms, armature "
                f"{axis.armature:.4g} kg",
            ]
        else:
            lines = [
                f"axis {self.name}: fit over {band}",
                f"  servo: kv = {p.kv:.6g} N s/m, kf = {p.kf:.6g} N/V (velocity constant "
                f"{p.kf / p.kv:.5g} (m/s)/V), drive lag {spec.lag * 1e3:.3f} ms",
            ]
        for i, body in enumerate(spec.bodies):
            on = f" (on {spec.bodies[body.parent].name})" if body.parent is not None else ""
            lines.append(
                f"  {body.name}: mass {p.masses[i]:.6g} kg, stiffness {p.stiffness[i]:.6g} N/m, "
                f"damping {p.damping[i]:.6g} N s/m{on}"
            )
        if not isinstance(axis, ServoAxis):
            lines.append(
                f"  measured position: joint coefficients {np.round(p.measured, 6).tolist()}"
            )
        lines.append(f"  drive tendon: joint coefficients {np.round(p.drive, 6).tolist()}")
        return "\n".join(lines)


def _gaps(q: np.ndarray) -> tuple[float, float]:
    """The largest magnitude (dB) and phase (degrees) of the ratios ``q``."""
    return (
        float(np.max(np.abs(20 * np.log10(np.abs(q))))),
        float(np.max(np.abs(np.angle(q, deg=True)))),
    )


def _best_of(axis: Axis, starts, residual, bounds, w, G, band) -> tuple[np.ndarray, float, float]:
    """The least-squares fit from each start in ``starts`` (log parameters) within
    ``bounds`` (lower, upper), and the one whose worst gap over ``band``, max(dB, deg / 5), is
    the smallest: (theta, dB, deg)."""
    lower, upper = bounds
    best = None
    for start in starts:
        theta = np.clip(np.log(start), lower + 1e-6, upper - 1e-6)
        with np.errstate(all="ignore"):
            try:
                sol = least_squares(
                    residual, theta, method="trf", max_nfev=3000, bounds=(lower, upper)
                )
            except (ValueError, np.linalg.LinAlgError):
                continue
            db, ph = _gaps(axis.response(sol.x, w)[band] / G[band])
        if np.isfinite(db) and (best is None or max(db, ph / 5) < best[0]):
            best = (max(db, ph / 5), sol.x, db, ph)
    if best is None:
        raise RuntimeError("no start of the fit converged")
    _, theta, db, ph = best
    return theta, db, ph


def _grid():
    """The fits' angular frequencies (rad/s), the band's mask and the weights."""
    f = FIT_FREQUENCIES_HZ
    band = (f >= FIT_BAND_HZ[0]) & (f <= FIT_BAND_HZ[1])
    return 2 * np.pi * f, band, np.where(band, 1.0, 0.2)


def fit(name: str, seed: int = 0, trials: int = 40) -> FitResult:
    """Fit axis ``name``'s ideal-damper figures (``models/gantry.xml``) to its model.

    Parameters
    ----------
    name : str
        The axis, ``"x"``, ``"y"`` or ``"z"``.
    seed : int
        The seed of the random starts.
    trials : int
        The number of random starts.

    Raises
    ------
    KeyError
        If ``name`` is not an axis.
    RuntimeError
        If no start converged.
    """
    spec = TOPOLOGY[name]
    axis = Axis(spec)
    w, band, weight = _grid()
    G = AXIS_MODELS[name].response(FIT_FREQUENCIES_HZ)

    def residual(theta):
        q = axis.response(theta, w) / G
        return np.concatenate(
            [weight * 20 * np.log10(np.abs(q)), weight * np.angle(q, deg=True) / 5]
        )

    rng = np.random.default_rng(seed)
    vc = abs(G[0] * 1j * w[0])
    total = sum(b.mass or 5.0 for b in spec.bodies)
    # The servo's velocity gain is bounded to what a drive can give: kv/mass <= 3e4 1/s.
    lower = np.full(axis.size, -np.inf)
    upper = np.full(axis.size, np.inf)
    upper[0] = np.log(3e4 * total)
    upper[1] = upper[0]
    free = [axis.mass_index(k) for k in range(len(axis.free_mass))]
    lower[free] = np.log(0.05)  # no body lighter than 50 g

    def starts():
        for _ in range(trials):
            kv = total * rng.uniform(500, 20000)
            theta = [kv, kv * vc]
            theta += [total * rng.uniform(0.05, 1.0) for _ in axis.free_mass]
            for _ in range(1, len(spec.bodies)):
                om = rng.uniform(50, 1000)
                ks = total * om**2 * rng.uniform(0.1, 1.0)
                theta += [ks, ks / rng.uniform(50, 2000)]
            if axis.drive_tendon:
                theta.append(np.exp(rng.uniform(-2.0, 2.0)))
            yield theta

    theta, db, ph = _best_of(axis, starts(), residual, (lower, upper), w, G, band)
    return FitResult(name, axis, theta, db, ph)


def fit_servo(name: str, seed: int = 0, trials: int = 30) -> FitResult:
    """Fit axis ``name``'s servo-drive figures (``models/servo-figures.json``) to its model,
    within the bounds of a physical axis (the module's docstring). The velocity constant Kvc
    is |s G(s)| at the grid's lowest frequency, 0.3 Hz (0.03 % above the DC value on X).
    The parameters and the errors are :func:`fit`'s.
    """
    spec = TOPOLOGY[name]
    w, band, weight = _grid()
    G = AXIS_MODELS[name].response(FIT_FREQUENCIES_HZ)
    kvc = abs(G[0] * 1j * w[0])
    axis = ServoAxis(spec, kvc, SERVO_ARMATURE[name])
    total = sum(b.mass or 5.0 for b in spec.bodies) + SERVO_ARMATURE[name]
    nbodies = len(spec.bodies)

    def residual(theta):
        q = axis.response(theta, w) / G
        p = axis.unpack(theta)
        d = p.damping
        # no structural damper stiffer than the loop's kv (a penalty)
        over = np.maximum(0, np.log(np.maximum(d[1:], 1e-12)) - theta[0]) * 10
        mc = p.masses[0] + axis.armature
        bounds = [max(0.0, np.log(p.ki) - np.log(p.kv * p.kv / (4 * mc))) * 10]  # PI: zeta >= 1
        for j in range(1, nbodies):
            mode = 0.5 * np.log(p.stiffness[j] / p.masses[j])
            bounds.append(max(0.0, mode - np.log(2 * np.pi * SERVO_MODE_MAX_HZ)) * 10)
            zeta = np.log(d[j]) - np.log(2 * np.sqrt(p.stiffness[j] * p.masses[j]))
            bounds.append(max(0.0, np.log(SERVO_MODE_MIN_ZETA) - zeta) * 10)
        over = np.concatenate([over, bounds])
        return np.concatenate(
            [weight * 20 * np.log10(np.abs(q)), weight * np.angle(q, deg=True) / 5, over]
        )

    rng = np.random.default_rng(seed)
    lo_m, hi_m = SERVO_MASS_BOUNDS[name]
    lower = np.full(axis.size, -np.inf)
    upper = np.full(axis.size, np.inf)
    carriage = spec.bodies[0].mass + SERVO_ARMATURE[name]
    upper[0] = min(
        np.log(2 * np.pi * SERVO_BANDWIDTH_HZ * total), np.log(carriage / SERVO_LOOP_TAU_S)
    )
    free = [axis.mass_index(k) for k in range(len(axis.free_mass))]
    lower[free] = np.log(lo_m)
    upper[free] = np.log(hi_m)
    for j in range(1, nbodies):
        upper[axis.stiffness_index(j)] = np.log(1e9)
        lower[axis.stiffness_index(j)] = np.log(SERVO_STIFFNESS_MIN[name])

    def starts():
        for _ in range(trials):
            om = rng.uniform(30, 300)
            kv = total * om * rng.uniform(0.5, 2)
            theta = [kv, kv * om * rng.uniform(0.2, 2)]
            theta += [rng.uniform(lo_m, hi_m) for _ in axis.free_mass]
            for _ in range(1, nbodies):
                o = rng.uniform(50, 1000)
                ks = total * o**2 * rng.uniform(0.05, 1.0)
                theta += [ks, ks / rng.uniform(50, 2000)]
            if axis.drive_tendon:
                theta.append(np.exp(rng.uniform(-2, 2)))
            yield theta

    theta, _, _ = _best_of(axis, starts(), residual, (lower, upper), w, G, band)
    # The penalty keeps each structural damper within the loop's kv only softly: at most kv.
    theta = theta.copy()
    for j in range(1, nbodies):
        i = axis.stiffness_index(j) + 1
        theta[i] = min(theta[i], theta[0])
    db, ph = _gaps(axis.response(theta, w)[band] / G[band])
    return FitResult(name, axis, theta, db, ph)


# --- The MJCF axis as simulated -----------------------------------------------------------------


class Figure(NamedTuple):
    """A figure of a compiled model that :func:`refine_figures` adjusts: its label, a function
    returning its value and one setting it."""

    label: str
    get: Callable[[], float]
    set: Callable[[float], None]


def refine_figures(name: str, ph, params: list[Figure], label: str = "", **solver) -> str:
    """Scale the figures ``params`` of the compiled model of ``ph`` by exp(theta), theta found
    by least squares (:func:`scipy.optimize.least_squares`, ``solver`` its further options:
    ``max_nfev``, ``bounds`` on theta), so that axis ``name`` as linearized at the physics
    step (:func:`.linearize.axis_frequency_response`) matches its model from 0.5 to 100 Hz,
    weighted to 0.5-40 Hz; the model keeps the figures found.

    Parameters
    ----------
    name : str
        The axis, ``"x"``, ``"y"`` or ``"z"``.
    ph : gantry_sim.rig.physics.GantryPhysics
        The physics whose model the setters change.
    params : list of Figure
        The figures adjusted.
    label : str
        What the report's first line names after the axis (`` (servo)``).

    Returns
    -------
    str
        The accuracy over 0.5-40 Hz and each figure found, one line each.
    """
    from .linearize import axis_frequency_response

    x0 = np.array([p.get() for p in params])
    f = np.geomspace(0.5, 100.0, 70)
    G = AXIS_MODELS[name].response(f)
    weight = np.where(f <= 40, 1.0, 0.4)

    def residual(theta):
        for p, v in zip(params, x0 * np.exp(theta), strict=True):
            p.set(v)
        q = axis_frequency_response(name, f, ph) / G
        return np.concatenate(
            (weight * 20 * np.log10(np.abs(q)), weight * np.angle(q, deg=True) / 5)
        )

    sol = least_squares(residual, np.zeros(len(params)), method="trf", diff_step=1e-3, **solver)
    residual(sol.x)
    band = f <= 40
    db, deg = _gaps(axis_frequency_response(name, f, ph)[band] / G[band])
    lines = [
        f"axis {name}{label} as simulated at {ph.timestep * 1e3:g} ms, 0.5-40 Hz: "
        f"{db:.3f} dB, {deg:.3f} deg"
    ]
    lines += [f"  {p.label}: {p.get():.6g}" for p in params]
    return "\n".join(lines)
