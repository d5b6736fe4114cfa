"""``gantry-sim design MODEL``: design a controller from a model file and print its gains, the
poles of each design and of the loop as implemented, and the loop's classical margins
(:func:`controllers.stability_margins`; null where a margin is infinite), as JSON, with the
keys ``gantry-sim analyze`` gives the loop of a model file (``margins`` with the modulus
margin, ``harmonics``, ``noise_gain``, ``robust_stability``: :mod:`gantry_sim.runs.analysis`)."""

from __future__ import annotations

import argparse
import json
import sys

from .common import EXIT_FAULT, fail

__all__ = ["main"]


def main(args: argparse.Namespace) -> int:
    from controllers import ControllersError, stability_margins

    from ..config.model_file import ModelFileError, load_model_file
    from ..design.kinds import build_model_controller
    from ..output.summary import pole_pairs
    from ..runs.analysis import ANALYSIS_KEYS, analyse_loop_report

    kind = (
        "nmss-paper" if args.controller == "nmss" and args.variant == "paper" else args.controller
    )
    try:
        model = load_model_file(args.model)
        controller = build_model_controller(
            kind, model.plant, model.internal_model, weights=model.weights, allow_unstable=True
        )
    except (ModelFileError, ControllersError) as exc:
        return fail("design", str(exc))
    design, analysis = controller.design, controller.analysis
    out = {
        "controller": args.controller,
        "variant": args.variant if args.controller == "nmss" else None,
        "state_feedback_gain": design.state_feedback_gain.ravel().tolist(),
        "observer_gain": design.observer_gain.ravel().tolist(),
        "state_feedback_poles": pole_pairs(design.state_feedback_poles),
        "observer_poles": pole_pairs(design.observer_poles),
        "closed_loop_poles": pole_pairs(analysis.poles),
        "spectral_radius": analysis.spectral_radius,
        "stable": analysis.stable,
    }
    if args.controller == "nmss":
        out["implemented_observer_gain"] = design.implemented_gain.ravel().tolist()
    out.update(stability_margins(model.plant, controller).as_dict())
    # The keys of gantry-sim analyze for the loop (gantry_sim.runs.analysis).
    report = analyse_loop_report("plant", controller, model.plant).report
    for key in ANALYSIS_KEYS:
        out[key] = report[key]
    print(json.dumps(out, indent=2, allow_nan=False))
    if not analysis.stable:
        print(
            f"gantry-sim design: warning: the implemented loop is UNSTABLE "
            f"(spectral radius {analysis.spectral_radius:.4f} >= 1)",
            file=sys.stderr,
        )
        return EXIT_FAULT
    return 0
