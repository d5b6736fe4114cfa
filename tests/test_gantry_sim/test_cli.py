import json
import subprocess
import sys

import numpy as np
import pytest

from gantry_sim.cli import main


def _design(capsys, *args):
    code = main(["design", *args])
    out = capsys.readouterr()
    return code, (json.loads(out.out) if out.out else None), out.err


KEYS = {
    "state_feedback_gain",
    "observer_gain",
    "state_feedback_poles",
    "observer_poles",
    "closed_loop_poles",
    "spectral_radius",
}


def test_design_case_study_1_literal_is_reported_unstable(capsys):
    # Reference README sec. 2: the literal realization, b in mm: spectral radius about 1.19.
    code, out, err = _design(capsys, "case-study-1-mm", "--variant", "paper")
    assert code == 1
    assert KEYS <= set(out)
    assert out["spectral_radius"] == pytest.approx(1.194, abs=1e-3)
    assert "UNSTABLE" in err and "1.194" in err


def test_design_case_study_1_exact_has_the_two_designs_poles(capsys):
    code, out, err = _design(capsys, "case-study-1-mm")
    assert code == 0 and err == ""
    assert out["spectral_radius"] == pytest.approx(0.7318, abs=1e-4)
    loop = np.array([complex(*p) for p in out["closed_loop_poles"]])
    design = [complex(*p) for p in out["state_feedback_poles"] + out["observer_poles"]]
    for p in design:
        if abs(p) > 0.05:
            assert np.min(np.abs(loop - p)) < 1e-6
    assert len(out["state_feedback_gain"]) == 13 and len(out["observer_gain"]) == 3


def test_design_case_study_2_prints_the_papers_gains(capsys):
    code, out, _ = _design(capsys, "case-study-2")
    assert code == 0
    np.testing.assert_array_equal(
        np.round(out["state_feedback_gain"], 4), [1.2087, -0.8638, 0.1819, -0.3146, 0.0243]
    )
    assert round(out["observer_gain"][0], 4) == 0.9161
    code, out, _ = _design(capsys, "case-study-2", "--controller", "minimal")
    np.testing.assert_array_equal(
        np.round(out["state_feedback_gain"], 4), [1.3819, -0.9361, 0.1921]
    )


def _model(tmp_path, text):
    path = tmp_path / "model.toml"
    path.write_text(text)
    return str(path)


GOOD = """
[plant]
a = [-1.9, 1.15, -0.225]
b = [1.0, -0.4, 0.03]
dt = 1.0
[internal_model]
dc = true
"""


@pytest.mark.parametrize(
    "text,needle",
    [
        (GOOD.replace("dt = 1.0", "dt = 1.0\ngain = 2"), "unknown key plant.gain"),
        (GOOD + "[extra]\n", "unknown table [extra]"),
        (GOOD.replace("b = [1.0, -0.4, 0.03]", "b = [0.0, 1.0]"), "b[0] (b1) must be non-zero"),
        (GOOD.replace("dt = 1.0\n", ""), "missing key plant.dt"),
        (GOOD.replace("dc = true", "period = 10\nharmonics = [5]"), "harmonic 5"),
        (GOOD + "[design]\ninput_weight = -1.0\n", "design.input_weight must be positive"),
        (GOOD.replace("a = [-1.9, 1.15, -0.225]", 'a = "x"'), "plant.a must be a list"),
        ("[plant\n", "not valid TOML"),
    ],
)
def test_bad_model_files_name_the_file_and_the_rule(tmp_path, capsys, text, needle):
    path = _model(tmp_path, text)
    code, out, err = _design(capsys, path)
    assert code == 2 and out is None
    assert needle in err
    assert path in err


