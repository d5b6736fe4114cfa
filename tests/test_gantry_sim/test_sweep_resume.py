"""A sweep resumed after its parent was killed outright (SIGKILL: no handler runs, no row is
flushed on the way out), and a resume refused when the scenario file changed in between."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from gantry_sim.cli import main
from gantry_sim.sweep.results import read_results

SWEEP = (sys.executable, "-m", "gantry_sim", "sweep")
SPEC = """
[sweep]
scenario = "{scenario}"
cycles = {cycles}
seed = 7
[grid]
"axes.x.controller" = ["nmss", "pid"]
[monte_carlo]
samples = {samples}
[monte_carlo.parameters]
"x.drive_gain" = {{ distribution = "uniform", low = 0.8, high = 1.2, relative = true }}
"noise.std" = {{ distribution = "choice", values = [5e-6, 10e-6] }}
"""


def _spec(tmp_path: Path, *, scenario="pick-and-place", cycles=2, samples=5) -> Path:
    path = tmp_path / "sweep.toml"
    path.write_text(textwrap.dedent(SPEC.format(scenario=scenario, cycles=cycles, samples=samples)))
    return path


def _sweep(capsys, spec: Path, out: Path, *args: str) -> tuple[int, str, str]:
    code = main(["sweep", str(spec), "--out", str(out), "--no-plots", *args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _without_wall_times(out: Path) -> list[list[str]]:
    with open(out / "results.csv", newline="") as f:
        lines = list(csv.reader(f))
    wall = lines[0].index("wall_time_s")
    return [line[:wall] + line[wall + 1 :] for line in lines]


def _rows_so_far(out: Path) -> int:
    try:
        return len(read_results(out / "results.csv")[1])
    except (OSError, ValueError):
        return 0


def _descendants(pid: int) -> set[int]:
    """The live processes below ``pid`` (Linux /proc)."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if fields[0] != "Z":
                parents[int(entry.name)] = int(fields[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, pp in parents.items() if pp in frontier} - found
        found |= frontier
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_sweep_whose_parent_was_sigkilled_resumes_to_the_uninterrupted_results(tmp_path, capsys):
    path = _spec(tmp_path)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [*SWEEP, str(path), "--out", str(out), "--workers", "2", "--no-plots"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and _rows_so_far(out) < 3:
        time.sleep(0.05)
    workers = _descendants(proc.pid)
    proc.kill()  # SIGKILL: mid-sweep, with cases in flight on both workers
    proc.wait()
    kept = _rows_so_far(out)
    assert 3 <= kept < 10
    try:
        code, stdout, err = _sweep(capsys, path, out, "--resume", "--workers", "2")
        assert code == 0, err
        assert "10 cases: ok 10" in stdout and f"({10 - kept} run now" in stdout
        whole = tmp_path / "whole"
        assert _sweep(capsys, path, whole, "--workers", "2")[0] == 0
        assert _without_wall_times(out) == _without_wall_times(whole)
    finally:
        for pid in workers:  # whatever the killed sweep left running
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.xfail(
    strict=True,
    reason="the process pool's forkserver and workers outlive a parent killed by SIGKILL "
    "(they wait on the pool's queues for ever, reparented to init)",
)
def test_a_sweep_killed_outright_leaves_no_worker_behind(tmp_path):
    path = _spec(tmp_path, samples=3)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [*SWEEP, str(path), "--out", str(out), "--workers", "2", "--no-plots"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and _rows_so_far(out) < 1:
        time.sleep(0.05)
    workers = _descendants(proc.pid)
    assert workers  # the pool's processes, seen before the kill
    proc.kill()
    proc.wait()
    try:
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and any(_alive(p) for p in workers):
            time.sleep(0.2)
        assert not any(_alive(p) for p in workers)
    finally:
        for pid in workers:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


def test_resume_after_the_scenario_file_changed_is_refused_naming_the_difference(tmp_path, capsys):
    scenario = tmp_path / "line.toml"
    scenario.write_text('[scenario]\ndescription = "a line"\ncycles = 1\n[noise]\nstd = 1e-5\n')
    path = _spec(tmp_path, scenario=str(scenario), cycles=1, samples=1)
    out = tmp_path / "out"
    code, _, err = _sweep(capsys, path, out, "--workers", "1")
    assert code == 0, err
    before = _without_wall_times(out)
    scenario.write_text('[scenario]\ndescription = "a line"\ncycles = 1\n[noise]\nstd = 2e-5\n')
    code, _, err = _sweep(capsys, path, out, "--resume")
    assert code == 2
    assert "differ at scenario.noise.std" in err, err
    assert _without_wall_times(out) == before  # the directory as it was
