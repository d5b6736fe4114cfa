"""One loop's analysis: the report of ``gantry-sim analyze`` for a controller around its
design model and, for a gantry axis, the MJCF's linearization, on a frequency grid refined
around each harmonic (:func:`analyse_loop_report`, :func:`frequency_grid`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from controllers.analysis import (
    analyse_loop,
    band_powers,
    harmonic_analysis,
    loop_shapes,
    modulus_margin,
    noise_gain,
    robust_stability,
    stability_margins,
)
from controllers.threads import single_threaded

from ...design.kinds import DEFAULT_HARMONICS

__all__ = [
    "ANALYSIS_KEYS",
    "GRID_POINTS",
    "LOW_HZ",
    "NOTCH_POINTS",
    "NOTCH_SPAN",
    "AnalysisError",
    "AxisAnalysis",
    "analyse_loop_mjcf",
    "analyse_loop_report",
    "frequency_grid",
]

# The keys of each loop's report that gantry-sim design prints too.
ANALYSIS_KEYS = ("margins", "harmonics", "noise_gain", "robust_stability")

LOW_HZ = 0.01  # the grid's lowest frequency; its highest is the Nyquist frequency
GRID_POINTS = 600  # logarithmically spaced, plus points around each harmonic
NOTCH_SPAN = 0.1  # relative: the grid is refined within +-10 % of each harmonic's frequency
NOTCH_POINTS = 41


class AnalysisError(ValueError):
    """Bad input to the analysis (source, axis, controller); the message names the value
    and the rule."""


def frequency_grid(dt: float, harmonic_hz: Sequence[float] = ()) -> np.ndarray:
    """:data:`GRID_POINTS` frequencies from :data:`LOW_HZ` (or a thousandth of the Nyquist
    frequency, for a model sampled slower than every 50 s) to the Nyquist frequency 1/(2 dt),
    logarithmic, with :data:`NOTCH_POINTS` more within +-:data:`NOTCH_SPAN` of each
    harmonic's frequency (the harmonic itself included); sorted, Hz."""
    nyquist = 0.5 / dt
    low = min(LOW_HZ, 1e-3 * nyquist)
    grid = [np.geomspace(low, nyquist, GRID_POINTS)]
    for f in harmonic_hz:
        grid.append(
            np.linspace(f * (1 - NOTCH_SPAN), min(f * (1 + NOTCH_SPAN), nyquist), NOTCH_POINTS)
        )
        grid.append(np.array([f]))
    f = np.unique(np.concatenate(grid))
    return f[(f >= low) & (f <= nyquist)]


@dataclass
class AxisAnalysis:
    """One loop's analysis: ``report`` (JSON-safe) and the arrays its figures plot."""

    axis: str
    report: dict
    freq_hz: np.ndarray
    shapes: dict  # "model" / "mjcf" -> controllers.analysis.LoopShapes
    harmonic_hz: list[float] = field(default_factory=list)
    bands: list[tuple[float, float]] = field(default_factory=list)  # Hz


def _cycle(controller, samples_per_cycle: int | None, cycle_period: float | None):
    """(period in samples, harmonics, the internal model's period or None): the cycle the
    harmonics are analysed at and the controller's harmonics. The cycle is ``cycle_period``
    when given (a controller that follows the period, ``set_period``, is set to it first),
    else the controller's own: its internal model's (the period a variable-period NMSS
    follows now), a plug-in RC's period; else the task's. The harmonics are the internal
    model's, else the first DEFAULT_HARMONICS (no notch)."""
    if hasattr(controller, "set_period"):  # controllers.VariablePeriodNMSS
        if cycle_period is not None:
            controller.set_period(cycle_period)
        own = float(controller.grid_period(controller.grid_index))
        return (cycle_period or own), list(controller.harmonics), own
    design = getattr(controller, "design", None)
    model = getattr(design, "internal_model", None)
    if model is not None and model.period is not None and model.harmonics:
        return float(cycle_period or model.period), list(model.harmonics), float(model.period)
    own = getattr(controller, "period", None)
    period = cycle_period or own or samples_per_cycle
    if period is None:
        return None, [], None
    h = [k for k in range(1, DEFAULT_HARMONICS + 1) if 2 * k < period]
    return float(period), h, (None if own is None else float(own))


