"""The step's-floor rule: whether a trajectory inside tol at the horizon has arrived at the origin.

Inside the tol ball at the horizon is not yet *at the origin*: the law may hold a residual there
(the unicycle above its k3 bound leaves x3 ≈ 1e-3 from phase 1 that phase 2 does not move), or the
tail may still be descending when the horizon ends. A trajectory has arrived when its descent ended
on a floor the step explains (its ``floor``: the peak settling norm over the second half of the
final window). The floor is the step's when

- it lies ``CLEAR_MARGIN`` below tol (or the norm at the horizon does): far below anything the ladder
  resolves, decided from one step;
- or halving the step lowers it as an explicit step predicts: c_i h^{r_i/(-κ)} in coordinate i, so
  about h^{1/(-κ)} in ρ̄ (``residual_estimate``), a ratio floor(h/2)/floor(h) of 2^{1/κ}, taken phase by
  phase at the slowest-shrinking phase of negative degree. A held residual or a descending tail is a
  property of the true trajectory and does not move with the step (measured ratios 0.9–1.0). Where the
  descent went on inside the window (the norm at the horizon well below the window's peak), the
  norms at the horizon are compared too: the peak then measured the descent, the end the floor.

A trajectory inside tol whose floor is neither is :attr:`Status.IN_TOL`: no arrival time, its entry
into tol for good a lower bound (``settling_time_lower``).
"""

from __future__ import annotations

import numpy as np

from ._status import Status

#: a floor this far below tol is the step's without a second run. Measured (unicycle above its k3
#: bound, semi-implicit, h = 5e-4, tol 1e-4): the floors that held residuals leave reach down to
#: 3.6e-9 tol, while arrivals' floors (the phase-2 2-cycle) lie at 2.4e-10 .. 1e-8 tol: the size of a
#: floor does not tell them apart, its ratio at dt/2 does. Only floors at rounding level skip the run
CLEAR_MARGIN = 1e-10
#: a floor ratio floor(h/2)/floor(h) at most the predicted ratio raised to this share of its
#: logarithm is the step's. Measured: arrivals 0.048-0.081 (di_g1, κ = -0.25, rk4; predicted 1/16),
#: 0.059-0.065 (unicycle κ2 = -0.1), 0.30-0.35 (κ2 = -0.2: x3's floor; predicted 1/4 from κ1);
#: held residuals and descending tails 0.95-150 (a held residual below its reference value at h
#: grows towards it at dt/2)
ORDER_SHARE = 0.5
#: … and never above this: a residual the law holds, F, seen through a first-order step error,
#: F + c h, halves at most (ratio (F + c h/2)/(F + c h) >= 1/2), so a ratio near 1/2 is not evidence
#: of an arrival. Measured (unicycle_paper spec, κ2 = -0.05, h = 5e-3): 14 states the reference holds
#: at ρ̄ = 5.4e-7 had ratios 0.49-0.50, arrivals at κ2 = -0.2 up to 0.35 at h = 5e-4 (0.47 at 5e-3,
#: then in_tol: a conservative verdict)
RATIO_CEILING = 0.4
#: a norm at the horizon below this share of the floor (the window's peak) descended inside the window
#: (a DI state arriving in the window's second half: peak 4.5e-7, end 9e-14 at tol 1e-6), so its end is
#: compared at dt/2 as well
DESCENT_SHARE = 0.5


def predicted_floor_ratio(law, norm: str = "homogeneous"):
    """floor(h/2)/floor(h) that an explicit step predicts near the origin: 2^{1/κ} in ρ̄, the largest over
    the phases of negative degree (the slowest to shrink); in the max-norm, 2^{min_i r_i/κ}.

    Args:
        law: the feedback law (``law.homogeneity()``: weights and degree per phase; batched
            parameters give one ratio per parameter point).
        norm: the settling norm's name.

    Returns:
        The predicted ratio, an array shaped like the law's batched degrees (1.0 where no phase has a
        negative degree: no prediction).
    """
    ratios = []
    for phase in law.homogeneity():
        degree = np.asarray(phase.degree, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            if norm == "max":
                weights = np.broadcast_arrays(*(np.asarray(w, dtype=float) for w in phase.weights))
                ratio_ = 2.0 ** (np.min(np.stack(weights), axis=0) / degree)
            else:
                ratio_ = 2.0 ** (1.0 / degree)
        ratios.append(np.where(degree < 0, ratio_, np.nan))
    slowest = np.fmax.reduce(np.stack(np.broadcast_arrays(*ratios)), axis=0)
    return np.where(np.isnan(slowest), 1.0, slowest)


def ratio_threshold(law, norm: str = "homogeneous"):
    """The largest floor ratio accepted as the step's: ``predicted ** ORDER_SHARE``, at most ``RATIO_CEILING``
    (per parameter point, like :func:`predicted_floor_ratio`)."""
    return np.minimum(RATIO_CEILING, predicted_floor_ratio(law, norm) ** ORDER_SHARE)


def undecided(status, floor, final_norm, tol):
    """Inside tol at the horizon with a floor too near tol to call from one step: these need the run at dt/2.

    Args:
        status: the statuses from the run at h (int8, SETTLED where inside tol at the horizon).
        floor: each trajectory's floor at h.
        final_norm: its settling norm at the horizon.
        tol: the settling tolerance.

    Returns:
        A bool array shaped like ``status``.
    """
    clear = CLEAR_MARGIN * tol
    status, floor, final_norm = np.asarray(status), np.asarray(floor), np.asarray(final_norm)
    return (status == Status.SETTLED) & ~(floor <= clear) & ~(final_norm <= clear)


def descended_in_window(floor, final_norm):
    """Whether the norm at the horizon lies well below the window's peak (``DESCENT_SHARE``): the descent
    went on inside the window, so its end, not the peak, tells whether it ended on the step's floor."""
    return np.asarray(final_norm) < DESCENT_SHARE * np.asarray(floor)


def ratio(coarse, refined):
    """refined/coarse, the value at dt/2 over the value at dt (NaN where not measured; 0 where both are 0)."""
    coarse, refined = np.asarray(coarse, float), np.asarray(refined, float)
    out = np.full(np.broadcast(coarse, refined).shape, np.nan)
    np.divide(refined, coarse, out=out, where=coarse > 0)
    return np.where((coarse == 0) & (refined == 0), 0.0, out)


def floor_verdict(status, undecided_, floor_ratio, final_ratio, threshold):
    """The status after the step's-floor rule: SETTLED kept where the floor is the step's, else IN_TOL.

    Args:
        status: the statuses from the run at h.
        undecided_: :func:`undecided`.
        floor_ratio: floor(h/2)/floor(h) (NaN where not measured).
        final_ratio: the same ratio of the norms at the horizon (NaN where not measured).
        threshold: :func:`ratio_threshold` of the law.

    Returns:
        The new statuses (int8): IN_TOL where undecided and neither ratio is at most ``threshold``.
    """
    shrinks = (np.asarray(floor_ratio) <= threshold) | (np.asarray(final_ratio) <= threshold)
    held = np.asarray(undecided_) & ~shrinks
    return np.where(held, np.int8(Status.IN_TOL), status).astype(np.int8)
