"""Throughput benchmark of stabjax against numpy, numba, scipy and diffrax (see README.md)."""