def _own_harmonics(controller) -> list[int]:
    """The harmonics a controller embeds (a variable-period NMSS's, an internal model's), or
    the first harmonic alone for one without (a PID, whose analysed harmonics are those a
    cycle of the given period holds)."""
    if hasattr(controller, "set_period"):
        return list(controller.harmonics)
    model = getattr(getattr(controller, "design", None), "internal_model", None)
    if model is not None and model.harmonics:
        return list(model.harmonics)
    return [1]


def _checked_period(value, harmonics) -> float:
    """``value`` as the cycle's period in samples, or AnalysisError naming it and the rule."""
    lowest = 2 * max(harmonics, default=1)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise AnalysisError(f"--period {value!r} must be a finite number of samples")
    if not value > lowest:
        raise AnalysisError(
            f"--period {value:g} must exceed twice the highest harmonic ({lowest} samples)"
        )
    return float(value)


@single_threaded(scipy=False)
def analyse_loop_report(
    axis: str,
    controller,
    plant,
    *,
    mjcf=None,
    samples_per_cycle: int | None = None,
    excitation: np.ndarray | None = None,
    cycle_period: float | None = None,
    error_band: dict | None = None,
) -> AxisAnalysis:
    """The analysis of ``controller`` around its design model ``plant`` (a DiscretePlant)
    and, if given, around ``mjcf`` (a state space (A, B, C) at the control period).

    ``error_band`` is an identified model's (its model file's ``provenance.error_band``: at
    each test frequency a bound on |G_true / G_model - 1|): the small-gain test against it,
    min 1 / (bound |T|), is reported as ``robust_stability.error_band_margin``.

    ``excitation`` is one cycle of the reference (for the learning factor's dominant pole,
    :func:`controllers.analysis.harmonic_analysis`); ``samples_per_cycle`` the task's cycle,
    for a controller without an internal model of its own; ``cycle_period`` (samples) the
    cycle the harmonics are analysed at instead of the controller's own (a belt at another
    speed), which a variable-period NMSS is set to follow."""
    if not hasattr(controller, "state_space"):
        raise AnalysisError(
            f"axis {axis}: the controller ({type(controller).__name__}) has no linear model "
            "(state_space()) to analyse"
        )
    dt = float(controller.dt)
    if cycle_period is not None:  # the bound: the controller's own harmonics, else the first
        _checked_period(cycle_period, _own_harmonics(controller))
    period, harmonics, own_period = _cycle(controller, samples_per_cycle, cycle_period)
    f0 = None if period is None else 1.0 / (period * dt)
    harmonic_hz = [h * f0 for h in harmonics] if f0 else []
    freq = frequency_grid(dt, harmonic_hz)
    shapes = {"model": loop_shapes(plant, controller, freq)}
    if mjcf is not None:
        shapes["mjcf"] = loop_shapes(mjcf, controller, freq)
    loop = analyse_loop(plant, controller)
    margins = stability_margins(plant, controller).as_dict()
    # min |1 + L| = 1 / max |S|: the sensitivity peak refined between grid points
    # (stability_margins), else the grid's.
    if margins["sensitivity_peak_db"] is not None:
        mm = 10 ** (-margins["sensitivity_peak_db"] / 20)
        mm_hz = margins["sensitivity_peak_hz"]
    else:
        mm, mm_hz = modulus_margin(shapes["model"])
    margins.update(modulus_margin=mm, modulus_margin_hz=mm_hz)
    report: dict = {
        "axis": axis,
        "controller": type(controller).__name__,
        "period_samples": period,
        "internal_model_period_samples": own_period,
        "cycle_hz": f0,
        "stable": loop.stable,
        "spectral_radius": loop.spectral_radius,
        "margins": margins,
    }
    if excitation is not None and (period is None or abs(period - len(excitation)) > 1e-9):
        excitation = None  # a reference of another period: the notch's own pole
    try:
        gain = noise_gain(plant, controller)
    except ValueError:  # an unstable loop has no finite noise gain
        gain = None
    items = []
    bands = []
    if period is not None and harmonics:
        w0 = 2 * math.pi / period
        # Each harmonic's band, rad/sample: h w0 +- w0 / 2, cut at the Nyquist frequency.
        omega_bands = [((h - 0.5) * w0, min((h + 0.5) * w0, math.pi)) for h in harmonics]
        powers = band_powers(plant, controller, omega_bands, points=257) if gain else None
        analysed = harmonic_analysis(plant, controller, period, harmonics, excitation=excitation)
        for i, ha in enumerate(analysed):
            entry = ha.as_dict()
            lo, hi = omega_bands[i]
            bands.append((lo / (2 * math.pi * dt), hi / (2 * math.pi * dt)))
            entry["noise_band_hz"] = list(bands[-1])
            entry["noise_share"] = powers[i] / gain**2 if gain else None
            entry["learning_basis"] = {
                "excitation": "the dominant pole under the task's reference",
                "harmonic": "the dominant pole under a reference of the harmonic alone",
                "own pole": "the notch's own pole (the period is not a whole number of samples)",
            }[entry.pop("basis")]
            items.append(entry)
    report["harmonics"] = items
    report["noise_gain"] = {
        "rms_gain": gain,
        "definition": "H2 norm of T (discrete Lyapunov equation): RMS true-position motion "
        "per RMS of white sensor noise",
    }
    if "mjcf" in shapes:
        m = shapes["mjcf"]
        mm_j, mm_j_hz = modulus_margin(m)
        loop_j = analyse_loop_mjcf(mjcf, controller)
        try:
            gain_j = noise_gain(mjcf, controller)
        except ValueError:
            gain_j = None
        report["noise_gain"]["rms_gain_mjcf"] = gain_j
        report["margins_mjcf"] = {
            "modulus_margin": mm_j,
            "modulus_margin_hz": mm_j_hz,
            "spectral_radius": loop_j,
            "stable": loop_j < 1.0,
        }
        for entry in items:
            f = entry["frequency_hz"]
            i = int(np.argmin(np.abs(freq - f)))
            s = abs(m.S[i])
            entry["notch_db_mjcf"] = (
                None if entry["notch_exact"] else 20 * math.log10(max(s, 1e-300))
            )
        rs = robust_stability(shapes["model"], m.G)
        report["robust_stability"] = {
            **rs.as_dict(),
            "definition": "margin: min over the grid of 1 / |Delta T|, Delta = (G_mjcf - "
            "G_model) / G_model; uniform_tolerance: 1 / max |T|",
        }
    else:
        t = np.abs(shapes["model"].T)
        i = int(np.argmax(t))
        report["robust_stability"] = {
            "margin": None,
            "margin_hz": None,
            "max_relative_error": None,
            "max_relative_error_hz": None,
            "uniform_tolerance": float(1.0 / t[i]),
            "peak_t_hz": float(freq[i]),
            "definition": "no second model of the plant: only uniform_tolerance, 1 / max |T|",
        }
    if error_band is not None:
        report["robust_stability"].update(_band_margin(plant, controller, error_band))
    return AxisAnalysis(axis, report, freq, shapes, harmonic_hz, bands)


