"""The C step kernels (controllers/_ckernel.c) give the generated Python kernels' bits.

Every controller kind's kernel spec is compiled both ways and stepped side by side from the
same random states: each Internals, each state entry and each error must be the same, bit
for bit (a NaN's sign aside), so that a run is the same on a machine that built the
extension and on one that did not.
"""

import math
import random
import struct
from typing import ClassVar

import numpy as np
import pytest

from controllers import (
    InternalModel,
    Internals,
    Limits,
    NonFiniteCommandError,
    PIDController,
    PlugInRepetitiveController,
    minimal_controller,
    nmss_controller,
)
from controllers import kernel as kernel_module
from controllers.kernel import KERNELS_VARIABLE, compile_step, kernel_backend

from .cases import CS2, CS2_DC, CS2_LIMITS
from .test_variable_period import variable

pytestmark = pytest.mark.skipif(
    kernel_module.c_extension is None, reason="the C extension controllers._ckernel is not built"
)

X_AXIS = CS2  # a second-order plant with a delay: the NMSS's histories are long enough
HARMONICS = InternalModel(period=40, harmonics=(1, 2, 3), dc=True, realization="modal")


def _controllers():
    """One controller of each kind whose step is a compiled kernel."""
    return {
        "nmss exact dc": nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS),
        "nmss paper dc": nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS, variant="paper"),
        "nmss modal harmonics": nmss_controller(X_AXIS, HARMONICS, limits=Limits(-10, 10)),
        "nmss companion harmonics": nmss_controller(
            X_AXIS, InternalModel(period=40, harmonics=(1, 2), dc=True), limits=Limits(-10, 10)
        ),
        "nmss no anti-windup": nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS, anti_windup=False),
        "minimal": minimal_controller(CS2, CS2_DC, limits=CS2_LIMITS),
        "pid": PIDController(kp=200.0, ki=400.0, kd=0.5, dt=0.01, limits=Limits(-10, 10)),
        "plug-in rc's pid": PlugInRepetitiveController(
            PIDController(kp=200.0, ki=400.0, dt=0.01), period=20, gain=100.0, lead=1
        ).inner,
        "variable period": variable(),
    }


def _both(c, monkeypatch):
    """The Python and the C kernel of controller ``c``'s spec."""
    monkeypatch.setenv(KERNELS_VARIABLE, "python")
    _, python = compile_step(c.kernel_spec, Internals, "python")
    monkeypatch.setenv(KERNELS_VARIABLE, "c")
    _, native = compile_step(c.kernel_spec, Internals, "c")
    assert type(python).__name__ == "function"
    assert type(native).__name__ == "builtin_function_or_method"
    return python, native


def _bits(values):
    """Each float's bits; a NaN as "nan" (its sign is not defined: CPython's own arithmetic
    gives nan + -nan either sign, before and after it specializes the addition)."""
    return [
        ("nan" if v != v else struct.pack("<d", v)) if isinstance(v, float) else v for v in values
    ]


def _outcome(kernel, s, e, lo, hi, fault):
    try:
        return "ok", _bits(kernel(s, e, lo, hi, fault)), _bits(s)
    except NonFiniteCommandError as exc:
        return "refused", str(exc), _bits(s)


@pytest.mark.parametrize("kind", sorted(_controllers()))
def test_c_and_python_kernels_give_the_same_bits(kind, monkeypatch):
    c = _controllers()[kind]
    python, native = _both(c, monkeypatch)
    rng = random.Random(kind)
    n = c.state_size
    for trial in range(200):
        state = [rng.uniform(-3.0, 3.0) * 10.0 ** rng.randint(-8, 2) for _ in range(n)]
        if trial % 17 == 0:
            state = [0.0] * n
        s_py, s_c = list(state), list(state)
        lo, hi = (-0.5, 0.5) if trial % 3 else (-math.inf, math.inf)
        for k in range(20):
            e = rng.gauss(0.0, 1.0) * 10.0 ** rng.randint(-6, 1)
            if k == 7 and trial % 5 == 0:
                e = rng.choice([math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0, -0.0])
            fault = k % 4 == 0
            got_py = _outcome(python, s_py, e, lo, hi, fault)
            got_c = _outcome(native, s_c, e, lo, hi, fault)
            assert got_c == got_py, (kind, trial, k, e)


