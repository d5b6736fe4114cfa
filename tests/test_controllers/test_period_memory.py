"""The plug-in RC's period memory in C (controllers/_ckernel_memory.c's PeriodMemory) gives the
Python reference's bits (controllers.period_memory.PeriodMemory): two plug-in RCs, one
built on either backend, are stepped side by side through saturation, tracking, non-finite
inputs (held and refused), overflows, snapshots, restores and resets, and every signal and
every memory entry must be the same double. The C type itself refuses what it cannot run,
and the plug-in RC exported as C (controllers.export_memory) steps with the same bits."""

import dataclasses
import math
import re
import struct

import numpy as np
import pytest

from controllers import (
    ConfigurationError,
    DiscretePlant,
    Limits,
    NonFiniteCommandError,
    NonFiniteMeasurementError,
    PIDController,
    feedforward_lowering,
    memory_lowering,
)
from controllers.export import export_c
from controllers.feedforward import FeedforwardController, ZPETCFeedforward
from controllers.kernel import (
    KERNELS_VARIABLE,
    OPCODES,
    LoweredRow,
    LoweredSum,
    c_extension,
    lowered_rows,
)
from controllers.learning_rc import ReferenceRepetitiveController, closed_loop_plant, lowpass_q
from controllers.memory_rows import Accumulated, MemorySpec, Product, Push, Quotient
from controllers.period_memory import (
    MemorySizes,
    PeriodMemory,
    checked_memory_state,
    memory_taps,
    period_memory,
)

from .test_export import _c_run, _compiled, _previewed_run, needs_cc

pytestmark = pytest.mark.skipif(
    c_extension is None, reason="the C extension controllers._ckernel is not built"
)

MP = DiscretePlant(a=(-1.6, 0.6), b=(2e-4, 1e-4), dt=0.01)
NMP = DiscretePlant(a=(-1.8, 0.8), b=(0.01, 0.01, -0.0075), dt=0.01, input_delay=1)


def _rc(policy, plant=MP, period=40, lead=1, q=None):
    pid = PIDController(kp=250.0, ki=1200.0, dt=0.01, limits=Limits(-3, 3), on_nonfinite=policy)
    q = lowpass_q(10.0, 0.01, half=5) if q is None else q
    return ReferenceRepetitiveController(pid, plant, period=period, gain=0.6, lead=lead, q_filter=q)


def _both(monkeypatch, *args, **kw):
    """The same plug-in RC with the C memory (and kernels) and with the Python ones."""
    monkeypatch.setenv(KERNELS_VARIABLE, "c")
    c = _rc(*args, **kw)
    monkeypatch.setenv(KERNELS_VARIABLE, "python")
    py = _rc(*args, **kw)
    monkeypatch.delenv(KERNELS_VARIABLE)
    assert isinstance(c._memory, c_extension.PeriodMemory)
    assert isinstance(py._memory, PeriodMemory)
    return c, py


def _bits(x):
    """Every float in ``x`` (nested tuples, a Snapshot's values) as its 8 bytes."""
    if isinstance(x, float | np.floating):
        return struct.pack("<d", float(x))
    if isinstance(x, tuple | list):
        return tuple(_bits(v) for v in x)
    if hasattr(x, "values"):  # a Snapshot: its owner differs, its numbers must not
        return _bits(x.values)
    return x


def _same(c, py):
    assert _bits(tuple(c.internals)) == _bits(tuple(py.internals))
    assert _bits(c.learned_reference) == _bits(py.learned_reference)
    assert _bits(c.snapshot()) == _bits(py.snapshot())


def _outcome(controller, call):
    try:
        return ("ok", _bits(call(controller)))
    except Exception as exc:  # the same refusal on both sides is the check
        return (type(exc).__name__,)


