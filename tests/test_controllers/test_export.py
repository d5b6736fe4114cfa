"""Controllers written as C (controllers.export): compiled as the module says, each step's
applied command and the final state are the Python controller's to the bit, through
saturation, non-finite measurements held, and the feedforward's preview."""

from __future__ import annotations

import ctypes
import math
import re
import shutil
import subprocess

import numpy as np
import pytest

from controllers import DiscretePlant, Limits, PIDController, minimal_controller, nmss_controller
from controllers.export import ExportError, export_c
from controllers.feedforward import FeedforwardController, VelocityFeedforward, ZPETCFeedforward
from tests.test_controllers.cases import CS1_D, CS1_M, CS2, CS2_DC, CS2_LIMITS

CC = shutil.which("cc") or shutil.which("gcc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler")

# A minimum-phase integrating plant like the rig's axes, for the feedforward.
MP = DiscretePlant(a=(-1.6, 0.6), b=(2e-4, 1e-4), dt=0.01)

_DRIVER = """
#include "{name}.h"
#include <string.h>

int run(int n, const double *y, const double *r, double *applied, double *state, double *pred)
{{
    {name}_state st;
    {name}_init(&st);
    for (int k = 0; k < n; k++) {{
        applied[k] = {name}_step(&st, y[k], {reference});
        pred[k] = st.pred;
    }}
    memcpy(state, st.s, sizeof st.s);
    return (int)(sizeof st.s / sizeof st.s[0]);
}}
"""


