"""Option objects (Horizon, Step, Settling, Certification): validation, the keyword layer, one source of defaults."""

import dataclasses
import inspect
import re
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

import stabjax
from stabjax import Certification, Horizon, Settling, Step, laws, options, systems
from stabjax.norms import NORM_DESCRIPTIONS
from stabjax.simulation import plan_steps
from stabjax.sweep import load_spec

UNICYCLE = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3.0, k1=10.0, k2=5.0, k3=5.0)


@pytest.mark.parametrize(
    "build, named",
    [
        (lambda: Horizon(t1=-1.0), "t1 must be a finite positive number"),
        (lambda: Horizon(t1="soon"), "t1 must be a finite positive number"),
        (lambda: Horizon(periods=0), "periods must be a finite positive number"),
        (lambda: Horizon(t1=2.0, periods=1), "give t1 or periods, not both"),
        (lambda: Horizon(), "Horizon needs t1"),
        (lambda: Horizon(periods=1, t0=-0.5), "t0 must be a finite time >= 0"),
        (lambda: Horizon(periods=1, t0=float("inf")), "t0 must be a finite time >= 0"),
        (lambda: Step(), "exactly one of dt, steps_per_half_period and steps"),
        (lambda: Step(dt=0.1, steps=10), "exactly one of dt, steps_per_half_period and steps"),
        (lambda: Step(dt=float("nan")), "dt must be a finite positive number"),
        (lambda: Step(steps=2.5), "steps must be a positive whole number"),
        (lambda: Step(steps=1), "steps must be >= 2"),
        (lambda: Step(steps_per_half_period=1), "steps_per_half_period must be >= 2"),
        (lambda: Settling(tol=0.0), "tol must be a finite positive number"),
        (lambda: Settling(norm="l2"), "norm must be one of"),
        (lambda: Settling(blowup=float("inf")), "blowup must be a finite positive bound"),
        (lambda: Certification(sample=0), "sample must be None"),
        (lambda: Certification(sample=True), "sample must be None"),
        (lambda: Certification(rtol=-0.1), "rtol must be a finite positive number"),
        (lambda: Certification(seed=-1), "seed must be a whole number"),
        (lambda: Certification(seed=1.5), "seed must be a whole number"),
        (lambda: Certification.from_keywords(certify=-3), "certify must be True, False or a positive sample size"),
    ],
)
def test_a_bad_value_names_the_parameter_at_construction(build, named):
    with pytest.raises(ValueError, match=named):
        build()


def test_objects_are_immutable_and_normalise_their_values():
    horizon = Horizon(periods=np.float64(2), t0=np.int64(1))
    assert (horizon.periods, horizon.t0) == (2.0, 1.0) and type(horizon.t0) is float
    assert Step(steps_per_half_period=np.float64(50.0)).steps_per_half_period == 50
    assert Certification(sample=np.int64(5)).certify == 5 and Certification().certify is True
    with pytest.raises(dataclasses.FrozenInstanceError):
        horizon.t0 = 0.0
    assert horizon.starting_at(0.5) == Horizon(periods=2, t0=0.5)
    assert Settling().with_tol(1e-4) == Settling(tol=1e-4)


def test_attributes_of_each_object():
    assert Horizon(periods=1.5).attrs() == {"horizon": "1.5 periods"}
    assert Horizon(t1=8.0, t0=0.5).attrs() == {
        "horizon": "t1 = 8 s",
        "t0": 0.5,
        "settling_time_origin": "durations from t0",
    }
    assert Step(steps_per_half_period=50).attrs() == {"steps_per_half_period": 50}
    assert Settling(norm="max").attrs() == {"norm": NORM_DESCRIPTIONS["max"]}
    assert Settling(tol=1e-4).attrs()["tol"] == 1e-4
    assert Certification(sample=256).attrs() == {"certify": "256", "certify_levels": options.DEFAULT_CERTIFY_LEVELS}
    assert Certification(levels=1).attrs() == {"certify": "true", "certify_levels": 1}


