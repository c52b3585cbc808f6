"""``simulate``: many initial conditions × many parameter points, settling metrics on the fly.

The closed loop ẋ = f(x, u(t, x)) is integrated with a fixed step aligned to the law's
switching times (``plan``), in chunks of (parameter point, initial state) pairs
(``pairs``) through one compiled batch (``batch``, or ``reference_batch`` for the adaptive
reference), optionally re-run at dt/2 (``certify``). Nothing per step is stored.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from ..config import require_x64
from ..implementation import Implementation, check_implementation
from ..integrators import registry
from ..laws.base import FeedbackLaw
from ..options import DEFAULT_CHUNK_SIZE, DEFAULT_DTYPE, DEFAULT_METHOD, Certification, Horizon, Settling, Step, resolve
from ..settling import DTYPES, Status, default_tolerance, ratio_threshold, residual_estimate
from ..systems import ControlSystem
from ..user_warning import warn
from .batch import simulate_batch
from .continuation import continue_descending
from .discriminate import discriminate, held_in_certification, undecided_rows
from .escalation import arrival_interval, certify_pairs
from .implemented import loop_config, loop_inputs
from .metrics import LOOP_FIELDS
from .pairs import OWN_SHAPE_WASTE, flatten_params, rerun_chunk, run_pairs, split_params, traced_parts
from .pairs import batch_shape as parameter_batch_shape
from .plan import plan_steps
from .reference_batch import reference_batch
from .result import SimulationResult

#: certification's per-pair outputs (``escalation.Certified``), in the order ``simulate`` unpacks them
CERTIFICATION_FIELDS = ("certified", "level", "cause", "refined_time", "refined_status", "refined_floor", "alternative")


def check_state_index(state_index, n_states: int) -> np.ndarray:
    """The state indices (N,) as int64: ``arange(N)`` by default, else whole numbers >= 0 (``ValueError``)."""
    if state_index is None:
        return np.arange(n_states)
    index = np.asarray(state_index)
    if index.shape != (n_states,) or index.dtype.kind not in "iu" or (index.size and index.min() < 0):
        raise ValueError(f"state_index must be {n_states} whole numbers >= 0 (one per row of x0), got {index!r}"[:300])
    return index.astype(np.int64)


def refuse_tracers(*inputs) -> None:
    """``simulate`` under ``jax.jit``/``vmap``/``grad``: a clear ``TypeError`` instead of a tracer error."""
    if any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree.leaves(inputs)):
        raise TypeError(
            "stabjax.simulate is not traceable: it runs its own compiled chunks and returns numpy arrays, "
            "so call it outside jax.jit/vmap/grad (batch states in x0 and parameters as batch axes instead); "
            "to jit a closed loop yourself, jit law(t, x) and system.f(x, u)"
        )


def check_inputs(system, law, x0, dtype):
    """Validate the system, the law, the dtype and ``x0``; returns ``x0`` as a float array (N, n)."""
    if not isinstance(system, ControlSystem):
        raise ValueError(f"system must be a stabjax.systems.ControlSystem, got {type(system).__name__}")
    if not isinstance(law, FeedbackLaw):
        raise ValueError(f"law must be a stabjax.laws.FeedbackLaw, got {type(law).__name__}")
    if law.n_states != system.n_states or law.n_controls != system.n_controls:
        raise ValueError(
            f"law {law.name} (n={law.n_states}, m={law.n_controls}) does not fit system {system.name} "
            f"(n={system.n_states}, m={system.n_controls})"
        )
    if dtype not in DTYPES:
        raise ValueError(f"dtype must be 'float64' or 'float32', got {dtype!r}")
    if dtype == "float64":
        require_x64("dtype='float64' (the default)", "pass dtype='float32'")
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


def warn_unmet_hypotheses(law) -> None:
    """Warn (once per message) naming the hypotheses of the law's theorem that fail; the run goes on."""
    try:
        with np.errstate(invalid="ignore", divide="ignore"):  # bounds of out-of-range parameters may be NaN
            report = law.theory()
    except (NotImplementedError, ValueError, TypeError):
        return
    failing = [c for c in report.conditions if c.holds is not None and not np.all(np.asarray(c.holds))]
    if failing:
        names = ", ".join(f"{c.name} ({c.label})" for c in failing)
        warn(
            f"{law.name}: outside the hypotheses of {report.theorem}: {names}; the run goes on, "
            "the theorem's claims need not hold here (law.theory() has both sides)"
        )


