import math

import numpy as np
import pytest

from controllers import InternalModel, ModelError

from .cases import CS1_D


def test_case_study_1_d_gives_the_printed_a_d():
    # Paper sec. 4.3: A_d first row [2.999, -2.999, 1].
    A_d, C_d = CS1_D.matrices()
    np.testing.assert_allclose(A_d[0], [2.999, -2.999, 1.0], atol=5e-4)
    np.testing.assert_array_equal(A_d[1:], [[1, 0, 0], [0, 1, 0]])
    np.testing.assert_array_equal(C_d, [[1, 0, 0]])


@pytest.mark.parametrize("harmonics", [(1,), (1, 2, 3), tuple(range(1, 6))])
def test_modal_and_companion_realize_the_same_polynomial(harmonics):
    comp = InternalModel(period=200, harmonics=harmonics, dc=True)
    modal = InternalModel(period=200, harmonics=harmonics, dc=True, realization="modal")
    A_c, _ = comp.matrices()
    A_m, _ = modal.matrices()
    np.testing.assert_allclose(np.poly(A_m), comp.polynomial(), atol=1e-8)
    np.testing.assert_allclose(np.poly(A_c), comp.polynomial(), atol=1e-8)


@pytest.mark.parametrize("realization", ["companion", "modal"])
def test_modes_generate_the_modelled_sinusoids(realization):
    # mu(k) = C_d A_d^k p(0) must satisfy D(q^-1) mu = 0 (eq. (10)).
    model = InternalModel(period=40, harmonics=(1, 3), dc=True, realization=realization)
    A, C = model.matrices()
    p = np.random.default_rng(0).standard_normal(model.order)
    mu = []
    for _ in range(80):
        mu.append(float((C @ p)[0]))
        p = A @ p
    d = model.polynomial()
    residual = np.convolve(mu, d, mode="valid")
    assert np.max(np.abs(residual)) < 1e-10


def test_modal_stays_well_conditioned_at_twenty_harmonics():
    modal = InternalModel(period=200, harmonics=tuple(range(1, 21)), realization="modal")
    eig = modal.check_roots(tol=1e-12)
    assert eig.size == 41
    A, _ = modal.matrices()
    _, vecs = np.linalg.eig(A)
    assert np.linalg.cond(vecs) < 10.0
    # The companion form of the same D is the fragile one (docs/explanation/departures.md).
    comp = InternalModel(period=200, harmonics=tuple(range(1, 21)))
    A_c, _ = comp.matrices()
    _, vecs_c = np.linalg.eig(A_c)
    assert np.linalg.cond(vecs_c) > 1e6


def test_from_polynomial_finds_the_modes():
    d = CS1_D.polynomial()
    model = InternalModel.from_polynomial(d)
    assert model.dc
    assert model.frequencies == pytest.approx((2 * math.pi / 200,))


@pytest.mark.parametrize(
    "kwargs,needle",
    [
        ({"period": 1, "harmonics": ()}, "period must be at least 2"),
        ({"period": 10, "harmonics": (5,)}, "harmonic 5 must satisfy 1 <= h < N/2"),
        ({"period": 10, "harmonics": (7,)}, "harmonic 7"),
        ({"period": 10, "harmonics": (0,)}, "harmonic 0"),
        ({"harmonics": (1,)}, "need a period"),
        ({"dc": False}, "no mode"),
        ({"frequencies": (math.pi,)}, "must lie in (0, pi)"),
        ({"frequencies": (0.3, 0.3)}, "appears twice"),
        ({"realization": "jordan"}, "known: companion, modal"),
        ({"period": 10, "harmonics": (1, 1)}, "must not repeat"),
    ],
)
def test_bad_internal_models_are_refused(kwargs, needle):
    with pytest.raises(ModelError) as info:
        InternalModel(**kwargs)
    assert needle in str(info.value)


def test_a_d_root_off_the_unit_circle_is_refused():
    with pytest.raises(ModelError, match="unit circle"):
        InternalModel.from_polynomial([1.0, -0.9])


# --- from_polynomial: the rules of its docstring -------------------------------------------


@pytest.mark.parametrize(
    "d",
    [[1.0], [2.0, -2.0], [1.0, float("nan")], [1.0, -1.0, float("inf")]],
    ids=["no-mode", "leading-not-1", "nan", "inf"],
)
def test_from_polynomial_refuses_coefficients_that_are_not_1_d1_dnd(d):
    # Documented: D's coefficients are [1, d1, ..., dnd], finite. [2, -2] has the root z = 1
    # of a valid DC model, so only the leading-coefficient rule refuses it.
    with pytest.raises(ModelError, match=r"D must be finite coefficients \[1, d1, \.\.\., dnd\]"):
        InternalModel.from_polynomial(d)


def test_from_polynomial_names_the_root_off_the_unit_circle():
    # D = 1 - 0.25 q^-1 has its one root at z = 0.25.
    with pytest.raises(ModelError, match="unit circle") as info:
        InternalModel.from_polynomial([1.0, -0.25])
    assert "(0.25+0j)" in str(info.value)


