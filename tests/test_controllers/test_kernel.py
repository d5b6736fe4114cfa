import dataclasses
import gc
import linecache
import math
import traceback
import types

import numpy as np
import pytest

from controllers import (
    ConfigurationError,
    Limits,
    NonFiniteCommandError,
    PIDController,
    PlantSimulator,
    nmss_controller,
)
from controllers.kernel import (
    KERNELS_VARIABLE,
    Clip,
    Difference,
    Grouped,
    KernelSpec,
    Linear,
    Subtracted,
    compile_loop,
    compile_step,
    lower_step,
)
from controllers.kernel_rows import renamed_expression, tuple_source

from .cases import CS2, CS2_DC, CS2_LIMITS

SATURATION = "ua = lo if u < lo else (hi if u > hi else u)"


def test_rows_render_as_python_statements():
    assert Linear("y", [(2.5, "a"), (0.0, "b"), (1.0, "c"), (-1.0, "d")]).source() == (
        "y = 2.5*a + c + -d"
    )
    assert Linear("mu", []).source() == "mu = 0.0"
    assert Subtracted("inn", [(0.5, "p0"), (-2.0, "p1")], base="c").source() == (
        "inn = c - (0.5*p0 + -2.0*p1)"
    )
    assert Subtracted("ut", [(3.0, "e"), (1.0, "i1")]).source() == "ut = -(3.0*e + i1)"
    assert Difference("u", "ut", "mu").source() == "u = ut - mu"
    assert Clip("ua", "u", "lo", "hi").source() == SATURATION


def test_renaming_replaces_names_not_text():
    # "e" must not be renamed inside "e1" nor inside the coefficient 1e-05.
    names = {"e": "P_e", "u": "P_u", "lo": "P_lo"}
    assert Linear("u", [(1e-05, "e"), (2.0, "e1")]).renamed(names).source() == (
        "P_u = 1e-05*P_e + 2.0*e1"
    )
    assert Clip("u", "u", "lo", "hi").renamed(names).source() == (
        "P_u = P_lo if P_u < P_lo else (hi if P_u > hi else P_u)"
    )


def test_spec_renders_the_step():
    spec = KernelSpec(
        state=("x",),
        rows=(
            Linear("ut", [(-2.0, "x")]),
            Linear("mu", []),
            Linear("u", [(1.0, "ut")]),
            Clip("ua", "u", "lo", "hi"),
        ),
        next_state=(Grouped([(0.5, "x"), (1.0, "ua")]),),
        prediction=[(3.0, "x")],
    )
    source, kernel = compile_step(spec, tuple, "test kernel")
    assert source == (
        "def kernel(s, e, lo, hi, fault):\n"
        "    x, = s\n"
        "    ut = -2.0*x\n"
        "    mu = 0.0\n"
        "    u = ut\n"
        f"    {SATURATION}\n"
        # the next state and the prediction: sums of their own, registers 8 and 9 (after
        # x, e, lo, hi and the rows' four)
        "    _t8 = 0.5*x + ua\n"
        "    _t9 = 3.0*x\n"
        "    _z = u + _t8\n"
        "    if _z - _z != 0.0:\n"
        "        _refuse_nonfinite(u, (_t8,))\n"
        "    s[:] = (_t8,)\n"
        "    return _new(Internals, (e, u, ua, ut, mu, ua != u, fault, _t9))\n"
    )
    s = [1.0]
    assert kernel(s, 0.0, -1.5, 1.5, False) == (0.0, -2.0, -1.5, -2.0, 0.0, True, False, 3.0)
    assert s == [-1.0]
    # A non-finite command (u = -2x overflows, or is NaN) is refused, the state untouched.
    for x in (1e308, math.inf, math.nan):
        s = [x]
        with pytest.raises(NonFiniteCommandError, match="the state is unchanged"):
            kernel(s, 0.0, -math.inf, math.inf, False)
        assert s[0] is x
    # A finite command whose next state overflows: x' = 0.5 x + ua with ua pinned at 1e308.
    s = [1.7e308]
    with pytest.raises(NonFiniteCommandError, match=r"entries \[0\]"):
        kernel(s, 0.0, 1e308, 1e308, False)
    assert s == [1.7e308]
    # Only the check's sum u + x' overflows, every entry is finite: the step goes through.
    s = [8e307]
    out = kernel(s, 0.0, -1.7e308, -1.7e308, False)
    assert out[1] == -1.6e308 and s == [0.5 * 8e307 - 1.7e308]


