"""Straight-line kernels compiled from design matrices: a controller's step, a plant's update.

A linear controller's step (and a transfer-function plant's update) is a fixed sequence of
weighted sums. Rather than matrix products over mostly-zero, tiny arrays, each is written
once as straight-line code with the coefficients inlined and every zero term left out. The
paper's shifting data vector becomes a renaming of locals: no allocation, no per-step matrix
work. The pieces, one module each:

- :mod:`controllers.kernel_rows`: a sample as structured rows (:class:`KernelSpec`,
  :class:`Linear`, :class:`Subtracted`, :class:`Difference`, :class:`Clip`,
  :class:`Grouped`), never as text;
- :mod:`controllers.kernel_lowering`: the one lowering of a controller's step into registers
  and an instruction list (:func:`lower_step`, :class:`LoweredStep`, :data:`OPCODES`), from
  which the Python source, the C program and the exported C (:mod:`controllers.export`) are
  all written;
- :mod:`controllers.kernel_python`: the Python sources and their compile
  (:func:`compile_plant`, :func:`compile_loop`, the step's :func:`lowered_source`);
- :mod:`controllers.kernel_c`: the C extension's program and the choice of backend
  (:func:`kernel_backend`, :data:`KERNELS_VARIABLE`).

The plug-in RC's period memory is lowered the same way (:class:`RowLowering`), from the rows
of :mod:`controllers.memory_rows` (ring-buffer reads and appends) that
:mod:`controllers.memory_lowering` writes.

This module holds :func:`compile_step`, which joins them, and keeps every name of the
pieces importable from here.
"""

from __future__ import annotations

from collections.abc import Callable

from . import kernel_c, kernel_lowering, kernel_python, kernel_rows
from .kernel_c import *  # noqa: F403  (every name of the pieces, importable from here)
from .kernel_c import c_program, kernel_backend, tuple_new_builds
from .kernel_lowering import *  # noqa: F403
from .kernel_lowering import LoweredStep, lower_step
from .kernel_python import *  # noqa: F403
from .kernel_python import compile_source, lowered_source, rows_source, step_namespace
from .kernel_rows import *  # noqa: F403
from .kernel_rows import KernelSpec

__all__ = [
    "compile_step",
    *kernel_rows.__all__,
    *kernel_lowering.__all__,
    *kernel_python.__all__,
    *kernel_c.__all__,
]


def compile_step(spec: KernelSpec, internals_type: type, label: str) -> tuple[str, Callable]:
    """``kernel(s, e, lo, hi, fault) -> internals_type``: one controller sample.

    Updates the state list ``s`` in place, only if the command ``u`` and the whole next
    state are finite: otherwise it raises :class:`controllers.errors.NonFiniteCommandError`
    and leaves ``s`` as it was. The check is one sum, of ``u`` and of the next state's new
    entries (a state variable shifted along was finite already), whose entries are examined
    one by one only when the sum is not finite.

    Where the C extension ``controllers._ckernel`` is built (:func:`kernel_backend`), the
    function returned runs the same rows in C, term for term in the source's order, with the
    source's bits (a NaN's sign aside, which CPython's own arithmetic does not fix either);
    the source is returned, and compiled when inputs that are not floats first need it.

    Parameters
    ----------
    spec : KernelSpec
        The controller's rows: input ``e``, limits ``lo``/``hi``; they define ``u``, ``ua``,
        ``ut`` and ``mu``.
    internals_type : type
        The type of the step's result, built by ``tuple.__new__`` from e, u, ua, ut, mu,
        the saturation flag, the fault flag and the prediction (:class:`controllers.Internals`).
    label : str
        The generated source's file name is ``<label N>`` (:func:`compile_source`).

    Returns
    -------
    source : str
        The Python source of the step.
    kernel : callable
        The step.
    """
    lowered = lower_step(spec)
    if lowered is not None:  # one lowering: the Python source, the C program, the export
        return _kernels(lowered, lowered_source(lowered), internals_type, label)
    # A spec that cannot be lowered (a name used before it is assigned, a coefficient that
    # is not finite...): its rows as written, which fail at run time as Python does.
    source = rows_source(spec)
    return source, compile_source(source, "kernel", label, step_namespace(internals_type))


def _kernels(lowered: LoweredStep, source: str, internals_type: type, label: str):
    """The kernel of ``lowered``: the C program where the extension runs (the Python source
    compiled on first use, for the inputs that are not floats it hands on), else the source
    compiled."""
    namespace = step_namespace(internals_type)
    if kernel_backend() == "c" and tuple_new_builds(internals_type):
        compiled: list[Callable] = []

        def python(s, e, lo, hi, fault):
            # compiled on first use, not with every design (two thirds of a design's kernel
            # cost)
            if not compiled:
                compiled.append(compile_source(source, "kernel", label, namespace))
            return compiled[0](s, e, lo, hi, fault)

        return source, c_program(lowered, internals_type, python)
    return source, compile_source(source, "kernel", label, namespace)
