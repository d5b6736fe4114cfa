"""The C export's promises beside the bits of the step (controllers.export): the test driver
replays the Python controller and refuses a short line, the files are written where asked,
the comment block names the design and cannot be closed by it, the design hash follows the
numbers, and what cannot be written as C is refused with its reason."""

from __future__ import annotations

import math
import re
import subprocess

import numpy as np
import pytest

from controllers import Limits, PIDController
from controllers.base import LinearController
from controllers.export import ExportError, check_exportable, export_c
from controllers.export_rows import c_double
from controllers.feedforward import FeedforwardController, VelocityFeedforward, ZPETCFeedforward
from controllers.kernel import Clip, KernelSpec, Linear
from controllers.learning_rc import ReferenceRepetitiveController, lowpass_q

from .test_export import _DRIVER, CC, MP, _c_run, _compiled, needs_cc

FLAGS = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2", "-ffp-contract=off"]


def _pid(**changed):
    args = dict(kp=40.0, ki=5.0, dt=0.01, limits=Limits(-10.0, 10.0), on_nonfinite="hold")
    return PIDController(**{**args, **changed})


def _rc(gain=0.6, inner=None):
    """A plug-in RC around a PID on MP (test_period_memory's)."""
    if inner is None:
        inner = PIDController(kp=250.0, ki=1200.0, dt=0.01, limits=Limits(-3, 3))
    q = lowpass_q(10.0, 0.01, half=5)
    return ReferenceRepetitiveController(inner, MP, period=40, gain=gain, lead=1, q_filter=q)


def _hash(export):
    return re.search(
        r"design hash \(sha256 of the numbers below\): ([0-9a-f]{64})\n", export.header
    )[1]


