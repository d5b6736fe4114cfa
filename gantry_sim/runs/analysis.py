"""``gantry-sim analyze``: the frequency-domain analysis of each axis's loop as implemented.

Each axis's controller is built exactly as ``gantry-sim run`` builds it for the scenario
(:func:`gantry_sim.runs.gantry.plan_gantry` with the ``AXIS=KIND`` overrides, then the
scenario's settings for the axis), or as ``gantry-sim design`` builds it from a model file,
and analysed with :mod:`controllers.analysis` around two plants:

- the model it was designed from (``identified``, or the scenario's ``reference``), and
- for a gantry axis, the MJCF's own linearization of that axis as the loop sees it
  (:func:`gantry_sim.identification.linearize.axis_control_model`: ``mjd_transitionFD``
  over the physics steps of one control period, the drive held, the position read at the
  period's start), with the scenario's viscous friction.

Conventions (those of :mod:`controllers.analysis`): the controller acts on the measured
error e = y - r, u = C(z) e; the loop transfer function is L = -C G, so -1 is the critical
point and 1 + L the return difference. S = 1 / (1 + L) maps an output disturbance (or the
sensor noise) to e, and -r to e; T = 1 - S maps the sensor noise to the true position
(with a minus sign); PS = G S maps an input disturbance (V at the drive) to e; CS = C S maps
the sensor noise to the command.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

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

from ..config.builtin import DESIGN_DIR, SCENARIO_DIR, builtin_names
from ..config.model_file import ModelFileError, load_model_file
from ..config.scenario import LoopScenario, Scenario, ScenarioError, load_scenario
from ..config.schema import SchemaError, read_document
from ..design.kinds import DEFAULT_HARMONICS, MODEL_KINDS, build_model_controller
from ..rig.mjcf import AXES, drive_scene
from .gantry import design_controller, plan_gantry
from .overrides import parse_controller

__all__ = [
    "ANALYSIS_KEYS",
    "CONVENTIONS",
    "FIGURES",
    "LOADER_ERRORS",
    "AnalysisError",
    "AxisAnalysis",
    "analyse_loop_mjcf",
    "analyse_loop_report",
    "analyse_source",
    "frequency_grid",
    "source_kind",
]

# The keys of each loop's report that gantry-sim design prints too.
ANALYSIS_KEYS = ("margins", "harmonics", "noise_gain", "robust_stability")

LOW_HZ = 0.01  # the grid's lowest frequency; its highest is the Nyquist frequency
GRID_POINTS = 600  # logarithmically spaced, plus points around each harmonic
NOTCH_SPAN = 0.1  # relative: the grid is refined within +-10 % of each harmonic's frequency
NOTCH_POINTS = 41

CONVENTIONS = {
    "error": "e = y - r (measured position minus reference), the controller's input",
    "controller": "u = C(z) e",
    "loop": "L = -C G: negative-feedback form, -1 is the critical point; the closed loop "
    "from r to y is L / (1 + L)",
    "S": "1 / (1 + L): output disturbance or sensor noise to e (and -r to e)",
    "T": "1 - S = L / (1 + L): sensor noise to the true position, with a minus sign",
    "PS": "G S: input disturbance at the drive (V) to e (m)",
    "CS": "C S: sensor noise (m) to the command u (V)",
    "delta": "(G_mjcf - G_model) / G_model: the MJCF linearization's multiplicative error",
    "learning_factor": "|p|^N: the fraction of the harmonic's Fourier coefficient of the error "
    "left after one more cycle, p the closed-loop pole that dominates it from cycle 5 on "
    "when the loop is driven from rest by the task's reference (a model file: by the "
    "harmonic alone; learning_basis says which; controllers.analysis.harmonic_analysis)",
    "notch_width": "the smallest relative period error |dN/N| at which |S| at the harmonic "
    "(h f0 / (1 + dN/N)) rises to -20 dB; null: |S| stays below -20 dB to 50 % (or is above "
    "it at h f0)",
    "noise_share": "(1/pi) integral of |T|^2 over the band (h - 1/2) w0 .. (h + 1/2) w0, over "
    "the noise gain squared: the share of the noise power at the true position that noise "
    "around the harmonic brings",
}

# Each figure: its file, what it shows and from where.
FIGURES = {
    "L": ("loop_L.png", "|L| and arg L of L = -C G"),
    "S": ("sensitivity_S.png", "|S|, S = 1 / (1 + L)"),
    "T": ("complementary_T.png", "|T|, T = 1 - S"),
    "PS": ("process_sensitivity_PS.png", "|G S|, input disturbance (V) to error (m)"),
    "CS": ("control_sensitivity_CS.png", "|C S|, sensor noise (m) to command (V)"),
    "margins": ("margins.png", "Nyquist plot of L near -1 with the modulus-margin circle"),
    "harmonics": (
        "harmonics.png",
        "per harmonic: notch width (relative period error to -20 dB) and learning factor",
    ),
    "noise": ("noise.png", "|T|^2 (noise to true position, power) with each harmonic's band"),
    "robust_stability": (
        "robust_stability.png",
        "|Delta| of the MJCF linearization against the model, and 1/|T|",
    ),
}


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
    if cycle_period is not None:
        _checked_period(cycle_period, _cycle(controller, samples_per_cycle, None)[1])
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


# --- Sources: a gantry scenario, a transfer-function scenario, a model file -----------------


def source_kind(source: str) -> str:
    """``"scenario"`` or ``"model"``: a built-in name says which (a scenario first); a file
    with a [scenario] table is a scenario, any other a model file."""
    if source in builtin_names(SCENARIO_DIR):
        return "scenario"
    if source in builtin_names(DESIGN_DIR):
        return "model"
    path = Path(source)
    if not path.suffix and not path.exists():
        raise AnalysisError(
            f"{source}: no such file, built-in scenario or built-in model; built-in scenarios: "
            f"{', '.join(builtin_names(SCENARIO_DIR))}; built-in models: "
            f"{', '.join(builtin_names(DESIGN_DIR))}"
        )
    try:  # the readers' own checks: a regular file of at most 1 MB, UTF-8 TOML
        doc = read_document(path, "scenario or model")
    except SchemaError:
        return "scenario"  # its loader gives the error, naming the file
    return "scenario" if isinstance(doc.get("scenario"), dict) else "model"


def analyse_source(
    source: str,
    *,
    axis: str = "all",
    controllers: Sequence[str] = (),
    period: float | None = None,
) -> tuple[dict, list[AxisAnalysis]]:
    """The analysis of a scenario's axes (or a model file's loop): the document's head
    (source, kind, conventions) and one :class:`AxisAnalysis` per loop analysed.

    Raises :class:`AnalysisError` (or the loaders' ScenarioError, ModelFileError,
    ValueError) naming the bad value and the rule."""
    kind = source_kind(source)
    if kind == "scenario":
        scenario = load_scenario(source)
        if isinstance(scenario, LoopScenario):
            return _loop_scenario(scenario, source, axis, controllers, period)
        return _gantry(scenario, source, axis, controllers, period)
    model = load_model_file(source)
    name = "plant"
    if axis not in ("all", name):
        raise AnalysisError(
            f"--axis {axis}: a model file has one loop, {name!r}; --axis x, y, z apply to "
            "gantry scenarios"
        )
    chosen = "nmss"
    for item in controllers:
        _, chosen = parse_controller(item, (name,), MODEL_KINDS)
    controller = build_model_controller(
        chosen, model.plant, model.internal_model, weights=model.weights, allow_unstable=True
    )
    result = analyse_loop_report(name, controller, model.plant, cycle_period=period)
    result.report["kind"] = chosen
    head = {"source": str(model.path), "source_kind": "model file"}
    return head, [result]


def _loop_scenario(scenario: LoopScenario, source, axis, controllers, period):
    if axis not in ("all", scenario.axis):
        raise AnalysisError(
            f"--axis {axis}: scenario {scenario.name} has one loop, {scenario.axis!r}"
        )
    from .transfer_function import loop_controller, loop_kind

    kind = loop_kind(scenario, controllers)
    controller = loop_controller(scenario, kind, allow_unstable=True)
    reference = np.atleast_1d(np.asarray(scenario.reference, dtype=float))
    excitation = reference if reference.size > 1 else None
    result = analyse_loop_report(
        scenario.axis,
        controller,
        scenario.plant,
        samples_per_cycle=scenario.cycle_samples,
        excitation=excitation,
        cycle_period=period,
    )
    result.report["kind"] = kind
    head = {"source": scenario.name, "source_kind": "transfer-function scenario"}
    return head, [result]


def _identified_band(axis: str) -> dict | None:
    """The shipped identified model's error band (None in a model file without one)."""
    from ..identification.store import load_identified

    return load_identified(axis)[1].get("provenance", {}).get("error_band")


