"""The generic step feedback-v(x,y) (thmcascaded): thmDI rebuilt from it, a triple integrator."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import stabjax
from stabjax.laws import (
    PowerVirtualControl,
    backstepping_law,
    backstepping_step,
    chain_of_integrators_law,
    di_desingularized,
)


def sp(x, a):
    return np.sign(x) * np.abs(x) ** a


def states(rng, n, size=300):
    return rng.normal(size=(size, n)) * 10.0 ** rng.uniform(-2, 0.5, size=(size, n))


@pytest.mark.parametrize("kappa, l, k1, k2", [(-0.25, 2.0, 1.0, 3.0), (-0.4, 1.8, 2.5, 20.0), (-0.1, 3.0, 0.5, 1.0)])
def test_thmDI_rebuilt_from_the_generic_step(kappa, l, k1, k2, rng):
    rebuilt = chain_of_integrators_law(kappa, gains=[k1, k2], ls=[l])
    direct = di_desingularized(kappa, l, k1, k2)
    x = jnp.asarray(states(rng, 2))
    np.testing.assert_allclose(rebuilt(0.0, x), direct(0.0, x), rtol=1e-13)
    assert rebuilt.n_states == 2
    np.testing.assert_allclose([float(w) for w in rebuilt.homogeneity()[0].weights], [1.0, 1 + kappa])


def hand_triple(x, kappa, k1, k2, k3, l2, l3):
    """Two steps of feedback-v(x,y) on x̄2 = -k1{x1}^{1+κ}: weights (1, 1+κ, 1+2κ)."""
    r2, r3 = 1 + kappa, 1 + 2 * kappa
    x2bar = -k1 * sp(x[..., 0], r2)
    x3bar = -k2 * sp(sp(x[..., 1], l2) - sp(x2bar, l2), (kappa + r2) / (l2 * r2))
    return -k3 * sp(sp(x[..., 2], l3) - sp(x3bar, l3), (kappa + r3) / (l3 * r3))


def test_triple_integrator_law_matches_hand_transcription(rng):
    kappa, k1, k2, k3, l2, l3 = -0.2, 1.0, 3.0, 8.0, 2.0, 2.5
    law = chain_of_integrators_law(kappa, gains=[k1, k2, k3], ls=[l2, l3])
    x = states(rng, 3)
    np.testing.assert_allclose(np.asarray(law(0.0, x))[:, 0], hand_triple(x, kappa, k1, k2, k3, l2, l3), rtol=1e-12)
    # the same law assembled by hand from the building blocks
    assembled = backstepping_law(
        backstepping_step(
            backstepping_step(PowerVirtualControl(k=k1, exponent=1 + kappa), l=l2, kappa=kappa, k=k2),
            l=l3,
            kappa=kappa,
            k=k3,
        ),
        kappa,
    )
    np.testing.assert_allclose(assembled(0.0, x), law(0.0, x), rtol=1e-15)


def test_triple_integrator_is_homogeneous_with_weights_1_1pk_1p2k(rng):
    kappa = -0.2
    law = chain_of_integrators_law(kappa, gains=[1.0, 3.0, 8.0], ls=[2.0, 2.5])
    weights = np.array([1.0, 1 + kappa, 1 + 2 * kappa])
    np.testing.assert_allclose([float(w) for w in law.homogeneity()[0].weights], weights)
    system = stabjax.systems.chain_of_integrators(3)
    x = states(rng, 3, size=200)
    lam = 10.0 ** rng.uniform(-2, 2, size=(200, 1))
    field = lambda z: np.asarray(system(z, law(0.0, z)))  # noqa: E731
    # defhomo2 by hand: F_i(Λx) = λ^{κ+r_i} F_i(x)
    np.testing.assert_allclose(field(lam**weights * x), lam ** (kappa + weights) * field(x), rtol=1e-10)
    report = stabjax.audit_law(law, system, n_samples=300)
    assert report.is_homogeneous and report.phases[0].degree == pytest.approx(kappa, abs=1e-10)


def test_step_degrees_and_conditions():
    kappa = -0.2
    law = chain_of_integrators_law(kappa, gains=[1.0, 3.0, 8.0], ls=[2.0, 2.5])
    assert float(law.virtual.degree) == pytest.approx(1 + 3 * kappa)  # defrn+2, applied twice
    report = law.theory()
    names = [c.name for c in report.conditions]
    assert "kappa_negative" in names and "step 2_C1" in names and "step 2_inner_l_ge_1" in names
    # new-assumption-l: {x̄3}^L is C¹ for L >= l2 r3/(κ+r3) = 2·0.8/0.6 (vpowerC1)
    assert float(report["step 2_C1"].rhs) == pytest.approx(2.0 * 0.8 / 0.6)
    assert report["step 2_C1"].holds is False  # l3 = 2.5 < 2.667
    assert chain_of_integrators_law(kappa, [1.0, 3.0, 8.0], [2.0, 3.0]).theory()["step 2_C1"].holds is True
    # lgrand: l+1 > r_i / r_{n+1}
    assert float(report["step 1_lgrand_r1"].rhs) == pytest.approx(1 / 0.8)


def test_chain_stops_where_exponents_turn_negative():
    # the last step of an n-chain needs κ + r_n = 1 + nκ > 0 (new-condition-k): κ = -0.3 allows n = 3
    chain_of_integrators_law(-0.3, [1, 1, 1], [2, 2])
    with pytest.raises(ValueError, match="κ \\+ r_\\{n\\+1\\} = -0.2 must be > 0.*kappagd, new-condition-k"):
        chain_of_integrators_law(-0.3, [1, 1, 1, 1], [2, 2, 2])


def test_backstepping_validation_messages():
    with pytest.raises(ValueError, match="exponent a = .* must be > 0"):
        PowerVirtualControl(k=1.0, exponent=-0.5)
    with pytest.raises(ValueError, match=r"l = 0.0 must be > 0 \(feedback-v\(x,y\)\)"):
        backstepping_step(PowerVirtualControl(k=1.0, exponent=0.8), l=0.0, kappa=-0.2, k=1.0)
    with pytest.raises(ValueError, match="need n >= 2 gains and n-1 exponents l, got 3 gains and 1 l"):
        chain_of_integrators_law(-0.2, [1, 2, 3], [2])


def test_backstepping_law_jit_vmap_over_gains(rng):
    law = chain_of_integrators_law(-0.2, gains=[1.0, 3.0, 8.0], ls=[2.0, 3.0])
    x = jnp.asarray(states(rng, 3, size=4))
    gains = jnp.asarray([5.0, 8.0, 13.0])
    with_k3 = lambda k: eqx.tree_at(lambda lw: lw.virtual.k, law, k)  # noqa: E731
    out = jax.jit(jax.vmap(lambda k: with_k3(k)(0.0, x)))(gains)
    for i, k in enumerate([5.0, 8.0, 13.0]):
        expected = chain_of_integrators_law(-0.2, gains=[1.0, 3.0, k], ls=[2.0, 3.0])(0.0, x)
        np.testing.assert_allclose(out[i], expected, rtol=1e-13)
