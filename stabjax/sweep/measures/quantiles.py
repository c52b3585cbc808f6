"""Settling-time quantiles over the converged initial conditions, with distribution-free intervals.

Exact at any number of blocks: the order statistics the quantiles and their intervals need are found by
radix selection on order-preserving 64-bit keys of the float64 times, 8 bits a pass (a count pass, then
eight digit passes), with 256 counters per point and rank whatever the number of values. The quantile
interpolates between them as ``numpy.quantile`` (method "linear", Hyndman & Fan's 7th) does, bit for bit.
"""

from __future__ import annotations

import numpy as np

from .base import Measure, Output
from .counts import ARRIVALS
from .statistics import quantile_interval_ranks

_SIGN = np.uint64(1 << 63)
_DIGIT_BITS = 8
_DIGITS = 1 << _DIGIT_BITS


def float_keys(values) -> np.ndarray:
    """Unsigned 64-bit keys in the order of the float64 ``values`` (no NaN)."""
    bits = np.ascontiguousarray(values, dtype=np.float64).view(np.uint64)
    return np.where(bits & _SIGN, ~bits, bits | _SIGN)


def keys_to_floats(keys) -> np.ndarray:
    keys = np.asarray(keys, dtype=np.uint64)
    return np.where(keys & _SIGN, keys & ~_SIGN, ~keys).view(np.float64)


def linear_positions(count, quantiles):
    """numpy's virtual index (n - 1) q of method "linear", its neighbours (the last value at and beyond
    n - 1) and the interpolation weight; ``count`` broadcasts against ``quantiles``."""
    virtual = (count - 1) * quantiles
    floor = np.floor(virtual)
    above = virtual >= count - 1
    previous = np.where(above, count - 1, floor).astype(np.intp)
    following = np.where(above, count - 1, floor + 1).astype(np.intp)
    gamma = np.asanyarray(virtual - np.where(above, -1, floor))
    return previous, following, gamma


def lerp(a, b, t):
    """numpy's interpolation: a + (b - a) t, computed from b where t >= 1/2."""
    difference = b - a
    out = np.add(a, difference * t)
    np.subtract(b, difference * (1 - t), out=out, where=t >= 0.5, casting="unsafe")
    return out


class RankSelection:
    """Radix selection of the 0-based ``ranks`` (points, R) among each point's values, block by block.

    ``add(values, mask)`` counts one block's digits ((points, K) values, ``mask`` the ones that count);
    ``advance()`` fixes the digit after a pass; after 64 / 8 passes ``values()`` is (points, R).
    """

    def __init__(self, ranks):
        self.ranks = np.asarray(ranks, np.int64)
        self.prefix = np.zeros(self.ranks.shape, np.uint64)
        self.remaining = self.ranks.copy()
        self.known = 0
        self.counts = np.zeros(self.ranks.shape + (_DIGITS,), np.int64)

    def add(self, values, mask):
        keys = float_keys(np.where(mask, values, 0.0))
        n_points, n_ranks = self.ranks.shape
        digits = ((keys >> np.uint64(64 - self.known - _DIGIT_BITS)) & np.uint64(_DIGITS - 1)).astype(np.int64)
        bins = np.arange(n_points)[:, None] * _DIGITS + digits
        high = keys >> np.uint64(64 - self.known) if self.known else None
        for r in range(n_ranks):
            selected = mask if high is None else mask & (high == self.prefix[:, r : r + 1])
            counted = np.bincount(bins[selected], minlength=n_points * _DIGITS)
            self.counts[:, r] += counted.reshape(n_points, _DIGITS)

    def advance(self):
        cumulative = np.cumsum(self.counts, axis=-1)
        digit = np.minimum((cumulative <= self.remaining[..., None]).sum(axis=-1), _DIGITS - 1)
        below = np.take_along_axis(cumulative, np.maximum(digit - 1, 0)[..., None], axis=-1)[..., 0]
        self.remaining = self.remaining - np.where(digit > 0, below, 0)
        self.prefix = (self.prefix << np.uint64(_DIGIT_BITS)) | digit.astype(np.uint64)
        self.known += _DIGIT_BITS
        self.counts[...] = 0

    def values(self) -> np.ndarray:
        return keys_to_floats(self.prefix)