@pytest.mark.parametrize("plant", [MP, NMP], ids=["minimum-phase", "kept zero"])
@pytest.mark.parametrize("policy", ["raise", "hold"])
def test_c_and_python_memories_give_the_same_bits_over_a_long_run(plant, policy, monkeypatch):
    c, py = _both(monkeypatch, policy, plant)
    _same(c, py)
    rng = np.random.default_rng(4)
    n = 1600
    r = 0.02 * np.sin(2 * np.pi * np.arange(n) / 40)
    y = r + 0.002 * rng.standard_normal(n)
    y[300:320] += 0.5  # a step the PID saturates on: the memory keeps its Q-filtered part
    saturated = 0
    taken = None
    for k in range(n):
        yk, rk = float(y[k]), float(r[k])
        if k % 97 == 13:
            yk = math.nan  # a non-finite measurement: held, or refused
        elif k % 211 == 50:
            yk = 1e308  # a finite one on which the learning filter overflows
        elif k % 53 == 7:
            yk = -0.0 if k % 2 else 0.0  # signed zeros, e = -0.0 among them
            rk = 0.0
        if k % 150 == 75:
            call = (lambda y_, r_: lambda x: x.track(y_, r_, 1.5))(yk, rk)
        elif k % 61 == 5:
            call = (lambda y_, r_: lambda x: x.step(np.float64(y_), r_))(yk, rk)
        else:
            call = (lambda y_, r_: lambda x: x.step(y_, r_))(yk, rk)
        assert _outcome(c, call) == _outcome(py, call), k
        _same(c, py)
        saturated += c.internals.saturated
        if k == 700:
            taken = (c.snapshot(), py.snapshot(), k)
    assert saturated > 10  # the anti-windup choice was made both ways
    # back to a snapshot, then on: the same steps again, on both
    c.restore(taken[0])
    py.restore(taken[1])
    _same(c, py)
    for k in range(taken[2] + 1, taken[2] + 400):
        assert c.step(float(y[k]), float(r[k])) == py.step(float(y[k]), float(r[k]))
        _same(c, py)
    c.reset()
    py.reset()
    _same(c, py)
    for k in range(300):
        c.step(float(y[k]), float(r[k]))
        py.step(float(y[k]), float(r[k]))
        _same(c, py)


@pytest.mark.parametrize("backend", ["c", "python"])
def test_a_refused_step_leaves_the_plug_in_rc_as_it_was(backend, monkeypatch):
    monkeypatch.setenv(KERNELS_VARIABLE, backend)
    rc = _rc("raise")
    for k in range(60):
        rc.step(0.01 * math.sin(0.3 * k), 0.0)
    before = _bits(rc.snapshot())
    internals = tuple(rc.internals)
    for bad, error in (
        (math.nan, NonFiniteMeasurementError),
        (math.inf, NonFiniteMeasurementError),
        (1e308, NonFiniteCommandError),
        (True, TypeError),
        ("0.1", TypeError),
    ):
        with pytest.raises(error):
            rc.step(bad, 0.0)
        assert _bits(rc.snapshot()) == before and tuple(rc.internals) == internals, bad
    with pytest.raises(NonFiniteCommandError):  # tracking a non-finite command
        rc.track(0.0, 0.0, math.inf)
    assert _bits(rc.snapshot()) == before


@pytest.mark.parametrize("backend", ["c", "python"])
def test_a_malformed_memory_snapshot_is_refused_and_changes_nothing(backend, monkeypatch):
    monkeypatch.setenv(KERNELS_VARIABLE, backend)
    rc = _rc("raise")
    for k in range(30):
        rc.step(0.01 * k, 0.0)
    good = rc.snapshot()
    inner, v, le, e, (s, u), internals = good.values
    before = _bits(rc.snapshot())
    for values in (
        (inner, v[1:], le, e, (s, u), internals),  # V one entry short
        (inner, v, le, (*e[:-1], "0.1x"), (s, u), internals),
        (inner, v, le, e, (None, u), internals),
        (inner, v, le, e, (s, ("x",) * len(u)), internals),
        (inner, v, le, e, internals),
    ):
        bad = type(good)(good.owner, values)
        with pytest.raises(ConfigurationError):
            rc.restore(bad)
        assert _bits(rc.snapshot()) == before
    rest = type(good)(good.owner, (inner, v, le, e, (None, None), internals))
    rc.restore(rest)  # the learning filter before its first step: taken
    assert rc.snapshot().values[4] == (None, None)


def _learn():
    return ZPETCFeedforward(closed_loop_plant(MP, _rc("raise").inner))


def _memory_args(**changed):
    learn = _learn()
    taps = memory_taps((0.25, 0.5, 0.25), 12, 0, learn.preview)
    args = {
        "num": list(learn.design.numerator),
        "den": list(learn.design.denominator),
        "sum_num": sum(learn.design.numerator),
        "sum_den": sum(learn.design.denominator),
        "preview": learn.preview,
        "q": list(taps.q),
        "vback": list(taps.vback),
        "leback": list(taps.leback),
        "kr": 0.6,
        "nv": 13,
        "nle": 14,
    }
    args.update(changed)
    return tuple(args.values())


def test_the_c_memory_is_the_one_period_memory_builds(monkeypatch):
    monkeypatch.delenv("GANTRY_KERNELS", raising=False)  # the default backend: C where built
    learn = _learn()
    taps = memory_taps((0.25, 0.5, 0.25), 12, 0, learn.preview)
    memory = period_memory(learn, taps, 0.6, 12)
    assert type(memory) is c_extension.PeriodMemory
    assert c_extension.PeriodMemory(*_memory_args()).state() == memory.state()


