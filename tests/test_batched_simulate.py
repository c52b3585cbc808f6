"""The batched fast path of ``simulate`` against the step-by-step single-trajectory code.

``simulate`` steps a chunk as rows (n, B) and keeps a lean settling ladder (exits only);
``trajectory`` still runs the single-trajectory scan, and ``settling.update_carry`` is the
step-by-step ladder. They must give the same numbers.
"""

import functools
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from stabjax import Status, laws, settling, simulate, systems, trajectory

UNICYCLE = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3.0, k1=10.0, k2=5.0, k3=5.0)


def _norm_sequences(rng, count=64, steps=300):
    """Norm histories that fall through the ladder, bounce back over levels and stall."""
    t = np.arange(steps + 1)[:, None]
    start = 10 ** rng.uniform(-7, -1, count)
    decay = rng.uniform(0.005, 0.05, count)
    wiggle = 1 + 0.9 * np.sin(rng.uniform(0.05, 0.5, count) * t) ** 2
    floor = 10 ** rng.uniform(-14, -6, count)
    return (start * np.exp(-decay * t) * wiggle + floor).T  # (count, steps + 1)


@functools.partial(jax.jit, static_argnums=(2, 3, 4))
def _step_by_step(norms, levels, h, first_start, second_start):
    def step(k, carry):
        window = ((k > first_start) & (k <= second_start), k > second_start)
        return settling.update_carry(carry, k * h, norms[k], levels, *window)

    return jax.lax.fori_loop(1, norms.shape[0], step, settling.init_carry(norms[0], levels))


@functools.partial(jax.jit, static_argnums=(2, 3, 4))
def _lean(norms, levels, h, first_start, second_start):
    def step(k, ladder):
        window = ((k > first_start) & (k <= second_start), k > second_start)
        return settling.update_ladder(ladder, k, norms[k - 1], norms[k], levels, *window)

    ladder = jax.lax.fori_loop(1, norms.shape[0], step, settling.init_ladder(norms[0], levels))
    return settling.settling_carry(ladder, norms[-1], levels, jnp.asarray(h), jnp.asarray(False))


@jax.jit
def _outcome(carry, levels, h):
    """Exit times, settling estimate and status of a carry, in one compiled call."""
    exits = settling.exit_times(carry, levels, h)
    estimate = settling.settling_estimate(carry, settling.SettlingContext(levels, h))
    return exits, estimate, settling.classify(carry, exits[settling.TOL_INDEX])


def test_lean_ladder_gives_the_step_by_step_exit_times_and_estimates(rng):
    h, tol = 1e-2, 1e-5
    levels = settling.levels_for(jnp.asarray(tol))
    for history in _norm_sequences(rng):
        history = jnp.asarray(history)
        reference = _step_by_step(history, levels, h, 200, 250)
        lean = _lean(history, levels, h, 200, 250)
        assert np.array_equal(np.asarray(reference.ever_above), np.asarray(lean.ever_above))
        assert np.array_equal(np.asarray(reference.pending), np.asarray(lean.pending))
        expected, got = _outcome(reference, levels, jnp.asarray(h)), _outcome(lean, levels, jnp.asarray(h))
        for a, b in zip(jax.tree.leaves(expected), jax.tree.leaves(got), strict=True):
            assert np.array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.parametrize("method", ["rk4", "semi_implicit_euler"])
def test_batched_rows_match_the_single_trajectory_scan(rng, method):
    x0 = rng.uniform(-0.1, 0.1, size=(5, 3))
    law = laws.unicycle(**UNICYCLE)
    options = dict(periods=1, steps_per_half_period=100, method=method)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # some of these short runs stall above tol: not the point here
        result = simulate(systems.unicycle(), law, x0, tol=1e-3, norm="max", **options)
    path = trajectory(systems.unicycle(), law, x0, **options)
    assert np.allclose(result.final_state, path.x[:, -1], rtol=0, atol=1e-13)
    assert np.allclose(result.max_norm, np.abs(path.x).max(axis=(1, 2)), rtol=1e-13, atol=0)


