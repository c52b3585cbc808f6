"""The ``[integration]`` table of a sweep spec: the option objects ``simulate`` takes."""

from __future__ import annotations

import dataclasses

from ...integrators.registry import METHOD_CHOICES
from ...norms import NORMS
from ...options import (
    DEFAULT_BLOWUP,
    DEFAULT_CHUNK_SIZE,
    DEFAULT_DTYPE,
    DEFAULT_METHOD,
    DEFAULT_NORM,
    MAX_CERTIFY_LEVELS,
    Certification,
    Horizon,
    Settling,
    Step,
)
from ...settling import DTYPES


@dataclasses.dataclass(frozen=True)
class IntegrationSpec:
    """Validated ``[integration]`` table: the option objects ``simulate`` takes."""

    horizon: Horizon
    step: Step
    method: str = DEFAULT_METHOD
    settling: Settling = dataclasses.field(default_factory=Settling)  # tol None: resolved once per sweep
    certification: Certification | None = None
    dtype: str = DEFAULT_DTYPE
    chunk_size: int = DEFAULT_CHUNK_SIZE
    implicit: str = "actuated"  # semi_implicit_euler: its implicit components ("actuated" or "declared")

    def simulate_kwargs(self) -> dict:
        """Keyword arguments for ``stabjax.simulate``: the method and the option objects."""
        method = self.method
        if self.implicit != "actuated":
            from ...integrators.semi_implicit import SemiImplicitEuler

            method = SemiImplicitEuler(components=self.implicit)
        return {
            "horizon": self.horizon,
            "step": self.step,
            "method": method,
            "settling": self.settling,
            "certification": self.certification,
            "dtype": self.dtype,
        }


#: ``integration.implicit``: the semi-implicit scheme's components (``SemiImplicitEuler.components``)
IMPLICIT_CHOICES = ("actuated", "declared")


def parse_integration(check, table) -> IntegrationSpec:
    table = check.table("integration", table)
    check.keys(
        "integration",
        table,
        optional=(
            "method",
            "steps_per_half_period",
            "dt",
            "steps",
            "periods",
            "t1",
            "tol",
            "norm",
            "certify",
            "dtype",
            "chunk_size",
            "blowup",
            "t0",
            "implicit",
            "certify_levels",
            "max_periods",
        ),
    )
    key = "integration"
    step_keys = [k for k in ("steps_per_half_period", "dt", "steps") if k in table]
    if len(step_keys) != 1:
        check.fail(key, f"exactly one of steps_per_half_period, dt, steps; got {step_keys or 'none'}")
    horizon_keys = [k for k in ("periods", "t1") if k in table]
    if len(horizon_keys) != 1:
        check.fail(key, f"exactly one of periods, t1; got {horizon_keys or 'none'}")
    method = table.get("method", DEFAULT_METHOD)
    check.choice(f"{key}.method", method, METHOD_CHOICES)
    implicit = table.get("implicit", "actuated")
    check.choice(f"{key}.implicit", implicit, IMPLICIT_CHOICES)
    if "implicit" in table and method != "semi_implicit_euler":
        check.fail(f"{key}.implicit", f'applies to method = "semi_implicit_euler" only, not {method!r}')
    dtype = table.get("dtype", DEFAULT_DTYPE)
    check.choice(f"{key}.dtype", dtype, DTYPES)
    norm = table.get("norm", DEFAULT_NORM)
    check.choice(f"{key}.norm", norm, NORMS)
    certify = table.get("certify", False)
    if not isinstance(certify, bool):
        certify = check.integer(f"{key}.certify", certify, low=1, what="true, false or a sample size >= 1")
    levels = None
    if "certify_levels" in table:
        if certify is False:
            check.fail(f"{key}.certify_levels", "certify = true or a sample size: certify_levels refines its re-runs")
        levels = check.integer(f"{key}.certify_levels", table["certify_levels"], low=1)
        if levels > MAX_CERTIFY_LEVELS:
            check.fail(f"{key}.certify_levels", f"at most {MAX_CERTIFY_LEVELS}, got {levels}")
    max_periods = None
    if "max_periods" in table:
        if "periods" not in table:
            check.fail(f"{key}.max_periods", "periods = …: max_periods runs a periodic law on beyond them")
        periods = check.number(f"{key}.periods", table["periods"], low=0.0, closed=False)
        max_periods = check.number(f"{key}.max_periods", table["max_periods"], low=periods)
        if 2 * max_periods != int(2 * max_periods):
            check.fail(f"{key}.max_periods", f"a multiple of 1/2 (whole half periods), got {max_periods}")

    def opt_int(name):  # a step count: at least two (Step)
        return check.integer(f"{key}.{name}", table[name], low=2) if name in table else None

    def opt_pos(name):
        return check.number(f"{key}.{name}", table[name], low=0.0, closed=False) if name in table else None

    return IntegrationSpec(
        horizon=Horizon(
            t1=opt_pos("t1"),
            periods=opt_pos("periods"),
            t0=check.number(f"{key}.t0", table.get("t0", 0.0), low=0.0),
            max_periods=max_periods,
        ),
        step=Step(dt=opt_pos("dt"), steps_per_half_period=opt_int("steps_per_half_period"), steps=opt_int("steps")),
        method=method,
        settling=Settling(
            tol=_tolerance(check, f"{key}.tol", table.get("tol", "auto")),
            norm=norm,
            blowup=check.number(f"{key}.blowup", table.get("blowup", DEFAULT_BLOWUP), low=0.0, closed=False),
        ),
        certification=Certification.from_keywords(certify=certify, certify_levels=levels),
        dtype=dtype,
        chunk_size=check.integer(f"{key}.chunk_size", table.get("chunk_size", DEFAULT_CHUNK_SIZE), low=1),
        implicit=implicit,
    )


def _tolerance(check, key, value):
    if value == "auto":
        return None
    if isinstance(value, str):
        check.fail(key, f'a positive number or "auto", got {value!r}')
    return check.number(key, value, low=0.0, closed=False)
