"""The public kernel API fuzzed (hypothesis): random kernel specs, states, inputs and Internals
types. The C kernel (controllers/_ckernel.c) must behave exactly as the Python kernel does,
the same result to the bit or the same error, and no input may crash the interpreter."""

from __future__ import annotations

import math
import os
import struct
from typing import NamedTuple

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from controllers import Internals
from controllers.kernel import (
    KERNELS_VARIABLE,
    Clip,
    Difference,
    KernelSpec,
    Linear,
    Subtracted,
    compile_step,
    kernel_backend,
)

pytestmark = [
    pytest.mark.skipif(
        kernel_backend() != "c", reason="the C kernels are not built: nothing to compare"
    ),
    # numpy scalars among the inputs overflow as numpy does, with a warning: both kernels alike
    pytest.mark.filterwarnings("ignore::RuntimeWarning"),
]

EXAMPLES = 1000  # the closing note gives this count


class _Plain(NamedTuple):  # another NamedTuple of the eight signals' width
    a: object
    b: object
    c: object
    d: object
    e: object
    f: object
    g: object
    h: object


class _Sub(tuple):  # a tuple subclass with tuple's own __new__
    pass


INTERNALS_TYPES = (Internals, _Plain, _Sub, tuple, os.stat_result, dict, int)

COEF = st.one_of(
    st.floats(min_value=-1e3, max_value=1e3, allow_nan=False),
    st.floats(allow_nan=False, allow_infinity=False),
    st.sampled_from([0.0, -0.0, 1.0, -1.0, 1e308, -1e308, 5e-324]),
)
VALUE = st.one_of(
    st.floats(),  # nan and infinities among them
    st.floats(min_value=-10.0, max_value=10.0),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.sampled_from([np.float64(0.5), np.float32(0.25), True, None, "1.0", 1e308, -1e308]),
)


@st.composite
def specs(draw):
    n = draw(st.integers(min_value=0, max_value=6))
    state = [f"x{i}" for i in range(n)]
    names = [*state, "e", "lo", "hi"]

    def terms(pool):
        k = draw(st.integers(min_value=0, max_value=5))
        return [(draw(COEF), draw(st.sampled_from(pool))) for _ in range(k)]

    rows = []
    for j in range(draw(st.integers(min_value=0, max_value=4))):
        target = f"t{j}"
        if draw(st.booleans()):
            rows.append(Linear(target, terms(names)))
        else:
            base = draw(st.one_of(st.none(), st.sampled_from(names)))
            rows.append(Subtracted(target, terms(names), base))
        names.append(target)
    rows.append(Linear("ut", terms(names)))
    names.append("ut")
    rows.append(Linear("mu", terms(names)))
    names.append("mu")
    rows.append(Difference("u", "ut", "mu") if draw(st.booleans()) else Linear("u", terms(names)))
    names.append("u")
    rows.append(Clip("ua", "u", "lo", "hi"))
    names.append("ua")
    next_state = [
        draw(st.sampled_from(names)) if draw(st.booleans()) else terms(names) for _ in state
    ]
    prediction = terms(names) if draw(st.booleans()) else ()
    return KernelSpec(state=state, rows=rows, next_state=next_state, prediction=prediction)


def _bits(v):
    if isinstance(v, float):
        return "nan" if v != v else struct.pack("<d", v)
    if isinstance(v, tuple | list):
        return [_bits(x) for x in v]
    return (type(v), repr(v))


def _outcome(kernel, state, args):
    s = list(state)
    try:
        out = kernel(s, *args)
    except Exception as exc:  # the error itself is compared
        return type(exc), str(exc), _bits(s)
    return "ok", type(out), _bits(tuple(out)), _bits(s)


def _kernels(spec, internals_type):
    kernels = []
    before = os.environ.get(KERNELS_VARIABLE)
    try:
        for backend in ("python", "c"):
            os.environ[KERNELS_VARIABLE] = backend
            try:
                kernels.append(compile_step(spec, internals_type, "fuzz")[1])
            except Exception as exc:  # compiling fails the same way on both, or the test does
                kernels.append((type(exc), str(exc)))
    finally:
        if before is None:
            os.environ.pop(KERNELS_VARIABLE, None)
        else:
            os.environ[KERNELS_VARIABLE] = before
    return kernels


@settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    derandomize=True,
)
@given(
    spec=specs(),
    internals_type=st.sampled_from(INTERNALS_TYPES),
    data=st.data(),
)
def test_the_c_kernel_behaves_as_the_python_kernel_on_any_input(spec, internals_type, data):
    python, native = _kernels(spec, internals_type)
    if isinstance(python, tuple) or isinstance(native, tuple):
        assert python == native  # the same compile error
        return
    n = len(spec.state)
    for _ in range(3):
        if data.draw(st.booleans()):
            state = data.draw(st.lists(VALUE, min_size=n, max_size=n))
        else:  # the usual case: floats of a sane size
            state = data.draw(st.lists(st.floats(-1e3, 1e3), min_size=n, max_size=n))
        if data.draw(st.integers(0, 9)) == 0:  # a state list of the wrong length
            state = [*state, 0.0]
        args = (
            data.draw(VALUE),
            data.draw(st.one_of(st.just(-1.0), VALUE)),
            data.draw(st.one_of(st.just(1.0), VALUE)),
            data.draw(st.booleans()),
        )
        got_py, got_c = _outcome(python, state, args), _outcome(native, state, args)
        assert got_c == got_py, (spec, internals_type, state, args)


def test_the_fuzz_reaches_the_c_kernel():
    # a control: the strategies' typical spec runs in C (not only through the fallbacks)
    spec = KernelSpec(
        state=("x0",),
        rows=(
            Linear("ut", [(2.0, "e")]),
            Linear("mu", []),
            Difference("u", "ut", "mu"),
            Clip("ua", "u", "lo", "hi"),
        ),
        next_state=([(1.0, "x0"), (0.5, "e")],),
    )
    python, native = _kernels(spec, Internals)
    assert type(native).__name__ == "builtin_function_or_method"
    assert _outcome(python, [0.25], (1.0, -1.0, 1.0, False)) == _outcome(
        native, [0.25], (1.0, -1.0, 1.0, False)
    )
    assert math.isfinite(native([0.25], 1.0, -1.0, 1.0, False).command)
