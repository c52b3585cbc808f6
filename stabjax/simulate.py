"""Batch simulation: many initial conditions × many parameter points per compiled call.

``simulate`` integrates the closed loop ẋ = f(x, u(t, x)) with a fixed step aligned to the
law's switching times and returns per-trajectory settling metrics computed on the fly
(no stored trajectory); ``trajectory`` stores states and controls of a few trajectories.

The step is single-trajectory code (the law, the system, the stepper), batched with
``jax.vmap`` over (parameter point, initial condition) pairs and compiled once per static
configuration (method, steps per phase, number of phases, chunk size). The loop carries the
batch as contiguous rows (n, B) and the settling ladder as (levels, B), and the per-trajectory
metrics are computed after it; ``trajectory`` keeps the plain single-trajectory scan
(``_drive``). Periodic laws count steps per half period, so a batched T is a traced parameter
and sweeping it does not recompile.

Unbatched (shape ()) parameters of the law and the system are compile-time constants: the
fixed-step methods pass them to the compiled chunk as static Python numbers, so that the
laws' exponents are known at trace time and the signed powers become sqrt and multiplies
where they can (``signed_power``); batched parameters stay traced.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Callable, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import settling
from ._config import x64_enabled
from .integrators import METHODS, stepper_for
from .laws._base import FeedbackLaw
from .settling import Status
from .signed_power import abspow
from .systems import ControlSystem

#: default settling tolerance by dtype and norm. In ρ̄ it is lower than in |x|_inf: ρ̄ raises
#: the coordinates of weight r < 1 to 1/r > 1, so the same number is a larger ball (for di_g1 at
#: κ = -0.25 a ρ̄ tolerance of 1e-6 allows |x2| ≤ 3e-5, and the spiral's staircase ladder then gave
#: settling times 1.3 % off the DOP853 reference; at 1e-8 they are within 0.1 %)
DEFAULT_TOLS = {"float64": {"homogeneous": 1e-8, "max": 1e-6}, "float32": {"homogeneous": 1e-3, "max": 1e-3}}
DEFAULT_TOL = {dtype: tols["max"] for dtype, tols in DEFAULT_TOLS.items()}  # |x|_inf, kept for callers
#: "homogeneous": ρ̄(x) = Σ|x_i|^{1/r_i} (``defrhobar``) with ``law.settling_weights()``;
#: "max": |x|_inf. The homogeneous norm is the default because an explicit scheme's residual
#: is c_i h^{r_i/(-κ)} in coordinate i (READING.md), i.e. about h^{1/(-κ)} in ρ̄ for every
#: coordinate: one tolerance sits above all of them, whereas in the max-norm the coordinates
#: of small weight (x3 of the unicycle, r3 = 1+κ2-ν) dominate with a floor far above the others.
NORMS = ("homogeneous", "max")
#: certification also requires settling-time error estimates within this fraction of the time
CERTIFY_ERROR_RTOL = 0.1
NORM_DESCRIPTIONS = {
    "homogeneous": "rho_bar(x) = sum_i |x_i|^(1/r_i) (defrhobar), r = law.settling_weights()",
    "max": "max_i |x_i|",
}


def state_size(x, weights, norm: str):
    """The size of a state used for settling: ρ̄(x) (``defrhobar``) or |x|_inf."""
    if norm == "max":
        return jnp.max(jnp.abs(x), axis=-1)
    return jnp.sum(abspow(x, 1.0 / weights), axis=-1)


@dataclasses.dataclass(frozen=True)
class StepPlan:
    """Static step structure: how many steps in each phase and how many phases.

    Periodic laws: ``n_half_periods`` half periods of ``steps_per_phase`` steps, phase 1
    first; autonomous laws: one phase of ``steps_per_phase`` steps.
    """

    periodic: bool
    steps_per_phase: int
    n_half_periods: int

    @property
    def total_steps(self) -> int:
        return self.steps_per_phase * (self.n_half_periods if self.periodic else 1)

    @property
    def window(self) -> int:
        """Steps in the final window that measures the chattering floor."""
        if self.periodic:
            return self.steps_per_phase
        return max(2, self.total_steps // 10)

    def refined(self) -> "StepPlan":
        return dataclasses.replace(self, steps_per_phase=2 * self.steps_per_phase)


def plan_steps(law: FeedbackLaw, *, t1=None, periods=None, dt=None, steps_per_half_period=None, steps=None):
    """Turn the user's horizon and step options into a :class:`StepPlan` and a step size.

    Raises ``ValueError`` naming the option when they are missing, contradictory, or do not
    align the steps with the law's switching times.
    """
    period = law.period
    if period is None:
        if periods is not None or steps_per_half_period is not None:
            raise ValueError(f"{law.name} is autonomous: give t1 and dt (or steps), not periods/steps_per_half_period")
        if t1 is None:
            raise ValueError("t1 (the horizon) is required for an autonomous law")
        t1 = float(t1)
        if not (t1 > 0 and math.isfinite(t1)):
            raise ValueError(f"t1 must be a finite positive time, got {t1}")
        if (dt is None) == (steps is None):
            raise ValueError("give exactly one of dt and steps")
        if steps is None:
            steps = _whole(t1 / float(dt), "t1/dt", f"t1 = {t1}, dt = {dt}")
        if int(steps) < 2:
            raise ValueError(f"steps must be >= 2, got {steps}")
        return StepPlan(False, int(steps), 1), t1 / int(steps), t1

    T = settling_np(period)
    T_values = np.unique(T)
    if periods is not None and t1 is not None:
        raise ValueError("give t1 or periods, not both")
    if periods is None and t1 is None:
        raise ValueError(f"{law.name} is periodic: give the horizon as periods (number of periods T) or t1")
    if periods is not None:
        n_half = _whole(2 * float(periods), "2*periods", f"periods = {periods}")
    else:
        if T_values.size != 1:
            raise ValueError("t1 with a batch of periods T is ambiguous: give the horizon as periods")
        n_half = _whole(2 * float(t1) / T_values[0], "t1/(T/2)", f"t1 = {t1}, T = {T_values[0]}")
    if n_half < 1:
        raise ValueError(f"the horizon must cover at least half a period, got {n_half} half periods")
    given = sum(v is not None for v in (dt, steps_per_half_period, steps))
    if given != 1:
        raise ValueError("give exactly one of dt, steps_per_half_period and steps")
    if steps_per_half_period is None:
        if steps is not None:
            steps_per_half_period = _whole(int(steps) / n_half, "steps per half period", f"steps = {steps}")
        else:
            if T_values.size != 1:
                raise ValueError(
                    "dt with a batch of periods T would need a different step count per T: "
                    "give steps_per_half_period instead (dt = T/(2·steps_per_half_period) then follows T)"
                )
            steps_per_half_period = _whole(
                T_values[0] / 2 / float(dt), "(T/2)/dt", f"T = {T_values[0]}, dt = {dt}"
            )
    if int(steps_per_half_period) < 2:
        raise ValueError(f"steps_per_half_period must be >= 2, got {steps_per_half_period}")
    plan = StepPlan(True, int(steps_per_half_period), n_half)
    return plan, T / (2 * plan.steps_per_phase), n_half * T / 2


def settling_np(value):
    return np.asarray(value, dtype=float)


def _whole(ratio: float, what: str, context: str) -> int:
    nearest = round(ratio)
    if nearest < 1 or abs(ratio - nearest) > 1e-9 * max(1.0, abs(ratio)):
        raise ValueError(
            f"{what} = {ratio:.12g} is not a whole number ({context}): steps must align with the "
            f"horizon and the switching times kT, kT + T/2; for example use {max(1, nearest)} steps"
        )
    return int(nearest)


# --------------------------------------------------------------------------------------
# single trajectory
# --------------------------------------------------------------------------------------


def _phase_fields(system, law):
    return tuple((lambda x, fb=fb: system(x, fb(x))) for fb in law.phase_feedbacks())


def _drive(fields, stepper, x0, h, plan: StepPlan, blowup, observer_init, observe):
    """Run the fixed-step scan; ``observe(obs, k, x, phase)`` sees every state.

    Steps never straddle a switching time: each phase is its own scan with its own field,
    so only the active phase's feedback is evaluated.
    """
    phase_count = len(fields)

    def advance(state, phase):
        field = fields[phase]

        def body(state, _):
            x, k, obs, diverged = state
            x_new = stepper(field, x, h)
            bad = ~jnp.all(jnp.isfinite(x_new)) | (jnp.max(jnp.abs(x_new)) > blowup)
            diverged = diverged | bad
            x_new = jnp.where(diverged, x, x_new)  # freeze at the last finite state
            k = k + 1
            obs, out = observe(obs, k, x_new, phase)
            return (x_new, k, obs, diverged), out

        return jax.lax.scan(body, state, None, length=plan.steps_per_phase)

    state = (x0, jnp.int32(0), observer_init, jnp.bool_(False))
    if phase_count == 1:
        state, outputs = advance(state, 0)
        return state, outputs

    n_full, extra = divmod(plan.n_half_periods, 2)

    def one_period(state, _):
        state, out1 = advance(state, 0)
        state, out2 = advance(state, 1)
        return state, (out1, out2)

    outputs = []
    if n_full:
        state, (out1, out2) = jax.lax.scan(one_period, state, None, length=n_full)
        # interleave to time order: (n_full, 2, S, ...) -> (n_full * 2 * S, ...)
        outputs.append(jax.tree.map(lambda a, b: jnp.stack([a, b], 1).reshape((-1,) + a.shape[2:]), out1, out2))
    if extra:
        state, out1 = advance(state, 0)
        outputs.append(out1)
    merged = jax.tree.map(lambda *parts: jnp.concatenate(parts, 0), *outputs) if len(outputs) > 1 else outputs[0]
    return state, merged


class _Metrics(NamedTuple):
    settling_time: jnp.ndarray
    settling_time_error: jnp.ndarray
    settling_time_at_tol: jnp.ndarray
    status: jnp.ndarray
    final_state: jnp.ndarray
    final_norm: jnp.ndarray
    max_norm: jnp.ndarray
    floor: jnp.ndarray


def _settling_weights(law, dtype):
    return jnp.stack([jnp.asarray(w, dtype) for w in law.settling_weights()])


def _step_size(params, plan: StepPlan, horizon):
    _, law = params
    if plan.periodic:
        return law.T / (2 * plan.steps_per_phase)
    return horizon / plan.total_steps


def _batched_step(method: str, system, phase: int, constants):
    """One step of every trajectory on states laid out as rows, shape (n, B).

    The single-trajectory stepper is ``vmap``-ed over the last axis of the state (and the
    leading axis of parameters and step sizes), so that the loop carries contiguous rows x_i
    of length B; with the state as (B, n) every component access x[..., i] is strided.
    """
    stepper = stepper_for(method, system)

    def one(p, x, h):
        system_one, law_one = eqx.combine(p, constants)
        return stepper(_phase_fields(system_one, law_one)[phase], x, h)

    return jax.vmap(one, in_axes=(0, 1, 0), out_axes=1)


def _rows_size(x_rows, inverse_weights_rows, norm: str):
    """``state_size`` of every column of (n, B) rows, and max_i |x_i| (the divergence test)."""
    largest = jnp.max(jnp.abs(x_rows), axis=0)
    if norm == "max":
        return largest, largest
    return jnp.sum(abspow(x_rows, inverse_weights_rows), axis=0), largest


def _batched_drive(step_functions, x0_rows, plan: StepPlan, blowup, size, observer_init, observe):
    """The fixed-step scan of a whole batch, states as rows (n, B).

    A trajectory whose step leaves the finite states or the blow-up bound is frozen at its
    last good state; the size the settling ladder sees is then the frozen state's, i.e.
    the previous one, which is carried instead of being recomputed. Like :func:`_drive`,
    each phase is its own scan, so no step straddles a switching time.
    """
    size0, _ = size(x0_rows)

    def advance(state, phase):
        step = step_functions[phase]

        def body(state, _):
            x, k, obs, diverged, previous_size = state
            x_new = step(x)
            new_size, largest = size(x_new)
            diverged = diverged | ~jnp.isfinite(largest) | (largest > blowup)
            x_new = jnp.where(diverged[None, :], x, x_new)  # freeze at the last finite state
            new_size = jnp.where(diverged, previous_size, new_size)
            k = k + 1
            obs = observe(obs, k, previous_size, new_size)
            return (x_new, k, obs, diverged, new_size), None

        state, _ = jax.lax.scan(body, state, None, length=plan.steps_per_phase)
        return state

    state = (x0_rows, jnp.int32(0), observer_init, jnp.zeros(size0.shape, bool), size0)
    if len(step_functions) == 1:
        return advance(state, 0)
    n_full, extra = divmod(plan.n_half_periods, 2)

    def one_period(state, _):
        return advance(advance(state, 0), 1), None

    if n_full:
        state, _ = jax.lax.scan(one_period, state, None, length=n_full)
    if extra:
        state = advance(state, 0)
    return state


def _finish_one(ladder, diverged, x_final, final_size, levels, step, horizon):
    """The metrics of one trajectory from its settling ladder (vmapped over the batch)."""
    carry = settling.settling_carry(ladder, final_size, levels, step, diverged)
    return metrics_from_carry(carry, x_final, final_size, levels, step, horizon)


def metrics_from_carry(carry, x_final, final_size, levels, step, horizon, solver_ok=True):
    """Settling estimate, status and the metrics of one trajectory (shared with the reference).

    ``solver_ok = False`` (a reference solve that failed) makes the trajectory NOT_SETTLED.
    """
    time_at_tol, settling_time, error = settling.settling_estimate(carry, levels, step, horizon=horizon)
    status = settling.classify(carry, time_at_tol)
    status = jnp.where(solver_ok, status, jnp.int8(Status.NOT_SETTLED)).astype(jnp.int8)
    converged = status == Status.SETTLED
    return _Metrics(
        settling_time=jnp.where(converged, settling_time, jnp.inf),
        settling_time_error=jnp.where(converged, error, jnp.inf),
        settling_time_at_tol=jnp.where(converged, time_at_tol, jnp.inf),
        status=status,
        final_state=x_final,
        final_norm=final_size,
        max_norm=carry.max_norm,
        floor=carry.window_second,
    )


def _per_trajectory(fn, params, constants, batch):
    """``fn`` of each trajectory's parameters, shape (B, ...); computed once when nothing is batched."""
    if not jax.tree.leaves(params):
        value = fn(eqx.combine(params, constants))
        return jnp.broadcast_to(value, (batch,) + jnp.shape(value))
    return jax.vmap(lambda p: fn(eqx.combine(p, constants)))(params)


