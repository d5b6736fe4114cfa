"""`gantry-sim run`: summary, rerun recording, interruption."""

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import rerun.chunk as rc

from gantry_sim.cli import main
from gantry_sim.design.kinds import default_controllers
from gantry_sim.output.recording import SCENE_EVERY, SERIES, entity
from gantry_sim.rig.run import run_gantry


def _series(path):
    """Every scalar series of the recording, by entity path."""
    out = {}
    for chunk in rc.RrdReader(str(path)).stream().to_chunks():
        batch = chunk.to_record_batch()
        if "Scalars:scalars" in batch.schema.names:
            values = np.array(batch.column("Scalars:scalars").to_pylist(), dtype=float).ravel()
            out[chunk.entity_path.lstrip("/")] = np.concatenate(
                (out.get(chunk.entity_path.lstrip("/"), np.array([])), values)
            )
    return out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    code = main(
        [
            "run",
            "pick-and-place",
            "--cycles",
            "3",
            "--seed",
            "7",
            "--out",
            str(d / "a"),
            "--rrd",
            str(d / "a.rrd"),
        ]
    )
    assert code == 0
    return d


# The unit each series is named with (tests/test_gantry_sim/test_recording.py checks the
# names), as a factor on the run's SI value.
PER_SI = {
    "reference": 1e3,
    "measurement": 1e3,
    "error": 1e6,
    "command": 1.0,
    "applied": 1.0,
    "disturbance_estimate": 1.0,
}


def test_recording_holds_the_runs_arrays(recorded):
    """Every series is the run's array in the unit its name states (positions m -> mm,
    errors m -> um, volts as they are), exactly; the disturbance estimate only at the
    samples where the controller has one (not mu^ = 0 with u~ = u)."""
    run = run_gantry(default_controllers(), cycles=3, seed=7)
    series = _series(recorded / "a.rrd")
    for axis, s in run.axes.items():
        for field, name in SERIES.items():
            expected = getattr(s, field) * PER_SI[field]
            if field == "disturbance_estimate":
                expected = expected[~((s.disturbance_estimate == 0) & (s.u_tilde == s.command))]
            np.testing.assert_array_equal(series[entity(axis, name)], expected, err_msg=name)


def test_recording_has_the_per_axis_blueprint(recorded):
    reader = rc.RrdReader(str(recorded / "a.rrd"))
    names = set()
    for chunk in reader.stream(store=reader.blueprints()[0]).to_chunks():
        batch = chunk.to_record_batch()
        for column in batch.schema.names:
            if column.endswith(":display_name"):
                names |= {
                    v[0] if isinstance(v, list) else v
                    for v in batch.column(column).to_pylist()
                    if v
                }
    for axis in "xyz":
        for view in (
            "position (mm): reference r grey, measured y blue",
            "tracking error e = y - r (um)",
            "error (um) from cycle 3 on",
            "u blue, u_act orange, estimate mu^ green (V; drive limits -10 to 10 V)",
            "error (um) against the phase (s), from cycle 3 on",
            "per-cycle RMS blue and peak |error| red (um)",
        ):
            assert f"{axis}: {view}" in names


def test_summary_is_the_same_with_and_without_a_recording(recorded, tmp_path):
    assert (
        main(["run", "pick-and-place", "--cycles", "3", "--seed", "7", "--out", str(tmp_path)]) == 0
    )
    a = json.loads((recorded / "a" / "summary.json").read_text())
    b = json.loads((tmp_path / "summary.json").read_text())
    for doc in (a, b):
        for key in ("wall_time_s", "setup_s", "loop_s", "realtime_factor", "recording"):
            doc.pop(key)
    assert a == b
    assert a["task"]["parts_picked"] == 3 and a["complete"]
    assert set(a["axes"]["x"]) == {
        "rms_error",
        "rms_error_by_cycle",
        "steady_rms_error",
        "max_abs_error",
        "max_abs_command",
        "saturated_fraction",
    }


