"""An independent numpy transcription of the sampled double-integrator loop (no stabjax code).

The plant ẋ1 = x2, ẋ2 = u (``DI``) under a held control u_k is integrated exactly over each sample
interval (x1 + x2 s + u s²/2, x2 + u s), so the only approximation is the hold itself. The law is
``FLDIBP`` (Theorem ``thmG1``): u = -k1{x1}^{1+2κ} - k2{x2}^{(1+2κ)/(1+κ)}, evaluated on the measured
state (the state plus the noise of the sample).
"""

from __future__ import annotations

import numpy as np


def signed_power(x, a):
    return np.sign(x) * np.abs(x) ** a


def fldibp(x1, x2, kappa, k1, k2):
    """``FLDIBP``: u = -k1{x1}^{1+2κ} - k2{x2}^{(1+2κ)/(1+κ)}."""
    return -k1 * signed_power(x1, 1 + 2 * kappa) - k2 * signed_power(x2, (1 + 2 * kappa) / (1 + kappa))


def sampled_di(x0, sample_period, t1, kappa, k1, k2, *, substeps=10, window=0.1, noise=None):
    """Run the sampled loop from each row of ``x0`` (N, 2) over [0, t1] with hold ``sample_period``.

    Args:
        noise: ``(sigma, draws)``: homogeneous noise σ^{r_i}·draws[k, :, i] at sample k (draws in
            [-1, 1], shape (samples, N, 2)), or ``None``.

    Returns:
        ``(x1, x2, peak)``: the states at the samples, shape (samples + 1, N) each, and the peak of
        ρ̄ = |x1| + |x2|^{1/(1+κ)} (``defrhobar``, weights (1, 1+κ)) over the last ``window`` of the
        samples, at ``substeps`` points of each of their hold intervals.
    """
    samples = int(round(t1 / sample_period))
    x1, x2 = (np.array(x0[:, 0], float), np.array(x0[:, 1], float))
    states1, states2 = [x1], [x2]
    weights = np.array([1.0, 1.0 + kappa])
    peak = np.zeros_like(x1)
    first_in_window = samples - int(round(window * samples))
    for k in range(samples):
        m1, m2 = x1, x2
        if noise is not None:
            sigma, draws = noise
            m1, m2 = x1 + sigma ** weights[0] * draws[k, :, 0], x2 + sigma ** weights[1] * draws[k, :, 1]
        u = fldibp(m1, m2, kappa, k1, k2)
        if k >= first_in_window:
            for j in range(substeps):
                s = j * sample_period / substeps
                y1, y2 = x1 + x2 * s + u * s * s / 2, x2 + u * s
                peak = np.maximum(peak, np.abs(y1) + np.abs(y2) ** (1 / weights[1]))
        x1, x2 = x1 + x2 * sample_period + u * sample_period**2 / 2, x2 + u * sample_period
        states1.append(x1)
        states2.append(x2)
    return np.array(states1), np.array(states2), peak
