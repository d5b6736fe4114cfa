"""Studies of the rig beyond the paper's ideal plant: what the repetitive controllers do with
the rig's friction and force ripple, and with a belt whose speed changes.

- :func:`rig_effects_study`: each controller kind on every axis, on the servo drives with
  each of the rig's effects alone (friction, force ripple, encoder, force limit, DAC), with
  none (the ideal plant) and with all (the rig), the sensor noise off and on: the error at
  the X and Y reversals (where the friction force changes sign) in cycles 1, 10 and 30, the
  last cycle's RMS error, the parts placed and the motor forces.
- :func:`belt_speed_study`: the NMSS with a fixed period, the NMSS whose period follows the
  belt, and the plug-in repetitive controller, under the belt-speed step and wobble: steady
  RMS error per axis and the parts placed.

``gantry-sim study rig-effects|belt-speed --out DIR`` writes DIR/metrics.json and, with the
figures extra, a figure of each.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from ..config.scenario import load_scenario
from ..design.kinds import build_controller
from ..output import figures
from ..output.summary import write_json
from ..rig.axis_rig import IDEAL
from ..rig.mjcf import AXES
from ..rig.physics import GantryPhysics
from ..rig.run import run_gantry
from ..rig.servo import drive_figures

__all__ = [
    "BELT_CONTROLLERS",
    "FRICTION_FIELDS",
    "REVERSAL_WINDOW",
    "STUDY_KINDS",
    "STUDY_NOISES",
    "belt_speed_study",
    "reversals",
    "rig_effects_study",
    "rig_plants",
    "write_study",
]

# Every kind, the PID with its feedforward (pid-ff) as a competent engineer would field it and
# without (pid), each the same on every axis.
STUDY_KINDS = ("nmss", "minimal", "pid", "pid-ff", "plugin-rc")
STUDY_NOISES = (0.0, 10e-6)  # m: the encoder's count alone, and the paper's 10 um on top
FRICTION_FIELDS = ("coulomb_n", "viscous_ns_per_m", "stribeck_n", "stribeck_velocity_m_s")
# (label, kind, options): the belt study's controllers, the same on every axis.
BELT_CONTROLLERS = (
    ("nmss, fixed period", "nmss", {"period": "fixed"}),
    ("nmss, period from the belt", "nmss", {"period": "belt"}),
    ("plugin-rc", "plugin-rc", {}),
)
REVERSAL_WINDOW = 10  # samples each side of a reversal in which its peak error is taken


def reversals(reference: np.ndarray) -> np.ndarray:
    """The samples of one cycle's reference at which the axis reverses: its velocity changes
    sign (from moving one way, through rest or not, to moving the other way), the cycle
    taken as periodic."""
    v = np.diff(np.concatenate((reference, reference[:1])))
    moving = np.flatnonzero(np.abs(v) > 1e-9 * max(1e-12, np.abs(v).max()))
    out = []
    for i, j in zip(moving, np.roll(moving, -1), strict=True):
        if np.sign(v[i]) != np.sign(v[j]):
            gap = (j - i) % reference.size
            out.append(int((i + 1 + gap // 2) % reference.size))
    return np.array(sorted(out), dtype=int)


def _reversal_errors(error: np.ndarray, at: np.ndarray, n: int, cycle: int) -> float:
    """Mean over the cycle's reversals of the peak |error| within the window around each."""
    peaks = []
    for k in at:
        lo, hi = cycle * n + k - REVERSAL_WINDOW, cycle * n + k + REVERSAL_WINDOW + 1
        seg = error[max(0, lo) : min(error.size, hi)]
        peaks.append(float(np.max(np.abs(seg))))
    return float(np.mean(peaks))


def rig_plants(rig: dict) -> tuple[tuple[str, dict, bool, bool], ...]:
    """The study's plants from the scenario's ``rig`` (the servo drives' effects): (label,
    axis rigs, force limit on, DAC on). The ideal plant; each effect alone (friction: Coulomb,
    Stribeck and viscous; the motors' force ripple; the encoders' resolution; the drives'
    force limit with its I^2 t fold-back; the 16-bit DAC); and the rig, all of them."""

    def only(*names):
        return {
            a: dataclasses.replace(IDEAL[a], **{f: getattr(rig[a], f) for f in names}) for a in AXES
        }

    return (
        ("ideal", IDEAL, False, False),
        ("friction", only(*FRICTION_FIELDS), False, False),
        ("ripple", only("ripple_n", "ripple_pitch_m"), False, False),
        ("encoder", only("encoder_resolution_m"), False, False),
        ("force limit", IDEAL, True, False),
        ("DAC", IDEAL, False, True),
        ("rig", rig, True, True),
    )


