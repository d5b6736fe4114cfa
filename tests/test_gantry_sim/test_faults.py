"""Runs that are killed, raced, interrupted or diverge leave a directory that tells the truth."""

import json
import os
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest
import rerun.chunk as rc

from gantry_sim.cli import main
from gantry_sim.output.rundir import read_status
from gantry_sim.output.stream import read_series
from gantry_sim.runs.streaming import RECORDING_CYCLES

RUN = (sys.executable, "-m", "gantry_sim", "run", "pick-and-place")
N = 200  # samples per cycle


def _wait_for(predicate, timeout=60.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if predicate():
            return True
        time.sleep(0.05)
    return False


def _recorded_rows(path) -> int:
    rows = 0
    with warnings.catch_warnings():
        # a killed run's partial recording has no footer yet: rerun says so, and scans it
        warnings.filterwarnings("ignore", message="RRD file has no footer")
        for chunk in rc.RrdReader(str(path)).stream().to_chunks():
            if chunk.entity_path.lstrip("/") == "axes/x/error":
                rows += chunk.to_record_batch().num_rows
    return rows


def _cycles(out) -> list[dict]:
    """The per-cycle file's complete lines (a kill may cut the last one short)."""
    text = (out / "cycles.jsonl").read_text()
    lines = text.split("\n")
    complete = lines[:-1]  # the part after the last newline is not a whole line
    return [json.loads(line) for line in complete]


def _cycles_done(out, pid) -> int:
    """Complete cycles in the directory once the run ``pid`` holds it; -1 before."""
    status = read_status(out)
    if status is None or status.get("pid") != pid or not (out / "cycles.jsonl").exists():
        return -1
    return len(_cycles(out))


@pytest.mark.slow
def test_a_run_killed_at_any_moment_leaves_the_truth(tmp_path):
    out, rrd = tmp_path / "out", tmp_path / "run.rrd"
    # An earlier, complete run in the same directory: its results must not pass for the next's.
    assert main(["run", "pick-and-place", "--cycles", "1", "--out", str(out)]) == 0
    # Killed at once (before it takes the directory), then once it has run 1, 5, 30 and 60
    # cycles (the last two past the first RECORDING_CYCLES, with a partial recording):
    # each moment is reached by waiting for it, not by a sleep that may fall elsewhere.
    observed = {"before the directory": 0, "cycles": 0, "recording": 0}
    for cycles_before_kill in (None, 1, 5, 30, 60):
        proc = subprocess.Popen(
            [*RUN, "--cycles", "400", "--out", str(out), "--rrd", str(rrd)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        if cycles_before_kill is not None:
            done = lambda p=proc.pid, k=cycles_before_kill: _cycles_done(out, p) >= k  # noqa: E731
            reached = _wait_for(done, 120)
            assert reached and proc.poll() is None, cycles_before_kill
        proc.kill()
        proc.wait()
        status = read_status(out)
        moment = cycles_before_kill
        if cycles_before_kill is None:
            # Killed while starting, before it took the directory: what is there is still
            # an earlier run's, and says so (its own pid, its own state).
            assert status["pid"] != proc.pid
            assert status["state"] in ("complete", "killed"), moment
            observed["before the directory"] += 1
            continue
        assert status["pid"] == proc.pid, moment
        assert not (out / "summary.json").exists(), moment  # the earlier run's is gone
        assert status["state"] == "killed", moment
        cycles = _cycles(out)
        assert len(cycles) >= cycles_before_kill
        assert [c["cycle"] for c in cycles] == list(range(1, len(cycles) + 1))
        # The streamed series: every cycle written is there in whole rows, sample by sample.
        time_s, axes = read_series(out)
        assert time_s.size >= N * len(cycles)
        np.testing.assert_allclose(time_s, np.arange(time_s.size) * 0.01, rtol=0, atol=1e-9)
        assert all(axes[a].error.size == time_s.size for a in axes)
        observed["cycles"] += 1
        if cycles_before_kill > RECORDING_CYCLES:
            recorded = _recorded_rows(tmp_path / "run.rrd.partial")
            # The recording takes RECORDING_CYCLES cycles at a time: it may lack the last ones.
            assert recorded % N == 0, moment
            assert recorded >= N * (len(cycles) - RECORDING_CYCLES), moment
            assert recorded >= N * RECORDING_CYCLES, moment
            observed["recording"] += 1
        assert not rrd.exists()  # never an unfinished recording at the final path
    assert observed == {"before the directory": 1, "cycles": 4, "recording": 2}


@pytest.mark.slow
def test_a_second_run_on_a_live_runs_directory_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    RRD = str(tmp_path / "a.rrd")
    first = subprocess.Popen(
        [*RUN, "--cycles", "300", "--out", str(out), "--rrd", str(tmp_path / "a.rrd")],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        assert _wait_for(lambda: (tmp_path / "a.rrd.partial").exists())  # recording, past set-up
        assert main(["run", "pick-and-place", "--cycles", "1", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert f"held by a live run: pid {first.pid}" in err
        # Another directory but the same recording: refused too, the live one untouched.
        code = main(
            ["run", "pick-and-place", "--cycles", "1", "--out", str(tmp_path / "b"), "--rrd", RRD]
        )
        assert code == 2
        assert "being written by another live run" in capsys.readouterr().err
        assert read_status(tmp_path / "b")["state"] == "stopped"
    finally:
        first.kill()
        first.wait()
    # The killed run's lock does not stay stuck: the directory is free again.
    assert read_status(out)["state"] == "killed"
    assert main(["run", "pick-and-place", "--cycles", "1", "--out", str(out)]) == 0
    assert read_status(out)["state"] == "complete"


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_during_the_set_up_exits_cleanly_with_a_summary(tmp_path, sig, code):
    out = tmp_path / "out"
    # 100 cycles (200 s of the rig, several seconds here): the signal cannot come after the
    # last cycle, whose five cycles once ended within the polling of the status below.
    proc = subprocess.Popen(
        [*RUN, "--cycles", "100", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # As soon as the run holds its directory, it is designing its controllers.
    assert _wait_for(lambda: (read_status(out) or {}).get("state") == "running", timeout=30)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    if proc.returncode == 0:
        pytest.skip("the set-up finished before the signal arrived")
    assert proc.returncode == code, err
    assert "Traceback" not in err and f"interrupted by {sig.name}" in err
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["complete"] and f"interrupted by {sig.name}" in summary["stopped"]
    assert read_status(out)["state"] == "stopped"


def test_outputs_that_are_inputs_or_each_other_are_refused(tmp_path, capsys):
    scenario = tmp_path / "mine.toml"
    scenario.write_text("[scenario]\ncycles = 1\n")
    cases = [
        (["--out", str(tmp_path), "--rrd", str(tmp_path / "summary.json")], "run's own summary"),
        (["--out", str(tmp_path / "o"), "--rrd", str(scenario)], "is an input of the run"),
        (["--out", str(tmp_path / "o"), "--rrd", str(tmp_path / "o")], "is the output directory"),
        (["--out", str(scenario)], "exists and is not a directory"),
        (["--out", str(tmp_path / "o"), "--rrd", "/dev/null"], "is not a regular file"),
        (["--out", str(tmp_path / "o"), "--rrd", ""], "must not be empty"),
    ]
    for options, needle in cases:
        with pytest.raises(SystemExit) if needle == "must not be empty" else _nothing():
            assert main(["run", str(scenario), *options]) == 2, options
        assert needle in capsys.readouterr().err, options
    assert scenario.read_text() == "[scenario]\ncycles = 1\n"


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_a_diverging_transfer_function_run_writes_its_summary_with_nulls(tmp_path, capsys):
    # An unstable plant the saturated drive cannot hold: the output grows without bound.
    path = tmp_path / "diverge.toml"
    path.write_text(
        "[scenario]\nplant = 'transfer-function'\nsteps = 20000\n"
        "[plant]\na = [-1.5]\nb = [1.0]\ndt = 1.0\n"
        "[controller]\nkind = 'nmss'\nlower = -0.1\nupper = 0.1\n"
        "[reference]\nkind = 'constant'\nvalue = 100.0\n"
    )
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and "stopped at sample" in err
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["complete"] and "stopped at sample" in summary["stopped"]
    assert summary["axes"]["plant"]["rms_error"] is None  # overflowed: null, not inf
    assert read_status(out)["state"] == "stopped"


def test_killed_status_is_told_from_a_live_one(tmp_path):
    (tmp_path / "status.json").write_text(json.dumps({"state": "running", "pid": os.getpid()}))
    assert read_status(tmp_path)["state"] == "killed"  # nobody holds the lock


def _signal_during(monkeypatch, owner, name: str, sig: int, *, when=lambda *a, **k: True):
    """Make ``owner.name`` send ``sig`` to this process (once, when ``when(*args)``) before
    doing its work: a deterministic signal at that moment of the command."""
    original = getattr(owner, name)
    sent = []

    def wrapped(*args, **kwargs):
        if not sent and when(*args, **kwargs):
            sent.append(sig)
            os.kill(os.getpid(), sig)
        return original(*args, **kwargs)

    monkeypatch.setattr(owner, name, wrapped)
    return sent


@pytest.mark.parametrize(
    ("where", "sig", "code"),
    [
        ("series closed", signal.SIGTERM, 143),
        ("recording closed", signal.SIGINT, 130),
        ("summary written", signal.SIGTERM, 143),
    ],
)
def test_a_signal_after_the_last_cycle_keeps_the_whole_run(
    tmp_path, capsys, monkeypatch, where, sig, code
):
    from gantry_sim.output import recording, rundir, stream

    owner, name = {
        "series closed": (stream.SeriesWriter, "close"),
        "recording closed": (recording.RecordingWriter, "close"),
        "summary written": (rundir.RunDirectory, "finish"),
    }[where]
    sent = _signal_during(monkeypatch, owner, name, sig)
    out, rrd = tmp_path / "out", tmp_path / "run.rrd"
    argv = ["run", "pick-and-place", "--cycles", "1", "--out", str(out), "--rrd", str(rrd)]
    assert main(argv) == code
    assert sent
    err = capsys.readouterr().err
    assert "Traceback" not in err and f"{sig.name} received after the run's last cycle" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is True and summary["stopped"] is None
    assert summary["sim_time_s"] == pytest.approx(2.0)
    assert all(summary["axes"][a]["rms_error"] is not None for a in "xyz")
    assert read_status(out)["state"] == "complete"
    assert rrd.exists() and _recorded_rows(rrd) == N
    assert not (tmp_path / "run.rrd.partial").exists()
    assert not (tmp_path / "run.rrd.lock").exists()
    assert summary["recording"]["verified"] is True


def test_a_full_disk_at_the_summary_never_leaves_the_status_running(tmp_path, capsys, monkeypatch):
    import errno
    from pathlib import Path

    from gantry_sim.output import rundir

    original = rundir.atomic_write_json

    def full(path, data):
        name = Path(path).name
        if name == "summary.json" or (name == "status.json" and data["state"] != "running"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return original(path, data)

    monkeypatch.setattr(rundir, "atomic_write_json", full)
    out = tmp_path / "out"
    assert main(["run", "pick-and-place", "--cycles", "1", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "cannot write the summary" in err and "Traceback" not in err
    assert (read_status(out) or {}).get("state") not in ("running", "killed")


def test_a_diverged_servo_run_writes_its_summary_with_nulls(tmp_path, capsys):
    # Z's force ripple of 1e300 N diverges the physics in the first period: exit 1, and the
    # summary is written (the drives' figures that are not finite as null), as on the
    # ideal-damper drives.
    import json

    from gantry_sim.cli import main

    spec = tmp_path / "div.toml"
    spec.write_text(
        '[scenario]\ndescription = "diverges"\ncycles = 2\n[axes.z.rig]\nripple_n = 1e300\n'
    )
    out = tmp_path / "out"
    assert main(["run", str(spec), "--out", str(out)]) == 1
    assert "physics diverged" in capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stopped"].startswith("physics diverged") and not summary["complete"]
    z = summary["drives"]["z"]
    assert z["rms_force_n"] is None and z["continuous_use"] is None
    assert z["peak_rating_n"] == 1255.4  # what is finite stays
    assert json.loads((out / "status.json").read_text())["state"] == "stopped"
