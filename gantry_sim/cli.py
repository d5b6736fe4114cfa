"""The ``gantry-sim`` command line.

Commands:

- ``run SCENARIO [--out DIR] [--rrd FILE] [--seed N] [--cycles N]
  [--controller AXIS=KIND]...``: a headless pick-and-place run, NMSS controllers by default;
  DIR/summary.json and an optional rerun recording. Exits 130 on SIGINT and 143 on SIGTERM,
  after writing both for the part simulated.
- ``design MODEL.toml [--variant exact|paper] [--controller nmss|minimal]``: design a
  controller from a model file and print its gains, poles and the implemented loop's poles as
  JSON. Exits 1, after printing, when the implemented loop is unstable.
- ``identify [--axis x|y|z|all] --out DIR``: sine-stream frequency-response tests of the
  simulated axes, fitted models, DIR/<axis>/frf.csv and DIR/<axis>/model.json.
- ``reproduce case-study-1|case-study-2|all --out DIR``: the paper's case studies, metrics in
  DIR/metrics.json, figures (with matplotlib) and rerun recordings.
- ``bench --out DIR``: every benchmark, figures in DIR/bench.json.

Exit codes: 0 success, 1 unstable design or a run fault, 2 bad input, 130/143 interrupted.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["main"]

EXIT_UNSTABLE = 1
EXIT_BAD_INPUT = 2


def _design(args: argparse.Namespace) -> int:
    from controllers import ControllersError, minimal_controller, nmss_controller

    from .model_file import ModelFileError, load_model_file
    from .report import pole_pairs

    try:
        model = load_model_file(args.model)
        if args.controller == "nmss":
            controller = nmss_controller(
                model.plant,
                model.internal_model,
                weights=model.weights,
                variant=args.variant,
                allow_unstable=True,
            )
        else:
            controller = minimal_controller(
                model.plant, model.internal_model, weights=model.weights, allow_unstable=True
            )
    except (ModelFileError, ControllersError) as exc:
        print(f"gantry-sim design: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    design, analysis = controller.design, controller.analysis
    out = {
        "controller": args.controller,
        "variant": args.variant if args.controller == "nmss" else None,
        "state_feedback_gain": design.state_feedback_gain.ravel().tolist(),
        "observer_gain": design.observer_gain.ravel().tolist(),
        "state_feedback_poles": pole_pairs(design.state_feedback_poles),
        "observer_poles": pole_pairs(design.observer_poles),
        "closed_loop_poles": pole_pairs(analysis.poles),
        "spectral_radius": analysis.spectral_radius,
        "stable": analysis.stable,
    }
    if args.controller == "nmss":
        out["implemented_observer_gain"] = design.implemented_gain.ravel().tolist()
    print(json.dumps(out, indent=2))
    if not analysis.stable:
        print(
            f"gantry-sim design: warning: the implemented loop is UNSTABLE "
            f"(spectral radius {analysis.spectral_radius:.4f} >= 1)",
            file=sys.stderr,
        )
        return EXIT_UNSTABLE
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    cases = ("case-study-1", "case-study-2") if args.case == "all" else (args.case,)
    for case in cases:
        out = Path(args.out) / case if args.case == "all" else Path(args.out)
        if case == "case-study-2":
            _reproduce_cs2(out, args.seed)
        else:
            _reproduce_cs1(out, args.seed)
    return 0


def _figures_note() -> str:
    return "figures skipped: install the figures extra (pip install -e '.[figures]')"


def _reproduce_cs2(out: Path, seed: int) -> None:
    from . import figures
    from .case_studies import CASE_STUDY_2_LIMITS, case_study_2
    from .recording import write_loop_recording
    from .report import write_json

    metrics, series = case_study_2(seed=seed)
    written = []
    if figures.available():
        noisy = {d: series[("noisy", d)] for d in ("nmss", "minimal")}
        out.mkdir(parents=True, exist_ok=True)
        written += [
            figures.figure_3(noisy, out / "figure_3.png"),
            figures.figure_4(noisy, out / "figure_4.png"),
        ]
    metrics["figures"] = [p.name for p in written] or _figures_note()
    path = write_json(metrics, out / "metrics.json")
    limits = (CASE_STUDY_2_LIMITS.lower, CASE_STUDY_2_LIMITS.upper)
    for d in ("nmss", "minimal"):
        write_loop_recording(
            series[("noisy", d)], out / f"case-study-2-{d}.rrd", axis="plant", dt=1.0, limits=limits
        )
    nf = metrics["noise_free"]
    print(
        f"case study 2: noise-free peak |e| NMSS {nf['nmss']['peak_abs_error']:.2f} at "
        f"{nf['nmss']['peak_sample']}, minimal {nf['minimal']['peak_abs_error']:.2f} at "
        f"{nf['minimal']['peak_sample']}; metrics in {path}"
    )


def _reproduce_cs1(out: Path, seed: int) -> None:
    import numpy as np

    from . import figures
    from .axes import default_controllers
    from .loop import run_gantry
    from .recording import write_loop_recording
    from .report import write_json
    from .studies import anti_windup_study, case_study_1, harmonics_study, rig_trajectories

    metrics, series = case_study_1(seed=seed)
    metrics["harmonics_study"] = harmonics_study(seed=seed)
    metrics["anti_windup_study"] = anti_windup_study()
    run = run_gantry(default_controllers(), cycles=20, seed=seed, references=rig_trajectories())
    rms = run.axes["x"].rms_by_cycle(200)
    metrics["mujoco_x_rig_trajectory"] = {
        "cycles": 20,
        "controllers": "nmss from the identified models",
        "rms_error_by_cycle_m": rms.tolist(),
        "steady_rms_error_m": float(np.sqrt(np.mean(run.axes["x"].error[-1000:] ** 2))),
        "parts_picked": run.counts.picked,
        "parts_missed": run.counts.missed,
    }
    written = []
    if figures.available():
        out.mkdir(parents=True, exist_ok=True)
        written.append(
            figures.figure_2(series[("mm", "exact", "noisy")], 0.01, out / "figure_2.png")
        )
    metrics["figures"] = [p.name for p in written] or _figures_note()
    path = write_json(metrics, out / "metrics.json")
    write_loop_recording(
        series[("mm", "exact", "noisy")],
        out / "case-study-1.rrd",
        axis="x",
        dt=0.01,
        limits=(-np.inf, np.inf),
        samples_per_cycle=200,
    )
    rows = metrics["harmonics_study"]["rows"]
    best = min(rows, key=lambda r: r.get("steady_rms_error_noisy_mm", np.inf))
    print(
        f"case study 1: spectral radius mm/paper {metrics['mm/paper']['spectral_radius']:.4f}, "
        f"mm/exact {metrics['mm/exact']['spectral_radius']:.4f}; steady RMS error with noise "
        f"{metrics['mm/exact']['steady_rms_error_noisy']:.4f} mm; fewest-error harmonic count "
        f"under noise: {best['harmonics']}; metrics in {path}"
    )


def _identify(args: argparse.Namespace) -> int:
    import time

    from .fit import FitError
    from .identify import SineTest, identify_axis, save_identified
    from .physics import AXES, GantryPhysics

    axes = AXES if args.axis == "all" else (args.axis,)
    physics = GantryPhysics()
    progress = sys.stderr.isatty()
    for axis in axes:
        if progress:
            print(
                f"identifying axis {axis}: sine tests and fit ...",
                end="",
                flush=True,
                file=sys.stderr,
            )
        t0 = time.perf_counter()
        try:
            ident = identify_axis(axis, test=SineTest(seed=args.seed), physics=physics)
        except FitError as exc:
            print(f"\ngantry-sim identify: axis {axis}: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        path = save_identified(ident, Path(args.out) / axis)
        if progress:
            print(f" done in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        err = ident.provenance["fit_error"]
        print(
            f"axis {axis}: {len(ident.frf.freq_hz)} frequencies, fit error "
            f"{err['max_db']:.3f} dB, {err['max_deg']:.3f} deg; model in {path}"
        )
    return 0


_SIGNAL_EXIT = {"SIGINT": 130, "SIGTERM": 143}


def _run_facts(sim: float, wall: float, seed: int, stopped: str | None) -> dict:
    """The summary's entries every run has."""
    return {
        "sim_time_s": sim,
        "wall_time_s": wall,
        "realtime_factor": sim / wall if wall > 0 else None,
        "seed": seed,
        "complete": stopped is None,
        "stopped": stopped,
    }


