"""The NMSS whose internal model follows the belt (``nmss`` with ``period = "belt"``) on the
gantry: it is given the cycle's period measured from the belt, re-designs as the belt speeds
up without a bump in the command and without losing what it learned, and, where a
fixed-period NMSS is left tuned to the wrong frequencies, it tracks."""

from __future__ import annotations

import numpy as np
import pytest

from controllers import NMSSRepetitiveController, VariablePeriodNMSS
from gantry_sim import GantryEnv, build_controller
from gantry_sim.config.scenario import load_scenario
from gantry_sim.rig.belt import BeltProfile
from gantry_sim.rig.mjcf import AXES
from gantry_sim.rig.run import run_gantry
from gantry_sim.runs.gantry import build_env, plan_gantry

STEP = BeltProfile("step", change=0.03, at_s=8.0)


def _controllers(period: str) -> dict:
    return {a: build_controller("nmss", a, period=period) for a in AXES}


def _watched(controller: VariablePeriodNMSS, jumps: list) -> VariablePeriodNMSS:
    """``controller``, which at each re-design (a step after ``set_period`` moved it to another
    grid point) also steps a copy of itself left at the old grid point, and appends to
    ``jumps`` (sample, command - the old design's command): what the re-design moved."""
    pending = []
    samples = [0]

    def set_period(n):
        before, j = controller.snapshot(), controller.grid_index
        VariablePeriodNMSS.set_period(controller, n)
        if controller.grid_index != j:
            pending[:] = [before]

    def step(measurement, reference):
        k = samples[0]
        samples[0] += 1
        u = VariablePeriodNMSS.step(controller, measurement, reference)
        if pending:
            after = controller.snapshot()
            controller.restore(pending.pop())
            u_old = VariablePeriodNMSS.step(controller, measurement, reference)
            controller.restore(after)
            jumps.append((k, u - u_old))
        return u

    controller.set_period, controller.step = set_period, step
    return controller


@pytest.fixture(scope="module")
def runs():
    """12 cycles with the belt 3 % faster from 8 s: the belt-following NMSS (each re-design's
    command jump measured) and the fixed one."""
    jumps = {a: [] for a in AXES}
    follow = {a: _watched(c, jumps[a]) for a, c in _controllers("belt").items()}
    out = {"jumps": jumps}
    out["belt"] = run_gantry(follow, cycles=12, seed=0, belt=STEP)
    out["fixed"] = run_gantry(_controllers("fixed"), cycles=12, seed=0, belt=STEP)
    return out


def test_the_kind_option_builds_the_belt_following_controller():
    assert isinstance(build_controller("nmss", "x", period="belt"), VariablePeriodNMSS)
    assert isinstance(build_controller("nmss", "x", period="fixed"), NMSSRepetitiveController)
    with pytest.raises(ValueError, match="option period of 'nmss' must be one of fixed, belt"):
        build_controller("nmss", "x", period="cycle")


def test_a_varying_belt_makes_it_the_default_for_nmss():
    plan = plan_gantry(load_scenario("belt-speed-step"), cycles=1)
    env = build_env(plan)
    assert all(isinstance(c, VariablePeriodNMSS) for c in env.controllers.values())
    plan = plan_gantry(load_scenario("pick-and-place"), cycles=1)
    env = build_env(plan)
    assert not any(isinstance(c, VariablePeriodNMSS) for c in env.controllers.values())


def test_the_controllers_follow_the_measured_period():
    env = GantryEnv(_controllers("belt"), belt=STEP)
    true = 200 / 1.03
    for _ in range(1100):  # 11 s: 3 s after the step
        env.step()
    for c in env.controllers.values():
        # The grid's step is 0.1 %: its point within half a step of the measured period.
        assert c.period == pytest.approx(true, rel=1.5e-3)
        assert c.period != pytest.approx(200.0, rel=1e-2)
    assert env.cycle_period_samples == pytest.approx(true, rel=2e-3)


# README (the belt-following NMSS): "the command moves by at most 5.1e-5 V at a 3 % change on
# X" (controllers.variable_period: the bound there, 3.1e-4 V). On the gantry the 3 % step is
# followed in grid steps of 0.1 %, each a re-design with its own, smaller jump; the bound
# allows twice the README's figure for the 10 um sensor noise's share (the new gain on the
# innovation). Measured: at most 4.8e-5 V on X, 4.7e-5 V on Y, 2.3e-4 V on Z (which the README
# does not state; bounded at twice its measured jump). A cold switch, or a state not carried
# over, moves the command by the learned feedforward, volts.
BUMP_BOUND_V = {"x": 2 * 5.1e-5, "y": 2 * 5.1e-5, "z": 4.7e-4}


