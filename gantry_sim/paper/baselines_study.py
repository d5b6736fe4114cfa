"""The baselines study: every controller kind with and without reference feedforward, on the
rig with its effects, sensor noise off and on, and through the belt-speed step.

``gantry-sim study baselines --out DIR [--cycles N] [--seed N]`` runs each of
:data:`BASELINES` (the same on every axis) on ``pick-and-place`` (the servo drives, the rig's
friction, ripple and encoders) for N cycles (default 10), without and with the 10 um sensor
noise (``pick-and-place-noisy``'s), and on ``belt-speed-step`` with that noise from the start
to 8 s after the step. Per run and axis:

- the first cycle's RMS error, and the last cycle's;
- the cycles taken to come within 2x the last cycle's RMS (the first cycle from which every
  cycle's RMS is at most twice the last's);
- the peak |applied command| (V) and the peak drive force (N, the servo drive's motor force
  over every physics step);
- the parts arrived, placed and missed;
- under the belt-speed step, the peak RMS error over any 2 s window after the step.

It writes DIR/metrics.json, DIR/baselines.md (the table) and, with matplotlib,
DIR/baselines.png: the learning curves (RMS per cycle, log axis).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from ..config.scenario import load_scenario
from ..design.kinds import build_controller
from ..design.names import DEFAULT_MODEL
from ..output import figures
from ..output.summary import write_json
from ..rig.effects import Effect
from ..rig.mjcf import AXES
from ..rig.run import run_gantry
from ..rig.servo import drive_figures

__all__ = [
    "BASELINES",
    "STEP_TAIL_S",
    "WINDOW_S",
    "PeakForce",
    "baselines_study",
    "cycles_to_settle",
    "peak_window_rms",
    "write_baselines",
]

# (label, kind, options): each the same on every axis; options are the kind's, and "model"
# the models it is designed from (build_controller's; default the identified ones).
BASELINES = (
    ("nmss", "nmss", {}),
    ("nmss + velocity ff", "nmss", {"feedforward": "velocity"}),
    ("nmss + zpetc", "nmss", {"feedforward": "zpetc"}),
    ("minimal", "minimal", {}),
    ("minimal + zpetc", "minimal", {"feedforward": "zpetc"}),
    ("pid", "pid", {}),
    ("pid + velocity ff", "pid", {"feedforward": "velocity"}),
    ("pid-ff (zpetc)", "pid-ff", {}),
    # The same PID and ZPETC designed from the rig's published models instead of the
    # identified ones: what the identification leaves of the feedforward's error.
    ("pid-ff (zpetc), published models", "pid-ff", {"model": "reference"}),
    ("plugin-rc", "plugin-rc", {}),
    ("plugin-rc + zpetc", "plugin-rc", {"feedforward": "zpetc"}),
)
WINDOW_S = 2.0  # the belt-speed step's transient: RMS over windows of this length
STEP_TAIL_S = 8.0  # the belt-speed-step runs go on this long after the step
SETTLE_FACTOR = 2.0


class PeakForce(Effect):
    """The peak |drive force| (N) of each axis over every physics step: the servo drive's
    motor force (its force statistics, ``GantryPhysics.take_drive_stats``), or on the
    ideal-damper drives the actuator force read at the start of each control period."""

    def reset(self, env, seed: int) -> None:
        ph = env.physics
        self._physics = ph
        self._index = [ph.actuator_index(a) for a in AXES]
        self._peak = dict.fromkeys(AXES, 0.0)
        if ph.servo:
            ph.take_drive_stats()  # the window starts with the run

    def begin_period(self, env, k: int, t: float) -> None:
        if self._physics.servo:
            return
        force = self._physics.data.actuator_force
        for a, i in zip(AXES, self._index, strict=True):
            f = abs(float(force[i]))
            if f > self._peak[a]:
                self._peak[a] = f

    def take_peaks(self) -> dict[str, float]:
        """Per axis, the peak |drive force| since the run began (on the servo drives this
        takes the physics' force statistics: call it once, after the run)."""
        if not self._physics.servo:
            return dict(self._peak)
        stats = drive_figures(self._physics.take_drive_stats())
        return {a: stats[a]["peak_force_n"] for a in AXES}


def cycles_to_settle(rms: np.ndarray, factor: float = SETTLE_FACTOR) -> int:
    """The first cycle (1-based) from which every cycle's RMS is at most ``factor`` times the
    last cycle's."""
    rms = np.asarray(rms, dtype=float)
    above = np.flatnonzero(rms > factor * rms[-1])
    return int(above[-1]) + 2 if above.size else 1


def peak_window_rms(error: np.ndarray, time_s: np.ndarray, start_s: float, window_s: float):
    """The largest RMS of ``error`` over any window of ``window_s`` s starting at or after
    ``start_s`` (a sliding window, one sample a step)."""
    dt = float(time_s[1] - time_s[0])
    n = round(window_s / dt)
    e = np.asarray(error, dtype=float)[time_s >= start_s - 1e-9]
    if e.size < n:
        raise ValueError(f"the run holds {e.size} samples after the step, fewer than {n}")
    c = np.concatenate(([0.0], np.cumsum(e * e)))
    return float(np.sqrt(np.max(c[n:] - c[:-n]) / n))


def _controllers(kind: str, options: dict, *, belt: bool) -> dict:
    options = dict(options)
    if belt and kind == "nmss":
        options.setdefault("period", "belt")  # as the scenarios' default for nmss
    return {a: build_controller(kind, a, **options) for a in AXES}


def _row(label, kind, options, run, n, force, wall) -> dict:
    row = {
        "controller": label,
        "kind": kind,
        "feedforward": options.get("feedforward", "zpetc" if kind == "pid-ff" else "none"),
        "model": options.get("model", DEFAULT_MODEL),
        "wall_time_s": wall,
        "parts_arrived": run.counts.arrived,
        "parts_placed": run.counts.placed,
        "parts_missed": run.counts.missed,
    }
    peaks = force.take_peaks()
    for a in AXES:
        s = run.axes[a]
        rms = s.rms_by_cycle(n)
        row[f"rms_by_cycle_{a}"] = [float(x) for x in rms]
        row[f"first_cycle_rms_{a}"] = float(rms[0])
        row[f"last_cycle_rms_{a}"] = float(rms[-1])
        row[f"cycles_to_2x_final_{a}"] = cycles_to_settle(rms)
        row[f"peak_command_{a}"] = float(np.max(np.abs(s.applied)))
        row[f"peak_force_{a}"] = peaks[a]
    return row


def baselines_study(
    *,
    cycles: int = 10,
    seed: int = 0,
    baselines=BASELINES,
    step_at_s: float | None = None,
    step_tail_s: float = STEP_TAIL_S,
) -> dict:
    """Run the study (module docstring); returns its metrics.

    Parameters
    ----------
    cycles : int
        Cycles of each pick-and-place run.
    seed : int
        The sensor noise's seed (every run the same).
    baselines : sequence of (label, kind, options)
        The controllers, each on every axis (default :data:`BASELINES`).
    step_at_s : float, optional
        When the belt's speed steps (default: the ``belt-speed-step`` scenario's, 20 s).
    step_tail_s : float
        How long the belt-speed-step runs go on after the step (at least ``WINDOW_S``).
    """
    sc = load_scenario("pick-and-place")
    n = sc.task.samples_per_cycle
    rows, steps = [], []
    noisy = load_scenario("pick-and-place-noisy").noise_std  # the paper's 10 um
    for noise in (0.0, noisy):
        for label, kind, options in baselines:
            controllers = _controllers(kind, options, belt=False)
            force = PeakForce()
            t0 = time.perf_counter()
            run = run_gantry(
                controllers,
                cycles=cycles,
                seed=seed,
                task=sc.task,
                rig=sc.rig,
                noise_std=noise,
                effects=(force,),
            )
            row = _row(label, kind, options, run, n, force, time.perf_counter() - t0)
            row["noise_std_m"] = noise
            rows.append(row)
    step = load_scenario("belt-speed-step")
    belt = step.belt if step_at_s is None else dataclasses.replace(step.belt, at_s=step_at_s)
    at = belt.at_s
    for label, kind, options in baselines:
        controllers = _controllers(kind, options, belt=True)
        t0 = time.perf_counter()
        run = run_gantry(
            controllers,
            duration=at + step_tail_s,
            seed=seed,
            task=step.task,
            rig=step.rig,
            noise_std=noisy,
            belt=belt,
        )
        row = {
            "controller": label,
            "kind": kind,
            "wall_time_s": time.perf_counter() - t0,
            "parts_placed": run.counts.placed,
            "parts_missed": run.counts.missed,
        }
        for a in AXES:
            e = run.axes[a].error
            row[f"before_step_rms_{a}"] = float(
                np.sqrt(np.mean(e[(run.time >= at - WINDOW_S) & (run.time < at)] ** 2))
            )
            row[f"step_peak_window_rms_{a}"] = peak_window_rms(e, run.time, at, WINDOW_S)
        steps.append(row)
    return {
        "scenario": "pick-and-place",
        "step_scenario": "belt-speed-step",
        "cycles": cycles,
        "seed": seed,
        "drives": sc.drive,
        "settle_factor": SETTLE_FACTOR,
        "step_window_s": WINDOW_S,
        "step_at_s": at,
        "units": {
            "rms": "m",
            "peak_command": "V",
            "peak_force": "N",
            "noise_std_m": "m",
            "wall_time_s": "s",
        },
        "rows": rows,
        "belt_step": steps,
    }


def _um(x: float) -> str:
    v = x * 1e6
    return f"{v:.0f}" if v >= 100 else f"{v:.1f}"


def table(metrics: dict) -> str:
    """The study's table, markdown."""
    out = [
        f"pick-and-place on the rig, {metrics['cycles']} cycles, seed {metrics['seed']}; RMS "
        "error in um (X/Y/Z); settle: cycles to come within 2x the last cycle's RMS; peak "
        "command in V and peak drive force in N (X/Y/Z).",
        "",
        "| controller | noise | cycle 1 RMS | last cycle RMS | settle (cycles) | peak command "
        "| peak force | placed/arrived |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in metrics["rows"]:
        first = "/".join(_um(r[f"first_cycle_rms_{a}"]) for a in AXES)
        last = "/".join(_um(r[f"last_cycle_rms_{a}"]) for a in AXES)
        settle = "/".join(str(r[f"cycles_to_2x_final_{a}"]) for a in AXES)
        cmd = "/".join(f"{r[f'peak_command_{a}']:.2f}" for a in AXES)
        force = "/".join(f"{r[f'peak_force_{a}']:.0f}" for a in AXES)
        noise = "on" if r["noise_std_m"] else "off"
        out.append(
            f"| {r['controller']} | {noise} | {first} | {last} | {settle} | {cmd} | {force} | "
            f"{r['parts_placed']}/{r['parts_arrived']} |"
        )
    out += [
        "",
        f"belt-speed-step (the belt 3 % faster at {metrics['step_at_s']:g} s), noise on: RMS "
        f"over the {metrics['step_window_s']:g} s before the step, and the peak RMS over any "
        f"{metrics['step_window_s']:g} s window after it, um (X/Y/Z):",
        "",
        "| controller | before the step | peak 2 s window after | placed | missed |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in metrics["belt_step"]:
        before = "/".join(_um(r[f"before_step_rms_{a}"]) for a in AXES)
        peak = "/".join(_um(r[f"step_peak_window_rms_{a}"]) for a in AXES)
        out.append(
            f"| {r['controller']} | {before} | {peak} | {r['parts_placed']} | {r['parts_missed']} |"
        )
    return "\n".join(out) + "\n"


def _figure(metrics: dict, path: Path) -> Path:
    plt = figures.pyplot()
    rows = [r for r in metrics["rows"] if r["noise_std_m"]]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.4), sharey=True)
    for ax, a in zip(axes, AXES, strict=True):
        for r in rows:
            rms = np.asarray(r[f"rms_by_cycle_{a}"]) * 1e6
            style = "-o" if r["feedforward"] == "none" else "--s"
            ax.plot(np.arange(1, rms.size + 1), rms, style, ms=3, label=r["controller"])
        ax.set_yscale("log")
        ax.set_xlabel("cycle")
        ax.set_title(f"{a.upper()} axis")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("RMS error per cycle (um)")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="center right", fontsize=8)
    fig.suptitle(
        "Learning curves on the rig, sensor noise on: with (dashed) and without feedforward"
    )
    fig.tight_layout(rect=(0, 0, 0.85, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_baselines(out: Path, *, seed: int = 0, cycles: int = 10) -> tuple[dict, Path]:
    """Run the study and write DIR/metrics.json, DIR/baselines.md and, with matplotlib,
    DIR/baselines.png."""
    t0 = time.perf_counter()
    metrics = baselines_study(cycles=cycles, seed=seed)
    metrics["wall_time_s"] = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    (out / "baselines.md").write_text(table(metrics))
    made = [_figure(metrics, out / "baselines.png").name] if figures.available() else []
    metrics["figures"] = made
    return metrics, write_json(metrics, out / "metrics.json")