def test_reproduce_case_study_2_writes_the_papers_peaks(tmp_path):
    # Through the installed console script, as a user runs it.
    run = subprocess.run(
        [sys.executable, "-m", "gantry_sim", "reproduce", "case-study-2", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "NMSS 2.00 at 301" in run.stdout
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    nf = metrics["noise_free"]
    # Paper sec. 5.4: 2.00 at sample 301 (NMSS), 5.00 at 302 (minimal).
    assert round(nf["nmss"]["peak_abs_error"], 2) == 2.00 and nf["nmss"]["peak_sample"] == 301
    assert round(nf["minimal"]["peak_abs_error"], 2) == 5.00
    assert nf["minimal"]["peak_sample"] == 302
    for scenario in ("noise_free", "noisy"):
        for d in ("nmss", "minimal"):
            entry = metrics[scenario][d]
            assert {"state_feedback_gain", "observer_gain", "peak_abs_error", "peak_sample"} <= set(
                entry
            )
    assert round(metrics["noisy"]["nmss"]["observer_gain"][0], 4) == 0.9161
    # With noise the peaks stay near the noise-free ones (noise standard deviation 0.01).
    assert abs(metrics["noisy"]["nmss"]["peak_abs_error"] - 2.0) < 0.05
    assert abs(metrics["noisy"]["minimal"]["peak_abs_error"] - 5.0) < 0.1


@pytest.mark.slow
def test_bench_writes_every_figure(tmp_path):
    # The figures themselves are machine-dependent; here only that they are all measured
    # (--quick: each benchmark once and short; the full bench takes about 3 minutes).
    assert main(["bench", "--quick", "--out", str(tmp_path)]) == 0
    bench = json.loads((tmp_path / "bench.json").read_text())
    for key in (
        "case_study_2_speedup_vs_python_control",
        "gantry_realtime_factor",
        "gantry_overhead_ratio",
        "gantry_replay_ratio",
        "task_physics_ratio",
        "bare_inputs_ratio",
        "recording_overhead_ratio",
        "identify_all_wall_s",
        "sweep_cases_per_s",
        "sweep_two_worker_speedup",
        "numpy_float64_over_float_step",
    ):
        assert bench[key] > 0
    assert set(bench["effects_cost_us_per_period"]) == {
        "friction",
        "stribeck",
        "ripple",
        "encoder",
        "all",
    }
    kinds = " ".join(bench["controller_step_us"])
    for kind in ("nmss", "nmss-paper", "minimal", "pid", "plugin-rc"):
        assert kind in kinds
    assert all(v > 0 for v in bench["controller_step_us"].values())


@pytest.mark.parametrize(
    "python, message",
    [
        ("/no/such/python", "no such executable"),
        ("false", "cannot run gantry-sim"),
    ],
)
def test_bench_against_a_bad_interpreter_is_refused_before_any_bench(
    tmp_path, capsys, python, message
):
    assert main(["bench", "--out", str(tmp_path), "--against", python]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"gantry-sim bench: --against {python}: ") and message in err
    assert not (tmp_path / "bench.json").exists()


def test_bench_against_times_both_runs_interleaved():

    from gantry_sim.bench import bench_against

    c = bench_against(sys.executable, repeats=2, cycles=1)
    assert len(c["realtime_factors"]["this"]) == len(c["realtime_factors"]["other"]) == 2
    ratios = [a / b for a, b in zip(*c["realtime_factors"].values(), strict=True)]
    assert c["ratio"]["median"] == pytest.approx(float(np.median(ratios)))
    assert c["this_realtime_factor"]["min"] > 0 and c["imports"]["this"].endswith("__init__.py")


def _subparsers():
    import argparse

    from gantry_sim.cli.parser import build_parser

    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return parser, sub.choices


def test_every_argument_has_help_and_every_option_its_default(capsys):
    import argparse

    from gantry_sim.cli.parser import EPILOG

    parser, commands = _subparsers()
    assert set(commands) == {
        "run",
        "design",
        "analyze",
        "export",
        "identify",
        "reproduce",
        "study",
        "sweep",
        "bench",
    }
    for name, p in commands.items():
        assert p.epilog == EPILOG and "exit codes: 0 success" in EPILOG and "2 bad input" in EPILOG
        for action in p._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help and action.help is not argparse.SUPPRESS, (name, action.dest)
        with pytest.raises(SystemExit) as info:
            main([name, "--help"])
        assert info.value.code == 0
        text = " ".join(capsys.readouterr().out.split())
        assert "exit codes: 0 success" in text and "130 and 143" in text
        # No argparse placeholder defaults; every optional option says its default, or that
        # it is required.
        for placeholder in ("(default: None)", "(default: False)", "(default: [])"):
            assert placeholder not in text, (name, placeholder)
        for action in p._actions:
            if not action.option_strings or isinstance(action, argparse._HelpAction):
                continue
            rendered = p._get_formatter()._get_help_string(action) % {"default": action.default}
            assert "(default:" in rendered or "default: " in rendered or "required" in rendered, (
                name,
                action.option_strings,
            )
    # The top-level help lists the commands with help, and the exit codes.
    for action in parser._actions:
        assert action.help, action.dest


def test_run_help_names_the_plugin_forms(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "package.module:factory" in text and "gantry_sim.controllers" in text
    assert "(default: runs/latest)" in text and "(default: the scenario's)" in text


def test_the_parsers_axes_are_the_mjcfs():
    """The parser spells the axes (it imports no MuJoCo); they are the MJCF's, in order."""
    from gantry_sim.cli.parser import AXIS_NAMES
    from gantry_sim.rig.mjcf import AXES

    assert AXIS_NAMES == AXES
