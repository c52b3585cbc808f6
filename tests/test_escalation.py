"""Certification by escalation: the pair rule (honesty, the allowance in steps, period flips), the re-runs
at dt/4, dt/8, … of the pairs dt/2 does not certify, BOUNDARY, and the continuation to ``max_periods``."""

from types import SimpleNamespace

import numpy as np
import pytest

from stabjax import Certification, Horizon
from stabjax.simulation.certify import CAUSES, compare_runs


def _runs(times, errors, statuses=0, dwell=0):
    times = np.asarray(times, float)
    return SimpleNamespace(
        settling_time=times,
        settling_time_error=np.broadcast_to(np.asarray(errors, float), times.shape),
        status=np.broadcast_to(np.asarray(statuses, np.int8), times.shape),
        dwell_levels=np.broadcast_to(np.asarray(dwell, np.int8), times.shape),
    )


def test_the_pair_rule_checks_honesty_and_allows_a_few_steps():
    h = 0.01
    # 0: an arrival 20 steps in with the periodic laws' 3 h bar: 15 % of the time, inside 4 steps
    # 1: the finer time 2 % away, inside the coarser run's 5 % bar: honest
    # 2: the finer time 6 % away, outside the coarser run's 5 % bar and beyond rtol: dishonest
    # 3: both bars 20 % of the time: too wide whatever the agreement (the shared bias of a ladder
    #    that could not extrapolate)
    # 4: a period apart (T = 2): the settling period flips
    # 5: settled at h, not at h/2
    # 6: di_g2 at h = 0.25: 3.06 s at h and h/2 (4.10 s in truth), bars of 3.3 steps that do not shrink
    #    with the step: an extrapolation's bar, not the step's, so no allowance
    # 7: as 0, but the finer run left more ladder levels a period before the arrival: the plateau
    #    they dwelt on across a switch sinks with the step
    # 8: as 7 with the counts the other way (the finer run lost its plateau): not the case, agrees
    coarse = _runs(
        [0.20, 5.0, 5.0, 5.0, 7.0, 5.0, 3.065, 5.002, 5.002],
        [3 * h, 0.25, 0.25, 1.0, 3 * h, 3 * h, 0.81, 3 * h, 3 * h],
        0,
        [0] * 7 + [2, 4],
    )
    fine = _runs(
        [0.19, 5.1, 5.3, 5.0, 5.0, np.inf, 3.063, 5.001, 5.001],
        [1.5 * h, 0.1, 0.1, 1.0, 1.5 * h, np.inf, 0.79, 1.5 * h, 1.5 * h],
        [0] * 5 + [1, 0, 0, 0],
        [0] * 7 + [4, 2],
    )
    steps = np.array([h] * 6 + [0.25, h, h])
    compared = compare_runs(coarse, fine, steps, rtol=0.01, period=2.0)
    np.testing.assert_array_equal(compared.agree, [True, True, False, False, False, False, False, False, True])
    assert [CAUSES[c] for c in compared.cause[2:-1]] == [
        "time outside the coarser interval",
        "wide bar",
        "settling period flips",
        "status differs",
        "wide bar",
        "plateau before the arrival moves with the step",
    ]
    np.testing.assert_array_equal(compared.flips, [False, False, False, False, True, False, False, False, False])
    np.testing.assert_array_equal(compared.plateau_moves, [False] * 7 + [True, False])
    np.testing.assert_allclose(compared.step_error[:2], [0.03, 0.3])
    assert np.isnan(compared.step_error[5])
    # an autonomous law has no period to flip, no plateau across a switch
    autonomous = compare_runs(coarse, fine, steps, rtol=0.01)
    assert not autonomous.flips.any() and not autonomous.plateau_moves.any() and autonomous.agree[7]


def test_options_validate_levels_and_max_periods():
    assert Certification().levels >= 1 and Certification(levels=1).levels == 1
    for bad in (0, 7, 1.5):
        with pytest.raises(ValueError, match="levels"):
            Certification(levels=bad)
    with pytest.raises(ValueError, match="max_periods"):
        Horizon(periods=2, max_periods=1)
    with pytest.raises(ValueError, match="max_periods"):
        Horizon(periods=1, max_periods=2.25)
    assert Horizon(periods=1, max_periods=3).attrs()["max_periods"] == 3
    assert Certification(levels=2).attrs()["certify_levels"] == 2
    sampled = Certification(sample=8, levels=2).for_states(offset=3, population=100)
    assert (sampled.levels, sampled.offset, sampled.population) == (2, 3, 100)


