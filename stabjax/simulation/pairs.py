"""Batching: parameter points × initial states as pairs, in chunks of one shape, sharded over devices."""

from __future__ import annotations

from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..laws.base import is_exponent
from .sharded import AXIS, device_mesh


def batch_shape(params) -> tuple:
    """The broadcast shape of every parameter leaf of ``params`` (``ValueError`` if they do not broadcast)."""
    shapes = [jnp.shape(leaf) for leaf in jax.tree.leaves(params)]
    try:
        return tuple(np.broadcast_shapes(*shapes)) if shapes else ()
    except ValueError as error:
        raise ValueError(
            f"law/system parameters have incompatible batch shapes {shapes}: they must broadcast together"
        ) from error


class SplitParams(NamedTuple):
    """Parameters split for the compiled batch (:func:`split_params`).

    Attributes:
        batched: the batched leaves, flattened to (P,) (``None`` where ``constants`` holds the leaf).
        constants: the unbatched leaves as Python numbers (``None`` where ``batched`` holds it).
        size: P, the number of parameter points.
    """

    batched: Any
    constants: Any
    size: int


class FlatParams(NamedTuple):
    """Every numeric leaf broadcast to the batch shape and flattened (:func:`flatten_params`)."""

    params: Any
    size: int


def split_params(params, shape, dtype, trace_all: bool = False) -> SplitParams:
    """Split the parameters into batched leaves, flattened to (P,), and constants.

    Unbatched (shape ()) leaves become Python numbers (rounded to ``dtype``), so that jit
    treats them as static: the laws' exponents are then known at trace time and the signed
    powers specialise (sqrt, multiplies, see ``signed_power``). With ``trace_all`` (a small call,
    ``SMALL_CALL_STEPS``) every other numeric leaf is batched instead, gains, T and steps: only
    the unbatched exponents (fields declared ``parameter(exponent=True)``) are compiled in.

    Args:
        params: the pytree ``(system, law)``.
        shape: the parameters' broadcast batch shape (:func:`batch_shape`).
        dtype: the float dtype of the run.
        trace_all: batch every numeric leaf but the unbatched exponents.

    Returns:
        :class:`SplitParams`: two pytrees with ``None`` where the other holds the leaf, and P.
    """
    if trace_all:
        traced = jax.tree_util.tree_map_with_path(
            lambda path, leaf: _numeric(leaf) and (jnp.ndim(leaf) > 0 or not _is_exponent(params, path)), params
        )
        batched, constants = eqx.partition(params, traced)
    else:
        batched, constants = eqx.partition(params, lambda leaf: eqx.is_array(leaf) and jnp.ndim(leaf) > 0)

    def constant(leaf):
        array = jnp.asarray(leaf)
        if jnp.issubdtype(array.dtype, jnp.floating):
            array = array.astype(dtype)
        return array.item()

    batched_flat, size = flatten_params(batched, shape, dtype)
    return SplitParams(batched_flat, jax.tree.map(constant, constants), size)


def _numeric(leaf) -> bool:
    return eqx.is_array_like(leaf) and not isinstance(leaf, bool)


def _is_exponent(root, path) -> bool:
    """Whether the leaf at ``path`` in ``root`` is a field declared an exponent (``laws.base.is_exponent``)."""
    node = root
    for key in path[:-1]:
        if isinstance(key, jax.tree_util.GetAttrKey):
            node = getattr(node, key.name)
        elif isinstance(key, jax.tree_util.SequenceKey):
            node = node[key.idx]
        elif isinstance(key, jax.tree_util.DictKey):
            node = node[key.key]
        else:
            return False
    last = path[-1] if path else None
    return isinstance(last, jax.tree_util.GetAttrKey) and is_exponent(node, last.name)


def flatten_params(params, shape, dtype) -> FlatParams:
    """Broadcast every numeric leaf to the batch shape and flatten it to (P,).

    Args:
        params: a pytree of parameters.
        shape: the batch shape to broadcast to.
        dtype: the float dtype of the run (floating leaves are cast to it).

    Returns:
        :class:`FlatParams`: the flattened pytree and P.
    """
    size = int(np.prod(shape, dtype=int))

    def flat(leaf):
        array = jnp.asarray(leaf)
        if jnp.issubdtype(array.dtype, jnp.floating):
            array = array.astype(dtype)
        return jnp.broadcast_to(array, shape).reshape(size)

    return FlatParams(jax.tree.map(flat, params), size)


