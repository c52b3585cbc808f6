"""The settling time of one trajectory from its ladder records, and its status.

The ladder (``_ladder``) reaches below tol: the classification (settled or not) uses
tol, but the extrapolation (``_extrapolation``) uses the lowest consecutive levels that
lie well above the residual floor the integrator leaves (``FLOOR_MARGIN`` times the peak norm
over the final window) and above rounding, and whose exit times are at least ``GAP_STEPS``
steps apart (a level crossed within a few steps of the next one says more about the step than
the tail). Deeper levels leave a shorter tail to extrapolate. For the periodic laws only the
levels exited in the phase interval of the final descent are used (:func:`settling_estimate`).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ._extrapolation import at_least, decay_exponent, extrapolated_settling_time, known_exponent_settling_time
from ._ladder import TOL_INDEX, SettlingCarry, exit_times
from ._status import Status

#: a level takes part in the extrapolation only if it is this many times above the floor
FLOOR_MARGIN = 100.0
#: … and this many machine epsilons (relative to the peak norm) above rounding
ROUNDING_MARGIN = 1e2
#: … and the lowest gap of an Aitken triple, t(ε_j) - t(ε_{j+1}), must span this many steps
#: (deep levels crossed within a few steps carry interpolation and step errors, not the tail)
GAP_STEPS = 10
#: … or this many, for the pair of levels that a law's known tail exponent needs
KNOWN_FLOOR_MARGIN = 10.0
#: … whose exits need be only this many steps apart (no ratio is measured from them: an exit
#: time's interpolation error of about h/2 moves the estimate by about h, inside the 3 h bar)
KNOWN_GAP_STEPS = 2
#: smallest error estimate, in steps h (see :func:`settling_estimate`)
STEP_ERROR = 0.01
#: … for the periodic laws, whose arrival at the origin after a switch is first order in h for
#: every method (measured: 2.0 h for semi-implicit Euler at the stiff unicycle point at h = 2.5e-4
#: and 1.25e-4, at most 0.8 h at the paper's figure point; docs/numerics.md)
PERIODIC_STEP_ERROR = 3.0


def usable_levels(carry: SettlingCarry, levels, floor_margin=FLOOR_MARGIN):
    """Which levels the extrapolation may use: above the floor and rounding, crossed once."""
    eps = jnp.finfo(levels.dtype).eps
    above_floor = levels > floor_margin * carry.window_second
    above_rounding = levels > ROUNDING_MARGIN * eps * carry.max_norm
    return above_floor & above_rounding & carry.ever_above


def tail_interval_levels(carry: SettlingCarry, usable, h, interval):
    """The usable levels whose exits lie in the same phase interval as the deepest usable exit.

    A periodic law's closed loop changes at every switch kT, kT + T/2 (phase 1 steers the
    underactuated part, phase 2 the rest), so exit times on either side of a switch do not
    follow one power law t(ε) = T* - C ε^p: the final descent to the origin is the tail, and
    it lives in one interval. Returns ``(restricted usable levels, index of that interval)``;
    with ``interval = None`` (autonomous laws: one phase) the levels are returned unchanged.
    """
    if interval is None:
        return usable, jnp.zeros((), jnp.int32)
    index = jnp.floor((carry.t_above + 0.5 * h) / interval)
    deepest = jnp.argmax(usable)  # the lowest usable level (levels are in increasing order)
    return usable & (index == index[deepest]), index[deepest].astype(jnp.int32)


def final_descent_levels(carry: SettlingCarry, levels, times, h, interval):
    """:func:`tail_interval_levels` of the usable levels whose exit ``times`` are finite: (levels, index)."""
    return tail_interval_levels(carry, usable_levels(carry, levels) & jnp.isfinite(times), h, interval)


def dwell_levels(carry: SettlingCarry, levels, h, interval, n_phases: int = 2):
    """How many ladder levels a periodic law's trajectory left for good a period or more before the
    phase interval of its final descent: the depth of a plateau it dwelt on across a switch.

    A phase whose sub-arrival comes just after its switch (the unicycle's (x2, x3) after T/2) leaves a
    plateau that the next period's phase clears: the levels above it are exited a period early. Where
    the plateau is the scheme's (a sub-arrival late by O(h)), it sinks at h/2 and this count grows;
    a residual of the true trajectory keeps it (``certify.compare_runs``).

    Args:
        carry: the trajectory's :class:`SettlingCarry`.
        levels: the ladder, shape (LEVELS,).
        h: the step.
        interval: the phase interval T/2 (``None``: an autonomous law, 0 levels).
        n_phases: phases per period.

    Returns:
        The count (int8).
    """
    if interval is None:
        return jnp.zeros((), jnp.int8)
    usable, tail_index = final_descent_levels(carry, levels, exit_times(carry, levels, h), h, interval)
    index = jnp.floor((carry.t_above + 0.5 * h) / interval)
    early = carry.ever_above & (index <= tail_index - n_phases) & jnp.any(usable)
    return jnp.sum(early).astype(jnp.int8)


class SettlingContext(eqx.Module):
    """What the settling estimate of a trajectory needs besides its carry.

    Under ``vmap`` the array fields may carry a batch axis (``in_axes`` is then a
    ``SettlingContext`` of axes, ``None`` for the shared ones, e.g. ``levels``).

    Attributes:
        levels: the ladder ``levels_for(tol)``, shape (LEVELS,).
        step: the fixed step h.
        horizon: the end of the run, measured like the exit times; a settling time beyond it is
            capped there with the excess added to its error (``None``: no cap).
        interval: the length T/2 of a periodic law's phase intervals (``None``: autonomous law,
            one phase).
        tail_exponent: the law's known tail exponent p (``TwoPhasePeriodicLaw.tail_exponent``;
            ``None``: not known, NaN for a trajectory: not known there).
        arrival_phase: the (0-based) phase in which a periodic law arrives at the origin
            (``TwoPhasePeriodicLaw.arrival_phase``; ``None``: not declared). Static.
        n_phases: phases per period. Static.
    """

    levels: jax.Array
    step: jax.Array
    horizon: jax.Array | None = None
    interval: jax.Array | None = None
    tail_exponent: jax.Array | None = None
    arrival_phase: int | None = eqx.field(static=True, default=None)
    n_phases: int = eqx.field(static=True, default=2)


def settling_estimate(carry: SettlingCarry, context: SettlingContext, passes: int = 2):
    """The settling time of one trajectory, extrapolated from its ladder records.

    Periodic laws (``context.interval`` set) arrive at the origin in their ``arrival_phase``
    (phase 2 of the paper's laws: phase 1 steers the underactuated part and leaves x1 to
    phase 2). The extrapolation uses only the levels exited within the interval of the final
    descent (:func:`tail_interval_levels`). The time is not extrapolated across a switch;
    instead the flag is set and:

    - the final descent ended in another phase (the remaining coordinates contribute less
      than the deepest usable level, so their arrival leaves no trace on the ladder): the
      arrival is taken at the start of the next arrival-phase interval or the latest known
      exit if later, its error the time from that start (at least one step);
    - a single level was exited in the tail's interval: that exit, its error the time the
      tail has spent in the interval.

    ``context.tail_exponent`` replaces those fallbacks where there is no window of agreeing
    Aitken estimates, the deepest pair of levels above ``KNOWN_FLOOR_MARGIN`` × floor lies in
    the arrival phase, and the floor is at least a decade below tol: a floor nearer tol may be
    a residual that is not at the origin (the unicycle below the theorem's k3 bound ends phase
    1 with x3 ≈ 9e-3, ρ̄ = 0.97 tol), whose x1 arrival must not pass for the state's.

    Args:
        carry: the trajectory's :class:`SettlingCarry`.
        context: the ladder, step, horizon and the law's phase structure.
        passes: interpolation passes within the crossing step; after the first, the norm is
            interpolated as n^p with the measured decay exponent p.

    Returns:
        ``(time at tol, settling time, its error estimate, tail spans a switch)``.
    """
    levels, h, horizon = context.levels, context.step, context.horizon
    interval, arrival_phase, n_phases = context.interval, context.arrival_phase, context.n_phases
    tail_exponent = context.tail_exponent
    times = exit_times(carry, levels, h)
    time_at_tol = times[TOL_INDEX]
    usable, tail_index = final_descent_levels(carry, levels, times, h, interval)
    for _ in range(passes - 1):
        times = exit_times(carry, levels, h, decay_exponent(times, usable, GAP_STEPS * h))
    # the state reaches the origin only after leaving every ball for good: the exit time at tol
    # (the crossing that makes it settled) and at every usable level is a lower bound. A window
    # above later exits (the unicycle's upper levels crossed in phase 1, tol only when x1
    # reaches 0 in phase 2) is raised to it. Deeper levels are not trusted for this: near the
    # floor a 2-cycle straddling a level, or a reference solver's own residual, delays its exit
    trusted = usable & jnp.isfinite(times)
    latest_exit = jnp.maximum(time_at_tol, jnp.max(jnp.where(trusted, times, 0.0)))
    settling_time, error, has_window = extrapolated_settling_time(
        times, usable, GAP_STEPS * h, latest_exit, tail_fallback=interval is not None
    )
    # the ladder measures the tail, not the integrator's own error; a floor of STEP_ERROR
    # steps keeps the estimate honest where the ladder is geometric to many digits (the DI
    # laws in the homogeneous norm: ladder 1.7e-7, actual RK4 error 9.4e-7 at h = 1e-3)
    error = jnp.maximum(error, STEP_ERROR * h)
    spans_switch = jnp.bool_(False)
    if interval is not None:
        error = jnp.maximum(error, PERIODIC_STEP_ERROR * h)
        found = jnp.any(usable)
        single = found & (jnp.sum(usable) < 2)
        interval_start = tail_index.astype(h.dtype) * interval
        settling_time = jnp.where(single, latest_exit, settling_time)
        error = jnp.where(single, jnp.maximum(error, latest_exit - interval_start), error)
        spans_switch = single
        if arrival_phase is not None:
            # the descent ended in a phase that leaves a coordinate to the arrival phase (x1 of the
            # unicycle, whose share of ρ̄ can be below every level) when the norm sat above the
            # floor at the end of that interval; at the floor, it arrived there (x1 = 0 already)
            deepest = jnp.argmax(usable)
            stalled = carry.n_end[deepest] > FLOOR_MARGIN * carry.window_second
            wrong_phase = found & (tail_index % n_phases != arrival_phase) & stalled
            ahead = (arrival_phase - tail_index) % n_phases
            arrival_start = (tail_index + ahead).astype(h.dtype) * interval
            # not before a known exit (tol's, crossed as x1 leaves the ball in phase 2)
            arrival = jnp.maximum(arrival_start, latest_exit)
            settling_time = jnp.where(wrong_phase, arrival, settling_time)
            error = jnp.where(wrong_phase, jnp.maximum(h, arrival - arrival_start), error)
            spans_switch = spans_switch | wrong_phase
        if tail_exponent is not None and arrival_phase is not None:
            # two levels suffice with the law's exponent, so it may use levels down to
            # KNOWN_FLOOR_MARGIN × floor: a descent whose last usable levels lay in phase 1 then
            # often has its pair (tol, tol/10) in phase 2
            near, near_index = tail_interval_levels(
                carry, usable_levels(carry, levels, KNOWN_FLOOR_MARGIN) & jnp.isfinite(times), h, interval
            )
            known_time, known_error, has_pair = known_exponent_settling_time(
                times, near, KNOWN_GAP_STEPS * h, tail_exponent
            )
            resolved = carry.window_second <= levels[TOL_INDEX - 1]
            use_known = has_pair & resolved & (near_index % n_phases == arrival_phase) & ~has_window
            known_time, known_error = at_least(known_time, known_error, latest_exit)
            settling_time = jnp.where(use_known, known_time, settling_time)
            error = jnp.where(use_known, jnp.maximum(known_error, PERIODIC_STEP_ERROR * h), error)
            spans_switch = spans_switch & ~use_known
    if horizon is not None:
        beyond = jnp.isfinite(settling_time) & (settling_time > horizon)
        error = jnp.where(beyond, jnp.maximum(error, settling_time - horizon), error)
        settling_time = jnp.where(beyond, horizon, settling_time)
    return time_at_tol, settling_time, error, spans_switch


def classify(carry: SettlingCarry, time_at_tol, chatter_ratio=0.1, decrease_ratio=0.5, floor_ceiling=jnp.inf):
    """The :class:`Status` of a trajectory, as an int8 array (no exceptions inside jit).

    CHATTERING: not settled, the peak over the second half of the final window is not below
    ``decrease_ratio`` times the peak over its first half, it is below ``chatter_ratio``
    times the trajectory's peak, and it is at most ``floor_ceiling`` (the ladder's top ball,
    1000 tol: a floor near tol): a small floor that no longer decreases, typically the
    2-cycle an explicit scheme leaves near a non-Lipschitz origin. A state that stops farther
    out is NOT_SETTLED (held away from the origin, not on a floor near it). Step refinement
    (``certify``) tells a numerical floor (shrinks with h) from a real one.
    """
    settled = jnp.isfinite(time_at_tol)
    floor = carry.window_second
    stalled = (
        (floor >= decrease_ratio * carry.window_first)
        & (floor <= chatter_ratio * carry.max_norm)
        & (floor <= floor_ceiling)
    )
    status = jnp.where(
        carry.diverged,
        Status.DIVERGED,
        jnp.where(settled, Status.SETTLED, jnp.where(stalled, Status.CHATTERING, Status.NOT_SETTLED)),
    )
    return status.astype(jnp.int8)
