"""Boxes of an N-d layout that are contiguous ranges of its C-order flat index.

A sweep flattens its parameter points and its initial conditions in C order; a chunk takes a
contiguous range of each. When every such range is also a box of the N-d layout (whole rows of
the trailing dimensions, a run along one dimension, single indices before it), a finished chunk
is one rectangular region of every output variable and can be written into a Zarr store as it
finishes, without holding the sweep in memory.
"""

from __future__ import annotations

import numpy as np

from ...laws.base import is_exponent


def flat_boxes(shape, block: int) -> list[tuple[int, int]]:
    """Cut ``range(prod(shape))`` into consecutive ranges of at most ``block`` items, each a box.

    The split dimension is the last one ``k`` whose trailing size ``prod(shape[k:])`` exceeds
    ``block``: each range is ``m`` consecutive indices along ``k`` (``m`` rows of
    ``prod(shape[k+1:])``, as many as fit) at one index of the dimensions before ``k``.
    A box never crosses an index of a dimension before ``k``, so the last run of each may be short.
    """
    shape = tuple(int(s) for s in shape)
    total = int(np.prod(shape, dtype=np.int64))
    if block < 1:
        raise ValueError(f"block must be >= 1, got {block}")
    if total <= block:
        return [(0, total)] if total else []
    trailing = 1
    split = len(shape)
    while split > 0 and trailing * shape[split - 1] <= block:
        split -= 1
        trailing *= shape[split]
    # dimension split - 1 is cut into runs of m rows of `trailing` items
    length = shape[split - 1]
    rows = max(1, block // trailing)
    row_size = trailing
    outer = int(np.prod(shape[: split - 1], dtype=np.int64))
    ranges = []
    for prefix in range(outer):
        base = prefix * length * row_size
        for start in range(0, length, rows):
            stop = min(start + rows, length)
            ranges.append((base + start * row_size, base + stop * row_size))
    return ranges


def box_index(shape, start: int, stop: int) -> tuple:
    """The N-d region (a slice per dimension) of the flat range ``[start, stop)``, which must be a box."""
    shape = tuple(int(s) for s in shape)
    if not shape:
        if (start, stop) != (0, 1):
            raise ValueError(f"range [{start}, {stop}) of a 0-d layout")
        return ()
    first = np.unravel_index(start, shape)
    last = np.unravel_index(stop - 1, shape)
    box = tuple(slice(int(lo), int(hi) + 1) for lo, hi in zip(first, last, strict=False))
    if box_size(box) != stop - start:
        raise ValueError(f"flat range [{start}, {stop}) is not a box of the layout {shape}")
    return box


def box_size(box) -> int:
    return int(np.prod([item.stop - item.start for item in box], dtype=np.int64))


def box_shape(box) -> tuple:
    return tuple(item.stop - item.start for item in box)


def pad_rows(array, block):
    """``array`` padded to ``block`` rows by repeating its last row: one compiled shape for every call."""
    array = np.asarray(array)
    return np.concatenate([array, np.repeat(array[-1:], block - len(array), axis=0)])


def batch_values(law_class, name, values, block):
    """A batch's values of law parameter ``name``: one number where it is an exponent
    (``parameter(exponent=True)``) with one value over the batch (``simulate`` then compiles it in and the
    signed powers specialise: a sampled gains cell's batch runs 1.4x faster), else ``values`` padded to
    ``block`` rows (traced). The sweep's runs (``run.batch``) and ``--check``'s compilation count use it."""
    values = np.asarray(values)
    if is_exponent(law_class, name) and values.size and np.all(values == values[0]):
        return values[0]
    return pad_rows(values, block)
