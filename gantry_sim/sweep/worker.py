"""Running a sweep's cases: what each worker process holds and does.

A worker holds one :class:`CaseRunner` per sweep: the compiled MJCF (one
:class:`gantry_sim.rig.physics.GantryPhysics`), each grid point's scenario and plan, and each
distinct controller, designed once and reset between cases. A case restores the physics'
nominal parameters, sets its draws (the compiled model's parameters on the physics, the rest on
the scenario), builds its environment around the reused physics and controllers, runs it and
returns its row of :mod:`gantry_sim.sweep.results`. A case that raises or diverges returns a
row with its status and message; nothing it does reaches the next case.

The same functions serve the local process pool (:func:`pool_init`, :func:`pool_case`) and
Dask workers (:func:`dask_case`).
"""

from __future__ import annotations

import os
import signal
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from controllers import NonFiniteCommandError, NonFiniteMeasurementError
from controllers.threads import single_threaded

from ..design.kinds import build_controller, build_plugin, is_builtin
from ..design.names import DEFAULT_MODEL
from ..drives import DEFAULT_DRIVE
from ..identification.sine_test import identify_axes
from ..identification.store import save_identified, shipped_orders
from ..output.rundir import SignalInterrupt
from ..output.statistics import RunStatistics
from ..rig.engine import run_env
from ..rig.env import DriveInputError, GantryEnv
from ..rig.mjcf import AXES, drive_scene
from ..rig.physics import GantryPhysics, PhysicsDivergence
from ..rig.run import RUN_FAULTS, fault_message
from ..rig.servo import drive_figures
from ..runs.gantry import (
    GantryPlan,
    build_env,
    controller_settings,
    controllers_as_run,
    plan_gantry,
)
from .results import FIGURES, case_row
from .spec import PHYSICS_PARAMETERS, SweepSpec, apply_scenario_parameters

__all__ = [
    "CaseRunner",
    "PreparedCase",
    "dask_case",
    "pool_case",
    "pool_init",
    "runner_for",
]

DIVERGED = (PhysicsDivergence, DriveInputError, NonFiniteMeasurementError, NonFiniteCommandError)
_MESSAGE_CHARS = 500


@dataclass
class PreparedCase:
    """A case ready to run: its plan (the scenario with its draws, its seed) and environment
    (the physics with its parameters set)."""

    index: int
    plan: GantryPlan
    env: GantryEnv
    draws: dict
    values: dict


