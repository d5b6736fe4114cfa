"""The document of ``gantry-sim analyze``: ``analysis.json`` with its conventions, units and
figures, and one PNG per quantity (:func:`write_analysis`)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from controllers.analysis import SIGN_CONVENTIONS

from .report import GRID_POINTS, LOW_HZ, NOTCH_POINTS, NOTCH_SPAN, AxisAnalysis

__all__ = ["CONVENTIONS", "FIGURES", "analysis_document", "write_analysis"]

# The document's conventions: the loop's signs (controllers.analysis), the gantry's signals
# and their units, then the quantities this analysis adds.
CONVENTIONS = {
    **SIGN_CONVENTIONS,
    "signals": "y the axis's position (m), u the command to the drive (V), d_i a "
    "disturbance at the drive (V), n the position sensor's noise (m)",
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
    from ...output import analysis_figures as af
    from ...output.summary import write_json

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
