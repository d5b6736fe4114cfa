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
    "CASE_STUDY_2_DESIGNS",
    "CASE_STUDY_2_LIMITS",
    "CASE_STUDY_2_NOISE_STD",
    "CASE_STUDY_2_PLANT",
    "case_study_1_plant",
    "case_study_2",
    "case_study_2_designs",
    "case_study_2_disturbance",
    "noise_to_command",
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
# The designs compared: the paper's two (sec. 5.1, 5.2) and the minimal realization with a
# deadbeat observer (all poles of the observer error system at zero, sec. 5.5).
CASE_STUDY_2_DESIGNS = ("nmss", "minimal", "minimal_deadbeat")
# The disturbance estimate has detected the jump of 2 at k = 300 once it moved by half of it.
DETECTED_SHIFT = 1.0
# The noise-to-command impulse response: its length (samples) and its impulse, small enough
# that no command saturates (the response is that of the linear loop).
IMPULSE_SAMPLES = 3000
IMPULSE = 1e-3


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


def case_study_2_designs() -> dict:
    """The builders of :data:`CASE_STUDY_2_DESIGNS` for the plant of sec. 5 with the DC
    internal model: the NMSS and minimal designs of the paper (LQR observers, default
    weights) and the minimal realization with every observer pole at zero (placed with
    python-control's ``acker``: the poles come out within about 3e-4 of zero, the fourth
    root of the double precision of a fourfold pole)."""
    plant, model = CASE_STUDY_2_PLANT, InternalModel(dc=True)
    order = plant.canonical_matrices()[0].shape[0] + model.order  # of the observer (A_F, C_F)
    lim = CASE_STUDY_2_LIMITS
    return {
        "nmss": lambda: nmss_controller(plant, model, limits=lim),
        "minimal": lambda: minimal_controller(plant, model, limits=lim),
        "minimal_deadbeat": lambda: minimal_controller(
            plant, model, limits=lim, observer_poles=[0.0] * order
        ),
    }


def noise_to_command(controller, *, seed: int = 0) -> dict:
    """How ``controller`` on the plant of sec. 5 passes output noise to its command, with
    the reference 0 and no disturbance:

    - ``noise_amplification``: RMS of the command u(k) over samples 0..599 of a run from
      rest under white noise of standard deviation 0.01 (``seed``), over 0.01;
    - ``noise_amplification_h2``: the same ratio for an infinitely long run, the H2 norm of
      the loop from the measurement noise to the command (the root sum of squares of its
      impulse response over :data:`IMPULSE_SAMPLES` samples);
    - ``detection_delay_samples``: samples from a change of the measurement to the first
      change of the command (the first non-zero sample of that impulse response);
    - ``noise_alone_saturated_samples``: samples of the noise run whose command saturated (0:
      the figures are those of the linear loop).
    """
    plant, std = CASE_STUDY_2_PLANT, CASE_STUDY_2_NOISE_STD
    controller.reset()
    run = simulate_loop(plant, controller, steps=CASE_STUDY_2_STEPS, noise_std=std, seed=seed)
    # The controllers act on e = y + v - r alone: a reference -v is the noise v.
    controller.reset()
    impulse = np.zeros(IMPULSE_SAMPLES)
    impulse[0] = -IMPULSE
    response = simulate_loop(plant, controller, steps=IMPULSE_SAMPLES, reference=impulse)
    h = response.command / IMPULSE
    moved = np.flatnonzero(np.abs(h) > 1e-12)
    return {
        "noise_amplification": float(np.sqrt(np.mean(run.command**2)) / std),
        "noise_amplification_h2": float(np.sqrt(np.sum(h**2))),
        "detection_delay_samples": int(moved[0]) if moved.size else None,
        "noise_alone_saturated_samples": int(np.sum(run.saturated))
        + int(np.sum(response.saturated)),
    }


