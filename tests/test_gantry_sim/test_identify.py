"""Identification of the simulated axes: frequency-response tests, fits, designs."""

import dataclasses
import json

import numpy as np
import pytest

from controllers import DiscretePlant
from gantry_sim.design.kinds import default_controllers
from gantry_sim.identification import sine_test
from gantry_sim.identification.fit import fit_transfer_function
from gantry_sim.identification.linearize import axis_frequency_response
from gantry_sim.identification.sine_test import (
    MAX_TEST_THREADS,
    default_test,
    discretize,
    estimate_frequency_response,
    estimate_frequency_responses,
    identify_axes,
    stream_threads,
)
from gantry_sim.identification.store import load_identified, save_identified
from gantry_sim.paper.case_studies import CASE_STUDY_1_A, CASE_STUDY_1_B_MM
from gantry_sim.rig.axis_models import AXIS_MODELS
from gantry_sim.rig.axis_rig import IDEAL, servo_rig
from gantry_sim.rig.mjcf import AXES
from gantry_sim.rig.physics import GantryPhysics
from gantry_sim.rig.run import run_gantry
from gantry_sim.rig.servo import DRIVES


@pytest.fixture(scope="module")
def physics():
    return GantryPhysics()


@pytest.fixture(scope="module")
def identified(physics):
    return identify_axes(AXES, physics=physics)


@pytest.fixture(scope="module")
def identified_without_noise(physics):
    tests = {a: dataclasses.replace(default_test(physics, a), noise_std=0.0) for a in AXES}
    return identify_axes(AXES, tests=tests, physics=physics)


@pytest.mark.parametrize("axis", AXES)
def test_sine_tests_agree_with_the_linearized_model(identified, physics, axis):
    # Issue 4: within 0.5 dB and 3 degrees at every test frequency (with 10 um sensor noise).
    frf = identified[axis].frf
    assert frf.freq_hz.size >= 30 and frf.freq_hz[0] == 0.5 and frf.freq_hz[-1] == 40.0
    q = frf.response / axis_frequency_response(axis, frf.freq_hz, physics)
    # Z's 2 N Coulomb friction (servo_rig; the linearization has none) raises its measured
    # response by up to 0.65 dB at 0.5 Hz and 0.16 dB at 40 Hz; without it the two agree
    # within 0.001 dB (measured with the noise off).
    assert np.max(np.abs(20 * np.log10(np.abs(q)))) < (1.0 if axis == "z" else 0.5)
    assert np.max(np.abs(np.angle(q, deg=True))) < 3.0
    # Travel and drive kept within the test's bounds: on the servo drives, under the
    # amplitude whose proportional force is 0.8 of the peak rating.
    assert np.max(frf.amplitude_v) <= default_test(physics, axis).max_drive
    gain = physics.model.actuator_gainprm[physics.actuator_index(axis), 0]
    assert np.max(frf.amplitude_v) * gain <= 0.8 * DRIVES[axis].peak_force_n * (1 + 1e-12)


def test_noise_free_sine_tests_equal_the_linearization(physics):
    test = dataclasses.replace(default_test(physics, "x"), noise_std=0.0, freq_hz=(1.0, 10.0, 30.0))
    # On the ideal rig: the estimator alone (X's friction and ripple move its response at
    # the servo test's 0.22 V by 0.5 % at 30 Hz).
    frf = estimate_frequency_response("x", test, physics, dict(IDEAL))
    q = frf.response / axis_frequency_response("x", frf.freq_hz, physics)
    np.testing.assert_allclose(np.abs(q), 1.0, atol=1e-3)
    np.testing.assert_allclose(np.angle(q, deg=True), 0.0, atol=0.05)