@eqx.filter_jit
def _simulate_chunk(params, constants, x0, horizon, tol, blowup, plan: StepPlan, method: str, norm: str):
    """Simulate every (parameter point, initial state) pair of a chunk: ``params`` leaves (B,), ``x0`` (B, n).

    ``params`` holds the batched parameter leaves (``None`` elsewhere) and ``constants`` the
    unbatched ones as Python numbers (``None`` elsewhere), static to ``filter_jit``; the two
    are recombined inside the vmapped per-trajectory functions, so that ``vmap`` only sees
    arrays and the laws' exponents built from constants are known at trace time.

    Per step, the single-trajectory stepper is vmapped over rows (n, B) and the settling
    ladder is updated on (LEVELS, B) arrays; the metrics are then computed per trajectory
    (vmapped). The results are those of the single-trajectory simulation, step for step.
    """
    system, law = eqx.combine(params, constants)  # structure only: leaves (B,) or constants
    dtype = x0.dtype
    batch = x0.shape[0]
    steps = _per_trajectory(lambda p: jnp.asarray(_step_size(p, plan, horizon), dtype), params, constants, batch)
    inverse_weights = 1.0 / _per_trajectory(lambda p: _settling_weights(p[1], dtype), params, constants, batch)  # (B, n)
    levels = settling.levels_for(tol)
    ladder = levels[:, None]
    x0_rows = x0.T
    total, window = plan.total_steps, plan.window
    first_start, second_start = total - window, total - window // 2

    def size(x_rows):
        return _rows_size(x_rows, inverse_weights.T, norm)

    def observe(carry, k, previous_size, new_size):
        return settling.update_ladder(
            carry, k, previous_size, new_size, ladder, (k > first_start) & (k <= second_start), k > second_start
        )

    phases = len(law.phase_feedbacks())
    step_functions = tuple(
        (lambda x, f=_batched_step(method, system, phase, constants): f(params, x, steps)) for phase in range(phases)
    )
    size0 = size(x0_rows)[0]
    carry0 = settling.init_ladder(size0, ladder)
    x_final_rows, _, carry, diverged, final_size = _batched_drive(
        step_functions, x0_rows, plan, blowup, size, carry0, observe
    )
    diverged = diverged | ~jnp.isfinite(size0)
    by_trajectory = jax.tree.map(lambda a: a.T if a.ndim == 2 else a, carry)
    return jax.vmap(_finish_one, in_axes=(0, 0, 0, 0, None, 0, 0))(
        by_trajectory, diverged, x_final_rows.T, final_size, levels, steps, steps * plan.total_steps
    )


