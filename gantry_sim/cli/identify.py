"""``gantry-sim identify``: sine-stream frequency-response tests of the simulated axes and the
fitted models, DIR/<axis>/frf.csv and DIR/<axis>/model.json."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .common import EXIT_FAULT, check_out_dir, fail

__all__ = ["main"]


def main(args: argparse.Namespace) -> int:
    from ..drives import DEFAULT_DRIVE
    from ..identification.fit import FitError
    from ..identification.sine_test import default_test, identify_axis
    from ..identification.store import save_identified
    from ..rig.mjcf import AXES
    from ..rig.physics import GantryPhysics

    axes = AXES if args.axis == "all" else (args.axis,)
    problem = check_out_dir(Path(args.out), "the identified models")  # before any test runs
    if problem is not None:
        return fail("identify", problem)
    rig = None
    servo = getattr(args, "drive", DEFAULT_DRIVE) == "servo"
    if servo:
        from ..rig.axis_rig import servo_rig
        from ..rig.mjcf import SERVO_SCENE

        physics, rig = GantryPhysics(SERVO_SCENE), servo_rig()
    else:
        from ..rig.mjcf import SCENE

        physics = GantryPhysics(SCENE)  # the ideal-damper drives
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
            ident = identify_axis(
                axis, test=default_test(physics, axis, args.seed), physics=physics, rig=rig
            )
        except FitError as exc:
            return fail("identify", f"axis {axis}: {exc}")
        try:
            path = save_identified(ident, Path(args.out) / axis)
        except OSError as exc:
            return fail("identify", f"cannot write {Path(args.out) / axis}: {exc}", EXIT_FAULT)
        if progress:
            print(f" done in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        err = ident.provenance["fit_error"]
        print(
            f"axis {axis}: {len(ident.frf.freq_hz)} frequencies, fit error "
            f"{err['max_db']:.3f} dB, {err['max_deg']:.3f} deg; model in {path}"
        )
    return 0
