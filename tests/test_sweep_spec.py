"""Spec files: valid ones load; every kind of bad one exits 2 naming the file and the key."""

import textwrap

import numpy as np
import pytest
from click.testing import CliRunner

from stabjax.cli import main
from stabjax.sweep import SpecError, load_spec

GOOD = """
title = "small"
system = "unicycle_approx"
law = "unicycle"
[parameters]
T = 2.0
nu = 0.5
kappa1 = -0.5
l = 3
k1 = 10
k2 = 5
[sweep]
k3 = [2.5, 5, 10]
kappa2 = {start = -0.2, stop = -0.05, num = 4}
[initial_conditions]
kind = "grid"
coordinates = ["x2", "x3"]
ranges = [[-0.5, 0.5], [-0.5, 0.5]]
resolution = 5
[integration]
steps_per_half_period = 50
periods = 1
"""


def write(tmp_path, text, name="spec.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_good_spec_loads_with_ranges(tmp_path):
    spec = load_spec(write(tmp_path, GOOD))
    swept = dict(spec.swept)
    assert spec.swept_names == ("k3", "kappa2")
    np.testing.assert_allclose(swept["kappa2"], [-0.2, -0.15, -0.1, -0.05])
    assert spec.initial_conditions.resolution == (5, 5)
    assert spec.integration.settling.tol is None  # "auto"


def test_log_range(tmp_path):
    spec = load_spec(
        write(tmp_path, GOOD.replace("k3 = [2.5, 5, 10]", 'k3 = {start = 1, stop = 100, num = 3, scale = "log"}'))
    )
    np.testing.assert_allclose(dict(spec.swept)["k3"], [1.0, 10.0, 100.0])


BAD = [
    # (replace old, by new, key that must be named, words of the expectation)
    ('title = "small"', 'title = "small"\ncolour = 3', "colour", "unknown key"),
    ("resolution = 5", "resolution = 5\nspacing = 1", "initial_conditions.spacing", "unknown key"),
    ("k1 = 10", 'k1 = "ten"', "parameters.k1", "a number"),
    ("periods = 1", "periods = [1]", "integration.periods", "a number"),
    ("k2 = 5\n", "", "parameters", "k2"),
    ('kind = "grid"\n', "", "initial_conditions.kind", "missing"),
    ("[integration]\nsteps_per_half_period = 50\nperiods = 1\n", "", "integration", "missing"),
    ("kappa1 = -0.5", "kappa1 = -1.5", "parameters.kappa1", "κ1 > -1"),
    ("k3 = [2.5, 5, 10]", "k3 = [2.5, 5, 10]\nnu = [0.5, 0.9, 1.2]", "sweep.nu", "nu"),
    ("k3 = [2.5, 5, 10]", 'k3 = {start = 0, stop = 10, num = 3, scale = "log"}', "sweep.k3", "positive"),
    ("k3 = [2.5, 5, 10]", "k3 = {start = 1, stop = 10, num = 0}", "sweep.k3.num", ">= 1"),
    ("k3 = [2.5, 5, 10]", "k3 = []", "sweep.k3", "non-empty"),
    (
        "ranges = [[-0.5, 0.5], [-0.5, 0.5]]",
        "ranges = [[0.5, -0.5], [-0.5, 0.5]]",
        "initial_conditions.ranges[0]",
        "low < high",
    ),
    ('coordinates = ["x2", "x3"]', 'coordinates = ["x2", "y"]', "initial_conditions.coordinates[1]", "x1"),
    ('law = "unicycle"', 'law = "bicycle"', "law", "unicycle"),
    ('system = "unicycle_approx"', 'system = "slider"', "system", "unicycle_approx"),
    ("steps_per_half_period = 50", "steps_per_half_period = 50.5", "integration.steps_per_half_period", "integer"),
    ("steps_per_half_period = 50", "steps_per_half_period = 50\ndt = 0.01", "integration", "exactly one"),
    ("periods = 1", 'periods = 1\nnorm = "l2"', "integration.norm", "'homogeneous', 'max'"),
    ("[sweep]", "[sweep]\nT = 3", "sweep.T", "also fixed"),
    ('title = "small"', 'title = "small"\n[[', "(syntax)", "TOML"),
]


@pytest.mark.parametrize("old, new, key, expected", BAD, ids=[b[2] + ":" + b[3] for b in BAD])
def test_bad_spec_exit_2_names_file_and_key(tmp_path, old, new, key, expected):
    assert old in GOOD
    path = write(tmp_path, GOOD.replace(old, new))
    with pytest.raises(SpecError) as info:
        load_spec(path)
    assert info.value.key == key
    assert expected in info.value.message
    result = CliRunner().invoke(main, ["sweep", str(path), "-o", str(tmp_path / "out.nc")])
    assert result.exit_code == 2
    assert str(path) in result.output and key in result.output
    assert "Traceback" not in result.output
    assert not (tmp_path / "out.nc").exists()


def test_missing_file_exit_2(tmp_path):
    result = CliRunner().invoke(main, ["sweep", str(tmp_path / "nope.toml")])
    assert result.exit_code == 2 and "nope.toml" in result.output and "Traceback" not in result.output


def test_rays_need_explicit_weights_when_they_vary(tmp_path):
    # the unicycle's last-phase weights do not depend on κ2, but the first phase's do:
    # explicit weights are accepted, and bad ones are reported by key
    text = GOOD.replace(
        'kind = "grid"\ncoordinates = ["x2", "x3"]\nranges = [[-0.5, 0.5], [-0.5, 0.5]]\nresolution = 5',
        'kind = "rays"\ndirections = 3\nradii = [0.1, 0.2]\nweights = [1, 2, -1]',
    )
    with pytest.raises(SpecError) as info:
        load_spec(write(tmp_path, text))
    assert info.value.key == "initial_conditions.weights[2]"
