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