def test_spec_refuses_a_next_state_of_the_wrong_length():
    with pytest.raises(ValueError, match="kernel has 2 states but 1 next-state"):
        KernelSpec(state=("a", "b"), rows=(), next_state=("a",))


def _raised(call) -> tuple[BaseException, str]:
    with pytest.raises(TypeError) as info:
        call()
    return info.value, "".join(traceback.format_exception(info.value))


@pytest.fixture
def python_kernels(monkeypatch):
    """The generated Python kernels (the C extension's, where built, have no source lines)."""
    monkeypatch.setenv(KERNELS_VARIABLE, "python")


def test_traceback_through_a_controller_kernel_shows_the_generated_line(python_kernels):
    c = nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS)
    # A limit that is not a number fails in the saturation row.
    exc, text = _raised(lambda: c.kernel([0.0] * c.state_size, 0.1, "low", 1.0, False))
    frame = traceback.extract_tb(exc.__traceback__)[-1]
    assert frame.filename.startswith("<NMSSRepetitiveController kernel ")
    assert frame.line == SATURATION
    assert f"    {SATURATION}\n" in text


def test_each_kernel_has_its_own_file_name(python_kernels):
    a = PIDController(kp=1.0, ki=2.0, dt=0.01)
    b = PIDController(kp=3.0, dt=0.01)
    fa, fb = a.kernel.__code__.co_filename, b.kernel.__code__.co_filename
    assert fa != fb
    assert "".join(linecache.getlines(fa)) == a.kernel_source
    assert "".join(linecache.getlines(fb)) == b.kernel_source
    del a
    gc.collect()
    assert fa not in linecache.cache
    assert fb in linecache.cache


def test_traceback_through_the_plant_and_the_fused_loop_shows_the_generated_line():
    sim = PlantSimulator(CS2, limits=Limits(-1.0, 1.0))
    # (advance() itself refuses a non-finite input before the kernel: call the kernel.)
    exc, text = _raised(lambda: sim._advance(list(sim._s), "x", 0.0))
    assert traceback.extract_tb(exc.__traceback__)[-1].filename.startswith("<PlantSimulator ")
    assert "    u = lo if u < lo else (hi if u > hi else u)\n" in text
    c = nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS)
    plant = PlantSimulator(CS2).spec
    _, run = compile_loop(c.kernel_spec, plant, "closed loop")
    cs, ps = list(c.state), [0.0] * len(plant.state)
    exc, text = _raised(lambda: run(cs, ps, ["r"], [0.0], [0.0], -1.0, 1.0, -1.0, 1.0))
    assert traceback.extract_tb(exc.__traceback__)[-1].filename.startswith("<closed loop ")
    assert "    e = P_y0 + v - r\n" in text


def test_kernel_run_outside_then_resumed_equals_stepping():
    stepped = nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS)
    outside = nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS)
    s = list(outside.state)
    for k in range(40):
        y = 0.1 * k - 1.0
        stepped.step(y, 1.0)
        last = outside.kernel(s, y - 1.0, -2.5, 2.5, False)
    assert outside.state == (0.0,) * outside.state_size  # the kernel left it alone
    assert tuple(s) == stepped.state
    outside.resume(s, last)
    assert outside.state == tuple(s)
    assert outside.internals == stepped.internals
    assert outside.snapshot().values == stepped.snapshot().values


def test_resume_refuses_a_state_of_the_wrong_size():
    c = nmss_controller(CS2, CS2_DC)
    with pytest.raises(ConfigurationError, match=f"state must hold {c.state_size} values"):
        c.resume([0.0], c.internals)


