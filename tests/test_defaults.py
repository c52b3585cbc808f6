"""Defaults that give the right answer: ``method="auto"`` (the law chooses) and the default tolerance
above the chosen scheme's floor (``docs/numerics.md``, "Defaults")."""

import sys
import warnings
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.verdict_check import PAPER, paper_reference  # noqa: E402
from stabjax import laws, simulate, systems  # noqa: E402
from stabjax.integrators import RK4, SemiImplicitEuler, registry  # noqa: E402
from stabjax.laws.base import AutonomousLaw, PhaseHomogeneity  # noqa: E402
from stabjax.settling import default_tolerance  # noqa: E402


class LinearLaw(AutonomousLaw):
    """u = -k x: Lipschitz, degree 0."""

    k: float = 1.0

    def feedback(self, x):
        return -self.k * x[..., :1]

    def homogeneity(self):
        return (PhaseHomogeneity((1.0,), 0.0, "linear"),)


class DeclaredSignLaw(LinearLaw):
    """A law whose class declares a sign-like control although its homogeneity says degree 0."""

    non_lipschitz = True


def test_auto_lets_the_law_choose():
    unicycle = laws.unicycle(**PAPER)
    chosen = registry.resolve_method("auto", unicycle)
    # negative degree in some phase: the semi-implicit scheme, implicit in every declared pair
    assert isinstance(chosen, SemiImplicitEuler) and chosen.components == "declared"
    assert chosen.for_system(systems.unicycle()).implicit_components == (0, 2, 1)
    assert isinstance(registry.resolve_method("auto", LinearLaw()), RK4)
    assert isinstance(registry.resolve_method("auto", DeclaredSignLaw()), SemiImplicitEuler)
    # a batch with one negative degree among its points counts
    batched = laws.integrator_power(kappa=jnp.array([0.0, -0.5]), k=1.0)
    assert isinstance(registry.resolve_method("auto", batched), SemiImplicitEuler)
    assert isinstance(registry.resolve_method("auto", laws.integrator_power(kappa=0.0, k=1.0)), RK4)
    with pytest.raises(ValueError, match="give the law"):
        registry.resolve_method("auto")
    assert "sign-like or non-Lipschitz" in registry.auto_choice(unicycle)
    assert registry.auto_choice(LinearLaw()).startswith("auto: rk4")


def test_default_tolerance_follows_the_scheme_floor():
    law = laws.unicycle(**PAPER)
    h = 2e-3
    # explicit schemes: max(1e-8, 10 h^{r_i/(-κ)}) summed in ρ̄, unchanged: 10 (h^{0.6/0.5})^{1/0.6} + … = 1.024e-8
    explicit = default_tolerance(law, h)
    assert explicit == pytest.approx(1.02397e-8, rel=1e-4)
    assert default_tolerance(law, h, explicit_floor=True) == explicit
    # the semi-implicit scheme implicit in every declared pair leaves no 2-cycle: the dtype's default
    assert default_tolerance(law, h, explicit_floor=False) == 1e-8
    assert default_tolerance(law, h, "float32", explicit_floor=False) == 1e-3
    unicycle = systems.unicycle()
    assert not SemiImplicitEuler(components="declared").leaves_explicit_floor(unicycle)
    assert SemiImplicitEuler().leaves_explicit_floor(unicycle)  # x2 explicit: its 2-cycle is the floor
    assert RK4().leaves_explicit_floor(unicycle)
    assert not SemiImplicitEuler().leaves_explicit_floor(systems.double_integrator())


@pytest.fixture(scope="module")
def paper_defaults():
    # states of the 0.2-box whose arrival lies clear of a period end (the reference at 8x and 16x
    # the step agrees to 1e-6 s); the full check is benchmarks/verdict_check.py
    x0 = np.random.default_rng(1).uniform(-0.2, 0.2, size=(6, 3))[[0, 1, 2, 5]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = simulate(
            systems.unicycle(), laws.unicycle(**PAPER), x0, periods=3, steps_per_half_period=500, certify=True
        )
    _, reference = paper_reference(PAPER, x0, periods=3, steps_per_half_period=8 * 500, depth=result.tol * 1e-4)
    return result, reference


def test_defaults_at_the_paper_point_give_times_within_their_bars(paper_defaults):
    result, reference = paper_defaults
    attrs = result.attrs()
    assert result.method == "semi_implicit_euler" and attrs["method_choice"].startswith("auto: semi_implicit_euler")
    assert result.tol == 1e-8
    # measured: arrivals 5.004 … 5.013 s, every one certified and within its bar (bars 6e-3 … 1e-2 s);
    # with rk4 (the former default) every state was CHATTERING on its floor 2.0e-8 above tol 1.02e-8
    assert np.all(np.isfinite(reference)) and np.all(result.converged)
    assert np.all(np.abs(result.settling_time - reference) <= result.settling_time_error)
    assert np.all(result.certified == 1)
    assert np.all(result.settling_time_error < 0.02)


SPEC = """
system = "integrator"
law = "integrator_power"
[parameters]
kappa = -0.5
[sweep]
k = [1.0, 2.0]
[initial_conditions]
kind = "box"
low = [-1.0]
high = [1.0]
count = 4
[integration]
dt = 0.01
t1 = 4.0
"""


def test_a_spec_without_method_lets_the_law_choose(tmp_path):
    from stabjax.sweep import load_spec, plan_sweep

    path = tmp_path / "spec.toml"
    path.write_text(SPEC)
    plan = plan_sweep(load_spec(path))
    assert plan.spec.integration.method == "auto"
    attrs = plan.method_attrs()
    assert attrs["method"] == "semi_implicit_euler" and attrs["implicit_components"] == "declared"
    assert attrs["method_choice"].startswith("auto: semi_implicit_euler")
    # the scheme leaves no explicit 2-cycle on ẋ = u: the dtype's default, not rk4's 10 h^2 = 1e-3
    assert plan.tol == 1e-8
    path.write_text(SPEC + 'method = "rk4"\n')
    named = plan_sweep(load_spec(path))
    assert named.method_attrs() == {"method": "rk4"} and named.tol == pytest.approx(1e-3)
