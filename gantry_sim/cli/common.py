"""What the commands share: exit codes, signal handling, messages."""

from __future__ import annotations

import contextlib
import signal
import sys
from collections.abc import Iterator

from ..output.rundir import RECEIVED, SignalInterrupt, defer_signal, signals_deferred

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_FAULT",
    "EXIT_SIGNAL",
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
