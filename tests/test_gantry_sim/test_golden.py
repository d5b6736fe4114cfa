"""Golden runs: a restructuring of the code changes nothing (tests/data/golden, written by this
file with ``GANTRY_GOLDEN_WRITE=1``).

What is stored, and how it is compared:

- ``kernels.json``: the source of every controller step compiled by the golden runs below. A
  controller's step is straight-line Python generated from its design (controllers/kernel.py),
  with every designed coefficient (LQR and observer gains, the internal model, the history
  gains) written into it: the designed matrices, in a form that runs.
- **Designs** are compared with the stored kernels within a relative tolerance of
  ``DESIGN_RTOL`` = 1e-6, every other character exactly. The last bits of a LAPACK result
  depend on the CPU and the OpenBLAS kernel: on one AMD EPYC, the Haswell, Sandybridge and
  Nehalem kernels gave gains that differ by up to 1.2e-8 relative (Z's LQR gain, whose Riccati
  equation is the worst conditioned; X and Y 2e-13 and 1e-12), so 1e-6 leaves 80 times
  headroom, while a change of design (a weight changed by 1 %) moves the gains by 1e-3.
- **Runs** replay bit for bit: every controller is built as usual, then its step is replaced
  by the stored one whose coefficients it matches (``pinned_kernels``), so that the test
  controls every input of the loop. The run's series are then compared by their SHA-256
  digests. The summaries' figures (RMS, peaks: numpy reductions, which may sum in another
  order on a CPU with other vector units) are compared within ``FIGURE_RTOL`` = 1e-12, and
  the few computed by LAPACK from the loop (its poles and spectral radius) within
  ``ANALYSIS_RTOL`` = 1e-9 (measured spread across the three kernels above: 6e-11, Z's
  spectral radius); every string, count and flag exactly.

To write them again: ``rm tests/data/golden/*.json`` then
``GANTRY_GOLDEN_WRITE=1 python -m pytest tests/test_gantry_sim/test_golden.py``.

The default path (``summary-default-pick-and-place-cycles-3.json``: designed afresh, the C
kernels, the servo drives with the rig's effects and the sensor noise) is compared field by
field too, its floats within ``DEFAULT_RTOL`` = 1e-9 (its designs are LAPACK's, not pinned).

Every field of each summary is compared (the wall-clock figures aside). The runs are those
of the scenarios as they are built in: ``pick-and-place-ideal``, ``disturbance-rejection``
(the ideal plant, with its input disturbances and payload) and a switch to a PID on X.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest

from controllers import kernel as kernel_module
from gantry_sim.cli import main

GOLDEN = Path(__file__).resolve().parent.parent / "data" / "golden"
WRITE = os.environ.get("GANTRY_GOLDEN_WRITE") == "1"
DESIGN_RTOL = 1e-6
ANALYSIS_RTOL = 1e-9
FIGURE_RTOL = 1e-12
FIELDS = (
    "reference",
    "measurement",
    "error",
    "command",
    "applied",
    "disturbance_estimate",
    "u_tilde",
    "saturated",
    "fault",
    "disturbance",
)
# Summary figures computed by LAPACK from the loop, compared within ANALYSIS_RTOL.
ANALYSIS_KEYS = ("spectral_radius", "poles")
# Wall-clock figures, different at every run.
WALL_KEYS = ("wall_time_s", "realtime_factor", "setup_s", "loop_s")

_NUMBER = re.compile(r"(?<![\w.])-?(?:\d+\.\d*(?:e[-+]?\d+)?|\d+e[-+]?\d+|inf|nan)(?![\w.])")


def _split(source: str) -> tuple[str, list[float]]:
    """A kernel's source as its skeleton (each float literal replaced by ``#``) and its
    coefficients."""
    return _NUMBER.sub("#", source), [float(x) for x in _NUMBER.findall(source)]


def _distance(source: str, golden: str) -> float:
    """The largest difference between the coefficients of two kernels of the same skeleton,
    relative to the larger of each pair (near-zero coefficients relative to the kernel's
    largest); ``inf`` when the skeletons differ."""
    skeleton, ours = _split(source)
    golden_skeleton, theirs = _split(golden)
    if skeleton != golden_skeleton:
        return math.inf
    a, b = np.array(ours), np.array(theirs)
    scale = np.maximum(np.maximum(np.abs(a), np.abs(b)), 1e-9 * np.max(np.abs(a), initial=1.0))
    return float(np.max(np.abs(a - b) / scale, initial=0.0))


def _golden_kernels() -> list[str]:
    return json.loads((GOLDEN / "kernels.json").read_text())["kernels"]


class KernelPins:
    """Replaces each compiled controller step, and each fused closed loop of the paper's
    case studies (controllers.simulation), by the golden one it matches within DESIGN_RTOL;
    records what it compiled (or, when writing, only collects the sources)."""

    def __init__(self, golden: list[str] | None) -> None:
        self.golden = golden
        self.compiled: list[str] = []
        self.unmatched: list[tuple[str, float]] = []

    def _pinned(self, source: str, compiled, recompile):
        self.compiled.append(source)
        if self.golden is None:
            return source, compiled
        best = min(self.golden, key=lambda g: _distance(source, g))
        distance = _distance(source, best)
        if distance > DESIGN_RTOL:
            self.unmatched.append((source, distance))
            return source, compiled
        return best, recompile(best)

    def step(self, spec, internals_type, label):
        source, step = kernel_module.compile_step(spec, internals_type, label)
        namespace = kernel_module.step_namespace(internals_type)
        return self._pinned(
            source,
            step,
            lambda s: kernel_module.compile_source(s, "kernel", label, dict(namespace)),
        )

    def loop(self, controller, plant, label):
        source, run = kernel_module.compile_loop(controller, plant, label)
        return self._pinned(
            source, run, lambda s: kernel_module.compile_source(s, "run", label, {})
        )

    def check(self) -> None:
        for source, distance in self.unmatched:
            head = source.splitlines()[1][:100]
            pytest.fail(
                f"a controller's design differs from every golden kernel by {distance:.3g} "
                f"relative (tolerance {DESIGN_RTOL}); its state: {head} ..."
            )


@pytest.fixture
def pinned_kernels(monkeypatch):
    import controllers.base
    import controllers.simulation

    pins = KernelPins(None if WRITE else _golden_kernels())
    monkeypatch.setattr(controllers.base, "compile_step", pins.step)
    monkeypatch.setattr(controllers.simulation, "compile_loop", pins.loop)
    yield pins
    if WRITE:
        path = GOLDEN / "kernels.json"
        known = json.loads(path.read_text())["kernels"] if path.exists() else []
        merged = sorted(set(known) | set(pins.compiled))
        path.write_text(json.dumps({"kernels": merged}, indent=0) + "\n")
    else:
        pins.check()


def _digest(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def _gantry_fingerprint(run) -> dict:
    return {
        "samples": int(run.time.size),
        "time": _digest(run.time),
        "axes": {
            a: {f: _digest(getattr(s, f)) for f in FIELDS} for a, s in sorted(run.axes.items())
        },
        "events": [[e.time, e.kind, e.part] for e in run.events],
        "switches": [[s.axis, s.time, s.name, s.command_jump] for s in run.switches],
        "scene_position": _digest(np.asarray(run.scene["position"])),
    }


def _runs():
    from gantry_sim import build_controller, default_controllers, run_gantry
    from gantry_sim.config import load_scenario
    from gantry_sim.rig import Switch

    pick = load_scenario("pick-and-place-ideal")
    dist = load_scenario("disturbance-rejection")
    assert pick.rig == dist.rig  # both the ideal plant, as built in
    return {
        "pick-and-place": run_gantry(default_controllers(), cycles=30, seed=0, rig=pick.rig),
        "disturbance-rejection": run_gantry(
            default_controllers(),
            cycles=dist.cycles,
            seed=dist.seed,
            disturbances=dist.disturbances,
            payload=dist.payload,
            rig=dist.rig,
        ),
        "switch-x-pid": run_gantry(
            default_controllers(),
            cycles=7,
            seed=3,
            switches=[
                Switch("x", 11.0, build_controller("pid", "x"), name="nmss -> pid", kind="pid")
            ],
            rig=pick.rig,
        ),
    }


def _summary(tmp_path: Path, *args) -> dict:
    out = tmp_path / "out"
    assert main(["run", *args, "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    for key in WALL_KEYS:
        summary.pop(key)
    recording = summary.get("recording")
    if isinstance(recording, dict):
        recording.pop("path", None)
    return summary


def _assert_same(got, want, where: str = "summary") -> None:
    """``got`` equals ``want``: floats within FIGURE_RTOL, the LAPACK figures (ANALYSIS_KEYS)
    within ANALYSIS_RTOL, everything else exactly."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and sorted(got) == sorted(want), (
            f"{where}: keys {sorted(got) if isinstance(got, dict) else got} != {sorted(want)}"
        )
        for k in want:
            sub = f"{where}.{k}"
            if k in ANALYSIS_KEYS:
                np.testing.assert_allclose(
                    np.asarray(got[k], dtype=float),
                    np.asarray(want[k], dtype=float),
                    rtol=ANALYSIS_RTOL,
                    atol=0,
                    err_msg=sub,
                )
            else:
                _assert_same(got[k], want[k], sub)
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), f"{where}: {got} != {want}"
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            _assert_same(g, w, f"{where}[{i}]")
    elif isinstance(want, float):  # a numpy reduction (RMS, peak) or a time
        assert isinstance(got, float), f"{where}: {got!r} is not a float"
        assert got == pytest.approx(want, rel=FIGURE_RTOL, abs=0), f"{where}: {got!r} != {want!r}"
    else:
        assert got == want, f"{where}: {got!r} != {want!r}"


