"""Receding-horizon replanning: the remaining horizon as a scenario of its own, and driving with replanning.

Oracles: the step-by-step implementation of the model (tests/oracle.py) with a full initial covariance; the
principle of optimality of the planned cost (the rest of a plan, started from its own nominal poses and
covariance at a ranging, has the whole plan's final covariance); and open-loop validation, which replanning at
a budget of 0, or a hook that keeps every trial's inputs, must reproduce to the bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from oracle import oracle_cost

import globalcoop as gc
from globalcoop.robots.montecarlo import Noise, simulate


@pytest.fixture(scope="module")
def case1_plan():
    sc = gc.get_scenario("case1")
    return sc, np.asarray(gc.minimize(sc, "cmaes", budget=3000, seed=0).x)


def _correlated(sc, seed=0):
    A = np.random.default_rng(seed).normal(size=(3 * sc.n_robots,) * 2) * 0.02
    return sc.P0 + A @ A.T


def test_a_full_initial_covariance_is_the_oracles_and_every_backends(case1_plan):
    sc, U = case1_plan
    full = sc.replace(p0_cov=_correlated(sc))
    want = oracle_cost(full, U)
    for backend in ("numba", "numpy"):
        assert gc.CostEvaluator(full, backend).cost(U) == pytest.approx(want, abs=1e-9)
    assert gc.CostEvaluator(full).cost(U) != pytest.approx(gc.CostEvaluator(sc).cost(U), abs=1e-3)
    again = gc.robots.scenario.scenario_from_dict(full.to_dict(), source="x")
    np.testing.assert_array_equal(again.P0, full.P0)
    assert "p0_cov" not in sc.to_dict()  # a scenario without one keeps its form (and its fingerprints)


@pytest.mark.parametrize(
    "bad, match",
    [(np.eye(4), r"\(9, 9\)"), (np.triu(np.ones((9, 9))), "symmetric"), (-np.eye(9), "positive definite")],
)
def test_a_bad_initial_covariance_is_refused_naming_the_field(bad, match):
    with pytest.raises(gc.ScenarioError, match=f"p0_cov.*{match}"):
        gc.get_scenario("case1").replace(p0_cov=bad)


def test_the_rest_of_a_plan_from_its_own_nominal_state_has_the_plans_cost(case1_plan):
    sc, U = case1_plan
    roll = gc.CostEvaluator(sc).rollout(U)
    for j in range(sc.n_segments - 1):
        est = roll.poses[roll.ranging_steps[j]].ravel()
        r = gc.replan(sc, U, j, est, roll.covariances[j], budget=1)  # too small to move: the plan is kept
        assert r.cost == pytest.approx(roll.cost, abs=1e-9)  # the principle of optimality's bookkeeping
        better = gc.replan(sc, U, j, est, roll.covariances[j], budget=400)
        assert better.cost <= roll.cost + 1e-9
        np.testing.assert_array_equal(better.inputs[: 2 * sc.n_robots * (j + 1)], U[: 2 * sc.n_robots * (j + 1)])


def test_a_replanned_horizon_is_strictly_feasible_for_the_estimate(case1_plan):
    sc, U = case1_plan
    roll = gc.CostEvaluator(sc).rollout(U)
    est = roll.poses[roll.ranging_steps[0]].ravel() + np.tile([0.05, -0.04, 0.02], sc.n_robots)
    r = gc.replan(sc, U, 0, est, roll.covariances[0], budget=300)
    assert r.replanned and r.status == "replanned" and 0 < r.nfev <= 300
    rest = sc.replace(starts=est.reshape(-1, 3), segment_durations=sc.segment_durations[1:], p0_cov=roll.covariances[0])
    ev = gc.TrajectoryProblem(rest, "penalty").evaluate(r.inputs[2 * sc.n_robots :][None])
    assert ev.feasible[0] and ev.cost[0] == pytest.approx(r.cost, abs=1e-12)
    # one segment left: solved again onto the goals from the estimate, which the penalty problem confirms
    last = gc.replan(sc, U, sc.n_segments - 2, roll.poses[roll.ranging_steps[-2]].ravel(), roll.covariances[-2])
    assert last.status in ("re-solved onto the goals", "kept: the re-solved segment is not feasible for the estimate")


def test_replanning_at_a_budget_of_0_is_the_open_loop_validation_to_the_bit(case1_plan):
    sc, U = case1_plan
    for filt in ("ekf", "ukf"):
        a = gc.validate(sc, U, trials=96, seed=3, filter=filt, bootstrap=50)
        b = gc.validate(sc, U, trials=96, seed=3, filter=filt, bootstrap=50, replan=gc.Replanner(budget=0))
        assert a == b
    # and a hook that keeps every trial's inputs drives the per-trial path: the same bits again
    noise = Noise.draw(sc, 40, np.random.default_rng(1))
    plain = simulate(sc, U[None], noise, filter="ukf")
    kept = simulate(sc, U[None], noise, filter="ukf", replan=lambda sc, j, est, P, V, w: (V, w))
    for f in ("errors", "covariances", "estimates", "separation"):
        np.testing.assert_array_equal(getattr(plain, f), getattr(kept, f))


def test_replanning_changes_what_the_robots_drive_and_is_reproducible(case1_plan):
    sc, U = case1_plan
    noise = Noise.draw(sc, 12, np.random.default_rng(2))
    a = simulate(sc, U[None], noise, filter="ekf", replan=gc.Replanner(budget=100))
    b = simulate(sc, U[None], noise, filter="ekf", replan=gc.Replanner(budget=100))
    open_loop = simulate(sc, U[None], noise, filter="ekf")
    np.testing.assert_array_equal(a.errors, b.errors)
    assert not np.array_equal(a.errors, open_loop.errors)
    with pytest.raises(ValueError, match="tracking"):
        simulate(sc, U[None], noise, tracking=True, replan=gc.Replanner())


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"segment": 3}, "segment"),
        ({"method": "nope"}, "method"),
        ({"budget": -1}, "budget"),
        ({"covariance": np.eye(3)}, "covariance"),
    ],
)
def test_bad_replanning_arguments_are_one_clear_error(case1_plan, kwargs, match):
    sc, U = case1_plan
    args = {"segment": 0, "estimate": np.ravel(sc.starts), "covariance": sc.P0} | kwargs
    seg, est, cov = args.pop("segment"), args.pop("estimate"), args.pop("covariance")
    with pytest.raises(ValueError, match=match):
        gc.replan(sc, U, seg, est, cov, **args)
