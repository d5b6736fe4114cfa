"""The conveyor belt (gantry_sim.rig.belt) against independent expectations: its travel is
the integral of its speed, the parts ride on it at its speed, the task follows its pace (the
cycle's period measured from it, the parts arriving at its rate), every part that arrives is
accounted for, and the scenario's [belt] table."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.integrate import quad

from gantry_sim import GantryEnv, default_controllers
from gantry_sim.cli import main
from gantry_sim.config.scenario import ScenarioError, load_scenario
from gantry_sim.rig.belt import BELT_KINDS, MAX_BELT_ENCODER_M, Belt, BeltProfile, speed_changes
from gantry_sim.rig.effects import InputDisturbance
from gantry_sim.rig.task import TaskSpec

DT = TaskSpec().control_dt
SPACING = TaskSpec().part_spacing  # m: the parts' spacing on the belt

PROFILES = [
    BeltProfile("constant", speed_m_s=0.05),
    BeltProfile("step", speed_m_s=0.05, change=0.2, at_s=1.5),
    BeltProfile("step", speed_m_s=0.05, change=-0.3, at_s=0.0),
    BeltProfile("ramp", speed_m_s=0.05, change=0.25, at_s=1.0, duration_s=2.5),
    BeltProfile("ramp", speed_m_s=0.05, change=-0.4, at_s=0.5, duration_s=0.7),
    BeltProfile("wobble", speed_m_s=0.05, change=0.1, at_s=0.8, period_s=1.7),
    BeltProfile("wobble", speed_m_s=0.05, change=-0.6, at_s=0.0, period_s=3.0),
]
TIMES = [0.0, 0.3, 0.5, 0.8, 1.0, 1.2, 1.5, 2.0, 3.3, 3.5, 7.77, 25.0]


@pytest.fixture(scope="module")
def controllers():
    return default_controllers()


# --- the profile -------------------------------------------------------------------------------


@pytest.mark.parametrize("profile", PROFILES, ids=lambda p: f"{p.kind}{p.change:+}")
def test_travel_is_the_integral_of_the_speed(profile):
    corners = [profile.at_s, profile.at_s + profile.duration_s]
    for t in TIMES:
        inside = [c for c in corners if 0 < c < t]
        integral, error = quad(
            profile.speed, 0.0, t, points=inside or None, limit=200, epsabs=1e-14, epsrel=1e-13
        )
        assert error < 1e-11
        assert profile.travel(t) == pytest.approx(integral, rel=1e-10, abs=1e-13)
    for t0, t1 in ((0.0, 0.01), (1.0, 1.01), (1.43, 2.87), (2.0, 20.0)):
        mean = quad(profile.speed, t0, t1, points=[c for c in corners if t0 < c < t1] or None)
        assert profile.mean_speed(t0, t1) == pytest.approx(mean[0] / (t1 - t0), rel=1e-9)


def test_each_kind_has_its_described_speed():
    v = 0.05
    step = BeltProfile("step", speed_m_s=v, change=0.2, at_s=1.5)
    assert step.speed(1.4999) == v and step.speed(1.5) == step.speed(9.0) == v * 1.2
    ramp = BeltProfile("ramp", speed_m_s=v, change=0.25, at_s=1.0, duration_s=2.0)
    assert ramp.speed(1.0) == v
    assert ramp.speed(2.0) == pytest.approx(v * 1.125, rel=1e-15)
    assert ramp.speed(3.0) == ramp.speed(50.0) == pytest.approx(v * 1.25, rel=1e-15)
    wobble = BeltProfile("wobble", speed_m_s=v, change=0.1, at_s=1.0, period_s=4.0)
    assert wobble.speed(0.5) == v
    assert wobble.speed(2.0) == pytest.approx(v * 1.1, rel=1e-15)
    assert wobble.speed(4.0) == pytest.approx(v * 0.9, rel=1e-15)
    assert BeltProfile("constant", speed_m_s=v, change=0.5).speed(10.0) == v
    assert not BeltProfile("constant", change=0.5).varies
    assert not BeltProfile("step", change=0.0).varies
    assert all(BeltProfile(k, change=0.01).varies for k in BELT_KINDS if k != "constant")


@pytest.mark.parametrize("kind", BELT_KINDS)
@pytest.mark.parametrize("change", [-0.999, -0.5, 0.5, 0.999])
def test_the_speed_stays_positive(kind, change):
    p = BeltProfile(kind, speed_m_s=0.0575, change=change, at_s=0.3, duration_s=0.4, period_s=0.9)
    t = np.linspace(0.0, 5.0, 5001)
    speeds = np.array([p.speed(x) for x in t])
    assert speeds.min() > 0
    travel = np.array([p.travel(x) for x in t])
    assert np.all(np.diff(travel) > 0)  # the belt only ever moves forward


@pytest.mark.parametrize(
    ("kwargs", "error", "needle"),
    [
        ({"change": 1.0}, ValueError, "belt change must lie strictly between -1 and 1"),
        ({"change": -1.0}, ValueError, "belt change must lie strictly between -1 and 1"),
        ({"change": 1.5}, ValueError, "belt change must lie strictly between -1 and 1"),
        ({"at_s": -0.1}, ValueError, "belt at_s must be >= 0"),
        ({"speed_m_s": 0.0}, ValueError, "belt speed_m_s must be > 0"),
        ({"speed_m_s": -0.05}, ValueError, "belt speed_m_s must be > 0"),
        ({"duration_s": 0.0}, ValueError, "belt duration_s must be > 0"),
        ({"period_s": -1.0}, ValueError, "belt period_s must be > 0"),
        ({"encoder_resolution_m": -1e-5}, ValueError, "belt encoder_resolution_m must be >= 0"),
        ({"change": math.nan}, ValueError, "belt change must be finite"),
        ({"speed_m_s": math.inf}, ValueError, "belt speed_m_s must be finite"),
        ({"change": True}, TypeError, "belt change must be a number; got True"),
        ({"speed_m_s": False}, TypeError, "belt speed_m_s must be a number"),
        ({"at_s": "1.0"}, TypeError, "belt at_s must be a number; got '1.0'"),
        ({"kind": "sine"}, ValueError, "belt kind must be one of constant, step, ramp, wobble"),
        ({"kind": "Step"}, ValueError, "belt kind must be one of"),
        ({"kind": 1}, ValueError, "belt kind must be one of"),
        ({"kind": None}, ValueError, "belt kind must be one of"),
        # Finite, but not at its fastest, v (1 + |change|): 1.9e308 m/s overflows.
        (
            {"kind": "step", "speed_m_s": 1e308, "change": 0.9},
            ValueError,
            "belt speed_m_s must be finite at its fastest; got 1e+308",
        ),
        (
            {"kind": "wobble", "speed_m_s": 1e308, "change": -0.9},
            ValueError,
            "belt speed_m_s must be finite at its fastest; got 1e+308",
        ),
    ],
)
def test_bad_profiles_are_refused_with_the_rule(kwargs, error, needle):
    with pytest.raises(error) as info:
        BeltProfile(**kwargs)
    assert needle in str(info.value)


def test_the_belt_encoder_reads_whole_counts_and_measures_the_speed():
    profile = BeltProfile("step", change=0.03, at_s=1.0)
    belt = Belt(profile, DT)
    q = profile.encoder_resolution_m
    for k in range(300):
        t = k * DT
        belt.update(t)
        assert belt.position == profile.travel(t)
        n = round(belt.reading / q)
        assert abs(belt.reading - n * q) <= 1e-12 * max(belt.reading, q)
        # Rounded down to a count (to the last bit of the product count * resolution).
        assert -1e-12 * max(belt.position, q) <= belt.position - belt.reading < q * (1 + 1e-9)
    # Over the last 50 periods (0.5 s), all after the step: the speed within two counts.
    assert belt.measured_speed == pytest.approx(profile.speed(2.9), abs=2 * q / (50 * DT))
    exact = Belt(BeltProfile("ramp", change=0.1, encoder_resolution_m=0.0), DT)
    exact.update(0.37)
    assert exact.reading == exact.position == exact.profile.travel(0.37)


def test_a_belt_whose_fastest_speed_is_finite_is_accepted_up_to_the_largest_float():
    # The rule is the fastest speed, v (1 + |change|), finite: 1e308 m/s without a change
    # is finite at its fastest (and so is 9e307 m/s with a change of 0.9: 1.71e308).
    assert BeltProfile("step", speed_m_s=1e308, change=0.0).fastest == 1e308
    fast = BeltProfile("wobble", speed_m_s=9e307, change=0.9)
    assert fast.fastest == pytest.approx(9e307 * 1.9, rel=1e-15)


def test_the_encoder_resolution_may_be_its_documented_maximum():
    # "must be at most MAX_BELT_ENCODER_M": the maximum itself is accepted, just above it not.
    assert BeltProfile(encoder_resolution_m=MAX_BELT_ENCODER_M).encoder_resolution_m == 1e-3
    with pytest.raises(ValueError, match="at most"):
        BeltProfile(encoder_resolution_m=MAX_BELT_ENCODER_M * (1 + 1e-12))


def test_the_profiles_figures_are_python_floats_whatever_real_numbers_they_were_given():
    # Single-precision numbers (a NumPy float32 is a numbers.Real) are taken as the doubles
    # they are: the speed and the travel are then computed in double precision, as for a
    # float; whole numbers (a TOML "at_s = 1") are floats too.
    v32, c32, t32 = np.float32(0.0575), np.float32(0.25), np.float32(1.5)
    p = BeltProfile(
        "step", speed_m_s=v32, change=c32, at_s=t32, encoder_resolution_m=np.float32(1e-5)
    )
    for name in ("speed_m_s", "change", "at_s", "encoder_resolution_m"):
        assert type(getattr(p, name)) is float, name
    v, c, t0 = float(v32), float(c32), float(t32)
    assert p.speed(2.0) == v * (1 + c)
    assert p.travel(2.0 / 3.0) == v * (2.0 / 3.0)
    assert p.travel(100.0) == v * t0 + v * (1 + c) * (100.0 - t0)
    ints = BeltProfile("ramp", speed_m_s=1, change=0, at_s=2, duration_s=3, period_s=4)
    assert all(
        type(getattr(ints, n)) is float
        for n in ("speed_m_s", "change", "at_s", "duration_s", "period_s")
    )


def test_a_constant_belt_ignores_its_change_in_its_travel_too():
    # "constant: speed_m_s throughout", whatever change says (its speed is checked above):
    # the travel is v t.
    p = BeltProfile("constant", speed_m_s=0.05, change=0.5, at_s=1.0, period_s=3.0)
    for t in (0.0, 0.5, 1.0, 1.7, 2.5, 10.0):
        assert p.travel(t) == pytest.approx(0.05 * t, rel=1e-15, abs=1e-18)


def test_the_speed_changes_are_those_of_the_profile_with_their_speeds_named():
    # A step of +20 % at 1.5 s: one change, 50 -> 60 mm/s.
    (step,) = speed_changes(BeltProfile("step", speed_m_s=0.05, change=0.2, at_s=1.5))
    assert (step.time, step.speed_from, step.kind) == (1.5, 0.05, "belt_speed")
    assert step.speed_to == pytest.approx(0.06, rel=1e-15)
    assert "50 -> 60 mm/s" in step.text and "+20 %" in step.text
    # A ramp of -40 % from 1 s over 2.5 s: its start (50 -> 30 mm/s) and its end at 3.5 s.
    start, end = speed_changes(
        BeltProfile("ramp", speed_m_s=0.05, change=-0.4, at_s=1.0, duration_s=2.5)
    )
    assert (start.time, start.speed_from, start.kind) == (1.0, 0.05, "belt_speed")
    assert start.speed_to == pytest.approx(0.03, rel=1e-15)
    assert "50 -> 30 mm/s" in start.text and "-40 %" in start.text and "2.5 s" in start.text
    assert (end.time, end.kind) == (3.5, "belt_speed")
    assert end.speed_from == end.speed_to == pytest.approx(0.03, rel=1e-15)
    assert "30 mm/s" in end.text
    # A wobble of 15 % over 3 s from 0.8 s: one change, to its mean (the nominal speed).
    (wobble,) = speed_changes(
        BeltProfile("wobble", speed_m_s=0.05, change=-0.15, at_s=0.8, period_s=3.0)
    )
    assert (wobble.time, wobble.speed_from, wobble.speed_to) == (0.8, 0.05, 0.05)
    assert wobble.kind == "belt_speed"
    assert "50 mm/s" in wobble.text and "15 %" in wobble.text and "3 s" in wobble.text
    # None for a belt that does not vary.
    assert speed_changes(BeltProfile("constant", change=0.2)) == []
    assert speed_changes(BeltProfile("step", change=0.0)) == []


def test_the_belt_starts_each_run_on_the_centre_of_its_first_count():
    # The first estimate is the centre of the count read (reading + q / 2), within half a
    # count of the belt's true position; the belt's time is the time updated to.
    profile = BeltProfile(speed_m_s=0.0575)
    q = profile.encoder_resolution_m
    belt = Belt(profile, DT)
    for t0 in (0.0, 0.1234):
        belt.reset()
        belt.update(t0)
        assert belt.time == t0
        assert belt.estimate == pytest.approx(belt.reading + q / 2, rel=1e-12)
        assert abs(belt.estimate - belt.position) <= q / 2 * (1 + 1e-9)


def test_an_exact_encoder_gives_the_belts_position_as_its_estimate():
    # Resolution 0 reads the belt exactly: no count to track, the estimate is the position.
    profile = BeltProfile("ramp", change=0.3, at_s=0.2, duration_s=0.5, encoder_resolution_m=0.0)
    belt = Belt(profile, DT)
    for k in range(100):
        belt.update(k * DT)
        assert belt.estimate == belt.position == profile.travel(k * DT)


def test_a_belt_crawling_below_a_count_per_window_keeps_its_last_measured_speed():
    # 1 um/s: 0.5 um per 0.5 s window, under one 10 um count: the readings do not move and
    # the measured speed stays the nominal one (never 0, which no cycle period follows).
    profile = BeltProfile(speed_m_s=1e-6)
    belt = Belt(profile, DT)
    for k in range(3 * belt.window):
        belt.update(k * DT)
        assert belt.measured_speed == 1e-6


def test_a_control_period_longer_than_the_speed_window_measures_over_one_period():
    # The window is 0.5 s of periods, at least one: with 0.5 s periods the speed is that of
    # the last period, read exactly (resolution 0) on a step of +50 % at 1 s.
    profile = BeltProfile("step", speed_m_s=0.05, change=0.5, at_s=1.0, encoder_resolution_m=0.0)
    belt = Belt(profile, 0.5)
    assert belt.window == 1
    speeds = []
    for k in range(4):
        belt.update(0.5 * k)
        speeds.append(belt.measured_speed)
    assert speeds[0] == 0.05  # the nominal speed until a whole window has passed
    assert speeds[1:3] == [pytest.approx(0.05, rel=1e-12)] * 2
    assert speeds[3] == pytest.approx(0.075, rel=1e-12)  # [1 s, 1.5 s]: after the step


# --- the belt in the environment ---------------------------------------------------------------


def _step_and_watch(env, steps):
    """Run ``steps`` periods; per period the parts' X positions before and after it, its
    start time, the belt's speed set for it, the cycle's measured period, and the events."""
    ph = env.physics
    rows, events = [], []
    for _ in range(steps):
        before = np.array([ph.part_position(i)[0] for i in range(len(ph.parts))])
        t0 = ph.time
        s = env.step()
        after = np.array([ph.part_position(i)[0] for i in range(len(ph.parts))])
        rows.append((t0, ph.belt_speed(), before, after, env.cycle_period_samples))
        events += [e for e in s.events if hasattr(e, "part")]
    return rows, events


def _on_belt(events, end):
    """Per part: the intervals it lay on the belt, from its arrival to its pick or miss."""
    spans, since = [], {}
    for e in events:
        if e.kind == "arrived":
            assert e.part not in since
            since[e.part] = e.time
        elif e.kind in ("picked", "missed") and e.part in since:
            spans.append((e.part, since.pop(e.part), e.time))
    spans += [(i, t, end) for i, t in since.items()]
    return spans


def test_the_parts_ride_at_the_belts_speed(controllers):
    profile = BeltProfile("wobble", change=0.15, period_s=3.0)  # 0.049 to 0.066 m/s
    env = GantryEnv(controllers, belt=profile, noise_std=0.0)
    rows, events = _step_and_watch(env, 650)
    spans = _on_belt(events, 6.5)
    assert len(spans) >= 3
    checked, speeds = 0, []
    for t0, set_speed, before, after, _ in rows:
        assert set_speed == pytest.approx(profile.mean_speed(t0, t0 + DT), rel=1e-12)
        for part, arrived, left in spans:
            if arrived + 0.1 <= t0 and t0 + DT <= left:  # settled on the belt, not taken yet
                v = (after[part] - before[part]) / DT
                assert v == pytest.approx(profile.speed(t0 + DT / 2), rel=0.02)
                speeds.append(v)
                checked += 1
    assert checked > 150
    # The belt's speed did change while they rode: the check tells it from the nominal speed.
    assert max(speeds) > 1.1 * profile.speed_m_s and min(speeds) < 0.9 * profile.speed_m_s


@pytest.fixture(scope="module")
def speed_step(controllers):
    """A short run of belt-speed-step with its step early: +3 % at 1 s."""
    profile = BeltProfile("step", change=0.03, at_s=1.0)
    env = GantryEnv(controllers, belt=profile, noise_std=0.0)
    rows, events = _step_and_watch(env, 650)
    return profile, env, rows, events


def test_the_measured_cycle_period_follows_the_belt(speed_step):
    profile, env, rows, _ = speed_step
    before = SPACING / (profile.speed_m_s * DT)
    after = SPACING / (profile.speed(2.0) * DT)
    assert after == pytest.approx(200 / 1.03)
    for t0, _, _, _, period in rows:
        if t0 < 0.5:  # fewer than 50 periods of readings yet: counts' error up to 1/(k 57.5)
            assert period == pytest.approx(before, rel=0.02)
        elif t0 < 1.0:
            assert period == pytest.approx(before, rel=0.002)
        elif t0 >= 1.6:  # the speed window (0.5 s) holds only readings after the step
            assert period == pytest.approx(after, rel=0.002)
    assert env.cycle_period_samples == pytest.approx(after, rel=0.002)
    assert env.belt is not None and env.belt.measured_speed == pytest.approx(
        profile.speed(6.0), rel=0.002
    )


def test_parts_arrive_at_the_belts_rate(speed_step):
    profile, _, _, events = speed_step
    arrivals = [e.time for e in events if e.kind == "arrived"]
    assert len(arrivals) == 4
    # Fed at a fixed spacing on the belt: one part spacing of belt travel between arrivals.
    for a, b in itertools.pairwise(arrivals):
        assert profile.travel(b) - profile.travel(a) == pytest.approx(
            SPACING, abs=profile.speed(b) * DT * (1 + 1e-9)
        )
    # After the step: the time between them is the spacing over the new speed.
    period = SPACING / profile.speed(2.0)
    late = [t for t in arrivals if t > 1.0]
    assert len(late) >= 3
    for a, b in itertools.pairwise(late):
        assert abs((b - a) - period) <= DT * (1 + 1e-9)


def test_a_constant_belt_keeps_the_clock_cycle(controllers):
    env = GantryEnv(controllers, belt=BeltProfile(), noise_std=0.0)
    assert env.belt is None and env.cycle_period_samples == 200.0
    arrivals = [e.time for _ in range(650) for e in env.step().events if e.kind == "arrived"]
    assert np.diff(arrivals) == pytest.approx([2.0] * (len(arrivals) - 1), abs=1e-9)


def _accounted(env, events) -> tuple[int, int]:
    """Replay each part's events: every arrival ends picked, missed from the belt or still on
    it (where it lies in the scene), a picked part placed, missed beside the bin, or still
    carried. Returns the parts on the belt at the end and the misses from the belt."""
    state, from_belt = {}, 0
    for e in events:
        s = state.get(e.part, "parked")
        allowed = {
            "arrived": ("parked",),
            "picked": ("on_belt",),
            "missed": ("on_belt", "picked"),
            "placed": ("picked",),
        }[e.kind]
        assert s in allowed, f"{e.kind} of part {e.part} in state {s} at {e.time} s"
        from_belt += e.kind == "missed" and s == "on_belt"
        state[e.part] = {"arrived": "on_belt", "picked": "picked"}.get(e.kind, "parked")
    ph = env.physics
    on_belt = [i for i, s in state.items() if s == "on_belt"]
    for i in range(len(ph.parts)):
        x, y, z = ph.part_position(i)
        lying = abs(y - 0.35) < 0.05 and 0.1 < z < 0.13  # on the belt's surface
        assert lying == (i in on_belt), f"part {i} at {(x, y, z)}"
    return len(on_belt), from_belt


@pytest.mark.parametrize(
    ("speed", "varies"),
    [(0.7, False), (0.7, True)],
    ids=["clock", "following-the-belt"],
)
def test_parts_on_a_belt_too_fast_for_the_axes_are_counted_missed(controllers, speed, varies):
    """0.7 m/s: the X reference then stays inside its travel (-0.14 to 0.18 m) but asks for
    more than the X axis's top speed (10 V * kf / kv = 0.81 m/s) on its way to the pick."""
    task = TaskSpec(conveyor_speed=speed)
    belt = BeltProfile("wobble", speed_m_s=speed, change=0.01, period_s=5.0) if varies else None
    env = GantryEnv(controllers, task=task, belt=belt, noise_std=0.0)
    _, events = _step_and_watch(env, 650)
    c = env.counts
    assert c.arrived >= 3 and c.missed >= 1
    on_belt, from_belt = _accounted(env, events)
    assert from_belt == c.missed and c.arrived == c.picked + c.missed + on_belt


