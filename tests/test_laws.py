"""Every law against an independent plain-numpy transcription of its equation, its validation
errors, and jit / vmap over states and parameters."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import stabjax
from stabjax.laws import LAWS, default_law


def sp(x, a):
    return np.sign(x) * np.abs(x) ** a


# -- independent transcriptions, straight from the LaTeX -------------------------------------
def hand_integrator_power(x, kappa, k):  # ẋ = -k{x}^{1+κ}
    return [-k * sp(x[..., 0], 1 + kappa)]


def hand_di_g1(x, kappa, k1, k2):  # FLDIBP
    return [-k1 * sp(x[..., 0], 1 + 2 * kappa) - k2 * sp(x[..., 1], (1 + 2 * kappa) / (1 + kappa))]


def hand_di_g2(x, kappa, k1, k2):  # FLDIH
    inner = sp(x[..., 1], (1 - kappa) / (1 + kappa)) + k1 ** ((1 - kappa) / (1 + kappa)) * sp(x[..., 0], 1 - kappa)
    return [-k2 * sp(inner, (1 + 2 * kappa) / (1 - kappa))]


def hand_di_desingularized(x, kappa, l, k1, k2):  # FLDI, FLDI1
    x2bar = -k1 * sp(x[..., 0], 1 + kappa)
    return [-k2 * sp(sp(x[..., 1], l) - sp(x2bar, l), (1 + 2 * kappa) / (l * (1 + kappa)))]


def hand_di_modified(x, nu, kappa, l, k1, k2):  # FLDImodif, eq:FLDImdif
    x2bar = -k1 * sp(x[..., 0], 1 + kappa - nu)
    return [-k2 * sp(sp(x[..., 1], l) - sp(x2bar, l), (1 + 2 * kappa - nu) / (l * (1 + kappa - nu)))]


def hand_unicycle(x, phase, T, nu, kappa1, kappa2, l, k1, k2, k3):
    x1, x2, x3 = x[..., 0], x[..., 1], x[..., 2]
    if phase == 0:  # u1_FTS_unicycle_1, unicycle-u-2-0-T/2
        x3bar = -k2 * sp(x2, 1 + kappa2 - nu)
        u2 = -k3 * sp(sp(x3, l) - sp(x3bar, l), (1 + 2 * kappa2 - nu) / (l * (1 + kappa2 - nu)))
        return [np.abs(x2) ** nu, u2]
    return [-k1 * sp(x1, 1 + kappa1), 0 * x1]


def hand_slider(x, phase, T, kappa1, kappa2, mu, k1, k2, k3, k4, k5, k6, homogeneous=False):
    r1, r2, r3 = 1, 1 + kappa1, 1  # derri
    r4 = r3 + kappa2
    r5 = (r4 + kappa2) * (1 - mu)
    r6 = r5 + kappa2
    x1, x2, x3, x4, x5, x6 = (x[..., i] for i in range(6))
    if phase == 1:  # def_u-1-part-2, def_u-2-part-2
        return [-k1 * sp(x1, (r2 + kappa1) / r1) - k2 * sp(x2, (r2 + kappa1) / r2), 0 * x1]
    x4bar = -k3 * sp(x3, r4 / r3)  # defbarx4
    x5bar = -k4 * sp(sp(x4, r3 / r4) - sp(x4bar, r3 / r4), r5 / r3)  # defbarx5
    x6bar = -k5 * sp(sp(x5, r3 / r5) - sp(x5bar, r3 / r5), r6 / r3)  # defbarx6
    power = mu * (r4 + kappa2) / r3 if homogeneous else mu * r5 / r3
    u1 = np.abs(sp(x4, r3 / r4) - sp(x4bar, r3 / r4)) ** power  # def_u-1-part-1
    u2 = -k6 * sp(sp(x6, r3 / r6) - sp(x6bar, r3 / r6), (r6 + kappa2) / r3)  # def_u-2-part-1
    return [u1, u2]


def hand(name, x, phase, params):
    if name == "unicycle":
        return hand_unicycle(x, phase, **params)
    if name in ("slider", "slider_homogeneous"):
        return hand_slider(x, phase, **params, homogeneous=name == "slider_homogeneous")
    return globals()[f"hand_{name}"](x, **params)


def random_states(rng, n, size=200):
    return rng.normal(size=(size, n)) * 10.0 ** rng.uniform(-2, 0.5, size=(size, n))


PARAMETER_POINTS = {  # a second point per law, off the defaults
    "integrator_power": dict(kappa=-0.3, k=2.5),
    "di_g1": dict(kappa=-0.4, k1=2.0, k2=0.7),
    "di_g2": dict(kappa=-0.1, k1=1.7, k2=5.0),
    "di_desingularized": dict(kappa=-0.35, l=1.7, k1=0.8, k2=9.0),
    "di_modified": dict(nu=0.6, kappa=-0.15, l=5.0, k1=2.0, k2=30.0),
    "unicycle": dict(T=1.5, nu=0.3, kappa1=-0.7, kappa2=-0.2, l=2.5, k1=3.0, k2=2.0, k3=40.0),
    "slider": dict(T=3.0, kappa1=-0.4, kappa2=-0.05, mu=0.7, k1=2.0, k2=3.0, k3=1.5, k4=3.0, k5=6.0, k6=12.0),
}
PARAMETER_POINTS["slider_homogeneous"] = PARAMETER_POINTS["slider"]


@pytest.mark.parametrize("name", sorted(LAWS))
@pytest.mark.parametrize("which", ["default", "other"])
def test_law_matches_hand_transcription(name, which, rng):
    params = stabjax.laws.DEFAULT_PARAMETERS[name] if which == "default" else PARAMETER_POINTS[name]
    law = LAWS[name](**params)
    x = random_states(rng, law.n_states)
    for phase, feedback in enumerate(law.phase_feedbacks()):
        expected = np.stack(hand(name, x, phase, params), axis=-1)
        got = np.asarray(feedback(jnp.asarray(x)))
        assert got.shape == (x.shape[0], law.n_controls)
        np.testing.assert_allclose(got, expected, rtol=1e-11, atol=1e-300)


@pytest.mark.parametrize("name", ["unicycle", "slider", "slider_homogeneous"])
def test_periodic_law_selects_the_phase_by_time(name, rng):
    law = default_law(name)
    params = stabjax.laws.DEFAULT_PARAMETERS[name]
    T = params["T"]
    x = random_states(rng, law.n_states, size=5)
    phase_1 = np.stack(hand(name, x, 0, params), -1)
    phase_2 = np.stack(hand(name, x, 1, params), -1)
    # [kT, kT + T/2] is phase 1, (kT + T/2, (k+1)T) phase 2 (u1u2_unicycle_en0_fast4)
    for t, expected in [
        (0.0, phase_1),
        (0.3 * T, phase_1),
        (0.5 * T, phase_1),
        (0.51 * T, phase_2),
        (0.99 * T, phase_2),
        (T, phase_1),
        (2.2 * T, phase_1),
        (3.7 * T, phase_2),
    ]:
        np.testing.assert_allclose(law(t, x), expected, rtol=1e-11, err_msg=f"t = {t}")
    assert law.period == T and law.phase_fractions() == (0.5, 0.5)


def test_laws_vanish_at_the_origin():
    for name in LAWS:
        law = default_law(name)
        for feedback in law.phase_feedbacks():
            u = np.asarray(feedback(jnp.zeros(law.n_states)))
            assert np.all(u == 0), (name, u)  # μ > 0 at the defaults, so |e4|^{…} = 0 too


# -- validation ------------------------------------------------------------------------------
INVALID = [
    ("integrator_power", dict(kappa=-1.0), ["kappa", "1+κ > 0", "ẋ = -k{x}^{1+κ}"]),
    ("di_g1", dict(kappa=-0.5), ["kappa", "1+2κ > 0", "FLDIBP"]),
    ("di_g2", dict(kappa=-0.6), ["kappa", "1+2κ > 0", "FLDIH"]),
    ("di_g2", dict(kappa=1.5), ["kappa", "κ < 1", "FLDIH"]),
    ("di_g2", dict(k1=-1.0), ["k1", "k1 >= 0", "FLDIH"]),
    ("di_desingularized", dict(kappa=-0.7), ["kappa", "1+2κ > 0", "FLDI"]),
    ("di_desingularized", dict(l=0.0), ["l", "l > 0", "FLDI"]),
    ("di_modified", dict(nu=-0.1), ["nu", "ν >= 0", "DI_modif_nu"]),
    ("di_modified", dict(nu=0.5, kappa=-0.6), ["kappa", "1+κ-ν > 0", "eq:FLDImdif"]),
    ("di_modified", dict(nu=0.3, kappa=-0.4), ["kappa", "1+2κ-ν > 0", "FLDImodif"]),
    ("di_modified", dict(l=-2.0), ["l", "l > 0", "FLDImodif"]),
    ("unicycle", dict(T=0.0), ["T", "T > 0", "u1u2_unicycle_en0_fast4"]),
    ("unicycle", dict(nu=-0.5), ["nu", "ν >= 0", "u1_FTS_unicycle_1"]),
    ("unicycle", dict(kappa1=-1.0), ["kappa1", "1+κ1 > 0", "thm:unicycle_LFTS_1, phase 2"]),
    ("unicycle", dict(l=0.0), ["l", "l > 0", "unicycle-u-2-0-T/2"]),
    ("unicycle", dict(kappa2=-0.6), ["kappa2", "1+κ2-ν > 0", "unicycle-u-2-0-T/2"]),
    ("unicycle", dict(kappa2=-0.3), ["kappa2", "1+2κ2-ν > 0", "unicycle-u-2-0-T/2"]),
    ("slider", dict(T=-1.0), ["T", "T > 0", "u1u2-eriodic"]),
    ("slider", dict(kappa1=-0.5), ["kappa1", "1+2κ1 > 0", "def_u-1-part-2"]),
    ("slider", dict(mu=-0.1), ["mu", "μ >= 0", "def_u-1-part-1"]),
    ("slider", dict(mu=1.0), ["mu", "μ < 1", "derri"]),
    ("slider_homogeneous", dict(kappa2=-0.2), ["kappa2", "r7 > 0", "defbarx4-defbarx6"]),
    ("slider", dict(kappa2=-0.3), ["kappa2", "r6 > 0", "derri"]),
    ("di_g1", dict(k1=float("inf")), ["k1", "must be finite"]),
    ("unicycle", dict(k3=float("nan")), ["k3", "must be finite"]),
]


@pytest.mark.parametrize("name, bad, fragments", INVALID, ids=[f"{n}-{sorted(b)}" for n, b, _ in INVALID])
def test_construction_errors_name_parameter_bound_and_label(name, bad, fragments):
    with pytest.raises(ValueError) as error:
        default_law(name, **bad)
    message = str(error.value)
    assert message.startswith(f"{name}:" if name != "slider_homogeneous" else "slider_homogeneous:")
    for fragment in fragments:
        assert fragment in message, (fragment, message)


def test_replace_validates_and_rejects_unknown_names():
    law = default_law("di_g1")
    assert float(law.replace(k2=7.0).k2) == 7.0 and float(law.k2) == 1.5
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['k3'\]"):
        law.replace(k3=1.0)
    with pytest.raises(ValueError, match="kappa = -0.6 violates 1\\+2κ > 0"):
        law.replace(kappa=-0.6)
    variant = default_law("slider_homogeneous").replace(k6=3.0)
    assert variant.name == "slider_homogeneous"  # the static variant survives replace


def test_slider_rejects_unknown_u1_variant():
    with pytest.raises(ValueError, match="u1_exponent must be 'as_written' or 'homogeneous'"):
        stabjax.laws.SliderLaw(**stabjax.laws.DEFAULT_PARAMETERS["slider"], u1_exponent="other")


def test_metadata():
    for name in LAWS:
        law = default_law(name)
        assert law.name == name
        assert set(law.parameters) == set(stabjax.laws.DEFAULT_PARAMETERS[name])
        assert all(s in stabjax.systems.SYSTEMS for s in law.systems)
        assert len(law.homogeneity()) == len(law.phase_feedbacks()) == len(law.phase_fractions())
        for stated in law.homogeneity():
            assert len(stated.weights) == law.n_states


# -- jit and vmap ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(LAWS))
def test_jit_and_vmap_over_states_equal_unbatched(name, rng):
    law = default_law(name)
    x = random_states(rng, law.n_states, size=8)
    times = [0.1, 0.9 * float(law.period)] if law.period is not None else [0.0]
    for t in times:
        reference = np.stack([np.asarray(law(t, x[i])) for i in range(len(x))])
        np.testing.assert_allclose(jax.jit(lambda lw, z, t=t: lw(t, z))(law, x), reference, rtol=1e-13)
        np.testing.assert_allclose(jax.vmap(lambda z, t=t: law(t, z))(jnp.asarray(x)), reference, rtol=1e-13)


def test_vmap_over_a_gain_with_replace(rng):
    law = default_law("unicycle")
    x = random_states(rng, 3, size=6)
    k3 = jnp.asarray([4.0, 5.0, 10.0, 50.0])
    batched = jax.jit(jax.vmap(lambda k: law.replace(k3=k)(0.2, x)))(k3)
    assert batched.shape == (4, 6, 2)
    for i, k in enumerate(np.asarray(k3)):
        np.testing.assert_allclose(batched[i], law.replace(k3=float(k))(0.2, x), rtol=1e-13)


@pytest.mark.parametrize("name", sorted(LAWS))
def test_filter_vmap_over_batched_leaves(name, rng):
    defaults = stabjax.laws.DEFAULT_PARAMETERS[name]
    other = PARAMETER_POINTS[name]
    batched_law = LAWS[name](**{p: np.array([defaults[p], other[p]]) for p in defaults})
    x = random_states(rng, batched_law.n_states, size=5)
    t = 0.7 * defaults.get("T", 1.0)
    out = eqx.filter_vmap(lambda lw: lw(t, x))(batched_law)
    assert out.shape == (2, 5, batched_law.n_controls)
    np.testing.assert_allclose(out[0], LAWS[name](**defaults)(t, x), rtol=1e-13)
    np.testing.assert_allclose(out[1], LAWS[name](**other)(t, x), rtol=1e-13)
    # theory() on batched parameters is elementwise
    held = np.asarray(batched_law.theory().holds)
    assert held.shape == (2,)
    assert held[0] == LAWS[name](**defaults).theory().holds


def test_gradient_with_respect_to_a_gain_is_finite(rng):
    law = default_law("di_desingularized")
    x = jnp.asarray(random_states(rng, 2, size=4))
    grad = jax.grad(lambda k2: jnp.sum(law.replace(k2=k2)(0.0, x)))(3.0)
    expected = np.sum(hand_di_desingularized(np.asarray(x), -0.25, 2.0, 1.0, 1.0)[0])
    assert float(grad) == pytest.approx(expected, rel=1e-12)  # u is linear in k2
