"""A scenario's per-axis settings for a built-in kind (``params``, ``harmonics``,
``model = "reference"``) reach the controller a run builds: read from the built controller
itself, its compiled linear model, its design's plant and its gains."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from controllers import NMSSRepetitiveController, PIDController
from gantry_sim.config.scenario import load_scenario
from gantry_sim.design.kinds import design_model
from gantry_sim.rig.axis_models import AXIS_MODELS
from gantry_sim.runs.gantry import build_env, plan_gantry

SCENARIO = """
[scenario]
description = "settings"
cycles = 1
[axes.x]
controller = "nmss"
model = "reference"
harmonics = 4
[axes.y]
controller = "pid"
params = { kp = 50.0, ki = 0.0 }
[axes.z]
controller = "minimal"
harmonics = 3
"""
N = 200  # samples per cycle


@pytest.fixture(scope="module")
def controllers(tmp_path_factory):
    path = tmp_path_factory.mktemp("settings") / "settings.toml"
    path.write_text(SCENARIO)
    return build_env(plan_gantry(load_scenario(path), cycles=1)).controllers


def _has_modes(controller, harmonics: int) -> np.ndarray:
    """Whether the controller's compiled linear model (its own step, not its design) has a
    pole at each harmonic h = 0..harmonics + 1 of the cycle, exp(+-j 2 pi h / N)."""
    A_c = controller.state_space()[0]
    poles = np.linalg.eigvals(A_c)
    return np.array(
        [np.min(np.abs(poles - np.exp(2j * math.pi * h / N))) < 1e-9 for h in range(harmonics + 2)]
    )


def test_harmonics_set_the_internal_model(controllers):
    # X: DC and harmonics 1 to 4 (the default is 10), Z: DC and 1 to 3; not the next one.
    assert isinstance(controllers["x"], NMSSRepetitiveController)
    assert controllers["x"].design.internal_model.harmonics == (1, 2, 3, 4)
    np.testing.assert_array_equal(_has_modes(controllers["x"], 4), [True] * 5 + [False])
    assert controllers["z"].design.internal_model.harmonics == (1, 2, 3)
    np.testing.assert_array_equal(_has_modes(controllers["z"], 3), [True] * 4 + [False])
    # The disturbance model's size: DC and two states a harmonic.
    assert controllers["x"].design.A_d.shape == (1 + 2 * 4, 1 + 2 * 4)


def test_params_set_the_gains(controllers):
    y = controllers["y"]
    assert isinstance(y, PIDController)
    assert y.gains["kp"] == 50.0 and y.gains["ki"] == 0.0
    # A proportional controller of gain 50: the same command for the same error, no
    # integration (negative feedback: e = y - r = 1 mm gives -50 V/m * 1 mm).
    y.reset()
    assert [y.step(1e-3, 0.0) for _ in range(3)] == pytest.approx([-0.05] * 3, abs=1e-15)


def test_model_reference_designs_from_the_rigs_published_model(controllers):
    # The design's plant is G_x (gantry_sim.rig.axis_models, from models/README.md)
    # discretized by zero-order hold at 10 ms: here by scipy.signal, a second implementation
    # of the ZOH, compared at 0.5 to 20 Hz.
    plant = controllers["x"].design.plant
    model = AXIS_MODELS["x"]
    assert model.delay == 0.0
    zoh = signal.cont2discrete(
        signal.zpk2ss(list(model.zeros), list(model.poles), model.gain), 0.01, method="zoh"
    )
    A, B, C, D, _ = zoh
    f = np.array([0.5, 1.0, 2.0, 5.0, 10.0, 20.0])
    z = np.exp(2j * math.pi * f * 0.01)
    want = np.array([(C @ np.linalg.solve(zi * np.eye(A.shape[0]) - A, B) + D)[0, 0] for zi in z])
    got = plant.frequency_response(2 * math.pi * f * 0.01)
    np.testing.assert_allclose(got, want, rtol=1e-6)
    # Not the identified model, which is 0.3 to 0.8 % off the reference one there.
    identified = design_model("x", "identified").frequency_response(2 * math.pi * f * 0.01)
    assert np.max(np.abs(identified / want - 1)) > 1e-3