def rig_effects_study(
    *,
    cycles: int = 30,
    seed: int = 0,
    kinds=STUDY_KINDS,
    at_cycles=(1, 10, 30),
    noises=STUDY_NOISES,
    plants: tuple[str, ...] | None = None,
) -> dict:
    """Each kind on every axis, on each of :func:`rig_plants` (``plants``: their labels, default
    all) with the sensor noise off and on (``noises``, m): peak error at the X and Y reversals
    in the cycles ``at_cycles`` (1-based), the RMS error of the last cycle per axis, the parts
    placed, and each servo drive's peak and RMS motor force and time at its force limit."""
    sc = load_scenario("pick-and-place")
    n = sc.task.samples_per_cycle
    at_cycles = tuple(c for c in at_cycles if c <= cycles)
    refs = sc.task.references()
    where = {a: reversals(refs[a]) for a in ("x", "y")}
    rows = []
    series = {}
    chosen = [pl for pl in rig_plants(sc.rig) if plants is None or pl[0] in plants]
    physics = GantryPhysics()
    for kind in kinds:
        for noise in noises:
            for plant, rig, force_limit, dac in chosen:
                physics.set_drive_effects(force_limit=force_limit, dac=dac)
                controllers = {a: build_controller(kind, a) for a in AXES}
                t0 = time.perf_counter()
                run = run_gantry(
                    controllers,
                    cycles=cycles,
                    seed=seed,
                    task=sc.task,
                    rig=rig,
                    noise_std=noise,
                    physics=physics,
                )
                row = {
                    "kind": kind,
                    "plant": plant,
                    "noise_std_m": noise,
                    "wall_time_s": time.perf_counter() - t0,
                }
                for a in ("x", "y"):
                    e = run.axes[a].error
                    row[f"reversal_error_{a}"] = {
                        str(c): _reversal_errors(e, where[a], n, c - 1) for c in at_cycles
                    }
                for a in AXES:
                    row[f"last_cycle_rms_{a}"] = float(run.axes[a].rms_by_cycle(n)[-1])
                row["parts_placed"] = run.counts.placed
                row["drives"] = drive_figures(physics.take_drive_stats())
                rows.append(row)
                series[(kind, plant, noise)] = {a: run.axes[a].error for a in ("x", "y")}
    physics.set_drive_effects()
    return {
        "scenario": "pick-and-place",
        "cycles": cycles,
        "seed": seed,
        "reversal_samples": {a: where[a].tolist() for a in where},
        "reversal_window_samples": REVERSAL_WINDOW,
        "units": {
            "reversal_error": "m",
            "last_cycle_rms": "m",
            "noise_std_m": "m",
            "wall_time_s": "s",
            "drives": "N (forces), fractions (at_limit_fraction, continuous_use)",
        },
        "rows": rows,
    }, series


def belt_speed_study(*, seed: int = 0, scenarios=("belt-speed-step", "belt-speed-wobble")):
    """Under each belt scenario, each of :data:`BELT_CONTROLLERS` on every axis: the RMS
    error over the last 10 s (five nominal cycles) per axis and the parts placed and missed."""
    rows = []
    series = {}
    for name in scenarios:
        sc = load_scenario(name)
        for label, kind, options in BELT_CONTROLLERS:
            controllers = {a: build_controller(kind, a, **options) for a in AXES}
            t0 = time.perf_counter()
            run = run_gantry(
                controllers, cycles=sc.cycles, seed=seed, task=sc.task, rig=sc.rig, belt=sc.belt
            )
            tail = round(10.0 / sc.task.control_dt)
            row = {
                "scenario": name,
                "controller": label,
                "wall_time_s": time.perf_counter() - t0,
                "parts_arrived": run.counts.arrived,
                "parts_placed": run.counts.placed,
                "parts_missed": run.counts.missed,
            }
            for a in AXES:
                e = run.axes[a].error
                row[f"steady_rms_{a}"] = float(np.sqrt(np.mean(e[-tail:] ** 2)))
            rows.append(row)
            series[(name, label)] = {
                "time": run.time,
                **{a: run.axes[a].error for a in AXES},
            }
    return {
        "seed": seed,
        "steady_window_s": 10.0,
        "units": {"steady_rms": "m", "wall_time_s": "s"},
        "rows": rows,
    }, series


