"""Each device runs its own share of a chunk: ``shard_map`` over the pairs, with no collectives.

The pairs of a chunk are independent, so a device needs nothing from another. Left to XLA's
partitioner instead, a loop whose trip count depends on the data (the Newton solve that stops once
every root of the batch has converged, ``integrators.power_gap``) reduces its condition across the
devices at every iteration: a unicycle_gains cell 4x slower (``benchmarks/RESULTS.md``, run 15).
"""

from __future__ import annotations

import jax
import numpy as np
from jax.sharding import Mesh, PartitionSpec

#: the mesh axis of the pairs
AXIS = "batch"


def batch_mesh(pairs: int) -> Mesh | None:
    """The 1-d mesh of the local devices when there are several and they share ``pairs`` evenly, else
    ``None`` (one device runs it all). ``pairs.run_pairs`` pads its chunks to a multiple of the count."""
    devices = jax.local_devices()
    if len(devices) < 2 or pairs % len(devices):
        return None
    return device_mesh()


def device_mesh() -> Mesh:
    """The 1-d mesh of the local devices, on the axis ``AXIS`` (``pairs.device_sharding`` shards on it)."""
    return Mesh(np.array(jax.local_devices()), (AXIS,))


def per_device(fn, mesh: Mesh | None, batched: tuple, shared: tuple):
    """``fn(*batched, *shared)``, each device on its rows of ``batched`` (leading axis: the pairs) with
    all of ``shared``; ``fn``'s outputs have the pairs as their leading axis. ``mesh`` ``None``: one call.

    Args:
        fn: a function of arrays (its static structure closed over).
        mesh: :func:`batch_mesh`.
        batched: pytrees whose array leaves have the pairs as their leading axis.
        shared: pytrees of arrays every device needs whole (scalars, traced step counts).
    """
    if mesh is None:
        return fn(*batched, *shared)
    split, whole = PartitionSpec(AXIS), PartitionSpec()
    specs = tuple(split for _ in batched) + tuple(whole for _ in shared)
    # no replication check: every output is per pair (vmap-ed), and the check does not follow the
    # batched while loops of the solve
    mapped = jax.shard_map(fn, mesh=mesh, in_specs=specs, out_specs=split, check_vma=False)
    return mapped(*batched, *shared)
