"""``gantry-sim analyze``: its figures checked against runs of the rig (ideal plant, noise
off), the MJCF's linearization against the MJCF stepped, the command's files and errors."""

import dataclasses
import json
import math
import os
import time

import numpy as np
import pytest

from controllers import VariablePeriodNMSS
from controllers.analysis import loop_shapes
from gantry_sim.cli import main
from gantry_sim.config.scenario import load_scenario
from gantry_sim.design.kinds import build_controller, design_model
from gantry_sim.identification.linearize import axis_control_model
from gantry_sim.rig.axis_rig import IDEAL
from gantry_sim.rig.effects import Effect
from gantry_sim.rig.env import GantryEnv
from gantry_sim.rig.mjcf import AXES
from gantry_sim.rig.physics import GantryPhysics
from gantry_sim.rig.servo import quantize
from gantry_sim.rig.task import TaskSpec
from gantry_sim.runs.analysis import ANALYSIS_KEYS, analyse_loop_report, analyse_source
from gantry_sim.runs.gantry import build_env, plan_gantry
from tests.figures import assert_drawn
from tests.test_controllers.independent_margins import loop_response

TASK = TaskSpec()
N = TASK.samples_per_cycle
DT = TASK.control_dt


@pytest.fixture(scope="module")
def ideal_analysis():
    """The analysis of pick-and-place-ideal, as the command makes it."""
    return analyse_source("pick-and-place-ideal")


@pytest.fixture(scope="module")
def controllers():
    return {a: build_controller("nmss", a) for a in AXES}


# --- The MJCF's linearization --------------------------------------------------------------


@pytest.mark.parametrize("axis", AXES)
def test_the_control_period_model_is_the_mjcf_stepped(axis):
    """The MJCF's own response to a drive pulse held for one control period, read at the
    start of each period as the environment reads it, is the model's C A^k B."""
    physics = GantryPhysics()
    for a in AXES:
        physics.set_axis_rig(a, IDEAL[a])
    A, B, C = axis_control_model(axis, DT, physics)
    physics.reset()
    n = physics.substeps(DT)
    # A whole number of the servo drive's DAC codes (0.05 V is not one: 163.84 codes), so that
    # the pulse the MJCF takes is the one the model is given; small enough that the loop's
    # proportional force (Y's 3205 N/V: 160 N) stays under the peak rating (Y's 300 N), where
    # the drive is linear.
    volts = quantize(0.05)
    y = []
    for k in range(60):
        physics.set_drive(axis, volts if k == 0 else 0.0)
        physics.step(n)
        y.append(physics.position(axis) / volts)
    predicted = [(C @ np.linalg.matrix_power(A, k) @ B)[0, 0] for k in range(60)]
    np.testing.assert_allclose(y, predicted, rtol=0, atol=1e-4 * np.max(np.abs(predicted)))


def test_a_coupled_axis_is_refused():
    from gantry_sim.identification.linearize import axis_state_space

    with pytest.raises(ValueError, match="axis 'w' is unknown"):
        axis_state_space("w", GantryPhysics())


# --- S against a run: a sinusoid injected at the sensors -----------------------------------


def db(x):
    return 20 * np.log10(x)


class SensorSine(Effect):
    """Adds ``amplitude`` sin(2 pi f t) to every axis's measurement: an output disturbance
    as the controllers see it (the error they measure responds to it by S)."""

    def __init__(self, amplitude: float, freq_hz: float) -> None:
        self.amplitude, self.freq_hz = amplitude, freq_hz

    def measure(self, j: int, k: int, value: float) -> float:
        return value + self.amplitude * math.sin(2 * math.pi * self.freq_hz * k * DT)


def _measured_errors(controllers, effects, steps):
    env = GantryEnv(controllers, task=TASK, noise_std=0.0, rig=IDEAL, effects=effects)
    env.reset()
    e = {a: np.empty(steps) for a in AXES}
    for k in range(steps):
        s = env.step()
        for a in AXES:
            e[a][k] = s.axes[a].controller_error
    return e


@pytest.mark.parametrize("freq_hz", [1.25, 7.25])  # between harmonics 2 and 3; past the 10th
def test_sensitivity_at_two_frequencies_off_the_harmonics_is_the_runs(freq_hz, controllers):
    """The run's measured error with a 20 um sinusoid added to the sensors, less the same
    run without it (the rest of the error, the same in both, cancels): its amplitude at the
    sinusoid's frequency over the last 4 s (a whole number of its periods) is |S| there,
    within 1 dB of the analysis on both plants."""
    steps, window = 1000, 400
    amplitude = 20e-6
    base = _measured_errors(controllers, [], steps)
    hit = _measured_errors(controllers, [SensorSine(amplitude, freq_hz)], steps)
    k = np.arange(steps - window, steps)
    basis = np.exp(2j * np.pi * freq_hz * k * DT)
    physics = GantryPhysics()
    for a in AXES:
        physics.set_axis_rig(a, IDEAL[a])
    for a in AXES:
        d = hit[a][-window:] - base[a][-window:]
        measured = abs(2 * np.mean(d * np.conj(basis))) / amplitude
        f = np.array([freq_hz])
        model = abs(loop_shapes(design_model(a), controllers[a], f).S[0])
        mjcf = abs(loop_shapes(axis_control_model(a, DT, physics), controllers[a], f).S[0])
        assert abs(db(measured) - db(mjcf)) < 1.0, (a, db(measured), db(mjcf))
        assert abs(db(measured) - db(model)) < 1.0, (a, db(measured), db(model))


# --- Learning factors against a run ---------------------------------------------------------


@pytest.fixture(scope="module")
def ideal_run_errors():
    """pick-and-place-ideal with its sensor noise off, 10 cycles: the true error by axis."""
    scenario = dataclasses.replace(load_scenario("pick-and-place-ideal"), noise_std=0.0)
    plan = plan_gantry(scenario, cycles=10)
    env = build_env(plan)
    env.reset()
    e = {a: np.empty(plan.steps) for a in AXES}
    for k in range(plan.steps):
        s = env.step()
        for a in AXES:
            e[a][k] = s.axes[a].error
    return e


def _ratios(error, h):
    """|E_{c+1}(h)| / |E_c(h)|, E_c(h) the harmonic's Fourier coefficient in cycle c."""
    E = error.reshape(-1, N) @ np.exp(-2j * np.pi * h * np.arange(N) / N)
    return np.abs(E[1:]) / np.abs(E[:-1])


