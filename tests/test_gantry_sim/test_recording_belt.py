"""A belt-following run's recording and run directory: the task's cycles everywhere (their
lengths follow the belt after its step), the belt's series and its step marked, the parts
by number, the design documents stamped when they take effect; ``--spawn`` without a
display."""

import json
from collections import defaultdict

import numpy as np
import pyarrow as pa
import pytest
import rerun.chunk as rc

from gantry_sim.cli import main
from gantry_sim.config.scenario import load_scenario
from gantry_sim.output.recording import BELT_SERIES, BY_CYCLE_RMS, CYCLE_MARKER, DESIGN, entity
from gantry_sim.output.recording.cycles import CYCLE_LENGTH
from gantry_sim.output.stream import read_series

CYCLES = 13  # the belt steps at 20 s, in the 11th cycle; three complete cycles after it
DT = 0.01


@pytest.fixture(scope="module")
def belt_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("belt")
    code = main(
        [
            "run",
            "belt-speed-step",
            "--cycles",
            str(CYCLES),
            "--out",
            str(d / "run"),
            "--rrd",
            str(d / "run.rrd"),
        ]
    )
    assert code == 0
    chunks = defaultdict(list)
    for chunk in rc.RrdReader(str(d / "run.rrd")).stream().to_chunks():
        chunks[chunk.entity_path.lstrip("/")].append(chunk.to_record_batch())
    return d / "run", chunks


def _scalars(batches, index="time"):
    t, v = [], []
    for b in batches:
        if "Scalars:scalars" in b.schema.names and index in b.schema.names:
            t += (b.column(index).cast(pa.int64()).to_numpy(zero_copy_only=False) / 1e9).tolist()
            v += [x[0] for x in b.column("Scalars:scalars").to_pylist()]
    order = np.argsort(t, kind="stable")
    return np.asarray(t)[order], np.asarray(v)[order]


def _cycles(run):
    return [json.loads(line) for line in (run / "cycles.jsonl").read_text().splitlines()]


def test_cycles_have_the_tasks_lengths(belt_run):
    run, _ = belt_run
    belt = load_scenario("belt-speed-step").belt
    lengths = [c["samples"] for c in _cycles(run)]
    # 200 samples (2 s) until the step at 20 s; then the part spacing over the faster belt:
    # 200 / 1.03 = 194.2 samples, a cycle of 194 or 195 whole samples
    assert lengths[:10] == [200] * 10
    after = lengths[11:]
    assert after and set(after) <= {194, 195}, lengths
    assert belt.change == 0.03 and belt.at_s == 20.0
    starts = [c["start_sample"] for c in _cycles(run)]
    assert starts == list(np.cumsum([0, *lengths[:-1]]))


def test_per_cycle_figures_and_steady_rms_are_over_the_tasks_cycles(belt_run):
    run, chunks = belt_run
    _, axes = read_series(run)
    cycles = _cycles(run)
    summary = json.loads((run / "summary.json").read_text())
    for a in "xyz":
        e = axes[a].error
        expected = [
            np.sqrt(np.mean(e[c["start_sample"] : c["start_sample"] + c["samples"]] ** 2))
            for c in cycles
        ]
        np.testing.assert_allclose([c["rms_error_m"][a] for c in cycles], expected, rtol=1e-12)
        np.testing.assert_allclose(summary["axes"][a]["rms_error_by_cycle"], expected, rtol=1e-12)
        last5 = cycles[-5:]
        steady = np.sqrt(
            np.mean(
                e[last5[0]["start_sample"] : last5[-1]["start_sample"] + last5[-1]["samples"]] ** 2
            )
        )
        assert summary["axes"][a]["steady_rms_error"] == pytest.approx(steady, rel=1e-12)
        t, rms = _scalars(chunks[entity(a, BY_CYCLE_RMS)])
        np.testing.assert_allclose(rms, np.array(expected) * 1e6, rtol=1e-9)
        ends = [(c["start_sample"] + c["samples"]) * DT for c in cycles]
        np.testing.assert_allclose(t, ends, atol=1e-9)
    t, _ = _scalars(chunks[CYCLE_MARKER])
    np.testing.assert_allclose(t[: len(cycles)], [c["start_s"] for c in cycles], atol=1e-9)
    _, lengths = _scalars(chunks[CYCLE_LENGTH])
    assert lengths.tolist() == [c["samples"] for c in cycles]


