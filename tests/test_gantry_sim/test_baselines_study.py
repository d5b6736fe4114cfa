"""The baselines study (gantry_sim.paper.baselines_study), kept short: its metrics against
their definitions computed a second way, the kinds with feedforward on the rig, and the
command line's bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gantry_sim.cli import main
from gantry_sim.design.kinds import build_controller
from gantry_sim.paper.baselines_study import (
    baselines_study,
    cycles_to_settle,
    peak_window_rms,
    table,
)
from gantry_sim.rig.mjcf import AXES
from gantry_sim.rig.run import run_gantry


def test_cycles_to_settle_is_the_first_cycle_from_which_all_stay_within_twice_the_last():
    assert cycles_to_settle([100.0, 50.0, 3.0, 2.5, 2.0]) == 3
    assert cycles_to_settle([1.0, 1.0, 1.0]) == 1
    # a cycle back above 2x the last after settling once counts
    assert cycles_to_settle([100.0, 3.0, 9.0, 2.0]) == 4


def test_peak_window_rms_is_the_largest_sliding_window_rms():
    rng = np.random.default_rng(0)
    t = np.arange(1000) * 0.01
    e = rng.standard_normal(1000) * np.where((t > 5) & (t < 6), 10.0, 1.0)
    n = 200
    start = int(np.argmax(t >= 3.0))
    brute = max(np.sqrt(np.mean(e[i : i + n] ** 2)) for i in range(start, e.size - n + 1))
    assert peak_window_rms(e, t, 3.0, 2.0) == pytest.approx(brute, rel=1e-10)


def test_pid_ff_places_the_parts_with_x_under_50_um():
    """Done when: pid-ff on every axis on the rig; X's last-cycle RMS under 50 um, every
    part that arrived placed (but the last, in flight when the run ends)."""
    controllers = {a: build_controller("pid-ff", a) for a in AXES}
    run = run_gantry(controllers, cycles=3, seed=0)
    rms = run.axes["x"].rms_by_cycle(200)
    assert rms[-1] < 50e-6
    assert run.counts.missed == 0 and run.counts.placed >= run.counts.arrived - 1


def test_the_study_measures_what_its_runs_did():
    baselines = (("pid-ff (zpetc)", "pid-ff", {}), ("nmss", "nmss", {}))
    m = baselines_study(cycles=2, baselines=baselines, step_at_s=2.0, step_tail_s=2.0)
    assert len(m["rows"]) == 4 and len(m["belt_step"]) == 2
    off, on = m["rows"][0], m["rows"][2]
    assert off["noise_std_m"] == 0.0 and on["noise_std_m"] == 10e-6
    # a second computation of one row: the same run again
    run = run_gantry({a: build_controller("pid-ff", a) for a in AXES}, cycles=2, noise_std=0.0)
    for a in AXES:
        e = run.axes[a].error.reshape(2, 200)
        assert off[f"first_cycle_rms_{a}"] == pytest.approx(np.sqrt(np.mean(e[0] ** 2)))
        assert off[f"last_cycle_rms_{a}"] == pytest.approx(np.sqrt(np.mean(e[1] ** 2)))
        assert off[f"peak_command_{a}"] == pytest.approx(np.max(np.abs(run.axes[a].applied)))
    assert off["parts_placed"] == run.counts.placed
    # feedforward: a first cycle hundreds of times better than the NMSS's without
    nmss = m["rows"][1]
    assert off["first_cycle_rms_x"] < nmss["first_cycle_rms_x"] / 100
    assert off["feedforward"] == "zpetc" and nmss["feedforward"] == "none"
    text = table(m)
    assert "| pid-ff (zpetc) | off |" in text and "peak 2 s window after" in text


def test_nmss_with_zpetc_has_a_tenth_of_the_first_cycle_error():
    """Done when: NMSS with feedforward = "zpetc", its first-cycle X RMS under a tenth of the
    NMSS's without."""
    first = {}
    for ff in ("none", "zpetc"):
        c = {a: build_controller("nmss", a, feedforward=ff) for a in AXES}
        first[ff] = run_gantry(c, cycles=1, seed=0).axes["x"].rms_by_cycle(200)[0]
    assert first["zpetc"] < first["none"] / 10


def test_study_cycles_out_of_range_exit_2(tmp_path, capsys):
    assert main(["study", "baselines", "--out", str(tmp_path / "s"), "--cycles", "1001"]) == 2
    err = capsys.readouterr().err
    assert "--cycles must be at most 1000" in err and "got 1001" in err


def test_bad_feedforward_on_the_command_line_exits_2(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "pick-and-place", "--controller", "x=nmss+fast", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "'x=nmss+fast'" in err and "one of none, velocity, zpetc" in err
    assert not (out / "summary.json").exists()


def test_a_feedforward_on_the_command_line_reaches_the_controller(tmp_path):
    out = tmp_path / "run"
    args = ["run", "pick-and-place", "--cycles", "1", "--out", str(out)]
    assert main([*args, "--controller", "x=pid+zpetc"]) == 0
    rms = json.loads((out / "summary.json").read_text())["axes"]["x"]["rms_error_by_cycle"]
    assert rms[0] < 50e-6  # the PID alone lags by about 1.6 mm RMS


@pytest.mark.parametrize(
    ("kind", "options"),
    [
        ("pid-ff", {}),
        ("plugin-rc", {}),
        ("plugin-rc", {"feedforward": "velocity"}),
        ("nmss", {"feedforward": "zpetc"}),
    ],
)
def test_snapshot_and_restore_replay_the_same_commands(kind, options):
    import math

    c = build_controller(kind, "x", **options)

    def steps(ks):
        out = []
        for k in ks:
            r0, r1 = 1e-3 * math.sin(k / 20), 1e-3 * math.sin((k + 1) / 20)
            if hasattr(c, "set_preview"):
                c.set_preview([r0, r1])
            out.append(c.step(1e-4 * math.cos(k / 7), r0))
        return out

    steps(range(300))
    snap = c.snapshot()
    first = steps(range(300, 400))
    c.restore(snap)
    assert steps(range(300, 400)) == first