@pytest.mark.parametrize("noise", ["with noise", "without noise"])
def test_every_order_tried_is_stable_and_the_chosen_one_is_supported(
    identified, identified_without_noise, noise
):
    """Every candidate order of every axis, with the test's 10 um noise and without it: no
    pole in the right half-plane (the fit is stable by construction), and the chosen order
    the one the criterion names (the fewest coefficients within twice the best held-out
    error of the supported candidates)."""
    found = identified if noise == "with noise" else identified_without_noise
    for axis in AXES:
        ident = found[axis]
        selection = ident.provenance["orders"]["selection"]
        assert selection is not None and len(selection["candidates"]) == 35
        for c in ident.selection.candidates:
            if c.model is not None:  # fitted (not refused)
                moving = c.model.poles[1:]
                assert np.all(moving.real < 0), (axis, c.poles, c.zeros, moving)
        supported = [c for c in selection["candidates"] if c["supported"]]
        best = min(c["held_out_rms"] for c in supported)
        within = [c for c in supported if c["held_out_rms"] <= 2 * best]
        fewest = min(c["coefficients"] for c in within)
        chosen = ident.provenance["orders"]
        pick = next(
            c for c in within if (c["poles"], c["zeros"]) == (chosen["poles"], chosen["zeros"])
        )
        assert pick["coefficients"] == fewest
        assert np.all(ident.model.poles[1:].real < 0) and ident.model.poles[0] == 0


def test_y_is_the_linearized_mjcf_between_the_test_frequencies(identified, physics):
    """Y's chosen model against the MJCF's linearization from 0.5 to 40 Hz, on frequencies
    the fit never saw (a dense grid between the test's): within 0.5 dB and 3 degrees."""
    ident = identified["y"]
    f = np.geomspace(0.5, 40.0, 400)
    f = f[~np.isin(np.round(f, 6), np.round(ident.frf.freq_hz, 6))]
    q = ident.model.response(f) / axis_frequency_response("y", f, physics)
    assert np.max(np.abs(20 * np.log10(np.abs(q)))) < 0.5
    assert np.max(np.abs(np.angle(q, deg=True))) < 3.0


def test_all_axes_at_once_are_each_axis_alone(physics):
    """The three axes' tests run at once give each axis's response as its own test alone
    (the axes are orthogonal prismatic joints: no drive moves another axis)."""
    test = dataclasses.replace(default_test(physics, "x"), freq_hz=(1.0, 10.0, 30.0))
    tests = {a: dataclasses.replace(default_test(physics, a), freq_hz=test.freq_hz) for a in AXES}
    together = estimate_frequency_responses(AXES, tests, physics)
    for a in AXES:
        alone = estimate_frequency_response(a, tests[a], physics)
        np.testing.assert_allclose(together[a].response, alone.response, rtol=1e-9)
        np.testing.assert_allclose(together[a].amplitude_v, alone.amplitude_v, rtol=1e-12)


def test_the_points_standard_deviation_is_the_scatter_of_repeated_tests(physics):
    """Each point's standard deviation, from one test's residual, against the scatter of the
    same test repeated with 8 noise seeds (the rig's own response aside, the noise alone:
    the ideal rig, 100 um of noise so that it dominates)."""
    freq = (2.0, 20.0)
    base = dataclasses.replace(default_test(physics, "y"), freq_hz=freq, noise_std=100e-6)
    runs = [
        estimate_frequency_response("y", dataclasses.replace(base, seed=s), physics, dict(IDEAL))
        for s in range(8)
    ]
    scatter = np.sqrt(
        np.mean(
            np.abs(
                np.array([r.response for r in runs]) - np.mean([r.response for r in runs], axis=0)
            )
            ** 2,
            axis=0,
        )
        * 8
        / 7
    )
    predicted = np.mean([r.std for r in runs], axis=0)
    np.testing.assert_allclose(scatter, predicted, rtol=0.5)


@pytest.fixture(scope="module")
def x_at_the_authors_order(identified):
    """X's response fitted at the authors' order, 7 poles and 3 zeros (paper sec. 4.1),
    and its ZOH (``gantry-sim identify --order 7,3``)."""
    frf = identified["x"].frf
    model = fit_transfer_function(frf.freq_hz, frf.response, poles=7, zeros=3)
    return model, discretize(model, 0.01)


def test_fitted_x_model_matches_g_x(x_at_the_authors_order):
    model, _ = x_at_the_authors_order
    f = np.geomspace(0.5, 40.0, 80)
    q = model.response(f) / AXIS_MODELS["x"].response(f)
    assert np.max(np.abs(20 * np.log10(np.abs(q)))) < 1.0
    assert np.max(np.abs(np.angle(q, deg=True))) < 5.0

    # Its modes below 40 Hz within 3 % in frequency of G_x's (16.9 and 37.8 Hz).
    def modes(poles):
        p = np.asarray(poles)
        wn = np.abs(p[np.imag(p) > 0]) / (2 * np.pi)
        return np.sort(wn[wn < 40.0])

    want = modes(AXIS_MODELS["x"].poles)
    got = modes(model.poles)
    assert want.size == 2 and got.size == 2
    np.testing.assert_allclose(got, want, rtol=0.03)