def test_unknown_scenario_lists_the_known_ones(capsys):
    assert main(["run", "pick-n-place"]) == 2
    assert (
        "built-in: belt-speed-step, belt-speed-wobble, case-study-1, case-study-2, "
        "disturbance-rejection, pick-and-place, pick-and-place-ideal"
    ) in (capsys.readouterr().err)


@pytest.mark.slow
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupt_leaves_a_valid_recording_and_the_partial_summary(tmp_path, sig, code):
    rrd = tmp_path / "run.rrd"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gantry_sim",
            "run",
            "pick-and-place",
            "--cycles",
            "500",
            "--out",
            str(tmp_path),
            "--rrd",
            str(rrd),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # Into the run: the first cycles are on disk (past the imports and the design).
    from gantry_sim.output.rundir import read_status

    t0 = time.monotonic()
    while time.monotonic() - t0 < 60 and not (
        (read_status(tmp_path) or {}).get("state") == "running"
        and (tmp_path / "cycles.jsonl").exists()
        and (tmp_path / "cycles.jsonl").read_bytes().count(b"\n") >= 12
    ):
        time.sleep(0.05)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert f"interrupted by {sig.name}" in err
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert not summary["complete"] and summary["sim_time_s"] > 0
    series = _series(rrd)  # the file reads back: a valid recording
    n = round(summary["sim_time_s"] / 0.01)
    assert series[entity("x", "error")].size == n


def _one_cycle(out, rrd, *options):
    return main(
        ["run", "pick-and-place", "--cycles", "1", "--out", str(out), "--rrd", str(rrd), *options]
    )


def test_controller_option_swaps_only_that_axis(tmp_path):
    base, swapped = tmp_path / "base.rrd", tmp_path / "pid.rrd"
    assert _one_cycle(tmp_path / "b", base) == 0
    assert _one_cycle(tmp_path / "p", swapped, "--controller", "x=pid") == 0
    summary = json.loads((tmp_path / "p" / "summary.json").read_text())
    assert summary["controllers"] == {"x": "pid", "y": "nmss", "z": "nmss"}
    a, b = _series(base), _series(swapped)
    before_pick = slice(0, 100)  # the axes are independent until a part is grasped at 1 s
    applied = entity("x", SERIES["applied"])
    assert not np.array_equal(a[applied], b[applied])
    # The carriages' friction constraints are solved together, so the other axes differ from
    # the base run by the solver's rounding (1e-11 relative), not by their dynamics.
    for axis in "yz":
        for name in SERIES.values():
            np.testing.assert_allclose(
                a[entity(axis, name)][before_pick],
                b[entity(axis, name)][before_pick],
                rtol=1e-9,
                atol=1e-12,
            )


@pytest.mark.parametrize(
    "option,needle",
    [("w=pid", "AXIS one of x, y, z"), ("x=lqg", "unknown kind 'lqg'; known: nmss, nmss-paper")],
)
def test_bad_controller_option_is_refused(capsys, option, needle):
    assert main(["run", "pick-and-place", "--controller", option]) == 2
    assert needle in capsys.readouterr().err


RUN = (sys.executable, "-m", "gantry_sim", "run", "pick-and-place")


def _limited(limit_bytes):
    """A child process whose files cannot grow past ``limit_bytes`` (RLIMIT_FSIZE): writes
    past it fail with EFBIG, as on a full disk, with no root needed."""
    import resource

    def setup():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    return setup