def test_from_polynomial_refuses_a_repeated_root_at_one():
    # (1 - q^-1)^2: the DC mode twice, not a simple root.
    with pytest.raises(ModelError, match="repeated root at z = 1"):
        InternalModel.from_polynomial([1.0, -2.0, 1.0])


def test_from_polynomial_refuses_the_nyquist_root_by_name():
    # 1 + q^-1 has its root at z = -1.
    with pytest.raises(ModelError, match=r"root at z = -1 \(Nyquist\)"):
        InternalModel.from_polynomial([1.0, 1.0])


@pytest.mark.parametrize("w", [0.3, 2.5, 3.0])
def test_from_polynomial_of_one_frequency_has_no_dc_and_keeps_the_realization(w):
    # 1 - 2 cos(w) q^-1 + q^-2: one mode at w, no DC; w near pi (2.5, 3.0) is still a
    # frequency, only z = -1 itself is Nyquist.
    d = [1.0, -2.0 * math.cos(w), 1.0]
    model = InternalModel.from_polynomial(d, realization="modal")
    assert model.dc is False
    assert model.frequencies == pytest.approx((w,), abs=1e-9)
    assert model.realization == "modal"
    A, C = model.matrices()
    c, s = math.cos(w), math.sin(w)
    np.testing.assert_allclose(A, [[c, -s], [s, c]], atol=1e-9)
    np.testing.assert_array_equal(C, [[1.0, 0.0]])


def test_check_roots_names_the_largest_of_the_off_circle_eigenvalues():
    # The companion form of 20 harmonics is documented to fail (docs/explanation/departures.md);
    # the message names three of the offending eigenvalues, the largest in modulus,
    # rounded to 6 decimals.
    comp = InternalModel(period=200, harmonics=tuple(range(1, 21)))
    A, _ = comp.matrices()
    eig = np.linalg.eigvals(A)
    largest = eig[np.argsort(-np.abs(eig), kind="stable")][:3]
    with pytest.raises(ModelError, match="too ill-conditioned") as info:
        comp.check_roots()
    text = str(info.value)
    shown = text[text.index("e.g. [") + len("e.g. [") : text.index("]")]
    named = [complex(z.strip()) for z in shown.split(", ")]
    assert len(named) == 3
    key = lambda z: (round(abs(z), 5), round(z.imag, 5))  # noqa: E731
    for got, want in zip(sorted(named, key=key), sorted(largest, key=key), strict=True):
        assert abs(got - want) < 1e-6


# --- __post_init__: the parameter rules and the normalized fields --------------------------


def test_fields_are_normalized_to_hashable_ints_tuples_and_bools():
    # A frozen dataclass a user hashes and compares: lists, float periods and truthy dc
    # give the same model as the canonical spelling.
    loose = InternalModel(period=200.0, harmonics=[1.0, 3], dc=1, frequencies=[0.25])
    canon = InternalModel(period=200, harmonics=(1, 3), dc=True, frequencies=(0.25,))
    assert loose == canon
    assert hash(loose) == hash(canon)
    assert type(loose.period) is int
    assert loose.harmonics == (1, 3) and all(type(h) is int for h in loose.harmonics)
    assert loose.frequencies == (0.25,)
    assert loose.dc is True
    assert InternalModel(dc=0, frequencies=np.array([0.25])).dc is False


@pytest.mark.parametrize(
    "kwargs,needle",
    [
        ({"period": 10, "harmonics": (1.5,)}, "harmonics must be whole numbers"),
        ({"period": 10, "harmonics": (True,)}, "harmonics must be whole numbers"),
        ({"period": 10.5, "harmonics": (1,)}, "period must be a whole number of samples"),
        ({"period": True, "dc": True}, "period must be a whole number of samples"),
        ({"period": 9, "harmonics": (5,)}, "1 <= h < N/2 = 4.5 "),
        ({"period": 10, "harmonics": (5,)}, "1 <= h < N/2 = 5 "),
        ({"dc": False, "frequencies": (0.0,)}, "must lie in (0, pi)"),
        ({"frequencies": (4.0,)}, "dc=True, and pi or above is at or past Nyquist"),
    ],
)
def test_more_bad_internal_models_are_refused_with_the_rule(kwargs, needle):
    with pytest.raises(ModelError) as info:
        InternalModel(**kwargs)
    assert needle in str(info.value)


def test_the_smallest_periods_are_accepted():
    # Documented: period N >= 2, harmonics 1 <= h < N/2. N = 2 (DC only) and N = 3 with h = 1
    # are the smallest legal models.
    assert InternalModel(period=2, dc=True).order == 1
    three = InternalModel(period=3, harmonics=(1,), dc=False)
    assert three.omegas == pytest.approx((2 * math.pi / 3,))


def test_a_model_without_modes_is_refused_with_the_rule():
    with pytest.raises(ModelError, match=r"^the internal model has no mode: set dc, harmonics"):
        InternalModel(dc=False)


