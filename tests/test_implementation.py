"""The implemented loop (``stabjax.Implementation``): each check against an exact answer or a numpy
transcription of the sampled map written here, not stabjax's stepping code.

The scalar law u = -k{x}^{1+κ} on ẋ = u (``integrator_power``): held over Ts it is the map
x_{n+1} = x_n - Ts k{x_n}^{1+κ} (the plant integrates a constant input exactly), whose attracting
2-cycle for -1 < κ < 0 is ±(Ts k/2)^{-1/κ}; under |u| <= u_max its settling time is
(|x0| - x_s)/u_max + x_s^{-κ}/(-κk), x_s = (u_max/k)^{1/(1+κ)}.
"""

import numpy as np
import pytest

import stabjax
from stabjax import Implementation, Status, laws, systems

TS, DT = 0.02, 0.002  # ten steps per sample
X0 = np.array([[1.0], [-0.7], [0.3]])


def held_map(x0, kappa, k, ts, samples):
    """x_n of the sampled scalar loop, n = 0 … samples (numpy, per initial state)."""
    x = np.empty((samples + 1,) + np.shape(x0))
    x[0] = x0
    for n in range(samples):
        x[n + 1] = x[n] - ts * k * np.sign(x[n]) * np.abs(x[n]) ** (1 + kappa)
    return x


def states_at_steps(samples_x, kappa, k, ts, dt):
    """x at every step: linear between samples (ẋ = u_n held), from the map's samples."""
    per = round(ts / dt)
    u = -k * np.sign(samples_x[:-1]) * np.abs(samples_x[:-1]) ** (1 + kappa)
    fraction = np.arange(per) * dt
    inner = samples_x[:-1, None] + fraction[None, :, None] * u[:, None]
    return np.concatenate([inner.reshape((-1,) + samples_x.shape[1:]), samples_x[-1:]])


@pytest.fixture(scope="module")
def sampled():
    """Two κ in one batch, held over TS from X0 for 5 s."""
    law = laws.integrator_power(kappa=np.array([-0.5, -0.3]), k=1.0)
    return stabjax.simulate(
        systems.integrator(), law, X0, t1=5.0, dt=DT, tol=1e-3, implementation=Implementation(sample_period=TS)
    )


def test_options_are_checked_where_they_are_built():
    assert not Implementation().is_set and Implementation(sample_period=0.1).is_set
    for bad, name in (
        (dict(sample_period=-1.0), "sample_period"),
        (dict(noise=1e-3), "sample_period"),
        (dict(sample_period=0.1, delay=1.5), "delay"),
        (dict(delay=2), "sample_period"),
        (dict(saturation=0.0), "saturation"),
        (dict(saturation=(1.0, -1.0)), "saturation"),
        (dict(sample_period=0.1, noise=1e-3, noise_kind="gauss"), "noise_kind"),
        (dict(disturbance=0.1, disturbance_kind="sinusoidal"), "disturbance_frequency"),
        (dict(disturbance=0.1, disturbance_kind="piecewise"), "disturbance_period"),
    ):
        with pytest.raises(ValueError, match=name):
            Implementation(**bad)
    attrs = Implementation(sample_period=0.01, noise=(1e-3, 2e-3), saturation=5).attrs()
    assert attrs == {
        "implementation_sample_period": 0.01,
        "implementation_noise": [1e-3, 2e-3],
        "implementation_noise_kind": "uniform",
        "implementation_noise_seed": 0,
        "implementation_saturation": 5.0,
    }


def test_simulate_refuses_what_the_loop_cannot_run():
    law = laws.integrator_power(kappa=-0.5, k=1.0)
    with pytest.raises(ValueError, match="sample_period"):  # 0.015 / 0.002 = 7.5 steps
        stabjax.simulate(
            systems.integrator(), law, X0, t1=1.0, dt=DT, implementation=Implementation(sample_period=0.015)
        )
    with pytest.raises(ValueError, match="implementation"):
        stabjax.simulate(
            systems.integrator(),
            law,
            X0,
            t1=1.0,
            dt=DT,
            method="reference",
            implementation=Implementation(saturation=1),
        )
    with pytest.raises(ValueError, match="noise"):  # one amplitude per state coordinate (n = 1)
        stabjax.simulate(
            systems.integrator(), law, X0, t1=1.0, dt=DT, implementation=Implementation(sample_period=TS, noise=(1, 2))
        )