def test_without_the_c_extension_the_python_kernels_run():
    # A build without a C compiler has no controllers._ckernel: the same controllers are
    # built, with the Python kernels (in a fresh interpreter, where the import fails).
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['controllers._ckernel'] = None\n"
        "from controllers.kernel import kernel_backend\n"
        "from controllers import PIDController\n"
        "c = PIDController(kp=2.0, ki=1.0, dt=0.01)\n"
        "print(kernel_backend(), type(c.kernel).__name__, c.step(0.5, 1.0))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    backend, kind, command = out.stdout.split()
    assert (backend, kind) == ("python", "function")
    assert float(command) == PIDController(kp=2.0, ki=1.0, dt=0.01).step(0.5, 1.0)


def _evaluated(spec, s, e, lo, hi):
    """The spec's rows evaluated one by one here, each sum left to right in the spec's own
    order of terms (zero coefficients left out), not through the lowering: the next state
    and the signals (u, ua, ut, mu, prediction)."""
    env = dict(zip(spec.state, s, strict=True)) | {"e": e, "lo": lo, "hi": hi}

    def total(pairs):
        kept = [(c, n) for c, n in pairs if c != 0.0]
        values = [env[n] if c == 1.0 else -env[n] if c == -1.0 else c * env[n] for c, n in kept]
        acc = values[0] if values else 0.0
        for v in values[1:]:
            acc = acc + v
        return acc

    def expression(x):
        if isinstance(x, str):
            return env[x]
        return total(x.terms if isinstance(x, Grouped) else x)

    for row in spec.rows:
        if isinstance(row, Linear):
            env[row.target] = total(row.terms)
        elif isinstance(row, Subtracted):
            summed = total(row.terms)
            env[row.target] = -summed if row.base is None else env[row.base] - summed
        elif isinstance(row, Difference):
            env[row.target] = env[row.left] - env[row.right]
        else:
            x, low, high = env[row.value], env[row.lo], env[row.hi]
            env[row.target] = low if x < low else (high if x > high else x)
    following = [expression(x) for x in spec.next_state]
    signals = [env[k] for k in ("u", "ua", "ut", "mu")] + [expression(spec.prediction)]
    return following, signals


def _designed_specs():
    from controllers import minimal_controller

    from .cases import CS1_D, CS1_M

    return [
        nmss_controller(CS1_M, CS1_D, limits=Limits(-10.0, 10.0)).kernel_spec,
        minimal_controller(CS2, CS2_DC, limits=CS2_LIMITS).kernel_spec,
        PIDController(kp=2.0, ki=0.5, kd=0.1, dt=0.01).kernel_spec,
    ]


def _agrees(spec, rng) -> bool:
    _, kernel = compile_step(spec, tuple, "independent check")
    for _ in range(40):
        s = rng.normal(0.0, 1.0, len(spec.state)).tolist()
        e = float(rng.normal(0.0, 1.0))
        want_next, want = _evaluated(spec, s, e, -0.5, 0.5)
        out = kernel(s, e, -0.5, 0.5, False)
        got = [out[1], out[2], out[3], out[4], out[7]]
        if np.array(got).tobytes() != np.array(want).tobytes():
            return False
        if np.array(s).tobytes() != np.array(want_next).tobytes():
            return False
    return True


@pytest.mark.parametrize("backend", ["c", "python"])
def test_the_kernels_sum_each_row_in_the_specs_order(monkeypatch, backend):
    """The compiled kernels (C and Python, both from the one lowering) against the spec's
    rows evaluated here term by term: the same bits, on designed controllers."""
    monkeypatch.setenv(KERNELS_VARIABLE, backend)
    rng = np.random.default_rng(7)
    for spec in _designed_specs():
        assert _agrees(spec, rng)