# the paper's planned figure (fig:simu1), semi-implicit Euler at 200 steps per half period
PAPER = dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3.0, k1=10.0, k2=5.0, k3=5.0)
SPP = 200
TOL = 1e-4
#: a state whose settling time at h and h/2 disagrees (3.02 s against a bar of 3 ms) and agrees at h/4
LATE_PAIR = np.random.default_rng(1).uniform(-0.2, 0.2, size=(40, 3))[4]
#: a ray through a jump of the settling time T(x0) by one period: the reference arrives in the second
#: period up to s = 1.0148 (at h = T/1600), 1.0168 (T/3200), 1.0170 (T/6400), in the third beyond
RAY = np.array([-0.0681, 0.1154, -0.0787])
#: within the step's resolution of that jump: 3.03 s at h, 5.00 s at h/2, 3.02 s at h/4
AT_JUMP = 1.014 * RAY


def _reference(x0, periods, factor):
    # numpy RK4 at a step `factor` times finer, the exact phase-2 tail of x1 (tests/_unicycle_reference.py)
    from _unicycle_reference import reference_settling_times

    return reference_settling_times(
        PAPER, np.atleast_2d(x0), periods=periods, steps_per_half_period=factor * SPP, depth=TOL * 1e-4
    )


@pytest.fixture(scope="module")
def escalated():
    from _quiet import quiet

    from stabjax import laws, simulate, systems

    x0 = np.stack([LATE_PAIR, AT_JUMP])
    run = dict(periods=5, steps_per_half_period=SPP, method="semi_implicit_euler", tol=TOL)
    law, system = laws.unicycle(**PAPER), systems.unicycle()
    result = quiet(simulate, system, law, x0, certification=Certification(levels=2), **run)
    at_half = quiet(simulate, system, law, x0, **{**run, "steps_per_half_period": 2 * SPP})
    return x0, result, at_half


def test_a_pair_dt2_does_not_certify_is_certified_at_dt4_with_its_time(escalated):
    x0, result, at_half = escalated
    # dt/2 did not certify it (a level-1 certification would say 1), the pair (dt/2, dt/4) did
    assert result.certify_level[0] == 2 and result.certified[0] == 1 and result.certify_cause[0] == 0
    # the time is the finer pair's coarser run, the run at dt/2, with that pair's bar
    np.testing.assert_allclose(result.settling_time[0], at_half.settling_time[0], rtol=1e-12)
    assert result.settling_time_error[0] >= at_half.settling_time_error[0]
    # and the interval holds an independent reference at two fine steps
    for factor in (8, 16):
        reference = _reference(x0, 5, factor)[0]
        assert abs(result.settling_time[0] - reference) <= result.settling_time_error[0], (factor, reference)


def test_a_state_at_a_jump_of_the_settling_time_is_a_boundary_holding_both_candidates(escalated):
    from stabjax import Status

    x0, result, _ = escalated
    # independently: the reference's settling period differs across the jump, at two fine steps
    for factor in (8, 16):
        before, after = _reference(np.stack([AT_JUMP, 1.03 * RAY]), 5, factor)
        assert after - before == pytest.approx(PAPER["T"], abs=0.05)
    assert result.status[1] == Status.BOUNDARY and result.converged[1] and result.certified[1] == 0
    candidates = sorted([result.settling_time[1], result.settling_time_alternative[1]])
    assert candidates[1] - candidates[0] == pytest.approx(PAPER["T"], abs=0.05)
    lower, upper = result.settling_time_lower[1], result.settling_time_upper[1]
    assert lower < candidates[0] and candidates[1] < upper
    # the reported time's bar covers both candidates too
    assert result.settling_time_error[1] >= candidates[1] - candidates[0]
    for factor in (8, 16):
        assert lower <= _reference(AT_JUMP, 5, factor)[0] <= upper


def test_a_plateau_that_moves_with_the_step_is_escalated_until_the_interval_holds_the_reference():
    from _quiet import quiet

    from benchmarks.verdict_check import paper_reference
    from stabjax import laws, simulate, systems

    # benchmarks/verdict_check.py's paper point (seed 1, 0.2-box, defaults): states 4, 12 and 58 arrive a
    # period earlier in the reference than at h and h/2 (5.002, 5.002, 3.004 s: their phase 1 ends (x2, x3)
    # just after T/2, and the plateau left waits a period); dt/2 certified them before. States 0, 1 arrive
    # straight away (controls)
    x0 = np.random.default_rng(1).uniform(-0.2, 0.2, size=(60, 3))[[4, 12, 58, 0, 1]]
    law = laws.unicycle(**PAPER)
    result = quiet(simulate, systems.unicycle(), law, x0, periods=4, steps_per_half_period=500, certify=True)
    references = paper_reference(PAPER, x0, periods=4, steps_per_half_period=4000, depth=result.tol * 1e-4)
    for reference in references:  # 8x and 16x the step
        # the periods of arrival (3.0136, 3.0147, 1.0402, 5.0090, 5.0125 s at 8x)
        np.testing.assert_array_equal(np.floor(reference / PAPER["T"]), [1, 1, 0, 2, 2])
        assert np.all((result.settling_time_lower <= reference) & (reference <= result.settling_time_upper))
    # the three were re-run beyond dt/2; the controls are certified by the first pair, with narrow bars
    assert np.all(result.certify_level[:3] != 1) and np.all(result.certify_level[3:] == 1)
    assert np.all(result.settling_time_error[3:] < 0.02)