class CaseRunner:
    """Runs the cases of one sweep in this process, reusing the physics and the controllers."""

    def __init__(self, spec: SweepSpec) -> None:
        self.spec = spec
        # The scenario's drives: the servo's MJCF for a servo scenario (the sweep's points
        # share its [rig] drive).
        drive = getattr(spec.point_scenario(0), "drive", DEFAULT_DRIVE)
        self.physics = GantryPhysics(drive_scene(drive))
        self._points: dict[int, GantryPlan] = {}
        self._designs: dict[tuple, object] = {}  # controller or the exception its design raised

    # -- a case's set-up --------------------------------------------------------------------
    def _plan(self, point: int) -> GantryPlan:
        plan = self._points.get(point)
        if plan is None:
            plan = plan_gantry(self.spec.point_scenario(point), cycles=self.spec.cycles)
            self._points[point] = plan
        return plan

    def _controller(
        self, plan: GantryPlan, axis: str, kind: str, switch: int | None, directory=None
    ):
        """The controller of ``kind`` for ``axis`` with the scenario's settings (as
        ``gantry-sim run`` builds it), designed once per distinct setting and switch."""
        model, options = controller_settings(plan, axis, kind, switch)
        if directory is not None:  # designed from this case's re-identified models
            return self._design(kind, axis, DEFAULT_MODEL, options, directory)
        key = (axis, kind, model, tuple(sorted((k, repr(v)) for k, v in options.items())), switch)
        made = self._designs.get(key)
        if made is None:
            try:
                made = self._design(kind, axis, model, options, None)
            except Exception as exc:
                made = exc
            self._designs[key] = made
        if isinstance(made, Exception):
            raise made
        return made

    @staticmethod
    def _design(kind, axis, model, options, directory):
        if not is_builtin(kind):
            return build_plugin(kind, axis, model=model, directory=directory, params=options)
        return build_controller(kind, axis, model=model, directory=directory, **options)

    def prepare(self, index: int, *, physics: GantryPhysics | None = None) -> PreparedCase:
        """Case ``index`` set up: the physics' parameters set from its draws, the scenario
        changed by the rest, its controllers (reused, or designed from the re-identified
        rig), its environment. ``physics`` (default this runner's) is the one to use."""
        spec = self.spec
        case = spec.case(index)
        ph = physics or self.physics
        ph.restore_rig_parameters()
        base = self._plan(case.point)
        relative = {name: d.relative for name, d in spec.parameters}
        for name, value in case.draws.items():
            if name in PHYSICS_PARAMETERS:
                if relative[name]:
                    ph.scale_rig_parameter(name, value)
                else:
                    ph.set_rig_parameter(name, value)
        scenario = apply_scenario_parameters(base.scenario, case.draws, spec)
        plan = replace(base, scenario=scenario, seed=case.run_seed)
        if spec.design == "reidentified":
            with tempfile.TemporaryDirectory(prefix="gantry-sweep-") as tmp:
                # On the servo drives, at the shipped models' orders (the models the nominal
                # designs come from); on the ideal-damper drives, the orders their data support.
                orders = shipped_orders() if ph.servo else None
                # One thread: the sweep runs a case per CPU already (the same bits anyway).
                found = identify_axes(
                    AXES, orders=orders, physics=ph, rig=scenario.rig, compare=False, threads=1
                )
                for a in AXES:
                    save_identified(found[a], Path(tmp) / a)
                env = self._env(plan, ph, directory=Path(tmp))
        else:
            env = self._env(plan, ph)
        return PreparedCase(index, plan, env, case.draws, case.values)

    def _env(self, plan: GantryPlan, physics: GantryPhysics, directory=None) -> GantryEnv:
        def design(axis, kind, switch):
            return self._controller(plan, axis, kind, switch, directory)

        return build_env(plan, design=design, physics=physics)

    # -- a case -----------------------------------------------------------------------------
    def run(self, index: int) -> tuple[dict, dict]:
        """Run case ``index``: its row (:func:`gantry_sim.sweep.results.case_row`) and its
        timings (``setup_s``, ``loop_s`` the simulation, ``wall_s`` all of it)."""
        t0 = time.perf_counter()
        spec = self.spec
        case = spec.case(index)
        timings = {"setup_s": 0.0, "loop_s": 0.0}
        figures: dict = {}
        driven: dict = {}  # what drove each axis at the end (results.CONTROLLER_COLUMNS)
        try:
            prepared = self.prepare(index)
            t1 = time.perf_counter()
            timings["setup_s"] = t1 - t0
            for a, c in controllers_as_run(prepared.plan)[-1].items():
                driven[f"kind_{a}"], driven[f"feedforward_{a}"] = c["kind"], c["feedforward"]
            figures = simulate(prepared.env, prepared.plan.steps)
            timings["loop_s"] = time.perf_counter() - t1
            status, message = "ok", ""
            if not all(np.isfinite(v) for k, v in figures.items() if k in FIGURES):
                status, message = "diverged", "a figure of the run is not finite"
        except CaseFault as exc:
            status, message = exc.status, _message(exc)
        except DIVERGED as exc:
            status, message = "diverged", _message(exc)
        except (Exception, SystemExit, KeyboardInterrupt) as exc:
            # User code's (a plug-in's sys.exit, its own KeyboardInterrupt): the case's row.
            # A signal's interrupt stops the sweep (the pool's workers ignore SIGINT).
            if isinstance(exc, SignalInterrupt):
                raise
            status, message = "error", _message(exc)
        finally:
            self.physics.restore_rig_parameters()
        wall = time.perf_counter() - t0
        timings["wall_s"] = wall
        figures = {**(figures if status == "ok" else {}), **driven}
        row = case_row(spec, case, status, figures, wall, message)
        return row, timings


def _message(exc: BaseException) -> str:
    plain = isinstance(exc, (CaseFault, *DIVERGED))
    text = str(exc) if plain else f"{type(exc).__name__}: {exc}"
    text = " ".join(text.split())
    return text if len(text) <= _MESSAGE_CHARS else text[: _MESSAGE_CHARS - 3] + "..."


