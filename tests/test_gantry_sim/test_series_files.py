"""What a gantry run leaves for a reader, read back the way a user reads it: the streamed series
(``series.f64`` and its ``series.json``, by ``gantry_sim.output.stream.read_series``) against
the same run in memory, and the recording's series against those, in the units their names
give."""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
from collections import defaultdict

import numpy as np
import pyarrow as pa
import pytest
import rerun.chunk as rc

from gantry_sim.cli import main
from gantry_sim.config.scenario import load_scenario
from gantry_sim.output.stream import read_series
from gantry_sim.runs.gantry import plan_gantry, run_plan

CYCLES = 2
N = 200  # samples per cycle of pick-and-place
DT = 0.01  # its control period, s

# The fields of a sample and their units as gantry_sim.rig.env.AxisSample documents them.
AXIS_SAMPLE = {
    "reference": "m",
    "measurement": "m",
    "position": "m",
    "disturbance": "V",
    "controller_error": "m",
    "command": "V",
    "applied": "V",
    "u_tilde": "V",
    "disturbance_estimate": "V",
    "saturated": "1",
    "fault": "1",
    "predicted_error": "m",
}
# A unit's factor from SI: the number logged per metre or volt.
PER_SI = {"mm": 1e3, "um": 1e6, "V": 1.0}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """``gantry-sim run pick-and-place --cycles 2`` with a recording."""
    base = tmp_path_factory.mktemp("series")
    out, rrd = base / "out", base / "run.rrd"
    assert (
        main(
            ["run", "pick-and-place", "--cycles", str(CYCLES), "--out", str(out), "--rrd", str(rrd)]
        )
        == 0
    )
    return out, rrd


@pytest.fixture(scope="module")
def in_memory():
    """The same run, in memory."""
    result = run_plan(plan_gantry(load_scenario("pick-and-place"), cycles=CYCLES))
    assert result.stopped is None
    return result


def test_series_json_names_every_column_and_its_unit(run_dir):
    out, _ = run_dir
    header = json.loads((out / "series.json").read_text())
    fields = [f"{a}.{f}" for a in "xyz" for f in AXIS_SAMPLE]
    assert header["columns"] == ["time", *fields]
    assert len(header["columns"]) == 37
    assert header["dtype"] == "<f8"
    assert header["samples_per_cycle"] == N and header["control_dt"] == DT
    assert header["units"] == {
        "time": "s",
        **{f"{a}.{f}": unit for a in "xyz" for f, unit in AXIS_SAMPLE.items()},
    }
    # Every sample a whole row of 37 float64.
    assert (out / "series.f64").stat().st_size == CYCLES * N * 37 * 8


def test_read_series_gives_the_run_in_memory(run_dir, in_memory):
    out, _ = run_dir
    time_s, axes = read_series(out)
    # The same plan, seed and process: the same bits.
    np.testing.assert_array_equal(time_s, in_memory.time)
    np.testing.assert_allclose(time_s, np.arange(CYCLES * N) * DT, rtol=0, atol=1e-12)
    for a in "xyz":
        for field in dataclasses.fields(axes[a]):
            got = getattr(axes[a], field.name)
            want = getattr(in_memory.axes[a], field.name)
            assert got.dtype == want.dtype, (a, field.name)
            np.testing.assert_array_equal(got, want, err_msg=f"{a}.{field.name}")
    # Not a run of zeros: the axes move and the controllers act.
    assert np.ptp(axes["x"].reference) > 0.01 and np.ptp(axes["z"].applied) > 0.1


def test_read_series_takes_the_whole_rows_of_a_file_cut_short(run_dir, in_memory, tmp_path):
    out, _ = run_dir
    cut = tmp_path / "cut"
    shutil.copytree(out, cut)
    size = (cut / "series.f64").stat().st_size
    with open(cut / "series.f64", "r+b") as f:
        f.truncate(size - 37 * 8 - 100)  # one row and a part of the one before gone
    time_s, axes = read_series(cut)
    assert time_s.size == CYCLES * N - 2
    np.testing.assert_array_equal(time_s, in_memory.time[:-2])
    np.testing.assert_array_equal(axes["y"].error, in_memory.axes["y"].error[:-2])


def _seconds(column) -> np.ndarray:
    return column.cast(pa.int64()).to_numpy(zero_copy_only=False) / 1e9


def _recorded(rrd) -> tuple[dict, dict]:
    """Per entity path: its series names (static styles), and its (time s, value) rows."""
    names: dict[str, list[str]] = defaultdict(list)
    rows: dict[str, list] = defaultdict(list)
    for chunk in rc.RrdReader(str(rrd)).stream().to_chunks():
        path = chunk.entity_path.lstrip("/")
        batch = chunk.to_record_batch()
        columns = batch.schema.names
        for kind in ("SeriesLines:names", "SeriesPoints:names"):
            if kind in columns:
                for row in batch.column(kind).to_pylist():
                    names[path] += row or []
        if "Scalars:scalars" in columns and "time" in columns:
            t = _seconds(batch.column("time"))
            for ti, v in zip(t, batch.column("Scalars:scalars").to_pylist(), strict=True):
                rows[path].append((ti, v[0]))
    return names, rows


@pytest.mark.parametrize(
    ("path", "field"),
    [
        ("position/reference", "reference"),
        ("position/measured", "measurement"),
        ("error", "error"),
        ("input/command", "command"),
        ("input/applied", "applied"),
    ],
)
def test_the_recording_logs_each_series_in_the_unit_its_name_gives(run_dir, path, field):
    # The unit from the series' name, e.g. "reference (mm)"; its factor from SI from the unit
    # alone; the series in SI from the run's own directory (read_series).
    out, rrd = run_dir
    names, rows = _recorded(rrd)
    time_s, axes = read_series(out)
    for a in "xyz":
        entity = f"axes/{a}/{path}"
        (name,) = names[entity]
        unit = re.fullmatch(r".* \((mm|um|V)\)", name)
        assert unit, name
        logged = sorted(rows[entity])
        t = np.array([r[0] for r in logged])
        v = np.array([r[1] for r in logged])
        # The time index holds whole nanoseconds (2.11 s is logged as 2.109999999 s).
        np.testing.assert_allclose(t, time_s, rtol=0, atol=1.5e-9)
        si = getattr(axes[a], field)
        np.testing.assert_allclose(v, si * PER_SI[unit.group(1)], rtol=1e-14, atol=0)
    # The units the recording's docstring and README state: positions in mm, errors in um.
    expected = {"reference": "mm", "measurement": "mm", "error": "um"}.get(field, "V")
    assert names[f"axes/x/{path}"][0].endswith(f"({expected})")