def test_held_law_is_the_exact_sampled_map(sampled):
    samples = round(5.0 / TS)
    for row, kappa in enumerate((-0.5, -0.3)):
        x = held_map(X0[:, 0], kappa, 1.0, TS, samples)
        np.testing.assert_allclose(sampled.final_state[row, :, 0], x[-1], rtol=0, atol=1e-13)
        cycle = (TS * 1.0 / 2) ** (-1 / kappa)
        np.testing.assert_allclose(sampled.ultimate_bound[row], cycle, rtol=1e-9)
        # the practical settling time: the entry, to the step, into a level in (2 bound, 2^(1/4) 2 bound]
        steps = np.abs(states_at_steps(x, kappa, 1.0, TS, DT))
        for state in range(X0.shape[0]):
            entry = [DT * (1 + np.flatnonzero(steps[:, state] > level)[-1]) for level in (2 * cycle, 2**1.25 * cycle)]
            assert entry[1] <= sampled.practical_settling_time[row, state] <= entry[0]
    # a sampled loop ends in its cycle: inside tol (1e-4 and 2e-7 < 1e-3) but not arrived
    assert np.all(sampled.status == Status.IN_TOL) and np.all(np.isnan(sampled.settling_time))
    assert np.all(np.isfinite(sampled.settling_time_lower)) and sampled.method == "rk4"
    assert sampled.attrs()["implementation_sample_period"] == TS and sampled.attrs()["practical_factor"] == 2.0


def test_held_control_metrics_are_those_of_the_map(sampled):
    samples = round(5.0 / TS)
    for row, kappa in enumerate((-0.5, -0.3)):
        x = held_map(X0[:, 0], kappa, 1.0, TS, samples)
        u = -np.sign(x[:-1]) * np.abs(x[:-1]) ** (1 + kappa)  # held over each sample interval
        np.testing.assert_allclose(sampled.peak_control[row], np.abs(u).max(0), rtol=1e-12)
        np.testing.assert_allclose(sampled.control_effort[row], TS * (u**2).sum(0), rtol=1e-10)
        np.testing.assert_allclose(sampled.control_variation[row], np.abs(np.diff(u, axis=0)).sum(0), rtol=1e-10)


def test_trajectory_records_the_same_loop():
    law = laws.integrator_power(kappa=-0.5, k=1.0)
    path = stabjax.trajectory(
        systems.integrator(), law, X0, t1=1.0, dt=DT, implementation=Implementation(sample_period=TS)
    )
    x = held_map(X0[:, 0], -0.5, 1.0, TS, round(1.0 / TS))
    np.testing.assert_allclose(path.x[:, ::10, 0].T, x, rtol=0, atol=1e-14)
    u = -np.sign(x[:-1]) * np.abs(x[:-1]) ** 0.5
    np.testing.assert_allclose(path.u[:, :-1:10, 0].T, u, rtol=1e-14)
    np.testing.assert_array_equal(path.u[:, 5, 0], path.u[:, 0, 0])  # held between samples


def test_saturated_law_settles_at_the_exact_time():
    k, kappa, u_max = 1.0, -0.5, 0.5
    x_s = (u_max / k) ** (1 / (1 + kappa))  # 0.25
    x0 = np.array([[1.0], [-2.0], [0.2]])  # the last one never saturates (|u| = 0.447 < 0.5)
    result = stabjax.simulate(
        systems.integrator(),
        laws.integrator_power(kappa=kappa, k=k),
        x0,
        t1=6.0,
        dt=5e-4,
        tol=1e-6,
        implementation=Implementation(saturation=u_max),
    )
    a = np.abs(x0[:, 0])
    saturated = a > x_s
    exact = np.where(saturated, (a - x_s) / u_max + x_s**-kappa / (-kappa * k), a**-kappa / (-kappa * k))
    assert np.all(result.status == Status.SETTLED)
    assert np.all(np.abs(result.settling_time - exact) <= result.settling_time_error)
    np.testing.assert_allclose(result.settling_time, exact, atol=6 * 5e-4)  # semi-implicit Euler: order 1
    peak = np.where(saturated, u_max, k * a ** (1 + kappa))
    np.testing.assert_allclose(result.peak_control, peak, rtol=1e-12)
    effort = np.where(
        saturated, u_max * (a - x_s) + k * x_s ** (2 + kappa) / (2 + kappa), k * a ** (2 + kappa) / (2 + kappa)
    )
    np.testing.assert_allclose(result.control_effort, effort, rtol=1e-3)
    np.testing.assert_allclose(result.control_variation, peak, rtol=1e-6)  # monotone from the peak to 0