def _compare(name: str, value: dict) -> None:
    path = GOLDEN / f"{name}.json"
    if WRITE:
        path.write_text(json.dumps(value, indent=1, sort_keys=True) + "\n")
    _assert_same(value, json.loads(path.read_text()), name)


def test_designs_match_the_golden_kernels_within_tolerance(pinned_kernels):
    from gantry_sim import build_controller, default_controllers

    built = [*default_controllers().values(), build_controller("pid", "x")]
    built.append(build_controller("minimal", "y"))
    if WRITE:
        return
    golden = _golden_kernels()
    for c in built:
        distance = min(_distance(c.kernel_source, g) for g in golden)
        assert distance <= DESIGN_RTOL, (
            f"{type(c).__name__}: {distance:.3g} relative from the nearest golden kernel"
        )


def test_a_changed_design_is_caught():
    # The comparison can fail: a gain 1e-5 off, or one coefficient more, is not a match.
    from gantry_sim import default_controllers

    source = default_controllers()["x"].kernel_source
    _, values = _split(source)
    assert len(values) > 50
    bumped = _NUMBER.sub(lambda m: repr(float(m.group()) * (1 + 1e-5)), source, count=3)
    assert _distance(bumped, source) == pytest.approx(1e-5, rel=1e-4)
    assert _distance(source + "    x = 1.5\n", source) == math.inf


