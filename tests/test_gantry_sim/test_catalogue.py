"""The catalogue of the controller kinds (gantry_sim.design.catalogue) against the kinds as
built (gantry_sim.design.kinds): every record has its builder, takes the options it lists and
no other, builds its default feedforward, and is compiled (exportable as C) as it says; and
the prose that lists the kinds is the catalogue's."""

from __future__ import annotations

import pytest

from controllers import FeedforwardController
from controllers.export import ExportError, check_exportable
from gantry_sim.config.descriptions import LOOP_SCENARIO, SCENARIO
from gantry_sim.design.catalogue import CATALOGUE, DESIGN_MODELS, FEEDFORWARD_NAMES, KIND_NAMES
from gantry_sim.design.kinds import KINDS, MODEL_KINDS, build_controller, kind_options


def test_every_kind_of_the_catalogue_has_a_builder_and_nothing_else_does():
    assert tuple(KINDS) == KIND_NAMES
    assert all(callable(k.builder) for k in KINDS.values())
    assert all(k.builder is None for k in CATALOGUE.values())
    assert MODEL_KINDS == tuple(k for k in KIND_NAMES if CATALOGUE[k].model)


@pytest.mark.parametrize("kind", KIND_NAMES)
def test_a_kind_is_built_as_its_record_says(kind):
    record = CATALOGUE[kind]
    known, whole = kind_options(kind)
    assert known == {*record.options, "feedforward"} and whole == set(record.whole) <= known
    with pytest.raises(
        ValueError, match=f"takes no option 'bogus'; it takes: {', '.join(sorted(known))}"
    ):
        build_controller(kind, "x", bogus=1)
    made = build_controller(kind, "x")
    assert isinstance(made, FeedforwardController) == (record.default_feedforward != "none")
    if record.compiled:
        check_exportable(made)
    else:
        with pytest.raises(ExportError):
            check_exportable(made)


def test_the_descriptions_name_every_kind_option_and_model_of_the_catalogue():
    axis = "axes.{x,y,z}"
    for kind in CATALOGUE.values():
        assert f"`{kind.name}`" in SCENARIO[f"{axis}.controller"]
        for option in kind.options:
            assert f"`{option}" in SCENARIO[f"{axis}.params"]
        assert (f'`"{kind.name}"`' in LOOP_SCENARIO["controller.kind"]) == kind.model
    assert all(f'"{n}"' in SCENARIO[f"{axis}.params"] for n in FEEDFORWARD_NAMES)
    assert all(f'`"{m}"`' in SCENARIO[f"{axis}.model"] for m in DESIGN_MODELS)