def test_a_full_disk_during_the_recording_keeps_the_summary_and_the_partial_file(tmp_path):
    out, rrd = tmp_path / "out", tmp_path / "run.rrd"
    proc = subprocess.run(
        [*RUN, "--cycles", "12", "--out", str(out), "--rrd", str(rrd)],
        capture_output=True,
        text=True,
        preexec_fn=_limited(1_500_000),  # the recording passes it after about 5 cycles
        timeout=300,
    )
    assert proc.returncode == 1, proc.stderr
    assert "cannot write the recording" in proc.stderr and "Traceback" not in proc.stderr
    assert not rrd.exists()  # never a truncated file at the final path
    assert (tmp_path / "run.rrd.partial").exists()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and summary["sim_time_s"] == pytest.approx(24.0)
    assert summary["recording"]["verified"] is False and summary["recording"]["error"]
    assert summary["recording"]["path"].endswith("run.rrd.partial")
    assert json.loads((out / "status.json").read_text())["state"] == "complete"


def test_a_full_disk_for_the_series_stops_the_run_with_its_summary(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run(
        [*RUN, "--cycles", "30", "--out", str(out)],
        capture_output=True,
        text=True,
        preexec_fn=_limited(400_000),  # series.f64 grows by about 58 kB a cycle
        timeout=120,
    )
    assert proc.returncode == 1, proc.stderr
    assert "cannot write the run's series" in proc.stderr and "Traceback" not in proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["complete"] and "series" in summary["stopped"]
    cycles = (out / "cycles.jsonl").read_text().splitlines()
    assert 3 <= len(cycles) < 30  # every cycle written before the disk filled
    assert [json.loads(c)["cycle"] for c in cycles] == list(range(1, len(cycles) + 1))


def test_recording_has_the_3d_scene_in_motion(recorded):
    run = run_gantry(default_controllers(), cycles=3, seed=7)
    reader = rc.RrdReader(str(recorded / "a.rrd"))
    translations, shapes = {}, set()
    for chunk in reader.stream().to_chunks():
        batch = chunk.to_record_batch()
        path = chunk.entity_path.lstrip("/")
        if "Transform3D:translation" in batch.schema.names:
            values = np.array(batch.column("Transform3D:translation").to_pylist()).reshape(-1, 3)
            translations[path] = np.concatenate((translations.get(path, np.empty((0, 3))), values))
        if any(n.startswith(("Boxes3D:", "Cylinders3D:")) for n in batch.schema.names):
            shapes.add(path)
    position = run.scene["position"][::SCENE_EVERY]  # the scene at 50 Hz
    for i, body in enumerate(run.scene["bodies"]):
        expected = position[:, i]
        if body.startswith("part_"):  # a parked part's pose is not logged (it is not shown)
            expected = expected[np.any(expected != position[0, i], axis=1)]
        if not expected.size or "absorber" in body:  # absorbers: inside a carriage, not drawn
            assert f"scene/{body}" not in translations
            continue
        got = translations[f"scene/{body}"].reshape(-1, 3)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-6)
    assert {
        "scene/world/boxes",
        "scene/frame/boxes",
        "scene/z_carriage/cylinders",
        "scene/part_0/boxes",
    } <= shapes


def test_recording_holds_the_servo_drives_forces_cycle_by_cycle(recorded):
    """On the servo drives each axis's motor force figures of each cycle (cycles.jsonl's)
    are series of the recording at the cycle's end, and the run-summary document gives the
    run's (summary.json's)."""
    series = _series(recorded / "a.rrd")
    lines = [json.loads(x) for x in (recorded / "a" / "cycles.jsonl").read_text().splitlines()]
    assert len(lines) == 3
    for axis in ("x", "y", "z"):
        for key, name in (
            ("peak_force_n", "peak_force"),
            ("rms_force_n", "rms_force"),
            ("at_limit_fraction", "at_limit"),
            ("continuous_use", "continuous_use"),
        ):
            expected = [line["drives"][axis][key] for line in lines]
            np.testing.assert_array_equal(series[entity(axis, f"drive/{name}")], expected)
    drives = json.loads((recorded / "a" / "summary.json").read_text())["drives"]
    text = ""
    for chunk in rc.RrdReader(str(recorded / "a.rrd")).stream().to_chunks():
        batch = chunk.to_record_batch()
        if (
            chunk.entity_path.lstrip("/") == "run_summary"
            and "TextDocument:text" in batch.schema.names
        ):
            text = batch.column("TextDocument:text").to_pylist()[-1][0]
    row = next(line for line in text.splitlines() if line.startswith("| x |") and " of " in line)
    assert f"| {drives['x']['peak_force_n']:.4g} of 1000 |" in row
    assert f"| {drives['x']['rms_force_n']:.4g} |" in row


