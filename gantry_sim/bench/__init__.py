"""Benchmarks: measured speeds, each as a ratio against a baseline timed in the same run.

Run them all with ``gantry-sim bench`` (:func:`bench_all`), or one by one with
``python scripts/bench_*.py``. Per-step timings take the best of several repeats, the usual way
to reduce the noise of a shared machine; the gantry's and the recording's ratios are medians of
per-repeat ratios of loops timed back to back, so that the machine's drifts do not fall between
them. One module a benchmark (:mod:`.controller_steps`, :mod:`.gantry` with the physics replays of
:mod:`.replay`, :mod:`.effects`, :mod:`.identify`, :mod:`.recording`, :mod:`.sweep`,
:mod:`.startup`, :mod:`.against`), all of them at once in :mod:`.suite`, what they share in
:mod:`.common`. Every run they time is made by the run engine
(:func:`gantry_sim.rig.run.run_gantry`).
"""

from .against import bench_against
from .controller_steps import bench_controllers
from .effects import bench_effects
from .gantry import GANTRY_DRIVES, bench_gantry
from .identify import bench_identify
from .recording import bench_recording
from .replay import bare_inputs_physics, replay_physics
from .startup import STARTUP_RUNS, bench_startup
from .suite import bench_all
from .sweep import BENCH_SWEEP, bench_sweep

__all__ = [
    "BENCH_SWEEP",
    "GANTRY_DRIVES",
    "STARTUP_RUNS",
    "bare_inputs_physics",
    "bench_against",
    "bench_all",
    "bench_controllers",
    "bench_effects",
    "bench_gantry",
    "bench_identify",
    "bench_recording",
    "bench_startup",
    "bench_sweep",
    "replay_physics",
]