def test_noise_follows_the_state_index_not_the_chunk():
    law = laws.integrator_power(kappa=-0.5, k=1.0)
    x0 = np.linspace(-1.0, 1.0, 5)[:, None]
    noisy = Implementation(sample_period=TS, noise=1e-3, noise_seed=3)

    def run(states, chunk_size, **extra):
        return stabjax.simulate(
            systems.integrator(),
            law,
            states,
            t1=2.0,
            dt=DT,
            tol=1e-3,
            implementation=noisy,
            chunk_size=chunk_size,
            **extra,
        )

    names = ("final_state", "ultimate_bound", "control_effort", "control_variation", "practical_settling_time")
    whole = run(x0, 8)
    chunked = run(x0, 2)
    order = np.arange(5)[::-1]
    reversed_ = run(x0[order], 8, state_index=order)
    for name in names:
        np.testing.assert_array_equal(getattr(chunked, name), getattr(whole, name))
        np.testing.assert_array_equal(getattr(reversed_, name)[np.argsort(order)], getattr(whole, name))
    # the noise is there: the cycle is no longer the noise-free 2-cycle of size 1e-4
    shifted = run(x0[order], 8)  # the same states with other indices draw other noise
    assert not np.array_equal(shifted.final_state[np.argsort(order)], whole.final_state)
    assert np.all(np.abs(whole.ultimate_bound - 1e-4) > 1e-7)


def test_continuous_run_has_the_loop_metrics():
    law = laws.integrator_power(kappa=-0.5, k=1.0)
    x0 = np.array([[1.0], [-0.5]])
    plain = stabjax.simulate(systems.integrator(), law, x0, t1=3.0, dt=1e-3, tol=1e-6)
    unset = stabjax.simulate(systems.integrator(), law, x0, t1=3.0, dt=1e-3, tol=1e-6, implementation=Implementation())
    for name, value in plain.to_dict().items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(getattr(unset, name), value)
    a = np.abs(x0[:, 0])
    np.testing.assert_allclose(plain.control_effort, a**1.5 / 1.5, rtol=2e-3)  # k x0^{2+κ}/(2+κ)
    np.testing.assert_allclose(plain.peak_control, a**0.5, rtol=1e-12)
    np.testing.assert_allclose(plain.control_variation, a**0.5, rtol=1e-6)
    # arrived exactly (semi-implicit): the bound is 0 and the practical time is the arrival, to a few steps
    assert np.all(plain.ultimate_bound < 1e-20)
    np.testing.assert_allclose(plain.practical_settling_time, 2 * a**0.5, atol=0.02)


@pytest.mark.slow
def test_sampled_loop_converges_to_the_continuous_one_at_first_order():
    law = laws.integrator_power(kappa=-0.5, k=1.0)
    x0 = np.array([[1.0]])
    errors = []
    for ts in (0.04, 0.02, 0.01):
        result = stabjax.simulate(
            systems.integrator(), law, x0, t1=1.0, dt=0.002, tol=1e-3, implementation=Implementation(sample_period=ts)
        )
        # x(1) = (1 - 1/2)^2 and the effort ∫_0^1 x dt = 7/12 of the continuous law
        errors.append((abs(result.final_state[0, 0] - 0.25), abs(result.control_effort[0] - 7 / 12)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 0.9) & (orders < 1.1)), orders


def test_delayed_saturated_disturbed_loop_is_its_map():
    """Delay 2 samples, |u| <= 0.4, d = 0.05 sin(3t) at each step's midpoint, against a numpy loop."""
    law = laws.integrator_power(kappa=-0.5, k=1.0)
    implementation = Implementation(
        sample_period=TS,
        delay=2,
        saturation=0.4,
        disturbance=0.05,
        disturbance_kind="sinusoidal",
        disturbance_frequency=3.0,
    )
    result = stabjax.simulate(systems.integrator(), law, X0, t1=1.0, dt=DT, tol=1e-3, implementation=implementation)
    x = X0[:, 0].copy()
    pending = [np.zeros_like(x), np.zeros_like(x)]  # nothing applied before the first delayed control
    applied_all = []
    for k in range(round(1.0 / DT)):
        if k % 10 == 0:
            pending.append(np.clip(-np.sign(x) * np.abs(x) ** 0.5, -0.4, 0.4))
            applied = pending.pop(0)
        applied_all.append(applied)
        x = x + DT * (applied + 0.05 * np.sin(3.0 * (k + 0.5) * DT))
    np.testing.assert_allclose(result.final_state[:, 0], x, rtol=0, atol=1e-13)
    applied_all = np.array(applied_all)
    np.testing.assert_allclose(result.peak_control, np.abs(applied_all).max(0), rtol=1e-12)
    np.testing.assert_allclose(result.control_effort, DT * (applied_all**2).sum(0), rtol=1e-10)
    assert result.attrs()["implementation_delay"] == 2


