"""The loop margins of ``gantry-sim design`` and of the gantry's axis controllers, against
the second computation of ``tests/test_controllers/independent_margins.py``."""

import json

import pytest

from controllers import stability_margins
from gantry_sim.cli import main
from gantry_sim.config.model_file import load_model_file
from gantry_sim.design.kinds import build_controller, build_model_controller, design_model

from ..test_controllers.independent_margins import independent_margins
from ..test_controllers.test_margins import FIELDS, assert_margins_agree

pytest.importorskip("control")


def _no_nan(token):
    raise AssertionError(f"{token} in the JSON")


@pytest.mark.parametrize(
    "argv,kind",
    [
        ([], "nmss"),
        (["--variant", "paper"], "nmss-paper"),
        (["--controller", "minimal"], "minimal"),
    ],
)
def test_design_prints_the_margins_of_the_implemented_loop(capsys, argv, kind):
    assert main(["design", "case-study-2", *argv]) == 0
    out = json.loads(capsys.readouterr().out, parse_constant=_no_nan)
    # The same loop built as the command builds it, its margins computed the second way.
    model = load_model_file("case-study-2")
    c = build_model_controller(
        kind, model.plant, model.internal_model, weights=model.weights, allow_unstable=True
    )
    reference = independent_margins(model.plant, c)
    for name in FIELDS:
        assert out[name] == pytest.approx(reference[name], rel=1e-5 if "hz" in name else 1e-6)


@pytest.mark.parametrize("kind", ["nmss", "minimal", "pid"])
def test_gantry_x_axis_margins_match_a_second_computation(kind):
    # The X axis controllers designed from its identified model: the loop has 40 states and,
    # for the repetitive controllers, poles on the unit circle at DC and 0.5, 1, ..., 5 Hz.
    # A grid of 50k (1 mHz apart) to bracket the crossings, which brentq then refines.
    plant, c = design_model("x"), build_controller(kind, "x")
    reference = independent_margins(plant, c, n=50_000)
    assert_margins_agree(stability_margins(plant, c), reference)
