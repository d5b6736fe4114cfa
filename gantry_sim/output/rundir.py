"""A run's output directory: held by one live run at a time, telling truthfully what it holds.

At start a run takes the directory's lock (``.lock``, an ``flock`` the kernel releases when the
process ends, however it ends), removes the files an earlier run left there, and writes
``status.json`` with state ``running`` and its process id. It streams its files as it goes and
ends by writing ``summary.json`` and ``status.json`` with state ``complete`` or ``stopped``. A
run killed outright leaves ``status.json`` saying ``running`` with the id of a process that no
longer exists: :func:`read_status` reports it as ``killed``. Every file is written under a
unique temporary name in its directory and renamed into place when complete.
"""

from __future__ import annotations

import contextlib
import datetime
import fcntl
import json
import os
import signal
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

from ..interrupts import SignalInterrupt

__all__ = [
    "RUN_FILES",
    "RunDirectory",
    "RunDirectoryError",
    "SignalInterrupt",
    "atomic_write_bytes",
    "atomic_write_json",
    "check_outputs",
    "defer_signal",
    "read_status",
    "signals_deferred",
]

STATUS = "status.json"
SUMMARY = "summary.json"
LOCK = ".lock"
# The files a run writes in its directory (besides the lock); an earlier run's are removed.
RUN_FILES = (
    STATUS,
    SUMMARY,
    "cycles.jsonl",
    "events.jsonl",
    "series.f64",
    "series.json",
)


def _file_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


_FILE_MODE = _file_mode()


# The signals the command line's handler received (gantry_sim.cli.common.interrupt_exit), by
# name: what a step that finished whole despite one (a run's last cycle) tells its caller by.
RECEIVED: list[str] = []
_deferring = [0]  # blocks of signals_deferred open in this process
_pending: list[str] = []  # signals received meanwhile, by name


def defer_signal(name: str) -> bool:
    """For a signal handler: whether the signal ``name`` must wait (a block of
    :func:`signals_deferred` is open); it is then remembered and raised at the block's end."""
    if _deferring[0]:
        _pending.append(name)
        return True
    return False


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """SIGINT and SIGTERM wait until the block is done (then arrive as usual).

    Two means, since neither suffices alone: the signals are blocked in the calling thread
    (under Python's default handlers), and a handler that asks :func:`defer_signal` (the
    command line's) keeps them for the block's end: once other threads exist (a process
    pool's, Dask's, the recording's), the kernel delivers a blocked signal to one of them, and
    Python runs its handler in the main thread all the same. At the end of the outermost block
    a signal kept meanwhile raises :class:`SignalInterrupt`."""
    signals = {signal.SIGINT, signal.SIGTERM}
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, signals)
    _deferring[0] += 1
    try:
        yield
    finally:
        _deferring[0] -= 1
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
        if not _deferring[0] and _pending:
            _pending.clear()
            raise SignalInterrupt


class RunDirectoryError(RuntimeError):
    """The directory cannot be used for this run; the message says why."""


def atomic_write_bytes(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a unique temporary file in the same directory,
    renamed into place once written and synced: a failure leaves no half file at ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, _FILE_MODE)  # mkstemp makes 0600; a result file is as any other file
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def atomic_write_json(path: Path, data: dict) -> Path:
    """``data`` as indented JSON (no NaN or infinity: they raise ValueError), atomically."""
    text = json.dumps(data, indent=2, allow_nan=False) + "\n"
    return atomic_write_bytes(path, text.encode("utf-8"))


