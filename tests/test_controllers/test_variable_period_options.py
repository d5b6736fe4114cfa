"""The variable-period NMSS controller's options and boundaries (controllers.variable_period):
the grid index, the longest period, a grid point at exactly twice the highest harmonic, the
DC mode and allow_unstable carried to every grid point, and what a refused snapshot names."""

import math
import re

import numpy as np
import pytest

from controllers import (
    ConfigurationError,
    DiscretePlant,
    InternalModel,
    ModelError,
    UnstableLoopError,
    VariablePeriodNMSS,
    design_nmss,
)

from .test_variable_period import HARMONICS, LIMITS, N0, WEIGHTS, X_AXIS, variable


def test_grid_period_takes_a_whole_grid_index_only():
    vp = variable()
    assert vp.grid_period(-3) == pytest.approx(N0 * (1 + vp.quantum) ** -3, rel=1e-15)
    assert vp.grid_period(np.int64(2)) == pytest.approx(N0 * (1 + vp.quantum) ** 2, rel=1e-15)
    for bad in (True, 1.5, "1"):
        with pytest.raises(
            ConfigurationError, match=rf"^grid index must be a whole number; got {bad!r}$"
        ):
            vp.grid_period(bad)


def test_a_refused_snapshot_names_what_it_got():
    vp, other = variable(), variable()
    owner = re.escape(vp.snapshot().owner)
    with pytest.raises(
        ConfigurationError, match=rf"^snapshot of 'str' cannot be restored into '{owner}'"
    ):
        vp.restore("not a snapshot")
    theirs = other.snapshot()
    with pytest.raises(
        ConfigurationError, match=rf"^snapshot of '{re.escape(theirs.owner)}' cannot be restored"
    ):
        vp.restore(theirs)


def test_the_longest_period_is_a_million_samples():
    vp = VariablePeriodNMSS(X_AXIS, N0, (1,), weights=WEIGHTS, limits=LIMITS)
    with pytest.raises(
        ModelError,
        match=r"^period must be at most 1e\+06 samples \(longer, .*; got period = 1e\+06$",
    ):
        vp.set_period(1e6 * (1 + 1e-9))
    assert vp.period == N0
    vp.set_period(1e6)  # the bound itself is accepted
    assert vp.period == pytest.approx(1e6, rel=vp.quantum)


def test_a_grid_point_at_exactly_twice_the_highest_harmonic_is_refused():
    # N0 = 21 and q = 0.05: the grid point below N0 is 21 / 1.05 = 20.0 exactly, where
    # harmonic 10 is at Nyquist.
    vp = VariablePeriodNMSS(X_AXIS, 21.0, HARMONICS, weights=WEIGHTS, limits=LIMITS, quantum=0.05)
    assert vp.grid_period(-1) == 20.0
    with pytest.raises(
        ModelError,
        match=r"^the period rounds to the grid point 20\.0 samples \(quantum 0\.05\), not above "
        r"twice the highest harmonic, 20 samples$",
    ):
        vp.set_period(20.4)
    assert vp.period == 21.0


def test_without_dc_every_grid_point_has_only_the_harmonics():
    harmonics = (1, 2)
    vp = VariablePeriodNMSS(X_AXIS, N0, harmonics, dc=False, weights=WEIGHTS, limits=LIMITS)
    vp.set_period(190.0)
    period = vp.period
    model = InternalModel(
        dc=False,
        frequencies=tuple(2 * math.pi * h / period for h in harmonics),
        realization="modal",
    )
    want = design_nmss(X_AXIS, model, weights=WEIGHTS)
    assert vp.design.A_d.shape == (4, 4)
    np.testing.assert_array_equal(vp.design.A_d, want.A_d)
    np.testing.assert_array_equal(vp.design.observer_gain, want.observer_gain)


def test_allow_unstable_is_carried_to_every_grid_point():
    # The plant of test_variable_period's unstable grid point: its zeros on the unit circle
    # at the harmonic of a period of 150.
    w0 = 2 * math.pi / 150
    plant = DiscretePlant(a=(-0.5,), b=(1.0, -2 * math.cos(w0), 1.0), dt=1.0)
    with pytest.raises(UnstableLoopError):
        VariablePeriodNMSS(plant, 200.0, (1,)).set_period(150.0)
    vp = VariablePeriodNMSS(plant, 200.0, (1,), allow_unstable=True)
    vp.set_period(150.0)
    assert vp.period == pytest.approx(150.0, rel=vp.quantum)
    assert not vp.analysis.stable


def test_the_read_only_options_are_what_was_given():
    vp = VariablePeriodNMSS(
        X_AXIS,
        N0,
        [3, 1],
        variant="paper",
        anti_windup=False,
        quantum=0.01,
        max_cached=3,
        weights=WEIGHTS,
    )
    assert vp.harmonics == (3, 1) and vp.variant == "paper" and vp.anti_windup is False
    assert vp.quantum == 0.01 and vp.nominal_period == N0
    assert vp.cache_info == (0, 1, 3, 1)
    with pytest.raises(ConfigurationError, match="harmonics must be a sequence"):
        VariablePeriodNMSS(X_AXIS, N0, iter([1, 2]), weights=WEIGHTS)
    with pytest.raises(ConfigurationError, match="harmonics must be a sequence"):
        VariablePeriodNMSS(X_AXIS, N0, b"\x01", weights=WEIGHTS)


def test_the_boundaries_of_the_options_are_accepted():
    # quantum up to 0.1, a cache of a single grid point (the default keeps 64).
    assert variable().cache_info.maxsize == 64
    vp = VariablePeriodNMSS(X_AXIS, N0, (1,), weights=WEIGHTS, quantum=0.1, max_cached=1)
    assert vp.quantum == 0.1
    vp.set_period(N0 * 1.1)
    assert vp.grid_index == 1 and vp.cache_info.currsize == 1
    assert vp.cached_periods == (vp.period,)


@pytest.mark.parametrize(
    "options,message",
    [
        (
            {"realization": "companion"},
            r"^realization must be 'modal'; got 'companion': only the modal form keeps each "
            r"mode's amplitude and phase in its state when the period changes$",
        ),
        ({"allow_unstable": 1}, r"^allow_unstable must be a bool; got 1$"),
        (
            {"harmonics": []},
            r"^harmonics must hold at least one harmonic: without one the period plays no part$",
        ),
    ],
)
def test_refusals_give_the_whole_rule(options, message):
    given = {"harmonics": (1,), "weights": WEIGHTS, **options}
    with pytest.raises(ConfigurationError, match=message):
        VariablePeriodNMSS(X_AXIS, N0, given.pop("harmonics"), **given)
