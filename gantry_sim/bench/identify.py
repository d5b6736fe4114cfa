"""The identification's benchmark: the wall time of a full three-axis identification."""

from __future__ import annotations

import time

import numpy as np

__all__ = ["bench_identify"]


def bench_identify(*, repeats: int = 1, split: bool = True) -> dict:
    """Wall time of a full three-axis identification as ``gantry-sim identify`` makes it (the
    three axes' sine tests at once, each axis's order chosen, its fit and discretization),
    its median and spread over ``repeats``, split into the tests and the fits; and the tests
    stepped in one thread against the default threads
    (:func:`gantry_sim.identification.sine_test.stream_threads`), as the median of each
    repeat's ratio.

    Parameters
    ----------
    repeats : int
        Repeats of the identification.
    split : bool
        Also time the tests, the fits and the tests in one thread apart (False: the
        identification alone, and those figures None).

    Returns
    -------
    dict
        ``identify_all_wall_s`` with its spread, ``sine_tests_s``, ``order_selection_s``
        (medians, s), ``threads``, ``one_thread_over_threads`` with its spread, and each
        axis's identified ``orders`` (poles, zeros) and ``fit_error``.
    """
    from ..identification.fit import select_order
    from ..identification.sine_test import (
        estimate_frequency_responses,
        identify_axes,
        stream_threads,
    )
    from ..rig.mjcf import AXES
    from ..rig.physics import GantryPhysics

    physics = GantryPhysics()
    walls, tests, fits, ratios = [], [], [], []
    results = {}
    for _ in range(repeats):
        t0 = time.perf_counter()
        results = identify_axes(AXES, physics=physics)
        walls.append(time.perf_counter() - t0)
        if not split:
            continue
        t0 = time.perf_counter()
        frfs = estimate_frequency_responses(AXES, physics=physics)
        tests.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        estimate_frequency_responses(AXES, physics=physics, threads=1)
        ratios.append((time.perf_counter() - t0) / tests[-1])
        t0 = time.perf_counter()
        for frf in frfs.values():
            select_order(frf.freq_hz, frf.response, sample_rate=frf.sample_rate, std=frf.std)
        fits.append(time.perf_counter() - t0)
    return {
        "identify_all_wall_s": float(np.median(walls)),
        "identify_all_wall_spread_s": [min(walls), max(walls)],
        "sine_tests_s": float(np.median(tests)) if split else None,
        "order_selection_s": float(np.median(fits)) if split else None,
        "threads": stream_threads(),
        "one_thread_over_threads": float(np.median(ratios)) if split else None,
        "one_thread_over_threads_spread": [min(ratios), max(ratios)] if split else None,
        "repeats": repeats,
        "orders": {
            a: [r.provenance["orders"]["poles"], r.provenance["orders"]["zeros"]]
            for a, r in results.items()
        },
        "fit_error": {a: r.provenance["fit_error"] for a, r in results.items()},
    }