class CaseFault(Exception):
    """A case's run stopped: its status (``diverged``, ``error``) and message."""

    def __init__(self, status: str, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


def _fault_text(exc: BaseException, t: float) -> str:
    if isinstance(exc, RUN_FAULTS):
        return fault_message(exc, t)
    return f"{type(exc).__name__} at t = {t:.2f} s: {exc}"


def simulate(env: GantryEnv, steps: int) -> dict:
    """Reset ``env``, step it ``steps`` control periods through the run engine
    (:func:`gantry_sim.rig.engine.run_env`, the figures computed as it goes) and return the
    case's figures (see :data:`gantry_sim.sweep.results.FIGURES`) and the task's counts. A
    fault raises :class:`CaseFault`; one in the environment's reset is raised as it is."""
    stats = RunStatistics()
    run = run_env(env, steps, [stats], faults=(Exception,), fault_text=_fault_text)
    if run.fault is not None:
        if run.reset_failed:
            raise run.fault
        status = "diverged" if isinstance(run.fault, DIVERGED) else "error"
        raise CaseFault(status, run.stopped) from run.fault
    out: dict = {}
    for a, s in stats.axes.items():
        out[f"last_cycle_rms_error_{a}"] = s.last_cycle_rms()
        out[f"max_abs_error_{a}"] = s.max_abs_error
        out[f"max_abs_command_{a}"] = s.max_abs_command
        out[f"saturated_fraction_{a}"] = float(s.saturated) / s.samples
    c = env.counts
    out.update(
        parts_arrived=c.arrived, parts_picked=c.picked, parts_placed=c.placed, parts_missed=c.missed
    )
    if env.physics.servo:  # the motor forces since the reset (results.DRIVE_FIGURES)
        ph = env.physics
        for a, fig in drive_figures(ph.take_drive_stats(), ratings=ph.drive_ratings()).items():
            for name in ("peak_force_n", "rms_force_n", "at_limit_fraction", "continuous_use"):
                out[f"{name}_{a}"] = fig[name]
    return out


# --- The process pool's workers ---------------------------------------------------------------

_RUNNERS: dict[str, CaseRunner] = {}
_CASE_LOCK = threading.Lock()
_SPEC: list[SweepSpec] = []


def runner_for(spec: SweepSpec) -> CaseRunner:
    """This process's runner of ``spec`` (one sweep's at a time)."""
    runner = _RUNNERS.get(spec.digest)
    if runner is None:
        _RUNNERS.clear()
        runner = _RUNNERS[spec.digest] = CaseRunner(spec)
    return runner


def pool_init(spec: SweepSpec, sys_path: list[str], cwd: str) -> None:
    """A pool worker's start: SIGINT is the parent's to handle (a terminal's Ctrl-C reaches
    the whole process group), the worker dies with the forkserver and so with the sweep
    (:mod:`gantry_sim.sweep.lifeline`), the parent's import path and directory."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    lifeline = sys.modules.get("gantry_sim.sweep.lifeline")
    if lifeline is not None:  # forked from the forkserver: die with it (and so the sweep)
        lifeline.die_with_parent(lifeline.FORKSERVER_PID)
    for p in reversed(sys_path):
        if p not in sys.path:
            sys.path.insert(0, p)
    try:
        os.chdir(cwd)
    except OSError:
        pass
    _SPEC[:] = [spec]


def pool_case(index: int) -> tuple[dict, dict]:
    """One case in a pool worker (the runner is built by the first case, whose set-up time
    counts it)."""
    try:
        runner = runner_for(_SPEC[0])
    except Exception as exc:
        spec = _SPEC[0]
        row = case_row(spec, spec.case(index), "error", {}, 0.0, _message(exc))
        return row, {"setup_s": 0.0, "loop_s": 0.0, "wall_s": 0.0}
    with single_threaded(scipy=False):
        return runner.run(index)


def dask_case(spec: SweepSpec, index: int, paths: list[str] | None = None) -> tuple[dict, dict]:
    """One case on a Dask worker: the same as :func:`pool_case`; ``paths`` (a local
    cluster's) are put on the import path first."""
    for p in reversed(paths or ()):
        if p not in sys.path:
            sys.path.insert(0, p)
    # A Dask worker may run several tasks at once in threads (``dask worker`` starts one per
    # core unless told --nthreads 1): the process's one runner (one compiled model, reused
    # controllers) takes one case at a time.
    with _CASE_LOCK, single_threaded(scipy=False):
        try:
            runner = runner_for(spec)
        except Exception as exc:
            row = case_row(spec, spec.case(index), "error", {}, 0.0, _message(exc))
            return row, {"setup_s": 0.0, "loop_s": 0.0, "wall_s": 0.0}
        return runner.run(index)
