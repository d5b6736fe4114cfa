"""What the commands share: exit codes, signal handling, messages."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Iterator
from pathlib import Path

from ..output.rundir import RECEIVED, SignalInterrupt, defer_signal, signals_deferred

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_FAULT",
    "EXIT_SIGNAL",
    "check_out_dir",
    "fail",
    "interrupt_exit",
    "signal_received",
    "signals_deferred",
]

EXIT_FAULT = 1  # a run fault, an unstable design, a failed write
EXIT_BAD_INPUT = 2
EXIT_SIGNAL = {"SIGINT": 130, "SIGTERM": 143}


def fail(command: str, message: str, code: int = EXIT_BAD_INPUT) -> int:
    """Print ``gantry-sim COMMAND: message`` on stderr and return ``code``."""
    print(f"gantry-sim {command}: {message}", file=sys.stderr)
    return code


def check_out_dir(out: Path, what: str = "metrics.json") -> str | None:
    """Why ``out`` cannot take a command's ``what`` (a study's metrics.json, the bench's
    bench.json, the identified models), or None (it is then a writable directory): not a
    directory, a run's or a sweep's directory, or not writable."""
    if out.exists() and not out.is_dir():
        return f"--out {out} is not a directory"
    for other in ("status.json", "sweep.json"):
        if (out / other).exists():
            return (
                f"--out {out} holds a gantry-sim {'run' if other == 'status.json' else 'sweep'} "
                f"({other}); {what} would be written there: give another directory"
            )
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        return f"cannot write into --out {out}: {exc.strerror or exc}"
    return None


_received: list[str] = RECEIVED


def signal_received() -> str | None:
    """The first of SIGINT and SIGTERM received inside :func:`interrupt_exit`, or None."""
    return _received[0] if _received else None


@contextlib.contextmanager
def interrupt_exit() -> Iterator[list[str]]:
    """SIGINT and SIGTERM raise KeyboardInterrupt (:class:`SignalInterrupt`) while the block
    runs; the list it yields holds the names of the signals received (to choose exit 130 or
    143)."""
    received = _received
    received.clear()

    def on_signal(signum, frame):
        name = signal.Signals(signum).name
        received.append(name)
        if not defer_signal(name):
            raise SignalInterrupt

    try:
        previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread: leave the handlers alone
        previous = {}
    try:
        yield received
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
