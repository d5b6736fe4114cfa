"""The figures' convergence in the physics step: the default scenario run at each of
:data:`CONVERGENCE_STEPS`, and the servo axes' small-signal response at each step against the
published models.

A simulated figure counts only once it no longer changes when the physics step is refined.
For each step this study reports, per axis, the steady RMS tracking error (the run summary's:
the last five cycles), the peak and RMS motor force and the fraction of physics steps at the
force limit, the parts placed, and the largest gap in gain (dB) and phase (deg) of the MJCF's
linearized response (:func:`gantry_sim.identification.linearize.axis_frequency_response`)
from the published model (:data:`gantry_sim.rig.axis_models.AXIS_MODELS`) over 0.5-40 Hz and
over 40-200 Hz. :func:`verdict` compares the default step with the one :data:`FINER` times
finer against :data:`TOLERANCES`, and the study reports the same changes against the finest
step it ran.

The controllers are the scenario's, designed once from the shipped identified models: only
the physics step changes between the runs.

``gantry-sim study convergence --out DIR`` writes DIR/metrics.json and DIR/convergence.md,
the table.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from ..config.scenario import load_scenario
from ..design.kinds import build_controller
from ..design.names import DEFAULT_MODEL
from ..drives import drive_kind
from ..identification.linearize import axis_frequency_response
from ..output.rundir import atomic_write_bytes
from ..output.summary import axis_stats, write_json
from ..rig.axis_models import AXIS_MODELS
from ..rig.mjcf import AXES, SERVO_SCENE
from ..rig.physics import GantryPhysics
from ..rig.run import run_gantry
from ..rig.servo import drive_figures

__all__ = [
    "BANDS_HZ",
    "CONVERGENCE_STEPS",
    "FINER",
    "TOLERANCES",
    "convergence_study",
    "convergence_table",
    "small_signal_gaps",
    "verdict",
    "write_convergence",
]

# s: from the old 1 ms step down to 0.05 ms; the default (the servo scene's, 0.5 ms) among them
CONVERGENCE_STEPS = (1e-3, 5e-4, 2.5e-4, 1.25e-4, 5e-5)
FINER = 4  # the default step is compared with the one this many times finer
# The largest relative change, default step against FINER times finer, of each figure
TOLERANCES = {"steady_rms_error": 0.05, "peak_force_n": 0.10, "rms_force_n": 0.10}
# The small-signal bands (Hz): the one the drives are fitted over, and above it
BANDS_HZ = {"0.5-40": (0.5, 40.0), "40-200": (40.0, 200.0)}
BAND_POINTS = 40


def small_signal_gaps(physics: GantryPhysics) -> dict:
    """Per axis and band of :data:`BANDS_HZ`, the largest |gain gap| (dB) and |phase gap| (deg)
    of the MJCF's linearized response at ``physics``'s step from the published model."""
    out = {}
    for a in AXES:
        out[a] = {}
        for band, (lo, hi) in BANDS_HZ.items():
            f = np.geomspace(lo, hi, BAND_POINTS)
            ratio = axis_frequency_response(a, f, physics) / AXIS_MODELS[a].response(f)
            out[a][band] = {
                "gain_db": float(np.max(np.abs(20.0 * np.log10(np.abs(ratio))))),
                "phase_deg": float(np.max(np.abs(np.angle(ratio, deg=True)))),
            }
    return out


def _run_at(step: float, scenario: str, cycles: int, seed: int) -> dict:
    """The scenario's run at physics step ``step``: per-axis figures, drives, parts. The
    scenario must be a plain one on the servo drives (its built-in controllers with no
    options, no disturbance, payload change or switch, a steady belt): the convergence of a
    run, not of its events."""
    sc = load_scenario(scenario)
    plain = not (sc.disturbances or sc.payload or sc.params or sc.harmonics or sc.switches)
    if not drive_kind(sc.drive).servo or sc.belt.varies or not plain:
        raise ValueError(
            f"scenario {scenario!r}: the convergence study runs a plain scenario on the servo "
            "drives (a steady belt; no disturbances, payload change, switches, harmonics or "
            "controller params)"
        )
    controllers = {
        a: build_controller(sc.controllers[a], a, model=sc.models.get(a, DEFAULT_MODEL))
        for a in AXES
    }
    physics = GantryPhysics(SERVO_SCENE, timestep=step)
    t0 = time.perf_counter()
    run = run_gantry(
        controllers,
        cycles=cycles,
        seed=seed,
        task=sc.task,
        noise_std=sc.noise_std,
        rig=sc.rig,
        belt=sc.belt,
        physics=physics,
    )
    wall = time.perf_counter() - t0
    events = {k: {} for k in ("force_limit", "fold_back")}
    for e in run.rig_events:
        if e.kind in events:
            events[e.kind][e.axis] = events[e.kind].get(e.axis, 0) + 1
    drives = drive_figures(physics.take_drive_stats(), events, physics.drive_ratings())
    n = sc.task.samples_per_cycle
    axes = {}
    for a in AXES:
        stats = axis_stats(run.axes[a], n, run.cycle_starts or None)
        d = drives[a]
        axes[a] = {
            "steady_rms_error": stats["steady_rms_error"],
            "peak_force_n": d["peak_force_n"],
            "rms_force_n": d["rms_force_n"],
            "at_limit_fraction": d["at_limit_fraction"],
            "force_limit_events": d["force_limit_events"],
            "fold_back_events": d["fold_back_events"],
        }
    return {
        "timestep_s": step,
        "substeps": physics.substeps(sc.task.control_dt),
        "axes": axes,
        "parts_placed": run.counts.placed,
        "parts_arrived": run.counts.arrived,
        "wall_time_s": wall,
        "small_signal": small_signal_gaps(physics),
    }


def verdict(rows: list[dict], default: float, finer: float) -> dict:
    """The default step's figures against the ``finer`` step's: per axis and figure of
    :data:`TOLERANCES`, the relative change and whether it is within its tolerance."""
    by_step = {r["timestep_s"]: r for r in rows}
    if default not in by_step or finer not in by_step:
        raise ValueError(
            f"the study has no run at {default:g} s or at {finer:g} s; steps: "
            f"{', '.join(f'{s:g}' for s in by_step)}"
        )
    a_row, b_row = by_step[default], by_step[finer]
    out = {"default_step_s": default, "finer_step_s": finer, "axes": {}, "within": True}
    for a in AXES:
        out["axes"][a] = {}
        for fig, tol in TOLERANCES.items():
            x, y = a_row["axes"][a][fig], b_row["axes"][a][fig]
            change = abs(x - y) / abs(y) if y else (0.0 if x == y else math.inf)
            ok = change <= tol
            out["axes"][a][fig] = {"change": change, "tolerance": tol, "within": ok}
            out["within"] = out["within"] and ok
    return out


def convergence_study(
    *,
    steps=CONVERGENCE_STEPS,
    scenario: str = "pick-and-place",
    cycles: int = 30,
    seed: int = 0,
) -> dict:
    """The scenario at each physics step of ``steps`` (s), its figures and small-signal gaps,
    and the :func:`verdict` of the default step (the servo scene's) against the step
    :data:`FINER` times finer, when both are among ``steps``."""
    default = GantryPhysics(SERVO_SCENE).timestep
    if not isinstance(steps, (tuple, list)) or not steps:
        raise ValueError(
            f"steps must be a non-empty tuple or list of physics steps (s); got {steps!r}"
        )
    control_dt = load_scenario(scenario).task.control_dt
    for s in steps:
        if isinstance(s, bool) or not isinstance(s, float) or not math.isfinite(s) or not s > 0.0:
            raise ValueError(f"a physics step must be a finite float > 0 (s); got {s!r}")
        n = control_dt / s
        if abs(n - round(n)) > 1e-9 * n or n < 1:
            raise ValueError(
                f"a physics step must divide the control period {control_dt} s into a whole "
                f"number of steps; got {s!r}"
            )
    steps = [float(s) for s in steps]
    if len(set(steps)) != len(steps):
        raise ValueError(f"steps must not repeat a step; got {steps!r}")
    rows = [_run_at(s, scenario, cycles, seed) for s in steps]
    finer = default / FINER
    have = {r["timestep_s"] for r in rows}
    return {
        "study": "convergence",
        "scenario": scenario,
        "cycles": cycles,
        "seed": seed,
        "default_step_s": default,
        "units": {
            "timestep_s": "s",
            "steady_rms_error": "m (RMS over the last five cycles)",
            "peak_force_n": "N",
            "rms_force_n": "N",
            "at_limit_fraction": "1 (fraction of physics steps)",
            "small_signal": "largest |gain gap| (dB) and |phase gap| (deg) from the published "
            "model, per band (Hz)",
            "wall_time_s": "s",
        },
        "rows": rows,
        "verdict": verdict(rows, default, finer) if {default, finer} <= have else None,
        # the same against the finest step run, where it is finer still (for the record: the
        # tolerances are the ones against FINER times finer)
        "finest": (
            verdict(rows, default, min(have)) if default in have and min(have) < finer else None
        ),
    }


def _ms(step: float) -> str:
    return f"{step * 1e3:g}"


def convergence_table(metrics: dict) -> str:
    """The study as Markdown: figures per step, small-signal gaps per step, the verdict."""
    lines = [
        f"Scenario {metrics['scenario']}, {metrics['cycles']} cycles, seed {metrics['seed']}; "
        f"the default step is {_ms(metrics['default_step_s'])} ms.",
        "",
        "| step (ms) | steady RMS error X / Y / Z (um) | peak force X / Y / Z (N) "
        "| RMS force X / Y / Z (N) | at the limit | parts placed |",
        "|---|---|---|---|---|---|",
    ]
    for r in metrics["rows"]:
        ax = r["axes"]
        rms = " / ".join(f"{ax[a]['steady_rms_error'] * 1e6:.3f}" for a in AXES)
        peak = " / ".join(f"{ax[a]['peak_force_n']:.1f}" for a in AXES)
        frms = " / ".join(f"{ax[a]['rms_force_n']:.2f}" for a in AXES)
        lim = " / ".join(f"{ax[a]['at_limit_fraction']:.2g}" for a in AXES)
        lines.append(
            f"| {_ms(r['timestep_s'])} | {rms} | {peak} | {frms} | {lim} | "
            f"{r['parts_placed']} of {r['parts_arrived']} |"
        )
    lines += [
        "",
        "Small signal against the published models, largest gain (dB) / phase (deg) gap:",
        "",
        "| step (ms) | "
        + " | ".join(f"{a.upper()} {band} Hz" for a in AXES for band in BANDS_HZ)
        + " |",
        "|---|" + "---|" * (len(AXES) * len(BANDS_HZ)),
    ]
    for r in metrics["rows"]:
        cells = [
            f"{g['gain_db']:.2f} / {g['phase_deg']:.1f}"
            for a in AXES
            for g in (r["small_signal"][a][band] for band in BANDS_HZ)
        ]
        lines.append(f"| {_ms(r['timestep_s'])} | " + " | ".join(cells) + " |")
    v = metrics.get("verdict")
    if v is not None:
        lines += [
            "",
            f"Default step ({_ms(v['default_step_s'])} ms) against {FINER} times finer "
            f"({_ms(v['finer_step_s'])} ms), relative change:",
            "",
            "| axis | " + " | ".join(f"{f} (within {t:.0%})" for f, t in TOLERANCES.items()) + " |",
            "|---|" + "---|" * len(TOLERANCES),
        ]
        for a in AXES:
            cells = [
                f"{c['change']:.1%}" + ("" if c["within"] else " (outside)")
                for c in v["axes"][a].values()
            ]
            lines.append(f"| {a.upper()} | " + " | ".join(cells) + " |")
        lines += ["", "All within tolerance." if v["within"] else "Not all within tolerance."]
    w = metrics.get("finest")
    if w is not None:
        lines += [
            "",
            f"The same against the finest step ({_ms(w['finer_step_s'])} ms), for the record:",
            "",
            "| axis | " + " | ".join(TOLERANCES) + " |",
            "|---|" + "---|" * len(TOLERANCES),
        ]
        for a in AXES:
            cells = [f"{c['change']:.1%}" for c in w["axes"][a].values()]
            lines.append(f"| {a.upper()} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_convergence(out: Path, *, seed: int = 0, cycles: int = 30) -> tuple[dict, Path]:
    """Run :func:`convergence_study` and write DIR/metrics.json and DIR/convergence.md."""
    t0 = time.perf_counter()
    metrics = convergence_study(cycles=cycles, seed=seed)
    metrics["wall_time_s"] = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    metrics["table"] = "convergence.md"
    text = convergence_table(metrics).encode()
    # the metrics first: a table is never left without the metrics it was made from
    path = write_json(metrics, out / "metrics.json")
    atomic_write_bytes(out / "convergence.md", text)
    return metrics, path