@pytest.mark.parametrize(
    ("axis", "h", "case"),
    [
        ("x", 1, "at the floor"),
        ("x", 3, "at the floor"),
        ("y", 1, "faster"),
        ("y", 3, "held"),
        ("z", 1, "bounded"),
        ("z", 3, "bounded"),
    ],
)
def test_learning_factor_is_the_runs(axis, h, case, ideal_analysis, ideal_run_errors):
    """The predicted fraction of the harmonic's error left per cycle against the ratio of
    its Fourier coefficient of the error in successive cycles of the run.

    Bounded (Z): from cycle 2 to 6 the ratio holds between 0.20 and 0.24 (a slow real pole of
    the loop, not the notch's own, dominates every harmonic), and the prediction, 0.266, is
    an upper bound within 1.35 times of it: the run learns a little faster than predicted.
    Held (Y's harmonic 3, whose notch's own pole dominates): from cycle 2 to 6 the ratio
    holds within 10 % of the prediction, 0.23. Faster (Y's harmonic 1, weighed most by Y's
    observer): the run's ratios, 0.06 to 0.12 from cycle 1 to 5, lie below the prediction of
    the dominant pole, 0.23. At the floor (X): the decay reaches the beating of several poles
    of similar size within two cycles, ratios of 0.01 to 0.06 that do not settle; the
    prediction must be at or below that floor. Cycles 1 to 6 only: after them the
    coefficients are at the run's rounding (1e-11 m)."""
    _, results = ideal_analysis
    report = {r.axis: r.report for r in results}[axis]
    predicted = next(i for i in report["harmonics"] if i["h"] == h)["learning_factor"]
    ratios = _ratios(ideal_run_errors[axis], h)
    if case == "bounded":
        held = ratios[1:5]  # cycle 2 -> 3 ... cycle 5 -> 6
        assert np.max(held) <= predicted <= 1.35 * np.min(held), (predicted, ratios)
    elif case == "held":
        np.testing.assert_allclose(ratios[1:5], predicted, rtol=0.1)
    elif case == "faster":
        assert np.max(ratios[:4]) < predicted, (predicted, ratios)
    else:
        floor = ratios[1:6]
        assert predicted <= np.max(floor), (predicted, floor)
        assert predicted < ratios[0]  # the first cycle's decay is slower than the floor


def test_the_slow_pole_of_z_is_not_its_notches(ideal_analysis):
    """Z's learning factor comes from a real pole near 1 that dominates every harmonic:
    the notches' own poles would predict a learning factor four times smaller."""
    _, results = ideal_analysis
    z = {r.axis: r.report for r in results}["z"]
    for item in z["harmonics"][:3]:
        assert abs(item["pole"][1]) < 1e-9 and item["pole"][0] > 0.99
        assert item["own_factor"] < 0.5 * item["learning_factor"]


# --- Margins, noise gain and robust stability -----------------------------------------------


def test_reports_hold_each_figure(ideal_analysis):
    head, results = ideal_analysis
    assert head["source"] == "pick-and-place-ideal"
    for r in results:
        rep = r.report
        m = rep["margins"]
        # The modulus margin (the sensitivity peak refined) against min |1 + L| on the
        # grid, from L = -C G evaluated apart from S: at most it, and near it.
        L = r.shapes["model"].L
        on_grid = np.min(np.abs(1 + L[np.isfinite(L)]))
        assert m["modulus_margin"] <= on_grid + 1e-12
        assert m["modulus_margin"] == pytest.approx(on_grid, rel=1e-2)
        assert [i["h"] for i in rep["harmonics"]] == list(range(1, 11))
        assert all(i["notch_exact"] for i in rep["harmonics"])
        assert rep["noise_gain"]["rms_gain"] > 0
        # The two models of one rig: the noise gains within a few percent.
        assert rep["noise_gain"]["rms_gain_mjcf"] == pytest.approx(
            rep["noise_gain"]["rms_gain"], rel=0.05
        )
        rs = rep["robust_stability"]
        assert rs["margin"] > 1  # the small-gain test holds for the MJCF
        # 1/max|T| with T = L / (1 + L) from a second computation of L (numpy's solve on the
        # controller's matrices and the plant's polynomials, tests/test_controllers/
        # independent_margins.py); T = 1 at the internal model's poles, where L is infinite.
        plant = design_model(r.axis)
        theta = 2 * np.pi * r.freq_hz * plant.dt
        with np.errstate(all="ignore"):
            L2 = loop_response(plant, build_controller("nmss", r.axis))(theta)
            T2 = np.where(np.isfinite(L2), L2 / (1 + L2), 1.0)
        assert rs["uniform_tolerance"] == pytest.approx(1 / np.max(np.abs(T2)), rel=1e-9)
        # The noise shares partition part of the whole.
        assert 0 < sum(i["noise_share"] for i in rep["harmonics"]) < 1


def test_the_variable_period_nmss_at_the_period_it_follows():
    c = build_controller("nmss", "x", period="belt")
    assert isinstance(c, VariablePeriodNMSS)
    c.set_period(N / 1.03)  # the belt 3 % faster
    rep = analyse_loop_report("x", c, design_model("x"), samples_per_cycle=N).report
    grid = c.grid_period(c.grid_index)
    assert rep["period_samples"] == pytest.approx(grid)
    assert abs(grid / (N / 1.03) - 1) < 1e-3
    assert all(i["notch_exact"] for i in rep["harmonics"])  # at its own period's harmonics
    f = np.array([i["frequency_hz"] for i in rep["harmonics"]])
    assert np.all(np.abs(loop_shapes(design_model("x"), c, f).S) < 1e-8)
    # The fixed-period NMSS has no notch at those frequencies.
    fixed = build_controller("nmss", "x")
    assert np.all(np.abs(loop_shapes(design_model("x"), fixed, f[:3]).S) > 1e-3)


def test_a_belt_scenario_analyses_its_variable_period_nmss():
    _, (x,) = analyse_source("belt-speed-step", axis="x")
    assert x.report["controller"] == "VariablePeriodNMSS"
    assert x.report["period_samples"] == pytest.approx(N)


# --- The command -----------------------------------------------------------------------------