@pytest.mark.parametrize("axis", ["y", "z"])
@pytest.mark.parametrize("belt", [None, BeltProfile("step", change=0.03, at_s=1.0)])
def test_parts_the_gripper_is_held_away_from_are_counted_missed(controllers, axis, belt):
    # 30 V on the drive: at the drive's limit whatever the controller commands.
    env = GantryEnv(
        controllers,
        belt=belt,
        noise_std=0.0,
        effects=[InputDisturbance(axis, lambda t: 30.0)],
    )
    _, events = _step_and_watch(env, 750)
    c = env.counts
    assert c.arrived == 4 and c.picked == 0 and c.missed >= 3
    on_belt, from_belt = _accounted(env, events)
    assert from_belt == c.missed and on_belt <= 1
    assert c.arrived == c.picked + c.missed + on_belt


def test_every_part_is_accounted_for_in_a_normal_run(speed_step):
    _, env, _, events = speed_step
    c = env.counts
    assert c.picked >= 3
    on_belt, from_belt = _accounted(env, events)
    # Each arrival is picked, missed from the belt or still on it; the other misses are
    # picked parts that landed beside the bin.
    assert c.arrived == c.picked + from_belt + on_belt
    assert c.picked >= c.placed + (c.missed - from_belt)


@pytest.mark.parametrize("kind", ["step", "ramp"])
def test_a_belt_that_only_speeds_up_is_accepted(controllers, kind):
    profile = BeltProfile(kind, change=0.5, at_s=1.0)
    assert min(profile.speed(t) for t in np.linspace(0, 10, 101)) == profile.speed_m_s
    env = GantryEnv(controllers, belt=profile, noise_std=0.0)  # raises ValueError now
    for _ in range(300):
        env.step()
    assert env.counts.arrived >= 1


