"""Independent implementations of the benchmark workload (``benchmarks.workload``).

Each module exposes ``run(workload, x0) -> Metrics`` (the settling metric computed on the
fly) and a short ``DESCRIPTION``; none imports stabjax, so they check it independently.
"""
