"""The interrupt a signal raises, told apart from one that user code raises itself.

It lives at the package's top so that every layer can tell the two apart (a plug-in's own
KeyboardInterrupt is that plug-in's fault; a signal's is the user's request to stop) without
importing anything heavy: the command line imports it before MuJoCo or numpy.
"""

from __future__ import annotations

__all__ = ["SignalInterrupt"]


class SignalInterrupt(KeyboardInterrupt):
    """The KeyboardInterrupt that SIGINT or SIGTERM raises under the command line's handler
    (:func:`gantry_sim.cli.common.interrupt_exit`): told apart from a KeyboardInterrupt that
    user code (a plug-in controller) raises itself, which is that code's fault."""
