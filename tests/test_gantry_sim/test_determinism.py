"""The same bits whatever the number of BLAS threads (controllers.threads): a run's series
and a design's gains, computed in fresh processes under OPENBLAS_NUM_THREADS, OMP_NUM_THREADS
and MKL_NUM_THREADS = 1 and 2. Before the designs were pinned to one thread, the gains
differed in their last bits between 1 and 2 threads and a 3-cycle run's series.f64 from its
145th byte."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys

import numpy as np
import pytest

from controllers.threads import single_threaded

GAINS = """
import hashlib, numpy as np
from gantry_sim import default_controllers
h = hashlib.sha256()
for axis, c in sorted(default_controllers().items()):
    for name in ("state_feedback_gain", "observer_gain", "implemented_gain"):
        h.update(np.ascontiguousarray(getattr(c.design, name)).tobytes())
print(h.hexdigest())
"""


def _env(threads: int) -> dict:
    env = dict(os.environ)
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env[name] = str(threads)
    return env


def test_designs_are_the_same_bits_with_one_and_two_blas_threads():
    digests = {
        t: subprocess.run(
            [sys.executable, "-c", GAINS], env=_env(t), capture_output=True, text=True, check=True
        ).stdout.strip()
        for t in (1, 2)
    }
    assert len(digests[1]) == 64 and digests[1] == digests[2]


def test_a_run_is_the_same_bits_with_one_and_two_blas_threads(tmp_path):
    digests = {}
    for t in (1, 2):
        out = tmp_path / f"threads-{t}"
        subprocess.run(
            [
                sys.executable,
                "-m",
                "gantry_sim",
                "run",
                "pick-and-place",
                "--cycles",
                "2",
                "--out",
                str(out),
            ],
            env=_env(t),
            capture_output=True,
            text=True,
            check=True,
        )
        digests[t] = hashlib.sha256((out / "series.f64").read_bytes()).hexdigest()
    assert digests[1] == digests[2]


def test_single_threaded_limits_every_pool_and_restores_them():
    threadpoolctl = pytest.importorskip("threadpoolctl")
    import scipy.linalg  # noqa: F401  (its OpenBLAS, limited too)

    before = [p["num_threads"] for p in threadpoolctl.threadpool_info()]
    with single_threaded():
        inside = [p["num_threads"] for p in threadpoolctl.threadpool_info()]
        with single_threaded():  # re-entrant
            nested = [p["num_threads"] for p in threadpoolctl.threadpool_info()]
        after_nested = [p["num_threads"] for p in threadpoolctl.threadpool_info()]
    assert inside == nested == after_nested == [1] * len(before)
    assert [p["num_threads"] for p in threadpoolctl.threadpool_info()] == before


def test_single_threaded_keeps_results_and_exceptions():
    @single_threaded
    def solve(a, b):
        return np.linalg.solve(a, b)

    a = np.array([[2.0, 1.0], [1.0, 3.0]])
    assert solve(a, np.array([3.0, 5.0])) == pytest.approx([0.8, 1.4], rel=1e-15)
    with pytest.raises(np.linalg.LinAlgError):
        solve(np.zeros((2, 2)), np.ones(2))


LOADS = """
import sys
from controllers.threads import single_threaded
import threadpoolctl

@single_threaded(scipy=False)
def loaded():
    return "scipy.linalg" in sys.modules

print(loaded())
with single_threaded(scipy=False):
    print("scipy.linalg" in sys.modules)
{use}
    print("scipy.linalg" in sys.modules,
          {{p["num_threads"] for p in threadpoolctl.threadpool_info()}} == {{1}})
{after}
"""
USES = {
    "with": ("with single_threaded():", ""),
    "with scipy=True": ("with single_threaded(scipy=True):", ""),
    "decorator": ("@single_threaded\ndef limited():", "limited()"),
}


def _thread_counts():
    import threadpoolctl

    return {p["num_threads"] for p in threadpoolctl.threadpool_info()}


def _inside(use):
    """The pools' thread counts inside one use of single_threaded, in this process."""
    if use == "decorator":
        return single_threaded(_thread_counts)()
    with single_threaded() if use == "with" else single_threaded(scipy=True):
        return _thread_counts()


@pytest.mark.parametrize("use", sorted(USES))
def test_single_threaded_loads_scipy_first_unless_told_not_to(use):
    # Here and in a fresh process: one thread inside; scipy=False leaves scipy unloaded (a
    # run's loop needs numpy only), the default loads scipy.linalg first, so that its
    # OpenBLAS is limited too.
    pytest.importorskip("threadpoolctl")
    assert _inside(use) == {1}
    code = LOADS.format(use=USES[use][0], after=USES[use][1])
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    assert out == ["False", "False", "True", "True"]


def test_one_single_threaded_object_can_be_entered_again_inside_itself():
    threadpoolctl = pytest.importorskip("threadpoolctl")
    import scipy.linalg  # noqa: F401

    before = [p["num_threads"] for p in threadpoolctl.threadpool_info()]
    limit = single_threaded()
    with limit as outer:
        with limit as inner:
            assert inner is outer is limit
        assert [p["num_threads"] for p in threadpoolctl.threadpool_info()] == [1] * len(before)
    assert [p["num_threads"] for p in threadpoolctl.threadpool_info()] == before

    @single_threaded(scipy=False)
    def threads():
        """Its docstring."""
        return [p["num_threads"] for p in threadpoolctl.threadpool_info()]

    assert threads() == [1] * len(before) and threads.__name__ == "threads"
    assert [p["num_threads"] for p in threadpoolctl.threadpool_info()] == before