def test_divergence_freezes_at_the_last_state_within_the_bound(rng):
    # ẋ = -k{x}^a with k < 0 runs away; the step that first crosses the bound is rejected
    x0 = np.array([[0.5], [-0.8], [1e-3]])
    law = laws.integrator_power(kappa=-0.5, k=-1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # tol below the a priori residual, on purpose
        result = simulate(systems.integrator(), law, x0, t1=4.0, dt=1e-2, blowup=1.5, tol=1e-3, method="rk4")
    path = trajectory(systems.integrator(), law, x0, t1=4.0, dt=1e-2, blowup=1.5, method="rk4")
    assert np.all(result.status == Status.DIVERGED)
    assert np.all(np.abs(result.final_state) <= 1.5)
    assert np.array_equal(result.final_state, path.x[:, -1])
    assert np.array_equal(result.max_norm, np.abs(path.x).max(axis=(1, 2)))


def test_a_gain_sweep_runs_as_one_batch_and_matches_separate_runs(rng):
    x0 = rng.uniform(-0.1, 0.1, size=(3, 3))
    options = dict(periods=1, steps_per_half_period=100, tol=1e-3)
    batch = simulate(systems.unicycle(), laws.unicycle(**{**UNICYCLE, "kappa2": np.array([-0.1, -0.2])}), x0, **options)
    for i, kappa2 in enumerate((-0.1, -0.2)):
        alone = simulate(systems.unicycle(), laws.unicycle(**{**UNICYCLE, "kappa2": kappa2}), x0, **options)
        assert np.allclose(batch.final_state[i], alone.final_state, rtol=0, atol=1e-13)
        assert np.array_equal(batch.status[i], alone.status)


def test_a_small_call_traces_its_scalars_and_agrees_with_a_compiled_in_run(rng):
    # at most SMALL_CALL_STEPS trajectory-steps: scalars and step plan traced, one executable for the
    # run, its re-runs (here certification at dt/2 and dt/4) and the next call with another gain value
    from stabjax.simulation import compile_count

    x0 = rng.uniform(-0.1, 0.1, size=(11, 3))
    law, options = laws.unicycle(**{**UNICYCLE, "k3": 7.0}), dict(periods=2, steps_per_half_period=200, tol=1e-4)
    before = compile_count("simulate_batch")
    certified = simulate(systems.unicycle(), law, x0, certify=True, **options)
    assert compile_count("simulate_batch") - before <= 1  # 0 where an earlier test made the same program
    assert (certified.certify_level >= 0).all()  # every pair was checked: re-run at dt/2 (or finer) there
    simulate(systems.unicycle(), law.replace(k3=7.5), x0, **options)
    assert compile_count("simulate_batch") - before <= 1
    # the batch with every scalar traced against the same batch with them compiled in (sqrt, not exp·log)
    compiled, traced = _batch_both_ways(law, systems.unicycle(), x0, "semi_implicit_euler", True, **options)
    assert np.array_equal(compiled.status, traced.status) and np.isfinite(compiled.settling_time).sum() >= 4
    # exp·log instead of sqrt moves the last bits; the extrapolated time, from exits near the floor, by
    # up to 3.9e-9 relative (measured), the statuses not at all
    np.testing.assert_allclose(traced.settling_time, compiled.settling_time, rtol=1e-7)
    # the states at the horizon sit on the step's floor (|x3| ~ 1e-8), where the rounding grows: 2.4e-10 measured
    np.testing.assert_allclose(traced.final_state, compiled.final_state, rtol=0, atol=1e-9)


def _batch_both_ways(law, system, x0, method="rk4", trace_all=False, tol=1e-3, **options):
    """The compiled batch with the plan's numbers compiled in and traced, on the same inputs (with
    ``trace_all``, as a small call runs it: the scalar parameters traced too)."""
    from stabjax.integrators.registry import resolve_method
    from stabjax.simulation import simulate_batch
    from stabjax.simulation.pairs import split_params
    from stabjax.simulation.plan import plan_steps

    x0 = jnp.asarray(x0)
    plan, _, duration = plan_steps(law, **options)
    stepper = resolve_method(method, law).for_system(system)
    scalars = dict(horizon=jnp.asarray(float(duration)), tol=jnp.asarray(tol), blowup=jnp.asarray(1e6))
    runs = []
    for traced in (False, True):
        params, constants, _ = split_params((system, law), (), x0.dtype, trace_all=traced and trace_all)
        params = jax.tree.map(lambda leaf: jnp.broadcast_to(leaf, (x0.shape[0],)), params)
        runs.append(
            simulate_batch(
                params, constants, x0, plan=plan, stepper=stepper, norm="homogeneous", traced_steps=traced, **scalars
            )
        )
    return tuple(runs)


# from 0 (slow: 10 s; the small-call test above compares traced and compiled-in runs from 0), from
# inside phase 1, from inside phase 2
@pytest.mark.parametrize("t0", [pytest.param(0.0, marks=pytest.mark.slow), 0.7, 1.3])
def test_traced_step_counts_give_the_compiled_in_numbers(rng, t0):
    # the re-runs of escalation and continuation trace the plan (one executable for every step):
    # the same statuses as the run that compiles it in, and numbers that differ from its by no more
    # than a change of x0 in its last bit makes (RK4's floor near the origin amplifies rounding)
    x0 = rng.uniform(-0.1, 0.1, size=(6, 3))
    law, system, options = laws.unicycle(**UNICYCLE), systems.unicycle(), dict(periods=3, t0=t0, dt=0.02)
    static, traced = _batch_both_ways(law, system, x0, **options)
    nudged, _ = _batch_both_ways(law, system, x0 * (1 + 2.2e-16), **options)
    assert np.isfinite(static.settling_time).sum() >= 4  # the candidates' path is exercised
    for name in ("status", "tail_spans_switch", "reexcited"):
        assert np.array_equal(getattr(static, name), getattr(traced, name)), name
    for name in ("settling_time", "settling_time_error", "settling_time_at_tol", "final_state", "floor"):
        a, b, c = (np.asarray(getattr(m, name)) for m in (static, traced, nudged))
        rounding = np.nanmax(np.abs(a - c), initial=0.0) + 1e-12 * np.nanmax(np.abs(a), initial=0.0)
        assert np.nanmax(np.abs(a - b), initial=0.0) <= 100 * rounding, name
