"""The reference backend: a diffrax adaptive solver, for validating the fixed-step results.

Each phase interval [kT, kT + T/2], [kT + T/2, (k+1)T] (or [0, t1] for autonomous laws)
is its own ``diffeqsolve`` with Tsit5 and a PID step-size controller at tight tolerances,
so the solver never integrates across a switching time. The simulator saves the state on
the same grid t_k = k h as a fixed-step run and computes the same settling metrics from
it (``stabjax.simulation.reference_batch``), so fixed-step and reference numbers are
directly comparable.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax.numpy as jnp

from .base import AbstractStepper

DEFAULT_RTOL = 1e-10
DEFAULT_ATOL = 1e-12
#: smallest adaptive step, as a fraction of the fixed step h: near the non-Lipschitz origin an
#: adaptive solver otherwise shrinks its step without bound (the field's derivative is
#: infinite there) and never reaches t1; below this step it accepts a residual of the size an
#: explicit scheme leaves at h * DTMIN_FRACTION, far below any settling tolerance.
DTMIN_FRACTION = 1e-3
DEFAULT_MAX_STEPS = 1_000_000
#: trajectories per compiled call at most: the reference keeps the whole saved grid per trajectory
MAX_CHUNK = 256
#: stages of Tsit5 per internal step (first same as last: six new evaluations per accepted step)
TSIT5_STAGES = 6


class Reference(AbstractStepper):
    """diffrax Tsit5 with a PID controller, phase by phase, with its options.

    ``simulate(..., method=Reference(rtol=1e-12))``; ``method="reference"`` is
    ``Reference()`` with the defaults below. As a stepper, :meth:`step` is one adaptive solve
    over [0, h]; the simulator instead solves each phase interval at once
    (:meth:`solve_interval`), saving the state on the fixed-step grid.
    """

    rtol: float = eqx.field(static=True, default=DEFAULT_RTOL)
    atol: float = eqx.field(static=True, default=DEFAULT_ATOL)
    dtmin_fraction: float = eqx.field(static=True, default=DTMIN_FRACTION)
    max_steps: int = eqx.field(static=True, default=DEFAULT_MAX_STEPS)

    method_name = "reference"
    order = 5  # Tsit5's, for smooth fields (the step adapts to meet rtol/atol)
    fixed_step = False
    max_chunk = MAX_CHUNK

    def __check_init__(self):
        for name in ("rtol", "atol", "dtmin_fraction"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value > 0):
                raise ValueError(f"Reference: {name} must be a positive number, got {value!r}")
        if not (isinstance(self.max_steps, int) and self.max_steps >= 1):
            raise ValueError(f"Reference: max_steps must be a positive integer, got {self.max_steps!r}")

    def step(self, field, x, h):
        """The state after ``h`` of ẋ = ``field(x)`` from ``x``: one adaptive solve over [0, h].

        Args:
            field: the closed-loop field of the current phase.
            x: the state, shape (n,).
            h: the step (the smallest internal step is ``dtmin_fraction`` × h).

        Returns:
            The state at h, shape (n,) (not finite where the solve failed).
        """
        ys, solved = self.solve_interval(field, x, jnp.zeros((), x.dtype), h, 1)
        return jnp.where(solved, ys[-1], jnp.nan)

    def field_evaluations(self, system) -> int:
        """Evaluations per internal step (Tsit5); the number of internal steps per step adapts."""
        del system
        return TSIT5_STAGES

    def solve_interval(self, field, x_start, t_start, step, n_steps):
        """Solve one phase interval, saving the state at t_start + k·step, k = 1 … n_steps.

        Returns the saved states (n_steps, n) and whether the solve succeeded.
        """
        ts = t_start + step * jnp.arange(1, n_steps + 1, dtype=x_start.dtype)
        solution = diffrax.diffeqsolve(
            diffrax.ODETerm(lambda t, y, args: field(y)),
            diffrax.Tsit5(),
            t0=t_start,
            t1=ts[-1],
            dt0=None,
            y0=x_start,
            saveat=diffrax.SaveAt(ts=ts),
            stepsize_controller=diffrax.PIDController(
                rtol=self.rtol,
                atol=self.atol,
                pcoeff=0.3,
                icoeff=0.4,
                dtmin=self.dtmin_fraction * step,
                force_dtmin=True,
            ),
            max_steps=self.max_steps,
            throw=False,
        )
        return solution.ys, solution.result == diffrax.RESULTS.successful
