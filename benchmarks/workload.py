"""The throughput benchmark's workload, shared by stabjax and every baseline.

The real unicycle ``unicyclexcossin`` (ẋ1 = u1 cos x3, ẋ2 = u1 sin x3, ẋ3 = u2) under the
T-periodic law of Theorem ``thm:unicycle_LFTS_1`` with the parameters of the paper's
planned (commented-out) figure: T = 2, ν = 0.5, κ1 = −0.5, κ2 = −0.1, l = 3, k1 = 10,
k2 = k3 = 5. Phase 1 on [kT, kT + T/2] (``u1_FTS_unicycle_1``, ``unicycle-u-2-0-T/2``),
phase 2 on (kT + T/2, (k+1)T); each half period is integrated with its own phase's
feedback, so no RK4 step straddles a switch.

Settling metric (stabjax's contract, ``settling_time_at_tol``): with
n_k = max_i |x_i(t_k)| and tolerance ε, the settling time is ``inf`` when n_K > ε; else,
with k* the last step with n_k > ε, t_{k*} + h (n_{k*} − ε)/(n_{k*} − n_{k*+1}) (linear
interpolation within the step), and 0 when no step was above ε. Every baseline computes it
on the fly as the *last down-crossing* of ε (the same number: the crossing after step k*
is the last one when n_K ≤ ε).
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class Workload:
    """Sizes and parameters of one benchmark run (plain Python floats and ints)."""

    n_trajectories: int = 16_384
    periods: int = 2
    steps_per_half_period: int = 1_000
    tol: float = 1e-6
    box: float = 0.1
    seed: int = 0
    # law parameters of the planned figure (fig:simu1 caption)
    T: float = 2.0
    nu: float = 0.5
    kappa1: float = -0.5
    kappa2: float = -0.1
    l: float = 3.0
    k1: float = 10.0
    k2: float = 5.0
    k3: float = 5.0

    def __post_init__(self):
        for name in ("n_trajectories", "periods", "steps_per_half_period"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"workload: {name} must be an integer >= 1, got {value!r}")
        if not self.tol > 0:
            raise ValueError(f"workload: tol must be > 0, got {self.tol!r}")
        if not self.box > 0:
            raise ValueError(f"workload: box must be > 0, got {self.box!r}")

    @property
    def dt(self) -> float:
        """The RK4 step h = T / (2 · steps_per_half_period)."""
        return self.T / (2 * self.steps_per_half_period)

    @property
    def n_half_periods(self) -> int:
        return 2 * self.periods

    @property
    def n_steps(self) -> int:
        """Total RK4 steps per trajectory."""
        return self.n_half_periods * self.steps_per_half_period

    @property
    def t1(self) -> float:
        return self.periods * self.T

    @property
    def law_parameters(self) -> dict:
        return dict(
            T=self.T,
            nu=self.nu,
            kappa1=self.kappa1,
            kappa2=self.kappa2,
            l=self.l,
            k1=self.k1,
            k2=self.k2,
            k3=self.k3,
        )

    @property
    def exponents(self) -> dict:
        """The law's exponents, computed with the same float64 operations as ``stabjax.laws``."""
        return dict(
            u1_phase1=self.nu,  # u1_FTS_unicycle_1
            x3_bar=1 + self.kappa2 - self.nu,  # x̄3 = -k2{x2}^{1+κ2-ν}
            l=self.l,
            u2=(1 + 2 * self.kappa2 - self.nu) / (self.l * (1 + self.kappa2 - self.nu)),
            u1_phase2=1 + self.kappa1,  # u1 = -k1{x1}^{1+κ1}
        )

    def initial_states(self) -> np.ndarray:
        """(N, 3) float64 initial states, uniform in [−box, box]^3 (seeded)."""
        rng = np.random.default_rng(self.seed)
        return rng.uniform(-self.box, self.box, size=(self.n_trajectories, 3))

    def replace(self, **changes) -> "Workload":
        return dataclasses.replace(self, **changes)


def settling_from_norms(norms: np.ndarray, dt: float, tol: float) -> np.ndarray:
    """``settling_time_at_tol`` from stored norms n_k (axis −1, k = 0..K) — for checks.

    Args:
        norms: array (..., K + 1) of max-norms on the grid t_k = k·dt.
        dt: the step h.
        tol: the tolerance ε.

    Returns:
        array (...,): inf when n_K > ε, 0 when no n_k > ε, else the interpolated last exit.
    """
    norms = np.asarray(norms, dtype=np.float64)
    above = norms > tol
    any_above = above.any(axis=-1)
    n_points = norms.shape[-1]
    # index of the last step above tol (0 where none; masked below)
    last = n_points - 1 - np.argmax(above[..., ::-1], axis=-1)
    last = np.where(any_above, last, 0)
    nxt = np.minimum(last + 1, n_points - 1)
    n_last = np.take_along_axis(norms, last[..., None], -1)[..., 0]
    n_next = np.take_along_axis(norms, nxt[..., None], -1)[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        crossing = last * dt + dt * (n_last - tol) / (n_last - n_next)
    result = np.where(any_above, crossing, 0.0)
    return np.where(above[..., -1], np.inf, result)


def relative_difference(a, b) -> np.ndarray:
    """|a − b| / max(|a|, |b|), 0 where both are equal (inf matching inf), inf on an inf mismatch."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    same = a == b
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.abs(a - b) / np.maximum(np.abs(a), np.abs(b))
    rel = np.where(same, 0.0, rel)
    return np.where(np.isnan(rel), np.inf, rel)


@dataclasses.dataclass
class Metrics:
    """What every implementation returns, as numpy arrays over trajectories."""

    settling_time_at_tol: np.ndarray  # (N,)
    final_state: np.ndarray  # (N, 3)
    max_norm: np.ndarray  # (N,)

    def take(self, index) -> "Metrics":
        return Metrics(self.settling_time_at_tol[index], self.final_state[index], self.max_norm[index])