@pytest.mark.parametrize(
    "kind",
    ["nmss 70 harmonics", "minimal 70 harmonics"],
)
def test_kernels_of_more_registers_than_the_stack_holds_give_the_same_bits(kind, monkeypatch):
    # Over 256 registers the C step takes its registers from the heap; the same bits.
    model = InternalModel(period=200, harmonics=tuple(range(1, 71)), realization="modal")
    build = nmss_controller if kind.startswith("nmss") else minimal_controller
    c = build(CS2, model, limits=Limits(-10, 10))
    python, native = _both(c, monkeypatch)
    # Its registers hold at least the state twice (now and next) and three signals.
    assert 2 * c.state_size + 3 > 256
    rng = random.Random(kind)
    n = c.state_size
    for trial in range(20):
        state = [rng.uniform(-3.0, 3.0) * 10.0 ** rng.randint(-8, 1) for _ in range(n)]
        s_py, s_c = list(state), list(state)
        for k in range(30):
            e = rng.gauss(0.0, 1.0) * 10.0 ** rng.randint(-6, 0)
            lo, hi = (-0.5, 0.5) if trial % 2 else (-math.inf, math.inf)
            got_py = _outcome(python, s_py, e, lo, hi, k % 5 == 0)
            got_c = _outcome(native, s_c, e, lo, hi, k % 5 == 0)
            assert got_c == got_py, (kind, trial, k)


@pytest.mark.parametrize("kind", sorted(_controllers()))
def test_a_next_state_that_alone_overflows_gives_the_same_outcome(kind, monkeypatch):
    # States near the largest float: a next state (or the command) overflows to inf, or
    # inf - inf makes a NaN, while the error is finite. Both kernels refuse it the same way,
    # or give the same bits.
    c = _controllers()[kind]
    python, native = _both(c, monkeypatch)
    rng = random.Random("overflow " + kind)
    n = c.state_size
    for trial in range(60):
        state = [rng.choice([1.0, -1.0]) * rng.uniform(0.5, 1.0) * 1.7e308 for _ in range(n)]
        if trial % 3 == 0:  # one huge entry among ordinary ones
            state = [rng.uniform(-1e-3, 1e-3) for _ in range(n)]
            state[rng.randrange(n)] = rng.choice([1.7e308, -1.7e308])
        s_py, s_c = list(state), list(state)
        for k in range(3):
            e = rng.uniform(-1e-3, 1e-3)
            got_py = _outcome(python, s_py, e, -10.0, 10.0, False)
            got_c = _outcome(native, s_c, e, -10.0, 10.0, False)
            assert got_c == got_py, (kind, trial, k)


def test_c_kernel_keeps_the_limits_and_the_error_objects(monkeypatch):
    # The saturated command is the limit object itself, and the error the argument itself,
    # as in the Python kernel (an integer limit stays an integer there).
    c = nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS)
    python, native = _both(c, monkeypatch)
    for kernel in (python, native):
        s = [0.0] * c.state_size
        out = kernel(s, 3, -1, 1, False)
        assert out.error == 3 and type(out.error) is int
        assert out.applied in (-1, 1) and type(out.applied) is int


def _result(kernel, s, *args):
    try:
        out = kernel(s, *args)
    except Exception as exc:  # the error itself is compared
        return type(exc), str(exc), list(s)
    return [(type(v), v) for v in out], [(type(v), v) for v in s]


def test_inputs_other_than_plain_numbers_are_python_arithmetic(monkeypatch):
    # What is not a float or an int (a numpy float32, a Fraction, a Decimal, a string, a state
    # of the wrong size or not a list) meets the Python kernel itself: the same result, or
    # the same error, as the Python kernels give.
    from decimal import Decimal
    from fractions import Fraction

    c = nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS)
    python, native = _both(c, monkeypatch)
    n = c.state_size
    cases = [
        ([0.1] * n, np.float32(0.25), -1.0, 1.0, False),
        ([0.1] * n, Fraction(1, 3), -1.0, 1.0, False),
        ([0.1] * n, Decimal("0.1"), -1.0, 1.0, False),
        ([0.1] * n, 0.1, "low", 1.0, False),
        ([0.1] * (n - 1) + [np.float32(0.5)], 0.1, -1.0, 1.0, False),
        ([0.0] * (n + 1), 0.1, -1.0, 1.0, False),
        ([0.0], 0.1, -1.0, 1.0, False),
        ((0.0,) * n, 0.1, -1.0, 1.0, False),
    ]
    for s, *args in cases:
        want = _result(python, list(s) if isinstance(s, list) else s, *args)
        got = _result(native, list(s) if isinstance(s, list) else s, *args)
        assert got == want, (s[-1], args)
    with pytest.raises(TypeError, match="takes 5 arguments"):
        native([0.0] * n, 0.1)


