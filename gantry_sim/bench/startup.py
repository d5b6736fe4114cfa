"""The start-up benchmark: end-to-end wall time of ``gantry-sim --help`` and of a 1-cycle
run, each in a fresh process."""

from __future__ import annotations

import time

import numpy as np

from .common import spread, this_code_environment, value_range

__all__ = ["STARTUP_RUNS", "bench_startup"]


def _command() -> list[str]:
    """The ``gantry-sim`` console script of this interpreter's environment, else
    ``python -m gantry_sim``."""
    import shutil
    import sys
    from pathlib import Path

    script = Path(sys.executable).with_name("gantry-sim")
    if script.exists():
        return [str(script)]
    found = shutil.which("gantry-sim")
    return [found] if found else [sys.executable, "-m", "gantry_sim"]


def _children_cpu_s() -> float:
    """User and system CPU time of this process's waited-for children so far, s."""
    import resource

    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


# The 1-cycle run's variants timed in each round: the design cache warm (the usual start),
# off (every design made), cold (emptied before each run: the designs made and written), and
# as before the cache and the command's MUJOCO_GL=disable (designs made, GLFW loaded).
STARTUP_RUNS = ("run_warm", "run_no_cache", "run_cold", "run_before")


def bench_startup(*, repeats: int = 5) -> dict:
    """End-to-end wall time of ``gantry-sim --help`` and of ``gantry-sim run pick-and-place
    --cycles 1`` (2 s simulated, summary written), each in a fresh process, against the
    interpreter's own start-up (``python -c pass``), in ``repeats`` interleaved rounds. The
    run is timed with the design cache (:mod:`gantry_sim.design.cache`) warm, turned off
    (``GANTRY_NO_CACHE=1``: the designs made) and cold (emptied before the run), each round in
    a temporary cache directory, and as the command started before the cache and before it
    set ``MUJOCO_GL=disable`` (the cache off and ``MUJOCO_GL=glfw``: GLFW loaded with
    mujoco). Medians and ranges; the ratios of the warm run to the uncached one and to the
    one as before are per round, then their medians and ranges. Each command's CPU time
    (user and system, ``*_cpu_s``) is measured too: on a machine shared with other work it
    is nearer what the wall time is on an idle one. Issue targets: at most 0.3 s for
    ``--help`` and 1.0 s for the run.

    Parameters
    ----------
    repeats : int
        Interleaved rounds (after one run that warms the cache).

    Returns
    -------
    dict
        ``python_s``, ``help_s``, ``one_cycle_run_s`` (warm), ``one_cycle_run_no_cache_s``,
        ``one_cycle_run_cold_cache_s`` and ``one_cycle_run_before_s`` (medians, s), each with
        its ``*_range_s`` and ``*_cpu_s``; ``warm_over_no_cache_ratio`` and
        ``warm_over_before_ratio``; the ``command`` timed and every time (``times_s``,
        ``cpu_s``).

    Raises
    ------
    subprocess.CalledProcessError
        If a command fails.
    """
    import shutil
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    command = _command()
    env = this_code_environment()
    env.pop("GANTRY_NO_CACHE", None)
    env.pop("MUJOCO_GL", None)
    keys = ("python", "help", *STARTUP_RUNS)
    times: dict[str, list[float]] = {k: [] for k in keys}
    cpu: dict[str, list[float]] = {k: [] for k in keys}
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / "cache"
        run = [*command, "run", "pick-and-place", "--cycles", "1", "--out"]
        runs = {
            "python": ([sys.executable, "-c", "pass"], {}),
            "help": ([*command, "--help"], {}),
            "run_warm": ([*run, f"{tmp}/warm"], {"GANTRY_CACHE_DIR": str(cache)}),
            "run_no_cache": ([*run, f"{tmp}/off"], {"GANTRY_NO_CACHE": "1"}),
            "run_cold": ([*run, f"{tmp}/cold"], {"GANTRY_CACHE_DIR": f"{tmp}/cold-cache"}),
            "run_before": ([*run, f"{tmp}/before"], {"GANTRY_NO_CACHE": "1", "MUJOCO_GL": "glfw"}),
        }
        # Warm the cache (and the file system's cache of the libraries) before the rounds.
        argv, extra = runs["run_warm"]
        subprocess.run(argv, check=True, capture_output=True, cwd=tmp, env={**env, **extra})
        for _ in range(repeats):
            for key, (argv, extra) in runs.items():
                if key == "run_cold":
                    shutil.rmtree(f"{tmp}/cold-cache", ignore_errors=True)
                c0 = _children_cpu_s()
                t0 = time.perf_counter()
                subprocess.run(argv, check=True, capture_output=True, cwd=tmp, env={**env, **extra})
                times[key].append(time.perf_counter() - t0)
                cpu[key].append(_children_cpu_s() - c0)
    out: dict = {"repeats": repeats, "command": " ".join(command)}
    labels = {
        "python": "python_s",
        "help": "help_s",
        "run_warm": "one_cycle_run_s",
        "run_no_cache": "one_cycle_run_no_cache_s",
        "run_cold": "one_cycle_run_cold_cache_s",
        "run_before": "one_cycle_run_before_s",
    }
    for key, label in labels.items():
        values = np.array(times[key])
        out[label] = float(np.median(values))
        out[label.replace("_s", "_range_s")] = value_range(values)
        out[label.replace("_s", "_cpu_s")] = spread(cpu[key])
    for other, label in (("run_no_cache", "no_cache"), ("run_before", "before")):
        out[f"warm_over_{label}_ratio"] = spread(
            [w / n for w, n in zip(times["run_warm"], times[other], strict=True)]
        )
    out["times_s"] = times
    out["cpu_s"] = cpu
    return out
