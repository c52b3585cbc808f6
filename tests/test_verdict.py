"""The verdict: SETTLED means arrived at the origin (the step's-floor rule); inside tol but held is IN_TOL.

Checked against references independent of stabjax's stepping code, each at two fine steps: the numba
RK4 of ``benchmarks/baselines`` for the unicycle, a numpy RK4 written here from the paper's law for the
double integrator. A state is *held* at the horizon in the reference when its ρ̄ there does not shrink
between the two reference steps (a fine-step floor shrinks by 16 for a step 4 times smaller).
"""

import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

import stabjax
from stabjax import Status, systems
from stabjax.laws import LAWS
from stabjax.settling import CLEAR_MARGIN, floor_verdict, predicted_floor_ratio, ratio_threshold, undecided
from stabjax.simulation.discriminate import discriminate
from stabjax.simulation.escalation import arrival_interval
from stabjax.sweep.plan.initial_conditions import uniform_homogeneous_ball

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.baselines import numba_rk4  # noqa: E402
from benchmarks.workload import Workload  # noqa: E402

GAINS = dict(T=2.0, nu=0.5, kappa1=-0.5, l=4.0, k1=10.0, k2=5.0)
REFERENCE_STEPS = (25_000, 100_000)  # per half period: h = 4e-5 and 1e-5 (the slow tests: 2e-5 and 5e-6)


def held_in_reference(final_coarse, final_fine, weights):
    """Held at the horizon in a reference at two steps: ρ̄ there does not shrink with the step."""
    rho = [np.sum(np.abs(x) ** (1 / np.asarray(weights)), -1) for x in (final_coarse, final_fine)]
    return (rho[1] > 1e-12) & (rho[1] > 0.2 * rho[0])


def unicycle_reference(params, x0, steps=REFERENCE_STEPS):
    workload = Workload(**params, tol=1e-4, periods=1, n_trajectories=len(x0))
    finals = [numba_rk4.run(workload.replace(steps_per_half_period=s), x0).final_state for s in steps]
    weights = (1 + params["kappa2"], 1.0, 1 + params["kappa2"] - params["nu"])  # the settling weights
    return held_in_reference(*finals, weights)


def confusion(status, held):
    """(arrived & at origin, arrived & held, in_tol & at origin, in_tol & held)."""
    arrived = (status == Status.SETTLED) | (status == Status.BOUNDARY)
    in_tol = status == Status.IN_TOL
    return (
        int((arrived & ~held).sum()),
        int((arrived & held).sum()),
        int((in_tol & ~held).sum()),
        int((in_tol & held).sum()),
    )


# --- the rule on its own ------------------------------------------------------------------


def test_predicted_floor_ratio_is_two_to_the_one_over_kappa():
    # an explicit step leaves c_i h^{r_i/(-κ)} in x_i, so h^{1/(-κ)} in ρ̄: 2^{1/κ} per halving
    assert predicted_floor_ratio(LAWS["di_g1"](kappa=-0.25, k1=1.0, k2=1.5)) == pytest.approx(2.0**-4)
    unicycle = LAWS["unicycle"](**GAINS, kappa2=-0.1, k3=1200.0)
    assert predicted_floor_ratio(unicycle) == pytest.approx(max(2.0 ** (1 / -0.5), 2.0 ** (1 / -0.1)))
    assert ratio_threshold(unicycle) == pytest.approx(0.4)  # the first-order ceiling, below sqrt(1/4)
    assert ratio_threshold(LAWS["di_g1"](kappa=-0.25, k1=1.0, k2=1.5)) == pytest.approx(0.25)
    # per parameter point: a batch of κ gives one threshold each (κ = -0.5 leaves exactly 1/4)
    batched = LAWS["integrator_power"](kappa=np.array([-0.5, -0.25]), k=np.array([[1.0], [2.0]]))
    np.testing.assert_allclose(np.broadcast_to(ratio_threshold(batched), (2, 2)), [[0.4, 0.25], [0.4, 0.25]])


def test_floor_verdict_keeps_the_steps_floor_and_flags_the_rest():
    tol = 1e-4
    status = np.array([0, 0, 0, 0, 0, 1, 2], np.int8)
    floor = np.array([1e-20, 1e-9, 1e-9, 1e-9, 1e-9, 1e-2, 1e-3])
    final = np.array([1e-20, 1e-9, 1e-9, 1e-13, 1e-9, 1e-2, 1e-3])
    need = undecided(status, floor, final, tol)
    assert need.tolist() == [False, True, True, True, True, False, False]
    floor_ratio = np.array([np.nan, 0.06, 1.02, 1.02, 0.6, np.nan, np.nan])
    final_ratio = np.array([np.nan, np.nan, np.nan, 0.06, np.nan, np.nan, np.nan])
    verdict = floor_verdict(status, need, floor_ratio, final_ratio, 0.5)
    assert verdict.tolist() == [0, 0, Status.IN_TOL, 0, Status.IN_TOL, 1, 2]
    assert CLEAR_MARGIN * tol < 1e-9  # the floors above are all undecided from one step


