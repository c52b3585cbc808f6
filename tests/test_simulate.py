"""The simulate/trajectory API: shapes, batching, chunking, step alignment, options, errors."""

import warnings

import jax.numpy as jnp
import numpy as np
import pytest

import stabjax
from stabjax import Status, laws, simulate, systems
from stabjax.laws import UnicycleLaw
from stabjax.simulation import compile_count, plan_steps
from stabjax.simulation.pairs import SMALL_CALL_STEPS

UNICYCLE = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3.0, k1=10.0, k2=1.0, k3=5.0)


def _scalar_exact(a, k, x0):
    """ẋ = -k{x}^a reaches 0 at |x0|^{1-a}/(k(1-a)) (READING.md, scalar check)."""
    return np.abs(x0) ** (1 - a) / (k * (1 - a))


def test_result_fields_shapes_and_metadata(rng):
    x0 = rng.uniform(-1, 1, size=(7, 2))
    law = laws.di_g2(kappa=-0.25, k1=1.0, k2=3.0)
    result = simulate(systems.double_integrator(), law, x0, t1=8.0, dt=2e-3, method="rk4")
    for name in (
        "settling_time",
        "settling_time_error",
        "settling_time_at_tol",
        "converged",
        "status",
        "final_norm",
        "max_norm",
        "floor",
    ):
        assert getattr(result, name).shape == (7,), name
    assert result.final_state.shape == (7, 2)
    assert result.status.dtype == np.int8 and result.converged.dtype == bool
    assert result.tol == 1e-8 and result.norm == "homogeneous" and result.method == "rk4" and result.dtype == "float64"
    assert result.steps == 4000 and float(result.dt) == pytest.approx(2e-3)
    assert np.all(result.converged) and np.all(result.final_norm <= result.tol)
    assert np.allclose(result.max_norm, np.maximum(np.abs(x0).max(1), result.max_norm))
    assert result.attrs()["dt"] == pytest.approx(2e-3)
    assert set(result.status_counts()) == {"settled", "not_settled", "chattering", "diverged", "in_tol", "boundary"}


def test_status_not_settled_and_diverged():
    law = laws.integrator_power(kappa=-0.5, k=1.0)
    # exact settling time from x0 = 4 is 2·sqrt(4) = 4 > t1
    result = simulate(systems.integrator(), law, [[4.0], [0.25]], t1=2.0, dt=1e-3, method="rk4")
    assert list(result.status) == [Status.NOT_SETTLED, Status.SETTLED]
    assert np.isinf(result.settling_time[0]) and not result.converged[0]
    # anti-stabilizing gain: |x| grows like t^2 beyond the blow-up bound
    unstable = laws.integrator_power(kappa=-0.5, k=-1.0)
    result = simulate(systems.integrator(), unstable, [[1.0]], t1=5.0, dt=1e-2, blowup=5.0, method="rk4")
    assert result.status[0] == Status.DIVERGED and np.isinf(result.settling_time[0])


def test_chunks_give_the_same_answer_as_one_call(rng):
    x0 = rng.uniform(-1, 1, size=(37, 1))
    law = laws.integrator_power(kappa=-0.3, k=1.0)
    calls = []
    one = simulate(systems.integrator(), law, x0, t1=4.0, dt=1e-2, chunk_size=64, method="rk4")
    many = simulate(
        systems.integrator(),
        law,
        x0,
        t1=4.0,
        dt=1e-2,
        chunk_size=8,
        progress=lambda done, total: calls.append((done, total)),
        method="rk4",
    )
    assert np.array_equal(one.settling_time, many.settling_time)
    assert calls[-1] == (37, 37) and len(calls) == 5
    exact = _scalar_exact(0.7, 1.0, x0[:, 0])
    assert np.allclose(many.settling_time, exact, rtol=1e-4)


def test_gain_batch_in_one_call_matches_the_exact_times():
    k = np.array([0.5, 1.0, 2.0])[:, None]
    law = laws.integrator_power(kappa=np.array([-0.5, -0.25]), k=k)  # batch (3, 2)
    x0 = np.array([[1.0], [-0.5]])
    result = simulate(systems.integrator(), law, x0, t1=12.0, dt=2e-3, method="rk4")
    assert result.settling_time.shape == (3, 2, 2) and result.batch_shape == (3, 2)
    a = 1 + np.array([-0.5, -0.25])[None, :, None]
    exact = _scalar_exact(a, k[..., None], x0[:, 0][None, None, :])
    assert np.allclose(result.settling_time, exact, rtol=1e-5)


