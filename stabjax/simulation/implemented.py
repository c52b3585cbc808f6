"""The implemented loop inside the compiled batch: held control, noise, disturbance, saturation, delay.

A :class:`~stabjax.Implementation` becomes a static :class:`LoopConfig` (which parts of the loop there
are, the steps per sample) and traced :class:`LoopInputs` (the amplitudes, the seed, each trajectory's
state index), so that new amplitudes do not compile again. Per step k (absolute: t_k = k·dt from t = 0):

- zero-order hold (``sample_period`` Ts = m_s·dt): at a sample (k ≡ 0 mod m_s, and at t0) the law of
  the step's phase is evaluated on the measured state x + noise, saturated, pushed through the delay
  buffer and held; between samples the plant integrates ẋ = f(x, u_held + d) with the fixed-step
  scheme. A sample interval that straddles T/2 holds the phase-1 control into phase 2, as a ZOH does
  (steps never straddle T/2: the plan puts it on the grid);
- without a sample period, u = sat(law(x)) + d inside the step's field; the laws' control forms
  (semi-implicit scheme) are kept with a disturbance (its value moves their offset) and dropped with
  saturation (the scheme then solves by bisection on the saturated field);
- noise: uniform in [-a_i, a_i] per coordinate (or σ^{r_i}), from the counter-based key
  ``fold_in(fold_in(key(noise_seed), state_index), sample_number)``: a function of the seed, the
  trajectory's state index and the absolute sample number only;
- disturbance: added to the applied input after saturation, evaluated at the step's midpoint
  ((k + 1/2)·dt; the disturbance is the plant's, not sampled by the controller); piecewise: the draw
  of piece floor(t/P) from ``fold_in(fold_in(fold_in(key(noise_seed), state_index), piece), 1)``;
- delay of d samples: the applied control is the one sampled d samples earlier, 0 before the first.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..settling import Status
from .fields import PhaseField


@dataclasses.dataclass(frozen=True)
class LoopConfig:
    """The static structure of the implemented loop (part of the compiled function's key).

    Attributes:
        steps_per_sample: m_s = Ts/dt, or ``None`` (continuous-time control).
        saturated: a saturation is set.
        noise_kind: ``None``, ``"uniform"`` or ``"homogeneous"``.
        disturbance_kind: ``None``, ``"constant"``, ``"sinusoidal"`` or ``"piecewise"``.
        delay: samples of input delay (0: none).
        perturbs: sampling, noise or a disturbance: the loop cannot arrive at the origin.
    """

    steps_per_sample: int | None = None
    saturated: bool = False
    noise_kind: str | None = None
    disturbance_kind: str | None = None
    delay: int = 0
    perturbs: bool = False

    def refined(self, factor: int) -> "LoopConfig":
        """The same loop at a step ``factor`` times smaller (the sample period stays)."""
        if self.steps_per_sample is None:
            return self
        return dataclasses.replace(self, steps_per_sample=self.steps_per_sample * factor)


class LoopInputs(NamedTuple):
    """The traced inputs of the loop: amplitudes (shared by a chunk) and each trajectory's state index."""

    saturation: jax.Array  # (m,)
    noise: jax.Array  # (n,) amplitudes, or σ (homogeneous)
    disturbance: jax.Array  # (m,)
    frequency: jax.Array  # ω (sinusoidal)
    piece_period: jax.Array  # P (piecewise)
    seed: jax.Array  # uint32
    state_index: jax.Array  # (B,) int32


class Held(NamedTuple):
    """The controller's memory, trajectories last: the applied control (m, B), the delay buffer (d, m, B)."""

    u: jax.Array
    buffer: jax.Array


def loop_config(implementation, dt) -> LoopConfig:
    """The :class:`LoopConfig` of ``implementation`` at step ``dt`` (``ValueError`` naming sample_period).

    Args:
        implementation: a :class:`~stabjax.Implementation` with something set.
        dt: the step (an array over a batch of periods: one value required with a sample period).
    """
    steps_per_sample = None
    if implementation.sample_period is not None:
        dts = np.unique(np.asarray(dt, dtype=float))
        if dts.size != 1:
            raise ValueError(
                "sample_period with a batch of steps dt (a batch of periods T) would need a different "
                "number of steps per sample per point: give one T per call"
            )
        ratio = implementation.sample_period / float(dts[0])
        steps_per_sample = round(ratio)
        if steps_per_sample < 1 or abs(ratio - steps_per_sample) > 1e-9 * max(1.0, ratio):
            raise ValueError(
                f"sample_period = {implementation.sample_period:g} must be a whole multiple of the step "
                f"dt = {float(dts[0]):.6g} (sample_period/dt = {ratio:.9g})"
            )
    return LoopConfig(
        steps_per_sample=steps_per_sample,
        saturated=implementation.saturation is not None,
        noise_kind=implementation.noise_kind if implementation.noise else None,
        disturbance_kind=implementation.disturbance_kind if implementation.disturbance else None,
        delay=implementation.delay or 0,
        perturbs=implementation.perturbs,
    )


def _per(value, size, name, what, dtype):
    array = np.asarray(0.0 if value is None else value, dtype=float).reshape(-1)
    if array.size not in (1, size):
        raise ValueError(f"{name}: one value or one per {what} ({size}), got {array.size}")
    return jnp.asarray(np.broadcast_to(array, (size,)), dtype)


def loop_inputs(implementation, n_states, n_controls, dtype) -> LoopInputs:
    """The traced :class:`LoopInputs` of ``implementation`` (state indices filled in per chunk)."""
    noise = implementation.noise
    homogeneous = implementation.noise_kind == "homogeneous"
    return LoopInputs(
        saturation=_per(implementation.saturation, n_controls, "saturation", "input", dtype),
        noise=_per(noise, 1 if homogeneous else n_states, "noise", "state coordinate", dtype),
        disturbance=_per(implementation.disturbance, n_controls, "disturbance", "input", dtype),
        frequency=jnp.asarray(implementation.disturbance_frequency or 0.0, dtype),
        piece_period=jnp.asarray(implementation.disturbance_period or 1.0, dtype),
        seed=jnp.asarray(implementation.noise_seed, jnp.uint32),
        state_index=jnp.zeros((0,), jnp.int32),
    )


def saturate(config: LoopConfig, inputs: LoopInputs, u):
    """u clipped to [-u_max, u_max] per input (u itself without saturation)."""
    return jnp.clip(u, -inputs.saturation, inputs.saturation) if config.saturated else u


def _key(inputs, index, counter):
    return jax.random.fold_in(jax.random.fold_in(jax.random.key(inputs.seed), index), counter)


def measurement_noise(config: LoopConfig, inputs: LoopInputs, weights, index, sample, like):
    """The noise of sample number ``sample`` of the trajectory with state index ``index``, shape (n,)."""
    unit = jax.random.uniform(_key(inputs, index, sample), like.shape, like.dtype, -1.0, 1.0)
    if config.noise_kind == "homogeneous":
        return unit * inputs.noise[0] ** jnp.asarray(weights, like.dtype)
    return unit * inputs.noise


def disturbance_at(config: LoopConfig, inputs: LoopInputs, index, k, h):
    """The input disturbance over step k (at its midpoint), shape (m,), or ``None`` without one."""
    kind = config.disturbance_kind
    if kind is None:
        return None
    if kind == "constant":
        return inputs.disturbance
    t = (k.astype(h.dtype) + 0.5) * h
    if kind == "sinusoidal":
        return inputs.disturbance * jnp.sin(inputs.frequency * t)
    piece = jnp.floor(t / inputs.piece_period).astype(jnp.int32)
    key = jax.random.fold_in(_key(inputs, index, piece), 1)
    unit = jax.random.uniform(key, inputs.disturbance.shape, h.dtype, -1.0, 1.0)
    return unit * inputs.disturbance


def _shifted_forms(forms, d):
    """The control forms of u + d: each declared form's offset moved by d (exact, the form stays)."""

    def shifted(x, j):
        found = forms(x, j)
        if found is None or d is None:
            return found
        return tuple(None if f is None else f._replace(offset=f.offset + d[c]) for c, f in enumerate(found))

    return shifted


def applied_control(config: LoopConfig | None, inputs: LoopInputs, law, phase: int, x):
    """The continuous-time control of one trajectory: sat(law_phase(x)), shape (m,)."""
    u = law.phase_feedbacks()[phase](x)
    return u if config is None else saturate(config, inputs, u)


def loop_field(config: LoopConfig, inputs: LoopInputs, system, law, phase: int, u_held, d):
    """The field of one step of one trajectory: the plant under the held (or saturated, disturbed) input."""
    if config.steps_per_sample is not None:
        applied = u_held if d is None else u_held + d
        return PhaseField(system, lambda x: applied, None)
    feedback = law.phase_feedbacks()[phase]
    if config.saturated:
        if d is None:
            return PhaseField(system, lambda x: saturate(config, inputs, feedback(x)), None)
        return PhaseField(system, lambda x: saturate(config, inputs, feedback(x)) + d, None)
    if d is None:
        return PhaseField(system, feedback, law.phase_control_forms()[phase])
    return PhaseField(system, lambda x: feedback(x) + d, _shifted_forms(law.phase_control_forms()[phase], d))


def init_held(config: LoopConfig, n_controls: int, batch: int, dtype) -> Held:
    """The controller's memory before the first sample: zeros."""
    return Held(jnp.zeros((n_controls, batch), dtype), jnp.zeros((config.delay, n_controls, batch), dtype))


def sample_rows(config: LoopConfig, inputs: LoopInputs, take_one, params, held: Held, x_rows, k, start):
    """The held control after step k's sample, if step k starts one (rows: trajectories last).

    ``take_one(p, x, index, sample)`` -> the saturated control of the measured state of one trajectory
    (m,); the test k ≡ 0 mod m_s (or k = start) is one scalar for the whole batch, so only the
    sampling steps evaluate the law.
    """
    m_s = config.steps_per_sample

    def take(held):
        sample = k // m_s
        u = jax.vmap(take_one, in_axes=(0, 1, 0, None), out_axes=1)(params, x_rows, inputs.state_index, sample)
        if not config.delay:
            return Held(u, held.buffer)
        return Held(held.buffer[0], jnp.concatenate([held.buffer[1:], u[None]], 0))

    return jax.lax.cond((k % m_s == 0) | (k == start), take, lambda held: held, held)


def sampled_control(config: LoopConfig, inputs: LoopInputs, law, phase: int, x, index, sample):
    """sat(law_phase(x + noise)) of one trajectory at sample number ``sample``, shape (m,)."""
    if config.noise_kind is not None:
        weights = law.settling_weights() if config.noise_kind == "homogeneous" else None
        x = x + measurement_noise(config, inputs, weights, index, sample, x)
    return saturate(config, inputs, law.phase_feedbacks()[phase](x))


def perturbed_metrics(metrics):
    """A loop that cannot arrive at the origin (sampled, noisy, disturbed): SETTLED is IN_TOL (inside tol at
    the horizon, no arrival), CHATTERING is NOT_SETTLED (its floor is the loop's cycle, not the step's)."""
    status = metrics.status
    status = jnp.where(status == Status.SETTLED, jnp.int8(Status.IN_TOL), status)
    status = jnp.where(status == Status.CHATTERING, jnp.int8(Status.NOT_SETTLED), status).astype(jnp.int8)
    never = jnp.full_like(metrics.settling_time, jnp.inf)
    zero = jnp.zeros_like(metrics.reexcited)
    return metrics._replace(
        status=status,
        settling_time=never,
        settling_time_error=never,
        reexcited=zero,
        tail_spans_switch=zero,
        dwell_levels=zero,
    )
