"""``gantry-sim identify``: sine-stream frequency-response tests of the simulated axes and the
fitted models, DIR/<axis>/frf.csv and DIR/<axis>/model.json."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .common import EXIT_FAULT, fail

__all__ = ["main"]


def main(args: argparse.Namespace) -> int:
    from ..config.drives import DEFAULT_DRIVE
    from ..identification.fit import FitError
    from ..identification.sine_test import identify_axis
    from ..identification.store import save_identified
    from ..rig.mjcf import AXES
    from ..rig.physics import GantryPhysics

    axes = AXES if args.axis == "all" else (args.axis,)
    rig = None
    servo = getattr(args, "drive", DEFAULT_DRIVE) == "servo"
    if servo:
        from ..rig.axis_rig import servo_rig
        from ..rig.mjcf import SERVO_SCENE

        physics, rig = GantryPhysics(SERVO_SCENE), servo_rig()
    else:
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
            ident = identify_axis(
                axis, test=_test(args.seed, physics, axis), physics=physics, rig=rig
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


def _test(seed: int, physics, axis: str):
    """The sine test of ``axis``: the default's, or on servo drives with its amplitude at
    most 0.8 of what the loop's proportional part turns into the peak force (the default
    2 V at 40 Hz asks X's servo for about 7 kN, and a clamped response cannot be fitted)."""
    from ..identification.sine_test import SineTest

    test = SineTest(seed=seed)
    if not physics.servo:
        return test
    from ..rig.servo import DRIVES

    gain = float(physics.model.actuator_gainprm[physics.actuator_index(axis), 0])  # N/V
    return SineTest(
        seed=seed, max_drive=min(test.max_drive, 0.8 * DRIVES[axis].peak_force_n / gain)
    )
