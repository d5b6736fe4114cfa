"""Where a sweep's cases run: a local process pool (the default) or a Dask cluster.

Both call ``on_result(row, timings)`` in the calling process as each case finishes, in the
order they finish; a case's row does not depend on where it ran.

:class:`ProcessPool`: one single-worker ``concurrent.futures.ProcessPoolExecutor`` per worker
(the ``forkserver`` start method, the worker module preloaded in the server, so that a worker
starts in milliseconds), each given one case at a time, so that a worker process that dies
(killed, ``os._exit``, a crash in C) is known to have died running that case: its executor is
replaced by a new one, and the case is run once more on another worker; if that one dies too,
the case's row is ``failed``. SIGINT is ignored by the workers (a terminal sends it to the
whole process group): the parent handles it, and stops them.

:class:`DaskCluster`: the same cases as tasks of a ``dask.distributed`` cluster: an existing
scheduler (``tcp://HOST:PORT``) or a :class:`distributed.LocalCluster` of N worker processes
started here (``local:N``). A task whose worker dies is rescheduled by the scheduler up to its
``distributed.scheduler.allowed-failures`` (set to 1 for ``local:N``; for a scheduler of your
own, start it with ``DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES=1``), then fails with
``KilledWorker``: the row is ``failed``.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import re
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import NamedTuple

from ..output.rundir import SignalInterrupt
from .results import case_row

__all__ = [
    "CONNECT_TIMEOUT_S",
    "BackendError",
    "DaskCluster",
    "ProcessPool",
    "failed_row",
    "parse_scheduler",
    "probe_scheduler",
    "require_dask",
    "without_main",
    "worker_context",
]

CONNECT_TIMEOUT_S = 6  # a scheduler that cannot be reached is reported within 10 s

OnResult = Callable[[dict, dict], None]


class Attempt(NamedTuple):
    """A case waiting for a worker of the local pool."""

    case: int  # its index
    attempt: int  # 1, or 2 once retried after its worker died
    died_on: int | None  # the slot whose worker died on it (retried on another), or None


class BackendError(RuntimeError):
    """The backend cannot run the sweep (a scheduler that cannot be reached, Dask missing)."""


def failed_row(spec, index: int, message: str) -> dict:
    return case_row(spec, spec.case(index), "failed", {}, 0.0, message)


def _no_timings() -> dict:
    return {"setup_s": 0.0, "loop_s": 0.0, "wall_s": 0.0}


@contextlib.contextmanager
def without_main():
    """Worker processes started in this block do not re-run the parent's ``__main__`` (as
    multiprocessing does, which fails for a script read from stdin and runs a script without
    a ``__main__`` guard again): the cases need only ``gantry_sim``."""
    main = sys.modules.get("__main__")
    saved = {k: main.__dict__[k] for k in ("__file__", "__spec__") if k in main.__dict__}
    try:
        main.__dict__.pop("__file__", None)
        main.__spec__ = None
        yield
    finally:
        main.__dict__.pop("__spec__", None)
        main.__dict__.update(saved)


def worker_context():
    ctx = multiprocessing.get_context("forkserver")
    # The lifeline first: the forkserver dies with the sweep (gantry_sim.sweep.lifeline).
    ctx.set_forkserver_preload(["gantry_sim.sweep.lifeline", "gantry_sim.sweep.worker"])
    return ctx


class ProcessPool:
    """``workers`` local worker processes, each running one case at a time."""

    def __init__(self, spec, workers: int) -> None:
        if workers < 1:
            raise ValueError(f"workers must be at least 1; got {workers}")
        self.spec = spec
        self.workers = workers
        self._ctx = worker_context()
        self._slots: list[ProcessPoolExecutor | None] = []
        self._procs: list = []

    @property
    def description(self) -> str:
        return f"local process pool of {self.workers} worker{'s' * (self.workers != 1)}"

    def connect(self) -> None:
        """Nothing to reach: the workers start with their first case."""

    def _executor(self) -> ProcessPoolExecutor:
        from .worker import pool_init

        return ProcessPoolExecutor(
            max_workers=1,
            mp_context=self._ctx,
            initializer=pool_init,
            initargs=(self.spec, list(sys.path), os.getcwd()),
        )

    def run(self, todo: Sequence[int], on_result: OnResult) -> None:
        from .worker import pool_case

        n = min(self.workers, max(1, len(todo)))
        self._slots = [self._executor() for _ in range(n)]
        self._procs = [None] * n
        queue = deque(Attempt(i, 1, None) for i in todo)
        running: dict = {}  # future -> (slot, case, attempt)
        idle = list(range(n))
        while queue or running:
            for slot in list(idle):
                item = next((q for q in queue if n == 1 or q.died_on != slot), None)
                if item is None:
                    continue
                queue.remove(item)
                i, attempt, _ = item
                ex = self._slots[slot]
                try:
                    with without_main():  # a worker process starts with its first case
                        future = ex.submit(pool_case, i)
                except BrokenProcessPool:  # its worker died between cases (the OOM killer)
                    self._replace(slot)
                    ex = self._slots[slot]
                    with without_main():
                        future = ex.submit(pool_case, i)
                if self._procs[slot] is None:
                    self._procs[slot] = next(iter(getattr(ex, "_processes", {}).values()), None)
                running[future] = (slot, i, attempt)
                idle.remove(slot)
            done, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for future in done:
                slot, i, attempt = running.pop(future)
                idle.append(slot)
                try:
                    row, timings = future.result()
                except BrokenProcessPool:
                    code = self._replace(slot)
                    died = f"the worker process running it died ({_exit_text(code)})"
                    if attempt == 1:
                        queue.appendleft(Attempt(i, 2, slot))
                    else:
                        on_result(failed_row(self.spec, i, f"{died}, twice"), _no_timings())
                    continue
                except BaseException as exc:  # the row could not come back (pickling)
                    if isinstance(exc, SignalInterrupt):
                        raise
                    row = case_row(
                        self.spec,
                        self.spec.case(i),
                        "error",
                        {},
                        0.0,
                        f"{type(exc).__name__}: {exc}",
                    )
                    timings = _no_timings()
                on_result(row, timings)
            idle.sort()

    def _replace(self, slot: int) -> int | None:
        """Replace the broken executor of ``slot``; the exit code of its process."""
        proc = self._procs[slot]
        code = None
        if proc is not None:
            proc.join(2)
            code = proc.exitcode
        with contextlib.suppress(Exception):
            self._slots[slot].shutdown(wait=False, cancel_futures=True)
        self._slots[slot] = self._executor()
        self._procs[slot] = None
        return code

    def close(self) -> None:
        """Stop every worker now (running cases are abandoned)."""
        procs = [p for p in self._procs if p is not None]
        for ex in self._slots:
            if ex is None:
                continue
            procs += [p for p in getattr(ex, "_processes", {}).values() if p not in procs]
        for p in procs:
            with contextlib.suppress(Exception):
                p.terminate()
        for ex in self._slots:
            with contextlib.suppress(Exception):
                ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            with contextlib.suppress(Exception):
                p.join(2)
                if p.is_alive():
                    p.kill()
                    p.join(1)
        self._slots, self._procs = [], []


def _exit_text(code: int | None) -> str:
    if code is None:
        return "exit status unknown"
    if code < 0:
        import signal

        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


_ADDRESS = re.compile(r"tcp://(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+):(?P<port>[0-9]{1,5})")
SCHEDULER_RULE = "tcp://HOST:PORT (a running Dask scheduler) or local:N (N local workers)"


def parse_scheduler(text: str) -> tuple[str | None, int | None]:
    """``local:N`` -> (None, N); ``tcp://HOST:PORT`` -> (it, None). Raises ValueError naming
    the rule (at once: a malformed address never reaches Dask)."""
    if text.startswith("local:"):
        n = text.removeprefix("local:")
        if not n.isdigit() or int(n) < 1:
            raise ValueError(f"--scheduler local:N needs N, a whole number >= 1; got {text!r}")
        return None, int(n)
    match = _ADDRESS.fullmatch(text)
    if match is None or not 1 <= int(match["port"]) <= 65535:
        why = ""
        if match is not None:
            why = f" (PORT {match['port']} is not in 1..65535)"
        elif text.startswith("tcp://"):
            why = " (HOST and PORT missing)" if text == "tcp://" else " (HOST:PORT malformed)"
        raise ValueError(f"--scheduler must be {SCHEDULER_RULE}; got {text!r}{why}")
    return text, None


def require_dask() -> None:
    """Raise ImportError with the fix when dask or distributed cannot be imported."""
    try:
        import dask  # noqa: F401
        import distributed  # noqa: F401
    except ImportError as exc:
        raise ImportError(
            f"--scheduler needs dask and distributed, which cannot be imported ({exc}); "
            'install the cluster extra: python -m pip install -e ".[cluster]"'
        ) from None


async def _probe(address: str, timeout: float, state: dict) -> dict:
    """Connect to ``address`` and ask its identity, as a Dask client would; raises on any
    failure, ``state["stage"]`` saying how far it got (the caller bounds the whole with a
    deadline: Dask's handshake itself waits for ever on a server that accepts the connection
    and never answers)."""
    from distributed.comm import connect

    comm = await connect(address, timeout=timeout)
    state["stage"] = "identity"
    try:
        await comm.write({"op": "identity", "reply": True})
        reply = await comm.read()
    finally:
        comm.abort()
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        raise BackendError(f"it answers {_short(reply)}")
    return reply


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def probe_scheduler(address: str, timeout: float) -> dict:
    """The identity of the Dask scheduler at ``address`` within ``timeout`` seconds; raises
    BackendError saying why it cannot be reached (whatever the failure: refused, no answer,
    an answer that is not a scheduler's)."""
    import asyncio

    state = {"stage": "connect"}
    try:
        # Dask's connect retries until its own timeout, a little before the deadline.
        probe = _probe(address, max(0.5, timeout - 0.5), state)
        with _quiet_distributed():  # its warnings on the way repeat what the error says
            return asyncio.run(asyncio.wait_for(probe, timeout))
    except Exception as exc:
        if isinstance(exc, (TimeoutError, asyncio.TimeoutError)):
            # Dask's connect gives up on a connection by itself before the deadline: this
            # is a connection made, then no answer (an HTTP server, say).
            why = (
                "something accepts connections there but gives no answer of a Dask scheduler "
                f"within {timeout:g} s"
            )
        elif state["stage"] == "connect" and isinstance(exc, OSError):
            why = _exc_text(exc)  # refused, no such host, timed out trying to connect
        elif isinstance(exc, BackendError):
            why = f"something answers there, but not as a Dask scheduler: {exc}"
        else:
            why = f"something answers there, but not as a Dask scheduler ({_exc_text(exc)})"
        raise BackendError(f"cannot reach the Dask scheduler at {address}: {why}") from None


def _exc_text(exc: BaseException) -> str:
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


@contextlib.contextmanager
def _quiet_distributed():
    """The distributed loggers say nothing while the block runs (a failure path: its
    warnings about a connection that failed repeat what the error says)."""
    import logging

    loggers = [logging.getLogger(n) for n in ("distributed", "tornado", "asyncio")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels, strict=True):
            lg.setLevel(level)


def _discard_client(exc: BaseException) -> None:
    """A ``distributed.Client`` whose constructor raised is still alive in the traceback:
    when collected, its ``__del__`` closes it, which blocks for 12 s and prints a
    TimeoutError ("Exception ignored in Client.__del__"). Stop its event loop now and make its
    ``__del__`` a no-op (best effort)."""
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover
        return
    tb = exc.__traceback__
    while tb is not None:
        obj = tb.tb_frame.f_locals.get("self")
        if isinstance(obj, Client):
            with contextlib.suppress(Exception):
                obj._loop_runner.stop()
            with contextlib.suppress(Exception):
                obj._Client__loop = None  # Client.__del__: "failed early, nothing to do"
        tb = tb.tb_next


class DaskCluster:
    """The cases as tasks of a Dask distributed cluster: ``address`` (a running scheduler) or
    ``local_workers`` worker processes started here."""

    def __init__(self, spec, *, address: str | None = None, local_workers: int | None = None):
        if (address is None) == (local_workers is None):
            raise ValueError("give a scheduler address or a number of local workers")
        self.spec = spec
        self.address = address
        self.local_workers = local_workers
        self._cluster = None
        self._client = None
        # Local workers take this process's import path (plug-ins on it, as for the pool).
        self._paths = list(sys.path) if local_workers is not None else None

    @property
    def description(self) -> str:
        if self.local_workers is not None:
            return f"Dask LocalCluster of {self.local_workers} worker processes"
        return f"Dask cluster at {self.address}"

    def connect(self) -> None:
        """Start the local cluster or reach the scheduler (within :data:`CONNECT_TIMEOUT_S`:
        its identity asked first, under a deadline, then the client connected with what is
        left of it); raises BackendError, every client and cluster started here closed."""
        try:
            require_dask()
        except ImportError as exc:
            raise BackendError(str(exc)) from None
        import logging

        import dask
        import distributed

        settings = {
            "distributed.scheduler.allowed-failures": 1,
            "distributed.scheduler.worker-saturation": 1.0,
            "distributed.comm.timeouts.connect": f"{CONNECT_TIMEOUT_S}s",
        }
        deadline = time.monotonic() + CONNECT_TIMEOUT_S
        address = self.address
        with dask.config.set(settings):
            try:
                if self.local_workers is not None:
                    self._cluster = distributed.LocalCluster(
                        n_workers=self.local_workers,
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address=":0",  # any free port: never "8787 in use"
                        silence_logs=logging.CRITICAL,
                    )
                    address = self._cluster.scheduler_address
                    left = CONNECT_TIMEOUT_S
                else:
                    probe_scheduler(address, CONNECT_TIMEOUT_S)
                    left = max(1.0, deadline - time.monotonic())
                # Its constructor asks the scheduler's identity within the timeout too.
                self._client = distributed.Client(address, timeout=left, set_as_default=False)
            except BackendError:
                self.close(quiet=True)
                raise
            except Exception as exc:
                _discard_client(exc)
                self.close(quiet=True)
                what = (
                    f"cannot reach the Dask scheduler at {address}"
                    if self.local_workers is None
                    else f"cannot start the Dask cluster ({self.description})"
                )
                raise BackendError(f"{what}: {_exc_text(exc)}") from None

    def run(self, todo: Sequence[int], on_result: OnResult) -> None:
        from distributed import as_completed
        from distributed.scheduler import KilledWorker

        from .worker import dask_case

        client = self._client
        spec = self.spec  # in each task (a few kB): scattered data dies with its workers
        threads = max(1, sum(client.nthreads().values()))
        limit = 2 * threads
        tag = self.spec.digest[:12]
        pending = deque(todo)
        cases: dict = {}

        def submit():
            i = pending.popleft()
            future = client.submit(
                dask_case, spec, i, self._paths, key=f"gantry-sweep-{tag}-case-{i}"
            )
            cases[future] = i
            return future

        first = [submit() for _ in range(min(limit, len(pending)))]
        flow = as_completed(first, loop=client.loop)
        for future in flow:
            i = cases.pop(future)
            try:
                row, timings = future.result()
            except KilledWorker as exc:
                last = getattr(getattr(exc, "last_worker", None), "address", "?")
                died = f"the worker process running it died, {exc.allowed_failures + 1} times"
                row = failed_row(self.spec, i, f"{died} (Dask KilledWorker; last on {last})")
                timings = _no_timings()
            except Exception as exc:
                # A case catches its own faults: this is the cluster's (the scheduler lost,
                # the task cancelled). The sweep stops; its rows so far are kept.
                raise BackendError(
                    f"the Dask cluster ({self.description}) stopped running the cases: "
                    f"{type(exc).__name__}: {exc}; --resume runs the rest"
                ) from exc
            future.release()
            on_result(row, timings)
            if pending:
                flow.add(submit())

    def close(self, *, quiet: bool = False) -> None:
        """Close the client and the local cluster started here (``quiet``: the distributed
        loggers silenced meanwhile, for a failure path)."""
        client, cluster = self._client, self._cluster
        self._client = self._cluster = None
        with _quiet_distributed() if quiet else contextlib.nullcontext():
            if client is not None:
                with contextlib.suppress(Exception):
                    client.close(timeout=5)
            if cluster is not None:
                with contextlib.suppress(Exception):
                    cluster.close(timeout=10)