def test_an_uninitialized_or_malformed_c_memory_raises_instead_of_crashing():
    Memory = c_extension.PeriodMemory
    blank = Memory.__new__(Memory)
    for call in (
        lambda m: m.learn(0.1, True),
        lambda m: m.undo(),
        lambda m: m.commit(False),
        lambda m: m.reset(),
        lambda m: m.state(),
        lambda m: m.load((), (), (), None, None),
        lambda m: m.last,
    ):
        with pytest.raises(RuntimeError, match="not initialized"):
            call(blank)
    for changed in (
        {"vback": [0, 1, 2]},  # V[-0]: not a past entry
        {"vback": [14, 13, 12]},  # beyond V's 13 entries
        {"leback": [14, 1, 2]},  # beyond Le's 14
        {"leback": [-1, 1, 2]},
        {"leback": [2**40, 1, 2]},  # not an int: refused, not wrapped
        {"vback": [1, 2]},  # a tap without its reach
        {"den": [0.0, 1.0]},  # L's leading coefficient, the divisor
        {"num": []},
        {"nv": 0},
        {"preview": -1},
    ):
        with pytest.raises(ValueError):
            Memory(*_memory_args(**changed))
    half = Memory.__new__(Memory)
    with pytest.raises(ValueError):
        half.__init__(*_memory_args(vback=[0, 1, 2]))
    with pytest.raises(RuntimeError):  # its __init__ failed: it stays unusable
        half.learn(0.1, True)
    with pytest.raises(RuntimeError, match="initialized once"):
        half.__init__(*_memory_args())
    memory = Memory(*_memory_args())
    with pytest.raises(RuntimeError, match="initialized once"):
        memory.__init__(*_memory_args())
    with pytest.raises(TypeError):
        memory.learn("0.1", True)
    with pytest.raises(TypeError):
        memory.learn(0.1)


@pytest.mark.parametrize("kind", ["c", "python"])
def test_commit_and_undo_follow_a_learn(kind, monkeypatch):
    monkeypatch.setenv(KERNELS_VARIABLE, kind)
    learn = _learn()
    memory = period_memory(learn, memory_taps((0.25, 0.5, 0.25), 12, 0, learn.preview), 0.6, 12)
    rest = memory.state()
    for call, message in (
        (memory.undo, r"^undo\(\) takes back a learn\(\) not yet committed$"),
        (lambda: memory.commit(False), r"^commit\(\) follows a learn\(\)$"),
    ):
        with pytest.raises(RuntimeError, match=message):
            call()
    assert memory.learn(0.01, True) is not None
    memory.undo()
    assert memory.state() == rest  # the filter at rest again, before its first step
    v = memory.learn(0.01, True)
    memory.commit(False)
    assert memory.last == v
    after = memory.state()
    memory.learn(0.02, True)
    memory.learn(0.02, True)  # a learn neither committed nor undone never happened
    memory.undo()
    assert memory.state() == after
    assert memory.learn(1e308, True) is None and memory.state() == after  # the filter overflows
    assert memory.learn(1e308, False) is not None  # taken when asked to (a held step's)
    memory.undo()
    assert memory.state() == after
    if kind == "c":  # its own check of what it loads (the controller checks first)
        v, le, e, (f, u) = after
        with pytest.raises(ValueError, match="must hold"):
            memory.load(v, le[1:], e, f, u)
        with pytest.raises(ValueError, match="both None"):
            memory.load(v, le, e, None, u)
        assert memory.state() == after


@needs_cc
@pytest.mark.parametrize("plant", [MP, NMP], ids=["minimum-phase", "kept zero"])
@pytest.mark.parametrize("feedforward", [False, True], ids=["alone", "zpetc"])
def test_the_exported_plug_in_rc_steps_as_the_python_one_to_the_bit(plant, feedforward, tmp_path):
    """Through saturation, non-finite measurements and an overflowing one, held as
    ``on_nonfinite="hold"`` holds them; alone and inside ZPETC feedforward."""
    controller = _rc("hold", plant)
    if feedforward:
        controller = FeedforwardController(controller, ZPETCFeedforward(plant))
    export = export_c(controller, "rc")
    assert "plug-in RC: period 40 samples" in export.header
    lib = _compiled(export, tmp_path)
    n, p = 1200, export.preview
    reference = 0.02 * np.sin(2 * np.pi * np.arange(n + p) / 40)
    y = reference[:n] + 0.002 * np.random.default_rng(1).standard_normal(n)
    y[300:320] += 0.5
    y[[97, 500, 501]] = [math.nan, math.inf, math.nan]
    y[800] = 1e308
    expected, r_arg = _previewed_run(controller, y, reference, p)
    rc = controller.inner if feedforward else controller
    applied, state, _ = _c_run(lib, y, r_arg, n, len(rc.inner.state))
    assert applied.tobytes() == expected.tobytes()
    assert state.tobytes() == np.array(rc.inner.state).tobytes()


