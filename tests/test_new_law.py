"""A new law is one new module: defined in a temporary module, it is found in ``LAWS``, in a
spec, in ``stabjax audit`` and in a results file, with the metadata its class carries."""

import importlib
import sys
import textwrap

import numpy as np
import pytest
from click.testing import CliRunner

import stabjax
from stabjax.cli import main
from stabjax.laws import LAWS
from stabjax.sweep import load_spec, open_result

LAW_MODULE = '''
"""u = -2k{x}^{1+κ}/2 written differently: a law outside the package, for the registry test."""
import equinox as eqx

from stabjax.laws.base import AutonomousLaw, PhaseHomogeneity, as_parameter
from stabjax.signed_power import spow
from stabjax.theory import TheoryReport, condition


class HalfGainIntegratorLaw(AutonomousLaw):
    kappa: object = eqx.field(converter=as_parameter)
    k: object = eqx.field(converter=as_parameter)

    law_name = "test_half_gain_integrator"
    label = "scalar check"
    theorem = "cor2"
    systems = ("integrator",)
    n_states = 1
    defaults = dict(kappa=-0.5, k=2.0)
    long_names = {"k": "twice the effective gain"}

    def feedback(self, x):
        return (-0.5 * self.k * spow(x[..., 0], 1 + self.kappa))[..., None]

    def homogeneity(self):
        return (PhaseHomogeneity((1.0,), self.kappa, "r = 1"),)

    def theory(self):
        return TheoryReport(self.theorem, self.name, (condition("k_positive", "cor2", "k", self.k, ">", "0", 0.0),))
'''

SPEC = """
law = "test_half_gain_integrator"
[parameters]
kappa = -0.5
[sweep]
k = [1.0, 4.0]
[initial_conditions]
kind = "box"
low = [-1.0]
high = [1.0]
count = 16
seed = 3
[integration]
method = "rk4"
dt = 0.005
t1 = 3.0
tol = 1e-3
"""


@pytest.fixture
def new_law(tmp_path):
    (tmp_path / "my_new_law.py").write_text(LAW_MODULE)
    sys.path.insert(0, str(tmp_path))
    try:
        yield importlib.import_module("my_new_law").HalfGainIntegratorLaw
    finally:
        sys.path.remove(str(tmp_path))
        sys.modules.pop("my_new_law", None)
        LAWS.pop("test_half_gain_integrator", None)


def test_a_law_in_a_new_module_is_found_everywhere(new_law, tmp_path):
    assert LAWS["test_half_gain_integrator"] is new_law
    assert new_law.parameter_names() == ("kappa", "k")
    assert stabjax.laws.DEFAULT_PARAMETERS["test_half_gain_integrator"] == {"kappa": -0.5, "k": 2.0}

    spec_path = tmp_path / "new.toml"
    spec_path.write_text(textwrap.dedent(SPEC))
    spec = load_spec(spec_path)
    assert spec.system_for("test_half_gain_integrator") == "integrator"

    audit = CliRunner().invoke(main, ["audit", "test_half_gain_integrator"])
    assert audit.exit_code == 0, audit.output
    assert "homogeneity audit of test_half_gain_integrator closed on integrator" in audit.output

    out = tmp_path / "new.nc"
    run = CliRunner().invoke(main, ["sweep", str(spec_path), "-o", str(out), "-q"])
    assert run.exit_code == 0, run.output
    ds = open_result(out)
    assert ds.attrs["law"] == "test_half_gain_integrator"
    assert ds["k"].attrs["long_name"] == "twice the effective gain"
    # ẋ = -(k/2){x}^{1/2} reaches 0 at 2|x0|^{1/2}/(k/2) = 4|x0|^{1/2}/k (READING.md, scalar check)
    x0 = ds["initial_state"].values[:, 0]
    exact = 4 * np.sqrt(np.abs(x0))[None, :] / ds.k.values[:, None]
    settles = (exact < 2.9) & (np.abs(x0) > 0.2)[None, :]
    assert settles.sum() >= 8
    np.testing.assert_allclose(ds["settling_time"].values[settles], exact[settles], rtol=1e-3)


def test_a_taken_law_name_is_refused():
    with pytest.raises(ValueError, match="law name 'unicycle' is taken"):

        class Other(stabjax.laws.UnicycleLaw):  # noqa: F841
            law_name = "unicycle"