# --------------------------------------------------------------------------------------
# batching over parameters and chunking
# --------------------------------------------------------------------------------------


def _batch_shape(params) -> tuple:
    shapes = [jnp.shape(leaf) for leaf in jax.tree.leaves(params)]
    try:
        return tuple(np.broadcast_shapes(*shapes)) if shapes else ()
    except ValueError as error:
        raise ValueError(
            f"law/system parameters have incompatible batch shapes {shapes}: they must broadcast together"
        ) from error


def _split_params(params, batch_shape, dtype):
    """Split the parameters into batched leaves, flattened to (P,), and constants.

    Unbatched (shape ()) leaves become Python numbers (rounded to ``dtype``), so that jit
    treats them as static: the laws' exponents are then known at trace time and the signed
    powers specialise (sqrt, multiplies, see ``signed_power``). Returns
    ``(batched, constants, P)``, two pytrees with ``None`` where the other holds the leaf.
    """
    batched, constants = eqx.partition(params, lambda leaf: eqx.is_array(leaf) and jnp.ndim(leaf) > 0)

    def constant(leaf):
        array = jnp.asarray(leaf)
        if jnp.issubdtype(array.dtype, jnp.floating):
            array = array.astype(dtype)
        return array.item()

    batched_flat, size = _flatten_params(batched, batch_shape, dtype)
    return batched_flat, jax.tree.map(constant, constants), size


