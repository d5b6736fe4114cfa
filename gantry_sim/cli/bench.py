"""``gantry-sim bench``: every benchmark, figures in DIR/bench.json."""

from __future__ import annotations

import argparse
import os
import shutil
import time
from pathlib import Path

__all__ = ["main"]


def _check_against(python: str) -> str | None:
    """Why ``python`` cannot be timed beside this code, or None."""
    import subprocess
    import tempfile

    given = Path(python)
    if given.is_dir():
        return f"--against {python}: is a directory, not a Python interpreter"
    if given.exists() and not os.access(given, os.X_OK):
        return f"--against {python}: is not executable"
    exe = shutil.which(str(given.absolute()) if given.exists() else python)
    if exe is None:
        return f"--against {python}: no such executable"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # as the bench runs it
    try:
        with tempfile.TemporaryDirectory() as tmp:
            done = subprocess.run(
                [exe, "-m", "gantry_sim", "--version"],
                capture_output=True,
                text=True,
                timeout=120,
                cwd=tmp,
                env=env,
            )
    except (OSError, subprocess.SubprocessError) as exc:
        return f"--against {python}: cannot run it ({exc})"
    if done.returncode != 0 or not done.stdout.startswith("gantry-sim "):
        return (
            f"--against {python}: it cannot run gantry-sim (`{python} -m gantry_sim --version` "
            "failed: install a version of the project into that environment)"
        )
    return None


def main(args: argparse.Namespace) -> int:
    from ..bench import bench_all
    from ..output.summary import write_json
    from .common import check_out_dir, fail

    problem = check_out_dir(Path(args.out), "bench.json")
    if problem is None and args.against is not None:
        problem = _check_against(args.against)
    if problem is not None:
        return fail("bench", problem)
    against = None if args.against is None else shutil.which(str(Path(args.against).absolute()))
    t0 = time.perf_counter()
    results = bench_all(against or args.against, quick=getattr(args, "quick", False))
    results["wall_time_s"] = time.perf_counter() - t0
    path = write_json(results, Path(args.out) / "bench.json")
    print(
        f"controller step (us, {results['kernels']} kernels): "
        + ", ".join(f"{k} {v:.2f}" for k, v in results["controller_step_us"].items())
    )
    print(
        "the same with the Python kernels (us): "
        + ", ".join(f"{k} {v:.2f}" for k, v in results["python_kernel_step_us"].items())
    )
    lo, hi = results["numpy_float64_over_float_step_spread"]
    print(
        "the gantry NMSS's step with numpy float64 measurements / with floats: "
        f"{results['numpy_float64_over_float_step']:.2f} ({lo:.2f} to {hi:.2f})"
    )
    speedup = results["case_study_2_speedup_vs_python_control"]
    print(f"case study 2 loop vs python-control: {speedup:.0f}x")
    print(
        f"gantry (the default servo drives): {results['gantry_realtime_factor']:.0f}x real time; "
        f"ratio to the bare physics loop {results['gantry_overhead_ratio']:.2f}, to the run's "
        f"physics replayed {results['gantry_replay_ratio']:.2f} "
        f"(bare / replayed: {results['task_physics_ratio']:.2f}); its bare mj_step loop with "
        f"the same inputs / run {results['bare_inputs_ratio']:.2f} (range "
        + " to ".join(f"{v:.2f}" for v in results["bare_inputs_ratio_range"])
        + ")"
    )
    if "against" in results:
        c = results["against"]
        this, other, ratio = c["this_realtime_factor"], c["other_realtime_factor"], c["ratio"]
        print(
            f"gantry-sim run pick-and-place: {this['median']:.1f}x real time here, "
            f"{other['median']:.1f}x by {c['imports']['other']}; ratio {ratio['median']:.2f} "
            f"(range {ratio['min']:.2f} to {ratio['max']:.2f}, {c['repeats']} rounds)"
        )
    for kind, g in results.get("gantry_drives", {}).items():
        (r_lo, r_hi), (f_lo, f_hi) = (
            g["gantry_replay_ratio_range"],
            g["gantry_realtime_factor_range"],
        )
        print(
            f"  {kind} drives, every rig effect on: its physics replayed / run "
            f"{g['gantry_replay_ratio']:.2f} (range {r_lo:.2f} to {r_hi:.2f}), "
            f"{g['gantry_realtime_factor']:.1f}x real time ({f_lo:.1f} to {f_hi:.1f})"
        )
    costs = ", ".join(f"{k} {v:.0f}" for k, v in results["effects_cost_us_per_period"].items())
    print(f"the rig's effects, us per control period over the ideal plant: {costs}")
    print(f"recording overhead ratio: {results['recording_overhead_ratio']:.3f}")
    print(f"three-axis identification: {results['identify_all_wall_s']:.1f} s")
    print(
        f"sweep: {results['sweep_cases_per_s']:.1f} cases a second with 2 workers, "
        f"{results['sweep_two_worker_speedup']:.2f} times 1 worker"
    )
    if "startup" in results:
        s = results["startup"]
        print(
            f"start-up: gantry-sim --help {s['help_s']:.2f} s, a 1-cycle run "
            f"{s['one_cycle_run_s']:.2f} s, {s['one_cycle_run_no_cache_s']:.2f} s without the "
            f"design cache (medians of {s['repeats']})"
        )
    print(f"all in {results['wall_time_s']:.0f} s; figures in {path}")
    return 0