def test_a_trajectory_still_descending_at_the_horizon_is_run_on_to_max_periods():
    from _quiet import quiet

    from stabjax import Status, laws, simulate, systems

    # at the horizon 2.5 T = 5 s phase 1 has brought (x2, x3) down and left x1 for the next phase 2:
    # 1.7 tol in rho_bar, arrival 20 ms later; the other state arrives in the second period
    x0 = np.stack([1.45 * RAY, LATE_PAIR])
    run = dict(steps_per_half_period=SPP, method="semi_implicit_euler", tol=TOL)
    law, system = laws.unicycle(**PAPER), systems.unicycle()
    short = quiet(simulate, system, law, x0, horizon=Horizon(periods=2.5), **run)
    longer = quiet(simulate, system, law, x0, horizon=Horizon(periods=2.5, max_periods=3.5), **run)
    assert short.status[0] != Status.SETTLED and short.final_norm[0] <= 10 * TOL
    assert longer.status[0] == Status.SETTLED and longer.settling_time[0] > 5.0
    for factor in (8, 16):
        reference = _reference(x0[:1], 4, factor)[0]
        assert abs(longer.settling_time[0] - reference) <= longer.settling_time_error[0], (factor, reference)
    # only that one is run on: the other keeps the short run's values
    assert longer.settling_time[1] == short.settling_time[1] and longer.status[1] == Status.SETTLED
    assert float(longer.t1) == 5.0


@pytest.mark.parametrize(
    "extra, key, words",
    [
        ("certify_levels = 0", "integration.certify_levels", ">= 1"),
        ("certify_levels = 9", "integration.certify_levels", "at most"),
        ("max_periods = 0.5", "integration.max_periods", ">= 1"),
        ("max_periods = 2.2", "integration.max_periods", "multiple of 1/2"),
    ],
)
def test_spec_keys_of_escalation_are_checked(tmp_path, extra, key, words):
    from test_sweep_spec import GOOD, write

    from stabjax.sweep import SpecError, load_spec

    with pytest.raises(SpecError) as info:
        load_spec(write(tmp_path, GOOD + "certify = 8\n" + extra + "\n"))
    assert info.value.key == key and words in info.value.message
    with pytest.raises(SpecError, match="certify = true"):
        load_spec(write(tmp_path, GOOD + "certify_levels = 2\n"))


def test_spec_keys_reach_the_options_and_the_check_counts_the_reruns(tmp_path):
    from test_sweep_spec import GOOD, write

    from stabjax.sweep import load_spec, plan_sweep
    from stabjax.sweep.plan.preflight import CONTINUED_SHARE, ESCALATED_SHARE, estimate

    plain = load_spec(write(tmp_path, GOOD + "certify = true\ncertify_levels = 1\n"))
    spec = load_spec(write(tmp_path, GOOD + "certify = true\ncertify_levels = 3\nmax_periods = 2\n", "b.toml"))
    assert spec.integration.certification.levels == 3 and spec.integration.horizon.max_periods == 2
    one, three = (estimate(plan_sweep(s), streaming=False, calibrate=False) for s in (plain, spec))
    # per chunk of P pairs at 100 steps (1 period of 2 x 50): the run, its dt/2 re-run, then the
    # escalated share at dt/4 and dt/8 and the continued pairs' 200 steps, each padded as simulate pads a
    # re-run: to the call's P pairs, P/4 or P/16 (multiples of 16), whichever is the smallest that holds it
    chunks, pairs = one.chunks, one.trajectories // one.chunks
    assert one.trajectory_steps == chunks * pairs * (100 + 200)
    assert pairs == 300  # below a re-run chunk (512): no whole-chunk padding here

    def rerun(expected):
        size = int(np.ceil(expected))
        fits = [b for b in (pairs, -(-pairs // 64) * 16, -(-pairs // 256) * 16, 16) if b >= size]
        return min(fits)

    escalation = rerun(ESCALATED_SHARE * pairs) * 400 + rerun(ESCALATED_SHARE**2 * pairs) * 800
    assert three.trajectory_steps == one.trajectory_steps + chunks * (escalation + rerun(CONTINUED_SHARE * pairs) * 200)
    # calls per chunk: the run, the verdict's discriminating run, each level, the continuation
    assert three.calls == chunks * (2 + 3 + 1) and one.calls == chunks * (2 + 1)
