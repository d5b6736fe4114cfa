"""The sweep's benchmark: sweep cases per second on the local process pool, 1 and 2 workers."""

from __future__ import annotations

import time

import numpy as np

from .common import spread

__all__ = ["BENCH_SWEEP", "bench_sweep"]


BENCH_SWEEP = """
[sweep]
scenario = "pick-and-place"
cycles = {cycles}
seed = 0
[grid]
"axes.x.controller" = ["nmss", "minimal", "pid", "plugin-rc"]
[monte_carlo]
samples = {samples}
[monte_carlo.parameters]
"x.mass" = {{ distribution = "uniform", low = 0.8, high = 1.2, relative = true }}
"x.stiffness" = {{ distribution = "uniform", low = 0.8, high = 1.2, relative = true }}
"x.drive_gain" = {{ distribution = "uniform", low = 0.8, high = 1.2, relative = true }}
"x.friction" = {{ distribution = "uniform", low = 0.5, high = 1.5, relative = true }}
"""


def _time_cases(spec, cases: list[int]) -> float:
    """Wall time of running ``cases`` in this process, its runner warmed up first."""
    from ..sweep.worker import runner_for

    runner = runner_for(spec)
    runner.run(cases[0])
    t0 = time.perf_counter()
    for i in cases:
        runner.run(i)
    return time.perf_counter() - t0


def _two_process_ceiling(spec, cases: list[int]) -> float:
    """What two processes get from this machine now, on the sweep's own work: ``cases``
    run in one process alone, then in two at once, directly (no pool, no rows): 2 x the
    time alone over the longer of the two (2.0 on two free cores)."""
    from concurrent.futures import ProcessPoolExecutor

    from ..sweep.backends import without_main, worker_context

    with ProcessPoolExecutor(2, mp_context=worker_context()) as pool:
        with without_main():
            list(pool.map(_time_cases, [spec, spec], [cases[:1], cases[:1]]))  # both warm
        alone = pool.submit(_time_cases, spec, cases).result()
        both = list(pool.map(_time_cases, [spec, spec], [cases, cases]))
    return 2 * alone / max(both)


def bench_sweep(*, cycles: int = 2, samples: int = 4, repeats: int = 3) -> dict:
    """Sweep cases per second on the local process pool with 1 and 2 workers, the 2-worker
    speed-up, and the per-case overhead against the case's own simulation.

    The sweep: pick-and-place, ``cycles`` cycles a case, X's controller in nmss, minimal,
    pid and plugin-rc, each on ``samples`` random rigs (X's masses, stiffness, drive gain and
    friction). Each repeat runs it with 1 worker, then 2 (the pools started afresh each
    time, their start counted). Per repeat, with 1 worker: ``worker_overhead_ratio``, the
    median over cases (each worker's first aside, which designs the controllers) of (case
    wall time - its simulation) / its simulation, measured in the worker;
    ``sweep_overhead_ratio``, the parent's time from the first row to the last over the
    simulations of those cases, less 1 (dispatch, the rows written included). Medians with
    the spread (min, max) over ``repeats``. ``two_process_ceiling``: what two processes got
    from the machine in each repeat on the same cases, run directly in two processes at
    once (:func:`_two_process_ceiling`; below 2 when the two cores are not free, or not
    two), the most the pool's speed-up could reach.

    Parameters
    ----------
    cycles : int
        Pick-and-place cycles a case.
    samples : int
        Random rigs a controller (the sweep has ``4 * samples`` cases).
    repeats : int
        Repeats of the sweep with 1, then 2 workers.

    Returns
    -------
    dict
        ``one_worker_cases_per_s``, ``two_workers_cases_per_s``, ``two_worker_speedup``,
        ``worker_overhead_ratio``, ``sweep_overhead_ratio`` and ``two_process_ceiling``, each
        ``{"median", "min", "max"}`` over the repeats; ``per_repeat`` and the wall times.

    Raises
    ------
    RuntimeError
        If a case of the sweep is not ok.
    """
    import tempfile
    from pathlib import Path

    from ..sweep.backends import ProcessPool
    from ..sweep.run import SweepDirectory, run_sweep
    from ..sweep.spec import load_sweep

    out: dict = {"cycles": cycles, "cases": 4 * samples, "repeats": repeats}
    walls: dict[int, list[float]] = {1: [], 2: []}
    worker_ratio, sweep_ratio, ceiling = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.toml"
        path.write_text(BENCH_SWEEP.format(cycles=cycles, samples=samples))
        spec = load_sweep(path)
        for r in range(repeats):
            ceiling.append(_two_process_ceiling(spec, list(range(0, spec.n_cases, 4))))
            for workers in (1, 2):
                directory = SweepDirectory(Path(tmp) / f"{r}-{workers}", command="bench")
                directory.acquire(spec, resume=False)
                stamps: list[float] = []
                try:
                    t0 = time.perf_counter()
                    outcome = run_sweep(
                        spec,
                        directory,
                        ProcessPool(spec, workers),
                        on_row=lambda row, done, total, stamps=stamps: stamps.append(
                            time.perf_counter()
                        ),
                        plots=False,
                    )
                    walls[workers].append(time.perf_counter() - t0)
                finally:
                    directory.close()
                if outcome.status["ok"] != spec.n_cases:
                    raise RuntimeError(f"the benchmark sweep has cases not ok: {outcome.status}")
                if workers == 1:
                    t = outcome.timings[1:]  # the first case designs the controllers
                    worker_ratio.append(
                        float(np.median([(x["wall_s"] - x["loop_s"]) / x["loop_s"] for x in t]))
                    )
                    sweep_ratio.append((stamps[-1] - stamps[0]) / sum(x["loop_s"] for x in t) - 1)
    speedup = [a / b for a, b in zip(walls[1], walls[2], strict=True)]
    out.update(
        one_worker_cases_per_s=spread([out["cases"] / w for w in walls[1]]),
        two_workers_cases_per_s=spread([out["cases"] / w for w in walls[2]]),
        two_worker_speedup=spread(speedup),
        worker_overhead_ratio=spread(worker_ratio),
        sweep_overhead_ratio=spread(sweep_ratio),
        two_process_ceiling=spread(ceiling),
        per_repeat=[
            {"two_worker_speedup": a, "two_process_ceiling": b}
            for a, b in zip(speedup, ceiling, strict=True)
        ],
        one_worker_wall_s=walls[1],
        two_workers_wall_s=walls[2],
    )
    return out
