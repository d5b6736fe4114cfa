"""Y's disturbance-observer weights, measured: the NMSS designed from Y's identified model with
several observer weights (the measurement's weight r, each harmonic h of the internal model
weighed by h^-p), the loop's modulus margin and noise gain (`gantry-sim analyze`'s
analysis), and 10 cycles of the pick-and-place task with X's and Z's shipped controllers:
Y's first and last cycles' RMS error, noise off and with the paper's 10 um, and the parts
missed. The table of models/README.md.

Usage: python scripts/observer_weights.py
"""

from __future__ import annotations

import dataclasses

from gantry_sim.design.kinds import (
    OBSERVER_WEIGHTS,
    axis_weights,
    build_controller,
    build_model_controller,
    default_internal_model,
    design_model,
    drive_limits,
    observer_state_weight,
)
from gantry_sim.identification.linearize import axis_control_model
from gantry_sim.rig.effects import DEFAULT_NOISE_STD
from gantry_sim.rig.mjcf import AXES, SERVO_SCENE
from gantry_sim.rig.physics import GantryPhysics
from gantry_sim.rig.run import run_gantry
from gantry_sim.rig.task import TaskSpec
from gantry_sim.runs.analysis import analyse_loop_report

# X's and Z's weights, a larger measurement weight alone, a steeper roll-off, and Y's own.
SHIPPED = OBSERVER_WEIGHTS["identified"]["y"]
CANDIDATES = tuple(dict.fromkeys(((1e-4, 0.0), (1e-2, 0.0), (3e-4, 3.0), (1e-3, 2.0), SHIPPED)))
CYCLES = 10


def _y_controller(r: float, p: float):
    plant = design_model("y")
    im = default_internal_model()
    weights = dataclasses.replace(
        axis_weights(plant, "y"),
        observer_state_weight=observer_state_weight(p, im.harmonics),
        observer_input_weight=r,
    )
    return build_model_controller("nmss", plant, im, weights=weights, limits=drive_limits("y"))


def main() -> None:
    task = TaskSpec()
    physics = GantryPhysics(SERVO_SCENE)
    mjcf = axis_control_model("y", task.control_dt, physics)
    print(
        "| Y's observer weights | modulus margin | noise gain | first cycle | "
        "last cycle, noise off / on | parts missed |"
    )
    print("| --- | --- | --- | --- | --- | --- |")
    for r, p in CANDIDATES:
        y = _y_controller(r, p)
        report = analyse_loop_report(
            "y",
            y,
            design_model("y"),
            mjcf=mjcf,
            samples_per_cycle=task.samples_per_cycle,
            excitation=task.references()["y"],
        ).report
        rms = {}
        missed = None
        for noise in (0.0, DEFAULT_NOISE_STD):
            controllers = {a: build_controller("nmss", a) for a in AXES if a != "y"}
            controllers["y"] = _y_controller(r, p)
            run = run_gantry(controllers, cycles=CYCLES, noise_std=noise, seed=0)
            rms[noise] = run.axes["y"].rms_by_cycle(task.samples_per_cycle)
            if noise == 0.0:
                missed = run.counts.missed
        m = report["margins"]
        shipped = " (shipped)" if (r, p) == SHIPPED else ""
        rolloff = "flat" if p == 0.0 else f"$h^{{-{p:g}}}$"
        mantissa, exponent = f"{r:.0e}".split("e")
        print(
            f"| {mantissa}e{int(exponent)}, {rolloff}{shipped} | {m['modulus_margin']:.2f} at "
            f"{m['modulus_margin_hz']:.0f} Hz | {report['noise_gain']['rms_gain']:.2f} | "
            f"{rms[0.0][0] * 1e3:.2g} mm | {rms[0.0][-1] * 1e6:.1f} / "
            f"{rms[DEFAULT_NOISE_STD][-1] * 1e6:.1f} um | {missed} |"
        )


if __name__ == "__main__":
    main()
