"""Dilations, ρ̄, the audit on fields with known degrees, the laws' closed loops (property tests),
and the ``stabjax audit`` command."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

import stabjax
from stabjax.cli import main
from stabjax.homogeneity import closed_loop
from stabjax.laws import LAWS, chain_of_integrators_law, default_law, slider_weights
from stabjax.systems import resolve_system


def test_dilate_and_norm_values():
    r = (1.0, 0.5, 2.0)
    x = np.array([1.0, -4.0, 0.25])
    np.testing.assert_allclose(stabjax.dilate(r, 4.0, x), [4.0, -8.0, 4.0])
    # ρ̄(x) = Σ|x_i|^{1/r_i} = 1 + 16 + 0.5
    assert float(stabjax.homogeneous_norm(r, x)) == pytest.approx(17.5)


def test_dilate_and_norm_batch_over_leading_axes(rng):
    r = np.array([1.0, 0.75])
    x = rng.normal(size=(3, 4, 2))
    lam = 10.0 ** rng.uniform(-2, 2, size=(3, 4))
    out = stabjax.dilate(r, lam, x)
    assert out.shape == (3, 4, 2)
    np.testing.assert_allclose(out, lam[..., None] ** r * x, rtol=1e-15)
    norm = stabjax.homogeneous_norm(r, x)
    assert norm.shape == (3, 4)
    # defrhobar: ρ̄ is r-homogeneous of degree 1, and ρ̄ ∘ Λ_r(λ, ·) = λ ρ̄
    np.testing.assert_allclose(stabjax.homogeneous_norm(r, out), lam * norm, rtol=1e-12)
    np.testing.assert_allclose(jax.jit(stabjax.homogeneous_norm, static_argnums=0)((1.0, 0.75), x), norm)


@pytest.mark.parametrize("bad", [(1.0, 0.0), (1.0, -1.0), (), (1.0, float("nan"))])
def test_bad_weights_are_rejected(bad):
    with pytest.raises(ValueError, match="weights"):
        stabjax.dilate(bad, 2.0, np.ones(max(len(bad), 1)))


def test_weight_count_must_match_state():
    with pytest.raises(ValueError, match="weights has 2 entries but the state has 3"):
        stabjax.homogeneous_norm((1.0, 2.0), np.ones(3))


# -- the audit on fields whose degrees are known by hand --------------------------------------
def test_audit_of_a_homogeneous_field():
    # ẋ1 = x2, ẋ2 = -x1^{1/3}... with r = (3, 2): F1 has degree 2 = κ + 3, F2 = -{x1}^{1/3} degree 1 = κ + 2
    field = lambda x: jnp.stack([x[..., 1], -stabjax.spow(x[..., 0], 1 / 3)], -1)  # noqa: E731
    report = stabjax.audit(field, (3.0, 2.0), n_samples=300, seed=1, expected_degree=-1.0)
    assert report.is_homogeneous and report.degree == pytest.approx(-1.0, abs=1e-12)
    assert report.matches_expected is True
    np.testing.assert_allclose(report.component_degrees, [-1.0, -1.0], atol=1e-12)
    assert np.all(report.spread < 1e-10)
    assert report.zero_components == (False, False)


def test_audit_of_a_field_with_mixed_degrees():
    # weights (1, 1): F1 = x2 has degree 1 (κ1 = 0), F2 = x1³ has degree 3 (κ2 = 2)
    field = lambda x: jnp.stack([x[..., 1], x[..., 0] ** 3], -1)  # noqa: E731
    report = stabjax.audit(field, (1.0, 1.0), n_samples=200)
    assert not report.is_homogeneous and report.degree is None
    np.testing.assert_allclose(report.component_degrees, [0.0, 2.0], atol=1e-12)
    assert report.component_homogeneous == (True, True)
    assert "NOT homogeneous" in str(report)


def test_audit_of_a_non_homogeneous_component():
    # x1 + x1² is homogeneous of no degree: its estimates spread out
    field = lambda x: jnp.stack([x[..., 0] + x[..., 0] ** 2, -x[..., 1]], -1)  # noqa: E731
    report = stabjax.audit(field, (1.0, 1.0), n_samples=200)
    assert not report.is_homogeneous
    assert report.component_homogeneous == (False, True)
    assert report.spread[0] > 0.1 and report.spread[1] < 1e-10


def test_audit_flags_zero_components_and_skips_zero_samples():
    # F2 ≡ 0; F1 = x1 · max(x2, 0) vanishes on half of the samples
    field = lambda x: jnp.stack([x[..., 0] * jnp.maximum(x[..., 1], 0.0), 0 * x[..., 1]], -1)  # noqa: E731
    report = stabjax.audit(field, (1.0, 2.0), n_samples=400, seed=3)
    assert report.zero_components == (False, True)
    assert 100 < report.n_used[0] < 300 and report.n_used[1] == 0
    assert report.is_homogeneous and report.degree == pytest.approx(2.0, abs=1e-12)


def test_audit_detects_a_sign_flip():
    field = lambda x: jnp.stack([jnp.abs(x[..., 0]) * jnp.sign(jnp.log(jnp.abs(x[..., 0]) + 1e-300))], -1)  # noqa
    report = stabjax.audit(field, (1.0,), n_samples=300)
    assert not report.is_homogeneous


def test_audit_input_errors():
    with pytest.raises(ValueError, match="n_samples"):
        stabjax.audit(lambda x: x, (1.0,), n_samples=1)
    with pytest.raises(ValueError, match="rtol"):
        stabjax.audit(lambda x: x, (1.0,), rtol=0.0)
    with pytest.raises(ValueError, match="same shape"):
        stabjax.audit(lambda x: x[..., :1], (1.0, 1.0))


def test_report_is_immutable():
    report = stabjax.audit(lambda x: -x, (1.0, 2.0), n_samples=50)
    with pytest.raises(AttributeError):
        report.degree = 1.0
    assert report.degree == pytest.approx(0.0, abs=1e-12)


# -- the laws of the paper -------------------------------------------------------------------
def test_slider_as_written_is_not_homogeneous_with_the_predicted_degree():
    for kappa2, mu in [(-0.1, 0.5), (-0.05, 0.2), (-0.02, 0.8)]:
        law = default_law("slider", kappa2=kappa2, mu=mu)
        _, _, r3, r4, r5, r6, _ = slider_weights(-0.25, kappa2, mu)
        report = stabjax.audit_law(law, n_samples=300).phases[0]
        assert not report.is_homogeneous
        # ẋ4 = u1 x5 has degree μ r5 + r5, i.e. κ_4 = (r4+κ2)(1-μ²) - r4 (by hand), the others κ2
        predicted = (r4 + kappa2) * (1 - mu**2) - r4
        assert predicted == pytest.approx(mu * r5 + r5 - r4)
        assert report.component_degrees[3] == pytest.approx(predicted, abs=1e-10)
        others = np.delete(report.component_degrees, 3)
        np.testing.assert_allclose(others, kappa2, atol=1e-10)
        assert report.component_homogeneous == (True,) * 6


def test_slider_variant_is_homogeneous_of_degree_kappa2():
    for kappa2, mu in [(-0.1, 0.5), (-0.05, 0.2), (-0.02, 0.8)]:
        audit = stabjax.audit_law(default_law("slider_homogeneous", kappa2=kappa2, mu=mu), n_samples=300)
        assert audit.is_homogeneous
        assert audit.phases[0].degree == pytest.approx(kappa2, abs=1e-10)
        assert audit.phases[1].zero_components == (False,) * 5 + (True,)


@pytest.mark.parametrize("name", sorted(set(LAWS) - {"slider"}))
def test_every_other_law_is_homogeneous_with_its_stated_degree(name):
    law = default_law(name)
    audit = stabjax.audit_law(law, n_samples=300)
    assert audit.is_homogeneous, str(audit)
    for phase, stated in zip(audit.phases, law.homogeneity(), strict=False):
        assert phase.degree == pytest.approx(float(stated.degree), abs=1e-10)


def test_real_unicycle_is_not_homogeneous():
    # unicyclexcossin is only approximated by the homogeneous unicycle-simp1 near 0
    audit = stabjax.audit_law(default_law("unicycle"), "unicycle", n_samples=200)
    assert not audit.phases[0].is_homogeneous and not audit.phases[1].is_homogeneous


def test_resolve_system():
    assert resolve_system(default_law("unicycle"), homogeneous=True).name == "unicycle_approx"
    assert resolve_system(default_law("unicycle")).name == "unicycle"  # the system of the theorem
    assert resolve_system(default_law("slider"), "slider").name == "slider"
    assert float(resolve_system(default_law("di_modified", nu=0.6, kappa=-0.1)).nu) == 0.6
    assert resolve_system(chain_of_integrators_law(-0.2, [1, 2, 3], [2, 2])).n_states == 3
    with pytest.raises(ValueError, match="unknown system 'boat'"):
        resolve_system(default_law("di_g1"), "boat")
    with pytest.raises(ValueError, match="has 2 states but system 'unicycle' has 3"):
        resolve_system(default_law("di_g1"), "unicycle")


# -- property tests: F_i(Λ_r(λ, x)) = λ^{κ+r_i} F_i(x) ------------------------------------------
magnitude = st.floats(1e-3, 10.0)
sign = st.sampled_from([-1.0, 1.0])
component = st.tuples(magnitude, sign).map(lambda p: p[0] * p[1])
lam_strategy = st.floats(1e-2, 1e2)
negative_kappa = st.floats(-0.45, -0.02)

LAW_STRATEGIES = {
    "integrator_power": st.fixed_dictionaries(dict(kappa=st.floats(-0.9, -0.05), k=st.floats(0.1, 10))),
    "di_g1": st.fixed_dictionaries(dict(kappa=negative_kappa, k1=st.floats(0.1, 10), k2=st.floats(0.1, 10))),
    "di_g2": st.fixed_dictionaries(dict(kappa=negative_kappa, k1=st.floats(0.1, 10), k2=st.floats(0.1, 10))),
    "di_desingularized": st.fixed_dictionaries(
        dict(kappa=negative_kappa, l=st.floats(1.0, 4.0), k1=st.floats(0.1, 10), k2=st.floats(0.1, 50))
    ),
    "di_modified": st.floats(0.0, 0.8).flatmap(
        lambda nu: st.fixed_dictionaries(
            dict(
                nu=st.just(nu),
                kappa=st.floats(-(1 - nu) / 2 * 0.95, -0.01),
                l=st.floats(1.0, 4.0),
                k1=st.floats(0.1, 10),
                k2=st.floats(0.1, 50),
            )
        )
    ),
    "unicycle": st.floats(0.0, 0.8).flatmap(
        lambda nu: st.fixed_dictionaries(
            dict(
                T=st.floats(0.5, 5),
                nu=st.just(nu),
                kappa1=st.floats(-0.9, -0.05),
                kappa2=st.floats(-(1 - nu) / 2 * 0.95, -0.01),
                l=st.floats(1.0, 4.0),
                k1=st.floats(0.1, 10),
                k2=st.floats(0.1, 10),
                k3=st.floats(0.1, 50),
            )
        )
    ),
    "slider_homogeneous": st.floats(0.0, 0.9).flatmap(
        lambda mu: st.fixed_dictionaries(
            dict(
                T=st.floats(0.5, 5),
                kappa1=st.floats(-0.45, -0.02),
                kappa2=st.floats(-(1 - mu) / (2 * (2 - mu)) * 0.95, -0.01),
                mu=st.just(mu),
                k1=st.floats(0.1, 10),
                k2=st.floats(0.1, 10),
                k3=st.floats(0.1, 10),
                k4=st.floats(0.1, 10),
                k5=st.floats(0.1, 10),
                k6=st.floats(0.1, 10),
            )
        )
    ),
}


def _check_dilation_identity(law, system, phases, x, lam):
    x = np.asarray(x, dtype=float)
    for index in phases:
        feedback, stated = law.phase_feedbacks()[index], law.homogeneity()[index]
        r = np.array([float(w) for w in stated.weights])
        kappa = float(stated.degree)
        field = closed_loop(system, feedback)
        lhs = np.asarray(field(jnp.asarray(lam**r * x)))
        rhs = lam ** (kappa + r) * np.asarray(field(jnp.asarray(x)))
        # relative tolerance, plus an absolute one at the dilated scale for points where a
        # difference such as {x2}^l - {x̄2}^l cancels (there both sides are ~ 0)
        tolerance = 1e-9 * np.abs(rhs) + 1e-12 * lam ** (kappa + r)
        assert np.all(np.abs(lhs - rhs) <= tolerance), (law.name, index + 1, x, lam, lhs, rhs)


@pytest.mark.parametrize("name", sorted(LAW_STRATEGIES))
def test_homogeneity_property(name):
    n = default_law(name).n_states

    @settings(max_examples=25, deadline=None)
    @given(params=LAW_STRATEGIES[name], x=st.tuples(*([component] * n)), lam=lam_strategy)
    def check(params, x, lam):
        law = LAWS[name](**params)
        _check_dilation_identity(law, resolve_system(law, homogeneous=True), range(len(law.phase_feedbacks())), x, lam)

    check()


def test_homogeneity_property_slider_as_written_phase_2_only():
    @settings(max_examples=25, deadline=None)
    @given(params=LAW_STRATEGIES["slider_homogeneous"], x=st.tuples(*([component] * 6)), lam=lam_strategy)
    def check(params, x, lam):
        law = LAWS["slider"](**params)
        _check_dilation_identity(law, resolve_system(law, homogeneous=True), [1], x, lam)

    check()


def test_homogeneity_property_backstepping_chains():
    @settings(max_examples=25, deadline=None)
    @given(
        kappa=st.floats(-0.3, -0.02),
        gains=st.tuples(*[st.floats(0.1, 10)] * 3),
        ls=st.tuples(st.floats(1.0, 4.0), st.floats(1.0, 4.0)),
        x=st.tuples(*[component] * 3),
        lam=lam_strategy,
    )
    def check(kappa, gains, ls, x, lam):
        law = chain_of_integrators_law(kappa, gains, ls)
        _check_dilation_identity(law, resolve_system(law, homogeneous=True), [0], x, lam)

    check()


# -- the command ------------------------------------------------------------------------------
def test_cli_audit_of_the_slider_reports_phase_1_not_homogeneous():
    result = CliRunner().invoke(main, ["audit", "slider", "--samples", "200"])
    assert result.exit_code == 0, result.output
    phase_1, phase_2 = result.output.split("phase 2:")
    assert "NOT homogeneous" in phase_1 and "F4: κ_4 = -0.3" in phase_1
    assert "homogeneous of degree -0.25" in phase_2
    assert "hypotheses of Theorem thm:slider_LFTS" in result.output


def test_cli_audit_with_params_and_system():
    result = CliRunner().invoke(
        main, ["audit", "di_modified", "--param", "nu=0.5", "-p", "kappa=-0.2", "--samples", "100"]
    )
    assert result.exit_code == 0, result.output
    assert "weights r = (1, 0.3)" in result.output and "homogeneous of degree -0.2" in result.output
    assert "k2 = 5 > h(l, κ, ν, k1)" in result.output


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["audit", "boat"], "unknown law 'boat'"),
        (["audit", "di_g1", "-p", "kk=1"], "unknown parameter(s) ['kk']"),
        (["audit", "di_g1", "-p", "k1"], "expected name=value"),
        (["audit", "di_g1", "-p", "k1=abc"], "--param k1: 'abc' is not a number"),
        (["audit", "di_g1", "-p", "kappa=-0.7"], "kappa = -0.7 violates 1+2κ > 0"),
        (["audit", "di_g1", "boat"], "unknown system 'boat'"),
    ],
)
def test_cli_usage_errors(args, fragment):
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 2, result.output
    assert fragment in result.output
    assert "Traceback" not in result.output


# -- the paper's stated weights and degrees, transcribed here (not read from law.homogeneity()) ---
def _stated(name, p):
    """Per phase: {state index: weight} stated by the paper, and the degree."""
    if name == "integrator_power":
        return [({0: 1.0}, p["kappa"])]
    if name in ("di_g1", "di_g2", "di_desingularized"):
        return [({0: 1.0, 1: 1 + p["kappa"]}, p["kappa"])]  # deflambdar: r2 = 1+κ (FLDI)
    if name == "di_modified":
        return [({0: 1.0, 1: 1 + p["kappa"] - p["nu"]}, p["kappa"])]  # r2 = 1+κ-ν (FLDImodif)
    if name == "unicycle":
        # phase 1: (r2, r3) = (1, 1+κ2-ν) on the (x2, x3) subsystem (thm:DI_modif_nu), degree κ2;
        # phase 2: ẋ1 = -k1{x1}^{1+κ1}, r1 = 1, degree κ1 (u1u2_unicycle_en0_fast4)
        return [({1: 1.0, 2: 1 + p["kappa2"] - p["nu"]}, p["kappa2"]), ({0: 1.0}, p["kappa1"])]
    if name in ("slider", "slider_homogeneous"):
        r3 = 1.0  # derri
        r4 = r3 + p["kappa2"]
        r5 = (r4 + p["kappa2"]) * (1 - p["mu"])
        r6 = r5 + p["kappa2"]
        # phase 2: (r1, r2) = (1, 1+κ1), degree κ1 (slider-surT2T)
        return [({2: r3, 3: r4, 4: r5, 5: r6}, p["kappa2"]), ({0: 1.0, 1: 1 + p["kappa1"]}, p["kappa1"])]
    raise AssertionError(name)


OTHER_PARAMETERS = dict(
    integrator_power=dict(kappa=-0.3),
    di_g1=dict(kappa=-0.4),
    di_g2=dict(kappa=-0.1),
    di_desingularized=dict(kappa=-0.35),
    di_modified=dict(nu=0.6, kappa=-0.15),
    unicycle=dict(nu=0.2, kappa1=-0.3, kappa2=-0.3),
    slider=dict(kappa1=-0.4, kappa2=-0.05, mu=0.3),
    slider_homogeneous=dict(kappa1=-0.1, kappa2=-0.15, mu=0.2),
)


@pytest.mark.parametrize("name", sorted(LAWS))
@pytest.mark.parametrize("which", ["defaults", "other"])
def test_stated_weights_and_degrees_are_the_papers(name, which):
    law = default_law(name, **(OTHER_PARAMETERS[name] if which == "other" else {}))
    parameters = {k: float(v) for k, v in law.parameters.items()}
    stated = _stated(name, parameters)
    phases = law.homogeneity()
    assert len(phases) == len(stated)
    for phase, (weights, degree) in zip(phases, stated, strict=False):
        assert float(phase.degree) == pytest.approx(degree, abs=1e-12)
        for index, weight in weights.items():
            assert float(phase.weights[index]) == pytest.approx(weight, abs=1e-12), (name, index)
