"""Case study 1 in both readings, the harmonic-count study, anti-windup, `reproduce`."""

import json

import numpy as np
import pytest

from gantry_sim.cli import main
from gantry_sim.paper.studies import (
    anti_windup_study,
    case_study_1,
    harmonics_study,
    rig_trajectories,
)
from tests.figures import assert_drawn, recorded_paths


def test_rig_trajectories_are_the_rigs():
    # Reference README sec. 4: X peaks at 35.9 mm at 1.22 s; Y at 150 mm; Z strokes of 10 mm.
    r = rig_trajectories()
    assert r["x"].size == 200
    assert np.max(r["x"]) == pytest.approx(0.0359, abs=2e-4)
    assert np.argmax(r["x"]) == pytest.approx(122, abs=2)
    assert np.max(r["y"]) == pytest.approx(0.150) and np.max(r["z"]) == pytest.approx(0.010)


def test_case_study_1_readings_and_realizations():
    metrics, _ = case_study_1(cycles=10)
    assert not metrics["mm/paper"]["stable"]
    assert metrics["mm/paper"]["spectral_radius"] == pytest.approx(1.194, abs=1e-3)
    mm = metrics["mm/exact"]
    assert mm["spectral_radius"] == pytest.approx(0.7318, abs=1e-4)
    # With 0.01 mm noise the steady error sits a few times the noise level; without, far below.
    assert mm["steady_rms_error_noise_free"] < 0.01 < mm["steady_rms_error_noisy"] < 0.1
    for variant in ("exact", "paper"):
        assert metrics[f"m/{variant}"]["spectral_radius"] == pytest.approx(0.9992, abs=1e-4)
    # Both readings' errors in mm: no key names a unit of its own.
    m = metrics["m/exact"]
    assert set(m) == {
        "spectral_radius",
        "stable",
        *(f"steady_rms_error_{s}" for s in ("noise_free", "noisy")),
    }
    assert 0.001 < m["steady_rms_error_noisy"] < 1.0  # mm: noise 0.01 mm, a slow loop


def _leaf_keys(value):
    if isinstance(value, dict):
        for k, v in value.items():
            if isinstance(v, (dict, list)):
                yield from _leaf_keys(v)
            elif isinstance(v, (int, float)) and not isinstance(v, bool):
                yield k
            if isinstance(v, list) and v and all(isinstance(x, (int, float)) for x in v):
                yield k
    elif isinstance(value, list):
        for v in value:
            yield from _leaf_keys(v)


def _one_unit_per_quantity(cs1):
    """Every number of case study 1's metrics has its unit in ``units``, no key a suffix."""
    units = cs1["units"]
    flat = {k for k, v in units.items() if isinstance(v, str)} | set(units["anti_windup_study"])
    for key in set(_leaf_keys({k: v for k, v in cs1.items() if k != "units"})):
        assert key in flat, key
        assert not key.endswith(("_m", "_mm")), key


def test_case_study_1_metrics_have_one_unit_per_quantity():
    from gantry_sim.paper.reproduce import CASE_STUDY_1_UNITS

    metrics, _ = case_study_1(cycles=6)
    metrics["harmonics_study"] = harmonics_study(counts=(1,), cycles=6)
    metrics["anti_windup_study"] = anti_windup_study()
    metrics["units"] = CASE_STUDY_1_UNITS
    _one_unit_per_quantity(metrics)


def test_harmonics_pay_until_noise_takes_over():
    rows = harmonics_study(counts=(1, 5, 20), cycles=20)["rows"]
    free = [r["steady_rms_error_noise_free"] for r in rows]  # mm
    noisy = [r["steady_rms_error_noisy"] for r in rows]
    amp = [r["noise_amplification"] for r in rows]
    assert free[0] > free[1] > free[2]  # without noise, every harmonic added helps
    assert noisy[1] < noisy[0] and noisy[2] > noisy[1]  # with noise, 20 is worse than 5
    assert amp[0] < amp[1] < amp[2]


def test_anti_windup_study_recovers_where_the_naive_loop_winds_up():
    s = anti_windup_study()
    aw, naive = s["with_anti_windup"], s["without_anti_windup"]
    assert aw["settling_samples_to_1pct"] < 20 < naive["settling_samples_to_1pct"]
    assert naive["overshoot_after_release"] > 50 * aw["overshoot_after_release"]


@pytest.mark.slow
def test_reproduce_all_writes_metrics_figures_and_recordings(tmp_path):
    pytest.importorskip("matplotlib")
    assert main(["reproduce", "all", "--out", str(tmp_path)]) == 0
    cs1 = json.loads((tmp_path / "case-study-1" / "metrics.json").read_text())
    assert {
        "mm/exact",
        "mm/paper",
        "m/exact",
        "m/paper",
        "harmonics_study",
        "anti_windup_study",
        "mujoco_x_rig_trajectory",
    } <= set(cs1)
    assert cs1["mujoco_x_rig_trajectory"]["parts_picked"] == 20
    assert cs1["mujoco_x_rig_trajectory"]["steady_rms_error"] < 30e-3  # mm
    _one_unit_per_quantity(cs1)
    for name in (
        "case-study-1/figure_2.png",
        "case-study-2/figure_3.png",
        "case-study-2/figure_4.png",
        "case-study-1/case-study-1.rrd",
        "case-study-2/case-study-2-nmss.rrd",
    ):
        if name.endswith(".png"):
            assert_drawn(tmp_path / name)
        else:  # a recording rerun reads, of the loop's error and command
            paths = recorded_paths(tmp_path / name)
            axes = {p.split("/")[2] for p in paths if p.startswith("/axes/")}
            assert any({f"/axes/{a}/error", f"/axes/{a}/input/command"} <= paths for a in axes), (
                name,
                paths,
            )
    cs2 = json.loads((tmp_path / "case-study-2" / "metrics.json").read_text())
    assert cs2["noise_free"]["nmss"]["peak_sample"] == 301