def test_constant_disturbance_moves_the_equilibrium():
    """ẋ = -k{x}^{1+κ} + d ends at x* = (d/k)^{1/(1+κ)}; the semi-implicit scheme keeps its Newton solve
    (the control forms' offset moves by d)."""
    law = laws.integrator_power(kappa=-0.5, k=2.0)
    x0 = np.array([[1.0], [-1.0]])
    result = stabjax.simulate(
        systems.integrator(), law, x0, t1=4.0, dt=1e-3, tol=1e-6, implementation=Implementation(disturbance=0.1)
    )
    np.testing.assert_allclose(result.final_state[:, 0], (0.1 / 2.0) ** 2, rtol=1e-9)
    assert np.all(result.status == Status.NOT_SETTLED) and np.all(np.isinf(result.settling_time))
    assert result.method == "semi_implicit_euler"


def test_homogeneous_noise_scales_each_coordinate_by_its_weight():
    """σ^{r_i} in coordinate i: the same unit draw as the uniform kind, per the counter-based key."""
    from stabjax.simulation.implemented import loop_config, loop_inputs, measurement_noise

    x = np.zeros(3)
    draws = {}
    for kind, amplitude in (("homogeneous", 1e-2), ("uniform", 1.0)):
        implementation = Implementation(sample_period=0.1, noise=amplitude, noise_kind=kind, noise_seed=5)
        config, inputs = loop_config(implementation, 0.01), loop_inputs(implementation, 3, 2, np.float64)
        draws[kind] = np.asarray(measurement_noise(config, inputs, (1.0, 2.0, 3.0), 7, 11, x))
    np.testing.assert_allclose(draws["homogeneous"], draws["uniform"] * 1e-2 ** np.array([1.0, 2.0, 3.0]), rtol=1e-14)
    assert np.all(np.abs(draws["uniform"]) <= 1.0) and np.unique(draws["uniform"]).size == 3


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:integrator_power. outside the hypotheses")  # k = 0: no control at all
def test_piecewise_disturbance_is_the_documented_stream():
    """With u = 0 (k = 0) the state integrates the disturbance: x(t1) = x0 + P Σ_p d_p, d_p drawn from
    fold_in(fold_in(fold_in(key(seed), state index), p), 1), uniform in [-a, a]."""
    import jax

    law = laws.integrator_power(kappa=-0.5, k=0.0)
    implementation = Implementation(disturbance=0.3, disturbance_kind="piecewise", disturbance_period=0.1, noise_seed=9)
    index = np.array([4, 0, 17])
    result = stabjax.simulate(
        systems.integrator(), law, X0, t1=1.0, dt=0.01, tol=1e-3, implementation=implementation, state_index=index
    )
    expected = []
    for state in index:
        draws = []
        for piece in range(10):
            key = jax.random.fold_in(jax.random.fold_in(jax.random.fold_in(jax.random.key(9), state), piece), 1)
            draws.append(0.3 * float(jax.random.uniform(key, (1,), np.float64, -1.0, 1.0)[0]))
        expected.append(0.1 * sum(draws))
    np.testing.assert_allclose(result.final_state[:, 0] - X0[:, 0], expected, rtol=1e-12)


@pytest.mark.slow
def test_simulate_and_trajectory_run_the_same_periodic_loop():
    """The unicycle (two phases) sampled every 7 steps with noise, delay and saturation: the batch's
    final states are those trajectory records, and a sample interval straddling T/2 holds phase 1's control."""
    law = laws.unicycle(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.2, l=4.0, k1=10.0, k2=5.0, k3=1200.0)
    x0 = np.random.default_rng(3).uniform(-0.1, 0.1, size=(3, 3))
    implementation = Implementation(sample_period=0.14, noise=1e-4, delay=1, saturation=50.0, noise_seed=2)
    options = dict(periods=1, steps_per_half_period=50, implementation=implementation, state_index=np.array([5, 1, 9]))
    result = stabjax.simulate(systems.unicycle(), law, x0, tol=1e-3, **options)
    path = stabjax.trajectory(systems.unicycle(), law, x0, **options)
    np.testing.assert_allclose(result.final_state, path.x[:, -1], rtol=0, atol=1e-14)
    np.testing.assert_allclose(result.peak_control, np.abs(path.u[:, :-1]).max((1, 2)), rtol=1e-14)
    # samples at k = 0, 7, 14, …: the one at k = 49 holds into phase 2 (k = 50 … 55)
    np.testing.assert_array_equal(path.u[:, 50:56], np.repeat(path.u[:, 49:50], 6, axis=1))
    assert path.phase[50] == 0 and path.phase[51] == 1 and result.method == path.method == "rk4"
