"""The paper's case studies as data, and the scenarios that reproduce them.

Sources: paper sec. 4.1 (case study 1, X axis of the gantry) and sec. 5 (case study 2); the
scenario of case study 2 is the one that reproduces the paper's sentences on Fig. 3 exactly
(peak 2.00 at sample 301 for the NMSS controller, 5.00 at 302 for the minimal one).

Each printed model is written once, in ``data/case-study-1.toml`` and ``data/case-study-2.toml``
(a ``[plant]`` table with a, b, dt); the constants below, model files and transfer-function
scenarios (``[plant] paper = "case-study-1"``) all read it from there.
"""

from __future__ import annotations

import numpy as np

from controllers import (
    DiscretePlant,
    InternalModel,
    Limits,
    minimal_controller,
    nmss_controller,
    simulate_loop,
)

from ..config.shared import printed_model
from ..output.summary import pole_pairs

__all__ = [
    "CASE_STUDY_1_A",
    "CASE_STUDY_1_B_MM",
    "CASE_STUDY_2_LIMITS",
    "CASE_STUDY_2_NOISE_STD",
    "CASE_STUDY_2_PLANT",
    "case_study_1_plant",
    "case_study_2",
    "case_study_2_disturbance",
]

# Paper sec. 4.1: 10 ms ZOH discretization of the X-axis model, position in mm (b in mm/V).
CASE_STUDY_1_A, CASE_STUDY_1_B_MM, CASE_STUDY_1_DT = printed_model("case-study-1")

# Paper sec. 5: G = (1 - 0.1 z^-1)(1 - 0.3 z^-1) / ((1 - 0.5 z^-1)^2 (1 - 0.9 z^-1)).
_a, _b, _dt = printed_model("case-study-2")
CASE_STUDY_2_PLANT = DiscretePlant(a=_a, b=_b, dt=_dt)
CASE_STUDY_2_LIMITS = Limits(-2.5, 2.5)  # paper sec. 5.3
CASE_STUDY_2_STEPS = 600
CASE_STUDY_2_NOISE_STD = 0.01  # paper sec. 5.3
CASE_STUDY_2_PEAK_WINDOW = (300, 320)  # samples after the jump of 2 at k = 300 (sec. 5.4)


def case_study_1_plant(units: str = "mm") -> DiscretePlant:
    """The X-axis model of sec. 4.1 with b read in mm per volt (as printed) or m per volt."""
    scale = {"mm": 1.0, "m": 1e-3}
    if units not in scale:
        raise ValueError(f"units {units!r} is unknown; known: mm, m")
    b = tuple(bi * scale[units] for bi in CASE_STUDY_1_B_MM)
    return DiscretePlant(a=CASE_STUDY_1_A, b=b, dt=CASE_STUDY_1_DT)


def case_study_2_disturbance(k: int) -> float:
    """0 before k = 150, then a square wave of amplitude 1 and half-period 150 (sec. 5.3)."""
    if k < 150:
        return 0.0
    return 1.0 if ((k - 150) // 150) % 2 == 0 else -1.0


def case_study_2(*, seed: int = 0) -> tuple[dict, dict]:
    """Run both designs of sec. 5, noise-free and with output noise 0.01, and measure them.

    Returns ``(metrics, series)``: ``series[(scenario, design)]`` is the run's
    :class:`controllers.LoopResult`, and ``metrics[scenario][design]`` (scenario
    ``noise_free`` or ``noisy``, design ``nmss`` or ``minimal``) holds the design gains and
    the peak abs(e) of the true error y - r over samples 300..320 and where it occurs.
    """
    plant, model = CASE_STUDY_2_PLANT, InternalModel(dc=True)
    builders = {
        "nmss": lambda: nmss_controller(plant, model, limits=CASE_STUDY_2_LIMITS),
        "minimal": lambda: minimal_controller(plant, model, limits=CASE_STUDY_2_LIMITS),
    }
    lo, hi = CASE_STUDY_2_PEAK_WINDOW
    metrics: dict = {
        "scenario": {
            "reference": 1.0,
            "disturbance": "0 for k < 150, then square wave amplitude 1, half-period 150",
            "limits": [CASE_STUDY_2_LIMITS.lower, CASE_STUDY_2_LIMITS.upper],
            "steps": CASE_STUDY_2_STEPS,
            "noise_std": CASE_STUDY_2_NOISE_STD,
            "seed": seed,
        }
    }
    series: dict = {}
    for scenario, noise in (("noise_free", 0.0), ("noisy", CASE_STUDY_2_NOISE_STD)):
        metrics[scenario] = {}
        for name, build in builders.items():
            controller = build()
            result = simulate_loop(
                plant,
                controller,
                steps=CASE_STUDY_2_STEPS,
                reference=1.0,
                disturbance=case_study_2_disturbance,
                noise_std=noise,
                seed=seed,
            )
            window = np.abs(result.error[lo : hi + 1])
            peak = int(np.argmax(window))
            design = controller.design
            metrics[scenario][name] = {
                "state_feedback_gain": design.state_feedback_gain.ravel().tolist(),
                "observer_gain": design.observer_gain.ravel().tolist(),
                "state_feedback_poles": pole_pairs(design.state_feedback_poles),
                "observer_poles": pole_pairs(design.observer_poles),
                "spectral_radius": controller.analysis.spectral_radius,
                "peak_abs_error": float(window[peak]),
                "peak_sample": lo + peak,
                "max_abs_applied_after_jump": float(np.max(np.abs(result.applied[lo : hi + 1]))),
                "saturated_samples_after_jump": int(np.sum(result.saturated[lo : hi + 1])),
            }
            series[(scenario, name)] = result
    return metrics, series