@needs_cc
@pytest.mark.parametrize("generator", [None, "zpetc"])
def test_the_driver_replays_the_python_controller_and_refuses_a_short_line(generator, tmp_path):
    """CExport.driver, as its docstring says: lines ``measurement,r(k)[,...,r(k + p)]`` in,
    a header and an empty line skipped, each applied command printed with 17 significant
    digits (the Python controller's double), and a line with too few columns an error (exit
    status 2) naming the line and the references it needs."""
    controller = _pid()
    if generator:
        controller = FeedforwardController(controller, ZPETCFeedforward(MP))
    export = export_c(controller, "axis")
    p = export.preview
    assert p == (0 if generator is None else controller.preview) and (generator is None or p > 0)
    export.write(tmp_path)
    (tmp_path / "axis_driver.c").write_text(export.driver, encoding="utf-8")
    built = subprocess.run(
        [CC, *FLAGS, "axis.c", "axis_driver.c", "-o", "axis_driver"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert built.returncode == 0, built.stderr
    n = 40
    reference = 0.02 * np.sin(np.arange(n + p) * 0.3)
    y = reference[:n] + 1e-3 * np.cos(np.arange(n) * 1.7)
    y[10] = 5.0  # far off: the command saturates
    rows, expected = ["measurement,reference\n", "\n"], []
    for k in range(n):
        window = reference[k : k + p + 1].tolist()
        if p:
            controller.set_preview(window)
        expected.append(controller.step(float(y[k]), window[0]))
        rows.append(",".join(repr(float(v)) for v in (y[k], *window)) + "\n")
    exe = str(tmp_path / "axis_driver")
    done = subprocess.run([exe], input="".join(rows), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    printed = [float(v) for v in done.stdout.split("\n")[:-1]]
    assert np.array(printed).tobytes() == np.array(expected).tobytes()
    assert len(done.stdout.splitlines()) == n
    assert max(np.abs(printed)) == 10.0
    # a line short of one reference, after two good lines (the header is line 1)
    short = ",".join(["0.0"] * (p + 1)) + "\n"
    lines = rows[0] + rows[2] + rows[3] + short
    done = subprocess.run([exe], input=lines, capture_output=True, text=True)
    assert done.returncode == 2
    assert done.stderr == f"line 4: needs {p + 1} references\n"
    assert len(done.stdout.splitlines()) == 2
    # the driver's first comment line names the columns it reads
    columns = {0: "", 1: ",r(k+1)"}.get(p, f",r(k+1),...,r(k+{p})")
    assert export.driver.startswith(
        f"/* axis_driver: measurement,r(k){columns} lines in, applied commands out.\n"
        " * cc -std=c99 -O2 -ffp-contract=off axis.c axis_driver.c -o axis_driver */\n"
    )


def test_the_driver_names_each_column_of_a_longer_preview():
    """A driver of preview 1 names r(k+1), one of more names r(k+1) .. r(k+p)."""

    for p, columns in ((1, ",r(k+1)"), (3, ",r(k+1),...,r(k+3)")):
        export = export_c(_pid(), "axis")
        driver = type(export)(export.name, export.header, export.source, p).driver
        assert driver.startswith(f"/* axis_driver: measurement,r(k){columns} lines in,")
        assert f"double pv[{p + 1}];" in driver and f"j <= {p};" in driver
        assert "axis_step(&st, y, pv)" in driver


def test_the_files_are_written_into_a_directory_made_for_them(tmp_path):
    """CExport.write makes the directory (and its parents) if missing, writes name.h and
    name.c with the export's text, returns their paths, and writes them again in place."""
    export = export_c(_pid(), "axis")
    out = tmp_path / "a" / "b"
    header, source = export.write(out)
    assert (header, source) == (out / "axis.h", out / "axis.c")
    assert header.read_text(encoding="utf-8") == export.header
    assert source.read_text(encoding="utf-8") == export.source
    assert export.write(str(out)) == (header, source)
    assert sorted(p.name for p in out.iterdir()) == ["axis.c", "axis.h"]


def test_the_comment_block_names_the_design_and_a_value_cannot_close_it():
    """The files' comment block: the design's lines as given, the limits, the sample
    period, the feedforward and its preview, the non-finite policy; a ``*/`` in a value is
    written ``* /`` (the block stays one comment), and no line ends in a space."""
    design = {"model": "MP */ int x;", "note": "", "weights": "Q = 1"}
    for controller, ff in (
        (_pid(on_nonfinite="raise"), "feedforward: none (preview 0)"),
        (FeedforwardController(_pid(), VelocityFeedforward(MP)), "feedforward: velocity"),
    ):
        export = export_c(controller, "axis", design=design)
        for text in (export.header, export.source):
            block = text[: text.index(" */\n") + 4]
            assert block.startswith("/*\n * axis: a controller designed with gantry-rc")
            assert block.count("*/") == 1 and block.count("/*") == 1
            lines = block.splitlines()
            assert " * model: MP * / int x;" in lines and " * note:" in lines
            assert " * weights: Q = 1" in lines and " *" in lines
            assert " * limits: -10.0 .. 10.0 (applied command)" in lines
            assert " * sample period: 0.01 s" in lines
            assert any(line.startswith(" * " + ff) for line in lines)
            policy = controller.on_nonfinite
            assert lines[lines.index(" * sample period: 0.01 s") + 2].endswith(
                f"as on_nonfinite='hold'; the Python controller's policy: {policy}"
            )
            assert not any(line.endswith(" ") for line in text.splitlines())
    assert "#define AXIS_PREVIEW " + str(controller.preview) + "\n" in export.header
    assert "PREVIEW" not in export_c(_pid(), "axis").header


def test_the_design_hash_follows_the_numbers_not_the_words():
    """The hash in the comment block is of the numbers: the same design gives the same hash,
    the design's words do not change it, and each number does (the kernel's, the limits,
    the feedforward's filter or coefficients, the plug-in RC's)."""
    same = _hash(export_c(_pid(), "axis"))
    assert _hash(export_c(_pid(), "other", design={"model": "MP"})) == same
    assert len({same, _hash(export_c(_pid(kp=41.0), "axis"))}) == 2
    assert len({same, _hash(export_c(_pid(limits=Limits(-9.0, 10.0)), "axis"))}) == 2
    slow = MP.__class__(a=(-1.5, 0.5), b=MP.b, dt=0.01)  # ZPETC's numerator is A
    strong = MP.__class__(a=MP.a, b=(4e-4, 2e-4), dt=0.01)  # its denominator B
    for other, differs in ((slow, "numerator"), (strong, "denominator")):
        zpetc = [ZPETCFeedforward(MP), ZPETCFeedforward(other)]
        assert zpetc[0].preview == zpetc[1].preview
        for part in ("numerator", "denominator"):
            same_part = getattr(zpetc[0].design, part) == getattr(zpetc[1].design, part)
            assert same_part == (part != differs)
        hashes = {_hash(export_c(FeedforwardController(_pid(), ff), "axis")) for ff in zpetc}
        assert len(hashes) == 2
    velocity = [VelocityFeedforward(MP), VelocityFeedforward(slow)]
    assert velocity[0].preview == velocity[1].preview
    assert velocity[0].coefficients != velocity[1].coefficients
    hashes = {_hash(export_c(FeedforwardController(_pid(), ff), "axis")) for ff in velocity}
    assert len(hashes) == 2

    assert len({_hash(export_c(_rc(0.5), "axis")), _hash(export_c(_rc(0.6), "axis"))}) == 2


def test_the_plug_in_rc_s_numbers_are_named_in_the_comment_block():
    """The plug-in RC's lines of the comment block: its period, gain, lead, Q's taps, and its
    learning filter's numerator, denominator and preview."""
    rc = _rc(0.5)
    learn = rc.learning_filter
    lines = export_c(rc, "axis").header.splitlines()
    taps = tuple(float(x) for x in lowpass_q(10.0, 0.01, half=5))
    assert f" * plug-in RC: period 40 samples, gain kr 0.5, lead 1, Q of 11 taps {taps!r}" in lines
    assert (
        " * plug-in RC learning filter (ZPETC of the closed loop): numerator "
        f"{learn.design.numerator!r}, denominator {learn.design.denominator!r}, "
        f"preview {learn.preview}"
    ) in lines


def test_names_of_63_characters_are_taken_and_others_refused_with_the_rule():
    """A C identifier of at most 63 characters: a letter or _, then letters, digits or _."""
    for good in ("x" * 63, "_a1", "A_9"):
        assert export_c(_pid(), good).name == good
    for bad in ("x" * 64, "a b", "é", "a\n"):
        with pytest.raises(ExportError) as caught:
            export_c(_pid(), bad)
        assert str(caught.value) == (
            "the name must be a C identifier of at most 63 characters (a letter or _, then "
            f"letters, digits or _); got {bad!r}"
        )


class _Periodic(PIDController):
    def set_period(self, period):  # as a variable-period controller follows its task
        pass


class _Raw(LinearController):
    """A kernel of the rows given: its state named ``lo`` cannot be lowered (the source's own
    name), and runs as Python."""

    def __init__(self):
        rows = (Linear("ut", [(2.0, "e")]), Linear("mu", []), Linear("u", [(1.0, "ut")]))
        spec = KernelSpec(
            state=("lo",), rows=(*rows, Clip("ua", "u", "lo", "hi")), next_state=("lo",)
        )
        self._install(spec, dt=0.01, limits=Limits(-1.0, 1.0), on_nonfinite="hold")


class _Ahead:
    """A generator that is neither ZPETC nor velocity feedforward."""

    preview = 0

    def reset(self):
        pass


def test_what_cannot_be_written_as_c_is_refused_with_its_reason():
    """check_exportable's and export_c's refusals, each message whole: a step of its own, a
    controller that follows its period, a feedforward of another kind, a kernel that cannot
    be lowered; the plug-in RC's inner kernel is what is returned for it."""
    stepped = _pid()
    stepped.step = lambda y, r: 0.0  # a step of its own, not the compiled kernel
    with pytest.raises(ExportError) as caught:
        export_c(stepped, "axis")
    assert str(caught.value) == (
        "a PIDController cannot be written as C: only controllers whose step is a compiled "
        "kernel (controllers.base.LinearController: the NMSS, minimal and PID kinds) or the "
        "plug-in RC around one, with or without ZPETC or velocity feedforward, can"
    )
    with pytest.raises(ExportError) as caught:
        export_c(FeedforwardController(_Periodic(kp=1.0, dt=0.01), ZPETCFeedforward(MP)), "a")
    assert str(caught.value) == (
        "a _Periodic follows the task's period at run time (it re-designs its internal model "
        "when the belt's speed changes), which a C step of fixed numbers cannot do (a "
        "scenario whose belt runs steady exports its fixed design)"
    )
    with pytest.raises(ExportError) as caught:
        export_c(FeedforwardController(_pid(), _Ahead()), "axis")
    assert str(caught.value) == "feedforward _Ahead cannot be written as C"
    raw = _Raw()
    assert check_exportable(raw) is raw
    with pytest.raises(ExportError) as caught:
        export_c(raw, "axis")
    assert str(caught.value) == "the kernel of this _Raw cannot be lowered"
    inner = PIDController(kp=250.0, ki=1200.0, dt=0.01, limits=Limits(-3, 3))
    rc = _rc(inner=inner)
    assert check_exportable(FeedforwardController(rc, VelocityFeedforward(MP))) is inner
    assert check_exportable(rc) is inner


def test_a_double_is_written_with_its_bits_and_a_limit_that_is_not_finite_by_its_name():
    """c_double: a finite double as its C99 hexadecimal literal (the same bits read back),
    INFINITY, -INFINITY and NAN (math.h) for the others."""
    for x in (0.1, -0.0, 1e-310, -1.5e300, 3):
        assert float.fromhex(c_double(x)) == float(x)
        assert math.copysign(1.0, float.fromhex(c_double(x))) == math.copysign(1.0, x)
    assert (c_double(math.inf), c_double(-math.inf), c_double(math.nan)) == (
        "INFINITY",
        "-INFINITY",
        "NAN",
    )


@needs_cc
def test_a_controller_limited_on_one_side_only_steps_as_the_python_one(tmp_path):
    """Limits that are not finite (the default's -inf .. inf, or one side) are exported as
    math.h's infinities: the C step clips only at the finite side, as the Python step."""
    controller = PIDController(kp=2.0, ki=0.5, dt=0.01, limits=Limits(upper=5.0))
    export = export_c(controller, "half")
    assert "static const double half_lower = -INFINITY;" in export.source
    free = export_c(PIDController(kp=2.0, dt=0.01), "free").source
    assert "free_upper = INFINITY;" in free and "free_lower = -INFINITY;" in free
    lib = _compiled(export, tmp_path)
    n = 60
    y = 4.0 * np.sin(np.arange(n) * 0.4)
    r = np.zeros(n)
    expected = np.array([controller.step(float(y[k]), 0.0) for k in range(n)])
    applied, state, _ = _c_run(lib, y, r, n, len(controller.state))
    assert applied.tobytes() == expected.tobytes()
    assert state.tobytes() == np.array(controller.state).tobytes()
    assert expected.max() == 5.0 and expected.min() < -5.0  # clipped above, not below


class _Stateless(LinearController):
    """u = 2 e within the limits: a kernel of no state."""

    def __init__(self):
        rows = (Linear("ut", [(2.0, "e")]), Linear("mu", []), Linear("u", [(1.0, "ut")]))
        spec = KernelSpec(state=(), rows=(*rows, Clip("ua", "u", "lo", "hi")), next_state=())
        self._install(spec, dt=0.01, limits=Limits(-1.0, 1.0), on_nonfinite="hold")


@needs_cc
def test_a_kernel_of_no_state_is_written_and_steps_as_the_python_one(tmp_path):
    """A kernel with an empty state still has a state struct C accepts (-pedantic: no
    array of zero length) and steps as the Python kernel, non-finite measurements held."""
    controller = _Stateless()
    assert controller.state == ()
    export = export_c(controller, "bare")
    assert "double s[1];" in export.header
    lib = _compiled(export, tmp_path)
    y = np.array([0.1, -0.3, 0.7, math.nan, -0.2, math.inf, 0.05])
    expected = np.array([controller.step(float(v), 0.0) for v in y])
    applied, _, pred = _c_run(lib, y, np.zeros(len(y)), len(y), 0)
    assert not pred.any()  # the prediction of no term: 0.0 (KernelSpec's default)
    assert applied.tobytes() == expected.tobytes()
    assert list(expected[:3]) == [0.2, -0.6, 1.0] and expected[3] == expected[2]


def test_the_files_are_utf_8_whatever_the_locale_s_encoding(tmp_path):
    """CExport.write writes UTF-8 (what a C compiler reads) even where the locale's
    encoding is ASCII: a design's text beyond ASCII is kept in both files' comment block."""
    import os
    import sys
    from pathlib import Path

    script = (
        "import sys\n"
        "from controllers import PIDController\n"
        "from controllers.export import export_c\n"
        "design = {'model': 'M\\u00fcller'}\n"
        "export = export_c(PIDController(kp=1.0, dt=0.01), 'axis', design=design)\n"
        "export.write(sys.argv[1])\n"
    )
    env = {**os.environ, "LC_ALL": "C", "PYTHONCOERCECLOCALE": "0", "PYTHONUTF8": "0"}
    done = subprocess.run(
        [sys.executable, "-c", script, str(tmp_path)],
        cwd=Path(__file__).resolve().parents[2],
        env=env,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    for name in ("axis.h", "axis.c"):
        assert " * model: M\u00fcller\n".encode() in (tmp_path / name).read_bytes()


@needs_cc
@pytest.mark.parametrize("limits", [Limits(-10.0, 10.0), Limits(0.5, 10.0)], ids=["0", "0.5"])
def test_a_non_finite_first_measurement_holds_the_command_at_rest(limits, tmp_path):
    """Before its first step the exported controller is at rest, its command 0 clipped to
    the limits: a first measurement that is not finite holds that command, as the Python
    controller's ``on_nonfinite="hold"`` does."""
    controller = _pid(limits=limits)
    lib = _compiled(export_c(controller, "rest"), tmp_path)
    y = np.array([math.nan, math.inf, 0.3, -0.2])
    expected = np.array([controller.step(float(v), 0.0) for v in y])
    applied, state, _ = _c_run(lib, y, np.zeros(len(y)), len(y), len(controller.state))
    assert applied.tobytes() == expected.tobytes()
    assert state.tobytes() == np.array(controller.state).tobytes()
    assert list(expected[:2]) == [limits.clip(0.0)] * 2


def test_the_design_hash_follows_the_feedforward_s_preview():
    """Two ZPETC generators of one filter whose previews differ (the second plant has one
    more sample of input delay) are two designs: their hashes differ."""
    delayed = MP.__class__(a=MP.a, b=MP.b, dt=MP.dt, input_delay=1)
    zpetc = [ZPETCFeedforward(MP), ZPETCFeedforward(delayed)]
    assert zpetc[1].preview == zpetc[0].preview + 1
    for part in ("numerator", "denominator"):
        assert getattr(zpetc[0].design, part) == getattr(zpetc[1].design, part)
    hashes = {_hash(export_c(FeedforwardController(_pid(), ff), "axis")) for ff in zpetc}
    assert len(hashes) == 2


_TWO_AXES = """
#include "ax.h"
#include "ay.h"

double both(double y, double r)
{
    ax_state sx;
    ay_state sy;
    ax_init(&sx);
    ay_init(&sy);
    return ax_step(&sx, y, r) + ay_step(&sy, y, r);
}
"""


@needs_cc
def test_two_exported_controllers_compile_in_one_file(tmp_path):
    """A drive's firmware includes the headers of two axes' controllers in one source: each
    header has a guard of its own (an include guard shared by both would hide the second)."""
    for name in ("ax", "ay"):
        export_c(_pid(), name).write(tmp_path)
    (tmp_path / "both.c").write_text(_TWO_AXES, encoding="utf-8")
    done = subprocess.run(
        [CC, *FLAGS, "-c", "both.c", "-o", "both.o"], cwd=tmp_path, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr


@needs_cc
def test_the_source_refuses_to_compile_with_fast_math(tmp_path):
    """Fast math breaks the Python controller's bits (it reassociates sums and assumes no
    NaN), so the source stops the compiler with a message naming the rule."""
    export_c(_pid(), "axis").write(tmp_path)
    done = subprocess.run(
        [CC, *FLAGS, "-ffast-math", "-c", "axis.c", "-o", "axis.o"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert done.returncode != 0
    assert "axis.c must be compiled without fast math: its bits are IEEE double's" in done.stderr
    plain = subprocess.run(
        [CC, *FLAGS, "-c", "axis.c", "-o", "axis.o"], cwd=tmp_path, capture_output=True, text=True
    )
    assert plain.returncode == 0, plain.stderr


# test_export's driver, from a state whose every byte was 0xff (NaNs and -1s) before N_init
_POISONED = _DRIVER.replace(
    "    {name}_init(&st);\n",
    "    memset(&st, 0xff, sizeof st);  /* whatever the memory held before */\n"
    "    {name}_init(&st);\n",
)


@needs_cc
@pytest.mark.parametrize("kind", ["pid", "plug-in rc"])
def test_init_sets_the_whole_state_whatever_its_memory_held(kind, tmp_path):
    """N_init puts every part of the state at rest, the plug-in RC's period memory included:
    from a state whose bytes were all 0xff (NaNs and -1s), the exported controller steps as
    the Python one from rest, to the bit, over two periods."""
    assert _POISONED != _DRIVER
    controller = _pid() if kind == "pid" else _rc(0.6)
    export = export_c(controller, "axis")
    assert export.preview == 0
    lib = _compiled(export, tmp_path, driver=_POISONED)
    n = 80
    r = 0.02 * np.sin(np.arange(n) * 2 * math.pi / 40)
    y = r + 1e-3 * np.cos(np.arange(n) * 1.7)
    nstate = len(controller.state if kind == "pid" else controller.inner.state)
    expected = [controller.step(float(y[k]), float(r[k])) for k in range(n)]
    applied, _, _ = _c_run(lib, y, r, n, nstate)
    assert applied.tobytes() == np.array(expected).tobytes()
