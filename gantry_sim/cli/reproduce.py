"""``gantry-sim reproduce CASE``: the paper's case studies, metrics in DIR/metrics.json,
figures (with matplotlib) and rerun recordings."""

from __future__ import annotations

import argparse
from pathlib import Path

from .common import EXIT_FAULT, fail

__all__ = ["main"]


def main(args: argparse.Namespace) -> int:
    from ..paper.reproduce import reproduce_case_study_1, reproduce_case_study_2

    cases = ("case-study-1", "case-study-2") if args.case == "all" else (args.case,)
    for case in cases:
        out = Path(args.out) / case if args.case == "all" else Path(args.out)
        try:
            if case == "case-study-2":
                metrics, path = reproduce_case_study_2(out, seed=args.seed)
                nf, alone = metrics["noise_free"], metrics["noise_alone"]
                print(
                    f"case study 2: noise-free peak |e| NMSS {nf['nmss']['peak_abs_error']:.2f} "
                    f"at {nf['nmss']['peak_sample']}, minimal "
                    f"{nf['minimal']['peak_abs_error']:.2f} at {nf['minimal']['peak_sample']}, "
                    "minimal with a deadbeat observer "
                    f"{nf['minimal_deadbeat']['peak_abs_error']:.2f} at "
                    f"{nf['minimal_deadbeat']['peak_sample']}; noise amplification (RMS command "
                    "/ noise std) "
                    + ", ".join(
                        f"{d} {alone[d]['noise_amplification']:.1f}"
                        for d in ("nmss", "minimal", "minimal_deadbeat")
                    )
                    + f"; metrics in {path}"
                )
            else:
                metrics, path = reproduce_case_study_1(out, seed=args.seed)
                rows = metrics["harmonics_study"]["rows"]
                best = min(rows, key=lambda r: r.get("steady_rms_error_noisy", float("inf")))
                print(
                    "case study 1: spectral radius mm/paper "
                    f"{metrics['mm/paper']['spectral_radius']:.4f}, mm/exact "
                    f"{metrics['mm/exact']['spectral_radius']:.4f}; steady RMS error with noise "
                    f"{metrics['mm/exact']['steady_rms_error_noisy']:.4f} mm; fewest-error "
                    f"harmonic count under noise: {best['harmonics']}; metrics in {path}"
                )
        except OSError as exc:
            return fail("reproduce", f"cannot write into {out}: {exc}", EXIT_FAULT)
    return 0