def _summary(run, wall: float, stopped: str | None, seed: int) -> dict:

    from .report import axis_stats

    axes = {a: axis_stats(series, run.task.samples_per_cycle) for a, series in run.axes.items()}
    sim = float(run.time.size * run.task.control_dt)
    c = run.counts
    return {
        "axes": axes,
        "task": {
            "parts_arrived": c.arrived,
            "parts_picked": c.picked,
            "parts_placed": c.placed,
            "parts_missed": c.missed,
        },
        **_run_facts(sim, wall, seed, stopped),
    }


def _spawn_viewer(path) -> None:
    """Open ``path`` in the rerun viewer (the ``rerun`` command of rerun-sdk), detached."""
    import shutil
    import subprocess

    viewer = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    try:
        subprocess.Popen([viewer, str(path)], start_new_session=True)
    except OSError as exc:
        print(f"gantry-sim run: cannot start the rerun viewer ({viewer}): {exc}", file=sys.stderr)


def _record(args: argparse.Namespace, write):
    """Write the run's recording with ``write(path)`` when ``--rrd`` is given, then open the
    viewer on ``--spawn``. Returns the path written, or None (a failure is reported)."""
    if not args.rrd:
        if args.spawn:
            print("gantry-sim run: --spawn needs --rrd FILE", file=sys.stderr)
        return None
    try:
        recorded = write(args.rrd)
    except Exception as exc:  # rerun reports a full disk as its own error type
        print(f"gantry-sim run: cannot write the recording {args.rrd}: {exc}", file=sys.stderr)
        return None
    if args.spawn:
        _spawn_viewer(recorded)
    return recorded


