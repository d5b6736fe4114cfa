"""The effects' benchmark: the cost of each of the rig's effects in a pick-and-place run."""

from __future__ import annotations

import time

import numpy as np

__all__ = ["bench_effects"]


def bench_effects(*, duration: float = 30.0, repeats: int = 5) -> dict:
    """The cost of each of the rig's effects: the pick-and-place run (three NMSS controllers)
    on the ideal plant, with each effect of the default drives' rig
    (:func:`gantry_sim.rig.axis_rig.servo_rig`) alone, and with all of them, interleaved in
    each repeat.

    Parameters
    ----------
    duration, repeats : float, int
        Simulated time of each run (s), and how many times the runs are repeated.

    Returns
    -------
    dict
        ``cost_us_per_period[effect]``: the median over repeats of (run - ideal run) per
        control period, microseconds, with ``cost_spread_us_per_period`` (min, max);
        ``realtime_factor[variant]``: the median real-time factor of each run (``ideal``,
        each effect alone, ``all``).
    """
    import dataclasses

    from ..design.kinds import reference_nmss_controller
    from ..rig.axis_rig import IDEAL, servo_rig
    from ..rig.mjcf import AXES
    from ..rig.physics import GantryPhysics
    from ..rig.run import run_gantry
    from ..rig.task import CONTROL_DT

    RIG = servo_rig()  # the default drives' effects

    def only(*fields):
        return {
            a: dataclasses.replace(IDEAL[a], **{f: getattr(RIG[a], f) for f in fields})
            for a in AXES
        }

    variants = {
        "ideal": IDEAL,
        "friction": only("coulomb_n", "viscous_ns_per_m"),
        "stribeck": only("coulomb_n", "stribeck_n", "stribeck_velocity_m_s"),
        "ripple": only("ripple_n", "ripple_pitch_m"),
        "encoder": only("encoder_resolution_m"),
        "all": RIG,
    }
    physics = GantryPhysics()
    controllers = {a: reference_nmss_controller(a) for a in AXES}
    periods = round(duration / CONTROL_DT)
    times = {k: [] for k in variants}
    for _ in range(repeats):
        for name, rig in variants.items():
            for c in controllers.values():
                c.reset()
            t0 = time.perf_counter()
            run_gantry(controllers, duration=duration, physics=physics, rig=rig)
            times[name].append(time.perf_counter() - t0)
    t = {k: np.array(v) for k, v in times.items()}
    return {
        "duration_s": duration,
        "repeats": repeats,
        "realtime_factor": {k: duration / float(np.median(v)) for k, v in t.items()},
        "cost_us_per_period": {
            k: float(np.median(v - t["ideal"])) / periods * 1e6
            for k, v in t.items()
            if k != "ideal"
        },
        "cost_spread_us_per_period": {
            k: [
                float(np.min(v - t["ideal"])) / periods * 1e6,
                float(np.max(v - t["ideal"])) / periods * 1e6,
            ]
            for k, v in t.items()
            if k != "ideal"
        },
    }
