"""A new law is one new module: defined in a temporary module, it is found in ``LAWS``, in a
spec, in ``stabjax audit`` and in a results file, with the metadata its class carries."""

import hashlib
import importlib
import re
import sys
import textwrap
import tomllib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import stabjax
from stabjax.cli import main
from stabjax.laws import LAWS
from stabjax.sweep import SpecError, load_spec, open_result, parse_spec
from stabjax.systems import SYSTEMS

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


# -- a law and a system outside stabjax, as docs/extending.md writes them ------------------
DOC = (Path(__file__).resolve().parents[1] / "docs" / "extending.md").read_text()
DOC_MODULE = re.search(r"```python\n# my_laws.py\n(.*?)```", DOC, re.S).group(1)
DOC_SPEC = re.search(r'```toml\n(law = "my_laws:PowerLaw".*?)```', DOC, re.S).group(1)

ENTRY_POINTS = """\
[stabjax.laws]
power = my_laws:PowerLaw

[stabjax.systems]
gain_two_integrator = my_laws:GainTwoIntegrator
"""


@pytest.fixture
def my_laws(tmp_path):
    """``my_laws`` importable from a temporary folder that also holds an installed distribution's
    ``entry_points.txt`` declaring its law and system under the docs' short names."""
    folder = tmp_path / "site"
    (folder / "my_laws_dist-1.0.dist-info").mkdir(parents=True)
    (folder / "my_laws.py").write_text(DOC_MODULE)
    (folder / "my_laws_dist-1.0.dist-info" / "METADATA").write_text("Name: my-laws-dist\nVersion: 1.0\n")
    (folder / "my_laws_dist-1.0.dist-info" / "entry_points.txt").write_text(ENTRY_POINTS)
    sys.path.insert(0, str(folder))
    try:
        yield importlib.import_module("my_laws")
    finally:
        sys.path.remove(str(folder))
        sys.modules.pop("my_laws", None)
        for name in ("my_laws:PowerLaw", "power", "my_laws:NotALaw"):
            LAWS.unregister(name)
        for name in ("my_laws:GainTwoIntegrator", "gain_two_integrator"):
            SYSTEMS.unregister(name)


def _sweep_matches_exact_times(tmp_path, spec_text, module):
    spec_path = tmp_path / "mine.toml"
    spec_path.write_text(spec_text)
    out = tmp_path / "mine.nc"
    run = CliRunner().invoke(main, ["sweep", str(spec_path), "-o", str(out), "-q"])
    assert run.exit_code == 0, run.output
    ds = open_result(out)
    # ẋ = 2u = -2k{x}^{1/2} reaches 0 at |x0|^{1/2}/(2·0.5·k) = |x0|^{1/2}/k (READING.md, scalar check)
    x0 = ds["initial_state"].values[:, 0]
    exact = np.sqrt(np.abs(x0))[None, :] / ds.k.values[:, None]
    settles = (exact < 4.9) & (np.abs(x0) > 0.2)[None, :]
    assert settles.sum() >= 20
    np.testing.assert_allclose(ds["settling_time"].values[settles], exact[settles], rtol=1e-3)
    assert ds.attrs["law_source"] == "my_laws:PowerLaw"
    assert ds.attrs["law_digest"] == hashlib.sha256(Path(module.__file__).read_text().encode()).hexdigest()
    return ds


def test_the_documented_law_sweeps_by_import_path(my_laws, tmp_path):
    law = my_laws.PowerLaw(kappa=-0.5, k=2)
    assert law.parameter_names() == ("kappa", "k")  # plain annotations became parameters
    assert law.k.dtype == np.float64 and law.n_states == 1 and law.name == "my_laws:PowerLaw"
    assert law.theory().holds is True and law.theory().conditions == ()
    ds = _sweep_matches_exact_times(tmp_path, DOC_SPEC, my_laws)
    assert ds.attrs["law"] == "my_laws:PowerLaw" and ds.attrs["system"] == "my_laws:GainTwoIntegrator"