@pytest.mark.parametrize(
    "override, kind, feedforward",
    [
        ("x=nmss+zpetc", "nmss", "zpetc"),
        ("x=pid-ff", "pid-ff", "zpetc"),  # the kind's own default
        ("x=pid-ff+none", "pid-ff", "none"),
        ("x=pid+velocity", "pid", "velocity"),
    ],
)
def test_the_summary_names_each_axis_feedforward_as_run(tmp_path, override, kind, feedforward):
    import json

    from gantry_sim.cli import main

    out = tmp_path / "run"
    assert (
        main(
            ["run", "pick-and-place", "--cycles", "1", "--controller", override, "--out", str(out)]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controllers"]["x"] == kind
    assert summary["feedforward"] == {"x": feedforward, "y": "none", "z": "none"}


def test_a_switch_takes_a_feedforward_and_every_output_names_it(tmp_path):
    # --switch x=pid+zpetc@2 was refused ("unknown kind"), though --switch takes KIND as
    # --controller does. The switched-in PID runs with ZPETC (the PID alone lags by about
    # 1.7 mm RMS, with ZPETC a few um: test_baselines_study), and the summary's switch, each
    # cycle of cycles.jsonl and the recording's controller document say so.
    from gantry_sim.cli import main

    out = tmp_path / "run"
    argv = ["run", "pick-and-place", "--cycles", "3", "--switch", "x=pid+zpetc@2"]
    assert main([*argv, "--out", str(out), "--rrd", str(tmp_path / "a.rrd")]) == 0
    summary = json.loads((out / "summary.json").read_text())
    (switch,) = summary["switches"]
    assert (switch["kind"], switch["feedforward"], switch["time_s"]) == ("pid", "zpetc", 2.0)
    assert summary["axes"]["x"]["rms_error_by_cycle"][2] < 50e-6
    cycles = [json.loads(line) for line in (out / "cycles.jsonl").read_text().splitlines()]
    assert [c["controllers"]["x"] for c in cycles] == [
        {"kind": "nmss", "feedforward": "none"},  # cycle 1 ends at 2 s, as the switch comes
        {"kind": "pid", "feedforward": "zpetc"},
        {"kind": "pid", "feedforward": "zpetc"},
    ]
    assert {c["controllers"]["y"]["kind"] for c in cycles} == {"nmss"}
    texts = []
    for chunk in rc.RrdReader(str(tmp_path / "a.rrd")).stream().to_chunks():
        batch = chunk.to_record_batch()
        if "design" in chunk.entity_path and "TextDocument:text" in batch.schema.names:
            texts += [t[0] for t in batch.column("TextDocument:text").to_pylist() if t]
    pid = [t for t in texts if t.startswith("# axis x: `pid`")]
    assert pid and all("**reference feedforward**: `zpetc`" in t for t in pid), texts
    nmss = [t for t in texts if t.startswith("# axis y: `nmss`")]
    assert nmss and all("**reference feedforward**: none" in t for t in nmss), texts


def test_a_feedforward_after_a_plug_in_switch_is_refused(tmp_path, capsys):
    from gantry_sim.cli import main

    out = tmp_path / "run"
    argv = ["run", "pick-and-place", "--cycles", "1", "--out", str(out)]
    assert main([*argv, "--switch", "x=pid+fast@1"]) == 2
    err = capsys.readouterr().err
    assert "'x=pid+fast@1'" in err and "one of none, velocity, zpetc" in err
    assert not (out / "summary.json").exists()