def warn_chattering(count, floors, tol, method_name, certified) -> None:
    """The CHATTERING trajectories' warning, with the remedies that apply to this run."""
    # above tol a floor is not an arrival; inside it, the discriminating run at dt/2 tells the step's
    # floor (settled) from a residual the law holds (in_tol), so raising tol cannot pass off the latter
    remedies = [f"raise tol above {np.max(floors):.3g} (a floor that does not shrink at dt/2 is then in_tol)"]
    remedies.append("refine the step")
    if method_name != "semi_implicit_euler":
        remedies.append("use method='semi_implicit_euler'")
    if not certified:
        remedies.append("certify to tell a numerical floor from a real one")
    warn(
        f"{count} trajectories stalled on a floor above tol = {tol:.3g} (within 1000 tol, largest "
        f"{np.max(floors):.3g}): " + ", ".join(remedies[:-1]) + f" or {remedies[-1]}"
    )


def simulate(
    system: ControlSystem,
    law: FeedbackLaw,
    x0,
    *,
    horizon: Horizon | None = None,
    step: Step | None = None,
    method=DEFAULT_METHOD,
    settling: Settling | None = None,
    certification: Certification | None = None,
    dtype: str = DEFAULT_DTYPE,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    progress: Callable[[int, int], None] | None = None,
    t1=None,
    periods=None,
    t0=None,
    dt=None,
    steps_per_half_period=None,
    steps=None,
    tol=None,
    norm=None,
    blowup=None,
    certify=None,
    certify_rtol=None,
    seed=None,
    implementation: Implementation | None = None,
    state_index=None,
) -> SimulationResult:
    """Simulate ``law`` on ``system`` from every initial state in ``x0`` (shape ``(N, n)``).

    Args:
        system: the control system; its parameters may carry batch axes.
        law: the feedback law; its (and the system's) parameters may carry batch axes, which are
            broadcast together (shape B).
        x0: initial states, shape ``(N, n)``.
        horizon: a :class:`stabjax.Horizon`: ``t1`` or ``periods`` (of T) from the start time
            ``t0`` (default 0, on the step grid; ``periods`` count from it, ``t1`` stays the end
            time, settling times are durations from t0; only t0 mod T matters for a T-periodic law,
            an autonomous law does not depend on it).
        step: a :class:`stabjax.Step`: ``dt``, ``steps_per_half_period`` or ``steps``; periodic
            laws count steps per half period so that no step straddles kT or kT + T/2.
        method: ``"auto"`` (default: the law chooses, the semi-implicit scheme for sign-like or
            non-Lipschitz controls, RK4 otherwise; ``result.method`` says which and
            ``attrs()["method_choice"]`` that it was chosen), a name in
            ``stabjax.integrators.METHOD_NAMES`` (``"euler"``, ``"heun"``, ``"rk4"``,
            ``"semi_implicit_euler"``, ``"reference"``) or a stepper object
            (``stabjax.integrators.RK4()``, ``Reference(rtol=1e-12)``, …).
        settling: a :class:`stabjax.Settling` (default ``Settling()``): the tolerance ``tol``
            (None: ``stabjax.settling.default_tolerance``, float64: 1e-8 in ρ̄, 1e-6 in |x|_inf; float32: 1e-3;
            raised to 10x the a priori residual estimate when that is larger and the scheme leaves an
            explicit 2-cycle floor, ``stepper.leaves_explicit_floor(system)``), the ``norm``
            (``"homogeneous"``: ρ̄(x) = Σ|x_i|^{1/r_i} (``defrhobar``) with
            ``law.settling_weights()``; ``"max"``: |x|_inf) and ``blowup`` (|x|_inf beyond it
            counts as divergence).
        certification: a :class:`stabjax.Certification`, or None (default) for none: re-run at
            dt/2 (every trajectory, or a seeded sample of initial states, the same at every
            parameter point and drawn by state index: ``certify.certified_states``) and report
            whether status and settling time agree (relative ``rtol``, or within half a coarse
            step) and both runs' settling time error estimates are within ``CERTIFY_ERROR_RTOL`` (10 %) of the time.
        dtype: ``"float64"`` or ``"float32"``.
        chunk_size: trajectories per compiled call; memory is bounded by it, independent of
            the number of steps.
        progress: optional ``callable(done, total)`` called after each chunk.
        t1, periods, t0, dt, steps_per_half_period, steps, tol, norm, blowup, certify,
            certify_rtol, seed: the plain keywords, a thin layer kept for one release:
            ``t1``/``periods``/``t0`` make the ``horizon``, ``dt``/``steps_per_half_period``/
            ``steps`` the ``step``, ``tol``/``norm``/``blowup`` the ``settling``, and
            ``certify`` (True: all, an int: a sample of that many, False: none) with
            ``certify_rtol`` and ``seed`` the ``certification``. An object and its own keywords
            together raise ``ValueError``.
        implementation: a :class:`stabjax.Implementation` (sampling, noise, disturbance, saturation,
            delay; ``docs/numerics.md``, "The implemented loop"), or None: the law in continuous time.
            With a sample period, ``method="auto"`` takes RK4 (the plant under a held input is smooth);
            sampling, noise or a disturbance make arrivals impossible: SETTLED becomes IN_TOL.
        state_index: each initial state's index (N,) (default ``arange(N)``): the noise and piecewise
            disturbance streams depend on it and the seed only, so a state keeps its noise in any chunk.

    Unbatched (scalar) parameters are compiled in as constants (exponents such as 1/2 or 3
    then cost a sqrt or two multiplies instead of exp and log): a new scalar value means a
    new compilation (about 2 s). To sweep values, give them as a batch axis (one compiled
    call for the whole sweep, and no recompilation when only the values change).

    Returns:
        A :class:`SimulationResult`.
    """
    horizon = resolve(Horizon, horizon, t1=t1, periods=periods, t0=t0)
    step = resolve(Step, step, dt=dt, steps_per_half_period=steps_per_half_period, steps=steps)
    settling = resolve(Settling, settling, tol=tol, norm=norm, blowup=blowup)
    certification = resolve(Certification, certification, certify=certify, certify_rtol=certify_rtol, seed=seed)
    refuse_tracers(system, law, x0)
    implementation = check_implementation(implementation)
    auto = isinstance(method, str) and method == registry.AUTO
    sampled = implementation is not None and implementation.sample_period is not None
    if auto and sampled:
        stepper, method_choice = (
            registry.method_class(registry.SAMPLED_AUTO_METHOD)().for_system(system),
            registry.SAMPLED_CHOICE,
        )
    else:
        stepper = registry.resolve_method(method, law).for_system(system)
        method_choice = registry.auto_choice(law) if auto else ""
    method_name = stepper.method_name
    if implementation is not None and not stepper.fixed_step:
        raise ValueError(
            "implementation: the reference solver runs the law in continuous time only; use a fixed-step method"
        )
    norm = settling.norm
    x0 = check_inputs(system, law, x0, dtype)
    if not (isinstance(chunk_size, int) and chunk_size >= 1):
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    state_index = check_state_index(state_index, x0.shape[0])
    warn_unmet_hypotheses(law)
    plan, dt_values, duration = plan_steps(law, horizon, step)
    t0 = horizon.t0
    if plan.start_step and not stepper.fixed_step:
        raise ValueError(
            f"t0 = {t0}: the reference solver starts at t = 0 (mod T) only; "
            "use a fixed-step method for other start times"
        )
    residual = residual_estimate(law, dt_values, norm)
    explicit_floor = stepper.leaves_explicit_floor(system)
    tol = default_tolerance(law, dt_values, dtype, norm, explicit_floor) if settling.tol is None else settling.tol
    if stepper.fixed_step and explicit_floor and tol < residual:
        warn(
            f"tol = {tol:.3g} is below the a priori residual (h^(r_i/-κ) per coordinate) = {residual:.3g} that "
            f"{method_name} leaves near the origin at this step: trajectories may never settle numerically"
        )

    params = (system, law)
    shape = parameter_batch_shape(params)
    float_dtype = jnp.float64 if dtype == "float64" else jnp.float32
    loop = inputs = None
    if implementation is not None:
        loop = loop_config(implementation, dt_values)
        inputs = loop_inputs(implementation, system.n_states, system.n_controls, float_dtype)
    small, shared = traced_parts(int(np.prod(shape, dtype=int)) * x0.shape[0], plan.total_steps)
    # a traced plan pays only where re-runs share it: a perturbed loop cannot arrive (no verdict's run)
    rerunnable = certification is not None or loop is None or not loop.perturbs
    small, shared = small and stepper.fixed_step, shared and stepper.fixed_step and rerunnable
    if stepper.fixed_step:
        params_flat, constants, n_points = split_params(params, shape, float_dtype, trace_all=small)
    else:
        params_flat, n_points = flatten_params(params, shape, float_dtype)
        chunk_size = min(chunk_size, type(stepper).max_chunk)
    n_states = x0.shape[0]
    pair_param = np.repeat(np.arange(n_points), n_states)
    pair_state = np.tile(np.arange(n_states), n_points)
    x0_device = jnp.asarray(x0, dtype=float_dtype)
    scalars = dict(
        horizon=jnp.asarray(duration, float_dtype) if np.ndim(duration) == 0 else jnp.asarray(0.0, float_dtype),
        tol=jnp.asarray(tol, float_dtype),
        blowup=jnp.asarray(settling.blowup, float_dtype),
    )

    def run(plan_, pairs=None, report=progress):
        # only a large call's full run compiles its step in (``SHARED_CALL_STEPS``); a small call pads a
        # re-run to its chunk, its executable, while that is cheap (``OWN_SHAPE_WASTE``)
        traced = pairs is not None or small or shared
        chunk = rerun_chunk(chunk_size) if traced else chunk_size
        pairs = (pair_param, pair_state) if pairs is None else pairs
        own = min(pair_param.size, chunk)
        if small and pairs[0].size < own and (own - pairs[0].size) * plan_.total_steps <= OWN_SHAPE_WASTE:
            pairs = tuple(np.resize(p, own) for p in pairs)
        if stepper.fixed_step and loop is not None:
            loop_ = loop.refined(plan_.steps_per_phase // plan.steps_per_phase)

            def chunk_fn(p, x, index):
                return simulate_batch(
                    p,
                    constants,
                    x,
                    plan=plan_,
                    stepper=stepper,
                    norm=norm,
                    loop=loop_,
                    loop_inputs=inputs._replace(state_index=index),
                    traced_steps=traced,
                    **scalars,
                )

            return run_pairs(chunk_fn, params_flat, x0_device, pairs[0], pairs[1], chunk, report, state_index)
        if stepper.fixed_step:

            def chunk_fn(p, x):
                return simulate_batch(
                    p, constants, x, plan=plan_, stepper=stepper, norm=norm, traced_steps=traced, **scalars
                )
        else:

            def chunk_fn(p, x):
                return reference_batch(p, x, plan=plan_, reference=stepper, norm=norm, **scalars)

        return run_pairs(chunk_fn, params_flat, x0_device, pairs[0], pairs[1], chunk, report)

    if horizon.max_periods is not None and not plan.periodic:
        raise ValueError(f"max_periods = {horizon.max_periods:g}: {law.name} is autonomous (no period to run on)")
    metrics = run(plan)
    metrics, groups = continue_descending(run, plan, metrics, horizon.max_periods, tol, pair_param, pair_state)
    result_shape = shape + (n_states,)

    def shaped(a):
        return np.asarray(a).reshape(result_shape + np.shape(a)[1:])

    certified = refined_time = refined_status = refined_floor = certify_level = alternative = cause = None
    if certification is not None:
        period = None if law.period is None else np.broadcast_to(np.asarray(law.period, dtype=float), shape)
        outcome = certify_pairs(
            run,
            groups,
            metrics,
            certification,
            pair_param,
            pair_state,
            np.broadcast_to(dt_values, shape),
            n_states,
            period,
            undecided_rows(metrics, tol) if stepper.fixed_step else None,  # the discriminating run rides along
        )
        metrics = outcome.metrics
        certified, certify_level, cause, refined_time, refined_status, refined_floor, alternative = (
            shaped(getattr(outcome, name)) for name in CERTIFICATION_FIELDS
        )
    settling_time_error = shaped(metrics.settling_time_error)
    if certification is not None:
        # where the step was refined, the error bar covers the step as well as the ladder
        step_error = shaped(outcome.step_error)
        settling_time_error = np.fmax(settling_time_error, np.where(np.isfinite(step_error), step_error, np.nan))

    status = shaped(metrics.status)
    floor_ratio = final_norm_ratio = np.full(result_shape, np.nan)
    if stepper.fixed_step:
        threshold = np.broadcast_to(ratio_threshold(law, norm), shape).reshape(-1)[pair_param]
        half_step = outcome.half_step if certification is not None else None
        verdict = discriminate(run, groups, metrics, tol, threshold, pair_param, pair_state, refined_floor, half_step)
        status, floor_ratio, final_norm_ratio = map(shaped, verdict[:3])
        if certification is not None:
            certified, refined_time, refined_status = held_in_certification(
                status, certified, refined_time, refined_status
            )
    held = status == Status.IN_TOL
    settling_time = np.where(held, np.nan, shaped(metrics.settling_time))
    settling_time_error = np.where(held, np.nan, settling_time_error)
    lower, upper = arrival_interval(
        status,
        settling_time,
        settling_time_error,
        shaped(metrics.settling_time_at_tol),
        *((shaped(outcome.lower), shaped(outcome.upper)) if certification is not None else ()),
    )
    counts = np.bincount(status.ravel(), minlength=len(Status))
    if stepper.fixed_step and counts[Status.CHATTERING]:
        warn_chattering(
            counts[Status.CHATTERING],
            shaped(metrics.floor)[status == Status.CHATTERING],
            tol,
            method_name,
            certification is not None,
        )
    result = SimulationResult(
        settling_time=settling_time,
        settling_time_error=settling_time_error,
        settling_time_at_tol=shaped(metrics.settling_time_at_tol),
        settling_time_lower=lower,
        settling_time_upper=upper,
        floor_ratio=floor_ratio,
        final_norm_ratio=final_norm_ratio,
        converged=np.isin(status, (Status.SETTLED, Status.BOUNDARY)),
        status=status,
        final_state=shaped(metrics.final_state),
        final_norm=shaped(metrics.final_norm),
        max_norm=shaped(metrics.max_norm),
        floor=shaped(metrics.floor),
        reexcited=np.where(held, 0, shaped(metrics.reexcited)).astype(np.int8),
        tail_spans_switch=np.where(held, 0, shaped(metrics.tail_spans_switch)).astype(np.int8),
        dwell_levels=np.where(held, 0, shaped(metrics.dwell_levels)).astype(np.int8),
        **{name: shaped(getattr(metrics, name)) for name in LOOP_FIELDS},
        certified=certified,
        settling_time_refined=refined_time,
        status_refined=refined_status,
        floor_refined=refined_floor,
        certify_level=certify_level,
        settling_time_alternative=alternative,
        certify_cause=cause,
        tol=tol,
        norm=norm,
        norm_weights=np.stack([np.broadcast_to(np.asarray(w, dtype=float), shape) for w in law.settling_weights()], -1),
        dt=np.asarray(dt_values, dtype=float).reshape(np.shape(dt_values)),
        method=method_name,
        t1=np.asarray(duration, dtype=float),
        dtype=dtype,
        steps=plan.total_steps,
        steps_per_half_period=plan.steps_per_phase if plan.periodic else None,
        batch_shape=shape,
        t0=t0,
        method_detail=stepper.detail,
        method_choice=method_choice,
        implementation_attrs={} if implementation is None else implementation.attrs(),
    )
    return result.with_registered_fields(x0)