def test_x_discretization_matches_the_papers_coefficients(x_at_the_authors_order):
    # Paper sec. 4.1 (b in mm per volt, so times 1e-3 for metres), by frequency response.
    paper = DiscretePlant(a=CASE_STUDY_1_A, b=[b * 1e-3 for b in CASE_STUDY_1_B_MM], dt=0.01)
    _, plant = x_at_the_authors_order
    assert plant.n == 7 and len(plant.b) == 7
    w = 2 * np.pi * np.geomspace(0.5, 40.0, 40) * 0.01
    q = plant.frequency_response(w) / paper.frequency_response(w)
    assert np.max(np.abs(20 * np.log10(np.abs(q)))) < 1.0
    assert np.max(np.abs(np.angle(q, deg=True))) < 5.0


def test_model_files_round_trip_with_provenance(identified, tmp_path):
    path = save_identified(identified["y"], tmp_path / "y")
    doc = json.loads(path.read_text())
    assert {"zeros", "poles", "gain"} <= set(doc["continuous"])
    assert {"a", "b", "dt"} <= set(doc["discrete"])
    assert {"date", "test", "amplitude_v", "fit_error"} <= set(doc["provenance"])
    plant, _ = load_identified("y", tmp_path)
    assert plant == identified["y"].plant
    header = (tmp_path / "y" / "frf.csv").read_text().splitlines()[0]
    assert header == "freq_hz,magnitude,phase_deg,std"
    orders = doc["provenance"]["orders"]
    assert orders["poles"] == identified["y"].model.poles.size
    assert {"criterion", "held_out_hz", "candidates"} <= set(orders["selection"])
    band = doc["provenance"]["error_band"]
    assert len(band["relative"]) == len(band["freq_hz"]) == identified["y"].frf.freq_hz.size


@pytest.fixture(scope="module")
def identified_as_shipped(identified):
    """The identification at the orders the shipped models record (the criterion's choice,
    ``gantry-sim identify``: x=5,4 y=5,4 z=3,1): the same tests, fitted at those orders."""
    out = {}
    for a in AXES:
        recorded = load_identified(a)[1]["provenance"]["orders"]
        frf = identified[a].frf
        model = fit_transfer_function(
            frf.freq_hz, frf.response, poles=recorded["poles"], zeros=recorded["zeros"]
        )
        out[a] = dataclasses.replace(identified[a], model=model, plant=discretize(model, 0.01))
    return out


@pytest.mark.parametrize("axis", AXES)
def test_shipped_models_are_the_identification(identified_as_shipped, axis):
    plant, doc = load_identified(axis)
    w = 2 * np.pi * np.geomspace(0.5, 40.0, 20) * 0.01
    q = plant.frequency_response(w) / identified_as_shipped[axis].plant.frequency_response(w)
    np.testing.assert_allclose(np.abs(q), 1.0, atol=1e-6)
    assert doc["provenance"]["model_file"] == "scene-servo.xml"
    # Identified on the rig with its effects, as the runs simulate it.
    assert doc["provenance"]["rig"] == {a: dataclasses.asdict(r) for a, r in servo_rig().items()}


@pytest.mark.slow
def test_pick_and_place_with_controllers_from_the_identified_models():
    controllers = default_controllers()
    assert all(c.analysis.stable for c in controllers.values())
    run = run_gantry(controllers, cycles=30, seed=0)
    assert run.counts.picked == 30 and run.counts.missed == 0
    for axis in AXES:
        rms = run.axes[axis].rms_by_cycle(run.task.samples_per_cycle)
        assert rms[-1] <= rms[0] / 5
        assert np.all(rms[5:] < 30e-6)