def _figure_rig_effects(metrics: dict, path: Path) -> Path:
    """Per axis, the last cycle's RMS error of each kind on each plant: the encoder's count
    alone (solid), with the 10 um noise (dashed)."""
    plt = figures.pyplot()
    rows = metrics["rows"]
    plants = list(dict.fromkeys(r["plant"] for r in rows))
    kinds = list(dict.fromkeys(r["kind"] for r in rows))
    noises = sorted({r["noise_std_m"] for r in rows})
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.6), sharey=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, a in zip(axes, AXES, strict=True):
        for k, kind in enumerate(kinds):
            for noise in noises:
                by = {
                    r["plant"]: r for r in rows if r["kind"] == kind and r["noise_std_m"] == noise
                }
                values = [by[p][f"last_cycle_rms_{a}"] * 1e6 for p in plants]
                ax.plot(
                    range(len(plants)),
                    values,
                    "-o" if noise == 0 else "--",
                    color=colours[k % len(colours)],
                    ms=4,
                    alpha=1.0 if noise == 0 else 0.5,
                    label=kind if noise == 0 else None,
                )
        ax.set_xticks(range(len(plants)), plants, rotation=35, ha="right")
        ax.set_yscale("log")
        ax.set_title(f"{a.upper()} axis")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("RMS error of the last cycle (um)")
    handles, labels = axes[0].get_legend_handles_labels()  # one entry per kind
    fig.legend(handles, labels, loc="lower center", ncol=len(kinds), fontsize=8, frameon=False)
    fig.suptitle(
        "Each of the rig's effects alone on the servo drives, solid: encoder count alone, "
        "dashed: with 10 um noise",
        fontsize=10,
    )
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _figure_belt(metrics: dict, series: dict, path: Path) -> Path:
    plt = figures.pyplot()
    names = sorted({k[0] for k in series})
    fig, axes = plt.subplots(len(names), 1, figsize=(10, 3.3 * len(names)), squeeze=False)
    for ax, name in zip(axes[:, 0], names, strict=True):
        for (sc, label), s in series.items():
            if sc != name:
                continue
            ax.plot(s["time"], np.abs(s["x"]) * 1e6, lw=0.5, label=label)
        ax.set_yscale("log")
        ax.set_ylabel("|X error| (um)")
        ax.set_title(name)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_study(study: str, out: Path, *, seed: int = 0, cycles: int = 30) -> tuple[dict, Path]:
    """Run ``study`` (``rig-effects``, ``belt-speed``, ``baselines`` by
    :func:`gantry_sim.paper.baselines_study.write_baselines` or ``convergence`` by
    :func:`gantry_sim.paper.convergence_study.write_convergence`) and write DIR/metrics.json
    and, with matplotlib, DIR/<study>.png (the last two: their tables, DIR/<study>.md)."""
    if study == "baselines":
        from .baselines_study import write_baselines

        return write_baselines(out, seed=seed, cycles=cycles)
    if study == "convergence":
        from .convergence_study import write_convergence

        return write_convergence(out, seed=seed, cycles=cycles)
    t0 = time.perf_counter()
    if study == "rig-effects":
        metrics, series = rig_effects_study(cycles=cycles, seed=seed)
    elif study == "belt-speed":
        metrics, series = belt_speed_study(seed=seed)
    else:
        raise ValueError(
            f"study {study!r} is unknown; known: rig-effects, belt-speed, baselines, convergence"
        )
    metrics["wall_time_s"] = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    written = []
    if figures.available():
        png = out / f"{study}.png"
        if study == "rig-effects":
            written.append(str(_figure_rig_effects(metrics, png)))
        else:
            written.append(str(_figure_belt(metrics, series, png)))
    metrics["figures"] = [Path(p).name for p in written]
    path = write_json(metrics, out / "metrics.json")
    return metrics, path
