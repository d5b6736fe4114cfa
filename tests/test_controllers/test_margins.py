"""Loop margins (issue 15, item 2): :func:`controllers.stability_margins` against a second
computation (:mod:`.independent_margins`) and against python-control where its polynomial
method is reliable."""

import json
import math

import numpy as np
import pytest

from controllers import (
    DiscretePlant,
    InternalModel,
    LoopMargins,
    PIDController,
    minimal_controller,
    nmss_controller,
    stability_margins,
)

from .cases import CS1_MM, CS2, CS2_DC
from .independent_margins import independent_margins, loop_response

control = pytest.importorskip("control")

AXIS = DiscretePlant(a=[-1.0], b=[0.001], dt=0.01)  # as in test_baselines
DELAYED = DiscretePlant(a=CS2.a, b=CS2.b, dt=0.5, input_delay=2)
FIELDS = [
    "gain_margin_db",
    "phase_margin_deg",
    "gain_crossover_hz",
    "phase_crossover_hz",
    "delay_margin_s",
    "sensitivity_peak_db",
    "sensitivity_peak_hz",
]


def assert_margins_agree(ours: LoopMargins, reference: dict, rtol=1e-6):
    """Each figure to ``rtol`` (both refine every crossing with brentq on L to 1e-13 rad/s;
    the peak's frequency, where |S| is flat, to 1e-5), or both None."""
    got = ours.as_dict()
    assert list(got) == FIELDS
    for name in FIELDS:
        if reference[name] is None:
            assert got[name] is None, name
            continue
        tol = 1e-5 if name == "sensitivity_peak_hz" else rtol
        assert got[name] == pytest.approx(reference[name], rel=tol, abs=1e-12), name


CASES = [
    ("nmss-exact cs2", CS2, lambda: nmss_controller(CS2, CS2_DC)),
    ("nmss-paper cs2", CS2, lambda: nmss_controller(CS2, CS2_DC, variant="paper")),
    ("minimal cs2", CS2, lambda: minimal_controller(CS2, CS2_DC)),
    ("nmss-exact delay", DELAYED, lambda: nmss_controller(DELAYED, CS2_DC)),
    # DC and 3 harmonics of a 2 s period: poles of L on the unit circle at 0, 0.5, 1, 1.5 Hz.
    (
        "nmss-exact cs1 3h",
        CS1_MM,
        lambda: nmss_controller(
            CS1_MM, InternalModel(period=200, harmonics=(1, 2, 3), dc=True, realization="modal")
        ),
    ),
    ("pid axis", AXIS, lambda: PIDController(kp=200.0, ki=400.0, kd=2.0, dt=0.01)),
]


@pytest.mark.parametrize("name,plant,build", CASES, ids=[c[0] for c in CASES])
def test_margins_match_a_second_computation(name, plant, build):
    c = build()
    assert_margins_agree(stability_margins(plant, c), independent_margins(plant, c))


def test_case_study_2_minimal_margins_are_python_controls():
    # No crossing at the Nyquist frequency here (L(-1) = -1.35 is not the nearest 0 dB):
    # python-control's polynomial method finds the same crossings.
    c = minimal_controller(CS2, CS2_DC)
    m = stability_margins(CS2, c)
    from controllers import loop_to_control

    gm, pm, _, wpc, wgc, _ = control.stability_margins(loop_to_control(CS2, c))
    assert m.gain_margin_db == pytest.approx(20 * math.log10(gm), rel=1e-9)
    assert m.phase_margin_deg == pytest.approx(pm, rel=1e-9)
    assert m.phase_crossover_hz == pytest.approx(wpc / (2 * math.pi), rel=1e-9)
    assert m.gain_crossover_hz == pytest.approx(wgc / (2 * math.pi), rel=1e-9)
    # Two gain crossovers, -14.3 deg at 0.39 Hz and +18.3 deg at 0.17 Hz: the delay margin is
    # that of the lower one, 18.3 deg / (2 pi 0.172 Hz) (the -14.3 deg one needs 345.7 deg).
    _, pms, _, _, wgcs, _ = control.stability_margins(loop_to_control(CS2, c), returnall=True)
    assert m.delay_margin_s == pytest.approx(
        min(math.radians(p % 360) / w for p, w in zip(pms, wgcs, strict=True)), rel=1e-9
    )


def test_the_nyquist_frequency_is_a_phase_crossover_when_l_is_negative_there():
    # Case study 2, NMSS: L(-1) = -0.7834 is real and negative, the only phase crossover;
    # control.stability_margins leaves z = -1 out and reports an infinite gain margin.
    c = nmss_controller(CS2, CS2_DC)
    L_nyquist = loop_response(CS2, c)(math.pi)[0]
    assert abs(L_nyquist.imag) < 1e-12 and L_nyquist.real == pytest.approx(-0.7834, abs=1e-4)
    m = stability_margins(CS2, c)
    assert m.phase_crossover_hz == 0.5  # 1 / (2 dt)
    assert m.gain_margin_db == pytest.approx(-20 * math.log10(-L_nyquist.real), rel=1e-12)
    from controllers import loop_to_control

    # python-control's polynomial method never reports the Nyquist frequency (pi / dt) as a
    # phase crossover here. What else it reports depends on the last bits of its polynomial
    # roots: next to L's pole at z = 1 it finds a spurious crossover at w = 0 with some
    # OpenBLAS kernels (Haswell, Sandybridge) and none with others (Nehalem), so only the
    # absence of pi / dt is checked.
    crossovers = control.stability_margins(loop_to_control(CS2, c), returnall=True)[3]
    assert not any(abs(w - math.pi / CS2.dt) < 1e-6 for w in np.atleast_1d(crossovers))


def test_no_gain_crossover_gives_null_margins():
    # |L| = 0.1 * 0.5 / |z - 0.5| <= 0.1 everywhere: no gain crossover, so no phase or delay
    # margin; the one phase crossover is the Nyquist frequency, L(-1) = -0.05 / 1.5.
    plant = DiscretePlant(a=[-0.5], b=[0.5], dt=0.01)
    m = stability_margins(plant, PIDController(kp=0.1, dt=0.01))
    assert m.phase_margin_deg is None and m.gain_crossover_hz is None
    assert m.delay_margin_s is None
    assert m.gain_margin_db == pytest.approx(20 * math.log10(1.5 / 0.05), rel=1e-12)
    assert m.phase_crossover_hz == pytest.approx(50.0)
    # |S| = |z - 0.5| / |z - 0.45| is largest at z = -1: 1.5 / 1.45.
    assert m.sensitivity_peak_db == pytest.approx(20 * math.log10(1.5 / 1.45), rel=1e-9)
    text = json.dumps(m.as_dict(), allow_nan=False)
    assert json.loads(text)["phase_margin_deg"] is None


def test_margins_of_a_loop_from_python_control():
    # The continuous double integrator's ZOH with a PID, built through python-control.
    plant = DiscretePlant.from_control(control.tf([1], [1, 0, 0]), dt=0.01)
    c = PIDController(kp=20.0, kd=5.0, dt=0.01)
    assert_margins_agree(stability_margins(plant, c), independent_margins(plant, c))
    assert np.isfinite(stability_margins(plant, c).phase_margin_deg)