def test_gantry_runs_replay_the_golden_series_bit_for_bit(pinned_kernels):
    for name, run in _runs().items():
        _compare(f"run-{name}", _gantry_fingerprint(run))


@pytest.mark.parametrize(
    "args",
    [
        ("pick-and-place-ideal", "--cycles", "5"),
        ("disturbance-rejection", "--cycles", "3", "--switch", "y=minimal@2.5"),
        ("case-study-2",),
        ("case-study-1", "--controller", "x=minimal"),
    ],
    ids=["pick-and-place", "disturbance-switch", "case-study-2", "case-study-1-minimal"],
)
def test_run_summaries_match_the_golden_summaries(tmp_path, pinned_kernels, args):
    summary = _summary(tmp_path, *args)
    _compare("summary-" + "-".join(a.strip("-").replace("=", "_") for a in args), summary)


# The default path as a user runs it: designed afresh (no design cache), the C kernels, the
# servo drives with every effect of the rig, the sensor noise. Its designs are LAPACK's, so
# it is not replayed bit for bit; every figure of its summary is compared within
# DEFAULT_RTOL. Measured spread across the Haswell, Sandybridge and Nehalem OpenBLAS kernels
# on one CPU: 4e-13 relative (Z's largest command), so 1e-9 leaves 2400 times headroom,
# while a change of the physics, a drive or a design moves them by far more.
DEFAULT_RTOL = 1e-9


def _assert_close(got, want, where: str = "summary") -> None:
    """``got`` equals ``want``: floats within DEFAULT_RTOL, everything else exactly."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and sorted(got) == sorted(want), (
            f"{where}: keys {sorted(got) if isinstance(got, dict) else got} != {sorted(want)}"
        )
        for k in want:
            _assert_close(got[k], want[k], f"{where}.{k}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), f"{where}: {got} != {want}"
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            _assert_close(g, w, f"{where}[{i}]")
    elif isinstance(want, float) and not isinstance(want, bool):
        assert isinstance(got, float) and got == pytest.approx(want, rel=DEFAULT_RTOL, abs=0), (
            f"{where}: {got!r} != {want!r}"
        )
    else:
        assert got == want, f"{where}: {got!r} != {want!r}"


def test_the_default_run_matches_its_golden_summary(tmp_path, monkeypatch):
    from controllers.kernel import kernel_backend
    from gantry_sim.rig.native import physics_backend

    monkeypatch.setenv("GANTRY_NO_CACHE", "1")
    monkeypatch.delenv("GANTRY_KERNELS", raising=False)
    monkeypatch.delenv("GANTRY_PHYSICS", raising=False)
    assert kernel_backend() == "c" and physics_backend() == "native"
    summary = _summary(tmp_path, "pick-and-place", "--cycles", "3")
    assert summary["drive"] == "servo"
    assert any(r["ripple_n"] > 0 and r["coulomb_n"] > 0 for r in summary["rig"].values())
    path = GOLDEN / "summary-default-pick-and-place-cycles-3.json"
    if WRITE:
        path.write_text(json.dumps(summary, indent=1, sort_keys=True) + "\n")
    _assert_close(summary, json.loads(path.read_text()), "default")
