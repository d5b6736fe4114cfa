"""The ``gantry-sim`` command line.

Commands:

- ``design MODEL.toml [--variant exact|paper] [--controller nmss|minimal]``: design a
  controller from a model file and print its gains, poles and the implemented loop's poles as
  JSON. Exits 1, after printing, when the implemented loop is unstable.
- ``identify [--axis x|y|z|all] --out DIR``: sine-stream frequency-response tests of the
  simulated axes, fitted models, DIR/<axis>/frf.csv and DIR/<axis>/model.json.
- ``reproduce case-study-2 --out DIR``: the paper's case study 2, metrics in DIR/metrics.json.

Exit codes: 0 success, 1 unstable design, 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["main"]

EXIT_UNSTABLE = 1
EXIT_BAD_INPUT = 2


def _design(args: argparse.Namespace) -> int:
    from controllers import ControllersError, minimal_controller, nmss_controller

    from .model_file import ModelFileError, load_model_file
    from .report import pole_pairs

    try:
        model = load_model_file(args.model)
        if args.controller == "nmss":
            controller = nmss_controller(
                model.plant,
                model.internal_model,
                weights=model.weights,
                variant=args.variant,
                allow_unstable=True,
            )
        else:
            controller = minimal_controller(
                model.plant, model.internal_model, weights=model.weights, allow_unstable=True
            )
    except (ModelFileError, ControllersError) as exc:
        print(f"gantry-sim design: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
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
    print(json.dumps(out, indent=2))
    if not analysis.stable:
        print(
            f"gantry-sim design: warning: the implemented loop is UNSTABLE "
            f"(spectral radius {analysis.spectral_radius:.4f} >= 1)",
            file=sys.stderr,
        )
        return EXIT_UNSTABLE
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from .case_studies import case_study_2
    from .report import write_json

    metrics, _ = case_study_2(seed=args.seed)
    path = write_json(metrics, Path(args.out) / "metrics.json")
    nf = metrics["noise_free"]
    print(
        f"case study 2: noise-free peak |e| NMSS {nf['nmss']['peak_abs_error']:.2f} at "
        f"{nf['nmss']['peak_sample']}, minimal {nf['minimal']['peak_abs_error']:.2f} at "
        f"{nf['minimal']['peak_sample']}; metrics in {path}"
    )
    return 0


def _identify(args: argparse.Namespace) -> int:
    import time

    from .fit import FitError
    from .identify import SineTest, identify_axis, save_identified
    from .physics import AXES, GantryPhysics

    axes = AXES if args.axis == "all" else (args.axis,)
    physics = GantryPhysics()
    progress = sys.stderr.isatty()
    for axis in axes:
        if progress:
            print(
                f"identifying axis {axis}: sine tests and fit ...",
                end="",
                flush=True,
                file=sys.stderr,
            )
        t0 = time.perf_counter()
        try:
            ident = identify_axis(axis, test=SineTest(seed=args.seed), physics=physics)
        except FitError as exc:
            print(f"\ngantry-sim identify: axis {axis}: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        path = save_identified(ident, Path(args.out) / axis)
        if progress:
            print(f" done in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        err = ident.provenance["fit_error"]
        print(
            f"axis {axis}: {len(ident.frf.freq_hz)} frequencies, fit error "
            f"{err['max_db']:.3f} dB, {err['max_deg']:.3f} deg; model in {path}"
        )
    return 0


def build_parser() -> argparse.ArgumentParser:
    from .model_file import BUILTIN_MODELS

    parser = argparse.ArgumentParser(
        prog="gantry-sim",
        description="Repetitive control of a gantry robot: design, reproduce the paper.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("design", help="design a controller from a model file and print JSON")
    p.add_argument(
        "model",
        help="model file (TOML with [plant], [internal_model], [design]) or a built-in model: "
        + ", ".join(BUILTIN_MODELS),
    )
    p.add_argument(
        "--variant",
        choices=("exact", "paper"),
        default="exact",
        help="NMSS realization: exact separation (default) or literal as printed",
    )
    p.add_argument(
        "--controller",
        choices=("nmss", "minimal"),
        default="nmss",
        help="NMSS disturbance-observer RC (default) or the minimal-realization one",
    )
    p.set_defaults(func=_design)

    p = sub.add_parser("identify", help="frequency-response tests and model fit of the axes")
    p.add_argument("--axis", choices=("x", "y", "z", "all"), default="all")
    p.add_argument("--out", required=True, help="output directory (DIR/<axis>/frf.csv, model.json)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise (default 0)")
    p.set_defaults(func=_identify)

    p = sub.add_parser("reproduce", help="reproduce a case study of the paper")
    p.add_argument("case", choices=("case-study-2",))
    p.add_argument("--out", required=True, help="output directory (metrics.json)")
    p.add_argument("--seed", type=int, default=0, help="seed of the output noise (default 0)")
    p.set_defaults(func=_reproduce)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