def _encoded(rows):
    """Decoded rows of a memory section (lowered_rows) encoded again: its code and coef."""
    code, coef, taps = [], [], None
    for op, t, args in rows:
        if op == "tap":  # reads in a row: one instruction, their count and triples
            if taps is None:
                taps = len(code) + 1
                code += [OPCODES[op], 0]
            code[taps] += 1
            code += [t, *args]
            continue
        taps = None
        code += [OPCODES[op], t]
        if op in ("linear", "accumulated"):
            for regs, coefs in args:
                code += [len(regs), *regs]
                coef += coefs
        elif op in ("product", "quotient"):
            code.append(args[0])
            coef.append(args[1])
        else:
            code += args
    return tuple(code), tuple(coef)


@needs_cc
def test_a_sum_reordered_in_the_memory_s_lowering_changes_all_three_together(monkeypatch, tmp_path):
    """The Python memory, the C extension's and the exported C are written from one lowering
    (memory_lowering.memory_program): the longest sum of the learn's rows (the Q-weighted
    reads of V) summed in reverse changes the bits of all three, and they still agree."""
    honest = memory_lowering.memory_program

    def reordered(*numbers):
        lowered = honest(*numbers)
        rows = list(lowered_rows(lowered.learn))
        assert _encoded(rows) == lowered.learn[:2]
        longest = max(
            (i for i, r in enumerate(rows) if r.operation == "accumulated"),
            key=lambda i: len(rows[i].operands[0].registers),
        )
        op, t, (added, subtracted) = rows[longest]
        assert len(added.registers) == 11  # Q's taps
        rows[longest] = LoweredRow(
            op, t, (LoweredSum(added.registers[::-1], added.coefficients[::-1]), subtracted)
        )
        code, coef = _encoded(rows)
        return dataclasses.replace(lowered, learn=lowered.learn._replace(code=code, coef=coef))

    n = 1200
    reference = 0.02 * np.sin(2 * np.pi * np.arange(n) / 40)
    y = reference + 0.002 * np.random.default_rng(5).standard_normal(n)
    y[300:320] += 0.5

    def applied(where):
        out = []
        for backend in ("c", "python"):
            monkeypatch.setenv(KERNELS_VARIABLE, backend)
            controller = _rc("hold")
            assert isinstance(controller._memory, (c_extension.PeriodMemory, PeriodMemory))
            out.append(_previewed_run(controller, y, reference, 0)[0].tobytes())
        monkeypatch.delenv(KERNELS_VARIABLE)
        (tmp_path / where).mkdir()
        lib = _compiled(export_c(_rc("hold"), "rc"), tmp_path / where)
        out.append(_c_run(lib, y, reference, n, 3)[0].tobytes())
        return out

    before = applied("honest")
    monkeypatch.setattr(memory_lowering, "memory_program", reordered)
    after = applied("reordered")
    assert before[0] == before[1] == before[2]
    assert after[0] == after[1] == after[2]
    assert after[0] != before[0]


