"""Sampling until the confidence asked for: random initial conditions drawn in batches per parameter
point until the Wilson 95 % interval of the basin fraction is as narrow as ``[measures]
basin_halfwidth``, or the count of ``[initial_conditions]`` is reached.

Every point draws the same stream of states (``initial_conditions.rows``: batch b is rows
b·B … (b+1)·B - 1 of the seeded sample), so a point's result depends only on the seed and the
batch size, not on chunks or workers. The dataset keeps the ``sample`` dimension of the full
count; ``sampled`` (int8) says which states a point ran, ``n_sampled`` how many; the states it did
not run hold the "not sampled" values (status -1, NaN times, converged 0, certified -1), and the
measures count only the sampled ones. Each (point, batch) is saved in ``OUT.partial/`` as it finishes.
"""

from __future__ import annotations

import numpy as np

from ...laws import LAWS
from ..measures import basin
from ..plan.fields import CERTIFY_FIELDS, FIELDS, dtype_of, encode_fields
from ..plan.layout import pad_rows
from ..plan.sweep_plan import start_time
from ..spec.sweep_spec import build_system

#: the values of a state that a point did not sample
NOT_SAMPLED = {
    "status": -1,
    "status_refined": -1,
    "certified": -1,
    "converged": 0,
    "reexcited": 0,
    "tail_spans_switch": 0,
}


def halfwidth(successes: int, trials: int) -> float:
    lower, upper = basin.wilson_interval(successes, trials)
    return float(upper - lower) / 2


def sample_point(plan, law_index: int, point: int, simulate, partial=None) -> dict:
    """The fields of one parameter point over the full ``sample`` dimension, with ``sampled``."""
    spec = plan.spec
    law_plan = plan.laws[law_index]
    law = LAWS[law_plan.name](**{p: v[point : point + 1] for p, v in law_plan.values.items()})
    system = build_system(spec, law_plan.name)
    count = plan.initial_conditions.count
    batch = spec.sampling_batch
    fields = FIELDS + (CERTIFY_FIELDS if spec.integration.certification is not None else ())
    out = {f: np.full(count, NOT_SAMPLED.get(f, np.nan), dtype=dtype_of(f)) for f in fields}
    sampled = np.zeros(count, np.int8)
    converged = trials = 0
    for number, start in enumerate(range(0, count, batch)):
        stop = min(start + batch, count)
        name = f"L{law_index}_P{point:05d}_batch{number:05d}"
        identity = f"{name}:states {start}-{stop}"
        arrays = partial.load(name, identity, fields) if partial is not None else None
        if arrays is None:
            x0 = plan.initial_conditions.rows(start, stop)
            padded = pad_rows(x0, batch)
            result = simulate(system, law, padded, **plan.simulate_kwargs(**start_time(law_plan, point)))
            arrays = encode_fields({f: np.asarray(getattr(result, f)).reshape(-1)[: stop - start] for f in fields})
            if partial is not None:
                partial.save(name, identity, arrays)
        for f in fields:
            out[f][start:stop] = arrays[f]
        sampled[start:stop] = 1
        converged += int(np.sum(arrays["converged"]))
        trials += stop - start
        if halfwidth(converged, trials) <= spec.basin_halfwidth:
            break
    out["sampled"] = sampled
    return out
