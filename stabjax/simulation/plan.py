"""The step plan: how many steps in each phase and how many phases, from the user's horizon and step.

Steps are aligned with the law's switching times kT and kT + T/2: a periodic law's
steps are counted per half period (static), so that dt = T/(2·steps_per_half_period)
follows a batched, traced T without recompiling.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..options import Horizon, Step, resolve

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


def plan_steps(
    law,
    horizon: Horizon | None = None,
    step: Step | None = None,
    *,
    t1=None,
    periods=None,
    t0=None,
    dt=None,
    steps_per_half_period=None,
    steps=None,
):
    """Turn the horizon and the step into ``(StepPlan, dt, horizon duration)``.

    Args:
        law: the feedback law (its period T, when periodic, aligns the steps).
        horizon: a :class:`~stabjax.options.Horizon` (``t1`` or ``periods``, from ``t0``).
        step: a :class:`~stabjax.options.Step` (``dt``, ``steps_per_half_period`` or ``steps``).
        t1, periods, t0, dt, steps_per_half_period, steps: the same as plain keywords (the thin
            layer kept for one release; not together with ``horizon`` or ``step``).

    Returns:
        ``(plan, dt, duration)``: ``dt`` and the duration from the start time t0 are arrays over a
        batch of periods T (periodic laws), else floats. t0 must lie on the step grid, so that steps
        stay aligned with kT and kT + T/2; ``periods`` count from it, ``t1`` stays the end time. An
        autonomous law does not depend on t0 (durations from t0 are the same for every t0).

    Raises:
        ValueError: naming the option when they are missing, contradictory, or do not align the
            steps with the law's switching times.
    """
    horizon = resolve(Horizon, horizon, t1=t1, periods=periods, t0=t0)
    step = resolve(Step, step, dt=dt, steps_per_half_period=steps_per_half_period, steps=steps)
    t0 = horizon.t0 if horizon is not None else 0.0
    end = horizon.t1 if horizon is not None else None
    if end is not None and t0 and law.period is not None:
        if not end > t0:
            raise ValueError(f"t1 = {end} must be later than t0 = {t0}")
        end = end - t0  # the duration from t0
    periods = horizon.periods if horizon is not None else None
    plan, dt_values, duration = _plan_from_zero(law, end, periods, step)
    if not t0 or not plan.periodic:
        return plan, dt_values, duration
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
    return dataclasses.replace(plan, start_step=start), dt_values, duration


def _plan_from_zero(law, t1, periods, step):
    dt, steps_per_half_period, steps = (
        (None, None, None) if step is None else (step.dt, step.steps_per_half_period, step.steps)
    )
    period = law.period
    if period is None:
        if periods is not None or steps_per_half_period is not None:
            raise ValueError(f"{law.name} is autonomous: give t1 and dt (or steps), not periods/steps_per_half_period")
        if t1 is None:
            raise ValueError("t1 (the horizon) is required for an autonomous law")
        if step is None:
            raise ValueError("give exactly one of dt and steps")
        if steps is None:
            steps = _whole(t1 / dt, "t1/dt", f"t1 = {t1}, dt = {dt}")
        if steps < 2:
            raise ValueError(f"steps must be >= 2, got {steps}")
        return StepPlan(False, steps, 1), t1 / steps, t1

    T = np.asarray(period, dtype=float)
    T_values = np.unique(T)
    if periods is None and t1 is None:
        raise ValueError(f"{law.name} is periodic: give the horizon as periods (number of periods T) or t1")
    if periods is not None:
        n_half = _whole(2 * periods, "2*periods", f"periods = {periods}")
    else:
        if T_values.size != 1:
            raise ValueError("t1 with a batch of periods T is ambiguous: give the horizon as periods")
        n_half = _whole(2 * t1 / T_values[0], "t1/(T/2)", f"t1 = {t1}, T = {T_values[0]}")
    if n_half < 1:
        raise ValueError(f"the horizon must cover at least half a period, got {n_half} half periods")
    if step is None:
        raise ValueError("give exactly one of dt, steps_per_half_period and steps")
    if steps_per_half_period is None:
        if steps is not None:
            steps_per_half_period = _whole(steps / n_half, "steps per half period", f"steps = {steps}")
        else:
            if T_values.size != 1:
                raise ValueError(
                    "dt with a batch of periods T would need a different step count per T: "
                    "give steps_per_half_period instead (dt = T/(2·steps_per_half_period) then follows T)"
                )
            steps_per_half_period = _whole(T_values[0] / 2 / dt, "(T/2)/dt", f"T = {T_values[0]}, dt = {dt}")
    if steps_per_half_period < 2:
        raise ValueError(f"steps_per_half_period must be >= 2, got {steps_per_half_period}")
    plan = StepPlan(True, steps_per_half_period, n_half)
    return plan, T / (2 * plan.steps_per_phase), n_half * T / 2


def _whole(ratio: float, what: str, context: str, zero_ok: bool = False) -> int:
    nearest = round(ratio)
    if nearest < (0 if zero_ok else 1) or abs(ratio - nearest) > 1e-9 * max(1.0, abs(ratio)):
        raise ValueError(
            f"{what} = {ratio:.12g} is not a whole number ({context}): steps must align with the "
            f"horizon and the switching times kT, kT + T/2; for example use {max(1, nearest)} steps"
        )
    return int(nearest)