def _gantry(scenario: Scenario, source, axis, controllers, period):
    from ..design.kinds import design_model
    from ..identification.linearize import axis_control_model
    from ..rig.physics import GantryPhysics

    if axis not in ("all", *AXES):
        raise AnalysisError(f"--axis {axis!r} must be one of {', '.join(AXES)} or all")
    plan = plan_gantry(scenario, controllers=controllers)
    task = scenario.task
    axes = AXES if axis == "all" else (axis,)
    physics = GantryPhysics(drive_scene(scenario.drive))
    for a in AXES:
        physics.set_axis_rig(a, scenario.rig[a])
    references = task.references()
    out = []
    for a in axes:
        kind = plan.kinds[a]
        t0 = time.perf_counter()
        controller = design_controller(plan, a, kind)
        model = scenario.models.get(a, "identified")
        plant = design_model(a, model)
        mjcf = axis_control_model(a, task.control_dt, physics)
        result = analyse_loop_report(
            a,
            controller,
            plant,
            mjcf=mjcf,
            samples_per_cycle=task.samples_per_cycle,
            excitation=references[a],
            cycle_period=period,
            error_band=_identified_band(a) if model == "identified" else None,
        )
        result.report = {
            "kind": kind,
            "design_model": model,
            **result.report,
            "seconds": time.perf_counter() - t0,
        }
        out.append(result)
    head = {
        "source": scenario.name,
        "source_kind": "gantry scenario",
        "samples_per_cycle": task.samples_per_cycle,
        "control_dt_s": task.control_dt,
        "switches_not_analysed": [
            {"axis": s[0], "at_s": s[1], "kind": s[2]} for s in plan.switches
        ],
    }
    return head, out


