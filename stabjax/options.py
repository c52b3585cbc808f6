"""Simulation options as small validated objects, and the one source of their defaults.

``simulate``, ``trajectory``, ``plan_steps``, a sweep spec's ``[integration]`` table and the
results files' attributes all take the same four objects (in the manner of diffrax's
``SaveAt`` and ``PIDController``):

- :class:`Horizon`: how long, ``t1`` or ``periods`` (of T), from the start time ``t0``;
- :class:`Step`: the fixed step, ``dt`` or ``steps_per_half_period`` or ``steps``;
- :class:`Settling`: the settling tolerance and norm, and the divergence bound;
- :class:`Certification`: the re-run at dt/2 (all trajectories or a seeded sample).

Each is an immutable ``equinox.Module`` whose bad values raise ``ValueError`` naming the
parameter when it is built. The plain keyword arguments of ``simulate`` (``t1=``, ``dt=``,
``tol=``, ``certify=``, …) are a thin layer kept for one release: :func:`resolve` turns them
into these objects, and refuses an object given together with its own keywords.
"""

from __future__ import annotations

import dataclasses
import json
import math

import equinox as eqx

from .norms import NORM_DESCRIPTIONS, NORMS

#: the integration method when none is given: ``"auto"``, the law chooses (``stabjax.integrators.registry.auto_method``)
DEFAULT_METHOD = "auto"
#: the settling norm when none is given: ρ̄ (``defrhobar``) with the law's settling weights
DEFAULT_NORM = "homogeneous"
#: the settling tolerance when none is given: None, the rule of ``stabjax.settling.default_tolerance``
DEFAULT_TOL = None
#: |x|_inf beyond this counts as divergence
DEFAULT_BLOWUP = 1e6
#: the floating-point type of the simulation
DEFAULT_DTYPE = "float64"
#: trajectories per compiled call (memory is bounded by it, independent of the number of steps)
DEFAULT_CHUNK_SIZE = 16384
#: certification: relative agreement of the settling times at dt and dt/2
DEFAULT_CERTIFY_RTOL = 0.01
#: certification: seed of the random sample of trajectories re-run at dt/2
DEFAULT_SEED = 0
#: certification: the finest step a trajectory is re-run at is dt/2**levels (``Certification.levels``)
DEFAULT_CERTIFY_LEVELS = 3
#: the most levels a certification may ask for (dt/2**6: 64 times the steps)
MAX_CERTIFY_LEVELS = 6


def _number(value):
    """``float(value)`` where it has one, else ``value`` itself (``__check_init__`` then names it)."""
    if value is None or isinstance(value, bool):
        return value
    try:
        return float(value)
    except (TypeError, ValueError):
        return value


def _whole(value):
    """``int(value)`` where ``value`` is a whole number, else ``value`` itself."""
    number = _number(value)
    if isinstance(number, float) and math.isfinite(number) and number == int(number):
        return int(number)
    return number


def _check_positive(name: str, value) -> None:
    if value is not None and not (isinstance(value, float) and value > 0 and math.isfinite(value)):
        raise ValueError(f"{name} must be a finite positive number, got {value}")


def _check_whole(name: str, value, low: int) -> None:
    if value is None:
        return
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise ValueError(f"{name} must be a positive whole number, got {value}")
    if value < low:
        raise ValueError(f"{name} must be >= {low}, got {value}")


def start_time_attrs(t0: float) -> dict:
    """The results-file attributes of a start time (none for t0 = 0)."""
    return {"t0": t0, "settling_time_origin": "durations from t0"} if t0 else {}


class Horizon(eqx.Module):
    """How long to integrate: ``t1`` or ``periods``, from the start time ``t0``.

    Args:
        t1: the end time (autonomous laws: the duration; periodic laws: a multiple of T/2 and later than t0).
        periods: the duration in periods T of a periodic law (a multiple of 1/2), counted from t0.
        t0: the start time (default 0), on the step grid; settling times are durations from it.
        max_periods: periodic laws: the trajectories still descending near tol at the horizon are run on
            to this many periods from t0 (a multiple of 1/2, at least the horizon; None: no continuation).
    """

    t1: float | None = eqx.field(default=None, converter=_number, static=True)
    periods: float | None = eqx.field(default=None, converter=_number, static=True)
    t0: float = eqx.field(default=0.0, converter=_number, static=True)
    max_periods: float | None = eqx.field(default=None, converter=_number, static=True)

    def __check_init__(self):
        if self.t1 is not None and self.periods is not None:
            raise ValueError("give t1 or periods, not both")
        if self.t1 is None and self.periods is None:
            raise ValueError("Horizon needs t1 (the end time) or periods (of T)")
        _check_positive("t1", self.t1)
        _check_positive("periods", self.periods)
        if not (isinstance(self.t0, float) and math.isfinite(self.t0) and self.t0 >= 0):
            raise ValueError(f"t0 must be a finite time >= 0, got {self.t0}")
        if self.max_periods is not None:
            _check_positive("max_periods", self.max_periods)
            if 2 * self.max_periods != int(2 * self.max_periods):
                raise ValueError(f"max_periods must be a multiple of 1/2 (whole half periods), got {self.max_periods}")
            if self.periods is not None and self.max_periods < self.periods:
                raise ValueError(f"max_periods = {self.max_periods:g} must be at least periods = {self.periods:g}")

    @classmethod
    def from_keywords(cls, t1=None, periods=None, t0=None) -> Horizon | None:
        """The horizon of the plain keywords, or None when neither t1 nor periods is given."""
        if t1 is None and periods is None:
            return None
        return cls(t1=t1, periods=periods, t0=0.0 if t0 is None else t0)

    def starting_at(self, t0) -> Horizon:
        """The same horizon from another start time."""
        return dataclasses.replace(self, t0=t0)

    def attrs(self) -> dict:
        """Results-file attributes."""
        horizon = f"{self.periods:g} periods" if self.periods is not None else f"t1 = {self.t1:g} s"
        continued = {} if self.max_periods is None else {"max_periods": self.max_periods}
        return {"horizon": horizon, **continued, **start_time_attrs(self.t0)}


