"""Vector fields against a plain-numpy transcription of DI, DI_modif_nu, unicyclexcossin,
unicycle-simp1, sliderxcossin, slider-simp1 and f-extended."""

import jax
import numpy as np
import pytest

from stabjax import systems


def _hand(name, x, u, nu=None):
    x1 = x[..., 0]
    if name == "integrator":
        return u[..., :1]
    if name == "double_integrator":  # DI
        return np.stack([x[..., 1], u[..., 0]], -1)
    if name == "modified_double_integrator":  # DI_modif_nu
        return np.stack([np.abs(x1) ** nu * x[..., 1], u[..., 0]], -1)
    if name == "unicycle":  # unicyclexcossin
        return np.stack([u[..., 0] * np.cos(x[..., 2]), u[..., 0] * np.sin(x[..., 2]), u[..., 1]], -1)
    if name == "unicycle_approx":  # unicycle-simp1
        return np.stack([u[..., 0], u[..., 0] * x[..., 2], u[..., 1]], -1)
    if name == "slider":  # sliderxcossin
        return np.stack(
            [x[..., 1], u[..., 0] * np.cos(x[..., 4]), x[..., 3], u[..., 0] * np.sin(x[..., 4]), x[..., 5], u[..., 1]],
            -1,
        )
    if name == "slider_approx":  # slider-simp1
        return np.stack([x[..., 1], u[..., 0], x[..., 3], u[..., 0] * x[..., 4], x[..., 5], u[..., 1]], -1)
    raise KeyError(name)


CASES = [
    ("integrator", {}),
    ("double_integrator", {}),
    ("modified_double_integrator", {"nu": 0.4}),
    ("unicycle", {}),
    ("unicycle_approx", {}),
    ("slider", {}),
    ("slider_approx", {}),
]


#: (states, controls) of each system's equations
SIZES = {
    "integrator": (1, 1),
    "double_integrator": (2, 1),
    "modified_double_integrator": (2, 1),
    "unicycle": (3, 2),
    "unicycle_approx": (3, 2),
    "slider": (6, 2),
    "slider_approx": (6, 2),
}


@pytest.mark.parametrize("name, params", CASES)
def test_matches_hand_transcription(name, params, rng):
    system = systems.SYSTEMS[name](**params)
    x = rng.normal(size=(50, system.n_states))
    u = rng.normal(size=(50, system.n_controls))
    np.testing.assert_allclose(system(x, u), _hand(name, x, u, **params), rtol=1e-14, atol=1e-15)
    # batched over leading axes and one at a time agree
    single = np.stack([np.asarray(system(x[i], u[i])) for i in range(3)])
    np.testing.assert_allclose(single, np.asarray(system(x, u))[:3], rtol=1e-15)
    jitted = jax.jit(lambda s, a, b: s(a, b))(system, x, u)
    np.testing.assert_allclose(jitted, system(x, u), rtol=1e-15)
    # the sizes of the paper's equations, written again here (not read from the class)
    assert (system.n_states, system.n_controls) == SIZES[name]


def test_modified_double_integrator_at_nu_zero_is_the_double_integrator(rng):
    x, u = rng.normal(size=(20, 2)), rng.normal(size=(20, 1))
    np.testing.assert_allclose(
        systems.modified_double_integrator(0.0)(x, u), systems.double_integrator()(x, u), rtol=1e-15
    )
    # |0|^0 = 1: at x1 = 0 the first component is x2
    x[:, 0] = 0.0
    np.testing.assert_allclose(np.asarray(systems.modified_double_integrator(0.0)(x, u))[:, 0], x[:, 1])


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_chain_of_integrators(n, rng):
    system = systems.chain_of_integrators(n)
    x, u = rng.normal(size=(10, n)), rng.normal(size=(10, 1))
    expected = np.concatenate([x[:, 1:], u], axis=1)  # f-extended: ẋ_i = x_{i+1}, ẋ_n = u
    np.testing.assert_allclose(system(x, u), expected, rtol=1e-15)
    assert system.actuated == ((n - 1, 0),)


@pytest.mark.parametrize("bad", [0, -1, 2.5, "3"])
def test_chain_of_integrators_rejects_bad_length(bad):
    with pytest.raises(ValueError, match="n must be an integer >= 1"):
        systems.chain_of_integrators(bad)


def test_check_shapes_names_the_system_and_axis():
    system = systems.unicycle()
    with pytest.raises(ValueError, match="unicycle: state x must have last axis 3"):
        system.check_shapes(np.zeros((4, 2)), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="unicycle: control u must have last axis 2"):
        system.check_shapes(np.zeros((4, 3)), np.zeros((4, 1)))
    system.check_shapes(np.zeros((4, 3)), np.zeros((4, 2)))


def test_actuated_pairs_are_driven_by_their_control(rng):
    for name, params in CASES:
        system = systems.SYSTEMS[name](**params)
        x = rng.normal(size=system.n_states) * 0.1
        for state, control in system.actuated:
            jac = jax.jacobian(lambda u, system=system, x=x: system(x, u))(np.zeros(system.n_controls) + 0.5)
            assert float(jac[state, control]) > 0, (name, state, control)
