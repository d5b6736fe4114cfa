"""What the mutation testing of the controllers' modules found untested (scripts/mutation.py):
the feedforward generators' refusals, sources and exact inverse, their controller's taking
back of a refused step, and the kernels' refusal of a malformed lowered row."""

from __future__ import annotations

import linecache
import math
import re

import pytest

from controllers import ConfigurationError, Limits, NonFiniteMeasurementError, PIDController
from controllers.feedforward import (
    FeedforwardController,
    VelocityFeedforward,
    ZPETCFeedforward,
    zpetc_design,
)
from controllers.kernel_lowering import LoweredRow, LoweredSum
from controllers.kernel_python import generator_source, python_row

from .cases import CS1_MM
from .test_feedforward import MP, NMP


def _reference(n: int) -> list[float]:
    return [0.01 * math.sin(0.25 * k) for k in range(n)]


@pytest.mark.parametrize("make", [lambda: ZPETCFeedforward(NMP), lambda: VelocityFeedforward(MP)])
def test_an_undo_after_more_than_one_step_is_refused_naming_the_rule(make):
    # mark(), then two steps: undo(mark) would have to take back two; refused, state kept.
    ff = make()
    p = ff.preview
    r = _reference(10 + p)
    ff.step(r[0 : p + 1])
    mark = ff.mark()
    ff.step(r[1 : p + 2])
    ff.step(r[2 : p + 3])
    before = ff.state()
    with pytest.raises(
        RuntimeError, match=r"^undo\(\) takes back the one step made since mark\(\)$"
    ):
        ff.undo(mark)
    assert ff.state() == before


@pytest.mark.parametrize(
    "make,parts,given",
    [(lambda: ZPETCFeedforward(NMP), 2, 1), (lambda: VelocityFeedforward(MP), 1, 2)],
    ids=["zpetc", "velocity"],
)
def test_a_generator_state_of_another_shape_is_refused_naming_both_counts(make, parts, given):
    # A ZPETC's state is (S, U), a velocity feedforward's (s,): another count is refused.
    ff = make()
    kind = ff.kind
    with pytest.raises(
        ConfigurationError,
        match="^" + re.escape(f"a {kind} feedforward's state has {parts} parts; got {given}") + "$",
    ):
        ff.load(((0.0,),) * given)


@pytest.mark.parametrize("make", [lambda: ZPETCFeedforward(NMP), lambda: VelocityFeedforward(MP)])
def test_a_step_the_feedback_refuses_is_taken_back_from_the_generator(make):
    # The feedback raises on a non-finite measurement: the wrapper's generator is as it was
    # before the refused step (its state, and the next steps' u_ff as a twin's that never
    # saw it), so a caller that retries the sample gets the feedforward it would have had.
    def pid():
        return PIDController(kp=50.0, ki=10.0, dt=0.01, limits=Limits(-10.0, 10.0))

    c, twin = FeedforwardController(pid(), make()), FeedforwardController(pid(), make())
    p = c.preview
    r = _reference(40 + p)
    for k in range(20):
        for ctrl in (c, twin):
            ctrl.set_preview(r[k : k + p + 1])
            ctrl.step(1e-4 * k, r[k])
    before = c.feedforward.state()
    c.set_preview(r[20 : p + 21])
    with pytest.raises(NonFiniteMeasurementError):
        c.step(math.nan, r[20])
    assert c.feedforward.state() == before
    # The retry needs no new set_preview: the refused step's preview is kept for it.
    twin.set_preview(r[20 : p + 21])
    assert c.step(2e-3, r[20]) == twin.step(2e-3, r[20])
    assert c.feedforward_command == twin.feedforward_command
    for k in range(21, 40):
        for ctrl in (c, twin):
            ctrl.set_preview(r[k : k + p + 1])
        assert c.step(1e-4 * k, r[k]) == twin.step(1e-4 * k, r[k])
        assert c.feedforward_command == twin.feedforward_command


def test_zpetc_of_a_plant_with_every_zero_cancelled_is_its_inverse_coefficient_for_coefficient():
    # Case study 1's zeros are all inside 0.99 (the largest about 0.886): the filter is
    # A(q^-1) / B(q^-1) with the model's own coefficients, not B rebuilt from its roots.
    d = zpetc_design(CS1_MM)
    assert d.kept_zeros == () and d.uncancelled == (1.0,) and d.preview == 1
    assert d.denominator == CS1_MM.b
    assert d.numerator == (1.0, *CS1_MM.a)


@pytest.mark.parametrize("make", [lambda: ZPETCFeedforward(NMP), lambda: VelocityFeedforward(MP)])
def test_a_generator_s_source_is_registered_under_its_kind(make):
    # A traceback through a generator's step shows "<zpetc feedforward N>" (or velocity) and
    # the generated line: its source is in linecache under that name while it lives.
    before = set(linecache.cache)
    ff = make()
    (name,) = [k for k in set(linecache.cache) - before if k.startswith("<")]
    assert re.fullmatch(rf"<{ff.kind} feedforward \d+>", name)
    assert "".join(linecache.getlines(name)) == generator_source(ff.program())


def test_a_lowered_row_written_as_python_is_its_sums_term_for_term():
    name = "r{}".format
    row = LoweredRow("linear", 0, (LoweredSum((1, 2), (0.5, -0.25)),))
    assert python_row(row, name, str) == "r0 = 0.5*r1 + -0.25*r2"  # repr of each coefficient
    both = LoweredRow("accumulated", 3, (LoweredSum((1,), (2.0,)), LoweredSum((2,), (0.5,))))
    assert python_row(both, name, str) == "r3 = 0.0 + 2.0*r1 - 0.5*r2"


@pytest.mark.parametrize(
    "row",
    [
        LoweredRow("linear", 0, (LoweredSum((1, 2), (0.5,)),)),
        LoweredRow("accumulated", 0, (LoweredSum((1, 2), (0.5,)), LoweredSum((), ()))),
        LoweredRow("accumulated", 0, (LoweredSum((), ()), LoweredSum((1,), (0.5, 0.25)))),
    ],
    ids=["linear", "accumulated-added", "accumulated-subtracted"],
)
def test_a_lowered_sum_whose_registers_and_coefficients_differ_in_number_is_refused(row):
    # Refused, not written with a term left out (a register without its coefficient).
    with pytest.raises(ValueError, match=r"zip\(\) argument 2 is (shorter|longer)"):
        python_row(row, "r{}".format, str)