def _band_margin(plant, controller, band: dict) -> dict:
    """The small-gain test of the loop against an identified model's error band: the
    multiplicative error Delta bounded by ``band["relative"]`` at ``band["freq_hz"]``, the
    loop is stable for every plant within it where |Delta T| < 1 (at those frequencies)."""
    f = np.asarray(band["freq_hz"], dtype=float)
    bound = np.asarray(band["relative"], dtype=float)
    nyquist = 0.5 / float(controller.dt)
    keep = (f > 0) & (f < nyquist)
    t = np.abs(loop_shapes(plant, controller, f[keep]).T)
    product = bound[keep] * t
    i = int(np.argmax(product))
    return {
        "error_band_margin": float(1.0 / product[i]) if product[i] > 0 else None,
        "error_band_margin_hz": float(f[keep][i]) if product[i] > 0 else None,
        "error_band_definition": "min over the identification's test frequencies of "
        "1 / (bound |T|), bound the model file's error band on |G_true / G_model - 1| "
        "(null: a band of 0, no bound)",
    }


def analyse_loop_mjcf(mjcf, controller) -> float:
    """The spectral radius of the controller's loop around the MJCF's linearization."""
    from controllers.analysis import closed_loop

    return float(np.max(np.abs(np.linalg.eigvals(closed_loop(mjcf, controller).A))))
