"""The cost of the servo drives' physics-rate work, and of a native callback for the rig's
physics-rate forces, against bare stepping timed in the same run (interleaved repeats).

Each variant steps a physics for ``--duration`` s of simulated time, one control period
(10 physics steps) at a time, with the drive inputs of a slow sine on every axis:

- ``bare``: the ideal-damper MJCF stepped by MuJoCo alone (``mj_step(nstep=10)``), no effects;
- ``rig``: the ideal-damper MJCF with the rig's effects, its ripple and
  Stribeck forces set from Python before every physics step (``GantryPhysics.step``);
- ``servo``: the servo MJCF, no rig effects: Python after every physics step for the I^2 t
  fold-back and the force statistics;
- ``servo_rig``: the servo MJCF with its rig's effects (both in the one Python loop);
- ``callback``: the ideal-damper MJCF with the force ripple alone applied from a native
  ``mjcb_passive`` callback set from Python, MuJoCo stepping 10 steps per call;
- ``python_ripple``: the same ripple applied from Python before every step (as ``rig``).

Figures: per control period, the median over repeats of (variant - bare), in us, and the
ratio callback / python_ripple of the same run.
Usage: python scripts/bench_servo.py [--duration S] [--repeats N]
"""

import argparse
import dataclasses
import math
import time

import mujoco
import numpy as np

from gantry_sim.rig.axis_rig import IDEAL, RIG, servo_rig
from gantry_sim.rig.mjcf import AXES, SCENE, SERVO_SCENE
from gantry_sim.rig.physics import GantryPhysics


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0, help="simulated s per variant")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    ideal = GantryPhysics(SCENE)  # the ideal-damper drives
    servo = GantryPhysics(SERVO_SCENE)
    n = ideal.substeps(0.01)
    periods = round(args.duration / 0.01)
    u = 0.5 * np.sin(2 * math.pi * 0.5 * 0.01 * np.arange(periods))

    def drive(ph, rig):
        for a in AXES:
            ph.set_axis_rig(a, rig[a])
        ph.reset()

        def run():
            for k in range(periods):
                for a in AXES:
                    ph.set_drive(a, u[k])
                ph.step(n)

        return run

    def bare():
        m, d = ideal.model, ideal.data
        for a in AXES:
            ideal.set_axis_rig(a, IDEAL[a])
        ideal.reset()
        for k in range(periods):
            for a in AXES:
                ideal.set_drive(a, u[k])
            mujoco.mj_step(m, d, nstep=n)

    ripple_only = {a: dataclasses.replace(IDEAL[a], ripple_n=RIG[a].ripple_n) for a in AXES}
    wave = {a: 2 * math.pi / RIG[a].ripple_pitch_m for a in AXES}
    rippled = [
        (ideal.model.jnt_qposadr[j], ideal.model.jnt_dofadr[j], RIG[a].ripple_n, wave[a])
        for a in AXES
        if RIG[a].ripple_n
        for j in [mujoco.mj_name2id(ideal.model, mujoco.mjtObj.mjOBJ_JOINT, f"{a}_carriage")]
    ]

    def passive(m, d):
        q, f = d.qpos, d.qfrc_passive
        for qadr, dof, amp, k in rippled:
            f[dof] += amp * math.sin(k * q[qadr])

    def callback():
        m, d = ideal.model, ideal.data
        for a in AXES:
            ideal.set_axis_rig(a, IDEAL[a])
        ideal.reset()
        mujoco.set_mjcb_passive(passive)
        try:
            for k in range(periods):
                for a in AXES:
                    ideal.set_drive(a, u[k])
                mujoco.mj_step(m, d, nstep=n)
        finally:
            mujoco.set_mjcb_passive(None)

    def python_ripple():
        drive(ideal, ripple_only)()

    variants = {
        "bare": bare,
        "rig": lambda: drive(ideal, RIG)(),
        "servo": lambda: drive(servo, IDEAL)(),
        "servo_rig": lambda: drive(servo, servo_rig())(),
        "callback": callback,
        "python_ripple": python_ripple,
    }
    times = {k: [] for k in variants}
    for _ in range(args.repeats):
        for name, fn in variants.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    t = {k: np.array(v) for k, v in times.items()}
    print(f"{periods} control periods of {n} physics steps, {args.repeats} interleaved repeats")
    print(f"bare: {np.median(t['bare']) / periods * 1e6:.1f} us a control period")
    for k in variants:
        if k == "bare":
            continue
        extra = (t[k] - t["bare"]) / periods * 1e6
        print(
            f"{k:14s} {np.median(t[k]) / periods * 1e6:7.1f} us a period; "
            f"over bare {np.median(extra):6.1f} us (range {extra.min():.1f} to {extra.max():.1f})"
        )
    ratio = t["callback"] / t["python_ripple"]
    print(
        f"callback / python_ripple (same repeat): median {np.median(ratio):.3f} "
        f"(range {ratio.min():.3f} to {ratio.max():.3f})"
    )


if __name__ == "__main__":
    main()