def test_a_belt_too_slow_for_the_pick_is_refused_naming_the_speed(controllers):
    # Slowing by 40 %: 0.0345 m/s, slower than the 0.046 m/s the pick needs.
    with pytest.raises(
        ValueError, match=r"its slowest speed 0\.0345 m/s .* faster than 0\.046 m/s"
    ):
        GantryEnv(controllers, belt=BeltProfile("step", change=-0.4, at_s=1.0))
    # A conveyor that would take the X reference outside its travel is refused too.
    with pytest.raises(
        ValueError, match=r"the x reference runs from .* outside the x axis's travel"
    ):
        GantryEnv(controllers, task=TaskSpec(conveyor_speed=2.0))
    with pytest.raises(ValueError, match="must be the task's conveyor_speed"):
        GantryEnv(controllers, belt=BeltProfile(speed_m_s=0.06))


# --- the scenario's [belt] table ---------------------------------------------------------------

GOOD = "[scenario]\ncycles = 1\n"


def _load(tmp_path, text):
    path = tmp_path / "belt.toml"
    path.write_text(GOOD + text)
    return load_scenario(path)


def test_the_belt_table_is_read(tmp_path):
    assert _load(tmp_path, "").belt == BeltProfile()
    sc = _load(
        tmp_path,
        '[task]\nconveyor_speed = 0.06\n[belt]\nkind = "ramp"\nchange = -0.1\nat_s = 3.0\n'
        "duration_s = 2.5\nencoder_resolution_m = 2e-5\n",
    )
    assert sc.belt == BeltProfile("ramp", 0.06, -0.1, 3.0, 2.5, 30.0, 2e-5)
    assert load_scenario("belt-speed-step").belt == BeltProfile("step", change=0.03, at_s=20.0)
    assert load_scenario("belt-speed-wobble").belt == BeltProfile(
        "wobble", change=0.02, period_s=30.0
    )
    assert load_scenario("pick-and-place").belt == BeltProfile()


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ('[belt]\nkind = "step"\nchange = 1.0\n', "belt.change must lie strictly between -1 and 1"),
        (
            '[belt]\nkind = "step"\nchange = -1.0\n',
            "belt.change must lie strictly between -1 and 1",
        ),
        ('[belt]\nkind = "step"\nchange = 2\n', "belt.change"),
        ("[belt]\nchange = 0.5\n", "belt.change is not used by a 'constant' belt"),
        ('[belt]\nkind = "step"\nperiod_s = 3.0\n', "belt.period_s is not used by a 'step' belt"),
        ('[belt]\nkind = "wobble"\nduration_s = 3.0\n', "belt.duration_s is not used"),
        (
            '[belt]\nkind = "step"\nchange = 0.1\nencoder_resolution_m = 0.05\n',
            "belt.encoder_resolution_m must be at most 0.001 m",
        ),
        (
            '[belt]\nkind = "sine"\n',
            'belt.kind must be one of constant, step, ramp, wobble; got "sine"',
        ),
        ("[belt]\nkind = 3\n", "belt.kind must be one of"),
        ('[belt]\nkind = "step"\nat_s = -1.0\n', "belt.at_s must be >= 0"),
        ('[belt]\nkind = "ramp"\nduration_s = 0\n', "belt.duration_s must be positive"),
        ('[belt]\nkind = "wobble"\nperiod_s = -2.0\n', "belt.period_s"),
        ("[belt]\nencoder_resolution_m = -1e-5\n", "belt.encoder_resolution_m must be >= 0"),
        ('[belt]\nkind = "step"\nchange = true\n', "belt.change must be a number"),
        ('[belt]\nkind = "step"\nat_s = "1"\n', "belt.at_s must be a number"),
        ('[belt]\nkind = "step"\nchange = nan\n', "belt.change must be a finite number"),
        ("[belt]\nspeed_m_s = 0.1\n", "unknown key belt.speed_m_s"),
    ],
)
def test_bad_belt_tables_name_the_key_path(tmp_path, capsys, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(GOOD + text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(path) in str(info.value) and needle in str(info.value)
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
