"""The reproductions ``gantry-sim reproduce`` writes: each case study's metrics.json, the
equivalents of the paper's figures (with the figures extra) and rerun recordings."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..output import figures
from ..output.summary import write_json
from ..rig.task import CONTROL_DT
from .case_studies import CASE_STUDY_2_DESIGNS, CASE_STUDY_2_LIMITS, case_study_2
from .studies import (
    N,
    anti_windup_study,
    case_study_1,
    harmonics_study,
    rig_trajectories,
)

__all__ = ["CASE_STUDY_1_UNITS", "reproduce_case_study_1", "reproduce_case_study_2"]

# Case study 1's metrics carry one unit per quantity: every tracking error in mm (the paper's
# reading; the m reading's errors converted), the anti-windup study in case study 2's plant
# units.
CASE_STUDY_1_UNITS = {
    "spectral_radius": "1",
    "steady_rms_error_noise_free": "mm",
    "steady_rms_error_noisy": "mm",
    "steady_rms_error": "mm",
    "rms_error_by_cycle": "mm",
    "noise_std": "mm",
    "noise_amplification": "V per mm (RMS command over the noise's standard deviation)",
    "harmonics": "1 (harmonics of the 2 s cycle, DC besides)",
    "cycles": "cycles",
    "parts_picked": "parts",
    "parts_missed": "parts",
    "anti_windup_study": {
        "error_at_release": "plant units (output, case study 2)",
        "overshoot_after_release": "plant units (output, case study 2)",
        "settling_samples_to_1pct": "samples",
        "max_abs_disturbance_estimate": "plant units (input, case study 2)",
    },
}
FIGURES_NOTE = "figures skipped: install the figures extra (pip install -e '.[figures]')"


def reproduce_case_study_2(out: Path, *, seed: int = 0) -> tuple[dict, Path]:
    """Case study 2 (paper sec. 5): metrics (the paper's two designs and the minimal one with
    a deadbeat observer, sec. 5.5), Figs. 3 and 4 (the paper's two), a recording of each."""
    from ..output.recording import write_loop_recording

    metrics, series = case_study_2(seed=seed)
    written = []
    if figures.available():
        noisy = {d: series[("noisy", d)] for d in ("nmss", "minimal")}
        out.mkdir(parents=True, exist_ok=True)
        written += [
            figures.figure_3(noisy, out / "figure_3.png"),
            figures.figure_4(noisy, out / "figure_4.png"),
        ]
    metrics["figures"] = [p.name for p in written] or FIGURES_NOTE
    path = write_json(metrics, out / "metrics.json")
    limits = (CASE_STUDY_2_LIMITS.lower, CASE_STUDY_2_LIMITS.upper)
    for d in CASE_STUDY_2_DESIGNS:
        write_loop_recording(
            series[("noisy", d)],
            out / f"case-study-2-{d.replace('_', '-')}.rrd",
            axis="plant",
            dt=1.0,
            limits=limits,
        )
    return metrics, path


def reproduce_case_study_1(out: Path, *, seed: int = 0) -> tuple[dict, Path]:
    """Case study 1 (paper sec. 4) in both readings and realizations, the harmonics and
    anti-windup studies, and the MuJoCo X axis on the rig's trajectory; Fig. 2, a recording."""
    from ..design.kinds import default_controllers
    from ..output.recording import write_loop_recording
    from ..rig.run import run_gantry

    metrics, series = case_study_1(seed=seed)
    metrics["harmonics_study"] = harmonics_study(seed=seed)
    metrics["anti_windup_study"] = anti_windup_study()
    cycles = 20
    run = run_gantry(default_controllers(), cycles=cycles, seed=seed, references=rig_trajectories())
    rms = run.axes["x"].rms_by_cycle(N)
    metrics["mujoco_x_rig_trajectory"] = {
        "cycles": cycles,
        "controllers": "nmss from the identified models",
        "rms_error_by_cycle": (rms * 1e3).tolist(),  # mm, as the other errors
        "steady_rms_error": float(np.sqrt(np.mean(run.axes["x"].error[-5 * N :] ** 2)) * 1e3),
        "parts_picked": run.counts.picked,
        "parts_missed": run.counts.missed,
    }
    written = []
    if figures.available():
        out.mkdir(parents=True, exist_ok=True)
        written.append(
            figures.figure_2(series[("mm", "exact", "noisy")], CONTROL_DT, out / "figure_2.png")
        )
    metrics["figures"] = [p.name for p in written] or FIGURES_NOTE
    metrics["units"] = CASE_STUDY_1_UNITS
    path = write_json(metrics, out / "metrics.json")
    write_loop_recording(
        series[("mm", "exact", "noisy")],
        out / "case-study-1.rrd",
        axis="x",
        dt=CONTROL_DT,
        limits=(-np.inf, np.inf),
        samples_per_cycle=N,
    )
    return metrics, path