def read_status(directory: Path) -> dict | None:
    """The directory's ``status.json``, with ``state`` ``killed`` when it says ``running`` but
    no live process holds the directory; None when there is none."""
    directory = Path(directory)
    try:
        status = json.loads((directory / STATUS).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if status.get("state") == "running" and not _held(directory):
        status = {**status, "state": "killed"}
    return status


def _held(directory: Path) -> bool:
    """Whether a live process holds the directory's lock."""
    try:
        fd = os.open(directory / LOCK, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)
    return False


class RunDirectory:
    """The output directory of one run; use as a context manager (or :meth:`open` and
    :meth:`close`).

    Parameters
    ----------
    path : directory to hold the run's files (created).
    command : what the run is, for the status and for a second run refused meanwhile.
    """

    def __init__(self, path: str | Path, *, command: str) -> None:
        self.path = Path(path)
        self.command = command
        self._lock_fd: int | None = None
        self.started = ""
        self.finished = False  # the summary and the final status are written

    def file(self, name: str) -> Path:
        return self.path / name

    def open(self) -> RunDirectory:
        """Take the lock, clear an earlier run's files, mark the directory as running.

        Raises RunDirectoryError when another live run holds the directory (naming it) or the
        directory cannot be created or written.
        """
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise RunDirectoryError(
                f"cannot use {self.path} as the output directory: {exc}"
            ) from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            holder = read_status(self.path) or {}
            raise RunDirectoryError(
                f"{self.path} is held by a live run: pid {holder.get('pid', '?')}, "
                f"{holder.get('command', '?')!r}, started {holder.get('started', '?')}; "
                "wait for it or choose another --out"
            ) from None
        self._lock_fd = fd
        try:
            for name in RUN_FILES:
                with contextlib.suppress(FileNotFoundError):
                    (self.path / name).unlink()
            self.started = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
            self._status("running")
        except OSError as exc:
            self.close()
            raise RunDirectoryError(f"cannot write into {self.path}: {exc}") from exc
        return self

    def _status(self, state: str, **extra) -> None:
        atomic_write_json(
            self.path / STATUS,
            {
                "state": state,
                "pid": os.getpid(),
                "command": self.command,
                "started": self.started,
                "python": sys.executable,
                **extra,
            },
        )

    def finish(self, summary: dict) -> Path:
        """Write ``summary.json``, then the status ``complete`` or ``stopped`` (from the
        summary's ``complete``). Raises OSError or ValueError when the summary cannot be
        written; the status then says ``stopped`` with the reason, if it can be written."""
        try:
            path = atomic_write_json(self.path / SUMMARY, summary)
        except (OSError, ValueError) as exc:
            try:
                self._status("stopped", reason=f"the summary could not be written: {exc}")
            except OSError:  # a full disk: rather no status than one saying running
                with contextlib.suppress(OSError):
                    (self.path / STATUS).unlink()
            raise
        state = "complete" if summary.get("complete") else "stopped"
        self._status(state, reason=summary.get("stopped"))
        self.finished = True
        return path

    def close(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)  # releases the flock
            self._lock_fd = None

    def __enter__(self) -> RunDirectory:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()


def same_file(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` are the same file (or would be, when one does not exist)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


_same = same_file


def check_outputs(out: Path, *, rrd: Path | None, inputs=()) -> None:
    """Refuse, before anything runs, an output that would overwrite an input of the run or
    another of its outputs, and outputs that are not plain files or directories. Raises
    ValueError naming the path and the rule."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a directory")
    sweep = [n for n in ("sweep.json", "results.csv") if (out / n).exists()]
    if sweep:
        raise ValueError(
            f"--out {out} holds a sweep ({', '.join(sweep)}); a run would replace its "
            "status.json: choose another --out"
        )
    outputs = [out / name for name in (*RUN_FILES, LOCK)]
    for path in inputs:
        path = Path(path)
        for o in outputs:
            if _same(path, o):
                raise ValueError(f"input {path} is the run's output {o.name} in --out {out}")
    if rrd is None:
        return
    rrd = Path(rrd)
    if rrd.exists() and not rrd.is_file():
        raise ValueError(f"--rrd {rrd} exists and is not a regular file")
    if rrd.name in ("", ".", ".."):
        raise ValueError(f"--rrd {rrd} is not a file name")
    if _same(rrd, out):
        raise ValueError(f"--rrd {rrd} is the output directory")
    for path in inputs:
        if _same(rrd, Path(path)):
            raise ValueError(f"--rrd {rrd} is an input of the run; it would be overwritten")
    for o in outputs:
        if _same(rrd, o):
            raise ValueError(f"--rrd {rrd} is the run's own {o.name}; choose another file")