@needs_cc
def test_a_sum_reordered_in_the_zpetc_generator_s_lowering_changes_both_together(
    monkeypatch, tmp_path
):
    """The ZPETC generator's Python step and the exported C's N_offset are written from one
    lowering (feedforward_lowering.zpetc_program): its filter's sum over the planned
    sequence summed in reverse changes the bits of both, and they still agree."""
    honest = feedforward_lowering.zpetc_program

    def reordered(*numbers):
        lowered = honest(*numbers)
        rows = list(lowered_rows(lowered.learn))
        assert _encoded(rows) == lowered.learn[:2]
        (at,) = (i for i, r in enumerate(rows) if r.operation == "accumulated")
        op, t, (added, subtracted) = rows[at]
        assert len(added.registers) == 3  # the numerator's taps
        rows[at] = LoweredRow(
            op, t, (LoweredSum(added.registers[::-1], added.coefficients[::-1]), subtracted)
        )
        code, coef = _encoded(rows)
        return dataclasses.replace(lowered, learn=lowered.learn._replace(code=code, coef=coef))

    n, p = 600, ZPETCFeedforward(MP).preview
    t = np.arange(n + p) * 0.01
    reference = 0.02 * (1 - np.cos(2 * np.pi * t / 2.0)) + 0.01 * np.sin(2 * np.pi * t / 0.3)
    y = reference[:n] + 1e-4 * np.random.default_rng(7).standard_normal(n)

    def controller():
        pid = PIDController(kp=40.0, ki=5.0, dt=0.01, limits=Limits(-10, 10), on_nonfinite="hold")
        return FeedforwardController(pid, ZPETCFeedforward(MP))

    def applied(where):
        python, windows = _previewed_run(controller(), y, reference, p)
        (tmp_path / where).mkdir()
        lib = _compiled(export_c(controller(), "ff"), tmp_path / where)
        nstate = len(controller().inner.state)
        return python.tobytes(), _c_run(lib, y, windows, n, nstate)[0].tobytes()

    before = applied("honest")
    monkeypatch.setattr(feedforward_lowering, "zpetc_program", reordered)
    after = applied("reordered")
    assert before[0] == before[1]
    assert after[0] == after[1]
    assert after[0] != before[0]


def test_the_c_memory_refuses_a_malformed_program_instead_of_crashing(monkeypatch):
    """The C type checks every register, memory, reach, operation and coefficient count of
    the program it is given, whatever built it."""
    honest = memory_lowering.memory_program
    args = _memory_args()
    good = honest(*args)

    def learn_rows(lowered, change):
        rows = [change(row) for row in lowered_rows(lowered.learn)]
        code, coef = _encoded(rows)
        return dataclasses.replace(lowered, learn=lowered.learn._replace(code=code, coef=coef))

    def tap_beyond(row):  # a read one entry past its memory
        if row.operation != "tap":
            return row
        memory, _ = row.operands
        return row._replace(operands=(memory, good.sizes[memory]))

    def pushed_to(memory):
        return lambda row: row._replace(target=memory) if row.operation == "push" else row

    section = good.learn
    for change in (
        lambda m: dataclasses.replace(m, nreg=1),
        lambda m: dataclasses.replace(m, result=m.nreg),
        lambda m: dataclasses.replace(m, checked=(-1,)),
        lambda m: dataclasses.replace(m, sizes=(0, *m.sizes[1:])),  # V of no entry
        lambda m: dataclasses.replace(m, sizes=(*m.sizes, -1)),
        lambda m: dataclasses.replace(m, started=len(m.sizes) + 1),
        lambda m: dataclasses.replace(m, learn=section._replace(code=section.code[:-1])),
        lambda m: dataclasses.replace(m, learn=section._replace(coef=section.coef[:-1])),
        lambda m: dataclasses.replace(m, learn=section._replace(code=(11, 0, *section.code))),
        lambda m: learn_rows(m, tap_beyond),
        lambda m: learn_rows(m, pushed_to(len(m.sizes))),  # a memory it does not have
    ):
        monkeypatch.setattr(memory_lowering, "memory_program", lambda *a, c=change: c(honest(*a)))
        with pytest.raises(ValueError):
            c_extension.PeriodMemory(*args)
    monkeypatch.setattr(memory_lowering, "memory_program", honest)
    assert c_extension.PeriodMemory(*args).state() is not None


def test_memory_rows_store_their_numbers_as_floats_and_their_lists_as_tuples():
    """The rows' documented types (memory_rows): a factor or divisor is a float, an
    accumulated sum's terms are (float, str) tuples, and a spec's memories, checked names and
    inputs are tuples of (str, int) and str, whatever sequences and numbers built them; so a
    spec built from lists is equal to, and hashes as, the one built from tuples."""
    for row, value in (
        (Product("t", "x", np.int64(3)), "factor"),
        (Quotient("t", "x", 2), "divisor"),
    ):
        assert type(getattr(row, value)) is float
    terms = Accumulated("w", [[np.int64(2), "a"]], [[3, "b"]])
    assert (terms.added, terms.subtracted) == (((2.0, "a"),), ((3.0, "b"),))
    assert all(type(c) is float for c, _ in terms.added + terms.subtracted)

    def spec(seq):
        return MemorySpec(
            memories=seq([seq([np.str_("S"), np.int64(2)])]),
            started=1,
            start=seq([Push("S", "e")]),
            steady=seq([]),
            learn=seq([Product("v", "e", 2.0)]),
            commit=seq([]),
            result="v",
            checked=seq(["v"]),
            inputs=seq([np.str_("e"), "saturated"]),
        )

    listed, tupled = spec(list), spec(tuple)
    assert listed == tupled and hash(listed) == hash(tupled)
    assert listed.memories == (("S", 2),) and type(listed.memories[0][1]) is int
    assert type(listed.memories[0][0]) is str and type(listed.inputs[0]) is str
    assert (listed.checked, listed.inputs) == (("v",), ("e", "saturated"))


