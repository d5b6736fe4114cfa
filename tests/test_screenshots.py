"""The README's screenshots (docs/screenshots) show the current default runs: each image has
its source beside it (NAME.json, written by scripts/screenshots.py: the scenario and its
run's figures), and a fresh run of that scenario at its default length gives the same
figures (to 1e-7 relative, on any x86-64 CPU). A change that alters what a default run does
makes the images stale and this test fail until ``python scripts/screenshots.py`` is run
again. The default recordings, opened as ``rerun FILE.rrd`` opens them (the blueprint the file
carries, read back), show the whole run on every time-series view of the axes tab."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
import rerun.chunk as rc

from gantry_sim.output.recording.opened import opened_blueprint, save_variant
from gantry_sim.output.summary import summary_digest, summary_figures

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
        assert {"scenario", "summary_figures", "tab", "timeline"} <= set(source), image.name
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


# The figures a screenshot was made from, against a fresh run: to 1e-7 relative (the spread
# across x86-64 BLAS kernels is about 1e-8 in the gains, 4e-13 in the default run's figures:
# tests/test_gantry_sim/test_golden.py), exact for counts, names and strings.
FIGURES_RTOL = 1e-7


def _differences(old, new, path="") -> list[str]:
    """Where ``new`` differs from ``old`` beyond FIGURES_RTOL (floats) or at all (the rest)."""
    if isinstance(old, dict) and isinstance(new, dict):
        if set(old) != set(new):
            return [f"{path}: keys {sorted(set(old) ^ set(new))}"]
        return [d for k in old for d in _differences(old[k], new[k], f"{path}.{k}")]
    if isinstance(old, list) and isinstance(new, list):
        if len(old) != len(new):
            return [f"{path}: {len(old)} entries, now {len(new)}"]
        pairs = enumerate(zip(old, new, strict=True))
        return [d for i, (a, b) in pairs for d in _differences(a, b, f"{path}[{i}]")]
    if isinstance(old, float) and isinstance(new, float):
        close = abs(new - old) <= FIGURES_RTOL * max(abs(old), abs(new))
        return [] if close else [f"{path}: {old!r}, now {new!r}"]
    return [] if old == new and type(old) is type(new) else [f"{path}: {old!r}, now {new!r}"]


def test_differences_tell_a_moved_figure_from_a_kernels_rounding():
    a = {"axes": {"x": {"rms": 1.0e-5, "by_cycle": [1.0, 2.0]}}, "task": {"placed": 29}}
    assert _differences(a, json.loads(json.dumps(a))) == []
    b = json.loads(json.dumps(a))
    b["axes"]["x"]["rms"] *= 1 + 1e-9  # a BLAS kernel's rounding
    assert _differences(a, b) == []
    b["axes"]["x"]["rms"] *= 1 + 1e-6  # a changed run
    (moved,) = _differences(a, b)
    assert moved.startswith(".axes.x.rms: 1e-05, now 1.00000")
    c = json.loads(json.dumps(a))
    c["task"]["placed"] = 28
    assert _differences(a, c) == [".task.placed: 29, now 28"]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """``recorded(scenario)``: the directory and the recording of the scenario's default run
    made with ``gantry-sim run SCENARIO --rrd``, as a user makes it (once per scenario)."""
    done = {}

    def run(scenario: str) -> tuple[Path, Path]:
        if scenario not in done:
            base = tmp_path_factory.mktemp(scenario)
            out, rrd = base / "out", base / f"{scenario}.rrd"
            command = [sys.executable, "-m", "gantry_sim", "run", scenario, "--rrd", str(rrd)]
            subprocess.run([*command, "--out", str(out)], check=True, capture_output=True)
            done[scenario] = out, rrd
        return done[scenario]

    return run


@pytest.mark.slow
@pytest.mark.parametrize(
    "scenario", sorted({_source(i)["scenario"] for i in IMAGES if _source(i)}) or ["none"]
)
def test_the_screenshots_show_the_current_default_run(scenario, recorded):
    assert scenario != "none", "no screenshot names its source"
    out, _ = recorded(scenario)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"]
    figures = summary_figures(summary)
    for image in IMAGES:
        source = _source(image)
        if source.get("scenario") == scenario:
            moved = _differences(source["summary_figures"], figures)
            assert not moved, (
                f"{image.name}: made from another run of {scenario} than its default now "
                f"({'; '.join(moved[:3])}): run python scripts/screenshots.py"
            )


# The default runs as a user opens their recordings: their length (s), the belt's step (s).
OPENS_ON = {"pick-and-place": (60.0, None), "belt-speed-step": (80.0, 20.0)}


@pytest.mark.slow
@pytest.mark.parametrize("scenario", sorted(OPENS_ON))
def test_a_recording_opens_on_the_whole_run_on_every_time_series_view(scenario, tmp_path, recorded):
    """``rerun FILE.rrd`` alone: the axes tab, on the time timeline, each of its time-series
    views from 0 to the run's end on one time axis (the rows aligned), each row with the
    markers (the belt's step among them), a visible time range only within the run."""
    _, rrd = recorded(scenario)
    duration, step = OPENS_ON[scenario]
    opened = opened_blueprint(rrd)
    assert (opened.active_tab, opened.timeline) == ("axes", "time")
    series = [v for v in opened.views if v.tab == "axes" and v.kind == "TimeSeries"]
    assert len(series) >= 12, [v.name for v in series]
    for v in series:
        assert v.view_range == pytest.approx((0.0, duration), abs=1e-6), v.name
        for timeline, start, end in v.time_ranges:
            assert timeline == "time" and 0.0 <= (start or 0.0) < duration, v.name
            assert end is None or end >= duration, v.name
        if not v.name.startswith(("belt speed", "cycle period")):  # the belt's own rows
            assert "/markers/**" in v.contents, f"{v.name}: no markers"
    if step is not None:
        belt = [
            chunk
            for chunk in rc.RrdReader(str(rrd)).stream().to_chunks()
            if chunk.entity_path.startswith("/markers/belt_")
        ]
        times = [
            t / 1e9
            for c in belt
            if "time" in c.to_record_batch().schema.names
            for t in c.to_record_batch().column("time").cast("int64").to_pylist()
        ]
        assert times == [step]
    # another tab's variant changes the tab and the timeline, nothing else
    variant = tmp_path / "learning.rbl"
    save_variant(rrd, variant, active_tab="learning across cycles", timeline="phase")
    changed = opened_blueprint(variant)
    assert (changed.active_tab, changed.timeline) == ("learning across cycles", "phase")
    assert changed.views == opened.views
