"""The cost of the servo drives' physics-rate work, in C (the default) and in the Python
reference (GANTRY_PHYSICS=python), against MuJoCo stepping the same MJCF alone, timed in the
same run (interleaved repeats).

Each variant steps the servo MJCF (models/scene-servo.xml) for ``--duration`` s of simulated
time, one 10 ms control period (its physics steps in one call) at a time, with the drive
inputs of a slow sine on every axis:

- ``bare servo`` / ``bare servo_rig``: ``mj_step(m, d, nstep=...)`` alone, the inputs set on
  the actuators, on the ideal rig and on the rig (its Coulomb friction fixed): none of the
  drives' statistics, fold-back or anti-windup, no ripple or Stribeck level;
- ``servo native`` / ``servo python``: ``GantryPhysics.step`` on the ideal rig: after every
  physics step the I^2 t fold-back, the anti-windup and the force statistics;
- ``servo_rig native`` / ``servo_rig python``: the same with the rig's effects, the ripple and
  the Stribeck level set before every physics step.

Figures: per control period, the median over repeats of each variant's time and of its time
over its bare loop (us, with the range), and its ratio bare / variant in the same repeat.
Usage: python scripts/bench_servo.py [--duration S] [--repeats N]
"""

import argparse
import math
import os
import time

import mujoco
import numpy as np

from gantry_sim.rig import native
from gantry_sim.rig.axis_rig import IDEAL, servo_rig
from gantry_sim.rig.mjcf import AXES, SERVO_SCENE
from gantry_sim.rig.physics import GantryPhysics


def _physics(backend: str) -> GantryPhysics:
    os.environ[native.PHYSICS_VARIABLE] = backend
    try:
        return GantryPhysics(SERVO_SCENE)
    finally:
        del os.environ[native.PHYSICS_VARIABLE]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0, help="simulated s per variant")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    backends = ("native", "python") if native._cphysics is not None else ("python",)
    physics = {b: _physics(b) for b in backends}
    alone = GantryPhysics(SERVO_SCENE)
    n = alone.substeps(0.01)
    periods = round(args.duration / 0.01)
    u = 0.5 * np.sin(2 * math.pi * 0.5 * 0.01 * np.arange(periods))

    def drive(ph, rig):
        def run():
            for a in AXES:
                ph.set_axis_rig(a, rig[a])
            ph.reset()
            for k in range(periods):
                for a in AXES:
                    ph.set_drive(a, u[k])
                ph.step(n)

        return run

    def bare(rig):
        def run():
            m, d = alone.model, alone.data
            for a in AXES:
                alone.set_axis_rig(a, rig[a])
            alone.reset()
            for k in range(periods):
                for a in AXES:
                    alone.set_drive(a, u[k])
                mujoco.mj_step(m, d, nstep=n)

        return run

    rigs = {"servo": IDEAL, "servo_rig": servo_rig()}
    variants = {f"bare {k}": bare(r) for k, r in rigs.items()}
    for b in backends:
        for k, r in rigs.items():
            variants[f"{k} {b}"] = drive(physics[b], r)
    times = {k: [] for k in variants}
    for _ in range(args.repeats):
        for name, fn in variants.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    t = {k: np.array(v) for k, v in times.items()}
    print(
        f"{periods} control periods of {n} physics steps ({alone.timestep * 1e3:g} ms), "
        f"{args.repeats} interleaved repeats"
    )
    for k in rigs:
        print(f"bare {k}: {np.median(t[f'bare {k}']) / periods * 1e6:.1f} us a control period")
    for k in variants:
        if k.startswith("bare"):
            continue
        base = t[f"bare {k.split()[0]}"]
        extra = (t[k] - base) / periods * 1e6
        ratio = base / t[k]
        print(
            f"{k:17s} {np.median(t[k]) / periods * 1e6:7.1f} us a period; over its bare "
            f"{np.median(extra):6.1f} us (range {extra.min():.1f} to {extra.max():.1f}); "
            f"bare / it {np.median(ratio):.2f} (range {ratio.min():.2f} to {ratio.max():.2f})"
        )


if __name__ == "__main__":
    main()