def test_identify_on_the_ideal_damper_drives_tests_gantry_xml(tmp_path):
    """``--drive ideal-damper`` identifies the earlier drives (scene.xml, their rig and their
    orders), not the default servo drives."""
    from gantry_sim.cli import main
    from gantry_sim.rig.axis_rig import RIG

    assert main(["identify", "--axis", "x", "--drive", "ideal-damper", "--out", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "x" / "model.json").read_text())
    assert doc["provenance"]["model_file"] == "scene.xml"
    assert doc["provenance"]["rig"]["x"] == dataclasses.asdict(RIG["x"])
    assert doc["provenance"]["test"]["max_drive"] == 2.0  # no servo amplitude cap


def test_identify_refuses_a_bad_out_before_any_test_runs(tmp_path, capsys, monkeypatch):
    from gantry_sim.cli import main
    from gantry_sim.identification import sine_test

    def never(*args, **kwargs):
        raise AssertionError("a sine test ran")

    monkeypatch.setattr(sine_test, "identify_axes", never)
    afile = tmp_path / "afile"
    afile.write_text("")
    assert main(["identify", "--axis", "x", "--out", str(afile)]) == 2
    assert f"--out {afile} is not a directory" in capsys.readouterr().err
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "status.json").write_text("{}")
    assert main(["identify", "--axis", "x", "--out", str(tmp_path / "run")]) == 2
    assert "holds a gantry-sim run" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("value", "needle"),
    [
        (
            "3",
            "must be [AXIS=]auto or [AXIS=]POLES,ZEROS in ASCII digits (like 7,3 or y=5,4); "
            "got '3'",
        ),
        ("w=3,1", "names an axis that is not x, y or z; got 'w=3,1'"),
        ("7,3,1", "got '7,3,1'"),
        (
            "1,0",
            "must have 2 to 12 poles (one at the origin) and fewer zeros than poles; got '1,0'",
        ),
        ("3,3", "fewer zeros than poles; got '3,3'"),
        ("13,1", "got '13,1'"),
        ("\u0667,3", "in ASCII digits"),
        ("Auto", "got 'Auto'"),
    ],
)
def test_a_bad_order_exits_2_before_any_test(value, needle, tmp_path, capsys):
    from gantry_sim.cli import main

    try:
        code = main(["identify", "--axis", "z", "--order", value, "--out", str(tmp_path / "m")])
    except SystemExit as exc:  # refused by the parser
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert "--order" in err and needle in err and "Traceback" not in err
    assert not (tmp_path / "m").exists()


@pytest.mark.parametrize(
    ("orders", "needle"),
    [
        (["3,1", "auto"], "--order without an axis is given more than once"),
        (["z=3,1", "z=4,2"], "--order names axis z twice"),
        (["x=7,3"], "--order names axis x, which --axis does not identify"),
    ],
)
def test_orders_that_contradict_each_other_exit_2(orders, needle, tmp_path, capsys):
    from gantry_sim.cli import main

    argv = ["identify", "--axis", "z", "--out", str(tmp_path / "m")]
    for value in orders:
        argv += ["--order", value]
    assert main(argv) == 2
    assert needle in capsys.readouterr().err
    assert not (tmp_path / "m").exists()


def test_a_given_order_is_fitted_and_said(tmp_path, capsys):
    from gantry_sim.cli import main

    argv = ["identify", "--axis", "z", "--order", "z=3,2", "--order", "7,3", "--out", str(tmp_path)]
    assert main(argv) == 0
    assert "3 poles and 2 zeros (given; the criterion chooses 3 and 1)" in capsys.readouterr().out
    doc = json.loads((tmp_path / "z" / "model.json").read_text())
    assert len(doc["continuous"]["poles"]) == 3 and len(doc["continuous"]["zeros"]) == 2
    assert doc["provenance"]["orders"]["given"] is True
    assert doc["provenance"]["orders"]["selection"]["chosen"] == [3, 1]
    assert not (tmp_path / "x").exists()


def test_the_shipped_orders_are_those_of_the_shipped_models():
    """What a re-identified sweep fits at on the servo drives: each model file's own numbers
    of continuous poles and zeros."""
    from gantry_sim.identification.store import shipped_orders

    for axis, (poles, zeros) in shipped_orders().items():
        doc = load_identified(axis)[1]
        assert (poles, zeros) == (len(doc["continuous"]["poles"]), len(doc["continuous"]["zeros"]))


