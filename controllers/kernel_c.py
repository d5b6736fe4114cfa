"""The C kernels: the choice of backend and a lowered step as the C extension's program.

Where the install built the extension ``controllers._ckernel`` (``controllers/_ckernel.c``,
declared in pyproject.toml; a C compiler is needed), a controller's step runs as its
lowering (:class:`~controllers.kernel_lowering.LoweredStep`) interpreted in C, term for term
in the Python source's order, with the Python kernel's bits. :data:`KERNELS_VARIABLE` selects
the Python kernels instead.
"""

from __future__ import annotations

import os
from collections.abc import Callable

from .kernel_lowering import LoweredStep
from .kernel_python import refuse_nonfinite

try:  # the step kernels in C, where the extension was built (pyproject.toml's ext-modules)
    from . import _ckernel as c_extension
except ImportError:  # pragma: no cover - a build without a C compiler
    c_extension = None

__all__ = [
    "KERNELS_VARIABLE",
    "KERNEL_BACKENDS",
    "c_extension",
    "c_program",
    "kernel_backend",
    "tuple_new_builds",
]

# The environment variable that selects the kernels: "c" (the default, where the extension
# controllers._ckernel was built) or "python" (the generated Python kernels). Both give the
# same bits (tests/test_controllers/test_ckernel.py).
KERNELS_VARIABLE = "GANTRY_KERNELS"
KERNEL_BACKENDS = ("c", "python")


def kernel_backend() -> str:
    """The kernels :func:`controllers.kernel.compile_step` builds now.

    Returns
    -------
    str
        ``"c"`` where the C extension is built (:data:`c_extension`) and
        :data:`KERNELS_VARIABLE` does not say ``"python"``, else ``"python"``.

    Raises
    ------
    ValueError
        If :data:`KERNELS_VARIABLE` is set to a name not in :data:`KERNEL_BACKENDS`.
    """
    asked = os.environ.get(KERNELS_VARIABLE, "c")
    if asked not in KERNEL_BACKENDS:
        shown = repr(asked) if len(asked) <= 40 else f"{asked[:40]!r}... ({len(asked)} characters)"
        raise ValueError(
            f"{KERNELS_VARIABLE}={shown} is not a kernel backend; use one of "
            f"{', '.join(KERNEL_BACKENDS)}"
        )
    return "c" if asked == "c" and c_extension is not None else "python"


def c_program(lowered: LoweredStep, internals_type: type, python: Callable) -> Callable:
    """``lowered`` (:func:`~controllers.kernel_lowering.lower_step`) as the C extension's
    program: its ``step(s, e, lo, hi, fault) -> internals_type``.

    Parameters
    ----------
    lowered : LoweredStep
        The step's instruction list.
    internals_type : type
        The type of the step's result, built as ``tuple.__new__`` builds it
        (:func:`tuple_new_builds` must allow it).
    python : callable
        The Python kernel of the same step: inputs that are not floats, or a state that is
        not a list of floats, are handed to it.
    """
    program = c_extension.Program(
        lowered.nstate,
        lowered.nreg,
        list(lowered.code),
        list(lowered.coef),
        lowered.signals,
        list(lowered.following),
        list(lowered.checked),
        internals_type,
        refuse_nonfinite,
        python,
    )
    return program.step


def tuple_new_builds(internals_type) -> bool:
    """Whether ``tuple.__new__(internals_type, ...)``, as the kernel builds its result, is
    allowed (tried once, on an empty tuple): a tuple subclass that is built by
    ``tuple.__new__``, such as a NamedTuple (:class:`controllers.base.Internals`). For any other
    type (``os.stat_result``, which has its own ``__new__``, or not a tuple type at all) the
    Python kernel runs, and raises as ``tuple.__new__`` does."""
    try:
        tuple.__new__(internals_type, ())
    except TypeError:
        return False
    return True