@pytest.mark.parametrize(
    "num, den, preview",
    [((2.0,), (1.0,), 0), ((1.0,), (1.0, -0.5), 2), ((0.5, 0.25, 0.125, 0.0625), (1.0,), 1)],
    ids=["no preview", "preview beyond the numerator", "numerator beyond the preview"],
)
def test_the_memory_s_lengths_and_appends_follow_the_learning_filter(num, den, preview):
    """memory_spec's layout: E holds the p + 1 errors the filter previews, S max(len(N),
    p + 1) planned samples, U the denominator's order of past outputs; the start appends e(k)
    to E and fills S and U whole, a learn appends to U (if it has entries) and to Le once."""
    nv, nle, ns, nu = 3, 4, max(len(num), preview + 1), len(den) - 1
    lowered = memory_lowering.memory_program(
        num, den, sum(num), sum(den), preview, (1.0,), (1,), (0,), 0.5, nv, nle
    )
    assert lowered.memories == memory_lowering.MEMORY_NAMES
    assert lowered.sizes == (nv, nle, preview + 1, ns, nu)
    V, Le, E, S, U = range(5)
    assert sorted(lowered.start.pushes) == [E] + [S] * ns + [U] * nu
    assert lowered.steady.pushes == (E, S)
    assert sorted(lowered.learn.pushes) == [Le] + [U] * nu
    assert lowered.commit.pushes == (V,)


def test_the_memory_s_numbers_are_refused_with_the_rule_they_break():
    """memory_spec names the rule: a learning filter of numerator and denominator, a preview
    that is a count of samples."""
    args = dict(num=[1.0], den=[1.0], sum_num=1.0, sum_den=1.0, preview=0, q=[1.0])
    args.update(vback=[1], leback=[0], kr=0.5, nv=3, nle=4)
    for changed in ({"num": []}, {"den": []}):
        numbers = memory_lowering.MemoryNumbers(**{**args, **changed})
        with pytest.raises(
            ValueError, match=r"^the learning filter needs a numerator and a denominator$"
        ):
            memory_lowering.memory_spec(numbers)
    numbers = memory_lowering.MemoryNumbers(**{**args, "preview": -1})
    with pytest.raises(
        ValueError, match=r"^the learning filter's preview is a count of samples; got -1$"
    ):
        memory_lowering.memory_spec(numbers)


def test_a_zpetc_filter_of_no_coefficients_or_no_sequence_is_refused():
    """filter_rows refuses, with its rule, a numerator, a denominator or a sequence left
    empty (the ZPETC generator's spec checks no more than this)."""
    for num, den, sequence in (((), (1.0,), ("r0",)), ((1.0,), (), ("r0",)), ((1.0,), (1.0,), ())):
        numbers = memory_lowering.FilterNumbers(num, den, sum(num), sum(den))
        with pytest.raises(
            ValueError, match=r"^a ZPETC filter needs a numerator, a denominator and a sequence$"
        ):
            memory_lowering.filter_rows(numbers, sequence, "r0", "u", ("S", 1), ("U", 0))
    with pytest.raises(
        ValueError, match=r"^a ZPETC filter needs a numerator, a denominator and a sequence$"
    ):
        feedforward_lowering.zpetc_program((), (1.0,), 0)