def _compiled(export, tmp_path, driver=_DRIVER):
    export.write(tmp_path)
    reference = "r[k]" if export.preview == 0 else f"r + k * {export.preview + 1}"
    (tmp_path / "driver.c").write_text(
        driver.format(name=export.name, reference=reference), encoding="utf-8"
    )
    lib = tmp_path / f"lib{export.name}.so"
    flags = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2", "-ffp-contract=off"]
    done = subprocess.run(
        [CC, *flags, "-shared", "-fPIC", "-o", str(lib), f"{export.name}.c", "driver.c"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    return ctypes.CDLL(str(lib))


def _inputs(n, lo, hi, rng):
    """Measurements that saturate the command at times, with non-finite ones among them."""
    y = rng.normal(0.0, 0.3, n) * (hi - lo)
    r = np.sin(np.arange(n) * 0.05) * 0.4 * (hi - lo)
    y[[40, 41, 97]] = [math.nan, math.inf, -math.inf]
    y[150:160] = 50.0 * (hi - lo)  # far off: the command at its limit, the anti-windup on
    return y, r


def _c_run(lib, y, r_arg, n, nstate):
    applied, pred = np.zeros(n), np.zeros(n)
    state = np.zeros(max(nstate, 1))
    ptr = ctypes.POINTER(ctypes.c_double)
    lib.run.argtypes = [ctypes.c_int, ptr, ptr, ptr, ptr, ptr]
    got = lib.run(
        n,
        *(np.ascontiguousarray(a).ctypes.data_as(ptr) for a in (y, r_arg, applied, state, pred)),
    )
    assert got == max(nstate, 1)
    return applied, state, pred


def _previewed_run(controller, y, reference, preview: int):
    """The Python controller's commands over the measurements ``y``, with ``preview`` samples
    of ``reference`` ahead set before each step, and the references as the exported driver
    takes them (each sample's window when there is a preview)."""
    n = len(y)
    expected = []
    for k in range(n):
        if preview:
            controller.set_preview(reference[k : k + preview + 1].tolist())
        expected.append(controller.step(float(y[k]), float(reference[k])))
    windows = (
        reference[:n]
        if preview == 0
        else np.array([reference[k : k + preview + 1] for k in range(n)])
    )
    return np.array(expected), windows.ravel()


def _designs():
    return {
        "nmss": lambda: nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS, on_nonfinite="hold"),
        "nmss-harmonics": lambda: nmss_controller(
            CS1_M, CS1_D, limits=Limits(-10.0, 10.0), on_nonfinite="hold"
        ),
        "minimal": lambda: minimal_controller(CS2, CS2_DC, limits=CS2_LIMITS, on_nonfinite="hold"),
        "pid": lambda: PIDController(
            kp=2.0, ki=0.5, kd=0.1, dt=1.0, limits=CS2_LIMITS, on_nonfinite="hold"
        ),
    }


@needs_cc
@pytest.mark.parametrize("kind", list(_designs()))
def test_the_c_step_is_the_python_step_to_the_bit(kind, tmp_path):
    controller = _designs()[kind]()
    lib = _compiled(export_c(controller, f"c_{kind.replace('-', '_')}"), tmp_path)
    n = 400
    y, r = _inputs(n, controller.limits.lower, controller.limits.upper, np.random.default_rng(1))
    expected = []
    preds = []
    for k in range(n):
        expected.append(controller.step(float(y[k]), float(r[k])))
        preds.append(controller.internals.predicted_error)
    applied, state, pred = _c_run(lib, y, r, n, len(controller.state))
    assert applied.tobytes() == np.array(expected).tobytes()
    assert pred.tobytes() == np.array(preds).tobytes()
    assert state[: len(controller.state)].tobytes() == np.array(controller.state).tobytes()
    # the run did what it is meant to test: saturation and held faults
    assert np.any(np.abs(applied) == controller.limits.upper)


@needs_cc
@pytest.mark.parametrize("generator", ["zpetc", "velocity"])
def test_the_c_step_with_feedforward_takes_the_preview_to_the_bit(generator, tmp_path):
    inner = PIDController(kp=40.0, ki=5.0, dt=0.01, limits=Limits(-10.0, 10.0), on_nonfinite="hold")
    ff = ZPETCFeedforward(MP) if generator == "zpetc" else VelocityFeedforward(MP)
    controller = FeedforwardController(inner, ff)
    export = export_c(controller, f"ff_{generator}")
    assert export.preview == ff.preview
    lib = _compiled(export, tmp_path)
    n, p = 300, ff.preview
    t = np.arange(n + p) * 0.01
    reference = 0.02 * (1 - np.cos(2 * np.pi * t / 2.0))
    rng = np.random.default_rng(2)
    y = reference[:n] + rng.normal(0.0, 1e-4, n)
    y[[50, 51]] = [math.nan, math.inf]
    windows = np.array([reference[k : k + p + 1] for k in range(n)])
    expected = []
    for k in range(n):
        controller.set_preview(windows[k].tolist())
        expected.append(controller.step(float(y[k]), float(windows[k][0])))
    applied, state, _ = _c_run(lib, y, windows.ravel(), n, len(inner.state))
    assert applied.tobytes() == np.array(expected).tobytes()
    assert state[: len(inner.state)].tobytes() == np.array(inner.state).tobytes()
    assert np.any(np.array(expected) != np.array([0.0] * n))


def test_the_source_needs_no_heap_and_no_writable_global():
    export = export_c(
        FeedforwardController(
            PIDController(kp=1.0, dt=0.01, limits=Limits(-10.0, 10.0)), ZPETCFeedforward(MP)
        ),
        "axis",
        design={"model": "MP", "weights": "none"},
    )
    code = re.sub(r"/\*.*?\*/", "", export.source, flags=re.S)
    assert not re.search(r"\b(malloc|calloc|realloc|free|printf)\b", code)
    includes = set(re.findall(r'#include [<"]([^>"]+)[>"]', code))
    assert includes == {"axis.h", "math.h"}
    # every file-scope object is const
    for line in code.splitlines():
        if line.startswith("static") and "(" not in line:
            assert line.startswith("static const "), line
    assert "model: MP" in export.header and "design hash" in export.header


def test_what_cannot_be_written_as_c_is_refused_by_name():
    controller = PIDController(kp=1.0, dt=0.01)
    for bad in ("1axis", "a-b", "", "x" * 64, 3):
        with pytest.raises(ExportError, match="C identifier"):
            export_c(controller, bad)

    class Other:
        limits = Limits()

    with pytest.raises(ExportError, match="only controllers whose step is"):
        export_c(Other(), "axis")


def test_the_c_kernels_opcodes_are_the_lowering_s():
    """The C interpreter's opcodes are the lowering's (OPCODES): read from its header."""
    from pathlib import Path

    from controllers.kernel import OPCODES

    source = (Path(__file__).parents[2] / "controllers" / "_ckernel.h").read_text()
    found = {m[0].lower(): int(m[1]) for m in re.findall(r"OP_(\w+) = (\d+)", source)}
    assert found == OPCODES