def test_the_backend_variable_is_checked(monkeypatch):
    monkeypatch.setenv(KERNELS_VARIABLE, "fortran")
    with pytest.raises(ValueError, match="GANTRY_KERNELS='fortran' is not a kernel backend"):
        kernel_backend()
    monkeypatch.setenv(KERNELS_VARIABLE, "python")
    assert kernel_backend() == "python"
    c = PIDController(kp=1.0, dt=0.01)
    assert type(c.kernel).__name__ == "function"
    monkeypatch.delenv(KERNELS_VARIABLE)
    assert kernel_backend() == "c"
    assert type(PIDController(kp=1.0, dt=0.01).kernel).__name__ == "builtin_function_or_method"


def test_a_gantry_run_has_the_same_bits_with_either_kernels(monkeypatch):
    # End to end: two cycles of pick-and-place with the default controllers, built with the
    # C kernels and with the Python kernels; every series and the scene, byte for byte.
    from gantry_sim import default_controllers, run_gantry

    runs = {}
    for backend in ("c", "python"):
        monkeypatch.setenv(KERNELS_VARIABLE, backend)
        controllers = default_controllers()
        kinds = {type(c.kernel).__name__ for c in controllers.values()}
        assert kinds == {"builtin_function_or_method" if backend == "c" else "function"}
        runs[backend] = run_gantry(controllers, cycles=2, seed=0)
    c, python = runs["c"], runs["python"]
    for a in c.axes:
        for field in ("measurement", "error", "command", "applied", "u_tilde"):
            got, want = getattr(c.axes[a], field), getattr(python.axes[a], field)
            assert got.tobytes() == want.tobytes(), (a, field)
        got, want = c.axes[a].disturbance_estimate, python.axes[a].disturbance_estimate
        assert got.tobytes() == want.tobytes(), a
    assert c.events == python.events
    scene = [np.asarray(r.scene["position"]).tobytes() for r in (c, python)]
    assert scene[0] == scene[1]


def test_a_state_named_like_an_argument_keeps_the_python_kernel(monkeypatch):
    # In the Python source the state list's unpacking rebinds the argument of that name; the
    # C kernel has no such rebinding, so such a spec is compiled as Python.
    from controllers.kernel import Clip, KernelSpec, Linear

    rows = (
        Linear("ut", [(2.0, "e")]),
        Linear("mu", []),
        Linear("u", [(1.0, "ut")]),
        Clip("ua", "u", "lo", "hi"),
    )
    monkeypatch.setenv(KERNELS_VARIABLE, "c")
    for state in (("e",), ("x",)):
        spec = KernelSpec(state=state, rows=rows, next_state=(state[0],))
        _, kernel = compile_step(spec, Internals, "named")
        native = type(kernel).__name__ == "builtin_function_or_method"
        assert native == (state == ("x",)), state
        s = [0.25]
        assert kernel(s, 1.0, -10.0, 10.0, False).command == (0.5 if state == ("e",) else 2.0)


class _Sly(int):
    """An int whose conversion to float runs Python code that changes the state list."""

    victim: ClassVar[list] = []

    def __float__(self):
        self.victim[:] = [0.0] * len(self.victim)
        return 2.0


class _Fading(float):
    """A float whose finalizer shrinks the state list it was taken out of."""

    victim: ClassVar[list] = []

    def __del__(self):
        del self.victim[1:]


def test_numbers_that_run_python_code_meet_the_python_kernel(monkeypatch):
    # A number that is not a float itself may run Python code as it is read (its __float__,
    # its finalizer) and change the state list during the step: it goes to the Python
    # kernel, which gives what Python arithmetic gives.
    c = nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS)
    python, native = _both(c, monkeypatch)
    n = c.state_size
    for make in (lambda s: _Sly(3), lambda s: _Fading(0.5)):
        results = []
        for kernel in (python, native):
            s = [0.1] * n
            _Sly.victim = _Fading.victim = s
            s[0] = make(s)
            results.append(_result(kernel, s, 0.1, -1.0, 1.0, False))
            del s
        assert results[0] == results[1]