def test_a_memory_step_s_registers_are_named_and_one_that_cannot_be_lowered_is_refused():
    """lower_memory's registers (the inputs first; the result's and the checked names') and
    its refusals (its Raises), each with its reason: more memories filled than held, an input
    named twice, a result or checked name not assigned, a row reading a name not assigned
    before it (the section and the row named), in its section or, for the commit, in the
    learn."""

    def spec(**changed):
        fields = dict(memories=(("S", 1),), started=1, start=(Push("S", "e"),), steady=())
        fields.update(learn=(Product("v", "e", 2.0),), commit=(), result="v", checked=())
        return MemorySpec(**{**fields, **changed})

    assert memory_lowering.lower_memory(spec()).sizes == (1,)
    lowered = memory_lowering.lower_memory(
        spec(learn=(Product("v", "e", 2.0), Product("w", "v", 2.0)), checked=("w", "e", "v"))
    )
    assert lowered.names[:2] == ("e", "saturated") and len(lowered.names) == lowered.nreg
    named = [lowered.names[r] for r in (lowered.result, *lowered.checked)]
    assert named == ["v", "w", "e", "v"]
    for changed, reason in (
        ({"started": 2}, r"^a memory step fills more memories than it has$"),
        ({"inputs": ("e", "e")}, r"^a memory step's inputs are named twice: \('e', 'e'\)$"),
        ({"result": "x"}, r"^the memory step's result or checked names are not assigned$"),
        ({"checked": ("v", "x")}, r"^the memory step's result or checked names are not assigned$"),
    ):
        with pytest.raises(ValueError, match=reason):
            memory_lowering.lower_memory(spec(**changed))
    for section in ("start", "steady", "learn", "commit"):
        unread = {section: (Product("v", "x", 2.0),)}
        reason = (
            rf"^the memory step's {section} cannot be lowered at Product\(target='v', value='x'"
        )
        with pytest.raises(ValueError, match=reason):
            memory_lowering.lower_memory(spec(**unread))
    assert memory_lowering.lower_memory(spec(commit=(Product("w", "v", 1.0),))).commit.code
    # the start's and the steady's names are their own: a learn reads neither
    for section in ("start", "steady"):
        own = {section: (Product("x", "e", 2.0),), "learn": (Product("v", "x", 2.0),)}
        with pytest.raises(ValueError, match="the memory step's learn cannot be lowered"):
            memory_lowering.lower_memory(spec(**own))


def test_a_memory_state_is_checked_part_by_part_and_refused_with_the_part_named():
    """checked_memory_state (its Raises): the state's shape, S and U None together, and each
    part's numbers and length, the part named as the docstrings name it (V, Le, E, S, U); a
    good state comes back as tuples of floats, S and U None before the filter's first step."""
    sizes = MemorySizes(v=3, le=4, e=2, s=2, u=1)
    v, le, e, s, u = [1] * 3, (2.0,) * 4, (np.float64(3.0), 3), (4.0, 4.0), [5.0]
    assert checked_memory_state((v, le, e, (s, u)), sizes) == (
        (1.0,) * 3,
        (2.0,) * 4,
        (3.0, 3.0),
        (4.0, 4.0),
        (5.0,),
    )
    assert all(type(x) is float for x in checked_memory_state((v, le, e, (s, u)), sizes)[2])
    assert checked_memory_state((v, le, e, (None, None)), sizes) == (
        (1.0,) * 3,
        (2.0,) * 4,
        (3.0, 3.0),
        None,
        None,
    )
    for state in ((v, le, e), (v, le, e, (s,)), 3):
        with pytest.raises(ConfigurationError) as caught:
            checked_memory_state(state, sizes)
        assert str(caught.value) == f"a period memory's state is (V, Le, E, (S, U)); got {state!r}"
    for pair in ((None, u), (s, None)):
        with pytest.raises(
            ConfigurationError, match=r"^a period memory's S and U are both None or neither$"
        ):
            checked_memory_state((v, le, e, pair), sizes)
    good = {"V": v, "Le": le, "E": e, "S": s, "U": u}
    for name in good:
        for bad, reason in (
            (("x",) * len(good[name]), "must hold numbers; got ('x',"),
            (5.0, "must hold numbers; got 5.0"),
            ((1.0,) * (len(good[name]) + 1), f"must hold {len(good[name])} numbers; got "),
        ):
            parts = {**good, name: bad}
            state = (parts["V"], parts["Le"], parts["E"], (parts["S"], parts["U"]))
            with pytest.raises(ConfigurationError) as caught:
                checked_memory_state(state, sizes)
            assert str(caught.value).startswith(f"the memory's {name} {reason}"), caught.value
    with pytest.raises(ConfigurationError) as caught:
        checked_memory_state(([1.0] * 4, le, e, (s, u)), sizes)
    assert str(caught.value) == "the memory's V must hold 3 numbers; got 4"


