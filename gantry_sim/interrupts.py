"""The interrupt a signal raises, told apart from one that user code raises itself.

It lives at the package's top so that every layer can tell the two apart (a plug-in's own
KeyboardInterrupt is that plug-in's fault; a signal's is the user's request to stop) without
importing anything heavy: the command line imports it before MuJoCo or numpy.
"""

from __future__ import annotations

import signal

__all__ = ["EARLY_SIGNALS", "SignalInterrupt", "console_entry", "record_early_signals"]

# The signals (names) that came before the command line's own handlers were in place: while
# the interpreter imported the command line. gantry_sim.cli.main ends with their exit code.
EARLY_SIGNALS: list[str] = []


class SignalInterrupt(KeyboardInterrupt):
    """The KeyboardInterrupt that SIGINT or SIGTERM raises under the command line's handler
    (:func:`gantry_sim.cli.common.interrupt_exit`): told apart from a KeyboardInterrupt that
    user code (a plug-in controller) raises itself, which is that code's fault."""


def _record(signum, frame) -> None:
    EARLY_SIGNALS.append(signal.Signals(signum).name)


def record_early_signals() -> None:
    """Until :func:`gantry_sim.cli.main` installs its handlers, record SIGINT and SIGTERM
    instead of dying of them (or printing a KeyboardInterrupt's traceback) in the imports; a
    signal the process ignores stays ignored. Only the ``gantry-sim`` command calls this."""
    for s in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(s) is not signal.SIG_IGN:
            try:
                signal.signal(s, _record)
            except ValueError:  # not the main thread: handlers are the main thread's
                return


def console_entry() -> None:
    """The ``gantry-sim`` console script: the early handlers, then the command line
    (:func:`gantry_sim.cli.entry`)."""
    record_early_signals()
    from .cli import entry

    entry()