def test_analyze_writes_the_document_and_the_figures(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    out = tmp_path / "an"
    assert main(["analyze", "pick-and-place", "--axis", "z", "--out", str(out)]) == 0
    doc = json.loads((out / "analysis.json").read_text())
    z = doc["axes"]["z"]
    for key in ANALYSIS_KEYS:
        assert key in z
    assert {"modulus_margin", "modulus_margin_hz", "gain_margin_db", "delay_margin_s"} <= set(
        z["margins"]
    )
    assert {"h", "notch_db", "notch_width", "learning_factor"} <= set(z["harmonics"][0])
    assert set(doc["axes"]) == {"z"}
    for fig in doc["figures"].values():
        assert_drawn(out / fig["file"])
        assert "e = y - r" in fig["convention"] and fig["source"]
    assert "z: nmss" in capsys.readouterr().out


def test_write_analysis_draws_each_figure_of_figures_with_its_units(tmp_path, monkeypatch):
    """write_analysis, with the drawing functions recorded instead of run: by default one
    figure per entry of FIGURES into its file, the responses with their units (|G S| from an
    input disturbance in V to the error in m: m/V; |C S| from sensor noise in m to the
    command in V: V/m; L, S and T none), into a directory made with its parents; with
    figures=False, or without matplotlib, none, and the document names no file."""
    import gantry_sim.output.analysis_figures as af
    from gantry_sim.runs.analysis import FIGURES, AxisAnalysis, write_analysis

    drawn = []
    monkeypatch.setattr(af, "available", lambda: True)
    monkeypatch.setattr(
        af, "response_figure", lambda r, name, path, unit="": drawn.append((name, path, unit))
    )
    for name in ("margins", "harmonics", "noise", "robust_stability"):
        monkeypatch.setattr(
            af, f"{name}_figure", lambda r, path, name=name: drawn.append((name, path, None))
        )
    results = [AxisAnalysis("x", {"axis": "x"}, np.array([]), {"model": None})]
    head = {"source": "s", "source_kind": "model file"}
    out = tmp_path / "a" / "b"
    path, written = write_analysis(head, results, out)
    assert path == out / "analysis.json" and path.is_file()
    assert written == {name: file for name, (file, _) in FIGURES.items()}
    units = {"L": "", "S": "", "T": "", "PS": "m/V", "CS": "V/m"}
    assert sorted(drawn) == sorted(
        (name, out / file, units.get(name)) for name, (file, _) in FIGURES.items()
    )
    doc = json.loads(path.read_text())
    assert {name: fig["file"] for name, fig in doc["figures"].items()} == written
    for figures, available in ((False, True), (True, False)):
        drawn.clear()
        monkeypatch.setattr(af, "available", lambda available=available: available)
        path, written = write_analysis(head, results, tmp_path / "c", figures=figures)
        assert written == {} and drawn == []
        doc = json.loads(path.read_text())
        assert all(fig["file"] is None for fig in doc["figures"].values())


def test_design_prints_the_keys_analyze_gives_a_model_file(tmp_path, capsys):
    assert main(["design", "case-study-1-mm"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert main(["analyze", "case-study-1-mm", "--out", str(tmp_path), "--no-figures"]) == 0
    doc = json.loads((tmp_path / "analysis.json").read_text())
    for key in ANALYSIS_KEYS:
        assert printed[key] == doc["axes"]["plant"][key], key


def test_a_model_files_loop_is_analysed_unstable_too_and_at_the_period_given():
    """A model file's loop is analysed whatever its stability: the paper's NMSS of case
    study 1 is unstable (the spectral radius of the loop built apart, 1.194), and reported
    so rather than refused, with the kind asked for; --period sets the cycle analysed, the
    internal model keeping its own. The head names the model file by its path."""
    from controllers.analysis import analyse_loop
    from gantry_sim.config.builtin import DESIGN_DIR
    from gantry_sim.config.model_file import load_model_file
    from gantry_sim.design.kinds import build_model_controller

    head, (paper,) = analyse_source("case-study-1-mm", controllers=["plant=nmss-paper"])
    path = DESIGN_DIR / "case-study-1-mm.toml"
    assert head == {"source": str(path), "source_kind": "model file"}
    assert paper.report["kind"] == "nmss-paper"
    model = load_model_file("case-study-1-mm")
    apart = build_model_controller(
        "nmss-paper", model.plant, model.internal_model, allow_unstable=True
    )
    radius = analyse_loop(model.plant, apart).spectral_radius
    assert radius > 1 and not paper.report["stable"]
    assert paper.report["spectral_radius"] == pytest.approx(radius, rel=1e-12)
    _, (other,) = analyse_source("case-study-1-mm", period=31.0)
    assert other.report["period_samples"] == 31.0
    assert other.report["internal_model_period_samples"] == model.internal_model.period


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["nope"], "nope: no such file, built-in scenario or built-in model"),
        (["case-study-2", "--axis", "x"], "--axis x: scenario case-study-2 has one loop"),
        (
            ["case-study-1-mm", "--axis", "y"],
            "--axis y: a model file has one loop, 'plant'; --axis x, y, z apply to gantry "
            "scenarios\n",
        ),
        (["pick-and-place", "--controller", "x=bogus"], "'x=bogus'"),
        (["pick-and-place", "--controller", "w=pid"], "'w=pid' must be AXIS=KIND"),
        (["case-study-1-mm", "--controller", "plant=pid"], "unknown kind 'pid'"),
    ],
)
def test_bad_input_exits_2_naming_the_value(argv, message, tmp_path, capsys):
    assert main(["analyze", *argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gantry-sim analyze: ") and message in err, err
    assert "Traceback" not in err


def test_a_source_is_a_scenario_or_a_model_by_its_name_or_its_scenario_table(tmp_path):
    """source_kind's rule: a built-in scenario's name is a scenario, a built-in model's a
    model; a file with a [scenario] table is a scenario, any other TOML file a model, and one
    that is not TOML a scenario (whose loader names the file's fault); a name that is neither
    is refused, listing the built-in scenarios and models, each list joined by ", "."""
    from gantry_sim.config.builtin import DESIGN_DIR, SCENARIO_DIR, builtin_names
    from gantry_sim.runs.analysis import AnalysisError, source_kind

    scenarios, models = builtin_names(SCENARIO_DIR), builtin_names(DESIGN_DIR)
    assert scenarios and models
    assert all(source_kind(name) == "scenario" for name in scenarios)
    assert all(source_kind(name) == "model" for name in set(models) - set(scenarios))
    files = {
        "with.toml": ('[scenario]\ndescription = "d"\n', "scenario"),
        "plant.toml": ("[plant]\na = [-0.9]\nb = [0.1]\ndt = 0.01\n", "model"),
        "array.toml": ('scenario = "not a table"\n', "model"),
        "bad.toml": ("[plant\n", "scenario"),
    }
    for name, (text, kind) in files.items():
        (tmp_path / name).write_text(text)
        assert source_kind(str(tmp_path / name)) == kind, name
    with pytest.raises(AnalysisError) as info:
        source_kind("nope")
    message = str(info.value)
    assert f"built-in scenarios: {', '.join(scenarios)}; " in message
    assert message.endswith(f"built-in models: {', '.join(models)}")


def test_a_bad_scenario_file_exits_2_naming_the_key(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenario]\ncycles = 2.5\n")
    assert main(["analyze", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "scenario.cycles" in err and "whole number" in err, err


def test_a_bad_axis_exits_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["analyze", "pick-and-place", "--axis", "w", "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "invalid choice: 'w'" in capsys.readouterr().err


def test_out_that_is_a_file_exits_2(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("")
    assert main(["analyze", "case-study-2", "--out", str(f)]) == 2
    assert "is not a directory" in capsys.readouterr().err


def test_a_plugin_without_a_linear_model_exits_2(tmp_path, capsys, monkeypatch):
    from pathlib import Path

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "data" / "plugins"))
    code = main(
        [
            "analyze",
            "pick-and-place",
            "--axis",
            "x",
            "--controller",
            "x=duck_plugins:with_track",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "axis x: the controller (PluginController) has no linear model" in err, err
    # the rule: a linear model, state_space(), to analyse
    assert err.rstrip().endswith("has no linear model (state_space()) to analyse"), err


def test_at_another_belt_speed_the_fixed_notches_are_shallow_and_the_following_deep(tmp_path):
    """--period 194.17 (the belt 3 % faster): the fixed-period NMSS's notches at the new
    harmonics are |S| there (not exact); the NMSS following the belt is set to that period
    and its notches, at its grid point's period, are far deeper."""
    period = 194.17
    assert (
        main(
            [
                "analyze",
                "pick-and-place",
                "--axis",
                "x",
                "--period",
                str(period),
                "--out",
                str(tmp_path / "fixed"),
                "--no-figures",
            ]
        )
        == 0
    )
    assert (
        main(
            [
                "analyze",
                "belt-speed-step",
                "--axis",
                "x",
                "--period",
                str(period),
                "--out",
                str(tmp_path / "belt"),
                "--no-figures",
            ]
        )
        == 0
    )
    fixed = json.loads((tmp_path / "fixed" / "analysis.json").read_text())["axes"]["x"]
    belt = json.loads((tmp_path / "belt" / "analysis.json").read_text())["axes"]["x"]
    assert fixed["period_samples"] == belt["period_samples"] == period
    assert fixed["internal_model_period_samples"] == 200
    assert abs(belt["internal_model_period_samples"] / period - 1) < 5e-4  # its grid point
    f = np.array([h / (period * DT) for h in range(1, 11)])
    # S = 1 / (1 + L) at the harmonics, L computed apart from the analysis
    # (tests/test_controllers/independent_margins.py)
    L = loop_response(design_model("x"), build_controller("nmss", "x"))(2 * np.pi * f * DT)
    S = np.abs(1 / (1 + L))
    for item, s in zip(fixed["harmonics"], S, strict=True):
        assert not item["notch_exact"]
        assert item["notch_db"] == pytest.approx(db(s), abs=1e-6)
    for a, b in zip(fixed["harmonics"], belt["harmonics"], strict=True):
        assert b["notch_db"] < a["notch_db"] - 30, (a["h"], a["notch_db"], b["notch_db"])
    # 194.17 samples is not a whole number: each learning factor is the notch's own pole's
    for item in fixed["harmonics"]:
        assert item["learning_basis"].startswith("the notch's own pole"), item


@pytest.mark.parametrize(
    ("value", "message"),
    [("nan", "in ASCII decimal digits"), ("15", "must exceed twice the highest")],
)
def test_a_bad_period_exits_2(value, message, tmp_path, capsys):
    argv = ["analyze", "pick-and-place", "--period", value, "--out", str(tmp_path)]
    try:
        code = main(argv)
    except SystemExit as exc:  # refused by the parser
        code = exc.code
    assert code == 2
    assert message in capsys.readouterr().err


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
@pytest.mark.parametrize("source", ["fifo", "/dev/zero"])
def test_analyze_refuses_a_source_that_is_not_a_regular_file(tmp_path, capsys, source):
    # read as run and design read their files: a FIFO would block, /dev/zero never ends
    if source == "fifo":
        source = str(tmp_path / "fifo")
        os.mkfifo(source)
    assert main(["analyze", source, "--out", str(tmp_path / "out")]) == 2
    assert "is not a regular file" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("name", ["analysis.json", "loop_L.png"])
def test_analyze_refuses_to_overwrite_its_own_input(tmp_path, capsys, name):
    from gantry_sim.config.builtin import DESIGN_DIR

    source = tmp_path / name
    text = (DESIGN_DIR / "case-study-2.toml").read_text()
    source.write_text(text)
    assert main(["analyze", str(source), "--out", str(tmp_path)]) == 2
    assert f"is the analysis's output {name}" in capsys.readouterr().err
    assert source.read_text() == text  # untouched


def test_a_model_sampled_slower_than_every_50_s_is_analysed(tmp_path, capsys):
    # The grid starts at 0.01 Hz, above the Nyquist frequency of a 60 s sample: it starts at a
    # thousandth of the Nyquist frequency instead, and design and analyze complete.
    from gantry_sim.runs.analysis import LOW_HZ, frequency_grid

    f = frequency_grid(60.0)
    assert f[-1] == pytest.approx(0.5 / 60.0) and f[0] == pytest.approx(0.5e-3 / 60.0)
    np.testing.assert_array_equal(frequency_grid(0.01)[[0, -1]], [LOW_HZ, 50.0])  # as before
    model = tmp_path / "slow.toml"
    model.write_text(
        "[plant]\na = [-0.9]\nb = [0.1]\ndt = 60.0\n[internal_model]\nperiod = 20\n"
        "harmonics = [1]\n"
    )
    assert main(["design", str(model)]) == 0
    assert main(["analyze", str(model), "--out", str(tmp_path / "a"), "--no-figures"]) == 0
    report = json.loads((tmp_path / "a" / "analysis.json").read_text())["axes"]["plant"]
    assert report["stable"] and report["margins"]["modulus_margin"] > 0


def test_the_grid_is_logarithmic_with_a_linear_refinement_around_each_harmonic():
    """frequency_grid's rule: GRID_POINTS logarithmically spaced from LOW_HZ to the Nyquist
    frequency; with a harmonic, NOTCH_POINTS more evenly spaced over +-NOTCH_SPAN of it (the
    harmonic among them), cut at the Nyquist frequency, and no other point."""
    from gantry_sim.runs.analysis import (
        GRID_POINTS,
        LOW_HZ,
        NOTCH_POINTS,
        NOTCH_SPAN,
        frequency_grid,
    )

    nyquist = 0.5 / DT
    base = frequency_grid(DT)
    assert base.size == GRID_POINTS
    assert base[0] == LOW_HZ and base[-1] == pytest.approx(nyquist, rel=1e-12)
    ratios = base[1:] / base[:-1]  # a constant ratio: (nyquist / low)^(1 / (points - 1))
    np.testing.assert_allclose(ratios, (nyquist / LOW_HZ) ** (1 / (GRID_POINTS - 1)), rtol=1e-9)
    for f, top in ((1.0, 1.0 + NOTCH_SPAN), (48.0, nyquist / 48.0)):  # the second cut
        grid = frequency_grid(DT, [f])
        span = (grid >= f * (1 - NOTCH_SPAN) - 1e-12) & (grid <= f * top + 1e-12)
        outside = (base < f * (1 - NOTCH_SPAN)) | (base > f * top)
        np.testing.assert_array_equal(grid[~span], base[outside])  # nothing added beyond
        linear = np.linspace(f * (1 - NOTCH_SPAN), f * top, NOTCH_POINTS)
        # within the span: the logarithmic points there, the linear ones and the harmonic
        expected = np.unique(np.concatenate((base[~outside], linear, [f])))
        np.testing.assert_allclose(grid[span], expected, rtol=1e-12)
        assert f in grid
    # a span reaching below LOW_HZ, or a harmonic past the Nyquist frequency, adds nothing
    # outside [LOW_HZ, nyquist]
    for f in (1.05 * LOW_HZ, 1.2 * nyquist):
        grid = frequency_grid(DT, [f])
        assert grid[0] == LOW_HZ and grid[-1] == pytest.approx(nyquist, rel=1e-12), f


# --- The --period rule, the loop scenarios' controllers and the gantry's wiring -------------


def test_the_period_must_exceed_twice_the_highest_harmonic():
    """A cycle of ``p`` samples holds harmonics h with 2 h < p: --period must exceed twice
    the highest analysed harmonic. The NMSS of X has harmonics 1..10 (the bound is 20
    samples); a controller without harmonics of its own (the PID) the first harmonic only,
    so anything above 2 samples. The bound itself is refused, and a value that is not a
    finite number of samples is refused as such (not as below the bound)."""
    from gantry_sim.runs.analysis import AnalysisError

    nmss, plant = build_controller("nmss", "x"), design_model("x")
    with pytest.raises(AnalysisError, match=r"--period 20 must exceed twice the highest harmonic"):
        analyse_loop_report("x", nmss, plant, cycle_period=20.0)
    pid = build_controller("pid", "x")
    with pytest.raises(AnalysisError, match=r"--period 2 must exceed twice the highest harmonic"):
        analyse_loop_report("x", pid, plant, cycle_period=2.0)
    # on the gantry's task (10 harmonics analysed at its 200-sample cycle) too: a 15-sample
    # cycle holds harmonics 1 to 7 (2 h < 15), which are those analysed
    short = analyse_loop_report("x", pid, plant, samples_per_cycle=200, cycle_period=15.0)
    assert [h["h"] for h in short.report["harmonics"]] == list(range(1, 8))
    # the rule itself, at its bounds (the analysis at a 3-sample cycle takes seconds)
    from gantry_sim.runs.analysis.report import _checked_period

    assert _checked_period(3, []) == 3.0 and _checked_period(2.001, [1]) == 2.001
    assert _checked_period(20.001, range(1, 11)) == 20.001
    for value, harmonics in ((2, []), (2, [1]), (20, range(1, 11))):
        with pytest.raises(AnalysisError, match=f"--period {value} must exceed twice"):
            _checked_period(value, harmonics)
    for bad in (math.nan, math.inf, True, "200"):
        with pytest.raises(AnalysisError, match="must be a finite number of samples"):
            analyse_loop_report("x", nmss, plant, cycle_period=bad)


def test_the_period_bound_of_a_variable_period_nmss_is_its_own_harmonics():
    """A variable-period NMSS (the belt's) embeds harmonics 1..10 without an internal model
    of a fixed period: --period must exceed 20 samples for it too, refused by the analysis
    (naming the bound) before the controller is set to follow it; and a controller without
    harmonics of its own (the PID) takes any cycle above 2 samples, 3.5 (one harmonic)
    among them."""
    from gantry_sim.runs.analysis import AnalysisError

    belt, plant = build_controller("nmss", "x", period="belt"), design_model("x")
    message = r"^--period 15 must exceed twice the highest harmonic \(20 samples\)$"
    with pytest.raises(AnalysisError, match=message):
        analyse_loop_report("x", belt, plant, cycle_period=15.0)
    short = analyse_loop_report("x", build_controller("pid", "x"), plant, cycle_period=3.5)
    assert short.report["period_samples"] == 3.5
    assert [h["h"] for h in short.report["harmonics"]] == [1]  # 2 h < 3.5


def test_a_plug_in_rcs_cycle_is_its_own_period():
    """A plug-in repetitive controller has no internal model but a period of its own: its
    cycle is that period, not the task's, with the harmonics that cycle holds (2 h < N), and
    that period is the report's internal-model period; given a cycle, it is analysed there
    with the first ten harmonics of it that fit; a PID, with no period of its own, at the
    task's cycle."""
    from controllers.plugin_rc import PlugInRepetitiveController
    from gantry_sim.runs.analysis.report import _cycle

    rc = PlugInRepetitiveController(build_controller("pid", "x"), period=20, gain=0.1)
    assert _cycle(rc, N, None) == (20.0, list(range(1, 10)), 20.0)
    assert _cycle(rc, N, 30.0) == (30.0, list(range(1, 11)), 20.0)
    # a PID's harmonics are those of the task's cycle below the Nyquist frequency: 2 h < N
    assert _cycle(build_controller("pid", "x"), 20, None) == (20.0, list(range(1, 10)), None)


_WEIGHTED_DESIGN = (
    "state_weight = 3.0\ninput_weight = 0.5\nobserver_state_weight = 2.0\n"
    "observer_input_weight = 0.3\n"
)


def test_a_loop_scenario_is_analysed_as_the_model_file_of_its_plant(tmp_path):
    """A transfer-function scenario's loop is its controller, designed with the scenario's
    own weights, around its plant: the margins, noise gain and spectral radius are those of
    the model file of the same plant, internal model and weights (gantry-sim design's
    route), and not those of the default weights. Its cycle is the scenario's
    cycle_samples (an internal model of DC alone has no period of its own): the first
    harmonics below the Nyquist rate of that cycle, no notch at any of them, each learning
    factor from the harmonic alone (a constant reference excites none)."""
    scenario = tmp_path / "weighted.toml"
    scenario.write_text(
        '[scenario]\nplant = "transfer-function"\nsteps = 600\ncycle_samples = 50\n'
        '[plant]\npaper = "case-study-2"\n'
        '[controller]\nkind = "nmss"\ninternal_model = { dc = true }\n'
        "design = { " + _WEIGHTED_DESIGN.strip().replace("\n", ", ") + " }\n"
        '[reference]\nkind = "constant"\nvalue = 1.0\n'
    )
    model = tmp_path / "weighted-model.toml"
    model.write_text(
        '[plant]\npaper = "case-study-2"\n[internal_model]\ndc = true\n[design]\n'
        + _WEIGHTED_DESIGN
    )
    head, (loop,) = analyse_source(str(scenario))
    assert head == {"source": "weighted", "source_kind": "transfer-function scenario"}
    _, (same,) = analyse_source(str(model))
    _, (default,) = analyse_source("case-study-2")  # the paper's (default) weights
    rep = loop.report
    assert rep["kind"] == "nmss" and rep["controller"] == "NMSSRepetitiveController"
    for key in ("margins", "noise_gain", "spectral_radius", "stable"):
        assert rep[key] == same.report[key], key
    assert abs(rep["spectral_radius"] - default.report["spectral_radius"]) > 1e-3
    dt = 1.0  # case study 2's sample time
    assert rep["period_samples"] == 50 and rep["cycle_hz"] == pytest.approx(1 / (50 * dt))
    assert rep["internal_model_period_samples"] is None
    assert [i["h"] for i in rep["harmonics"]] == list(range(1, 11))
    for item in rep["harmonics"]:
        assert not item["notch_exact"]
        assert item["learning_basis"] == "the dominant pole under a reference of the harmonic alone"


def test_a_loop_scenario_learns_under_its_reference_and_takes_its_overrides():
    """Case study 1 (the X axis in mm, D with the 2 s fundamental, N = 200, tracking one
    cycle of the task): the harmonic's learning factor is the one under the task's
    reference; --controller x=nmss-paper analyses the literal realization, which the
    project measures as unstable with a spectral radius of about 1.194 (analysed, not
    refused); --controller x=pid is not a model kind; --period sets the cycle analysed."""
    from gantry_sim.runs.overrides import OverrideError

    head, (loop,) = analyse_source("case-study-1")
    assert head == {"source": "case-study-1", "source_kind": "transfer-function scenario"}
    rep = loop.report
    assert rep["kind"] == "nmss" and rep["stable"]
    assert rep["period_samples"] == 200 and rep["cycle_hz"] == pytest.approx(0.5)
    (item,) = rep["harmonics"]
    assert item["h"] == 1 and item["notch_exact"]
    assert item["learning_basis"] == "the dominant pole under the task's reference"
    _, (paper,) = analyse_source("case-study-1", controllers=["x=nmss-paper"])
    assert paper.report["kind"] == "nmss-paper"
    assert not paper.report["stable"]
    assert paper.report["spectral_radius"] == pytest.approx(1.194, abs=1e-3)
    # an unstable loop has no finite noise gain (the H2 norm of T is infinite): none, and
    # no share of it
    assert paper.report["noise_gain"]["rms_gain"] is None
    assert all(i["noise_share"] is None for i in paper.report["harmonics"])
    assert loop.axis == rep["axis"] == "x"  # the scenario's loop, by its name
    _, (minimal,) = analyse_source("case-study-1", controllers=["x=minimal"])
    assert minimal.report["controller"] == "MinimalObserverRepetitiveController"
    with pytest.raises(OverrideError, match="unknown kind 'pid'"):
        analyse_source("case-study-1", controllers=["x=pid"])
    with pytest.raises(OverrideError, match="'y=minimal' must be x=KIND"):
        analyse_source("case-study-1", controllers=["y=minimal"])
    _, (other,) = analyse_source("case-study-1", axis="x", period=201.0)
    assert other.report["period_samples"] == 201.0
    assert other.report["internal_model_period_samples"] == 200.0
    assert not other.report["harmonics"][0]["notch_exact"]  # 200 is not 201
    # the task's reference is one cycle of 200 samples, not of 201: not an excitation of
    # that cycle, so the learning factor is the harmonic's alone
    assert other.report["harmonics"][0]["learning_basis"] == (
        "the dominant pole under a reference of the harmonic alone"
    )


def test_an_unknown_gantry_axis_is_refused_naming_the_axes():
    from gantry_sim.runs.analysis import AnalysisError

    with pytest.raises(AnalysisError, match=r"^--axis 'w' must be one of x, y, z or all$"):
        analyse_source("pick-and-place", axis="w")


def _mjcf_radius(scene, rig, axis, controller):
    """The documented MJCF model: the scene's linearization of the axis over one control
    period with the scenario's rig; the spectral radius of the loop around it."""
    from controllers.analysis import closed_loop

    physics = GantryPhysics(scene)
    for a in AXES:
        physics.set_axis_rig(a, rig[a])
    mjcf = axis_control_model(axis, DT, physics)
    return float(np.max(np.abs(np.linalg.eigvals(closed_loop(mjcf, controller).A))))


def test_a_gantry_axis_is_analysed_around_its_scenarios_scene_and_model(tmp_path):
    """The gantry scenario's head (its cycle, control period and the switches it does not
    analyse) and each axis's report: around the scenario's design model (here Z's
    ``reference`` model) and around the linearization of the scene of the scenario's drive
    (here the ideal-damper drives, not the servo scene), the learning factors under the
    task's reference, the time it took."""
    from gantry_sim.config.scenario import load_scenario
    from gantry_sim.rig.mjcf import SCENE, SERVO_SCENE

    path = tmp_path / "damper.toml"
    path.write_text(
        '[scenario]\ndescription = "test"\ncycles = 2\n[rig]\ndrive = "ideal-damper"\n'
        'ideal = true\n[axes.z]\nmodel = "reference"\n'
        '[[switch]]\naxis = "y"\nat_s = 2.5\ncontroller = "pid"\n'
    )
    scenario = load_scenario(str(path))
    t0 = time.perf_counter()
    head, (z,) = analyse_source(str(path), axis="z")
    elapsed = time.perf_counter() - t0
    assert head == {
        "source": "damper",
        "source_kind": "gantry scenario",
        "samples_per_cycle": N,
        "control_dt_s": DT,
        "switches_not_analysed": [{"axis": "y", "at_s": 2.5, "kind": "pid"}],
    }
    rep = z.report
    assert rep["kind"] == "nmss" and rep["design_model"] == "reference"
    assert 0 < rep["seconds"] <= elapsed
    controller = build_controller("nmss", "z", model="reference")  # designed from it too
    expected = analyse_loop_report("z", controller, design_model("z", "reference")).report
    assert rep["margins"] == expected["margins"]
    assert rep["spectral_radius"] == expected["spectral_radius"]
    damper = _mjcf_radius(SCENE, scenario.rig, "z", controller)
    servo = _mjcf_radius(SERVO_SCENE, scenario.rig, "z", controller)
    assert abs(damper - servo) > 1e-4  # the two scenes are told apart
    assert rep["margins_mjcf"]["spectral_radius"] == pytest.approx(damper, rel=1e-12)
    # |S| at a harmonic the internal model holds exactly is 0: null, as notch_db (on either
    # model of the plant)
    assert all(i["notch_exact"] for i in rep["harmonics"])
    assert all(i["notch_db_mjcf"] is None for i in rep["harmonics"])
    assert all(
        i["learning_basis"] == "the dominant pole under the task's reference"
        for i in rep["harmonics"]
    )
    # the reference model's file has no error band: no small-gain test against one
    assert not any(k.startswith("error_band") for k in rep["robust_stability"])


def test_a_gantry_axis_without_an_internal_model_is_analysed_at_the_tasks_cycle():
    """The PID has no period of its own: its harmonics are the task's cycle's (200 samples
    of 10 ms: 0.5 Hz), the first ten, none notched; around the servo scene (the default
    drive) the MJCF's loop is the one the documented linearization gives."""
    from gantry_sim.config.scenario import load_scenario
    from gantry_sim.rig.mjcf import SERVO_SCENE

    _, (z,) = analyse_source("pick-and-place", axis="z", controllers=["z=pid"])
    rep = z.report
    assert rep["kind"] == "pid" and rep["design_model"] == "identified"
    assert rep["period_samples"] == N and rep["cycle_hz"] == pytest.approx(1 / (N * DT))
    assert [i["h"] for i in rep["harmonics"]] == list(range(1, 11))
    assert not any(i["notch_exact"] for i in rep["harmonics"])
    rig = load_scenario("pick-and-place").rig
    radius = _mjcf_radius(SERVO_SCENE, rig, "z", build_controller("pid", "z"))
    assert rep["margins_mjcf"]["spectral_radius"] == pytest.approx(radius, rel=1e-12)
    # designed from the identified model: tested against its file's error band, the margin
    # 1 / max (bound |T|) over the band's frequencies, T from a second computation of L
    from gantry_sim.identification.store import IDENTIFIED_DIR

    doc = json.loads((IDENTIFIED_DIR / "z" / "model.json").read_text(encoding="utf-8"))
    f, bound = (np.array(doc["provenance"]["error_band"][k]) for k in ("freq_hz", "relative"))
    inside = (f > 0) & (f < 0.5 / DT)
    L = loop_response(design_model("z"), build_controller("pid", "z"))(2 * np.pi * f * DT)
    product = np.where(inside, bound * np.abs(L / (1 + L)), 0.0)
    rs = rep["robust_stability"]
    assert rs["error_band_margin"] == pytest.approx(1 / product.max(), rel=1e-9)
    assert rs["error_band_margin_hz"] == f[np.argmax(product)]


def test_the_error_band_margin_is_the_small_gain_test_against_the_band():
    """A band of 5 % at a few frequencies: the margin is 1 / (0.05 max |T|) over them, T
    from a second computation of L (independent_margins.py); a band of 0 bounds nothing
    (null in the JSON document)."""
    plant, controller = design_model("y"), build_controller("nmss", "y")
    f = np.array([0.7, 3.1, 12.0, 31.0, 45.0])
    band = {"freq_hz": f.tolist(), "relative": [0.05] * f.size}
    report = analyse_loop_report("y", controller, plant, error_band=band).report
    L = loop_response(plant, controller)(2 * np.pi * f * DT)
    t = np.abs(L / (1 + L))
    rs = report["robust_stability"]
    assert rs["error_band_margin"] == pytest.approx(1 / (0.05 * t.max()), rel=1e-9)
    assert rs["error_band_margin_hz"] == f[np.argmax(t)]
    zero = {"freq_hz": f.tolist(), "relative": [0.0] * f.size}
    rs0 = analyse_loop_report("y", controller, plant, error_band=zero).report["robust_stability"]
    assert rs0["error_band_margin"] is None and rs0["error_band_margin_hz"] is None
    definition = rs["error_band_definition"]
    assert definition.startswith("min over the identification's test frequencies of ")
    assert "test frequencies of 1 / (bound |T|), bound " in definition
    assert "|G_true / G_model - 1| (null" in definition
    assert definition.endswith("(null: a band of 0, no bound)")


def test_the_error_band_margin_takes_the_bands_frequencies_inside_zero_to_nyquist():
    """The band's test frequencies strictly between 0 and the Nyquist frequency are those of
    the small-gain test: a band far larger at 0 Hz, at the Nyquist frequency or above it
    changes nothing, while one at a frequency below 1 Hz is taken; each margin is
    1 / (bound |T|) at the frequency where that product is largest, T from a second
    computation of L (independent_margins.py)."""
    from gantry_sim.runs.analysis.report import _band_margin

    plant, pid = design_model("x"), build_controller("pid", "x")
    nyquist = 0.5 / DT
    inside = np.array([0.3, 3.1, 12.0, 31.0])
    bound = np.array([0.02, 0.05, 0.05, 0.05])
    L = loop_response(plant, pid)(2 * np.pi * inside * DT)
    product = bound * np.abs(L / (1 + L))
    band = {"freq_hz": [0.0, *inside, nyquist, 2 * nyquist], "relative": [9.0, *bound, 9.0, 9.0]}
    got = _band_margin(plant, pid, band)
    assert got["error_band_margin"] == pytest.approx(1 / product.max(), rel=1e-9)
    assert got["error_band_margin_hz"] == inside[np.argmax(product)]
    low = {"freq_hz": inside.tolist(), "relative": [5.0, 0.05, 0.05, 0.05]}
    got = _band_margin(plant, pid, low)  # the band at 0.3 Hz dominates now
    assert got["error_band_margin_hz"] == 0.3
    assert got["error_band_margin"] == pytest.approx(1 / (5.0 * product[0] / 0.02), rel=1e-9)


def test_analyze_reads_the_identified_models_error_band(ideal_analysis):
    """The gantry's axes are designed from the identified models, whose files carry an error
    band: every axis reports the margin against it (above 1: the band's plants are all
    stable with the loop)."""
    _, results = ideal_analysis
    for r in results:
        rs = r.report["robust_stability"]
        assert r.report["design_model"] == "identified"
        assert rs["error_band_margin"] > 1, r.axis


def test_the_identified_band_is_the_model_files_and_none_without_one(monkeypatch):
    """The band a gantry axis is tested against is its shipped model file's
    provenance.error_band (read here from the JSON file itself); a model file without a
    provenance, or a provenance without a band, has none."""
    import gantry_sim.identification.store as store
    from gantry_sim.runs.analysis.sources import _identified_band

    for a in AXES:
        doc = json.loads((store.IDENTIFIED_DIR / a / "model.json").read_text(encoding="utf-8"))
        band = doc["provenance"]["error_band"]
        assert band["freq_hz"] and len(band["relative"]) == len(band["freq_hz"]), a
        assert _identified_band(a) == band, a
    for doc in ({}, {"provenance": {"orders": {"poles": 2, "zeros": 1}}}):
        monkeypatch.setattr(store, "load_identified", lambda axis, doc=doc: (None, doc))
        assert _identified_band("x") is None, doc


# --- One loop's report against a second computation of L (independent_margins.py) ----------


def _dense(plant, controller, gain=1.0, n=200_000):
    """L of the loop around ``gain`` times the plant at n midpoints of (0, pi), rad/sample."""
    theta = (np.arange(n) + 0.5) * math.pi / n
    return theta, gain * loop_response(plant, controller)(theta)


def test_a_loop_without_a_second_model_reports_its_cycle_bands_shares_and_tolerance():
    """The PID of X around its model at a 5-sample cycle (harmonics 1 and 2: 2 h < 5, 20 and
    40 Hz at 10 ms): the harmonics and the grid around them, each harmonic's noise band
    (h -+ 1/2) f0 cut at the Nyquist frequency and its share of the noise power, the noise
    gain by Parseval's theorem ((1/pi) integral of |T|^2 over [0, pi] is its square), the
    modulus margin 1 / max |S|, and, with no second model of the plant, only the uniform
    tolerance 1 / max |T| on the grid; all from L computed apart from the analysis."""
    from gantry_sim.runs.analysis import LOW_HZ

    plant, pid = design_model("x"), build_controller("pid", "x")
    r = analyse_loop_report("x", pid, plant, cycle_period=5.0)
    rep, f0, nyquist = r.report, 1 / (5 * DT), 0.5 / DT
    assert r.axis == rep["axis"] == "x" and rep["controller"] == "PIDController"
    assert rep["period_samples"] == 5.0 and rep["internal_model_period_samples"] is None
    assert rep["cycle_hz"] == pytest.approx(f0, rel=1e-12)
    assert [i["h"] for i in rep["harmonics"]] == [1, 2]
    np.testing.assert_allclose(r.harmonic_hz, [f0, 2 * f0], rtol=1e-12)
    assert r.freq_hz[0] == LOW_HZ and r.freq_hz[-1] == pytest.approx(nyquist, rel=1e-12)
    for f in r.harmonic_hz:  # the grid holds each harmonic itself
        assert np.min(np.abs(r.freq_hz - f)) < 1e-9 * f
    bands = [((h - 0.5) * f0, min((h + 0.5) * f0, nyquist)) for h in (1, 2)]
    np.testing.assert_allclose(r.bands, bands, rtol=1e-12)
    theta, L = _dense(plant, pid)
    T2 = np.abs(L / (1 + L)) ** 2
    gain2 = np.sum(T2) / theta.size  # (1/pi) integral over [0, pi], midpoint rule
    assert rep["noise_gain"]["rms_gain"] == pytest.approx(math.sqrt(gain2), rel=1e-6)
    f = theta / (2 * math.pi * DT)
    for item, (lo, hi) in zip(rep["harmonics"], bands, strict=True):
        np.testing.assert_allclose(item["noise_band_hz"], [lo, hi], rtol=1e-12)
        inside = (f >= lo) & (f <= hi)
        assert item["noise_share"] == pytest.approx(
            np.sum(T2[inside]) / theta.size / gain2, rel=1e-4
        )
        assert item["learning_basis"] == "the dominant pole under a reference of the harmonic alone"
    S = np.abs(1 / (1 + L))
    m = rep["margins"]
    assert m["modulus_margin"] == pytest.approx(1 / S.max(), rel=1e-8)
    assert m["modulus_margin_hz"] == pytest.approx(f[np.argmax(S)], abs=1e-3)
    assert set(r.shapes) == {"model"}
    grid_L = loop_response(plant, pid)(2 * math.pi * r.freq_hz * DT)
    t = np.abs(grid_L / (1 + grid_L))
    rs = rep["robust_stability"]
    assert rs["uniform_tolerance"] == pytest.approx(1 / t.max(), rel=1e-9)
    assert rs["peak_t_hz"] == r.freq_hz[np.argmax(t)]
    for key in ("margin", "margin_hz", "max_relative_error", "max_relative_error_hz"):
        assert rs[key] is None, key


def test_without_a_refined_sensitivity_peak_the_modulus_margin_is_the_grid_s(monkeypatch):
    """Where the margins find no finite sensitivity peak to refine (1 + L vanishing at a grid
    point), the modulus margin is the grid's min |1 + L| and its frequency, L from a second
    computation (independent_margins.py)."""
    import gantry_sim.runs.analysis.report as report_module

    real = report_module.stability_margins

    def without_peak(plant, controller):
        margins = real(plant, controller)
        return dataclasses.replace(margins, sensitivity_peak_db=None, sensitivity_peak_hz=None)

    monkeypatch.setattr(report_module, "stability_margins", without_peak)
    plant, pid = design_model("x"), build_controller("pid", "x")
    r = analyse_loop_report("x", pid, plant, cycle_period=float(N))
    L = loop_response(plant, pid)(2 * math.pi * r.freq_hz * DT)
    m = r.report["margins"]
    assert m["modulus_margin"] == pytest.approx(np.min(np.abs(1 + L)), rel=1e-9)
    assert m["modulus_margin_hz"] == r.freq_hz[np.argmin(np.abs(1 + L))]


def test_the_document_defines_its_noise_gain_and_robust_stability_as_the_guide_does():
    """analysis.json names the formula of each figure beside it, as docs/guides/analysis.md
    gives it: the noise gain the H2 norm of T (a discrete Lyapunov equation), the robust
    stability min 1 / |Delta T| with Delta = (G_mjcf - G_model) / G_model, and 1 / max |T|;
    without a second model, only the latter."""
    plant, pid = design_model("x"), build_controller("pid", "x")
    A, B, C = plant.canonical_matrices()
    both = analyse_loop_report("x", pid, plant, mjcf=(A, B, C), cycle_period=float(N)).report
    alone = analyse_loop_report("x", pid, plant, cycle_period=float(N)).report
    for report in (both, alone):
        assert report["noise_gain"]["definition"] == (
            "H2 norm of T (discrete Lyapunov equation): RMS true-position motion "
            "per RMS of white sensor noise"
        )
    assert both["robust_stability"]["definition"] == (
        "margin: min over the grid of 1 / |Delta T|, Delta = (G_mjcf - G_model) / G_model; "
        "uniform_tolerance: 1 / max |T|"
    )
    assert alone["robust_stability"]["definition"] == (
        "no second model of the plant: only uniform_tolerance, 1 / max |T|"
    )


@pytest.mark.parametrize("k", [0.5, 5.0])
def test_a_second_model_k_times_the_plant_is_reported_as_such(k):
    """The second model (``mjcf``) given as k times X's model, the PID's gain margin being
    12.7 dB (a factor of 4.33): at k = 0.5 the loop around it is stable, at k = 5 not. Its
    figures follow from L_k = k L: the modulus margin min |1 + k L| on the grid, the noise
    gain sqrt((1/pi) integral of |T_k|^2) (none when unstable), |S_k| at the harmonics, and
    the multiplicative error Delta = k - 1 everywhere, so the robust-stability margin is
    1 / (|k - 1| max |T|)."""
    plant, pid = design_model("x"), build_controller("pid", "x")
    A, B, C = plant.canonical_matrices()
    # the task's cycle: harmonics from 0.5 Hz, where |S_k| < 1, to 5 Hz
    r = analyse_loop_report("x", pid, plant, mjcf=(A, k * B, C), cycle_period=float(N))
    rep = r.report
    assert 10 ** (rep["margins"]["gain_margin_db"] / 20) == pytest.approx(4.33, abs=0.01)
    assert set(r.shapes) == {"model", "mjcf"}
    L = k * loop_response(plant, pid)(2 * math.pi * r.freq_hz * DT)
    mm = rep["margins_mjcf"]
    assert mm["modulus_margin"] == pytest.approx(np.min(np.abs(1 + L)), rel=1e-9)
    assert mm["modulus_margin_hz"] == r.freq_hz[np.argmin(np.abs(1 + L))]
    stable = k < 4.33
    assert mm["stable"] is stable and (mm["spectral_radius"] < 1) is stable
    assert 0 < mm["spectral_radius"] < 2
    _, Ld = _dense(plant, pid, k)
    if stable:
        gain = math.sqrt(np.mean(np.abs(Ld / (1 + Ld)) ** 2))
        assert rep["noise_gain"]["rms_gain_mjcf"] == pytest.approx(gain, rel=1e-6)
    else:
        assert rep["noise_gain"]["rms_gain_mjcf"] is None
    assert len(rep["harmonics"]) == 10
    for item in rep["harmonics"]:
        Lh = k * loop_response(plant, pid)(2 * math.pi * item["frequency_hz"] * DT)[0]
        assert item["notch_db_mjcf"] == pytest.approx(db(abs(1 / (1 + Lh))), abs=1e-6)
    assert rep["harmonics"][0]["notch_db_mjcf"] < -3  # below the crossover, |S_k| < 1
    t = np.abs(L / k / (1 + L / k))
    rs = rep["robust_stability"]
    assert rs["max_relative_error"] == pytest.approx(abs(k - 1), rel=1e-9)
    assert rs["margin"] == pytest.approx(1 / (abs(k - 1) * t.max()), rel=1e-9)
    assert rs["uniform_tolerance"] == pytest.approx(1 / t.max(), rel=1e-9)


def test_the_document_names_each_figures_models_grid_and_conventions():
    """analysis.json (analysis_document): each loop's report by its name; each figure's file
    (none when not drawn), quantity, convention e = y - r, L = -C G, and source: computed by
    controllers.analysis around the design model and, where the loop has a second model
    (a gantry axis), the MJCF linearization; the grid from LOW_HZ to the Nyquist frequency,
    GRID_POINTS logarithmic plus NOTCH_POINTS around each harmonic (frequency_grid)."""
    from gantry_sim.runs.analysis import (
        FIGURES,
        GRID_POINTS,
        NOTCH_POINTS,
        AxisAnalysis,
        analysis_document,
        frequency_grid,
    )

    def loops(*models):
        return [AxisAnalysis(a, {"axis": a}, np.array([]), dict.fromkeys(models)) for a in AXES]

    head = {"source": "s", "source_kind": "gantry scenario"}
    gantry = analysis_document(head, loops("model", "mjcf"), figures={"S": "sensitivity_S.png"})
    model = analysis_document(head, loops("model"), figures={})
    assert gantry["source"] == "s" and gantry["source_kind"] == "gantry scenario"
    assert gantry["axes"] == {a: {"axis": a} for a in AXES}
    assert set(gantry["figures"]) == set(FIGURES)
    for name, fig in gantry["figures"].items():
        assert fig["file"] == ("sensitivity_S.png" if name == "S" else None)
        assert fig["quantity"] == FIGURES[name][1]
        assert "e = y - r" in fig["convention"] and "L = -C G" in fig["convention"]
        assert fig["source"].startswith("controllers.analysis ")
        assert fig["source"].endswith("around the design model and the MJCF linearization")
        alone = model["figures"][name]["source"]
        assert alone.endswith("around the design model") and "MJCF" not in alone
    assert "S = 1 / (1 + L)" in gantry["figures"]["S"]["quantity"]
    assert gantry["conventions"]["error"].startswith("e = y - r")
    assert gantry["conventions"]["loop"].startswith("L = -C G")
    grid = gantry["grid"]
    assert grid["low_hz"] == frequency_grid(DT)[0]
    assert grid["high_hz"].startswith("the Nyquist frequency, 1 / (2 dt)")
    assert frequency_grid(DT)[-1] == pytest.approx(0.5 / DT)
    assert grid["points"].startswith(f"{GRID_POINTS} logarithmic, plus {NOTCH_POINTS} within")
    for fig in gantry["figures"].values():  # the critical point of L = -C G
        assert fig["convention"] == "e = y - r, L = -C G (critical point -1)"
    # the units: frequencies in Hz; a name's suffix says its unit (_db dB, _deg deg, _s s),
    # and a ratio (margins, factors, gains) is of unit 1
    units = gantry["units"]
    assert units["frequency"] == "Hz" and units["notch_db"] == "dB"
    suffix = {"_db": "dB", "_deg": "deg", "_s": "s"}
    assert set(units["margins"]) == {
        "gain_margin_db",
        "phase_margin_deg",
        "delay_margin_s",
        "sensitivity_peak_db",
        "modulus_margin",
    }
    for name, unit in units["margins"].items():
        end = [v for k, v in suffix.items() if name.endswith(k)]
        assert unit == (end[0] if end else "1 (min |1 + L|)"), name
    assert units["analysis_s"] == "s" and units["robust_stability"] == "1"
    assert units["notch_width"] == "1 (relative period error)"  # as notch_width is defined
    assert units["learning_factor"] == "1 (per cycle)"  # |p|^N: one cycle of N samples
    assert units["noise_gain"] == "m per m (RMS true position per RMS sensor noise)"
