"""The README's screenshots (docs/screenshots) show the current default runs: each image has
its source beside it (NAME.json, written by scripts/screenshots.py: the scenario and the
digest of its run's summary), and a fresh run of that scenario at its default length gives
the same digest. A change that alters what a default run does makes the images stale and
this test fail until ``python scripts/screenshots.py`` is run again."""

import json
from pathlib import Path

import pytest

from gantry_sim.config.scenario import load_scenario
from gantry_sim.output.summary import summary_digest
from gantry_sim.runs.gantry import gantry_summary, plan_gantry, run_plan

SHOTS = Path(__file__).resolve().parents[1] / "docs" / "screenshots"
IMAGES = sorted(SHOTS.glob("*.png"))


def _source(image: Path) -> dict:
    """The image's source (empty without one: test_every_screenshot_names_its_source fails)."""
    path = image.with_suffix(".json")
    return json.loads(path.read_text()) if path.exists() else {}


def test_every_screenshot_names_its_source():
    assert IMAGES
    for image in IMAGES:
        assert image.with_suffix(".json").exists(), f"{image.name} has no {image.stem}.json"
        source = _source(image)
        assert {"scenario", "summary_digest", "tab", "timeline"} <= set(source), image.name
    # every tab of both scenarios
    names = {i.stem for i in IMAGES}
    for view in ("default", "learning", "per-cycle", "gantry-3d", "controllers"):
        assert view in names and f"belt-speed-step-{view}" in names, view


def test_a_changed_summary_changes_the_digest():
    a = {"scenario": "s", "axes": {"x": {"rms_error": 1e-5}}, "task": {}, "sim_time_s": 1.0}
    b = json.loads(json.dumps(a))
    b["axes"]["x"]["rms_error"] = 1.0001e-5
    assert summary_digest(a) != summary_digest(b)
    assert summary_digest({**a, "wall_time_s": 3.0}) == summary_digest(a)  # timings aside


@pytest.mark.slow
@pytest.mark.parametrize(
    "scenario", sorted({_source(i)["scenario"] for i in IMAGES if _source(i)}) or ["none"]
)
def test_the_screenshots_show_the_current_default_run(scenario):
    assert scenario != "none", "no screenshot names its source"
    plan = plan_gantry(load_scenario(scenario))
    result = run_plan(plan)
    assert result.stopped is None
    digest = summary_digest(gantry_summary(plan, result, wall_s=0.0))
    stale = [i.name for i in IMAGES if _source(i).get("scenario") == scenario]
    for image in IMAGES:
        source = _source(image)
        if source.get("scenario") == scenario:
            assert source["summary_digest"] == digest, (
                f"{', '.join(stale)}: made from another run of {scenario} than its default "
                "now: run python scripts/screenshots.py"
            )
