"""Shared fixtures: a seeded random generator and the plain-numpy signed power used by the
independent transcriptions of the paper's formulas. The suite runs configured as a library
user would (``stabjax.configure()``: float64, one CPU device per core), once, before any test.

Compiled programs are kept in a persistent compilation cache in a fresh folder of this session
(``JAX_COMPILATION_CACHE_DIR``, set before JAX is imported, so the ``stabjax`` subprocesses and
Dask workers the tests start inherit it): a CLI run or a worker that compiles what an earlier
test compiled loads it instead (the same executable, so the same numbers). The folder starts
empty each session, so no test depends on an earlier run, and ``compile_count`` is unaffected
(it counts traces, which a cache hit still makes).
"""

import os
import shutil
import tempfile

_OWN_CACHE = None
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _OWN_CACHE = tempfile.mkdtemp(prefix="stabjax-test-jax-cache-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _OWN_CACHE
    os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    os.environ["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"] = "0"

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import stabjax  # noqa: E402

stabjax.configure()


def pytest_unconfigure(config):
    """Remove the session's compilation cache, in the process that made it (xdist workers share it)."""
    if _OWN_CACHE is not None:
        shutil.rmtree(_OWN_CACHE, ignore_errors=True)


@pytest.fixture
def rng():
    return np.random.default_rng(20240611)


def np_spow(x, a):
    """{x}^a = sign(x)|x|^a in plain numpy (``\\pui``), written again, not imported."""
    return np.sign(x) * np.abs(x) ** a


@pytest.fixture
def sp():
    return np_spow
