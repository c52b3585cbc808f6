"""The basin radius along rays: the bracket a grid of radii gives, and its refinement by bisection."""

from __future__ import annotations

import numpy as np


def basin_radius_from_grid(converged, radii):
    """Largest sampled radius ρ_k such that every radius ρ_j <= ρ_k converges (0 when the first fails).

    ``converged`` has the radius axis last; ``radii`` is sorted increasing. Also returns the
    first failing radius (``inf`` when none fails): together they bracket the basin radius.
    """
    converged = np.asarray(converged, bool)
    radii = np.asarray(radii, float)
    # index of the first non-converged radius (len(radii) when all converge)
    first_fail = np.where(np.all(converged, axis=-1), len(radii), np.argmin(converged, axis=-1))
    padded = np.concatenate([[0.0], radii])
    lower = padded[first_fail]
    upper = np.concatenate([radii, [np.inf]])[first_fail]
    return lower, upper


def bisection_step(lower, upper, converged_at_mid):
    """One bisection update of brackets [lower, upper] given convergence at the midpoints."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    active = np.isfinite(upper)
    mid = 0.5 * (lower + upper)
    converged_at_mid = np.asarray(converged_at_mid, bool)
    new_lower = np.where(active & converged_at_mid, mid, lower)
    new_upper = np.where(active & ~converged_at_mid, mid, upper)
    return new_lower, new_upper