class Step(eqx.Module):
    """The fixed step: exactly one of ``dt``, ``steps_per_half_period`` and ``steps``.

    Args:
        dt: the step size; it must divide the horizon (and T/2 for periodic laws).
        steps_per_half_period: periodic laws: steps in each half period (dt = T/(2·this) follows a batch of T).
        steps: the total number of steps over the horizon.
    """

    dt: float | None = eqx.field(default=None, converter=_number, static=True)
    steps_per_half_period: int | None = eqx.field(default=None, converter=_whole, static=True)
    steps: int | None = eqx.field(default=None, converter=_whole, static=True)

    def __check_init__(self):
        given = [name for name in ("dt", "steps_per_half_period", "steps") if getattr(self, name) is not None]
        if len(given) != 1:
            raise ValueError(f"give exactly one of dt, steps_per_half_period and steps, got {given or 'none'}")
        _check_positive("dt", self.dt)
        _check_whole("steps_per_half_period", self.steps_per_half_period, low=2)
        _check_whole("steps", self.steps, low=2)

    @classmethod
    def from_keywords(cls, dt=None, steps_per_half_period=None, steps=None) -> Step | None:
        """The step of the plain keywords, or None when none is given."""
        if dt is None and steps_per_half_period is None and steps is None:
            return None
        return cls(dt=dt, steps_per_half_period=steps_per_half_period, steps=steps)

    def attrs(self) -> dict:
        """Results-file attributes: the step as given."""
        keys = ("steps_per_half_period", "dt", "steps")
        return {name: getattr(self, name) for name in keys if getattr(self, name) is not None}


class Settling(eqx.Module):
    """When a trajectory has settled, and when it has diverged.

    Args:
        tol: the settling tolerance in the settling norm; None (default): ``stabjax.settling.default_tolerance``,
            ``DEFAULT_TOLS`` for the dtype and norm, raised to 10 × the a priori residual of the step
            where the scheme leaves an explicit floor.
        norm: ``"homogeneous"``: ρ̄(x) = Σ|x_i|^{1/r_i} (``defrhobar``) with ``law.settling_weights()``;
            ``"max"``: |x|_inf.
        blowup: |x|_inf beyond this counts as divergence.
    """

    tol: float | None = eqx.field(default=DEFAULT_TOL, converter=_number, static=True)
    norm: str = eqx.field(default=DEFAULT_NORM, static=True)
    blowup: float = eqx.field(default=DEFAULT_BLOWUP, converter=_number, static=True)

    def __check_init__(self):
        _check_positive("tol", self.tol)
        if self.norm not in NORMS:
            raise ValueError(f"norm must be one of {NORMS}, got {self.norm!r}")
        if not (isinstance(self.blowup, float) and self.blowup > 0 and math.isfinite(self.blowup)):
            raise ValueError(f"blowup must be a finite positive bound on |x|_inf, got {self.blowup!r}")

    @classmethod
    def from_keywords(cls, tol=None, norm=None, blowup=None) -> Settling:
        given = {"tol": tol, "norm": norm, "blowup": blowup}
        return cls(**{name: value for name, value in given.items() if value is not None})

    def with_tol(self, tol) -> Settling:
        """The same options with the tolerance resolved."""
        return dataclasses.replace(self, tol=tol)

    def attrs(self) -> dict:
        """Results-file attributes (the tolerance once resolved)."""
        return {**({"tol": self.tol} if self.tol is not None else {}), "norm": NORM_DESCRIPTIONS[self.norm]}


