"""Shared fixtures: a seeded random generator and the plain-numpy signed power used by the
independent transcriptions of the paper's formulas."""

import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(20240611)


def np_spow(x, a):
    """{x}^a = sign(x)|x|^a in plain numpy (``\\pui``), written again, not imported."""
    return np.sign(x) * np.abs(x) ** a


@pytest.fixture
def sp():
    return np_spow
