"""Shared fixtures: a seeded random generator and the plain-numpy signed power used by the
independent transcriptions of the paper's formulas. The suite runs configured as a library
user would (``stabjax.configure()``: float64, one CPU device per core), once, before any test."""

import numpy as np
import pytest

import stabjax

stabjax.configure()


@pytest.fixture
def rng():
    return np.random.default_rng(20240611)


def np_spow(x, a):
    """{x}^a = sign(x)|x|^a in plain numpy (``\\pui``), written again, not imported."""
    return np.sign(x) * np.abs(x) ** a


@pytest.fixture
def sp():
    return np_spow