def test_a_given_order_without_comparison_skips_the_criterion(identified, physics):
    found = identify_axes(("z",), orders=(3, 1), physics=physics, compare=False)["z"]
    assert found.selection is None and found.provenance["orders"]["selection"] is None
    assert found.model.poles.size == 3 and found.model.zeros.size == 1


def test_the_test_frequencies_hold_each_harmonic_the_internal_model_holds():
    # The learning factor is set at the internal model's harmonics (DC and h / T, T the 2 s
    # cycle): the sine tests measure the axis at each of them, then up to 40 Hz.
    from gantry_sim.design.kinds import default_internal_model
    from gantry_sim.identification.sine_test import SineTest
    from gantry_sim.rig.task import TaskSpec

    f = np.asarray(SineTest().freq_hz)
    im = default_internal_model()
    harmonics = np.asarray(im.harmonics) / (im.period * 0.01)
    np.testing.assert_allclose(harmonics, np.arange(1, 11) * 0.5)
    assert np.all(np.isin(np.round(harmonics, 6), f))
    # Their band, 0.5 to 5 Hz, on a grid of half their spacing: the midpoints too.
    np.testing.assert_array_equal(f[f <= 5.0], np.arange(2, 21) / 4)
    assert f.size == 33 and f[-1] == 40.0 and np.all(np.diff(f) > 0)
    # The band holds the references' power (the ZPETC's band): all but 1.3e-5 of it on Z.
    for axis, r in TaskSpec().references().items():
        power = np.abs(np.fft.rfft(r - r.mean())) ** 2
        within = power[np.fft.rfftfreq(r.size, 0.01) <= 5.0].sum() / power.sum()
        assert within > 1 - 2e-5, axis


def _min_distance_from_critical_point(plant, controller) -> float:
    from ..test_controllers.independent_margins import loop_response

    theta = (np.arange(20_000) + 0.5) * np.pi / 20_000
    L = loop_response(plant, controller)(theta)
    return float(np.min(np.abs(1 + L[np.isfinite(L)])))


def test_y_observer_weights_keep_the_nmss_off_the_critical_point():
    # Y's shipped model holds its 37 Hz flexible mode; with X's and Z's observer weights
    # (r = 1e-4, every mode alike) the NMSS designed from it comes within 0.27 of -1 there;
    # with Y's own (r = 1e-3, harmonic h weighed by h^-2) it keeps above 0.38: min |1 + L|
    # by the tests' own evaluation of L on the design model.
    from gantry_sim.design.kinds import axis_weights as weights_of
    from gantry_sim.design.kinds import (
        build_controller,
        build_model_controller,
        default_internal_model,
        design_model,
    )

    plant = design_model("y")
    y = weights_of(plant, "y")
    np.testing.assert_allclose(
        np.diag(y.observer_state_weight),
        [1.0] + [h**-2.0 for h in range(1, 11) for _ in (0, 1)],
        rtol=1e-15,
    )
    shipped = _min_distance_from_critical_point(plant, build_controller("nmss", "y"))
    as_x = dataclasses.replace(
        y,
        observer_state_weight=1.0,
        observer_input_weight=weights_of(plant, "x").observer_input_weight,
    )
    at_x_weights = _min_distance_from_critical_point(
        plant, build_model_controller("nmss", plant, default_internal_model(), weights=as_x)
    )
    assert shipped > 0.38 and at_x_weights < 0.27
    # The minimal design's observer holds the plant's states first, weighed by 1.
    from gantry_sim.design.kinds import minimal_weights

    r = plant.canonical_matrices()[0].shape[0]
    np.testing.assert_array_equal(
        np.diag(minimal_weights(plant, "y").observer_state_weight),
        np.concatenate((np.ones(r), np.diag(y.observer_state_weight))),
    )


@pytest.mark.parametrize("axis", AXES)
def test_each_axis_nmss_keeps_a_modulus_margin_above_035_on_the_mjcf(axis):
    # The design requirement the observer weights were chosen for, on the MJCF's
    # linearization of each axis (the loop as run builds it, `gantry-sim analyze`): Y 0.39,
    # X 0.67, Z 0.82.
    from gantry_sim.runs.analysis import analyse_source

    _, (analysis,) = analyse_source("pick-and-place", axis=axis)
    assert analysis.report["margins_mjcf"]["modulus_margin"] >= 0.35


