"""Every benchmark of the project at once: the figures of ``gantry-sim bench``'s bench.json."""

from __future__ import annotations

from .against import bench_against
from .controller_steps import bench_controllers
from .effects import bench_effects
from .gantry import bench_gantry
from .identify import bench_identify
from .recording import bench_recording
from .startup import bench_startup
from .sweep import bench_sweep

__all__ = ["bench_all"]


def bench_all(against: str | None = None, *, quick: bool = False) -> dict:
    """Every benchmark of the project, with the keys of ``gantry-sim bench``'s bench.json.

    Parameters
    ----------
    against : str, optional
        The Python of another version to time beside this one (:func:`bench_against`),
        first, so that a failure there costs no other benchmark.
    quick : bool
        Each benchmark once, its runs 4 s long, the identification not split into its parts:
        figures that show it runs, too noisy to quote.

    Returns
    -------
    dict
        The headline figures of each benchmark (``against`` first, if timed), the start-up
        benchmark's whole, and every benchmark's whole under ``details``.
    """
    if quick:
        sizes = {
            "controllers": {"steps": 2000, "loop_steps": 1000, "repeats": 1},
            "gantry": {"duration": 4.0, "repeats": 1, "sleep": False},
            "effects": {"duration": 4.0, "repeats": 1},
            "recording": {"duration": 4.0, "repeats": 1},
            "startup": {"repeats": 1},
            "identify": {"split": False},
            "sweep": {"cycles": 1, "samples": 2, "repeats": 1},
            "against": {"repeats": 1, "cycles": 1},
        }
    else:
        sizes = {}
    compared = (
        {} if against is None else {"against": bench_against(against, **sizes.get("against", {}))}
    )
    controllers = bench_controllers(**sizes.get("controllers", {}))
    gantry = bench_gantry(**sizes.get("gantry", {}))
    effects = bench_effects(**sizes.get("effects", {}))
    recording = bench_recording(**sizes.get("recording", {}))
    identify = bench_identify(**sizes.get("identify", {}))
    startup = bench_startup(**sizes.get("startup", {}))
    sweep = bench_sweep(**sizes.get("sweep", {}))
    return {
        **compared,
        "controller_step_us": controllers["controller_step_us"],
        "kernels": controllers["kernels"],
        "python_kernel_step_us": controllers["python_kernel_step_us"],
        "numpy_float64_over_float_step": controllers["numpy_float64_over_float_step"],
        "numpy_float64_over_float_step_spread": controllers["numpy_float64_over_float_step_spread"],
        "case_study_2_speedup_vs_python_control": controllers[
            "case_study_2_speedup_vs_python_control"
        ],
        "gantry_realtime_factor": gantry["gantry_realtime_factor"],
        "gantry_overhead_ratio": gantry["gantry_overhead_ratio"],
        "gantry_replay_ratio": gantry["gantry_replay_ratio"],
        "gantry_replay_ratio_range": gantry["gantry_replay_ratio_range"],
        "bare_inputs_ratio": gantry["bare_inputs_ratio"],
        "bare_inputs_ratio_range": gantry["bare_inputs_ratio_range"],
        "task_physics_ratio": gantry["task_physics_ratio"],
        "gantry_drives": {
            kind: {
                k: v[k]
                for k in (
                    "gantry_realtime_factor",
                    "gantry_realtime_factor_range",
                    "gantry_replay_ratio",
                    "gantry_replay_ratio_range",
                )
            }
            for kind, v in gantry["drives"].items()
        },
        "effects_cost_us_per_period": effects["cost_us_per_period"],
        "recording_overhead_ratio": recording["recording_overhead_ratio"],
        "identify_all_wall_s": identify["identify_all_wall_s"],
        "startup": startup,
        "sweep_cases_per_s": sweep["two_workers_cases_per_s"]["median"],
        "sweep_two_worker_speedup": sweep["two_worker_speedup"]["median"],
        "details": {
            "controllers": controllers,
            "gantry": gantry,
            "effects": effects,
            "recording": recording,
            "identify": identify,
            "sweep": sweep,
        },
    }
