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
    # The companion form of the same D is the fragile one (reference README sec. 2).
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