def test_the_sine_tests_give_the_same_bits_in_any_number_of_threads():
    """The stream's runs stepped in 1, 2 or 3 threads (each on a copy of the physics) give
    the same responses, standard deviations and amplitudes bit for bit, on a rig whose
    parameters were changed (the copies must carry them) with the rig's effects on."""
    ph = GantryPhysics()
    ph.scale_rig_parameter("y.mass", 1.2)
    ph.set_rig_parameter("x.peak_force", 900.0)
    freq = (0.5, 1.0, 3.0, 9.0, 27.0)
    tests = {a: dataclasses.replace(default_test(ph, a), freq_hz=freq) for a in AXES}
    runs = [estimate_frequency_responses(AXES, tests, ph, threads=n) for n in (1, 2, 3)]
    for a in AXES:
        first = runs[0][a]
        for other in runs[1:]:
            for field in ("response", "std", "amplitude_v"):
                assert getattr(other[a], field).tobytes() == getattr(first, field).tobytes()
    nominal = estimate_frequency_responses(AXES, tests, GantryPhysics(), threads=1)
    assert not np.array_equal(nominal["y"].response, runs[0]["y"].response)  # Y's mass counts


class _FailingPhysics(GantryPhysics):
    """A physics whose open loop fails on the runs of the given lengths (steps)."""

    failing: frozenset = frozenset()

    def open_loop(self, controls):
        if len(controls) in self.failing:
            raise ValueError(f"run of {len(controls)} steps")
        return super().open_loop(controls)


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_a_failing_run_raises_the_first_failure_in_run_order(threads):
    """Whatever the number of threads, the failure raised is that of the first failing run
    in the stream's order (the one a single thread stepping them in order meets first), and
    the physics is left usable."""
    ph = _FailingPhysics()
    for a, r in servo_rig().items():
        ph.set_axis_rig(a, r)
    lengths = np.array([300, 500, 400, 200, 600])
    controls = np.zeros((lengths.size, lengths.max(), ph.model.nu))
    _FailingPhysics.failing = frozenset({400, 600})  # runs 2 and 4
    try:
        with pytest.raises(ValueError, match="run of 400 steps"):
            sine_test._stepped(ph, controls, lengths, threads)
    finally:
        _FailingPhysics.failing = frozenset()
    controls[:, :, :] = 0.5
    fresh = GantryPhysics()
    for a, r in servo_rig().items():
        fresh.set_axis_rig(a, r)
    again = sine_test._stepped(ph, controls, lengths, threads)
    assert again.tobytes() == sine_test._stepped(fresh, controls, lengths, 1).tobytes()


@pytest.mark.parametrize(
    ("value", "error", "needle"),
    [(0, ValueError, "at least 1"), (True, TypeError, "int >= 1"), (2.0, TypeError, "int >= 1")],
)
def test_the_threads_must_be_a_whole_number_from_one(value, error, needle):
    with pytest.raises(error, match=needle):
        stream_threads(value)
    assert 1 <= stream_threads() <= MAX_TEST_THREADS


def test_a_callers_physics_steps_as_before_after_tests_on_another_rig():
    """Sine tests on the rig's effects, run on a caller's physics set to the ideal rig, give
    it back as it was: from the same state, it steps as a physics that was never tested, at
    once and without a reset (the native stepper's physics-rate forces restored too)."""
    import mujoco

    untested, tested = GantryPhysics(), GantryPhysics()
    for a in AXES:
        untested.set_axis_rig(a, IDEAL[a])
        tested.set_axis_rig(a, IDEAL[a])
    tests = {a: dataclasses.replace(default_test(tested, a), freq_hz=(2.0, 5.0)) for a in AXES}
    estimate_frequency_responses(AXES, tests, tested, dict(servo_rig()), threads=1)
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.zeros(mujoco.mj_stateSize(untested.model, spec))
    untested.data.ctrl[:] = 0.7
    untested.step(50)
    mujoco.mj_getState(untested.model, untested.data, state, spec)
    mujoco.mj_setState(tested.model, tested.data, state, spec)
    untested.step(200)
    tested.step(200)
    assert tested.data.qpos.tobytes() == untested.data.qpos.tobytes()
    assert tested.model.dof_frictionloss.tobytes() == untested.model.dof_frictionloss.tobytes()
