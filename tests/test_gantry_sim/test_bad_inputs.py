"""Bad input on the command line is refused with exit 2 and a message naming the value and
the rule, before anything runs; nothing ends in a traceback."""

import ctypes
import json
import os
import subprocess
import sys

import pytest

from gantry_sim.cli import main

RUN = ["run", "pick-and-place"]


def _scenario(tmp_path, text):
    path = tmp_path / "s.toml"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize(
    "argv,needle",
    [
        (
            [*RUN, "--cycles", "2", "--switch", "x=pid@5"],
            "is not inside the run, which lasts 4.0 s",
        ),
        (
            [*RUN, "--cycles", "3", "--switch", "x=pid@3", "--switch", "x=minimal@3.001"],
            "two switches of one axis in one control period",
        ),
        ([*RUN, "--switch", "x=pid@-1"], "SECONDS a finite number >= 0"),
        ([*RUN, "--switch", "x=pid@nan"], "SECONDS a finite number >= 0"),
        ([*RUN, "--switch", "x=pid"], "must be AXIS=KIND@SECONDS"),
        ([*RUN, "--switch", "x=pid@1_0"], "SECONDS a finite number >= 0 (ASCII decimal"),
        ([*RUN, "--switch", "x=pid@\u0661"], "SECONDS a finite number >= 0 (ASCII decimal"),
        (
            [*RUN, "--controller", "x=pid", "--controller", "x=minimal"],
            "--controller x=pid and --controller x=minimal both set axis x's controller",
        ),
        ([*RUN, "--controller", "x"], "must be AXIS=KIND"),
        ([*RUN, "--controller", "q=pid"], "AXIS one of x, y, z"),
        ([*RUN, "--cycles", "600000"], "--cycles must be at most 500000"),
        (["run", "case-study-2", "--cycles", "3"], "apply to gantry scenarios"),
        (["run", "case-study-2", "--controller", "plant=pid"], "unknown kind 'pid'"),
    ],
)
def test_bad_options_are_refused(capsys, tmp_path, argv, needle):
    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err


@pytest.mark.parametrize(
    "argv",
    [
        [*RUN, "--seed", "-1"],
        [*RUN, "--seed", "1.5"],
        [*RUN, "--cycles", "0"],
        [*RUN, "--cycles", "two"],
        [*RUN, "--cycles", "1_0"],
        [*RUN, "--cycles", "\u0661\u0660"],
        [*RUN, "--seed", "\u0661"],
        [*RUN, "--rrd", ""],
        [*RUN, "--out", ""],
        ["identify", "--axis", "w", "--out", "x"],
        ["reproduce", "case-study-3", "--out", "x"],
        ["design"],
    ],
)
def test_malformed_flags_exit_2_with_usage(capsys, argv):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    assert "usage: gantry-sim" in capsys.readouterr().err


@pytest.mark.parametrize(
    "text,needle",
    [
        ("[task]\nconveyor_speed = 0.01\n", "the conveyor must run faster than 0.046 m/s"),
        ("[task]\npick_y = 0.5\n", "pick_y 0.5 m lies outside the y axis's travel"),
        ("[task]\npick_x = -0.05\n", "must lie downstream of where parts arrive"),
        ("[task]\ncontrol_dt = 0.02\n", "designed for 0.01 s but the task runs at 0.02 s"),
        ("[task]\ncontrol_dt = 0.0105\n", "must be a whole number (>= 4) of control periods"),
        ("[task]\ncontrol_dt = 0.0025\ncycle_period = 2.0\n", "designed for 0.01 s"),
        ("[scenario]\ncycles = 2\n[payload]\nmass_kg = 0.1\nat_s = 9.0\n", "not inside the run"),
        (
            '[scenario]\ncycles = 2\n[axes.x]\ndisturbance = { kind = "step", start_s = 5.0 }\n',
            "disturbance of axis x at 5.0 s is not inside the run",
        ),
    ],
)
def test_infeasible_tasks_and_times_outside_the_run_are_refused(capsys, tmp_path, text, needle):
    out = tmp_path / "out"
    assert main(["run", _scenario(tmp_path, text), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
    if (out / "summary.json").exists():  # refused after taking the directory: it says so
        assert not json.loads((out / "summary.json").read_text())["complete"]


def _without_root_override():
    """In the child, before exec: drop CAP_DAC_OVERRIDE from the bounding set, so that root
    is held to a directory's permissions as any user is (prctl PR_CAPBSET_DROP)."""
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(24, 1, 0, 0, 0) != 0:  # PR_CAPBSET_DROP, CAP_DAC_OVERRIDE
        raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP, CAP_DAC_OVERRIDE)")


def test_unwritable_outputs_of_identify_and_reproduce(tmp_path):
    """A directory the user may not write into. Root writes anywhere (CI runs as root), so
    there the command runs without root's override of permissions, as a user would."""
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o555)
    drop = {"preexec_fn": _without_root_override} if os.geteuid() == 0 else {}
    try:
        done = subprocess.run(
            [
                sys.executable,
                "-m",
                "gantry_sim",
                "reproduce",
                "case-study-2",
                "--out",
                str(locked / "cs2"),
            ],
            capture_output=True,
            text=True,
            timeout=300,
            **drop,
        )
    finally:
        locked.chmod(0o755)
    assert done.returncode == 1, done.stderr
    assert "cannot write into" in done.stderr and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert list(locked.iterdir()) == []


def test_an_output_path_under_a_file_is_refused(capsys, tmp_path):
    # Root or not: a directory cannot be made below a regular file.
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["reproduce", "case-study-2", "--out", str(blocker / "cs2")]) == 1
    err = capsys.readouterr().err
    assert "cannot write into" in err and "Traceback" not in err
    # identify checks its --out before any test runs: bad input
    assert main(["identify", "--axis", "z", "--out", str(blocker / "id")]) == 2
    err = capsys.readouterr().err
    assert "cannot write into --out" in err and "Traceback" not in err
    assert main([*RUN, "--out", str(blocker / "out")]) == 2
    assert "Traceback" not in capsys.readouterr().err


def test_times_a_shorter_run_leaves_out_are_said_not_dropped_silently(capsys, tmp_path):
    # disturbance-rejection: disturbances from 10 s and 20 s, a payload at 30 s; one cycle.
    out = tmp_path / "out"
    assert main(["run", "disturbance-rejection", "--cycles", "1", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "note: the payload change at 30.0 s is not inside the run, which lasts 2.0 s" in err
    notes = json.loads((out / "summary.json").read_text())["notes"]
    assert len(notes) == 3 and all("does not happen" in n for n in notes)


def test_extreme_design_weights_fail_in_one_line_without_numpy_warnings(tmp_path):
    # State weights of 1e300 make scipy's Riccati solver fail on non-finite numbers, and it
    # warned "invalid value encountered in cast" on stderr before the reason. Run as a user
    # runs it (a fresh process, default warning filters): exit 2, one line, the reason.
    import subprocess
    import sys

    model = tmp_path / "extreme.toml"
    model.write_text(
        '[plant]\npaper = "case-study-1"\n\n[internal_model]\nperiod = 100\n'
        "harmonics = [1, 2]\ndc = true\n\n[design]\nstate_weight = 1e300\n"
        "observer_state_weight = 1e300\n"
    )
    code = "import sys; from gantry_sim.cli import main; sys.exit(main(sys.argv[1:]))"
    done = subprocess.run(
        [sys.executable, "-c", code, "design", str(model)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "LQR design failed" in lines[0], done.stderr
    assert "Warning" not in done.stderr