def test_arrival_bounds():
    status = np.array([Status.SETTLED, Status.IN_TOL, Status.NOT_SETTLED], np.int8)
    lower, upper = arrival_interval(
        status, np.array([1.0, np.nan, np.inf]), np.array([0.1, np.nan, np.inf]), np.array([0.9, 0.7, np.inf])
    )
    np.testing.assert_allclose(lower, [0.9, 0.7, np.nan])
    np.testing.assert_allclose(upper, [1.1, np.nan, np.nan])


class _Metrics(NamedTuple):
    status: np.ndarray
    floor: np.ndarray
    final_norm: np.ndarray


class _Plan:
    def refined(self):
        return "refined"


def test_discriminating_run_covers_exactly_the_undecided_and_reuses_certification():
    # pairs: 0 decided (floor at rounding), 1 undecided and checked by certification (floor shrank),
    # 2 undecided, not checked, 3 not inside tol, 4 undecided, checked, floor held but the descent
    # went on in the window (end far below the peak): re-run for its end
    metrics = _Metrics(
        np.array([0, 0, 0, 1, 0], np.int8),
        np.array([1e-20, 1e-9, 1e-9, 1e-2, 1e-7]),
        np.array([1e-20, 1e-9, 1e-9, 1e-2, 1e-13]),
    )
    refined_floor = np.array([np.nan, 0.06e-9, np.nan, np.nan, 1.01e-7])
    ran = []

    def run(plan, pairs, report=None):
        assert plan == "refined"
        ran.append(pairs[1].copy())
        rows = len(pairs[1])
        return _Metrics(np.zeros(rows, np.int8), np.full(rows, 1.02e-9), np.full(rows, 0.06e-13))

    pairs = np.arange(5)
    groups = [(_Plan(), np.ones(5, bool))]
    verdict = discriminate(run, groups, metrics, 1e-4, 0.25, np.zeros(5, int), pairs, refined_floor)
    assert len(ran) == 1 and sorted(set(ran[0].tolist())) == [2, 4]
    assert verdict.rerun == 2
    assert verdict.status.tolist() == [0, 0, Status.IN_TOL, 1, 0]
    np.testing.assert_allclose(verdict.floor_ratio, [np.nan, 0.06, 1.02, np.nan, 1.01])


# --- end to end, against the independent references ----------------------------------------


def unicycle_states(count):
    return uniform_homogeneous_ball(("x1", "x2", "x3"), 0.1, (1, 2, 1), count, 0).x0


@pytest.fixture(scope="module")
def unicycle_k3_1200():
    """16 states at k3 = 1200 for κ2 = -0.1 (above the bound, phase 1 leaves residuals) and -0.2
    (they arrive): one batched simulate call, no certification (the discriminating run alone)."""
    x0 = unicycle_states(16)
    law = LAWS["unicycle"](**GAINS, kappa2=np.array([-0.1, -0.2]), k3=1200.0)
    result = stabjax.simulate(
        systems.unicycle(), law, x0, periods=1, steps_per_half_period=2000, method="semi_implicit_euler", tol=1e-4
    )
    held = np.stack([unicycle_reference({**GAINS, "kappa2": k, "k3": 1200.0}, x0) for k in (-0.1, -0.2)])
    return result, held


def test_no_held_state_is_reported_as_arrived(unicycle_k3_1200):
    result, held = unicycle_k3_1200
    table = confusion(result.status[0], held[0])
    assert held[0].sum() >= 4  # the case is not vacuous: the law holds some states inside tol
    assert table[1] == 0, f"arrived but held in the reference: {table}"
    assert table[3] == held[0].sum()  # every held state is in_tol (inside tol at T, not settled)
    assert not np.any(result.converged[0] & held[0])


def test_arrivals_at_kappa2_minus_0_2_stay_settled(unicycle_k3_1200):
    result, held = unicycle_k3_1200
    assert not held[1].any()
    assert np.all(result.status[1] == Status.SETTLED)
    # the scheme's floor: x2's explicit 2-cycle leaves x3 that shrinks with the step (ratio ~ 1/3)
    assert np.all(result.floor_ratio[1][np.isfinite(result.floor_ratio[1])] < 0.4)


def test_in_tol_fields(unicycle_k3_1200):
    result, _ = unicycle_k3_1200
    in_tol = result.status == Status.IN_TOL
    assert in_tol.any()
    assert np.all(np.isnan(result.settling_time[in_tol])) and np.all(np.isnan(result.settling_time_upper[in_tol]))
    # the lower bound is the entry into tol for good, within the horizon
    np.testing.assert_array_equal(result.settling_time_lower[in_tol], result.settling_time_at_tol[in_tol])
    assert np.all((result.settling_time_lower[in_tol] > 0) & (result.settling_time_lower[in_tol] < 2.0))
    assert np.all(result.floor_ratio[in_tol] > 0.9)
    settled = result.status == Status.SETTLED
    assert np.all(result.settling_time_lower[settled] <= result.settling_time[settled])
    assert np.all(result.settling_time[settled] <= result.settling_time_upper[settled])