@pytest.mark.parametrize("backend", ["c", "python"])
def test_a_sum_reordered_in_the_lowering_is_caught(monkeypatch, backend):
    """The check above catches a lowering that sums one row in another order: the longest
    sum's terms reversed in kernel.lower_step make the kernels disagree with the spec."""
    from controllers import kernel as kernel_module

    monkeypatch.setenv(KERNELS_VARIABLE, backend)
    honest = kernel_module.lower_step

    def reordered(spec):
        lowered = honest(spec)
        rows = list(kernel_module.lowered_rows(lowered))
        longest = max(
            (r for r in rows if r[0] in ("linear", "negated")), key=lambda r: len(r[2][0][0])
        )
        code, coef, pc, pk = list(lowered.code), list(lowered.coef), 0, 0
        for op, t, args in rows:
            pc += 2
            if op in ("linear", "negated", "subtracted"):
                if op == "subtracted":
                    pc += 1
                regs, coefs = args[-1]
                if (op, t, args) == longest:
                    code[pc + 1 : pc + 1 + len(regs)] = regs[::-1]
                    coef[pk : pk + len(coefs)] = coefs[::-1]
                pc, pk = pc + 1 + len(regs), pk + len(coefs)
            else:
                pc += 2 if op == "difference" else 3
        return dataclasses.replace(lowered, code=tuple(code), coef=tuple(coef))

    spec = _designed_specs()[0]  # the NMSS: sums of many terms
    assert _agrees(spec, np.random.default_rng(7))
    monkeypatch.setattr(kernel_module, "lower_step", reordered)
    assert not _agrees(spec, np.random.default_rng(7))


def test_rows_and_specs_are_values_whatever_iterables_built_them():
    # The documented storage: terms a tuple of (float, str), the spec's fields tuples, a sum
    # given as a list normalized as one given as a tuple: equal specs, and hashable.
    assert Linear("y", [(2, "a")]).terms == ((2.0, "a"),)
    assert type(Linear("y", [(2, "a")]).terms[0][0]) is float
    assert Grouped([(1, "x")]).terms == ((1.0, "x"),)
    assert Subtracted("t", [(3, "x")]).terms == ((3.0, "x"),)
    rows = [Linear("ut", [(-2, "x")]), Linear("mu", []), Linear("u", [(1, "ut")])]
    built = KernelSpec(
        state=["x", "z"],
        rows=[*rows, Clip("ua", "u", "lo", "hi")],
        next_state=[Grouped([(1, "x")]), [(0.5, "x"), (1, "ua")]],
        prediction=[(3, "x")],
    )
    rows = (Linear("ut", ((-2.0, "x"),)), Linear("mu", ()), Linear("u", ((1.0, "ut"),)))
    canonical = KernelSpec(
        state=("x", "z"),
        rows=(*rows, Clip("ua", "u", "lo", "hi")),
        next_state=(Grouped(((1.0, "x"),)), ((0.5, "x"), (1.0, "ua"))),
        prediction=((3.0, "x"),),
    )
    assert built == canonical
    assert hash(built) == hash(canonical)
    assert built.state == ("x", "z") and built.assigned == ("ut", "mu", "u", "ua")


def test_renaming_keeps_the_names_not_in_the_map():
    names = {"a": "P_a", "b": "P_b"}
    assert Linear("t", [(2.0, "a"), (1.0, "c")]).renamed(names) == Linear(
        "t", [(2.0, "P_a"), (1.0, "c")]
    )
    assert Subtracted("a", [(0.5, "b"), (1.0, "c")], base="b").renamed(names) == Subtracted(
        "P_a", [(0.5, "P_b"), (1.0, "c")], base="P_b"
    )
    assert Subtracted("t", [(0.5, "c")], base="c").renamed(names) == Subtracted(
        "t", [(0.5, "c")], base="c"
    )
    assert Subtracted("t", [(0.5, "a")]).renamed(names).source() == "t = -(0.5*P_a)"
    assert Difference("a", "b", "c").renamed(names) == Difference("P_a", "P_b", "c")
    assert Difference("c", "a", "b").renamed(names) == Difference("c", "P_a", "P_b")


