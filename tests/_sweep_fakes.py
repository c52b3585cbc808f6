"""A deterministic stand-in for ``stabjax.simulate`` used by the sweep tests."""

import types

import numpy as np


def fake_simulate(system, law, x0, **kwargs):
    """Converges iff (sum of the law's parameters) × |x0|_inf < 3; settling time = that product."""
    params = {k: np.atleast_1d(np.asarray(v, float)) for k, v in law.parameters.items()}
    batch = np.broadcast_shapes(*(v.shape for v in params.values()))
    scale = sum(np.broadcast_to(v, batch) for v in params.values())
    product = np.abs(scale)[..., None] * np.abs(np.asarray(x0)).max(-1)
    converged = product < 3.0
    status = np.where(converged, 0, 1).astype(np.int8)
    fields = dict(
        converged=converged,
        status=status,
        settling_time=np.where(converged, product, np.inf),
        settling_time_error=0.01 * product,
        settling_time_at_tol=0.9 * product,
        floor_ratio=np.full(product.shape, np.nan),
        final_norm_ratio=np.full(product.shape, np.nan),
        max_norm=product + 1,
        final_norm=0 * product,
        floor=0 * product + 1e-9,
        reexcited=np.zeros(product.shape, np.int8),
        tail_spans_switch=np.zeros(product.shape, np.int8),
        certified=converged.astype(np.int8),
        settling_time_refined=np.where(converged, product, np.inf),
        status_refined=status,
        certify_level=converged.astype(np.int8),
        certify_cause=np.zeros(product.shape, np.int8),
        settling_time_alternative=np.full(product.shape, np.nan),
        settling_time_lower=np.where(converged, 0.99 * product, np.nan),
        settling_time_upper=np.where(converged, 1.01 * product, np.nan),
        ultimate_bound=0 * product + 1e-9,
        practical_settling_time=0.95 * product,
        peak_control=2 * product,
        control_effort=product**2,
        control_variation=3 * product,
    )
    return types.SimpleNamespace(**fields)