class Certification(eqx.Module):
    """Re-run trajectories at dt/2, and those that disagree at dt/4, dt/8, …, and report whether they agree.

    Args:
        sample: None (default): every trajectory; n: a seeded random sample of n initial states,
            the same states at every parameter point (``certify.certified_states``).
        rtol: the settling times of a pair of runs agree within this fraction (or half the coarser step).
        seed: the seed of the sample.
        levels: the finest re-run is at dt/2**levels: a trajectory whose pair (dt/2**(L-1), dt/2**L)
            does not agree is re-run at dt/2**(L+1) while L < levels (1: the dt/2 run alone).
        population, offset: the call's states are the indices ``offset, offset + 1, …`` of a set
            of ``population`` states that the sample is drawn from (default None: the call's own
            states), so that calls on parts of one set check the states one call would.
    """

    sample: int | None = eqx.field(default=None, converter=_whole, static=True)
    rtol: float = eqx.field(default=DEFAULT_CERTIFY_RTOL, converter=_number, static=True)
    seed: int = eqx.field(default=DEFAULT_SEED, converter=_whole, static=True)
    population: int | None = eqx.field(default=None, converter=_whole, static=True)
    offset: int = eqx.field(default=0, converter=_whole, static=True)
    levels: int = eqx.field(default=DEFAULT_CERTIFY_LEVELS, converter=_whole, static=True)

    def __check_init__(self):
        if self.sample is not None and not _is_count(self.sample, low=1):
            raise ValueError(f"sample must be None (every trajectory) or a positive sample size, got {self.sample!r}")
        _check_positive("rtol", self.rtol)
        if not _is_count(self.seed, low=0):
            raise ValueError(f"seed must be a whole number >= 0, got {self.seed!r}")
        if self.population is not None and not _is_count(self.population, low=1):
            raise ValueError(f"population must be None or a positive number of states, got {self.population!r}")
        if not _is_count(self.offset, low=0):
            raise ValueError(f"offset must be a whole number >= 0, got {self.offset!r}")
        if not (_is_count(self.levels, low=1) and self.levels <= MAX_CERTIFY_LEVELS):
            raise ValueError(f"levels must be a whole number from 1 to {MAX_CERTIFY_LEVELS}, got {self.levels!r}")

    def for_states(self, offset: int, population: int) -> Certification:
        """This certification for a call on the states ``offset, …`` of a set of ``population``."""
        if self.sample is None:
            return self
        return dataclasses.replace(self, population=population, offset=offset)

    @classmethod
    def from_keywords(cls, certify=None, certify_rtol=None, seed=None, certify_levels=None) -> Certification | None:
        """``certify=True``: every trajectory; an int: a sample of that many; False or None: no certification."""
        if certify is None or certify is False:
            return None
        if not (certify is True or _is_count(_whole(certify), low=1)):
            raise ValueError(f"certify must be True, False or a positive sample size, got {certify!r}")
        given = {"rtol": certify_rtol, "seed": seed, "levels": certify_levels}
        sample = None if certify is True else _whole(certify)
        return cls(sample=sample, **{name: value for name, value in given.items() if value is not None})

    @property
    def certify(self):
        """The plain keyword's value: True (every trajectory) or the sample size."""
        return True if self.sample is None else self.sample

    def attrs(self) -> dict:
        """Results-file attributes."""
        return {"certify": json.dumps(self.certify), "certify_levels": self.levels}


def certification_attrs(certification: Certification | None) -> dict:
    """Results-file attributes of a certification, or of none."""
    return certification.attrs() if certification is not None else {"certify": json.dumps(False)}


def _is_count(value, low: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= low


#: each option object's plain keywords, in the order its ``from_keywords`` takes them
KEYWORDS = {
    Horizon: ("t1", "periods", "t0"),
    Step: ("dt", "steps_per_half_period", "steps"),
    Settling: ("tol", "norm", "blowup"),
    Certification: ("certify", "certify_rtol", "seed"),
}


def resolve(cls, value, **keywords):
    """The option object of one group: ``value`` itself, or the one its plain keywords describe.

    Args:
        cls: :class:`Horizon`, :class:`Step`, :class:`Settling` or :class:`Certification`.
        value: an instance of ``cls``, or None.
        keywords: that group's plain keywords (``KEYWORDS[cls]``); None means not given.

    Returns:
        ``value``, or ``cls.from_keywords(**keywords)`` (None for a horizon, step or certification not given).

    Raises:
        ValueError: ``value`` is not a ``cls``, or is given together with any of its plain keywords.
    """
    name = cls.__name__.lower()
    if value is None:
        return cls.from_keywords(**keywords)
    if not isinstance(value, cls):
        raise ValueError(f"{name} must be a stabjax.{cls.__name__}, got {type(value).__name__}")
    given = [key for key, item in keywords.items() if item is not None]
    if given:
        raise ValueError(
            f"{name}= is given together with its keyword(s) {', '.join(given)}: give the {cls.__name__} alone"
        )
    return value
