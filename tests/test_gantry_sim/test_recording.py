"""The recording's contents (gantry_sim.output.recording), read back with rerun's RrdReader:
units in every name, the limits once, the phase timeline and the per-cycle series, markers,
the per-axis design documents, the 3D entities shown and hidden, the blueprint's views."""

import math
from collections import defaultdict

import numpy as np
import pyarrow as pa
import pytest
import rerun.chunk as rc

from gantry_sim.design.kinds import build_controller, default_controllers
from gantry_sim.output.recording import (
    BY_CYCLE_PEAK,
    BY_CYCLE_RMS,
    CYCLE_MARKER,
    DESIGN,
    DRIVE_LIMITS,
    SERIES,
    RecordingWriter,
    blueprint,
    case_text,
    cycle_color,
    cycle_entity,
    cycle_logged,
    describe_controller,
    entity,
    write_loop_recording,
    write_recording,
)
from gantry_sim.rig.effects import Switch
from gantry_sim.rig.mjcf import drive_range
from gantry_sim.rig.run import run_gantry

CYCLES = 4
SWITCH_S = 5.0  # x hands over from nmss to pid in the third cycle
N = 200  # samples per cycle
DT = 0.01


def _seconds(column) -> list[float]:
    """A duration index column (ns) in seconds."""
    return (column.cast(pa.int64()).to_numpy(zero_copy_only=False) / 1e9).tolist()


class Rows:
    """Every chunk of a recording by entity path (without the leading /): its record
    batches, static or not."""

    def __init__(self, path):
        self.chunks = defaultdict(list)
        for chunk in rc.RrdReader(str(path)).stream().to_chunks():
            self.chunks[chunk.entity_path.lstrip("/")].append(chunk.to_record_batch())

    def column(self, path, name, *, static=None):
        """The values of column ``name`` over the entity's chunks, each row a list."""
        out = []
        for batch in self.chunks.get(path, []):
            if name not in batch.schema.names:
                continue
            is_static = "time" not in batch.schema.names and "phase" not in batch.schema.names
            if static is not None and is_static != static:
                continue
            out += batch.column(name).to_pylist()
        return out

    def flat(self, path, name, **kw):
        """The column's values, rows flattened (a text per row)."""
        return [x for row in self.column(path, name, **kw) for x in (row or [])]

    def scalars(self, path, index="time"):
        """(index values in s, scalars) of the entity's temporal scalar rows, by time."""
        t, v = [], []
        for batch in self.chunks.get(path, []):
            names = batch.schema.names
            if "Scalars:scalars" not in names or index not in names:
                continue
            t += _seconds(batch.column(index))
            v += batch.column("Scalars:scalars").to_pylist()
        order = np.argsort(t, kind="stable")
        return np.asarray(t)[order], [v[i] for i in order]

    def names(self, path):
        """The series names the entity's styles give (static or with its rows)."""
        got = []
        for kind in ("SeriesLines:names", "SeriesPoints:names"):
            for row in self.column(path, kind):
                got += row or []
        return got


def _describe(axis, kind):
    return describe_controller(build_controller(kind, axis), kind=kind, model="identified")


@pytest.fixture(scope="module")
def run():
    pid = build_controller("pid", "x")
    return run_gantry(
        default_controllers(),
        cycles=CYCLES,
        seed=3,
        switches=[Switch("x", SWITCH_S, pid, name="nmss -> pid", kind="pid")],
    )


