"""``gantry-sim analyze SCENARIO|MODEL``: the frequency-domain analysis of each axis's loop
as ``gantry-sim run`` builds it (or a model file's, as ``gantry-sim design`` does): loop
shapes, margins, the harmonics' notches and learning factors, the noise gain and robust
stability against the MJCF's linearization, in DIR/analysis.json and one figure per quantity
(:mod:`gantry_sim.runs.analysis`)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from .common import EXIT_FAULT, fail

__all__ = ["main"]


def main(args: argparse.Namespace) -> int:
    from controllers import ControllersError

    from ..runs.analysis import LOADER_ERRORS, analyse_source, write_analysis

    t0 = time.perf_counter()
    from ..output.rundir import same_file
    from ..runs.analysis import FIGURES

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        return fail("analyze", f"--out {out} is not a directory")
    source = Path(args.source)
    if source.exists():
        for name in ("analysis.json", *(f for f, _ in FIGURES.values())):
            if same_file(source, out / name):
                return fail(
                    "analyze",
                    f"{args.source} is the analysis's output {name} in --out {out}: it would be "
                    "overwritten; give another --out",
                )
    try:
        head, results = analyse_source(
            args.source, axis=args.axis, controllers=args.controller, period=args.period
        )
    except (*LOADER_ERRORS, ValueError, ControllersError) as exc:
        return fail("analyze", str(exc))
    head["analysis_s"] = time.perf_counter() - t0  # the analysis, before the figures
    try:
        path, written = write_analysis(head, results, out, figures=not args.no_figures)
    except OSError as exc:
        return fail("analyze", f"cannot write into {out}: {exc}", EXIT_FAULT)
    for r in results:
        rep = r.report
        m = rep["margins"]
        lf = ", ".join(
            f"h{h['h']} {h['learning_factor']:.3g}" for h in rep["harmonics"] if h["h"] in (1, 3)
        )
        rs = rep["robust_stability"]["margin"]
        print(
            f"{r.axis}: {rep['kind']}, modulus margin {m['modulus_margin']:.3f} at "
            f"{m['modulus_margin_hz']:.2f} Hz, noise gain "
            + (
                "inf"
                if rep["noise_gain"]["rms_gain"] is None
                else f"{rep['noise_gain']['rms_gain']:.3f}"
            )
            + (f", learning factor {lf}" if lf else "")
            + ("" if rs is None else f", robust-stability margin {rs:.3g}")
        )
    unstable = [r.axis for r in results if not r.report["stable"]]
    print(
        f"analysis in {path}"
        + (
            f", {len(written)} figures"
            if written
            else " (no figures: matplotlib is not installed)"
            if not args.no_figures
            else ""
        )
        + f" ({time.perf_counter() - t0:.1f} s)"
    )
    if unstable:
        return fail(
            "analyze",
            f"warning: the implemented loop is UNSTABLE on axis {', '.join(unstable)}",
            EXIT_FAULT,
        )
    return 0