LOADER_ERRORS = (AnalysisError, ScenarioError, ModelFileError)


def analysis_document(head: dict, results: Sequence[AxisAnalysis], *, figures: dict) -> dict:
    """The JSON document of an analysis: the head, ``axes`` (each loop's report by name),
    the conventions, each figure's file, quantity, source and convention, and the units."""
    sources = ["model", "mjcf"] if any("mjcf" in r.shapes for r in results) else ["model"]
    return {
        **head,
        "axes": {r.axis: r.report for r in results},
        "grid": {
            "low_hz": LOW_HZ,
            "high_hz": "the Nyquist frequency, 1 / (2 dt)",
            "points": f"{GRID_POINTS} logarithmic, plus {NOTCH_POINTS} within +-"
            f"{NOTCH_SPAN:.0%} of each harmonic",
        },
        "conventions": CONVENTIONS,
        "figures": {
            name: {
                "file": figures.get(name),
                "quantity": FIGURES[name][1],
                "source": (
                    "controllers.analysis on the loop as implemented (the controller's own "
                    "compiled state space) around the "
                    + " and the ".join(
                        {"model": "design model", "mjcf": "MJCF linearization"}[s] for s in sources
                    )
                ),
                "convention": "e = y - r, L = -C G (critical point -1)",
            }
            for name in FIGURES
        },
        "units": {
            "frequency": "Hz",
            "margins": {
                "gain_margin_db": "dB",
                "phase_margin_deg": "deg",
                "delay_margin_s": "s",
                "sensitivity_peak_db": "dB",
                "modulus_margin": "1 (min |1 + L|)",
            },
            "notch_db": "dB",
            "notch_width": "1 (relative period error)",
            "learning_factor": "1 (per cycle)",
            "noise_gain": "m per m (RMS true position per RMS sensor noise)",
            "robust_stability": "1",
            "analysis_s": "s",
        },
    }


def write_analysis(
    head: dict, results: Sequence[AxisAnalysis], out: Path, *, figures: bool = True
) -> tuple[Path, dict]:
    """Write ``out/analysis.json`` and, with matplotlib and ``figures``, one PNG per quantity
    of :data:`FIGURES`; returns the document's path and the figures written by name."""
    from ..output import analysis_figures as af
    from ..output.summary import write_json

    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, str] = {}
    if figures and af.available():
        units = {"PS": "m/V", "CS": "V/m"}
        for name in ("L", "S", "T", "PS", "CS"):
            af.response_figure(results, name, out / FIGURES[name][0], units.get(name, ""))
        af.margins_figure(results, out / FIGURES["margins"][0])
        af.harmonics_figure(results, out / FIGURES["harmonics"][0])
        af.noise_figure(results, out / FIGURES["noise"][0])
        af.robust_stability_figure(results, out / FIGURES["robust_stability"][0])
        written = {name: FIGURES[name][0] for name in FIGURES}
    doc = analysis_document(head, results, figures=written)
    return write_json(doc, out / "analysis.json"), written
