"""The local pool's processes die with the sweep that started them, however it ends.

A sweep killed outright (SIGKILL, the OOM killer) cannot stop its helpers itself; left alone,
the forkserver and the idle workers would run on, holding the sweep's stdout (so that
``gantry-sim sweep ... | cat`` never ends) and the resource tracker with them. On Linux each
asks the kernel to kill it when its parent dies (``prctl(PR_SET_PDEATHSIG, SIGKILL)``): the
forkserver when the sweep dies (this module is preloaded into it, and only there), each
worker when the forkserver dies. The resource tracker then reads the end of its pipe and
exits. Elsewhere this does nothing.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

__all__ = ["FORKSERVER_PID", "die_with_parent"]

_PR_SET_PDEATHSIG = 1


def die_with_parent(parent: int) -> None:
    """Have the kernel kill this process when its parent dies; exit at once when the parent
    (process id ``parent``) is already gone."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):  # no prctl: nothing more can be done
        return
    if os.getppid() != parent:  # it died before the request: nobody would kill us
        os._exit(1)


# Imported in the forkserver (as its preload), whose parent is the sweep.
FORKSERVER_PID = os.getpid()
die_with_parent(os.getppid())