def test_sweeping_T_does_not_recompile():
    system = systems.unicycle_approx()
    x0 = np.array([[0.1, 0.05, -0.05]])
    before = compile_count("simulate_batch")
    for T in ([1.0, 2.0], [3.0, 4.0]):
        law = UnicycleLaw(**{**UNICYCLE, "T": np.array(T)})
        result = simulate(system, law, x0, periods=1, steps_per_half_period=50, method="rk4")
        assert np.allclose(result.dt, np.array(T) / 100)
    assert compile_count("simulate_batch") - before == 1
    # a small call (at most SMALL_CALL_STEPS trajectory-steps) traces its scalars too: a new T compiles nothing more
    simulate(system, UnicycleLaw(**{**UNICYCLE, "T": 5.25}), x0, periods=1, steps_per_half_period=50, method="rk4")
    assert compile_count("simulate_batch") - before == 1
    # but its exponents are compiled in (the signed powers specialise): a new κ2 compiles once, a new gain
    # at that κ2 not again
    kappa2 = dict(UNICYCLE, kappa2=-0.1375)  # a value no other test runs
    simulate(system, UnicycleLaw(**kappa2), x0, periods=1, steps_per_half_period=50, method="rk4")
    assert compile_count("simulate_batch") - before == 2
    simulate(system, UnicycleLaw(**{**kappa2, "k3": 6.5}), x0, periods=1, steps_per_half_period=50, method="rk4")
    assert compile_count("simulate_batch") - before == 2
    # in a larger call a scalar T is compiled in as a constant: a new value compiles once, a repeated one not again
    many = np.repeat(x0, SMALL_CALL_STEPS // 100 + 1, axis=0)  # 100 steps each
    options = dict(periods=1, steps_per_half_period=50, method="rk4")
    simulate(system, UnicycleLaw(**{**UNICYCLE, "T": 5.25}), many, **options)
    compiled = compile_count("simulate_batch")
    assert compiled > before + 2
    simulate(system, UnicycleLaw(**{**UNICYCLE, "T": 5.25}), many, **options)
    assert compile_count("simulate_batch") == compiled
    assert compile_count() >= compile_count("simulate_batch")
    with pytest.raises(ValueError, match="name must be one of"):
        compile_count("simulate")


def test_steps_never_straddle_switching_times():
    law = laws.unicycle(**UNICYCLE)
    with pytest.raises(ValueError, match="not a whole number"):
        simulate(systems.unicycle(), law, [[0.1, 0.1, 0.1]], periods=1, dt=0.3, method="rk4")  # T/2 = 1 = 3.33 dt
    with pytest.raises(ValueError, match="steps_per_half_period"):
        simulate(
            systems.unicycle(), law.replace(T=np.array([1.0, 2.0])), [[0.1, 0.1, 0.1]], periods=1, dt=0.01, method="rk4"
        )
    plan, dt, horizon = plan_steps(law, periods=1.5, dt=0.01)
    assert (plan.steps_per_phase, plan.n_half_periods, plan.total_steps) == (100, 3, 300)
    assert float(dt) == pytest.approx(0.01) and float(horizon) == pytest.approx(3.0)
    tr = stabjax.trajectory(systems.unicycle_approx(), law, [[0.1, 0.1, 0.1]], periods=1, dt=0.25, method="rk4")
    # every saved time k h with phase 1 on [0, T/2] and phase 2 after; switching at t = 1 exactly a grid point
    assert list(tr.t) == [0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0]
    assert list(tr.phase) == [0, 0, 0, 0, 0, 1, 1, 1, 1]


class _NaNOutsidePhase(UnicycleLaw):
    """Test law: phase 2 feedback returns NaN; phase 1 returns NaN where it is traced as phase 2."""

    def phase_2(self, x):
        u = super().phase_2(x)
        return jnp.where(jnp.abs(x[..., 1:2]) > 1e300, u, jnp.nan * u)


def test_only_the_active_phase_is_evaluated():
    law = _NaNOutsidePhase(**UNICYCLE)
    x0 = np.array([[0.1, 0.05, -0.05]])
    # half a period: only phase 1 runs; a blend of both phases would be NaN
    result = simulate(systems.unicycle_approx(), law, x0, periods=0.5, steps_per_half_period=100, method="rk4")
    assert result.status[0] != Status.DIVERGED and np.all(np.isfinite(result.final_state))
    # a full period reaches phase 2, whose NaN is caught as divergence (not a traceback)
    result = simulate(systems.unicycle_approx(), law, x0, periods=1, steps_per_half_period=100, method="rk4")
    assert result.status[0] == Status.DIVERGED


def test_bad_input_names_the_parameter():
    law = laws.integrator_power(kappa=-0.5, k=1.0)
    with pytest.raises(ValueError, match="x0"):
        simulate(systems.integrator(), law, np.zeros((3, 2)), t1=1.0, dt=0.1, method="rk4")
    with pytest.raises(ValueError, match="method"):
        simulate(systems.integrator(), law, [[1.0]], t1=1.0, dt=0.1, method="rk45")
    with pytest.raises(ValueError, match="exactly one of dt and steps"):
        simulate(systems.integrator(), law, [[1.0]], t1=1.0, method="rk4")
    with pytest.raises(ValueError, match="t1/dt"):
        simulate(systems.integrator(), law, [[1.0]], t1=1.0, dt=0.3, method="rk4")
    with pytest.raises(ValueError, match="dtype"):
        simulate(systems.integrator(), law, [[1.0]], t1=1.0, dt=0.1, dtype="float16", method="rk4")
    with pytest.raises(ValueError, match="does not fit"):
        simulate(systems.double_integrator(), law, [[1.0, 0.0]], t1=1.0, dt=0.1, method="rk4")


def test_float32_option():
    law = laws.integrator_power(kappa=-0.5, k=1.0)
    result = simulate(systems.integrator(), law, [[0.8], [-0.5]], t1=4.0, dt=1e-2, dtype="float32", method="rk4")
    assert result.dtype == "float32" and result.tol == 1e-3 and result.final_state.dtype == np.float32
    assert np.allclose(result.settling_time, _scalar_exact(0.5, 1.0, np.array([0.8, -0.5])), rtol=1e-3)


def test_tolerance_below_the_residual_warns():
    law = laws.integrator_power(kappa=-0.5, k=1.0)  # residual h^{1/0.5} = 1e-4 at h = 1e-2
    with pytest.warns(UserWarning, match="residual"):
        simulate(systems.integrator(), law, [[1.0]], t1=4.0, dt=1e-2, tol=1e-6, method="rk4")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = simulate(systems.integrator(), law, [[1.0]], t1=4.0, dt=1e-2, method="rk4")
    assert result.tol >= 1e-4


def test_reference_method_is_reachable_and_agrees_with_the_exact_time():
    law = laws.integrator_power(kappa=-0.4, k=1.5)
    x0 = np.array([[1.0], [-0.2]])
    result = simulate(systems.integrator(), law, x0, t1=2.0, dt=1e-3, method="reference")
    assert result.method == "reference" and np.all(result.converged)
    assert np.allclose(result.settling_time, _scalar_exact(0.6, 1.5, x0[:, 0]), rtol=1e-6)


def test_certify_flags_under_resolved_and_passes_resolved():
    law = laws.di_g2(kappa=-0.25, k1=1.0, k2=3.0)
    x0 = np.array([[1.0, 0.0], [-0.5, 0.8]])
    fine = simulate(systems.double_integrator(), law, x0, t1=8.0, dt=2e-3, certify=True, method="rk4")
    assert np.all(fine.certified == 1)
    assert np.allclose(fine.settling_time, fine.settling_time_refined, rtol=1e-3)
    # 8 steps per unit time on a closed loop whose settling takes ~4: off by more than 1%
    coarse = simulate(systems.double_integrator(), law, x0, t1=8.0, dt=0.25, certify=True, tol=1e-2, method="rk4")
    assert np.all(coarse.certified == 0)
    # escalated to dt/8 the time is right (4.09 and 3.50 s against 4.10 and 3.25), its bar too wide to certify
    assert np.all(np.abs(coarse.settling_time - fine.settling_time) <= coarse.settling_time_error)
    sampled = simulate(systems.double_integrator(), law, np.tile(x0, (5, 1)), t1=8.0, dt=2e-3, certify=3, method="rk4")
    assert np.sum(sampled.certified == 1) == 3 and np.sum(sampled.certified == -1) == 7