def device_sharding():
    """``(sharding, device count)``: a 1-d sharding over the local devices, or ``(None, 1)``."""
    devices = jax.local_devices()
    if len(devices) < 2:
        return None, 1
    return jax.sharding.NamedSharding(device_mesh(), jax.sharding.PartitionSpec(AXIS)), len(devices)


def run_pairs(chunk_fn, params_flat, x0, pair_param, pair_state, chunk_size, progress, state_index=None):
    """Evaluate ``chunk_fn(params, states)`` on every (parameter, state) pair, ``chunk_size`` at a time.

    The last chunk is padded so that every call has the same shape (one compilation), and
    chunks are sharded over the local devices when there are several.

    Args:
        chunk_fn: ``chunk_fn(params, states)`` -> a pytree of arrays with a leading pair axis.
        params_flat: the parameter pytree, leaves (P,).
        x0: the initial states, shape (N, n).
        pair_param: each pair's parameter point index, shape (pairs,).
        pair_state: each pair's initial state index, shape (pairs,).
        chunk_size: pairs per call (rounded to a multiple of the device count).
        progress: ``progress(done, total)`` after each chunk, or ``None``.
        state_index: each initial state's index (N,), or ``None``; given, ``chunk_fn`` is called as
            ``chunk_fn(params, states, indices)`` with the chunk's pairs' state indices.

    Returns:
        ``chunk_fn``'s pytree over all pairs, as numpy arrays.
    """
    sharding, n_devices = device_sharding()
    chunk_size = max(n_devices, (chunk_size // n_devices) * n_devices)
    total = pair_param.size
    chunk_size = min(chunk_size, _round_up(total, n_devices))
    outputs = []
    for start in range(0, total, chunk_size):
        stop = min(start + chunk_size, total)
        index = np.arange(start, start + chunk_size) % total  # pad with wrapped pairs
        p_idx, s_idx = pair_param[index], pair_state[index]
        chunk_params = jax.tree.map(lambda leaf, rows=p_idx: leaf[rows], params_flat)
        chunk_states = x0[s_idx]
        extra = () if state_index is None else (jnp.asarray(state_index[s_idx], jnp.int32),)
        if sharding is not None:
            chunk_params, chunk_states, extra = jax.device_put((chunk_params, chunk_states, extra), sharding)
        result = chunk_fn(chunk_params, chunk_states, *extra)
        outputs.append(jax.tree.map(lambda a, kept=stop - start: np.asarray(a)[:kept], result))
        if progress is not None:
            progress(stop, total)
    return jax.tree.map(lambda *parts: np.concatenate(parts, 0), *outputs)


def _round_up(value, multiple):
    return -(-value // multiple) * multiple


#: re-run blocks are multiples of this many pairs (and at least this many): with two XLA CPU devices,
#: whole AVX-512 vectors of float64 on each. A pair's numbers can still differ in the last bits between
#: blocks of different sizes (XLA compiles each shape on its own), never its status in the snapshot cases
MIN_BLOCK = 16
#: each re-run block size is this many times the next smaller one (few compiled shapes per call)
BLOCK_RATIO = 4
#: re-runs of more pairs than this run this many at a time, padded to whole chunks: the re-runs at h/2,
#: h/4, … of a sweep's calls (traced steps) then share one executable, where a shape per level and call
#: compiled four times in unicycle_paper (4-5 s each; its sweep 28.1 s -> 22.0 s). Measured there on the
#: 2-core CPU, its dt/16 re-run: 4.9 M trajectory-steps/s in chunks of 512 or 1,024, 2.8 M in chunks of 256
RERUN_CHUNK = 512
#: a call of at most this many trajectory-steps (pairs × steps; 0.1–0.4 s of the unicycle compiled in on
#: the 2-core CPU) traces its full run's step plan and its scalar parameters but the exponents
#: (``split_params(trace_all=True)``): the run, its re-runs (h/2, h/4, …, more periods) and later small
#: calls of the same shape and exponents with other steps, horizons, start times or gain values share one
#: executable. A compilation (4–9 s for the unicycle) costs more than such a call's whole run. Exponents
#: stay compiled in: traced (exp·log, not sqrt or multiplies) they cost a unicycle_gains cell 1.4× its run
#: (0.45 -> 0.32 s, 256 pairs × 8,000 steps), and a sweep has few exponent values (the sweep passes a
#: swept exponent as a number where its batch has one value: ``sweep.run.batch``). Its numbers agree with
#: a compiled-in run's to the rounding (``tests/test_batched_simulate``). Small shipped batches: the
#: slider's (48 pairs over 64,000 steps) and unicycle_gains' sampling batches (256 over 4,000)
SMALL_CALL_STEPS = 2**22
#: a call of at most this many trajectory-steps traces its step plan and runs in re-run chunks
#: (``RERUN_CHUNK``) even where its scalars are compiled in: its run and re-runs, and the next calls of
#: its configuration (a refined map's levels), share one executable. A compilation (4-5 s) costs more
#: than the traced plan's 15 % below this. Measured (2-core CPU): unicycle_paper 24.8-26.4 s -> 21.0-22.3 s,
#: unicycle_paper_refined 110.3 s -> 86.2 s (simulate calls: 6 -> 2 compilations)
SHARED_CALL_STEPS = 2**27
#: a small call re-runs chosen pairs in its own shape (padded, its executable) while the padding wastes at
#: most this many trajectory-steps (about half a second of the unicycle on the 2-core CPU, a tenth of a
#: compilation), else in a smaller compiled shape (``block_for``). The waste, not the call's size: a gains
#: cell's 256 pairs re-running 16 at dt/8 padded to 256 cost 74 M trajectory-steps, 15 of its 56 s
OWN_SHAPE_WASTE = 2**21


def traced_parts(pairs: int, steps: int) -> tuple[bool, bool]:
    """``(scalars traced, steps traced)`` for a call of ``pairs`` pairs over ``steps`` steps: at most
    ``SMALL_CALL_STEPS`` and ``SHARED_CALL_STEPS`` trajectory-steps."""
    return pairs * steps <= SMALL_CALL_STEPS, pairs * steps <= SHARED_CALL_STEPS


def rerun_shapes(total: int) -> list[int]:
    """The compiled shapes of the re-runs of a call of ``total`` pairs, largest first: its chunk
    ``min(total, RERUN_CHUNK)``, then each ``1/BLOCK_RATIO`` of the last (rounded up to a multiple of
    ``MIN_BLOCK``) down to ``MIN_BLOCK`` (512, 128, 32, 16 for a large call)."""
    shapes = [min(total, RERUN_CHUNK)]
    while (smaller := _round_up(-(-shapes[-1] // BLOCK_RATIO), MIN_BLOCK)) < shapes[-1]:
        shapes.append(smaller)
    return shapes


def block_for(count: int, total: int) -> int:
    """Rows of a compiled re-run of ``count`` of a call's ``total`` pairs.

    The smallest of :func:`rerun_shapes` that holds ``count`` (at most four times the rows needed);
    beyond the chunk, whole chunks (run a chunk at a time: :func:`rerun_chunk`). So every re-run of a
    sweep, at any step and of any size, runs in those few compiled shapes (a compilation costs as much
    as thousands of trajectories at dt/2).
    """
    shapes = rerun_shapes(total)
    if count > shapes[0]:
        return _round_up(count, shapes[0])
    return min(shape for shape in shapes if shape >= count)


def rerun_chunk(chunk_size: int) -> int:
    """Pairs per compiled call of a re-run (``block_for``'s chunks), for ``simulate``'s ``chunk_size``."""
    return min(chunk_size, RERUN_CHUNK)


def run_rows(run, plan, pair_param, pair_state, rows, block):
    """The metrics of the pairs ``rows`` (indices into ``pair_param``/``pair_state``) re-run at ``plan``.

    The rows are padded (wrapped) to ``block`` pairs, so that re-runs of varying size compile few
    shapes; ``run(plan, pairs=..., report=None)`` is ``simulate``'s runner (a small call's pads them
    further, to its own shape: ``OWN_SHAPE_WASTE``). Returns the metrics of ``rows`` only, as numpy arrays.
    """
    padded = np.resize(rows, block)
    fine = run(plan, pairs=(pair_param[padded], pair_state[padded]), report=None)
    return jax.tree.map(lambda field: np.asarray(field)[: rows.size], fine)