def test_a_malformed_program_is_refused():
    from controllers import _ckernel

    def program(nstate=1, nreg=8, code=(0, 4, 1, 0), coef=(2.0,), next_=(0,), fresh=(4,)):
        regs = (1, 2, 3, 4, 4, 4, 4, 4)
        return _ckernel.Program(
            nstate,
            nreg,
            list(code),
            list(coef),
            regs,
            list(next_),
            list(fresh),
            Internals,
            lambda u, s: None,
            lambda *a: None,
        )

    assert program().step([0.5], 1.0, -1.0, 1.0, False).command == 1.0
    for bad in (
        dict(code=(0, 99, 1, 0)),  # a target out of range
        dict(code=(0, 4, 1, 42)),  # an operand out of range
        dict(code=(0, 4, 5, 0)),  # more terms than the program holds
        dict(code=(9, 4)),  # no such operation
        dict(coef=(2.0, 3.0)),  # a coefficient too many
        dict(next_=(0, 0)),  # a next state of another length
        dict(fresh=(-1,)),
    ):
        with pytest.raises(ValueError, match="a malformed kernel program"):
            program(**bad)
    with pytest.raises(TypeError, match="a tuple type for its Internals"):
        _ckernel.Program(1, 8, [], [], (1, 2, 3, 4, 4, 4, 4, 4), [0], [], dict, None, None)
    # a tuple subtype with its own C __new__ (a struct sequence) is refused, not half-built
    import os

    with pytest.raises(TypeError, match=r"a type tuple\.__new__ builds"):
        _ckernel.Program(
            1, 8, [], [], (1, 2, 3, 4, 4, 4, 4, 4), [0], [], os.stat_result, print, print
        )
    with pytest.raises(RuntimeError, match="was not initialized"):
        _ckernel.Program.__new__(_ckernel.Program).step([0.0], 0.0, 0.0, 0.0, False)
    # An __init__ that fails after its code is stored (a non-type for the Internals) leaves a
    # Program that refuses to step (it ran with no Internals type: SIGSEGV), and that cannot
    # be initialized again.
    half = _ckernel.Program.__new__(_ckernel.Program)
    with pytest.raises(TypeError, match="a tuple type for its Internals"):
        half.__init__(1, 8, [], [], (1, 2, 3, 4, 4, 4, 4, 4), [0], [], 5, print, print)
    with pytest.raises(RuntimeError, match="was not initialized"):
        half.step([0.0], 0.0, 0.0, 0.0, False)
    with pytest.raises(RuntimeError, match="initialized once"):
        half.__init__(1, 8, [], [], (1, 2, 3, 4, 4, 4, 4, 4), [0], [], tuple, print, print)
    # Sizes whose sum overflows a signed size (validate() added them first) are refused.
    for nstate, nreg in ((2**62, 2**62), (2**63 - 1, 8), (1, 2**63 - 1), (-(2**62), 8)):
        with pytest.raises(ValueError, match="a malformed kernel program"):
            _ckernel.Program(
                nstate, nreg, [], [], (1, 2, 3, 4, 4, 4, 4, 4), [0], [], tuple, print, print
            )


@pytest.mark.parametrize("name", ["fault", "s", "_n0", "lambda", "Internals", "t.x"])
def test_specs_that_use_the_sources_own_names_stay_python(name, monkeypatch):
    # ("t.x" is no name but compiles, as an attribute's assignment: it fails when it runs.)
    from controllers.kernel import Clip, KernelSpec, Linear

    rows = (
        Linear("ut", [(2.0, "e")]),
        Linear("mu", []),
        Linear("u", [(1.0, "ut")]),
        Clip("ua", "u", "lo", "hi"),
        Linear(name, [(3.0, "e")]),
    )
    monkeypatch.setenv(KERNELS_VARIABLE, "c")
    spec = KernelSpec(state=("x",), rows=rows, next_state=("x",))
    if name == "lambda":  # not a name Python can assign: the source does not compile
        with pytest.raises(SyntaxError):
            compile_step(spec, Internals, "named")
        return
    _, kernel = compile_step(spec, Internals, "named")
    assert type(kernel).__name__ == "function"
    if name == "t.x":
        with pytest.raises(NameError, match="'t'"):
            kernel([0.0], 1.0, -1.0, 1.0, False)


