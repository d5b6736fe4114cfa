"""Reproductions and studies beyond the paper: case study 1 in both unit readings and both
realizations, on its model and on the MuJoCo X axis; the number of harmonics in the internal
model against tracking error and noise amplification; anti-windup after long saturation.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from controllers import (
    InternalModel,
    Limits,
    UnstableLoopError,
    Weights,
    nmss_controller,
    simulate_loop,
)

from ..rig.task import TaskSpec
from .case_studies import CASE_STUDY_2_PLANT, case_study_1_plant

__all__ = [
    "RIG_TRAJECTORIES",
    "anti_windup_study",
    "case_study_1",
    "harmonics_study",
    "rig_trajectories",
]

RIG_TRAJECTORIES = Path(__file__).with_name("data") / "rig_reference_trajectories_100Hz.csv"
N = TaskSpec().samples_per_cycle  # 200 samples per 2 s cycle at 100 Hz
PAPER_NOISE_MM = 0.01  # paper sec. 4.4: output noise standard deviation 0.01 (mm reading)


def rig_trajectories() -> dict[str, np.ndarray]:
    """One 2 s cycle of the rig's X, Y, Z reference trajectories (m), 200 samples.

    Source: the rig's trajectories (models/README.md), from a student project on the
    same rig; shipped as ``gantry_sim/data/rig_reference_trajectories_100Hz.csv``.
    """
    data = np.loadtxt(RIG_TRAJECTORIES, delimiter=",", skiprows=1)
    return {a: data[:N, j + 1] for j, a in enumerate("xyz")}


def _steady_rms(error: np.ndarray, cycles: int = 5) -> float:
    return float(np.sqrt(np.mean(error[-cycles * N :] ** 2)))


def case_study_1(*, seed: int = 0, cycles: int = 20) -> tuple[dict, dict]:
    """Paper sec. 4 on its discrete X model: both readings of b (mm and m) and both
    realizations; the rig's X trajectory, noise 0.01 mm (1e-5 m in the m reading). The
    steady RMS errors are in mm in both readings."""
    x_ref = rig_trajectories()["x"]
    model = InternalModel(period=N, harmonics=(1,), dc=True)
    metrics: dict = {"reference": "rig X trajectory, 2 s cycle", "cycles": cycles}
    series: dict = {}
    for units, scale in (("mm", 1e3), ("m", 1.0)):
        plant = case_study_1_plant(units)
        for variant in ("exact", "paper"):
            entry: dict = {}
            try:
                c = nmss_controller(plant, model, variant=variant)
            except UnstableLoopError as exc:
                entry = {"spectral_radius": exc.analysis.spectral_radius, "stable": False}
                metrics[f"{units}/{variant}"] = entry
                continue
            entry = {"spectral_radius": c.analysis.spectral_radius, "stable": True}
            for label, noise in (("noise_free", 0.0), ("noisy", PAPER_NOISE_MM * scale / 1e3)):
                c.reset()
                r = simulate_loop(
                    plant,
                    c,
                    steps=cycles * N,
                    reference=np.tile(x_ref * scale, cycles),
                    noise_std=noise,
                    seed=seed,
                )
                # In mm whatever the reading: one unit per quantity in the metrics.
                entry[f"steady_rms_error_{label}"] = _steady_rms(r.error) * 1e3 / scale
                series[(units, variant, label)] = r
            metrics[f"{units}/{variant}"] = entry
    return metrics, series


def harmonics_study(*, counts=(1, 3, 5, 10, 20), seed: int = 0, cycles: int = 25) -> dict:
    """Steady-state RMS tracking error of the rig's X trajectory (mm) against the number of
    harmonics in the internal model (DC included, modal form, exact realization), with and
    without noise, and the noise amplification RMS(u) / noise std (zero reference)."""
    plant = case_study_1_plant("mm")
    x_ref = np.tile(rig_trajectories()["x"] * 1e3, cycles)
    rows = []
    for h in counts:
        model = InternalModel(
            period=N, harmonics=tuple(range(1, h + 1)), dc=True, realization="modal"
        )
        c = nmss_controller(plant, model, allow_unstable=True)
        row = {"harmonics": h, "spectral_radius": c.analysis.spectral_radius}
        if c.analysis.stable:
            for label, noise in (("noise_free", 0.0), ("noisy", PAPER_NOISE_MM)):
                c.reset()
                r = simulate_loop(
                    plant, c, steps=x_ref.size, reference=x_ref, noise_std=noise, seed=seed
                )
                row[f"steady_rms_error_{label}"] = _steady_rms(r.error)  # mm
            c.reset()
            quiet = simulate_loop(plant, c, steps=10 * N, noise_std=PAPER_NOISE_MM, seed=seed)
            row["noise_amplification"] = float(
                np.sqrt(np.mean(quiet.command[2 * N :] ** 2)) / PAPER_NOISE_MM
            )
        rows.append(row)
    return {"plant": "case study 1, b in mm", "noise_std": PAPER_NOISE_MM, "rows": rows}


def anti_windup_study() -> dict:
    """Case study 2 plant, |u| <= 1, a disturbance of -1.5 for 500 samples: the actuator is
    pinned; recovery after release with the anti-windup (internal model driven by u_act) and
    without (driven by the unsaturated command)."""
    lim = Limits(-1.0, 1.0)
    steps, release = 1500, 550
    mu = np.where((np.arange(steps) >= 50) & (np.arange(steps) < release), -1.5, 0.0)
    out = {}
    for aw in (True, False):
        c = nmss_controller(
            CASE_STUDY_2_PLANT,
            InternalModel(dc=True),
            limits=lim,
            anti_windup=aw,
            weights=Weights(),
        )
        r = simulate_loop(CASE_STUDY_2_PLANT, c, steps=steps, reference=1.0, disturbance=mu)
        after = r.error[release:]
        bad = np.flatnonzero(np.abs(after) >= 0.01)
        out["with_anti_windup" if aw else "without_anti_windup"] = {
            "error_at_release": float(r.error[release]),
            "overshoot_after_release": float(np.max(after)),
            "settling_samples_to_1pct": int(bad[-1] + 1) if bad.size else 0,
            "max_abs_disturbance_estimate": float(np.max(np.abs(r.disturbance_estimate))),
        }
    return out