def test_the_documented_law_sweeps_through_its_entry_point(my_laws, tmp_path):
    spec = DOC_SPEC.replace('"my_laws:PowerLaw"', '"power"').replace(
        '"my_laws:GainTwoIntegrator"', '"gain_two_integrator"'
    )
    assert 'law = "power"' in spec and 'system = "gain_two_integrator"' in spec
    ds = _sweep_matches_exact_times(tmp_path, spec, my_laws)
    assert ds.attrs["law"] == "power"
    assert LAWS["power"] is my_laws.PowerLaw and "power" in LAWS.available()


def test_simulate_and_audit_name_them_by_import_path(my_laws):
    simulated = CliRunner().invoke(
        main,
        ["simulate", "my_laws:PowerLaw", "--system", "my_laws:GainTwoIntegrator"]
        + ["--param", "kappa=-0.5", "--param", "k=1", "--x0", "0.25", "--t1", "2", "--dt", "0.001"],
    )
    assert simulated.exit_code == 0, simulated.output
    row = simulated.output.strip().splitlines()[-1].split()
    # T = 0.25^{1/2}/1; method "auto" takes semi-implicit Euler ({x}^{1/2} is not Lipschitz at 0), first
    # order at the arrival: measured 0.506, 6 h late, inside its error bar of 0.008
    assert "semi_implicit_euler (auto)" in simulated.output
    assert row[-2] == "settled" and float(row[-1]) == pytest.approx(0.5, abs=0.01)
    audited = CliRunner().invoke(
        main, ["audit", "my_laws:PowerLaw", "my_laws:GainTwoIntegrator", "-p", "kappa=-0.5", "-p", "k=1"]
    )
    assert audited.exit_code == 0, audited.output
    assert "my_laws:PowerLaw closed on my_laws:GainTwoIntegrator" in audited.output


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("law", "no_such_module:PowerLaw", "no module named 'no_such_module'"),
        ("law", "my_laws:PowerLow", "module 'my_laws' has no attribute 'PowerLow'"),
        ("law", "my_laws:GainTwoIntegrator", "is not a subclass of stabjax.laws.base.FeedbackLaw"),
        ("law", "my_laws:", "is not an import path"),
        ("law", "no_such_law", "unknown law 'no_such_law'"),
        ("system", "my_laws:PowerLaw", "is not a subclass of stabjax.systems.ControlSystem"),
        ("system", "no_such_module:System", "no module named 'no_such_module'"),
    ],
)
def test_a_bad_name_is_an_error_naming_the_spec_key(my_laws, key, value, message):
    raw = tomllib.loads(DOC_SPEC)
    raw[key] = value
    with pytest.raises(SpecError) as caught:
        parse_spec(raw, source="mine.toml")
    assert f"mine.toml: {key}:" in str(caught.value)
    assert message in str(caught.value)


def test_a_bad_name_on_the_command_line_exits_2(my_laws):
    for args in (
        ["simulate", "no_such_module:Law", "--x0", "0.1", "--t1", "1"],
        [
            "simulate",
            "my_laws:PowerLaw",
            "--system",
            "my_laws:Nope",
            "--param",
            "kappa=-0.5",
            "--param",
            "k=1",
            "--x0",
            "0.1",
        ],
        ["audit", "my_laws:PowerLow"],
    ):
        result = CliRunner().invoke(main, args)
        assert result.exit_code == 2, (args, result.output)
        assert "Traceback" not in result.output and ("no module" in result.output or "no attribute" in result.output)


def test_what_a_law_or_system_must_define_is_abstract():
    class NoHomogeneity(stabjax.laws.AutonomousLaw):
        k: float

        def feedback(self, x):
            return -self.k * x

    with pytest.raises(TypeError, match="homogeneity"):
        NoHomogeneity(k=1.0)

    class NoField(stabjax.systems.ControlSystem):
        state_names = ("x",)
        control_names = ("u",)

    with pytest.raises(TypeError, match="__call__"):
        NoField()


def test_a_taken_system_name_is_refused():
    with pytest.raises(ValueError, match=r"system name 'unicycle' is taken by stabjax\.systems\.Unicycle"):

        class Other(stabjax.systems.Unicycle):  # noqa: F841
            system_name = "unicycle"