def test_the_belt_is_plotted_and_its_step_marked(belt_run):
    run, chunks = belt_run
    t, speed = _scalars(chunks[BELT_SERIES["speed"][0]])
    np.testing.assert_allclose(speed[t < 20.0], 57.5)
    np.testing.assert_allclose(speed[t >= 20.0], 57.5 * 1.03)
    _, measured = _scalars(chunks[BELT_SERIES["measured_speed"][0]])
    assert measured[-1] == pytest.approx(57.5 * 1.03, rel=2e-3)
    _, period = _scalars(chunks[BELT_SERIES["period"][0]])
    assert period[0] == pytest.approx(200.0) and period[-1] == pytest.approx(200 / 1.03, rel=2e-3)
    (marker,) = [p for p in chunks if p.startswith("markers/belt_")]
    t, _ = _scalars(chunks[marker])
    assert t.tolist() == [pytest.approx(20.0)]
    events = [json.loads(line) for line in (run / "events.jsonl").read_text().splitlines()]
    (step,) = [e for e in events if e["kind"] == "belt_speed"]
    assert step["time_s"] == 20.0 and step["speed_to_m_s"] == pytest.approx(0.0575 * 1.03)


def test_the_cycles_at_the_belt_step_are_logged_by_phase(belt_run):
    """The learning tab shows the step's effect: the cycle it falls in (the 11th, from 20 s)
    and the next one have their error on the phase timeline, beside cycle_logged's."""
    _, chunks = belt_run
    prefix = "axes/x/error_by_cycle/cycle_"
    logged = {int(p[len(prefix) :]) for p in chunks if p.startswith(prefix)}
    assert logged == {1, 2, 3, 4, 5, 10, 11, 12}


def test_events_name_parts_by_number(belt_run):
    run, chunks = belt_run
    events = [json.loads(line) for line in (run / "events.jsonl").read_text().splitlines()]
    arrived = [e for e in events if e["kind"] == "arrived"]
    assert [e["part"] for e in arrived] == list(range(1, len(arrived) + 1))
    assert len({e["body"] for e in arrived}) < len(arrived)  # bodies are recycled
    for e in events:
        if e["kind"] in ("picked", "placed", "missed"):
            (first,) = [a for a in arrived if a["part"] == e["part"]]
            assert first["body"] == e["body"] and first["time_s"] <= e["time_s"]
    texts = [
        x for b in chunks["events"] for row in b.column("TextLog:text").to_pylist() for x in row
    ]
    assert not any("body" in x for x in texts)
    assert any(x.endswith(f"part {len(arrived)} arrived") for x in texts)


def test_design_documents_are_stamped_when_they_take_effect(belt_run):
    _, chunks = belt_run
    docs = []
    for b in chunks[entity("x", DESIGN)]:
        t = b.column("time").cast(pa.int64()).to_numpy(zero_copy_only=False) / 1e9
        texts = [row[0] for row in b.column("TextDocument:text").to_pylist()]
        docs += list(zip(t.tolist(), texts, strict=True))
    shown = dict(docs)  # the last logged at each time: the one the viewer shows
    (t0, first), *later = sorted(shown.items())
    assert "<!--" not in "".join(shown.values())
    assert t0 == 0.0 and "period 200 samples" in first and "harmonics 1, 2, 3" in first
    assert "gain margin" in first and "phase margin" in first
    assert later, "no document after the belt's step"
    t1, text = later[-1]
    assert 20.0 <= t1 < 22.0 and "harmonics 1, 2, 3" in text
    period = float(text.split("period ")[1].split(" samples")[0])
    assert period == pytest.approx(200 / 1.03, rel=2e-3)
    assert f"driving from t = {t1:.2f} s" in text


def test_spawn_without_a_display_fails_before_the_run(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = tmp_path / "run"
    code = main(
        [
            "run",
            "pick-and-place",
            "--cycles",
            "1",
            "--out",
            str(out),
            "--rrd",
            str(tmp_path / "r.rrd"),
            "--spawn",
        ]
    )
    assert code == 2
    assert "needs a display" in capsys.readouterr().err
    assert not out.exists() and not (tmp_path / "r.rrd").exists()