def test_an_expression_renamed_keeps_its_names_not_in_the_map_and_an_empty_tuple_is_written():
    """renamed_expression renames a name, a Grouped sum and a sum as the rows do, a name not
    in the map kept; tuple_source writes ``(a, b,)``, and ``()`` for no expression."""
    names = {"a": "P_a"}
    assert renamed_expression("a", names) == "P_a"
    assert renamed_expression("c", names) == "c"
    assert renamed_expression(Grouped([(2.0, "a"), (1.0, "c")]), names) == Grouped(
        [(2.0, "P_a"), (1.0, "c")]
    )
    assert renamed_expression(((0.5, "c"), (1.0, "a")), names) == ((0.5, "c"), (1.0, "P_a"))
    assert tuple_source([]) == "()"
    assert tuple_source(["x", Grouped([(2.0, "y")]), ((1.0, "z"), (-1.0, "w"))]) == (
        "(x, (2.0*y), z + -w,)"
    )


def test_a_lowered_register_is_named_as_in_the_spec_or_by_its_number():
    """LoweredStep.name: the spec's name of a register (its state, e, lo, hi, a row's
    target), ``_t<reg>`` for an intermediate sum and for a register beyond the names kept (a
    step built without them)."""
    rows = (Linear("ut", [(2.0, "e"), (1.0, "x")]), Linear("mu", []), Linear("u", [(1.0, "ut")]))
    spec = KernelSpec(
        state=("x",), rows=(*rows, Clip("ua", "u", "lo", "hi")), next_state=([(0.5, "x")],)
    )
    lowered = lower_step(spec)
    assert [lowered.name(r) for r in range(8)] == ["x", "e", "lo", "hi", "ut", "mu", "u", "ua"]
    assert lowered.nreg == len(lowered.names) == 10  # the next state's and prediction's sums
    assert lowered.name(8) == "_t8" and lowered.name(9) == "_t9"
    bare = dataclasses.replace(lowered, names=lowered.names[:4])
    assert [bare.name(r) for r in (3, 4, 5)] == ["hi", "_t4", "_t5"]


def test_the_spec_names_both_lengths_when_they_differ():
    with pytest.raises(ValueError, match=r"^kernel has 1 states but 2 next-state expressions$"):
        KernelSpec(state=("a",), rows=(), next_state=("a", "a"))


def _overflow_spec():
    # u = c e (c = 1e308: a finite coefficient), x' = x * 1e308 + e: either may overflow alone.
    rows = (Linear("ut", [(1e308, "e")]), Linear("mu", []), Linear("u", [(1.0, "ut")]))
    return KernelSpec(
        state=("x",),
        rows=(*rows, Clip("ua", "u", "lo", "hi")),
        next_state=([(1e308, "x"), (1.0, "e")],),
    )


@pytest.mark.parametrize("backend", ["c", "python"])
def test_a_step_is_refused_when_the_command_or_the_state_alone_is_not_finite(backend, monkeypatch):
    monkeypatch.setenv(KERNELS_VARIABLE, backend)
    _, kernel = compile_step(_overflow_spec(), tuple, "overflow")
    s = [10.0]  # a finite command u = 1e308 * 1e-8, a next state 1e309 + 1e-8: inf
    with pytest.raises(NonFiniteCommandError, match=r"u = 1e\+300 or next state .*entries \[0\]"):
        kernel(s, 1e-8, -math.inf, math.inf, False)
    assert s == [10.0]
    s = [0.0]  # the command 1e308 * 10 = inf, the next state 0 * 1e308 + 10 finite
    with pytest.raises(NonFiniteCommandError, match=r"u = inf or next state .*entries \[\]"):
        kernel(s, 10.0, -math.inf, math.inf, False)
    assert s == [0.0]
    assert kernel(s, 1e-308, -math.inf, math.inf, False)[1] == 1e-308 * 1e308  # both finite
    assert s == [1e-308]


