"""``gantry-sim identify``: sine-stream frequency-response tests of the simulated axes and the
fitted models, DIR/<axis>/frf.csv and DIR/<axis>/model.json."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .common import EXIT_FAULT, check_out_dir, fail

__all__ = ["main"]


def _orders(given, axes) -> tuple[dict, str | None]:
    """Each axis's order from the ``--order`` values, (AXIS or None, "auto" or (P, Z)): a
    value without an axis is that of every axis not named; or the problem with them."""
    bare = [value for axis, value in given if axis is None]
    if len(bare) > 1:
        return {}, "--order without an axis is given more than once: give it once"
    default, named = (bare or ["auto"])[0], {}
    for axis, value in given:
        if axis is None:
            continue
        if axis in named:
            return {}, f"--order names axis {axis} twice"
        if axis not in axes:
            return {}, f"--order names axis {axis}, which --axis does not identify"
        named[axis] = value
    orders = {a: named.get(a, default) for a in axes}
    return {a: None if v == "auto" else v for a, v in orders.items()}, None


def main(args: argparse.Namespace) -> int:
    from ..drives import DEFAULT_DRIVE
    from ..identification.fit import FitError
    from ..identification.sine_test import default_test, identify_axes
    from ..identification.store import save_identified
    from ..rig.mjcf import AXES
    from ..rig.physics import GantryPhysics

    axes = AXES if args.axis == "all" else (args.axis,)
    orders, problem = _orders(getattr(args, "order", None) or [], axes)
    if problem is None:
        problem = check_out_dir(Path(args.out), "the identified models")  # before any test runs
    if problem is not None:
        return fail("identify", problem)
    from ..rig.axis_rig import drive_rig
    from ..rig.mjcf import drive_scene

    drive = getattr(args, "drive", DEFAULT_DRIVE)
    physics, rig = GantryPhysics(drive_scene(drive)), drive_rig(drive)
    progress = sys.stderr.isatty()
    if progress:
        print(
            f"identifying {', '.join(axes)}: sine tests and fits ...",
            end="",
            flush=True,
            file=sys.stderr,
        )
    t0 = time.perf_counter()
    try:
        found = identify_axes(
            axes,
            tests={a: default_test(physics, a, args.seed) for a in axes},
            orders=orders,
            physics=physics,
            rig=rig,
        )
    except FitError as exc:
        return fail("identify", str(exc))
    if progress:
        print(f" done in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    for axis in axes:
        ident = found[axis]
        try:
            path = save_identified(ident, Path(args.out) / axis)
        except OSError as exc:
            return fail("identify", f"cannot write {Path(args.out) / axis}: {exc}", EXIT_FAULT)
        err, orders = ident.provenance["fit_error"], ident.provenance["orders"]
        if orders["given"]:
            p, z = orders["selection"]["chosen"]
            how = f"given; the criterion chooses {p} and {z}"
        else:
            how = "chosen"
        print(
            f"axis {axis}: {len(ident.frf.freq_hz)} frequencies, {orders['poles']} poles and "
            f"{orders['zeros']} zero{'' if orders['zeros'] == 1 else 's'} ({how}), fit error "
            f"{err['max_db']:.3f} dB, "
            f"{err['max_deg']:.3f} deg; model in {path}"
        )
    return 0
