"""Exact quantiles of a stream of values too large to hold: radix selection on float64 keys.

``stream_quantiles(blocks, count, quantiles)`` equals ``numpy.quantile(values, quantiles)``
(method "linear", Hyndman & Fan's 7th) bit for bit: it finds the two order statistics that
numpy's formula interpolates between by four counting passes over the blocks (16 bits of an
order-preserving integer key per pass) and interpolates the way numpy does. Memory is one
block plus 2^16 counters per order statistic, whatever the number of values.
"""

from __future__ import annotations

import numpy as np

_SIGN = np.uint64(1 << 63)
_DIGIT_BITS = 16
_DIGITS = 1 << _DIGIT_BITS


def float_keys(values) -> np.ndarray:
    """Unsigned 64-bit keys in the order of the float64 ``values`` (no NaN)."""
    bits = np.ascontiguousarray(values, dtype=np.float64).view(np.uint64)
    return np.where(bits & _SIGN, ~bits, bits | _SIGN)


def keys_to_floats(keys) -> np.ndarray:
    keys = np.asarray(keys, dtype=np.uint64)
    return np.where(keys & _SIGN, keys & ~_SIGN, ~keys).view(np.float64)


def order_statistics(blocks, ranks) -> dict:
    """The values of 0-based ``ranks`` in the sorted union of ``blocks()`` (an iterable of 1-D arrays,
    restartable: it is called once per pass)."""
    ranks = sorted(set(int(r) for r in ranks))
    prefix = {r: 0 for r in ranks}  # the key bits found so far
    remaining = {r: r for r in ranks}  # rank within the values that share that prefix
    for known in range(0, 64, _DIGIT_BITS):
        shift = np.uint64(64 - known - _DIGIT_BITS)
        counts = {r: np.zeros(_DIGITS, dtype=np.int64) for r in ranks}
        for block in blocks():
            keys = float_keys(block)
            for r in ranks:
                selected = keys if known == 0 else keys[(keys >> np.uint64(64 - known)) == np.uint64(prefix[r])]
                digits = ((selected >> shift) & np.uint64(_DIGITS - 1)).astype(np.int64)
                counts[r] += np.bincount(digits, minlength=_DIGITS)
        for r in ranks:
            cumulative = np.cumsum(counts[r])
            digit = int(np.searchsorted(cumulative, remaining[r], side="right"))
            remaining[r] -= int(cumulative[digit - 1]) if digit else 0
            prefix[r] = (prefix[r] << _DIGIT_BITS) | digit
    return {r: float(keys_to_floats(np.uint64(prefix[r]))) for r in ranks}


def _linear_positions(count: int, quantiles: np.ndarray):
    """numpy's virtual index (n - 1) q of method "linear", its neighbours (the last value at and
    beyond n - 1) and the interpolation weight."""
    virtual = (count - 1) * quantiles
    floor = np.floor(virtual)
    above = virtual >= count - 1
    previous = np.where(above, count - 1, floor).astype(np.intp)
    following = np.where(above, count - 1, floor + 1).astype(np.intp)
    gamma = np.asanyarray(virtual - np.where(above, -1, floor))
    return previous, following, gamma


def _lerp(a, b, t):
    """numpy's interpolation: a + (b - a) t, computed from b where t >= 1/2."""
    difference = b - a
    out = np.add(a, difference * t)
    np.subtract(b, difference * (1 - t), out=out, where=t >= 0.5, casting="unsafe")
    return out


def stream_quantiles(blocks, count: int, quantiles) -> np.ndarray:
    """``numpy.quantile`` of the ``count`` values that ``blocks()`` yields (NaN when ``count`` is 0)."""
    quantiles = np.asarray(quantiles, dtype=np.float64)
    if count == 0:
        return np.full(quantiles.shape, np.nan)
    previous, following, gamma = _linear_positions(count, quantiles)
    values = order_statistics(blocks, np.concatenate([previous, following]))
    a = np.array([values[int(i)] for i in previous])
    b = np.array([values[int(i)] for i in following])
    return _lerp(a, b, gamma)