def case_study_2(*, seed: int = 0) -> tuple[dict, dict]:
    """Run the designs of sec. 5 (:data:`CASE_STUDY_2_DESIGNS`), noise-free and with output
    noise 0.01, and measure them.

    Returns ``(metrics, series)``: ``series[(scenario, design)]`` is the run's
    :class:`controllers.LoopResult`, and ``metrics[scenario][design]`` (scenario
    ``noise_free`` or ``noisy``, design ``nmss``, ``minimal`` or ``minimal_deadbeat``) holds
    the design gains, the peak abs(e) of the true error y - r over samples 300..320 and
    where it occurs, and the first sample at which the disturbance estimate has moved by
    half of the disturbance's jump of 2 at k = 300 (``disturbance_detected_sample``);
    ``metrics["noise_alone"][design]`` the figures of :func:`noise_to_command`
    (``noise_amplification`` also under ``noisy``); ``units`` the unit of each quantity.
    """
    builders = case_study_2_designs()
    lo, hi = CASE_STUDY_2_PEAK_WINDOW
    metrics: dict = {
        "scenario": {
            "reference": 1.0,
            "disturbance": "0 for k < 150, then square wave amplitude 1, half-period 150",
            "limits": [CASE_STUDY_2_LIMITS.lower, CASE_STUDY_2_LIMITS.upper],
            "steps": CASE_STUDY_2_STEPS,
            "noise_std": CASE_STUDY_2_NOISE_STD,
            "seed": seed,
        },
        "units": {
            "reference": "plant units (output)",
            "disturbance": "plant units (input)",
            "limits": "plant units (input)",
            "noise_std": "plant units (output)",
            "peak_abs_error": "plant units (output)",
            "peak_sample": "sample",
            "disturbance_detected_sample": "sample",
            "max_abs_applied_after_jump": "plant units (input)",
            "saturated_samples_after_jump": "samples",
            "spectral_radius": "1",
            "state_feedback_poles": "1 (z-plane)",
            "observer_poles": "1 (z-plane)",
            "noise_amplification": "plant input units per plant output unit (RMS over RMS)",
            "noise_amplification_h2": "plant input units per plant output unit (RMS over RMS)",
            "detection_delay_samples": "samples",
            "noise_alone_saturated_samples": "samples",
        },
    }
    series: dict = {}
    for scenario, noise in (("noise_free", 0.0), ("noisy", CASE_STUDY_2_NOISE_STD)):
        metrics[scenario] = {}
        for name, build in builders.items():
            controller = build()
            result = simulate_loop(
                CASE_STUDY_2_PLANT,
                controller,
                steps=CASE_STUDY_2_STEPS,
                reference=1.0,
                disturbance=case_study_2_disturbance,
                noise_std=noise,
                seed=seed,
            )
            window = np.abs(result.error[lo : hi + 1])
            peak = int(np.argmax(window))
            # The disturbance jumps by 2 at k = 300: where the estimate has moved half of it.
            est = result.disturbance_estimate
            moved = np.flatnonzero(np.abs(est[lo : hi + 1] - est[lo - 1]) > DETECTED_SHIFT)
            design = controller.design
            metrics[scenario][name] = {
                "state_feedback_gain": design.state_feedback_gain.ravel().tolist(),
                "observer_gain": design.observer_gain.ravel().tolist(),
                "state_feedback_poles": pole_pairs(design.state_feedback_poles),
                "observer_poles": pole_pairs(design.observer_poles),
                "spectral_radius": controller.analysis.spectral_radius,
                "peak_abs_error": float(window[peak]),
                "peak_sample": lo + peak,
                "disturbance_detected_sample": lo + int(moved[0]) if moved.size else None,
                "max_abs_applied_after_jump": float(np.max(np.abs(result.applied[lo : hi + 1]))),
                "saturated_samples_after_jump": int(np.sum(result.saturated[lo : hi + 1])),
            }
            series[(scenario, name)] = result
    metrics["noise_alone"] = {
        "definition": (
            "reference 0, no disturbance, output noise std 0.01 (the noisy scenario's seed): "
            "noise_amplification = RMS of the command u(k) over samples 0..599 / 0.01; "
            "noise_amplification_h2 = the same for an infinite run (H2 norm noise -> command); "
            "detection_delay_samples = samples from a change of the measurement to the first "
            "change of the command"
        ),
        "samples": [0, CASE_STUDY_2_STEPS - 1],
    }
    for name, build in builders.items():
        figures = noise_to_command(build(), seed=seed)
        metrics["noise_alone"][name] = figures
        metrics["noisy"][name]["noise_amplification"] = figures["noise_amplification"]
    return metrics, series