def _di_field(x, kappa, k1, k2):
    # ẋ1 = x2, ẋ2 = u, u = -k1 {x1}^{1+2κ} - k2 {x2}^{(1+2κ)/(1+κ)} (thmG1)
    def spow(v, a):
        return np.sign(v) * np.abs(v) ** a

    u = -k1 * spow(x[:, 0], 1 + 2 * kappa) - k2 * spow(x[:, 1], (1 + 2 * kappa) / (1 + kappa))
    return np.stack([x[:, 1], u], -1)


def _di_reference(x0, t1, h, kappa, k1, k2):
    x = np.array(x0, float)
    for _ in range(int(round(t1 / h))):
        a = _di_field(x, kappa, k1, k2)
        b = _di_field(x + h / 2 * a, kappa, k1, k2)
        c = _di_field(x + h / 2 * b, kappa, k1, k2)
        d = _di_field(x + h * c, kappa, k1, k2)
        x = x + h / 6 * (a + 2 * b + 2 * c + d)
    return x


def test_double_integrator_tail_at_the_horizon_is_in_tol():
    """di_g1 with rk4: arrivals on the 2-cycle (floor ratio 1/16 as predicted), arrivals inside the final
    window (its peak measured the descent: the norm at the horizon decides), and a tail still
    descending inside tol at the horizon (in_tol), against a numpy RK4 at h = 1e-3 and 5e-4."""
    kappa, k1, k2, t1 = -0.25, 1.0, 1.5, 4.0
    rng = np.random.default_rng(1)
    angle, radius = rng.uniform(0, 2 * np.pi, 24), np.geomspace(0.05, 2.0, 24)
    x0 = np.c_[radius * np.cos(angle), np.sign(np.sin(angle)) * np.abs(radius * np.sin(angle)) ** (1 + kappa)]
    law = LAWS["di_g1"](kappa=kappa, k1=k1, k2=k2)
    result = stabjax.simulate(systems.double_integrator(), law, x0, t1=t1, steps=2000, method="rk4", tol=1e-6)
    finals = [_di_reference(x0, t1, h, kappa, k1, k2) for h in (1e-3, 5e-4)]
    held = held_in_reference(*finals, (1.0, 1 + kappa))
    inside = result.status != Status.NOT_SETTLED
    table = confusion(result.status, held)
    assert table[1] == 0, table
    assert table[3] >= 1 and table[0] >= 8, table  # not vacuous: tails and arrivals both occur
    shrinking = result.floor_ratio[(result.status == Status.SETTLED) & (result.floor_ratio < 0.5)]
    np.testing.assert_allclose(shrinking, 2.0**-4, rtol=0.35)  # 2^{1/κ}
    assert np.all(np.isfinite(result.floor_ratio[inside]))


# --- the issue's gain points, every state (slow) ---------------------------------------------

#: (κ2, k2, k3): above the k3 bound (phase 1 leaves held residuals at κ2 = -0.1), below it, and arrivals
ISSUE_POINTS = (
    (-0.1, 5.0, 300.0),
    (-0.1, 5.0, 1200.0),
    (-0.1, 5.0, 3000.0),
    (-0.1, 2.0, 10.0),
    (-0.2, 5.0, 300.0),
    (-0.2, 5.0, 1200.0),
    (-0.2, 5.0, 3000.0),
)


@pytest.mark.slow
def test_issue_gain_points_against_the_reference_at_two_steps():
    """96 states of the ρ-ball of radius 0.1 at each point, semi-implicit, 2000 steps per half period,
    one period, tol 1e-4, certify all (the verdict reuses certification's dt/2 run); reference: numba
    RK4 at h = 2e-5 and 5e-6. Prints the confusion table (run with -s)."""
    x0 = unicycle_states(96)
    kappa2, k2, k3 = (np.array(column) for column in zip(*ISSUE_POINTS, strict=True))
    params = {key: value for key, value in GAINS.items() if key != "k2"}
    law = LAWS["unicycle"](**params, kappa2=kappa2, k2=k2, k3=k3)
    result = stabjax.simulate(
        systems.unicycle(),
        law,
        x0,
        periods=1,
        steps_per_half_period=2000,
        method="semi_implicit_euler",
        tol=1e-4,
        certify=True,
    )
    print("\n(kappa2, k2, k3): arrived&origin arrived&held in_tol&origin in_tol&held | held other certified")
    for index, (kappa2_value, k2_value, k3_value) in enumerate(ISSUE_POINTS):
        point = {**params, "kappa2": kappa2_value, "k2": k2_value, "k3": k3_value}
        held = unicycle_reference(point, x0, steps=(50_000, 200_000))
        status = result.status[index]
        table = confusion(status, held)
        other = int(np.sum((status != Status.SETTLED) & (status != Status.IN_TOL) & (status != Status.BOUNDARY)))
        certified = int(np.sum(result.certified[index] == 1))
        print(ISSUE_POINTS[index], table, "|", int(held.sum()), other, certified)
        assert table[1] == 0, (ISSUE_POINTS[index], table)
        if kappa2_value == -0.2:
            assert not held.any() and table[0] == len(x0)
        else:
            assert table[3] + int(np.sum(held & (status != Status.IN_TOL))) == held.sum()
            assert table[3] > 0