class OrderStatisticQuantiles(Measure):
    """Quantiles (``measures.quantiles``) of one per-trajectory field over the trajectories a subclass
    counts (``counted``), and their distribution-free 95% intervals from order statistics; NaN where
    none counts (intervals: too few for the level).

    Subclasses set ``outputs`` (the quantile, its lower and upper end, in that order), ``reads`` and
    ``value_field``, and implement ``counted``.
    """

    value_field = ""
    passes = 1 + 64 // _DIGIT_BITS

    def counted(self, block) -> np.ndarray:
        """Which trajectories of ``block`` count (bool, (points, initial conditions))."""
        raise NotImplementedError

    def applies(self, spec, fields):
        return bool(len(spec.quantiles)) and super().applies(spec, fields)

    def sizes(self, spec):
        return {"quantile": len(spec.quantiles)}

    def init(self, context):
        quantiles = np.asarray(context.spec.quantiles, float)
        return {"quantiles": quantiles, "count": np.zeros(context.n_points, np.int64), "selection": None}

    def update(self, state, block):
        counted = self.counted(block)
        if state["selection"] is None:
            return {**state, "count": state["count"] + counted.sum(axis=-1)}
        state["selection"].add(np.asarray(block[self.value_field], float), counted)
        return state

    def next_pass(self, state):
        if state["selection"] is not None:
            state["selection"].advance()
            return state
        count, quantiles = state["count"][:, None], state["quantiles"][None, :]
        previous, following, gamma = linear_positions(count, quantiles)
        low, high = quantile_interval_ranks(count, quantiles)
        ranks = np.clip(np.concatenate([previous, following, low, high], axis=-1), 0, np.maximum(count - 1, 0))
        return {**state, "selection": RankSelection(ranks), "gamma": gamma, "low": low, "high": high}

    def finalize(self, state):
        count = state["count"][:, None]
        n_q = len(state["quantiles"])
        selection = state["selection"]
        names = [output.name for output in self.outputs]
        if selection is None:  # no pass ran past the count (no block)
            empty = np.full((len(state["count"]), n_q), np.nan)
            return {name: empty for name in names}
        selection.advance()
        values = selection.values()
        a, b, low, high = (values[:, i * n_q : (i + 1) * n_q] for i in range(4))
        with np.errstate(invalid="ignore"):
            quantile = np.where(count > 0, lerp(a, b, state["gamma"]), np.nan)
        return {
            names[0]: quantile,
            names[1]: np.where(state["low"] >= 0, low, np.nan),
            names[2]: np.where(state["high"] < count, high, np.nan),
        }


class SettlingTimeQuantiles(OrderStatisticQuantiles):
    """Quantiles of the settling time over the arrivals (``converged``: status settled or boundary;
    in_tol has no arrival time), with their order-statistic intervals."""

    outputs = (
        Output(
            "settling_time_quantile",
            "s",
            "settling-time quantile over the arrivals (status settled or boundary)",
            ("quantile",),
        ),
        Output(
            "settling_time_quantile_lower",
            "s",
            "settling-time quantile, lower end of its distribution-free "
            "95% confidence interval (order statistics; NaN: too few arrivals)",
            ("quantile",),
        ),
        Output(
            "settling_time_quantile_upper",
            "s",
            "settling-time quantile, upper end of its distribution-free "
            "95% confidence interval (order statistics; NaN: too few arrivals)",
            ("quantile",),
        ),
    )
    reads = ("converged", "settling_time")
    value_field = "settling_time"

    def attrs(self, output, plan):
        return {**super().attrs(output, plan), "counts": ARRIVALS}

    def counted(self, block):
        return np.asarray(block["converged"]).astype(bool)
