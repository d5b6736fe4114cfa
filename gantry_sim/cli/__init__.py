"""The ``gantry-sim`` command line: a parser (:mod:`.parser`) and one small module per
command (:mod:`.run`, :mod:`.design`, :mod:`.identify`, :mod:`.reproduce`, :mod:`.bench`,
:mod:`.sweep`) that calls library code. A command's module is imported only when it runs, so
``--help`` and ``--version`` load neither MuJoCo nor the controllers.

Exit codes: 0 success; 1 a run fault, an unstable design, a failed write; 2 bad input;
130 and 143 interrupted by SIGINT and SIGTERM.
"""

from __future__ import annotations

import importlib
import os
import signal
import sys
import warnings

from ..interrupts import EARLY_SIGNALS, SignalInterrupt
from .common import EXIT_BAD_INPUT, EXIT_FAULT, EXIT_SIGNAL, interrupt_exit, signal_received
from .parser import build_parser

__all__ = ["EXIT_BAD_INPUT", "EXIT_FAULT", "EXIT_SIGNAL", "build_parser", "entry", "main"]


def _environment_problem() -> str | None:
    """Why a ``GANTRY_*`` setting of the environment cannot be used, or None: the physics
    backend (``GANTRY_PHYSICS``), the kernels (``GANTRY_KERNELS``), the design cache
    (``GANTRY_NO_CACHE``, ``GANTRY_CACHE_DIR``). Checked once, before any command starts."""
    from controllers.kernel import kernel_backend

    from ..design.cache import cache_dir
    from ..rig import native

    for check in (native.physics_backend, kernel_backend, cache_dir):
        try:
            check()
        except (ValueError, native.NativePhysicsError) as exc:
            return str(exc)
    return None


def main(argv: list[str] | None = None) -> int:
    """Run ``gantry-sim`` with ``argv`` (default: the process's arguments); return the exit
    code. SIGINT and SIGTERM end it with 130 and 143 and one line from the first moment: the
    handlers are in place before the parser, the checks of the environment and the imports."""
    with interrupt_exit() as received:
        if EARLY_SIGNALS:  # came while the command line was imported
            signame = EARLY_SIGNALS[0]
            print(f"gantry-sim: interrupted by {signame}", file=sys.stderr)
            return EXIT_SIGNAL[signame]
        try:
            args = build_parser().parse_args(argv)
        except KeyboardInterrupt:
            signame = received[0] if received else "SIGINT"
            print(f"gantry-sim: interrupted by {signame}", file=sys.stderr)
            return EXIT_SIGNAL[signame]
        try:
            return _run(args, received)
        except KeyboardInterrupt:  # in the checks or imports before the command's own
            signame = received[0] if received else "SIGINT"
            print(f"gantry-sim {args.command}: interrupted by {signame}", file=sys.stderr)
            return EXIT_SIGNAL[signame]


def _run(args, received: list[str]) -> int:
    # No command renders with MuJoCo's OpenGL: without a GL backend, importing mujoco does
    # not load GLFW (about a tenth of a run's start). MUJOCO_GL, if set, is kept.
    os.environ.setdefault("MUJOCO_GL", "disable")
    try:
        problem = _environment_problem()
        if problem is not None:  # before any command starts
            print(f"gantry-sim {args.command}: {problem}", file=sys.stderr)
            return EXIT_BAD_INPUT
        from controllers.threads import single_threaded
    except (Exception, KeyboardInterrupt):
        if received or sys.exc_info()[0] is SignalInterrupt:
            # A signal in the imports (a C extension's, MuJoCo's among them, then fails with
            # ImportError): an interrupt all the same.
            signame = received[0] if received else "SIGINT"
            print(f"gantry-sim {args.command}: interrupted by {signame}", file=sys.stderr)
            return EXIT_SIGNAL[signame]
        raise

    # One BLAS thread for the whole command: the same bits whatever OPENBLAS_NUM_THREADS says
    # (controllers.threads).
    with single_threaded(scipy=False), warnings.catch_warnings():
        # numpy's and scipy's floating-point warnings are not the command's output: what
        # they foreshadow (a design that fails, a run that diverges) is reported as a named
        # error in one line.
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            module = importlib.import_module(f"gantry_sim.cli.{args.command}")
            return module.main(args)
        except KeyboardInterrupt:
            signame = received[0] if received else "SIGINT"
            print(f"gantry-sim {args.command}: interrupted by {signame}", file=sys.stderr)
            return EXIT_SIGNAL[signame]
        except (Exception, SystemExit) as exc:
            if received:
                # A signal that broke what it interrupted into another error (a C extension's
                # import, MuJoCo's among them, fails with ImportError): still an interrupt.
                signame = received[0]
                print(f"gantry-sim {args.command}: interrupted by {signame}", file=sys.stderr)
                return EXIT_SIGNAL[signame]
            # What no command foresaw (user code's sys.exit among it): said in one line, the
            # traceback only with --debug.
            if getattr(args, "debug", False):
                raise
            what = (
                f"sys.exit({exc.code!r}) was called"
                if isinstance(exc, SystemExit)
                else f"{type(exc).__name__}: {exc}"
            )
            hint = " (--debug shows the traceback)" if hasattr(args, "debug") else ""
            print(f"gantry-sim {args.command}: internal error: {what}{hint}", file=sys.stderr)
            return EXIT_FAULT


def entry() -> None:
    """The ``gantry-sim`` console script: :func:`main`, then exit with its code.

    After SIGINT or SIGTERM the process ends with ``os._exit``, once its output is flushed:
    an interrupt that arrived inside a C extension's embedded Python code makes CPython end a
    process that handled it by killing itself with SIGINT (exit status -2) instead of
    returning the chosen 130 or 143.
    """
    code = main()
    # The command is done and has said so: a signal from here on changes nothing of it.
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_IGN)
    recording = sys.modules.get("gantry_sim.output.recording")
    if signal_received() is not None or (recording is not None and recording.writer_failed()):
        # (Also after a recording's writer failed, a full disk: rerun's shutdown could wait
        # on the dead writer for ever. Every file of the command is closed by now.)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)