def _run(args: argparse.Namespace) -> int:
    import signal
    import time

    from .axes import AXES, DRIVE_LIMITS
    from .kinds import KINDS, build_controller
    from .loop import GantryRunError, Switch, run_gantry
    from .report import write_json
    from .scenario import LoopScenario, ScenarioError, load_scenario

    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        print(f"gantry-sim run: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if isinstance(scenario, LoopScenario):
        return _run_loop(args, scenario)
    cycles = args.cycles if args.cycles is not None else scenario.cycles
    if cycles is not None and cycles < 1:
        print(f"gantry-sim run: --cycles must be at least 1; got {cycles}", file=sys.stderr)
        return EXIT_BAD_INPUT
    seed = args.seed if args.seed is not None else scenario.seed
    kinds = dict(scenario.controllers)
    kinds_in_file = dict(scenario.controllers)
    for item in args.controller:
        axis, _, kind = item.partition("=")
        if axis not in AXES or not kind:
            print(
                f"gantry-sim run: --controller {item!r} must be AXIS=KIND with AXIS one of "
                f"{', '.join(AXES)}",
                file=sys.stderr,
            )
            return EXIT_BAD_INPUT
        if kind not in KINDS:
            print(
                f"gantry-sim run: --controller {item!r}: unknown kind {kind!r}; known: "
                f"{', '.join(KINDS)}",
                file=sys.stderr,
            )
            return EXIT_BAD_INPUT
        kinds[axis] = kind
    planned = list(scenario.switches)
    for item in args.switch:
        head, _, when = item.partition("@")
        axis, _, kind = head.partition("=")
        try:
            at = float(when)
        except ValueError:
            at = float("nan")
        if axis not in AXES or kind not in KINDS or not at >= 0:
            print(
                f"gantry-sim run: --switch {item!r} must be AXIS=KIND@SECONDS with AXIS one of "
                f"{', '.join(AXES)}, KIND one of {', '.join(KINDS)}, SECONDS >= 0",
                file=sys.stderr,
            )
            return EXIT_BAD_INPUT
        planned.append((axis, at, kind))
    received: list[str] = []

    def on_signal(signum, frame):
        received.append(signal.Signals(signum).name)
        raise KeyboardInterrupt

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    show = sys.stderr.isatty()

    def progress(done: int, total: int) -> None:
        width = 30
        filled = width * done // total
        print(
            f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} samples",
            end="",
            file=sys.stderr,
            flush=True,
        )

    stopped = None
    t0 = time.perf_counter()
    try:

        def make(kind, axis):
            options = dict(scenario.params.get(axis, {})) if kind == kinds_in_file[axis] else {}
            if axis in scenario.harmonics and kind in ("nmss", "nmss-paper", "minimal"):
                options["harmonics"] = scenario.harmonics[axis]
            return build_controller(
                kind, axis, model=scenario.models.get(axis, "identified"), **options
            )

        try:
            controllers = {a: make(k, a) for a, k in kinds.items()}
        except (TypeError, ValueError) as exc:
            print(
                f"gantry-sim run: {scenario.name}: cannot build the controllers: {exc}",
                file=sys.stderr,
            )
            return EXIT_BAD_INPUT
        switches = [
            Switch(axis, at, make(kind, axis), name=f"{kinds[axis]} -> {kind}")
            for axis, at, kind in planned
        ]
        try:
            run = run_gantry(
                controllers,
                cycles=cycles,
                duration=None if cycles is not None else scenario.duration_s,
                task=scenario.task,
                noise_std=scenario.noise_std,
                disturbances=scenario.disturbances,
                payload=scenario.payload,
                seed=seed,
                progress=progress if show else None,
                switches=switches,
            )
        except GantryRunError as exc:
            run, stopped = exc.partial, str(exc)
            if received:
                stopped = (
                    f"interrupted by {received[0]} at t = "
                    f"{run.time.size * run.task.control_dt:.2f} s"
                )
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    wall = time.perf_counter() - t0
    if show:
        print(file=sys.stderr)
    code = _SIGNAL_EXIT.get(received[0], 1) if received else (1 if stopped else 0)
    summary = _summary(run, wall, stopped, seed)
    summary["scenario"] = scenario.name
    summary["controllers"] = kinds
    summary["switches"] = [
        {"axis": r.axis, "time_s": r.time, "change": r.name, "command_jump": r.command_jump}
        for r in run.switches
    ]
    try:
        out = write_json(summary, Path(args.out) / "summary.json")
    except OSError as exc:
        print(f"gantry-sim run: cannot write the summary: {exc}", file=sys.stderr)
        code = code or 1
        out = None
    from .recording import write_recording

    recorded = _record(
        args,
        lambda path: write_recording(
            run, path, drive_limits=(DRIVE_LIMITS.lower, DRIVE_LIMITS.upper), note=stopped or ""
        ),
    )
    if args.rrd and recorded is None:
        code = code or 1
    if stopped:
        print(f"gantry-sim run: {stopped}", file=sys.stderr)
    c = run.counts
    print(
        f"{args.scenario}: {run.time.size * run.task.control_dt:.2f} s simulated in {wall:.2f} s; "
        f"parts "
        f"arrived {c.arrived}, picked {c.picked}, placed {c.placed}, missed {c.missed}"
        + (f"; summary in {out}" if out else "")
        + (f"; recording in {recorded}" if recorded else "")
    )
    return code


