"""Small gaps left open: the errors name what is wrong, the state is restored."""

from __future__ import annotations

import numpy as np
import pytest

from controllers import ModelError
from gantry_sim.rig.physics import GantryPhysics


def test_a_variable_period_controller_refuses_a_period_beyond_its_bound():
    from gantry_sim.design.kinds import build_controller

    c = build_controller("nmss", "x", period="belt")
    with pytest.raises(ModelError, match=r"must be at most 1e\+06 samples"):
        c.set_period(1e300)
    c.set_period(210.0)  # still usable


def test_a_physics_diverging_on_every_axis_names_them_all():
    ph = GantryPhysics()
    ph.data.qvel[:] = np.nan
    exc = ph._divergence(ph._warning_counts())
    assert "on axes x, y, z" in str(exc)


def test_reset_restores_the_belts_speed():
    ph = GantryPhysics()
    nominal = ph.belt_speed()
    ph.set_belt_speed(nominal * 3)
    ph.reset()
    assert ph.belt_speed() == nominal