@pytest.fixture(scope="module")
def unicycle_runs():
    """The same run through the plain keywords and through the objects (one compilation: same static plan)."""
    law = laws.unicycle(**UNICYCLE)
    x0 = np.random.default_rng(3).uniform(-0.1, 0.1, size=(6, 3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        by_keywords = stabjax.simulate(
            systems.unicycle(),
            law,
            x0,
            periods=1,
            steps_per_half_period=50,
            t0=0.5,
            tol=1e-4,
            norm="max",
            blowup=1e3,
            certify=3,
            certify_rtol=0.02,
            seed=7,
        )
        by_objects = stabjax.simulate(
            systems.unicycle(),
            law,
            x0,
            horizon=Horizon(periods=1, t0=0.5),
            step=Step(steps_per_half_period=50),
            settling=Settling(tol=1e-4, norm="max", blowup=1e3),
            certification=Certification(sample=3, rtol=0.02, seed=7),
        )
    return law, x0, by_keywords, by_objects


def test_keywords_and_objects_give_identical_results(unicycle_runs):
    law, x0, by_keywords, by_objects = unicycle_runs
    assert np.sum(by_keywords.certified >= 0) == 3  # the sample size reached the certification
    for name, value in by_keywords.to_dict().items():
        other = getattr(by_objects, name)
        if isinstance(value, np.ndarray):
            assert value.dtype == other.dtype and np.array_equal(value, other, equal_nan=True), name
        else:
            assert value == other, name
    assert by_keywords.attrs() == by_objects.attrs() and by_objects.attrs()["t0"] == 0.5
    first = stabjax.trajectory(systems.unicycle(), law, x0[:2], periods=1, dt=0.05, blowup=1e3)
    second = stabjax.trajectory(
        systems.unicycle(), law, x0[:2], horizon=Horizon(periods=1), step=Step(dt=0.05), settling=Settling(blowup=1e3)
    )
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)
    assert plan_steps(law, periods=1.5, dt=0.01, t0=0.5) == plan_steps(law, Horizon(periods=1.5, t0=0.5), Step(dt=0.01))


def test_an_object_with_its_own_keywords_is_refused():
    law = laws.integrator_power(kappa=-0.5, k=1.0)
    system, x0 = systems.integrator(), [[1.0]]
    horizon, step = Horizon(t1=1.0), Step(dt=0.1)
    mixed = [
        dict(horizon=horizon, t1=2.0, step=step),
        dict(horizon=horizon, t0=0.0, step=step),
        dict(horizon=horizon, step=step, steps=20),
        dict(horizon=horizon, step=step, settling=Settling(), tol=1e-3),
        dict(horizon=horizon, step=step, certification=Certification(), certify=True),
        dict(horizon=horizon, step=step, certification=Certification(), seed=3),
    ]
    for kwargs in mixed:
        keyword = next(k for k in kwargs if k not in ("horizon", "step", "settling", "certification"))
        with pytest.raises(ValueError, match=rf"is given together with its keyword\(s\) {keyword}"):
            stabjax.simulate(system, law, x0, **kwargs)
    with pytest.raises(ValueError, match="settling= is given together with its keyword"):
        stabjax.trajectory(system, law, x0, horizon=horizon, step=step, settling=Settling(), blowup=10.0)
    with pytest.raises(ValueError, match="horizon= is given together with its keyword"):
        plan_steps(law, horizon, step, periods=1)
    with pytest.raises(ValueError, match="horizon must be a stabjax.Horizon, got tuple"):
        stabjax.simulate(system, law, x0, horizon=(0.0, 1.0), step=step)
    with pytest.raises(ValueError, match="t0 = 0.5: trajectory starts at t0 = 0 only"):
        stabjax.trajectory(system, law, x0, horizon=Horizon(t1=1.0, t0=0.5), step=step)


def test_defaults_come_from_the_options_module(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(
        textwrap.dedent(
            """
            system = "integrator"
            law = "integrator_power"
            [parameters]
            kappa = -0.5
            k = 1.0
            [initial_conditions]
            kind = "box"
            low = [-1.0]
            high = [1.0]
            count = 4
            [integration]
            dt = 0.01
            t1 = 4.0
            """
        )
    )
    integration = load_spec(spec).integration
    assert integration.method == options.DEFAULT_METHOD and integration.dtype == options.DEFAULT_DTYPE
    assert integration.chunk_size == options.DEFAULT_CHUNK_SIZE and integration.certification is None
    assert integration.settling == Settling() and Settling().tol is options.DEFAULT_TOL
    assert (Settling().norm, Settling().blowup) == (options.DEFAULT_NORM, options.DEFAULT_BLOWUP)
    assert (Certification().rtol, Certification().seed) == (options.DEFAULT_CERTIFY_RTOL, options.DEFAULT_SEED)
    for function in (stabjax.simulate, stabjax.trajectory):
        assert inspect.signature(function).parameters["method"].default is options.DEFAULT_METHOD
    result = stabjax.simulate(systems.integrator(), laws.integrator_power(kappa=-0.5, k=1.0), [[0.5]], t1=4.0, dt=0.01)
    attrs = result.attrs()
    # the default method "auto": the law chooses, and the attributes say what it took and that it chose
    assert options.DEFAULT_METHOD == "auto" and attrs["dtype"] == options.DEFAULT_DTYPE
    assert attrs["method"] == "semi_implicit_euler" and attrs["method_choice"].startswith("auto: semi_implicit_euler")
    assert attrs["norm"] == NORM_DESCRIPTIONS[options.DEFAULT_NORM]
    # no entry point writes a default of its own (``method="rk4"``, ``get("blowup", 1e6)``): options.py does
    default = re.compile(r'[=,(]\s*("rk4"|1e6|16384|"homogeneous"|0\.01)\s*[,)\n]')
    package = Path(stabjax.__file__).parent
    sources = {path.relative_to(package).as_posix(): path.read_text() for path in package.rglob("*.py")}
    assert default.search(sources["options.py"])
    written = [name for name in ENTRY_POINTS if default.search(sources[name])]
    assert not written, written


#: the modules that take the options: none may spell a default itself
ENTRY_POINTS = (
    "simulation/driver.py",
    "simulation/record.py",
    "simulation/plan.py",
    "simulation/batch.py",
    "sweep/spec/sweep_spec.py",
    "cli/simulate.py",
)
