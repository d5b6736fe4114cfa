"""A soak run: 10^5 control periods (500 cycles, 17 min of the rig) stream to disk with flat
memory and end with a complete, consistent directory. ``GANTRY_SOAK_PERIODS=1000000`` runs
the long soak (5000 cycles, 2.8 h of the rig, about 5 minutes), outside the default suite;
``python scripts/bench_memory.py`` measures the peak RSS of 30 against 3000 cycles of the
default run (at most 5 MB apart)."""

import json
import os
import subprocess
import sys
import time

import pytest

from gantry_sim.output.rundir import read_status
from gantry_sim.output.stream import read_series

# On the ideal plant: the memory of a streamed run does not depend on the rig's effects, which
# cost about 100 us a period (1.7 minutes over the 10^6 periods).
RUN = (sys.executable, "-m", "gantry_sim", "run", "pick-and-place-ideal")
PERIODS = int(os.environ.get("GANTRY_SOAK_PERIODS", "100000"))
CYCLES = PERIODS // 200
# MB: what the RSS may grow by from 5-15 % of the run to after 85 % of it (the long soak: 10 MB
# over its 10^6 periods, 10 bytes a period; the default one the same bytes a period, and at
# least 4 MB for the RSS's own jitter)
GROWTH_MB = max(4.0, 10.0 * PERIODS / 1_000_000)


def _rss_mb(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _cycles_done(out) -> int:
    try:
        return (out / "cycles.jsonl").read_bytes().count(b"\n")
    except OSError:
        return 0


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_long_run_streams_with_flat_memory(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [*RUN, "--cycles", str(CYCLES), "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    samples = []  # (cycles done, RSS MB) while the run streams
    while proc.poll() is None:
        done, rss = _cycles_done(out), _rss_mb(proc.pid)
        if rss is not None and 0 < done < CYCLES:
            samples.append((done, rss))
        time.sleep(0.5)
    _, err = proc.communicate()
    assert proc.returncode == 0, err
    early = [rss for done, rss in samples if CYCLES * 0.05 <= done <= CYCLES * 0.15]
    late = [rss for done, rss in samples if done >= CYCLES * 0.85]
    assert early and late
    growth = max(late) - min(early)
    print(f"RSS {min(early):.1f} MB at 5-15 % of the run, at most {max(late):.1f} MB after 85 %")
    assert growth < GROWTH_MB, f"memory grew by {growth:.1f} MB over the run"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and summary["sim_time_s"] == pytest.approx(PERIODS * 0.01)
    assert summary["task"]["parts_placed"] >= CYCLES - 1 and summary["task"]["parts_missed"] == 0
    time_s, _ = read_series(out)
    assert time_s.size == PERIODS
    width = len(json.loads((out / "series.json").read_text())["columns"])
    assert (out / "series.f64").stat().st_size == PERIODS * width * 8  # whole rows, no more
    assert _cycles_done(out) == CYCLES
    assert read_status(out)["state"] == "complete"
