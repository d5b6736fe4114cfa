"""One BLAS thread for the linear algebra of design and analysis, whatever the environment.

The last bits of a LAPACK result depend on how many threads OpenBLAS (or MKL) splits it over:
a design made under ``OPENBLAS_NUM_THREADS=1`` (as Dask's nanny starts its workers) and one
made with two threads differ in their last bits, and a run amplifies that. The matrices here
are small (an observer of a few hundred states at most), so one thread costs little, and every
design, analysis and run is computed with one: the same bits whatever ``OPENBLAS_NUM_THREADS``,
``OMP_NUM_THREADS`` or ``MKL_NUM_THREADS`` say, on one machine with one set of library builds.

:func:`single_threaded` is a context manager and a decorator. It is re-entrant: only the
outermost use limits the thread pools (through threadpoolctl, about 0.6 ms) and restores them
on the way out, so nested designs cost nothing more.
"""

from __future__ import annotations

import contextlib
import functools
import sys
import threading
from collections.abc import Callable, Iterator
from typing import TypeVar

__all__ = ["single_threaded"]

F = TypeVar("F", bound=Callable)

_lock = threading.Lock()
_depth = 0
# The threadpool limiters in force, outermost first, each with whether scipy's OpenBLAS was
# loaded when it was applied.
_limited: list = []


@contextlib.contextmanager
def _one_thread(scipy: bool) -> Iterator[None]:
    """One thread for the pools loaded now; ``scipy`` loads scipy.linalg's first.

    A nested use (or another thread's) applies a further limit only when scipy's OpenBLAS was
    loaded since the last one (threadpoolctl limits the libraries loaded when it is entered),
    so a run that starts without scipy and designs a controller part-way still designs with
    one thread.
    """
    global _depth
    if scipy:
        import scipy.linalg
    with _lock:
        _depth += 1
        loaded = "scipy.linalg" in sys.modules
        if not _limited or (loaded and not _limited[-1][1]):
            from threadpoolctl import threadpool_limits

            _limited.append((threadpool_limits(limits=1), loaded))
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                # Restored only when no one (no thread, no outer block) is inside any more.
                while _limited:
                    _limited.pop()[0].restore_original_limits()


class _SingleThreaded:
    """A context manager (re-entrant: each ``with`` keeps its own exit) and a decorator."""

    def __init__(self, scipy: bool) -> None:
        self._scipy = scipy
        self._open = threading.local()

    def __enter__(self):
        cm = _one_thread(self._scipy)
        cm.__enter__()
        self._open.__dict__.setdefault("stack", []).append(cm)
        return self

    def __exit__(self, *exc):
        return self._open.stack.pop().__exit__(*exc)

    def __call__(self, func: F) -> F:
        scipy = self._scipy

        @functools.wraps(func)
        def wrapper(*args, **kwargs):
            with _one_thread(scipy):
                return func(*args, **kwargs)

        return wrapper  # type: ignore[return-value]


def single_threaded(func: F | None = None, *, scipy: bool = True):
    """Run ``func`` (as a decorator) or a ``with`` block with one BLAS/OpenMP thread.

    Parameters
    ----------
    func : callable, optional
        The function to wrap; without it, a context manager is returned.
    scipy : bool
        Load scipy.linalg (and its OpenBLAS) first, so that its pool is limited too. A run's
        loop, which needs numpy alone, passes False; a design that loads scipy inside it is
        limited again then.

    Examples
    --------
    >>> from controllers.threads import single_threaded
    >>> with single_threaded():
    ...     pass
    """
    made = _SingleThreaded(scipy)
    return made if func is None else made(func)