def test_a_coefficient_that_is_not_finite_stays_python(monkeypatch):
    from controllers.kernel import Clip, KernelSpec, Linear

    rows = (Linear("ut", [(math.inf, "e")]), Linear("mu", []), Linear("u", [(1.0, "ut")]))
    spec = KernelSpec(state=("x",), rows=(*rows, Clip("ua", "u", "lo", "hi")), next_state=("x",))
    monkeypatch.setenv(KERNELS_VARIABLE, "c")
    _, kernel = compile_step(spec, Internals, "inf")
    assert type(kernel).__name__ == "function"
    with pytest.raises(NameError, match="inf"):  # as the Python kernel always has
        kernel([0.0], 1.0, -1.0, 1.0, False)


@pytest.mark.parametrize("backend", ["c", "python"])
def test_an_internals_type_tuple_new_cannot_build_fails_as_in_python(monkeypatch, backend):
    # compile_step(spec, os.stat_result, ...): both backends raise tuple.__new__'s TypeError at
    # the step (the C kernel is not used for such a type), none crashes the interpreter
    import os

    from controllers.kernel import Clip, KernelSpec, Linear

    monkeypatch.setenv(KERNELS_VARIABLE, backend)
    rows = (Linear("ut", [(2.0, "e")]), Linear("mu", []), Linear("u", [(1.0, "ut")]))
    rows += (Clip("ua", "u", "lo", "hi"),)
    spec = KernelSpec(state=("x",), rows=rows, next_state=("e",))
    _, kernel = compile_step(spec, os.stat_result, "stat")
    assert type(kernel).__name__ == "function"  # the Python kernel
    with pytest.raises(TypeError, match=r"tuple\.__new__\(os\.stat_result\)"):
        kernel([0.25], 1.0, -10.0, 10.0, False)
    _, named = compile_step(spec, Internals, "named")  # a NamedTuple still runs in C
    assert (type(named).__name__ != "function") == (kernel_backend() == "c")


@pytest.mark.parametrize(
    "where", ["next state", "prediction", "difference", "subtracted base", "clip"]
)
def test_a_spec_that_uses_a_name_before_assigning_it_stays_python(where, monkeypatch):
    # The Python kernel fails at its first step (NameError, or inf is not defined): the spec
    # is not flattened for C, whose registers would hold some value for the missing name.
    from controllers.kernel import Clip, Difference, KernelSpec, Linear, Subtracted

    rows = [Linear("ut", [(2.0, "e")]), Linear("mu", []), Linear("u", [(1.0, "ut")])]
    rows.append(Clip("ua", "u", "lo", "hi"))
    next_state, prediction, missing = ("x",), (), "nowhere"
    if where == "next state":
        next_state, missing = ([(1.0, "x"), (math.inf, "e")],), "inf"
    elif where == "prediction":
        prediction = [(1.0, "x"), (1.0, "nowhere")]
    elif where == "difference":
        rows[2] = Difference("u", "ut", "nowhere")
    elif where == "subtracted base":
        rows[2] = Subtracted("u", [(1.0, "ut")], base="nowhere")
    else:
        rows[3] = Clip("ua", "u", "lo", "nowhere")
    spec = KernelSpec(state=("x",), rows=rows, next_state=next_state, prediction=prediction)
    monkeypatch.setenv(KERNELS_VARIABLE, "c")
    _, kernel = compile_step(spec, Internals, "missing")
    assert type(kernel).__name__ == "function"
    with pytest.raises(NameError, match=missing):
        kernel([0.5], 0.25, -1.0, 1.0, False)


@pytest.mark.parametrize("backend", ["c", "python"])
def test_a_next_state_that_names_a_row_is_checked(monkeypatch, backend):
    # x' = t, a row's own result (not a state shifted along): it enters the finiteness check,
    # so t = 1e308 x overflowing is refused with the state unchanged, on both kernels.
    from controllers.kernel import Clip, KernelSpec, Linear

    rows = (Linear("t", [(1e308, "x")]), Linear("ut", [(1.0, "e")]), Linear("mu", []))
    rows += (Linear("u", [(1.0, "ut")]), Clip("ua", "u", "lo", "hi"))
    spec = KernelSpec(state=("x",), rows=rows, next_state=("t",))
    monkeypatch.setenv(KERNELS_VARIABLE, backend)
    _, kernel = compile_step(spec, Internals, "named next state")
    s = [1e-300]
    assert kernel(s, 0.5, -1.0, 1.0, False).command == 0.5 and s == [1e-300 * 1e308]
    s = [10.0]
    with pytest.raises(NonFiniteCommandError, match=r"entries \[0\]"):
        kernel(s, 0.5, -1.0, 1.0, False)
    assert s == [10.0]
