"""g, h, g2_bound, slider_k4_bound at hand-computed values, identities between them, reports."""

import math

import numpy as np
import pytest

import stabjax
from stabjax import theory
from stabjax.laws import LAWS, default_law


def test_h_hand_computed_values():
    # h(4, -0.2, 0.5, 5): s = 1+κ-ν = 0.3, (l+1)s+κ = 1.3, exponent (l-1)·1.3/(l s) = 3.25
    expected = 2 * 4 * 0.3**2 / 1.3 * 2**3.25 * 5 ** (1 / 0.3)
    assert expected == pytest.approx(1126.25, abs=0.01)
    assert stabjax.h(4, -0.2, 0.5, 5) == pytest.approx(expected, rel=1e-12)
    # h(3, -0.1, 0.5, 5): s = 0.4, (l+1)s+κ = 1.5, exponent 2·1.5/1.2 = 2.5
    expected = 2 * 3 * 0.4**2 / 1.5 * 2**2.5 * 5**2.5
    assert expected == pytest.approx(202.39, abs=0.01)
    assert stabjax.h(3, -0.1, 0.5, 5) == pytest.approx(expected, rel=1e-12)


def test_g_hand_computed_value_and_reduction_of_h():
    # g(2, -0.25, 1): 1+κ = 0.75, (l+1)(1+κ)+κ = 2, 2l(1+κ)²/2 = 1.125, 2^{1·2/1.5}
    assert stabjax.g(2, -0.25, 1) == pytest.approx(1.125 * 2 ** (4 / 3), rel=1e-12)
    # k1^{1/(1+κ)} scaling
    assert stabjax.g(2, -0.25, 3) == pytest.approx(1.125 * 2 ** (4 / 3) * 3 ** (4 / 3), rel=1e-12)
    for l, kappa, k1 in [(2.0, -0.25, 1.7), (5.0, -0.4, 0.3), (1.3, -0.1, 12.0)]:
        assert stabjax.h(l, kappa, 0.0, k1) == pytest.approx(stabjax.g(l, kappa, k1), rel=1e-12)


def test_g2_bound_hand_value_and_identity_with_g():
    # κ = -0.25: (1-κ²)/(2+κ) = 0.9375/1.75, exponent (1+1-0.1875)/0.9375 = 1.9333…
    expected = 0.9375 / 1.75 * 2 ** (1.8125 / 0.9375) * 2.0 ** (1 / 0.75)
    assert stabjax.g2_bound(-0.25, 2.0) == pytest.approx(expected, rel=1e-12)
    for kappa in (-0.45, -0.3, -0.1, -0.01):
        for k1 in (0.2, 1.0, 7.5):
            l = (1 - kappa) / (1 + kappa)
            assert stabjax.g2_bound(kappa, k1) == pytest.approx(stabjax.g(l, kappa, k1), rel=1e-12)


def test_slider_k4_bound_identity_with_g():
    assert stabjax.slider_k4_bound(-0.1, 3.0) == pytest.approx(2**0.2 * 3 ** (1 / 0.9), rel=1e-12)
    for kappa2 in (-0.15, -0.05):
        for k3 in (0.5, 1.0, 4.0):
            expected = stabjax.g(1 / (1 + kappa2), kappa2, k3)
            assert stabjax.slider_k4_bound(kappa2, k3) == pytest.approx(expected, rel=1e-12)


def test_bounds_broadcast_elementwise():
    k1 = np.array([0.5, 1.0, 2.0])
    got = stabjax.g(2.0, -0.25, k1)
    assert got.shape == (3,)
    np.testing.assert_allclose(got, [stabjax.g(2.0, -0.25, k) for k in k1], rtol=1e-14)


def test_di_desingularized_report_at_the_bound():
    bound = stabjax.g(2.0, -0.25, 1.0)
    report = stabjax.laws.di_desingularized(-0.25, 2.0, 1.0, bound * 1.01).theory()
    assert report.holds is True
    assert float(report["k2_bound"].rhs) == pytest.approx(1.125 * 2 ** (4 / 3), rel=1e-12)
    below = stabjax.laws.di_desingularized(-0.25, 2.0, 1.0, bound * 0.99).theory()
    assert below.holds is False
    assert below["k2_bound"].holds is False
    assert below.as_dict()["k1_positive"] is True
    assert "FAILS" in str(below) and "eq:condition_gain" in str(below)


def test_unicycle_figure_parameters_violate_k3_bound():
    # the caption of the planned figure: T = 2, ν = .5, κ1 = -.5, κ2 = -.1, l = 3, k1 = 10, k2 = k3 = 5
    law = stabjax.laws.unicycle(2.0, 0.5, -0.5, -0.1, 3.0, 10.0, 5.0, 5.0)
    report = law.theory()
    assert report["k3_bound"].holds is False
    assert float(report["k3_bound"].rhs) == pytest.approx(2 * 3 * 0.16 / 1.5 * 2**2.5 * 5**2.5, rel=1e-12)
    assert report.holds is False


def test_slider_report_unknown_bounds():
    law = default_law("slider", k3=1.0, k4=1.0)  # below 2^{-2κ2} k3^{1/(1+κ2)} = 2^{0.2} at κ2 = -0.1, k3 = 1
    report = law.theory()
    assert report["k4_bound"].holds is False
    assert float(report["k4_bound"].rhs) == pytest.approx(2**0.2, rel=1e-12)
    assert float(report["kappa2_lower"].rhs) == pytest.approx(-1 / 6, rel=1e-12)  # -(1-μ)/(2(2-μ))
    assert {c.name for c in report.unchecked} == {"k5_large", "k6_large"}
    assert report.holds is False


def test_modified_di_report_l_bound():
    report = stabjax.laws.di_modified(0.3, -0.2, 2.0, 1.0, 100.0).theory()
    assert float(report["l_bound"].rhs) == pytest.approx(1 / 0.5)
    assert report["l_bound"].holds is False  # l = 2 is not > 2
    assert float(report["k2_bound"].rhs) == pytest.approx(stabjax.h(2.0, -0.2, 0.3, 1.0))


def test_batched_report_is_elementwise():
    law = stabjax.laws.di_g2(-0.25, 1.0, np.array([1.0, 2.0, 3.0]))  # bound ≈ 2.046
    report = law.theory()
    np.testing.assert_array_equal(report["k2_bound"].holds, [False, False, True])
    np.testing.assert_array_equal(report.holds, [False, False, True])
    assert "holds at 1/3 points" in str(report)


def test_condition_relations_and_missing_name():
    c = theory.condition("x", "lbl", "a", 1.0, ">=", "b", 1.0)
    assert c.holds is True
    assert theory.condition("x", "lbl", "a", 1.0, ">", "b", 1.0).holds is False
    report = stabjax.laws.di_g1(-0.25, 1.0, 1.0).theory()
    with pytest.raises(KeyError, match="no condition 'nope'"):
        report["nope"]


@pytest.mark.parametrize("name", sorted(LAWS))
def test_every_default_point_satisfies_its_theorem(name):
    assert default_law(name).theory().holds is True
    assert math.isfinite(float(np.sum([np.sum(np.asarray(c.lhs)) for c in default_law(name).theory().conditions])))
