"""The command line's environment settings (GANTRY_PHYSICS, GANTRY_KERNELS, GANTRY_NO_CACHE,
GANTRY_CACHE_DIR): checked once, before any command starts, each refused with exit 2 and a
one-line reason naming the variable."""

import pytest

from gantry_sim.rig import native


@pytest.mark.parametrize(
    "argv",
    [
        ["design", "case-study-2"],
        ["identify", "--axis", "x", "--out", "{tmp}/i"],
        ["study", "convergence", "--cycles", "1", "--out", "{tmp}/s"],
        ["sweep", "examples/sweeps/robustness-small.toml", "--out", "{tmp}/w"],
    ],
)
def test_every_command_refuses_a_bad_backend_before_it_starts(monkeypatch, capsys, tmp_path, argv):
    from gantry_sim.cli import main

    monkeypatch.setenv(native.PHYSICS_VARIABLE, "x" * 5000)
    assert main([a.format(tmp=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err
    assert f"GANTRY_PHYSICS={'x' * 40!r}... (5000 characters) is not a physics backend" in err
    assert len(err) < 300 and not list(tmp_path.iterdir())  # nothing started, nothing written


@pytest.mark.parametrize(
    "variable, value, message",
    [
        ("GANTRY_NO_CACHE", "banana", "GANTRY_NO_CACHE must be 1 (no design cache) or 0"),
        ("GANTRY_KERNELS", "bogus", "GANTRY_KERNELS='bogus' is not a kernel backend"),
        ("GANTRY_CACHE_DIR", "~nosuchuser/x", "GANTRY_CACHE_DIR='~nosuchuser/x', cannot be"),
    ],
)
@pytest.mark.parametrize(
    "argv",
    [
        ["design", "case-study-2"],
        ["reproduce", "case-study-2", "--out", "{tmp}/r"],
        ["run", "pick-and-place", "--cycles", "1", "--out", "{tmp}/p"],
        ["sweep", "examples/sweeps/robustness-small.toml", "--out", "{tmp}/w"],
    ],
)
def test_every_gantry_setting_is_checked_once_at_start(
    monkeypatch, capsys, tmp_path, argv, variable, value, message
):
    from gantry_sim.cli import main

    monkeypatch.setenv(variable, value)
    assert main([a.format(tmp=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"gantry-sim {argv[0]}: ") and message in err and err.count("\n") == 1
    assert not list(tmp_path.iterdir())  # nothing started, nothing written


@pytest.mark.parametrize("signame, code", [("SIGINT", 130), ("SIGTERM", 143)])
@pytest.mark.parametrize("delay", [0.1, 0.2, 0.3, 0.4])
def test_a_signal_during_the_start_ends_in_one_line(tmp_path, signame, code, delay):
    """From the parser through the environment's checks and the imports to the set-up, a
    signal ends the command with its exit code and one line, never a traceback; a run
    directory, if one was opened, is not left saying it runs."""
    import json
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    argv = [sys.executable, "-m", "gantry_sim", "run", "pick-and-place", "--cycles", "1"]
    # The delay counts from the end of the interpreter's own start-up (the site module's
    # imports), which no code of the project's can answer for: measured here, on this
    # machine's load, the slowest of three.
    startup = 0.0
    for _ in range(3):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "pass"], check=True)
        startup = max(startup, time.perf_counter() - t0)
    proc = subprocess.Popen(
        [*argv, "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={k: v for k, v in os.environ.items() if not k.startswith("GANTRY_")},
    )
    time.sleep(startup + delay)
    proc.send_signal(getattr(signal, signame))
    _, err = proc.communicate(timeout=60)
    if proc.returncode == 0:  # it finished before the signal: nothing to check
        return
    assert proc.returncode == code, err
    assert "Traceback" not in err and err.count("\n") == 1 and signame in err
    if (out / "status.json").exists():
        assert json.loads((out / "status.json").read_text())["state"] != "running"


@pytest.mark.parametrize(
    "value, message",
    [
        ("-1", "must be at least 1; got -1"),
        ("0", "must be at least 1; got 0"),
        ("9" * 5000, "must have at most 18 digits; got one of 5000"),
        ("1_0", "must be a whole number in ASCII digits 0-9; got '1_0'"),
    ],
)
def test_cycles_are_refused_with_their_rule(capsys, tmp_path, value, message):
    from gantry_sim.cli import main

    with pytest.raises(SystemExit) as info:
        main(["run", "pick-and-place", "--cycles", value, "--out", str(tmp_path / "r")])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert message in err and len(err) < 600


@pytest.mark.parametrize(
    "value, message",
    [
        ("2_00", "in ASCII decimal digits"),
        ("\\u0662\\u0660\\u0660", "in ASCII decimal digits"),
        ("inf", "in ASCII decimal digits"),
        ("1e9", "at most 100000 samples"),
        ("0", "more than 0"),
    ],
)
def test_an_analysis_period_is_refused_with_its_rule(capsys, tmp_path, value, message):
    from gantry_sim.cli import main

    with pytest.raises(SystemExit) as info:
        main(["analyze", "pick-and-place", "--period", value, "--out", str(tmp_path / "a")])
    assert info.value.code == 2
    assert message in capsys.readouterr().err