def test_a_long_backend_value_is_shown_cut(monkeypatch):
    from controllers.kernel import kernel_backend

    monkeypatch.setenv(KERNELS_VARIABLE, "x" * 40)
    with pytest.raises(ValueError) as info:
        kernel_backend()
    assert str(info.value) == (
        f"{KERNELS_VARIABLE}={'x' * 40!r} is not a kernel backend; use one of c, python"
    )
    monkeypatch.setenv(KERNELS_VARIABLE, "y" * 41)
    with pytest.raises(ValueError) as info:
        kernel_backend()
    assert str(info.value).startswith(f"{KERNELS_VARIABLE}={'y' * 40!r}... (41 characters) is")


def test_dropping_a_kernel_after_linecache_was_cleared_reports_nothing(monkeypatch):
    # linecache.clearcache() (as tools that reload sources call it) drops the kernels' lines;
    # the kernels' own clean-up must then find nothing to remove, quietly.
    import sys

    reported = []
    monkeypatch.setattr(sys, "unraisablehook", reported.append)
    c = PIDController(kp=1.0, ki=2.0, dt=0.01)
    plant = PlantSimulator(CS2)  # a plant's update has its entry too
    linecache.clearcache()
    del c, plant
    gc.collect()
    assert reported == []


def _stepped_loop(cspec, pspec, rs, ms, vs, lo, hi, plo, phi):
    """The closed loop run by the two step kernels in turn (compile_step, compile_plant)."""
    from controllers import Internals
    from controllers.kernel import compile_plant

    _, step = compile_step(cspec, Internals, "controller")
    _, advance = compile_plant(pspec, plo, phi, "plant")
    cs, ps = [0.0] * len(cspec.state), [0.0] * len(pspec.state)
    cols, last = ([], [], [], [], []), None
    for r, m, v in zip(rs, ms, vs, strict=True):
        y = ps[0]
        last = step(cs, y + v - r, lo, hi, False)
        for col, x in zip(
            cols,
            (y, last.command, last.applied, last.u_tilde, last.disturbance_estimate),
            strict=True,
        ):
            col.append(x)
        if not math.isfinite(advance(ps, last.applied, m)):
            break
    return cols, last, cs, ps


# A plant of every row kind, state entries of every expression kind, and two outputs kept.
TEST_PLANT = KernelSpec(
    state=("y0", "y1", "w", "z"),
    rows=(
        Linear("v0", [(1.0, "u"), (1.0, "mu")]),
        Subtracted("g", [(-1.2, "y0"), (0.5, "y1")]),
        Subtracted("h", [(0.25, "w")], base="g"),
        Difference("k", "h", "z"),
        Linear("y", [(1.0, "k"), (2.0, "v0"), (1.5, "z")]),
    ),
    next_state=("y", "y0", Grouped([(0.5, "w"), (0.25, "v0")]), [(0.9, "z"), (0.05, "y")]),
)


def test_the_fused_loop_is_the_two_step_kernels_in_turn():
    c = nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS)
    rs = [math.sin(0.1 * k) for k in range(120)]
    ms = [0.3 if 40 <= k < 80 else 0.0 for k in range(120)]
    vs = [0.001 * math.cos(1.7 * k) for k in range(120)]
    args = (rs, ms, vs, -2.5, 2.5, -0.8, 0.9)  # the plant's limits narrower than the command's
    _, run = compile_loop(c.kernel_spec, TEST_PLANT, "closed loop")
    cs, ps = [0.0] * c.state_size, [0.0] * len(TEST_PLANT.state)
    columns, last = run(cs, ps, *args)
    want, want_last, want_cs, want_ps = _stepped_loop(c.kernel_spec, TEST_PLANT, *args)
    assert [list(col) for col in columns] == [list(col) for col in want]
    assert len(columns[0]) == 120
    assert max(columns[2]) > 0.9 and min(columns[2]) < -0.8  # the plant's limits clip
    assert tuple(last) == tuple(want_last) and last[7] != 0.0  # its prediction too
    assert cs == want_cs and ps == want_ps


