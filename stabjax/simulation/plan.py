"""The step plan: how many steps in each phase and how many phases, from the user's horizon and step.

Steps are aligned with the law's switching times kT and kT + T/2: a periodic law's
steps are counted per half period (static), so that dt = T/(2·steps_per_half_period)
follows a batched, traced T without recompiling.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

#: fewest steps a final window may have (two per half, for a 2-cycle)
MIN_WINDOW = 4


@dataclasses.dataclass(frozen=True)
class StepPlan:
    """Static step structure: how many steps in each phase and how many phases.

    Periodic laws: ``n_half_periods`` half periods of ``steps_per_phase`` steps, phase 1
    first; autonomous laws: one phase of ``steps_per_phase`` steps.
    """

    periodic: bool
    steps_per_phase: int
    n_half_periods: int
    start_step: int = 0  # periodic laws: t0 = start_step * h within [0, T) (``plan_steps(t0=...)``)

    @property
    def total_steps(self) -> int:
        return self.steps_per_phase * (self.n_half_periods if self.periodic else 1)

    @property
    def window(self) -> int:
        """Steps in the final window that measures the chattering floor.

        Periodic laws: the last phase interval, or the part of it the run covers when it starts
        (and so ends) inside one (t0 off the grid of T/2). A window across the last switch would
        take the phase before it for the floor: the unicycle's phase 1 leaves x1 ≈ 6e-4 for
        phase 2 to settle, and a run from t0 = 1.25 (T = 2) that settles 7 ms after 3.0 read
        that as a floor, so that no level below 0.06 was usable and the error was 1.0 s.
        """
        if self.periodic:
            partial = self.start_step % self.steps_per_phase
            return partial if partial >= MIN_WINDOW else self.steps_per_phase
        return max(2, self.total_steps // 10)

    def refined(self) -> "StepPlan":
        """The same horizon (and start time) at half the step."""
        return dataclasses.replace(self, steps_per_phase=2 * self.steps_per_phase, start_step=2 * self.start_step)


def plan_steps(law, *, t1=None, periods=None, dt=None, steps_per_half_period=None, steps=None, t0=None):
    """Turn the user's horizon and step options into ``(StepPlan, dt, horizon)``.

    ``dt`` and the horizon (the duration from the start time ``t0``) are arrays over a batch of
    periods T (periodic laws), else floats. ``t0`` (default 0) must lie on the step grid, so that
    steps stay aligned with kT and kT + T/2; ``periods`` count from it, ``t1`` stays the end time.
    An autonomous law does not depend on t0 (durations from t0 are the same for every t0).
    Raises ``ValueError`` naming the option when they are missing, contradictory, or do not
    align the steps with the law's switching times.
    """
    t0 = 0.0 if t0 is None else t0
    if not (math.isfinite(float(t0)) and float(t0) >= 0):
        raise ValueError(f"t0 must be a finite time >= 0, got {t0}")
    t0 = float(t0)
    if t1 is not None and t0 and law.period is not None:
        if not float(t1) > t0:
            raise ValueError(f"t1 = {t1} must be later than t0 = {t0}")
        t1 = float(t1) - t0  # the duration from t0
    plan, dt_values, horizon = _plan_from_zero(
        law, t1=t1, periods=periods, dt=dt, steps_per_half_period=steps_per_half_period, steps=steps
    )
    if not t0 or not plan.periodic:
        return plan, dt_values, horizon
    T_values = np.unique(np.asarray(law.period, dtype=float))
    if T_values.size != 1:
        raise ValueError(
            "t0 with a batch of periods T would put t0 at a different step of each T: give one T per call (or t0 = 0)"
        )
    h = float(np.asarray(dt_values).reshape(-1)[0])
    start = round(t0 / h)
    if abs(t0 / h - start) > 1e-9 * max(1.0, t0 / h):
        raise ValueError(
            f"t0 = {t0} is not on the step grid (t0/dt = {t0 / h:.12g}, dt = {h:.6g}): steps must stay "
            f"aligned with kT and kT + T/2; the nearest start times are {start * h:.12g} and "
            f"{(start + 1) * h:.12g}"
        )
    start %= 2 * plan.steps_per_phase  # the law is T-periodic: only t0 mod T matters
    return dataclasses.replace(plan, start_step=start), dt_values, horizon


def _plan_from_zero(law, *, t1=None, periods=None, dt=None, steps_per_half_period=None, steps=None):
    for name, value in (("t1", t1), ("periods", periods), ("dt", dt)):
        if value is not None and not (float(value) > 0 and math.isfinite(float(value))):
            raise ValueError(f"{name} must be a finite positive number, got {value}")
    for name, value in (("steps", steps), ("steps_per_half_period", steps_per_half_period)):
        if value is not None and not (float(value) >= 1 and float(value) == int(value)):
            raise ValueError(f"{name} must be a positive whole number, got {value}")
    period = law.period
    if period is None:
        if periods is not None or steps_per_half_period is not None:
            raise ValueError(f"{law.name} is autonomous: give t1 and dt (or steps), not periods/steps_per_half_period")
        if t1 is None:
            raise ValueError("t1 (the horizon) is required for an autonomous law")
        t1 = float(t1)
        if not (t1 > 0 and math.isfinite(t1)):
            raise ValueError(f"t1 must be a finite positive time, got {t1}")
        if (dt is None) == (steps is None):
            raise ValueError("give exactly one of dt and steps")
        if steps is None:
            steps = _whole(t1 / float(dt), "t1/dt", f"t1 = {t1}, dt = {dt}")
        if int(steps) < 2:
            raise ValueError(f"steps must be >= 2, got {steps}")
        return StepPlan(False, int(steps), 1), t1 / int(steps), t1

    T = np.asarray(period, dtype=float)
    T_values = np.unique(T)
    if periods is not None and t1 is not None:
        raise ValueError("give t1 or periods, not both")
    if periods is None and t1 is None:
        raise ValueError(f"{law.name} is periodic: give the horizon as periods (number of periods T) or t1")
    if periods is not None:
        n_half = _whole(2 * float(periods), "2*periods", f"periods = {periods}")
    else:
        if T_values.size != 1:
            raise ValueError("t1 with a batch of periods T is ambiguous: give the horizon as periods")
        n_half = _whole(2 * float(t1) / T_values[0], "t1/(T/2)", f"t1 = {t1}, T = {T_values[0]}")
    if n_half < 1:
        raise ValueError(f"the horizon must cover at least half a period, got {n_half} half periods")
    given = sum(v is not None for v in (dt, steps_per_half_period, steps))
    if given != 1:
        raise ValueError("give exactly one of dt, steps_per_half_period and steps")
    if steps_per_half_period is None:
        if steps is not None:
            steps_per_half_period = _whole(int(steps) / n_half, "steps per half period", f"steps = {steps}")
        else:
            if T_values.size != 1:
                raise ValueError(
                    "dt with a batch of periods T would need a different step count per T: "
                    "give steps_per_half_period instead (dt = T/(2·steps_per_half_period) then follows T)"
                )
            steps_per_half_period = _whole(T_values[0] / 2 / float(dt), "(T/2)/dt", f"T = {T_values[0]}, dt = {dt}")
    if int(steps_per_half_period) < 2:
        raise ValueError(f"steps_per_half_period must be >= 2, got {steps_per_half_period}")
    plan = StepPlan(True, int(steps_per_half_period), n_half)
    return plan, T / (2 * plan.steps_per_phase), n_half * T / 2


def _whole(ratio: float, what: str, context: str, zero_ok: bool = False) -> int:
    nearest = round(ratio)
    if nearest < (0 if zero_ok else 1) or abs(ratio - nearest) > 1e-9 * max(1.0, abs(ratio)):
        raise ValueError(
            f"{what} = {ratio:.12g} is not a whole number ({context}): steps must align with the "
            f"horizon and the switching times kT, kT + T/2; for example use {max(1, nearest)} steps"
        )
    return int(nearest)