def _run_loop(args: argparse.Namespace, scenario) -> int:
    """A transfer-function scenario: simulate_loop, summary, optional recording."""
    import time

    import numpy as np

    from controllers import (
        ControllersError,
        Limits,
        SimulationError,
        minimal_controller,
        nmss_controller,
        simulate_loop,
    )

    from .report import axis_stats, write_json
    from .scenario import TF_KINDS

    kind = scenario.kind
    for item in args.controller:
        axis, _, k = item.partition("=")
        if axis != scenario.axis or k not in TF_KINDS:
            print(
                f"gantry-sim run: --controller {item!r} must be {scenario.axis}=KIND with KIND "
                f"one of {', '.join(TF_KINDS)} for this scenario",
                file=sys.stderr,
            )
            return EXIT_BAD_INPUT
        kind = k
    if args.switch or args.cycles is not None:
        print("gantry-sim run: --switch and --cycles apply to gantry scenarios", file=sys.stderr)
        return EXIT_BAD_INPUT
    seed = args.seed if args.seed is not None else scenario.seed
    limits = Limits(*scenario.limits)
    try:
        if kind == "minimal":
            controller = minimal_controller(
                scenario.plant, scenario.internal_model, weights=scenario.weights, limits=limits
            )
        else:
            controller = nmss_controller(
                scenario.plant,
                scenario.internal_model,
                weights=scenario.weights,
                limits=limits,
                variant="paper" if kind == "nmss-paper" else "exact",
            )
    except ControllersError as exc:
        print(f"gantry-sim run: {scenario.name}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    n = scenario.steps
    reference = scenario.reference
    if isinstance(reference, np.ndarray):
        reference = np.resize(reference, n)
    dist = scenario.disturbance
    disturbance = 0.0 if dist is None else [dist(k * scenario.plant.dt) for k in range(n)]
    t0 = time.perf_counter()
    stopped = None
    try:
        result = simulate_loop(
            scenario.plant,
            controller,
            steps=n,
            reference=reference,
            disturbance=disturbance,
            noise_std=scenario.noise_std,
            seed=seed,
        )
    except SimulationError as exc:
        result, stopped = exc.partial, str(exc)
    wall = time.perf_counter() - t0
    e = result.error
    cycle = scenario.cycle_samples
    sim = float(e.size * scenario.plant.dt)
    summary = {
        "scenario": scenario.name,
        "axes": {scenario.axis: axis_stats(result, cycle)},
        "task": None,
        "controllers": {scenario.axis: kind},
        "spectral_radius": controller.analysis.spectral_radius,
        **_run_facts(sim, wall, seed, stopped),
    }
    code = 1 if stopped else 0
    out = write_json(summary, Path(args.out) / "summary.json")
    from .recording import write_loop_recording

    recorded = _record(
        args,
        lambda path: write_loop_recording(
            result,
            path,
            axis=scenario.axis,
            dt=scenario.plant.dt,
            limits=scenario.limits,
            samples_per_cycle=cycle,
            note=stopped or "",
        ),
    )
    if args.rrd and recorded is None:
        code = code or 1
    if stopped:
        print(f"gantry-sim run: {stopped}", file=sys.stderr)
    print(
        f"{scenario.name}: {n} samples, RMS error {summary['axes'][scenario.axis]['rms_error']:.4g}"
        f"; summary in {out}" + (f"; recording in {recorded}" if recorded else "")
    )
    return code


def _bench(args: argparse.Namespace) -> int:
    import time

    from .bench import bench_all
    from .report import write_json

    t0 = time.perf_counter()
    results = bench_all()
    results["wall_time_s"] = time.perf_counter() - t0
    path = write_json(results, Path(args.out) / "bench.json")
    print(
        "controller step (us): "
        + ", ".join(f"{k} {v:.2f}" for k, v in results["controller_step_us"].items())
    )
    speedup = results["case_study_2_speedup_vs_python_control"]
    print(f"case study 2 loop vs python-control: {speedup:.0f}x")
    print(
        f"gantry: {results['gantry_realtime_factor']:.0f}x real time; ratio to the bare physics "
        f"loop {results['gantry_overhead_ratio']:.2f}, to the run's physics replayed "
        f"{results['gantry_replay_ratio']:.2f} "
        f"(bare / replayed: {results['task_physics_ratio']:.2f})"
    )
    print(f"recording overhead ratio: {results['recording_overhead_ratio']:.3f}")
    print(f"three-axis identification: {results['identify_all_wall_s']:.1f} s")
    print(f"all in {results['wall_time_s']:.0f} s; figures in {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from .model_file import BUILTIN_MODELS
    from .scenario import BUILTIN_SCENARIOS

    parser = argparse.ArgumentParser(
        prog="gantry-sim",
        description="Repetitive control of a gantry robot: design, reproduce the paper.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="a headless gantry run, with an optional rerun recording")
    p.add_argument(
        "scenario",
        help="scenario file (TOML) or built-in scenario: " + ", ".join(BUILTIN_SCENARIOS),
    )
    p.add_argument("--out", default="runs/latest", help="output directory (summary.json)")
    p.add_argument("--rrd", help="write a rerun recording to this file")
    p.add_argument("--seed", type=int, help="seed of the sensor noise (default: the scenario's)")
    p.add_argument("--cycles", type=int, help="number of 2 s cycles (default: the scenario's)")
    p.add_argument(
        "--controller",
        action="append",
        default=[],
        metavar="AXIS=KIND",
        help="controller of an axis (repeatable): nmss (default), nmss-paper, "
        "minimal, pid, plugin-rc",
    )
    p.add_argument(
        "--switch",
        action="append",
        default=[],
        metavar="AXIS=KIND@SECONDS",
        help="hand an axis over to another controller during the run, bumpless (repeatable)",
    )
    p.add_argument(
        "--spawn", action="store_true", help="open the recording in the rerun viewer afterwards"
    )
    p.set_defaults(func=_run)

    p = sub.add_parser("design", help="design a controller from a model file and print JSON")
    p.add_argument(
        "model",
        help="model file (TOML with [plant], [internal_model], [design]) or a built-in model: "
        + ", ".join(BUILTIN_MODELS),
    )
    p.add_argument(
        "--variant",
        choices=("exact", "paper"),
        default="exact",
        help="NMSS realization: exact separation (default) or literal as printed",
    )
    p.add_argument(
        "--controller",
        choices=("nmss", "minimal"),
        default="nmss",
        help="NMSS disturbance-observer RC (default) or the minimal-realization one",
    )
    p.set_defaults(func=_design)

    p = sub.add_parser("identify", help="frequency-response tests and model fit of the axes")
    p.add_argument("--axis", choices=("x", "y", "z", "all"), default="all")
    p.add_argument("--out", required=True, help="output directory (DIR/<axis>/frf.csv, model.json)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise (default 0)")
    p.set_defaults(func=_identify)

    p = sub.add_parser("bench", help="run every benchmark and write DIR/bench.json")
    p.add_argument("--out", required=True, help="output directory (bench.json)")
    p.set_defaults(func=_bench)

    p = sub.add_parser("reproduce", help="reproduce a case study of the paper")
    p.add_argument("case", choices=("case-study-1", "case-study-2", "all"))
    p.add_argument("--out", required=True, help="output directory (metrics.json)")
    p.add_argument("--seed", type=int, default=0, help="seed of the output noise (default 0)")
    p.set_defaults(func=_reproduce)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