def _flatten_params(params, batch_shape, dtype):
    """Broadcast every numeric leaf to the batch shape and flatten it to (P,)."""
    size = int(np.prod(batch_shape, dtype=int))

    def flat(leaf):
        array = jnp.asarray(leaf)
        if jnp.issubdtype(array.dtype, jnp.floating):
            array = array.astype(dtype)
        return jnp.broadcast_to(array, batch_shape).reshape(size)

    return jax.tree.map(flat, params), size


def _device_sharding():
    devices = jax.local_devices()
    if len(devices) < 2:
        return None, 1
    mesh = jax.sharding.Mesh(np.array(devices), ("batch",))
    return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch")), len(devices)


def _run_pairs(chunk_fn, params_flat, x0, pair_param, pair_state, chunk_size, progress):
    """Evaluate ``chunk_fn`` on every (parameter, state) pair, ``chunk_size`` pairs at a time.

    The last chunk is padded so that every call has the same shape (one compilation), and
    chunks are sharded over the local devices when there are several.
    """
    sharding, n_devices = _device_sharding()
    chunk_size = max(n_devices, (chunk_size // n_devices) * n_devices)
    total = pair_param.size
    chunk_size = min(chunk_size, _round_up(total, n_devices))
    outputs = []
    for start in range(0, total, chunk_size):
        stop = min(start + chunk_size, total)
        index = np.arange(start, start + chunk_size) % total  # pad with wrapped pairs
        p_idx, s_idx = pair_param[index], pair_state[index]
        chunk_params = jax.tree.map(lambda leaf: leaf[p_idx], params_flat)
        chunk_states = x0[s_idx]
        if sharding is not None:
            chunk_params, chunk_states = jax.device_put((chunk_params, chunk_states), sharding)
        result = chunk_fn(chunk_params, chunk_states)
        outputs.append(jax.tree.map(lambda a: np.asarray(a)[: stop - start], result))
        if progress is not None:
            progress(stop, total)
    return jax.tree.map(lambda *parts: np.concatenate(parts, 0), *outputs)


def _round_up(value, multiple):
    return -(-value // multiple) * multiple


# --------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class SimulationResult:
    """Per-trajectory settling metrics and the numerical settings they rest on.

    Arrays have shape ``batch_shape + (N,)`` (``final_state``: ``batch_shape + (N, n)``),
    where ``batch_shape`` is the broadcast shape of the law's (and system's) parameters.
    """

    settling_time: np.ndarray
    settling_time_error: np.ndarray
    settling_time_at_tol: np.ndarray
    converged: np.ndarray
    status: np.ndarray
    final_state: np.ndarray
    final_norm: np.ndarray
    max_norm: np.ndarray
    floor: np.ndarray
    certified: np.ndarray | None
    settling_time_refined: np.ndarray | None
    status_refined: np.ndarray | None
    floor_refined: np.ndarray | None
    tol: float
    norm: str
    norm_weights: np.ndarray
    dt: np.ndarray
    method: str
    t1: np.ndarray
    dtype: str
    steps: int
    steps_per_half_period: int | None
    batch_shape: tuple

    def attrs(self) -> dict:
        """The numerical settings, as flat attributes for a labelled results file."""
        attrs = {
            "tol": self.tol,
            "norm": NORM_DESCRIPTIONS[self.norm],
            "method": self.method,
            "dtype": self.dtype,
            "steps": self.steps,
            "settling_levels": f"tol*10**j, j=-{settling.BELOW_TOL}..{settling.LEVELS_ABOVE - 1}",
            "settling_extrapolation": (
                "Aitken delta-squared over the exit times of the lowest three ladder levels "
                f"above {settling.FLOOR_MARGIN:g} x floor, power-law interpolation within the step"
            ),
        }
        if self.steps_per_half_period is not None:
            attrs["steps_per_half_period"] = self.steps_per_half_period
        dt = np.unique(self.dt)
        if dt.size == 1:
            attrs["dt"] = float(dt[0])
        weights = np.unique(self.norm_weights.reshape(-1, self.norm_weights.shape[-1]), axis=0)
        if self.norm == "homogeneous" and weights.shape[0] == 1:
            attrs["norm_weights"] = weights[0].tolist()
        return attrs

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def status_counts(self) -> dict:
        return {s.name.lower(): int(np.sum(self.status == s)) for s in Status}


def _check_inputs(system, law, x0, dtype):
    if not isinstance(system, ControlSystem):
        raise ValueError(f"system must be a stabjax.systems.ControlSystem, got {type(system).__name__}")
    if not isinstance(law, FeedbackLaw):
        raise ValueError(f"law must be a stabjax.laws.FeedbackLaw, got {type(law).__name__}")
    if law.n_states != system.n_states or law.n_controls != system.n_controls:
        raise ValueError(
            f"law {law.name} (n={law.n_states}, m={law.n_controls}) does not fit system {system.name} "
            f"(n={system.n_states}, m={system.n_controls})"
        )
    if dtype not in DEFAULT_TOL:
        raise ValueError(f"dtype must be 'float64' or 'float32', got {dtype!r}")
    if dtype == "float64" and not x64_enabled():
        raise ValueError(
            "dtype='float64' needs jax_enable_x64 (unset STABJAX_ENABLE_X64=0, or call "
            "jax.config.update('jax_enable_x64', True)), or pass dtype='float32'"
        )
    x0 = np.asarray(x0, dtype=float)
    if x0.ndim == 1:
        x0 = x0[None, :]
    if x0.ndim != 2 or x0.shape[1] != system.n_states:
        raise ValueError(f"x0 must have shape (N, {system.n_states}) for {system.name}, got {x0.shape}")
    if x0.shape[0] == 0:
        raise ValueError("x0 holds no initial state")
    if not np.all(np.isfinite(x0)):
        raise ValueError("x0 must be finite")
    return x0


def residual_estimate(law: FeedbackLaw, dt, norm: str = "homogeneous") -> float:
    """A priori size, in the settling norm, of the residual an explicit scheme leaves near the origin.

    Coordinate i is left at about c_i h^{r_i/(-κ)} (READING.md), taken over the phases of
    negative degree with c_i = 1; the constant, often large for stiff gains, is not known in
    advance: compare with the measured ``floor``. In ρ̄ the coordinates' residuals add up as
    Σ_i (h^{r_i/(-κ)})^{1/s_i}, with s the settling weights; in the max-norm, max_i.
    """
    h = float(np.max(dt))
    n = len(law.settling_weights())
    per_coordinate = np.zeros(n)
    for phase in law.homogeneity():
        degree = np.asarray(phase.degree, dtype=float)
        if np.all(degree < 0):
            for i, weight in enumerate(phase.weights):
                exponent = np.min(np.asarray(weight, dtype=float) / -degree)
                per_coordinate[i] = max(per_coordinate[i], h**exponent)
    if norm == "max":
        return float(per_coordinate.max())
    settle = [np.min(np.asarray(w, dtype=float)) for w in law.settling_weights()]
    return float(sum(c ** (1.0 / w) for c, w in zip(per_coordinate, settle)))


def simulate(
    system: ControlSystem,
    law: FeedbackLaw,
    x0,
    *,
    t1=None,
    periods=None,
    dt=None,
    steps_per_half_period=None,
    steps=None,
    method: str = "rk4",
    tol: float | None = None,
    norm: str = "homogeneous",
    dtype: str = "float64",
    certify=False,
    certify_rtol: float = 0.01,
    chunk_size: int = 16384,
    blowup: float = 1e6,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
    reference_options: dict | None = None,
) -> SimulationResult:
    """Simulate ``law`` on ``system`` from every initial state in ``x0`` (shape ``(N, n)``).

    Args:
        system, law: the control system and feedback law; the law's (and system's)
            parameters may carry batch axes, which are broadcast together (shape B).
        x0: initial states, shape ``(N, n)``.
        t1, periods: horizon; for periodic laws in periods of T (or t1, a multiple of T/2).
        dt, steps_per_half_period, steps: the step; for periodic laws steps are counted per
            half period so that no step straddles kT or kT + T/2.
        method: ``"euler"``, ``"heun"``, ``"rk4"``, ``"semi_implicit_euler"`` or
            ``"reference"`` (diffrax Tsit5 with a PID controller, see ``stabjax.reference``).
        tol: settling tolerance in the settling norm (default, float64: 1e-8 in ρ̄, 1e-6 in
            |x|_inf; float32: 1e-3; raised to 10x the a priori residual estimate when that is
            larger).
        norm: ``"homogeneous"`` (default): ρ̄(x) = Σ|x_i|^{1/r_i} (``defrhobar``) with
            ``law.settling_weights()``; ``"max"``: |x|_inf.
        certify: re-run at dt/2 — ``True`` for every trajectory, an int for a random sample of
            that many, ``False`` for none — and report whether status and settling time agree
            (relative ``certify_rtol``, or within half a coarse step) and both runs' settling
            time error estimates are within ``CERTIFY_ERROR_RTOL`` (10 %) of the time.
        chunk_size: trajectories per compiled call; memory is bounded by it, independent of
            the number of steps.
        blowup: |x|_inf beyond this counts as divergence.

    Unbatched (scalar) parameters are compiled in as constants (exponents such as 1/2 or 3
    then cost a sqrt or two multiplies instead of exp and log): a new scalar value means a
    new compilation (about 2 s). To sweep values, give them as a batch axis (one compiled
    call for the whole sweep, and no recompilation when only the values change).

    Returns:
        A :class:`SimulationResult`.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if norm not in NORMS:
        raise ValueError(f"norm must be one of {NORMS}, got {norm!r}")
    x0 = _check_inputs(system, law, x0, dtype)
    if not (isinstance(chunk_size, int) and chunk_size >= 1):
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    plan, dt_values, horizon = plan_steps(
        law, t1=t1, periods=periods, dt=dt, steps_per_half_period=steps_per_half_period, steps=steps
    )
    residual = residual_estimate(law, dt_values, norm)
    if tol is None:
        tol = max(DEFAULT_TOLS[dtype][norm], 10.0 * residual)
    tol = float(tol)
    if not (tol > 0 and math.isfinite(tol)):
        raise ValueError(f"tol must be a finite positive number, got {tol}")
    if method != "reference" and tol < residual:
        warnings.warn(
            f"tol = {tol:.3g} is below the a priori residual (h^(r_i/-κ) per coordinate) = {residual:.3g} that {method} leaves "
            "near the origin at this step: trajectories may never settle numerically",
            stacklevel=2,
        )

    params = (system, law)
    batch_shape = _batch_shape(params)
    float_dtype = jnp.float64 if dtype == "float64" else jnp.float32
    if method == "reference":
        params_flat, n_points = _flatten_params(params, batch_shape, float_dtype)
    else:
        params_flat, constants, n_points = _split_params(params, batch_shape, float_dtype)
    n_states = x0.shape[0]
    pair_param = np.repeat(np.arange(n_points), n_states)
    pair_state = np.tile(np.arange(n_states), n_points)
    x0_device = jnp.asarray(x0, dtype=float_dtype)
    scalars = dict(
        horizon=jnp.asarray(horizon, float_dtype) if np.ndim(horizon) == 0 else jnp.asarray(0.0, float_dtype),
        tol=jnp.asarray(tol, float_dtype),
        blowup=jnp.asarray(blowup, float_dtype),
    )

    def run(plan_, pairs=(pair_param, pair_state), report=progress):
        if method == "reference":
            from .reference import reference_chunk

            def chunk_fn(p, x):
                return reference_chunk(p, x, plan=plan_, norm=norm, **scalars, **(reference_options or {}))
        else:
            def chunk_fn(p, x):
                return _simulate_chunk(p, constants, x, plan=plan_, method=method, norm=norm, **scalars)
        return _run_pairs(chunk_fn, params_flat, x0_device, pairs[0], pairs[1], chunk_size, report)

    if method == "reference":
        chunk_size = min(chunk_size, 256)  # the reference saves the whole grid per trajectory
    metrics = run(plan)
    shape = batch_shape + (n_states,)

    def shaped(a):
        return np.asarray(a).reshape(shape + np.shape(a)[1:])

    certified = refined_time = refined_status = refined_floor = None
    if certify:
        certified, refined_time, refined_status, refined_floor = _certify(
            run, plan, metrics, certify, certify_rtol, seed, pair_param, pair_state, dt_values, n_states
        )
        certified, refined_time, refined_status, refined_floor = map(
            shaped, (certified, refined_time, refined_status, refined_floor)
        )

    status = shaped(metrics.status)
    counts = np.bincount(status.ravel(), minlength=len(Status))
    if method != "reference" and counts[Status.CHATTERING]:
        warnings.warn(
            f"{counts[Status.CHATTERING]} trajectories stalled on a floor above tol = {tol:.3g} "
            f"(largest floor {np.max(shaped(metrics.floor)[status == Status.CHATTERING]):.3g}): raise tol above "
            "it, refine the step, use method='semi_implicit_euler', or certify to tell a numerical floor from a real one",
            stacklevel=2,
        )
    return SimulationResult(
        settling_time=shaped(metrics.settling_time),
        settling_time_error=shaped(metrics.settling_time_error),
        settling_time_at_tol=shaped(metrics.settling_time_at_tol),
        converged=status == Status.SETTLED,
        status=status,
        final_state=shaped(metrics.final_state),
        final_norm=shaped(metrics.final_norm),
        max_norm=shaped(metrics.max_norm),
        floor=shaped(metrics.floor),
        certified=certified,
        settling_time_refined=refined_time,
        status_refined=refined_status,
        floor_refined=refined_floor,
        tol=tol,
        norm=norm,
        norm_weights=np.stack(
            [np.broadcast_to(np.asarray(w, dtype=float), batch_shape) for w in law.settling_weights()], -1
        ),
        dt=np.asarray(dt_values, dtype=float).reshape(np.shape(dt_values)),
        method=method,
        t1=np.asarray(horizon, dtype=float),
        dtype=dtype,
        steps=plan.total_steps,
        steps_per_half_period=plan.steps_per_phase if plan.periodic else None,
        batch_shape=batch_shape,
    )


def _certify(run, plan, metrics, certify, rtol, seed, pair_param, pair_state, dt_values, n_states):
    """Re-run (all or a sample of) the pairs at dt/2 and compare classification and settling time."""
    total = pair_param.size
    if certify is True:
        chosen = np.arange(total)
    else:
        if not (isinstance(certify, (int, np.integer)) and certify >= 1):
            raise ValueError(f"certify must be True, False or a positive sample size, got {certify!r}")
        rng = np.random.default_rng(seed)
        chosen = np.sort(rng.choice(total, size=min(int(certify), total), replace=False))
    refined = run(plan.refined(), pairs=(pair_param[chosen], pair_state[chosen]), report=None)
    coarse_time = np.asarray(metrics.settling_time)[chosen]
    coarse_status = np.asarray(metrics.status)[chosen]
    step = np.broadcast_to(np.asarray(dt_values, dtype=float), (total // n_states,)) if np.ndim(dt_values) else None
    h = step[pair_param[chosen]] if step is not None else float(dt_values)
    same_status = coarse_status == refined.status
    both_settled = np.isfinite(coarse_time) & np.isfinite(refined.settling_time)
    time_gap = np.abs(coarse_time - refined.settling_time)
    allowed = np.maximum(rtol * np.abs(refined.settling_time), 0.5 * h)
    # agreement is not enough: where the ladder could not extrapolate (error estimate as large
    # as the tail) both runs report nearly the same exit time, and the shared bias goes unseen
    # (di_g2 at h = 0.25: 3.06 s at h and h/2, 4.10 s in truth, error estimate 0.81 s)
    coarse_error = np.asarray(metrics.settling_time_error)[chosen]
    error_allowed = np.maximum(CERTIFY_ERROR_RTOL * np.abs(refined.settling_time), 0.5 * h)
    resolved = (coarse_error <= error_allowed) & (refined.settling_time_error <= error_allowed)
    time_ok = np.where(both_settled, (time_gap <= allowed) & resolved, True)
    certified = np.full(total, -1, dtype=np.int8)
    certified[chosen] = (same_status & time_ok).astype(np.int8)
    refined_time = np.full(total, np.nan)
    refined_time[chosen] = refined.settling_time
    refined_status = np.full(total, -1, dtype=np.int8)
    refined_status[chosen] = refined.status
    refined_floor = np.full(total, np.nan)
    refined_floor[chosen] = refined.floor
    return certified, refined_time, refined_status, refined_floor


class Trajectory(NamedTuple):
    """Saved states and controls: ``t`` (K,), ``x`` (N, K, n), ``u`` (N, K, m), ``phase`` (K,)."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    phase: np.ndarray
    dt: float
    method: str


@eqx.filter_jit
def _trajectory_chunk(params, x0, horizon, blowup, plan: StepPlan, method: str):
    def one(p, x0_one):
        system, law = p
        step = _step_size(p, plan, horizon)
        feedbacks = law.phase_feedbacks()

        def observe(obs, k, x, phase):
            u = feedbacks[phase](x)  # phase is static: only the active feedback is traced
            return obs, (x, u, jnp.int8(phase))

        _, (xs, us, phases) = _drive(
            _phase_fields(system, law), stepper_for(method, system), x0_one, step, plan, blowup, None, observe
        )
        u0 = feedbacks[0](x0_one)
        return (
            jnp.concatenate([x0_one[None], xs]),
            jnp.concatenate([u0[None], us]),
            jnp.concatenate([jnp.zeros((1,), jnp.int8), phases]),
            step,
        )

    return jax.vmap(one, in_axes=(None, 0))(params, x0)


def trajectory(
    system: ControlSystem,
    law: FeedbackLaw,
    x0,
    *,
    t1=None,
    periods=None,
    dt=None,
    steps_per_half_period=None,
    steps=None,
    save_every: int = 1,
    method: str = "rk4",
    blowup: float = 1e6,
) -> Trajectory:
    """States and controls of a few trajectories (for plots), every ``save_every`` steps.

    The law's parameters must be scalars here. ``u`` at a saved time is the control of the
    phase whose step produced that state (phase 1 at t = 0).
    """
    if method not in METHODS or method == "reference":
        raise ValueError(f"trajectory method must be one of {METHODS[:-1]}, got {method!r}")
    if not (isinstance(save_every, int) and save_every >= 1):
        raise ValueError(f"save_every must be a positive integer, got {save_every!r}")
    x0 = _check_inputs(system, law, x0, "float64")
    if _batch_shape((system, law)) != ():
        raise ValueError("trajectory needs scalar law parameters; use simulate for batches")
    plan, dt_value, horizon = plan_steps(
        law, t1=t1, periods=periods, dt=dt, steps_per_half_period=steps_per_half_period, steps=steps
    )
    xs, us, phases, _ = _trajectory_chunk(
        (system, law), jnp.asarray(x0), jnp.asarray(float(np.max(horizon))), jnp.asarray(blowup), plan, method
    )
    h = float(np.asarray(dt_value))
    keep = np.arange(0, plan.total_steps + 1, save_every)
    return Trajectory(
        t=keep * h,
        x=np.asarray(xs)[:, keep],
        u=np.asarray(us)[:, keep],
        phase=np.asarray(phases)[0, keep],
        dt=h,
        method=method,
    )