@pytest.fixture(scope="module")
def recording(run, tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "run.rrd"
    write_recording(
        run,
        path,
        drive_limits=drive_range("x"),
        kinds={"x": "nmss", "y": "nmss", "z": "nmss"},
        describe=_describe,
    )
    return Rows(path)


def _view_names(path):
    reader = rc.RrdReader(str(path))
    names = set()
    for chunk in reader.stream(store=reader.blueprints()[0]).to_chunks():
        batch = chunk.to_record_batch()
        for column in batch.schema.names:
            if column.endswith(":display_name"):
                for v in batch.column(column).to_pylist():
                    names |= set(v) if isinstance(v, list) else {v}
    return names - {None}


# What each series is, as the first tutorial tells its reader (docs/tutorials/first-run.md): the
# positions in mm, the errors in um, the commands and the disturbance estimate in volts.
UNIT_OF = {
    "reference": "mm",
    "measurement": "mm",
    "error": "um",
    "command": "V",
    "applied": "V",
    "disturbance_estimate": "V at the drive",
}
# A unit's size in the run's SI units (m, V): the value a series shows is value_SI * PER_SI.
PER_SI = {"mm": 1e3, "um": 1e6, "V": 1.0, "V at the drive": 1.0}


def test_every_series_is_named_with_its_unit(recording):
    for axis in "xyz":
        for field, name in SERIES.items():
            got = recording.names(entity(axis, name))
            assert len(got) == 1 and got[0].endswith(f"({UNIT_OF[field]})"), (axis, field, got)


def test_series_are_logged_in_their_units(recording, run):
    for axis, s in run.axes.items():
        for field in ("reference", "measurement", "error", "command", "applied"):
            t, v = recording.scalars(entity(axis, SERIES[field]))
            (name,) = recording.names(entity(axis, SERIES[field]))
            unit = name[name.rindex("(") + 1 : -1]  # the unit the viewer shows
            np.testing.assert_array_equal(np.concatenate(v), getattr(s, field) * PER_SI[unit])
            np.testing.assert_allclose(t, run.time, atol=1e-9)


def test_the_drive_limits_are_logged_once_as_static(recording):
    for axis in "xyz":
        path = entity(axis, DRIVE_LIMITS)
        assert recording.column(path, "Scalars:scalars", static=False) == []
        (limits,) = recording.column(path, "Scalars:scalars", static=True)
        assert limits == list(drive_range("x"))
        assert recording.names(path) == ["lower drive limit (V)", "upper drive limit (V)"]
        assert not any("limit" in p for p in recording.chunks if p.startswith(f"axes/{axis}/input"))


def test_the_disturbance_estimate_is_absent_while_a_pid_drives(recording, run):
    t, _ = recording.scalars(entity("x", SERIES["disturbance_estimate"]))
    assert t.size and t.max() < SWITCH_S  # nmss until the switch, nothing after
    t_y, v_y = recording.scalars(entity("y", SERIES["disturbance_estimate"]))
    present = ~(
        (run.axes["y"].disturbance_estimate == 0) & (run.axes["y"].u_tilde == run.axes["y"].command)
    )
    np.testing.assert_array_equal(np.concatenate(v_y), run.axes["y"].disturbance_estimate[present])
    assert t_y.max() == pytest.approx(run.time[-1])


def test_each_cycle_has_its_error_on_the_phase_timeline(recording, run):
    error = run.axes["z"].error * 1e6
    for c in range(1, CYCLES + 1):
        path = cycle_entity("z", c)
        phase, v = recording.scalars(path, index="phase")
        np.testing.assert_allclose(phase, np.arange(N) * DT, atol=1e-9)
        np.testing.assert_array_equal(np.concatenate(v), error[(c - 1) * N : c * N])
        assert recording.scalars(path, index="time")[0].size == 0  # the phase timeline only
        # named with the controller that drove it: x switches to pid in cycle 3
        assert recording.names(path) == [f"cycle {c} (um), nmss"]
    assert recording.names(cycle_entity("x", 2)) == ["cycle 2 (um), nmss"]
    assert recording.names(cycle_entity("x", 3)) == ["cycle 3 (um), nmss -> pid"]
    assert recording.names(cycle_entity("x", 4)) == ["cycle 4 (um), pid"]
    first = recording.column(cycle_entity("z", 1), "SeriesLines:colors")
    last = recording.column(cycle_entity("z", CYCLES), "SeriesLines:colors")
    assert first != last
    assert cycle_color(1, 30) == (68, 1, 84, 255) and cycle_color(30, 30) == (253, 231, 37, 255)


def test_long_runs_keep_a_few_cycles_series():
    kept = [c for c in range(1, 3001) if cycle_logged(c)]
    assert kept[:7] == [1, 2, 3, 4, 5, 10, 15] and len(kept) < 50


def test_per_cycle_rms_and_peak_are_in_um_on_the_time_and_cycle_timelines(recording, run):
    e = run.axes["y"].error.reshape(CYCLES, N) * 1e6
    for path, expected, name in (
        (BY_CYCLE_RMS, np.sqrt(np.mean(e**2, axis=1)), "RMS error (um)"),
        (BY_CYCLE_PEAK, np.max(np.abs(e), axis=1), "peak |error| (um)"),
    ):
        t, rows = recording.scalars(entity("y", path))
        np.testing.assert_allclose(t, np.arange(1, CYCLES + 1) * N * DT)
        np.testing.assert_allclose(np.concatenate(rows), expected, rtol=1e-12)
        c, _ = recording.scalars(entity("y", path), index="cycle")
        np.testing.assert_allclose(c * 1e9, np.arange(1, CYCLES + 1))  # a sequence: 1, 2, ..
        assert recording.names(entity("y", path))[:1] == [name]
    (switch,) = [p for p in recording.chunks if p.startswith("axes/x/by_cycle/switch_")]
    t, _ = recording.scalars(switch)
    assert t.tolist() == [pytest.approx(SWITCH_S)]
    assert "(cycle 3)" in recording.names(switch)[0]


def test_the_run_summary_gives_last_cycle_and_steady_rms_in_um(recording, run):
    (text,) = recording.flat("run_summary", "TextDocument:text", static=True)
    e = run.axes["z"].error.reshape(CYCLES, N) * 1e6
    last = np.sqrt(np.mean(e[-1] ** 2))
    steady = np.sqrt(np.mean(e[-CYCLES:] ** 2))  # fewer than 5 cycles: all of them
    row = next(line for line in text.splitlines() if line.startswith("| z |"))
    assert row.startswith(f"| z | {last:.3g} | {steady:.3g} | ")
    assert f"complete cycles**: {CYCLES}" in text
    assert "placed" in text and "axis x: nmss -> pid at 5.00 s" in text


def test_cycle_starts_and_switches_are_marked(recording, run):
    t, v = recording.scalars(CYCLE_MARKER)
    np.testing.assert_allclose(t, np.arange(CYCLES) * N * DT, atol=1e-9)
    assert all(x == [0.0] for x in v)
    (switch,) = [p for p in recording.chunks if p.startswith("axes/x/markers/switch_")]
    t, _ = recording.scalars(switch)
    assert t.tolist() == [pytest.approx(SWITCH_S)]
    (name,) = recording.names(switch)
    jump = run.switches[0].command_jump
    assert "nmss -> pid" in name and f"jump {jump:.3g} V" in name
    assert not [p for p in recording.chunks if p.startswith(("axes/y/markers", "axes/z/markers"))]
    texts = recording.flat("events", "TextLog:text")
    assert any("axis x controller switch nmss -> pid: command jump" in x for x in texts)


def test_each_axis_has_its_design_document_updated_at_each_switch(recording):
    logged = recording.flat(entity("x", DESIGN), "TextDocument:text")
    times = [x for b in recording.chunks[entity("x", DESIGN)] for x in _seconds(b.column("time"))]
    # The viewer shows the last document logged at a time: the start's is logged again with
    # its margins, computed beside the run, at close.
    shown = dict(zip(times, logged, strict=True))
    assert sorted(shown) == [0.0, pytest.approx(SWITCH_S)]
    first, second = (shown[t] for t in sorted(shown))
    assert "<!--" not in first + second
    assert first.startswith("# axis x: `nmss`")
    for needle in ("spectral radius", "internal model", "observer poles", "identified model"):
        assert needle in first, needle
    assert second.startswith("# axis x: `pid`") and "after the switch nmss -> pid" in second
    gains = build_controller("pid", "x").gains
    assert f"kp = {gains['kp']:.4g} V/m" in second and f"ki = {gains['ki']:.4g} V/(m s)" in second
    assert "DC and harmonics 1, 2, 3" in first and "period 200 samples" in first
    assert "gain margin" in first and "phase margin" in first and "delay margin" in first
    # every gain with its units, every margin with its meaning
    assert "**state feedback gain K** (u = -K x): [" in first and "] V/m on e(k)" in first
    assert "] V/V on u~(k-1)" in first and "**observer gain K_ob**" in first
    for line in first.splitlines():
        if line.startswith(("**gain margin**", "**phase margin**", "**delay margin**")):
            assert "destabilise" in line, line
    y_times = [x for b in recording.chunks[entity("y", DESIGN)] for x in _seconds(b.column("time"))]
    assert set(y_times) == {0.0}


def test_a_sweep_case_document_gives_its_index_values_and_draws():
    text = case_text(
        {"case": 12, "values": {"axes.x.controller": "pid"}, "draws": {"x.mass": 1.07}, "seed": 3}
    )
    assert text.startswith("# sweep case 12")
    assert "`axes.x.controller` = pid" in text and "`x.mass` = 1.07" in text
    assert "**seed**: 3" in text


def test_each_part_has_its_own_number_in_the_event_log(recording):
    texts = recording.flat("events", "TextLog:text")
    arrivals = [x for x in texts if x.endswith("arrived")]
    assert [a.split("part ")[1].split(" ")[0] for a in arrivals] == ["1", "2", "3", "4"]
    assert arrivals[1].endswith("part 2 arrived") and "body" not in arrivals[1]
    assert any(x.endswith("part 1 placed") for x in texts)
    assert set(recording.flat("events", "TextLog:level")) <= {"INFO", "WARN"}


def test_parts_are_shown_only_while_in_use(recording, run):
    arrived = [e.time for e in run.events if e.kind == "arrived" and e.part == 0]
    parked = [e.time for e in run.events if e.kind in ("placed", "missed") and e.part == 0]
    boxes = recording.chunks["scene/part_0/boxes"]
    shown = [
        x for b in boxes if "Boxes3D:half_sizes" in b.schema.names for x in _seconds(b["time"])
    ]
    cleared = [
        x for b in boxes if "Clear:is_recursive" in b.schema.names for x in _seconds(b["time"])
    ]
    assert shown == pytest.approx(arrived) and cleared == pytest.approx(parked)
    for part in (1, 2, 3):  # never used: never drawn, no poses
        assert f"scene/part_{part}/boxes" not in recording.chunks
        assert f"scene/part_{part}" not in recording.chunks


def test_the_frame_is_drawn_once(recording):
    (centers,) = recording.column("scene/frame/boxes", "Boxes3D:centers", static=True)
    assert len(centers) == 6  # two rails, four legs
    z = sorted(c[2] for c in centers)
    assert z[0] > 0 and z[-1] < 0.45  # legs above the floor, rails under the X carriage


def test_the_blueprint_names_units_and_has_the_tabs(tmp_path, run):
    path = tmp_path / "b.rrd"
    write_recording(run, path, drive_limits=drive_range("x"))
    names = _view_names(path)
    for tab in ("axes", "learning across cycles", "per-cycle RMS and peak", "gantry 3D"):
        assert tab in names
    for axis in "xyz":
        for view in (
            "position (mm): reference r grey, measured y blue",
            "tracking error e = y - r (um)",
            "error (um) from cycle 3 on",
            "u blue, u_act orange, estimate mu^ green (V; drive limits -10 to 10 V)",
            "error (um) against the phase (s), from cycle 3 on",
            "per-cycle RMS blue and peak |error| red (um)",
            "RMS and peak (um), the last cycles' scale",
            "peak |u| by cycle blue, drive limit grey (V)",
        ):
            assert f"{axis}: {view}" in names, view


def test_a_blueprint_variant_opens_another_tab_and_timeline(tmp_path):
    path = tmp_path / "learning.rbl"
    blueprint(active_tab="learning across cycles", timeline="phase").save("gantry-sim", str(path))
    assert path.stat().st_size > 0
    with pytest.raises(ValueError):
        blueprint(active_tab="no such tab")


def test_plain_entries_and_no_scene_still_record(tmp_path):
    writer = RecordingWriter(tmp_path / "p.rrd", axes=("x",), limits=(-1.0, 1.0))

    class S:
        reference = measurement = error = command = applied = disturbance_estimate = np.zeros(3)

    writer.append(np.arange(3) * DT, {"x": S()}, entries=[(0.01, "hello")])
    rows = Rows(writer.close())
    assert rows.flat("events", "TextLog:text") == ["   0.01 s  hello"]
    # no u_tilde: the estimate is taken as present
    assert rows.scalars(entity("x", SERIES["disturbance_estimate"]))[0].size == 3


def test_a_loop_recording_is_in_the_plants_units(tmp_path, run):
    s = run.axes["x"]

    class Loop:
        reference, measurement, error = s.reference, s.measurement, s.error
        command, applied, disturbance_estimate = s.command, s.applied, s.disturbance_estimate
        u_tilde, saturated, output = s.u_tilde, s.saturated, s.measurement

    path = write_loop_recording(
        Loop(), tmp_path / "l.rrd", axis="plant", dt=DT, limits=(-10, 10), samples_per_cycle=N
    )
    rows = Rows(path)
    _, v = rows.scalars(entity("plant", SERIES["error"]))
    np.testing.assert_array_equal(np.concatenate(v), s.error)
    assert rows.names(entity("plant", SERIES["error"]))[0].endswith("(plant units)")


def test_a_servo_run_shows_each_axis_motor_force_against_its_ratings(tmp_path):
    """The per-cycle tab plots each axis's motor force per cycle (peak, RMS) with its drive's
    peak and continuous ratings (gantry_sim.rig.servo.DRIVES), as the run's cycles.jsonl has
    them."""
    import json

    from gantry_sim.cli import main
    from gantry_sim.rig.servo import DRIVES

    out, rrd = tmp_path / "out", tmp_path / "run.rrd"
    assert (
        main(["run", "pick-and-place", "--cycles", "2", "--out", str(out), "--rrd", str(rrd)]) == 0
    )
    names = _view_names(rrd)
    rows = Rows(rrd)
    cycles = [json.loads(line) for line in (out / "cycles.jsonl").read_text().splitlines()]
    for a in "xyz":
        assert f"{a}: motor force (N) by cycle: peak red, RMS blue, ratings grey" in names
        _, peak = rows.scalars(f"axes/{a}/drive/peak_force")
        _, rating = rows.scalars(f"axes/{a}/drive/peak_rating")
        _, continuous = rows.scalars(f"axes/{a}/drive/continuous_rating")
        assert [p[0] for p in peak] == [c["drives"][a]["peak_force_n"] for c in cycles]
        assert {r[0] for r in rating} == {DRIVES[a].peak_force_n}
        assert {r[0] for r in continuous} == {DRIVES[a].continuous_force_n}
        assert rows.names(f"axes/{a}/drive/peak_rating") == ["peak rating (N)"]
        # each cycle's peak |u| against the drive limit, on the per-cycle tab
        assert f"{a}: peak |u| by cycle blue, drive limit grey (V)" in names
        _, peak_u = rows.scalars(f"axes/{a}/command_by_cycle/peak")
        _, limit = rows.scalars(f"axes/{a}/command_by_cycle/limit")
        assert len(peak_u) == len(cycles) and all(0 < p[0] <= 10.0 for p in peak_u)
        assert {x[0] for x in limit} == {10.0}
    # on the axes tab too, under each axis's command: its peak and RMS force, the ratings
    # in the title, over the run's time
    from gantry_sim.output.recording.opened import opened_blueprint

    axes_tab = {v.name: v for v in opened_blueprint(rrd).views if v.tab == "axes"}
    for a in "xyz":
        d = DRIVES[a]
        view = axes_tab[
            f"{a}: motor force by cycle (N; rated {d.peak_force_n:g} peak, "
            f"{d.continuous_force_n:g} continuous): peak red, RMS blue"
        ]
        assert view.contents[:2] == (f"/axes/{a}/drive/peak_force", f"/axes/{a}/drive/rms_force")
        assert view.view_range == (0.0, 4.0)
    # the drives' ratings, on the controllers tab
    assert "drives: limits and ratings" in names
    (drives,) = rows.flat("drives", "TextDocument:text", static=True)
    for a in "xyz":
        assert f"| {a} | -10 to 10 | {DRIVES[a].peak_force_n:.4g} | " in drives
    # the run summary: the motor force in two tables of four columns (they fit 1920 px)
    (summary,) = rows.flat("run_summary", "TextDocument:text", static=True)
    assert "| axis | peak (N) | RMS (N) | at the limit |" in summary
    assert "| axis | continuous use | limit events | fold-backs |" in summary
    assert " of 1000 | " in summary and " % of steps |" in summary


def test_an_error_too_wide_for_its_steps_to_be_labelled_gets_three_of_the_next_power():
    """+-4900 um holds 9.7 steps of 1000, more than rerun labels on the error view: it labels
    steps of 10000, so the range is widened to -10000 .. 10000 (with 5 % of margin); a span
    of 7.3 steps, or one with few multiples, is left to rerun or widened as before."""
    from gantry_sim.output.recording.blueprint import ERROR_STEPS, readable_range

    assert readable_range(-4900.0, 4800.0, most=ERROR_STEPS) == pytest.approx((-11000, 11000))
    assert readable_range(-4900.0, 4800.0) is None  # 9 multiples of 1000: rerun's own range
    assert readable_range(-3300.0, 4000.0, most=ERROR_STEPS) is None
    assert readable_range(-60.0, 60.0, most=ERROR_STEPS) == pytest.approx((-110.0, 110.0))


def test_the_force_view_runs_from_0_to_a_round_value_above_the_peak():
    """0 to 1 or 2 times a power of ten (rerun labels two steps on the short view), 5 % of
    margin each side."""
    from gantry_sim.output.recording.blueprint import force_range

    for peak, top in ((111.3, 200.0), (32.6, 100.0), (11.8, 20.0), (200.0, 200.0), (9.0, 10.0)):
        assert force_range(peak) == pytest.approx((-0.05 * top, 1.05 * top)), peak
    assert force_range(0.0) is None and force_range(math.nan) is None


def test_the_steady_view_is_scaled_for_three_labelled_ticks_or_more():
    """+-1 or +-2 powers of ten (rerun labels four steps at most on the short view): the
    steady band within, its peaks clipped to 80 % at most."""
    from gantry_sim.output.recording.blueprint import steady_range

    for peak, half in ((8.0, 10.0), (20.4, 20.0), (25.0, 20.0), (30.0, 100.0), (120.0, 100.0)):
        lo, hi = steady_range(-peak, peak)
        assert (lo, hi) == pytest.approx((-1.05 * half, 1.05 * half)), peak
    assert steady_range(0.0, 0.0) is None