@pytest.mark.parametrize(
    "dc,order,what",
    [(True, 1 + 2 * 151, "(DC and 151 frequencies)"), (False, 2 * 151, "(151 frequencies)")],
)
def test_an_internal_model_over_the_order_limit_names_its_modes(dc, order, what):
    # 150 harmonics and one further frequency: 151 frequencies, order 2 * 151 (+ 1 with DC),
    # above MAX_MODEL_ORDER = 2 * 150 + 1 when DC is in, and (302) above it without.
    with pytest.raises(ModelError) as info:
        InternalModel(period=400, harmonics=tuple(range(1, 151)), frequencies=(0.001,), dc=dc)
    text = str(info.value)
    assert f"the internal model has order {order} {what};" in text


# --- the limits, the realizations' entries and the messages, exactly -----------------------


def test_the_largest_internal_model_is_accepted():
    # Documented: at most 150 harmonics with DC, order MAX_MODEL_ORDER = 301, is designed.
    model = InternalModel(period=400, harmonics=tuple(range(1, 151)), dc=True)
    assert model.order == 301


def test_frequencies_are_the_same_mode_only_closer_than_1e_9():
    # 1e-9 and 2e-9 rad/sample are exactly the float 1e-9 apart: two modes; closer is one.
    assert InternalModel(dc=False, frequencies=(1e-9, 2e-9)).order == 4
    with pytest.raises(ModelError, match="appears twice"):
        InternalModel(dc=False, frequencies=(1e-9, 1.5e-9))


def test_companion_a_d_without_dc_has_the_negated_coefficients_in_its_first_row():
    # Eq. (11): D = 1 - 2 cos(w) q^-1 + q^-2 gives A_d = [[2 cos w, -1], [1, 0]], C_d = [1, 0].
    w = 2 * math.pi / 8
    A, C = InternalModel(period=8, harmonics=(1,), dc=False).matrices()
    np.testing.assert_allclose(A, [[2 * math.cos(w), -1.0], [1.0, 0.0]], rtol=1e-15)
    np.testing.assert_array_equal(C, [[1.0, 0.0]])


def test_modal_realization_with_dc_reads_each_mode_once():
    # The DC state first (a 1x1 block [1]), then a rotation per frequency; mu = C_d p is the
    # DC state plus each rotation's first component.
    w = 2 * math.pi / 8
    A, C = InternalModel(period=8, harmonics=(1,), dc=True, realization="modal").matrices()
    c, s = math.cos(w), math.sin(w)
    np.testing.assert_allclose(A, [[1.0, 0, 0], [0, c, -s], [0, s, c]], rtol=1e-15)
    np.testing.assert_array_equal(C, [[1.0, 1.0, 0.0]])


def test_check_roots_tolerance_is_inclusive():
    # Documented: the eigenvalues lie on the unit circle *within* tol. The DC model's one
    # eigenvalue is 1 exactly, on the circle within 0.
    eig = InternalModel(dc=True, realization="modal").check_roots(tol=0.0)
    np.testing.assert_array_equal(eig, [1.0])


def test_check_roots_message_states_the_count_the_tolerance_and_the_remedy():
    comp = InternalModel(period=200, harmonics=tuple(range(1, 21)))
    with pytest.raises(ModelError) as info:
        comp.check_roots()
    text = str(info.value)
    assert text.startswith("the companion realization of D has ")
    assert " of its 41 eigenvalues off the unit circle (tolerance 1e-06), e.g. [" in text
    assert text.endswith(
        "]: the companion form is too ill-conditioned for this many modes; use realization='modal'"
    )
    # The named eigenvalues are rounded to 6 decimals.
    shown = text[text.index("e.g. [") + len("e.g. [") : text.index("]")]
    for z in (complex(v.strip()) for v in shown.split(", ")):
        assert round(z.real, 6) == z.real and round(z.imag, 6) == z.imag


def test_from_polynomial_names_the_off_circle_root_to_6_decimals():
    # D = 1 - 0.1234567891 q^-1 has its root at z = 0.1234567891, named as 0.123457.
    with pytest.raises(ModelError) as info:
        InternalModel.from_polynomial([1.0, -0.1234567891])
    assert "roots [(0.123457+0j)] of D = [1.0, -0.1234567891] do not" in str(info.value)


def test_from_polynomial_messages_show_d_as_plain_numbers():
    # D is named by its coefficients as the user wrote them, not as numpy scalars'
    # reprs (numpy 2 spells a float64 "np.float64(1.0)").
    with pytest.raises(
        ModelError, match=r"^D = \[1\.0, -2\.0, 1\.0\] has a repeated root at z = 1$"
    ):
        InternalModel.from_polynomial([1.0, -2.0, 1.0])
    with pytest.raises(ModelError, match=r"^D = \[1\.0, 1\.0\] has a root at z = -1 \(Nyquist\)"):
        InternalModel.from_polynomial([1, 1])
    with pytest.raises(ModelError, match=r"dnd\]; got \[2\.0, -2\.0\]$"):
        InternalModel.from_polynomial([2.0, -2.0])
