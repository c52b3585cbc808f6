"""How many times the simulator's compiled functions were compiled in this process.

A compiled function calls :func:`count_compilation` from its traced body: that body runs only
when ``jit`` traces it for a new static configuration or new argument shapes, i.e. when it
compiles. Tests and benchmarks read :func:`compile_count` (like ``functools.lru_cache``'s
``cache_info``) to check that, e.g., sweeping a batched T does not recompile.
"""

from __future__ import annotations

import collections

#: the compiled functions that count themselves
COUNTED = ("simulate_batch", "reference_batch")

_counts: collections.Counter = collections.Counter()


def count_compilation(name: str) -> None:
    """Record one compilation of ``name`` (called at trace time only)."""
    _counts[name] += 1


def compile_count(name: str | None = None) -> int:
    """How many times a compiled function of the simulator was traced, i.e. compiled, so far.

    Args:
        name: one of ``COUNTED`` (``"simulate_batch"``: the fixed-step batch,
            ``"reference_batch"``: the adaptive reference); ``None`` for their sum.

    Returns:
        The number of compilations in this process (``lowered_batch`` counts too: it traces).
    """
    if name is None:
        return sum(_counts[counted] for counted in COUNTED)
    if name not in COUNTED:
        raise ValueError(f"name must be one of {COUNTED} or None, got {name!r}")
    return _counts[name]
