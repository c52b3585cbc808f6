"""Where a sweep's time goes: compiled calls, pairs, seconds and compilations by the step that made them.

    python -m benchmarks.sweep_profile sweeps/unicycle_gains.toml initial_conditions.count=256

Each compiled call of ``simulate`` (``run_pairs``) is attributed to the function that asked for it:
``simulate`` (the run at dt), ``continue_descending`` (the continuation to ``max_periods``),
``certify_pairs`` (certification at dt/2 and its escalation, with the discriminating run's pairs
riding in its dt/2 call) and ``discriminate`` (the verdict's dt/2 run of what no call ran there).
``section.key=value`` arguments override the spec (``benchmarks.sweep_walltime.override``), for the
reduced variants. Runs on the source on ``PYTHONPATH`` (an older checkout works as long as its
``stabjax.simulation.driver`` calls ``run_pairs``).
"""

from __future__ import annotations

import collections
import inspect
import sys
import tempfile
import time
from pathlib import Path

from .sweep_walltime import override

#: the frames between ``run_pairs`` and the step that asked for the call
PLUMBING = {"run", "run_rows", "timed", "<lambda>"}


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if not argv:
        raise SystemExit(__doc__)
    import stabjax

    stabjax.configure()
    from stabjax.simulation import compile_count, driver
    from stabjax.sweep import run_sweep

    text = Path(argv[0]).read_text()
    for item in argv[1:]:
        key, value = item.split("=", 1)
        section, name = key.rsplit(".", 1)
        text = override(text, section, name, value)
    stats = collections.defaultdict(lambda: [0, 0, 0.0, 0])  # calls, pairs, seconds, compilations
    original = driver.run_pairs

    def timed(chunk_fn, params_flat, x0, pair_param, pair_state, *rest):
        caller = next((f.function for f in inspect.stack()[1:10] if f.function not in PLUMBING), "?")
        compiled, start = compile_count(), time.perf_counter()
        out = original(chunk_fn, params_flat, x0, pair_param, pair_state, *rest)
        entry = stats[caller]
        entry[0] += 1
        entry[1] += pair_param.size
        entry[2] += time.perf_counter() - start
        entry[3] += compile_count() - compiled
        return out

    driver.run_pairs = timed
    with tempfile.TemporaryDirectory() as work:
        spec = Path(work) / Path(argv[0]).name
        spec.write_text(text)
        start = time.perf_counter()
        run_sweep(spec)
        wall = time.perf_counter() - start
    print(f"{argv[0]} {' '.join(argv[1:])}: {wall:.1f} s, {compile_count()} compilations")
    for caller, (calls, pairs, seconds, compiled) in stats.items():
        print(f"  {caller:20s} {calls:5d} calls {pairs:8d} pairs {seconds:8.1f} s {compiled:3d} compilations")


if __name__ == "__main__":
    main()