def test_each_redesign_moves_the_command_as_little_as_the_readme_says(runs):
    k0 = round(STEP.at_s / 0.01)
    for a in AXES:
        jumps = runs["jumps"][a]
        # Re-designs happen, all after the step (the measured period steps from grid point
        # to grid point while the measured speed follows, then wavers between two).
        assert len(jumps) >= 10, a
        assert min(k for k, _ in jumps) >= k0, a
        assert max(abs(j) for _, j in jumps) <= BUMP_BOUND_V[a], a


def test_the_redesigns_are_bumpless(runs):
    # At each sample the command changes by what the motion asks; a re-design adds at most a
    # small fraction of that (see the test above for each re-design's own jump).
    run = runs["belt"]
    for a in AXES:
        u = run.axes[a].applied
        du = np.abs(np.diff(u))
        k0 = round(STEP.at_s / 0.01)
        window = du[k0 : k0 + 150]  # the re-designs follow the measured speed over 0.5 s
        typical = np.percentile(du[: k0 - 50], 99)
        assert window.max() < 1.5 * typical, a


def test_it_tracks_the_faster_belt_where_the_fixed_period_one_does_not(runs):
    for a in ("x", "y"):  # the last 4 s of the 12 cycles (24 s)
        follow = np.sqrt(np.mean(runs["belt"].axes[a].error[-400:] ** 2))
        fixed = np.sqrt(np.mean(runs["fixed"].axes[a].error[-400:] ** 2))
        assert follow < 40e-6, a  # the noise's level, 8 to 20 um at a constant speed
        assert fixed > 5 * follow, a
    assert runs["belt"].counts.missed == 0


def test_what_it_learned_is_kept_through_the_step(runs):
    # The step changes the reference's pace at once (the cycle follows the belt), which the
    # learned feedforward was not made for: a transient of one cycle. What was learned is
    # kept: the transient is far below the first cycle's error (a controller starting from
    # nothing), and two cycles after the step the error is back near its level before it,
    # where the fixed-period controller's stays 30 times higher.
    e, fixed = runs["belt"].axes["x"].error, runs["fixed"].axes["x"].error

    def rms(x, lo, hi):
        return float(np.sqrt(np.mean(x[lo:hi] ** 2)))

    first, before = rms(e, 0, 200), rms(e, 600, 800)
    assert rms(e, 800, 1000) < 0.05 * first
    assert rms(e, 1200, 1400) < 3 * before
    assert rms(fixed, 1200, 1400) > 10 * rms(e, 1200, 1400)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        (
            '[belt]\nkind = "step"\nchange = 0.03\n[axes.x]\nharmonics = 30\n',
            "axes.x.harmonics must be at most 20 for an NMSS following the belt",
        ),
        (
            "[task]\nconveyor_speed = 0.3\ncycle_period = 0.4\npick_time = 0.2\n"
            "match_window = 0.04\n"
            '[belt]\nkind = "step"\nchange = 0.1\n[axes.y]\nharmonics = 19\n',
            "axes.y.harmonics must stay below half the cycle's samples",
        ),
    ],
)
def test_harmonics_the_belt_following_nmss_cannot_take_are_refused(tmp_path, capsys, text, needle):
    from gantry_sim.cli import main

    path = tmp_path / "bad.toml"
    path.write_text("[scenario]\ncycles = 1\n" + text)
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and needle in err and "Traceback" not in err


def test_the_same_harmonics_with_a_fixed_period_are_not_refused(tmp_path):
    path = tmp_path / "ok.toml"
    path.write_text(
        '[scenario]\ncycles = 1\n[belt]\nkind = "step"\nchange = 0.03\n'
        '[axes.x]\nharmonics = 30\nparams = { period = "fixed" }\n'
    )
    sc = load_scenario(path)
    assert sc.harmonics["x"] == 30 and sc.params["x"] == {"period": "fixed"}
    with pytest.raises(ValueError, match="takes at most 20 harmonics"):
        build_controller("nmss", "x", period="belt", harmonics=30)


def test_a_second_reset_runs_the_same_run(tmp_path):
    # The belt-following controllers, the one a switch brings in included, start each run at
    # the nominal period: a run does not depend on the periods the last one reached.
    from gantry_sim.rig.effects import Switch

    def run(env):
        env.reset()
        return [env.step().axes["x"].applied for _ in range(900)]

    switch = Switch(
        "x", 5.0, build_controller("nmss", "x", period="belt"), name="nmss -> nmss", kind="nmss"
    )
    env = GantryEnv(
        _controllers("belt"), belt=BeltProfile("step", change=0.05, at_s=1.0), effects=[switch]
    )
    first = run(env)
    assert run(env) == first


def test_references_cannot_be_given_with_a_belt_that_varies():
    with pytest.raises(ValueError, match="references cannot be given with a belt"):
        GantryEnv(_controllers("fixed"), belt=STEP, references={"z": np.full(200, 0.005)})