def test_the_fused_loop_stops_at_the_first_non_finite_output():
    c = nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS)
    steps = 80
    ms = [0.0] * 10 + [1e308] * (steps - 10)  # 2 v0 overflows: y = inf at sample 11
    args = ([1.0] * steps, ms, [0.0] * steps, -2.5, 2.5, -1.0, 1.0)
    _, run = compile_loop(c.kernel_spec, TEST_PLANT, "closed loop")
    cs, ps = [0.0] * c.state_size, [0.0] * len(TEST_PLANT.state)
    columns, last = run(cs, ps, *args)
    want, want_last, want_cs, want_ps = _stepped_loop(c.kernel_spec, TEST_PLANT, *args)
    assert len(want[0]) == 11  # y(11) = 2 (u + 1e308) + ... = inf: sample 10 is the last
    assert [list(col) for col in columns] == [list(col) for col in want]
    assert tuple(last) == tuple(want_last) and cs == want_cs
    assert [repr(x) for x in ps] == [repr(x) for x in want_ps]  # inf or nan entries
    assert not math.isfinite(ps[0])


def _unlowered_spec():
    # A row named with a leading underscore: not lowered (the generated source's own names
    # start so), compiled from its rows as written. u = 2 e + 0.5 x, x' = 2 ua, y' = x.
    rows = (Linear("_w", [(2.0, "e")]), Linear("ut", [(1.0, "_w"), (0.5, "x")]))
    rows += (Linear("mu", []), Linear("u", [(1.0, "ut")]), Clip("ua", "u", "lo", "hi"))
    return KernelSpec(state=("x", "y"), rows=rows, next_state=([(1.0, "ua"), (1.0, "ua")], "x"))


@pytest.mark.parametrize("backend", ["c", "python"])
def test_a_spec_compiled_from_its_rows_steps_and_refuses_as_documented(backend, monkeypatch):
    monkeypatch.setenv(KERNELS_VARIABLE, backend)
    _, kernel = compile_step(_unlowered_spec(), tuple, "rows kernel")
    assert kernel.__code__.co_filename.startswith("<rows kernel ")
    s = [1.0, 3.0]
    out = kernel(s, 0.25, -0.5, 0.75, False)
    assert out[1:3] == (2 * 0.25 + 0.5 * 1.0, 0.75) and s == [1.5, 1.0]
    # x' = 2 ua overflows while u and the shifted y' = x are finite: refused, s unchanged.
    s = [1.0, 3.0]
    with pytest.raises(NonFiniteCommandError, match=r"entries \[0\]"):
        kernel(s, 0.25, 1e308, 1e308, False)
    assert s == [1.0, 3.0]


def test_the_c_kernels_python_fallback_shows_the_controllers_file_name(monkeypatch):
    # On the C kernels a limit that is not a number is handed to the Python kernel (compiled
    # on first use): its traceback names the controller's kernel too.
    monkeypatch.setenv(KERNELS_VARIABLE, "c")
    c = nmss_controller(CS2, CS2_DC, limits=CS2_LIMITS)
    exc, _ = _raised(lambda: c.kernel([0.0] * c.state_size, 0.1, "low", 1.0, False))
    frame = traceback.extract_tb(exc.__traceback__)[-1]
    assert frame.filename.startswith("<NMSSRepetitiveController kernel ")