def test_the_python_memory_s_lengths_and_the_errors_it_takes_are_the_c_memory_s():
    """PeriodMemory.sizes are the documented lengths (V N + h, Le N + h + 1, E p + 1, S the
    filter's memory_size, U its denominator's order), its state's parts have them, and an
    error e(k) enters it as a float, whatever real number gave it (as the C memory's
    PyFloat_AsDouble takes it); a string is refused with its type named, the memory as it
    was."""
    learn = _learn()
    taps = memory_taps((0.25, 0.5, 0.25), 12, 0, learn.preview)
    memory = PeriodMemory(learn, taps, 0.6, 12)
    sizes = (13, 14, learn.preview + 1, learn.memory_size, len(learn.design.denominator) - 1)
    assert memory.sizes == MemorySizes(*sizes)
    c = c_extension.PeriodMemory(*_memory_args())
    for e in (1, np.float64(0.25), True, np.int64(-2), 0.5):
        memory.learn(e, True)
        memory.commit(False)
        c.learn(e, True)
        c.commit(False)
    state = memory.state()
    assert tuple(len(part) for part in (*state[:3], *state[3])) == sizes
    assert all(type(x) is float for part in (*state[:3], *state[3]) for x in part)
    assert _bits(state) == _bits(c.state())
    for bad in ("0.1", b"0.1"):
        with pytest.raises(TypeError, match=rf"^must be a real number, not {type(bad).__name__}$"):
            memory.learn(bad, True)
        assert _bits(memory.state()) == _bits(state)


def test_memory_taps_reach_back_a_period_less_the_lead_and_the_preview():
    """memory_taps' documented reach: tap i of Q (2h + 1 taps) reads V N - i + h back and Le
    N - i + h - m - p back before its newest entry, its q_i as a float."""
    taps = memory_taps([np.float64(0.5), 0.25, 0.125, 0.0625, 1], 20, 3, 2)
    assert taps == ((0.5, 0.25, 0.125, 0.0625, 1.0), (22, 21, 20, 19, 18), (17, 16, 15, 14, 13))
    assert all(type(q) is float for q in taps.q)
    assert memory_taps((1.0,), 8, 0, 0) == ((1.0,), (8,), (8,))


@pytest.mark.parametrize("errors", ["at rest", "loaded"])
@pytest.mark.parametrize("kind", ["c", "python"])
def test_the_memory_learns_v_from_q_the_gain_and_the_filtered_errors_of_a_period_ago(
    kind, errors, monkeypatch
):
    """The module's rule, computed here from its terms: v(k) = sum_i q_i [v(k - N + i - h) -
    kr Le(k - N + m + i - h)], Le(j) the learning filter L on the errors (its output at step
    j + p, from the preview e(j) .. e(j + p), as the ZPETC generator gives it), everything
    before the first step zero (or, loaded, the errors given: the filter starts at rest on
    E's oldest); while saturated, V keeps the Q-filtered v part alone."""
    monkeypatch.setenv(KERNELS_VARIABLE, kind)
    learn = _learn()
    p, N, m, kr = learn.preview, 12, 1, 0.6
    q = (0.2, 0.5, 0.3)  # Q's taps need not be symmetric here: each has its own reach
    h = len(q) // 2
    memory = period_memory(learn, memory_taps(q, N, m, p), kr, N)
    reference_filter = _learn()
    rng = np.random.default_rng(3)
    e = rng.standard_normal(70)
    before = [0.0] * (p + 1)
    if errors == "loaded":
        before = rng.standard_normal(p + 1).tolist()
        memory.load((0.0,) * (N + h), (0.0,) * (N + h + 1), tuple(before), None, None)
    le, v = {}, {}
    for k in range(len(e)):
        window = [float(e[j]) if j >= 0 else before[j] for j in range(k - p, k + 1)]
        le[k - p] = reference_filter.step(window)
        held = sum(q[i] * v.get(k - N + i - h, 0.0) for i in range(len(q)))
        learned = sum(q[i] * kr * le.get(k - N + m + i - h, 0.0) for i in range(len(q)))
        got = memory.learn(float(e[k]), True)
        assert got == pytest.approx(held - learned, rel=1e-12, abs=1e-12), k
        saturated = k % 7 == 3
        memory.commit(saturated)
        v[k] = held if saturated else got
        assert memory.last == v[k]
    assert any(abs(x) > 0.1 for x in v.values())  # the memory learned


def test_the_python_memory_s_generated_functions_are_named_in_a_traceback():
    """The Python memory's sections are generated source, each under a file name of its
    own, ``<period memory N>``, whose lines linecache shows (as a kernel's are)."""
    import linecache

    learn = _learn()
    taps = memory_taps((0.25, 0.5, 0.25), 12, 0, learn.preview)
    first, second = PeriodMemory(learn, taps, 0.6, 12), PeriodMemory(learn, taps, 0.6, 12)
    names = set()
    for memory in (first, second):
        functions = (memory._start, memory._steady, memory._learn, memory._commit)
        (filename,) = {f.__code__.co_filename for f in functions}
        assert re.fullmatch(r"<period memory \d+>", filename), filename
        assert linecache.getline(filename, memory._learn.__code__.co_firstlineno).startswith(
            "def learn("
        )
        names.add(filename)
    assert len(names) == 2
