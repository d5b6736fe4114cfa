"""Robustness sweeps: ``gantry-sim sweep SWEEP.toml``, a grid of scenario settings times
Monte Carlo rigs, run on every core or on a Dask cluster.

The spec (:mod:`.spec`; its parameters, distributions, grid and checks in :mod:`.parameters`,
:mod:`.distributions`, :mod:`.grid`, :mod:`.checks`), the cases run in worker processes that
reuse the compiled model and the controllers (:mod:`.worker`), the backends
(:mod:`.backends`: a local process pool, Dask), the sweep's directory, results and
statistics (:mod:`.run`, :mod:`.results`), the plots (:mod:`.plots`) and the worst cases
re-run with a recording (:mod:`.record`). Names import on first use.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "PARAMETERS": "gantry_sim.sweep.spec",
    "SweepError": "gantry_sim.sweep.spec",
    "SweepSpec": "gantry_sim.sweep.spec",
    "load_sweep": "gantry_sim.sweep.spec",
    "CaseRunner": "gantry_sim.sweep.worker",
    "DaskCluster": "gantry_sim.sweep.backends",
    "ProcessPool": "gantry_sim.sweep.backends",
    "SweepDirectory": "gantry_sim.sweep.run",
    "run_sweep": "gantry_sim.sweep.run",
    "read_results": "gantry_sim.sweep.results",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'gantry_sim.sweep' has no attribute {name!r}")