def test_rows_are_lowered_to_the_documented_instructions_and_refused_where_they_cannot_be():
    """RowLowering (the one lowering of a kernel's and a memory step's rows): the inputs'
    registers first (a name given twice once), each new target the next register and a
    target assigned again its own; each row the instruction LoweredRow documents, reads in a
    row one instruction (the operation, their count, then each read's target, memory and
    reach), zero terms left out of a sum but kept in an accumulated one; and a row that
    cannot be lowered refused: a name not yet assigned, a coefficient not finite, a division
    by zero, a memory it does not hold or reads beyond, an append to a memory of no entry."""
    from controllers.kernel_lowering import OPCODES, LoweredSum, RowLowering, lowered_rows
    from controllers.memory_rows import Accumulated, Product, Push, Quotient, Select, Tap

    memories = (("M", 3), ("Z", 0))
    lowering = RowLowering(("e", "x", "e"), memories)
    assert lowering.registers == {"e": 0, "x": 1} and lowering.size == 2
    assert lowering.memories == {"M": (0, 3), "Z": (1, 0)}
    rows = (
        Tap("a", "M", 2),
        Tap("b", "M", 0),
        Push("M", "a"),
        Tap("c", "M", 1),
        Product("p", "c", 2.5),
        Quotient("q", "p", -4.0),
        Accumulated("w", [(0.0, "e"), (2.0, "x")], [(0.0, "q")]),
        Linear("y", [(0.0, "e"), (3.0, "x")]),
        Select("s", "x", "y", "w"),
        Subtracted("d", [(1.0, "e")], base="s"),
        Subtracted("n", [(2.0, "d")]),
        Difference("f", "n", "d"),
        Clip("g", "f", "e", "x"),
        Linear("a", [(1.0, "g")]),  # assigned again: its own register
    )
    assert all(lowering.row(row) for row in rows)
    assert lowering.size == 14 and lowering.registers["a"] == 2 and lowering.registers["g"] == 13
    assert lowering.code[:8] == [OPCODES["tap"], 2, 2, 0, 2, 3, 0, 0]
    sums = {
        "w": (LoweredSum((0, 1), (0.0, 2.0)), LoweredSum((6,), (0.0,))),
        "y": (LoweredSum((1,), (3.0,)),),
    }
    written = types.SimpleNamespace(code=tuple(lowering.code), coef=tuple(lowering.coef))
    assert list(lowered_rows(written)) == [
        ("tap", 2, (0, 2)),
        ("tap", 3, (0, 0)),
        ("push", 0, (2,)),
        ("tap", 4, (0, 1)),
        ("product", 5, (4, 2.5)),
        ("quotient", 6, (5, -4.0)),
        ("accumulated", 7, sums["w"]),
        ("linear", 8, sums["y"]),
        ("select", 9, (1, 8, 7)),
        ("subtracted", 10, (9, LoweredSum((0,), (1.0,)))),
        ("negated", 11, (LoweredSum((10,), (2.0,)),)),
        ("difference", 12, (11, 10)),
        ("clip", 13, (12, 0, 1)),
        ("linear", 2, (LoweredSum((13,), (1.0,)),)),
    ]
    lowering.begin()  # a new instruction list, the registers kept
    assert (lowering.code, lowering.coef, lowering.size) == ([], [], 14)
    assert lowering.row(Tap("z", "M", 0)) and lowering.code == [OPCODES["tap"], 1, 14, 0, 0]
    assert lowering.fresh() == 15 and lowering.size == 16
    for refused in (
        Tap("t", "M", 3),  # beyond M's 3 entries
        Tap("t", "M", -1),
        Tap("t", "Q", 0),  # no such memory
        Push("Z", "e"),  # a memory of no entry
        Push("Q", "e"),
        Push("M", "u"),  # u not assigned
        Product("t", "e", math.inf),
        Product("t", "e", math.nan),
        Product("t", "u", 2.0),
        Quotient("t", "e", 0.0),
        Quotient("t", "e", -0.0),
        Quotient("t", "e", math.inf),
        Accumulated("t", [(1.0, "e")], [(math.nan, "x")]),
        Accumulated("t", [(1.0, "u")]),
        Linear("t", [(math.inf, "e")]),
        Linear("t", [(1.0, "e"), (1.0, "u")]),
        Subtracted("t", [(1.0, "e")], base="u"),
        Subtracted("t", [(1.0, "u")], base="e"),
        Difference("t", "e", "u"),
        Clip("t", "e", "u", "x"),
        Select("t", "u", "e", "x"),
    ):
        assert not RowLowering(("e", "x"), memories).row(refused), refused
