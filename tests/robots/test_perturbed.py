"""The noise-aware planning criteria (``objective="perturbed"`` and ``"unscented"``): their values, their
determinism, and runs on them."""

from __future__ import annotations

import numpy as np
import pytest
from oracle import oracle_perturbed, oracle_unscented

import globalcoop as gc
from globalcoop.robots.perturbed import PerturbedObjective, input_sigmas

CRITERIA = [("perturbed", False, oracle_perturbed), ("unscented", True, oracle_unscented)]


@pytest.mark.parametrize("name", ["case1", "case2"])
@pytest.mark.parametrize(("kind", "unscented", "oracle"), CRITERIA)
def test_the_criterion_at_the_straight_guess_is_the_step_by_step_sum(name, kind, unscented, oracle):
    sc = gc.get_scenario(name)
    U = sc.initial_guess("straight")
    value = PerturbedObjective(sc, unscented=unscented)(U[None])[0]
    assert value == pytest.approx(oracle(sc, U), abs=1e-7)
    # not the planned cost: the curvature term is there
    assert abs(value - gc.CostEvaluator(sc).cost(U)) > 1e-3


def test_the_unscented_plan_lies_between_its_sigma_points_and_the_second_order_form_need_not():
    """Where C has a cusp (line-test-3's straight guess: five robots on a line, every offset gains
    information), the second-order form runs far below every value C takes near U; the unscented one is a
    mean of C at its sigma points, so it stays within them. Closed form for a quadratic: both are exact."""
    sc = gc.get_scenario("line-test-3")
    U = sc.initial_guess("straight")
    ev = gc.CostEvaluator(sc)
    L = sc.dim
    s = input_sigmas(sc) * np.sqrt(L)
    sigma_points = ev.cost_batch(np.concatenate([U + np.diag(s), U - np.diag(s)]))
    ut = PerturbedObjective(sc, unscented=True)(U[None])[0]
    assert sigma_points.min() <= ut <= sigma_points.max()
    assert PerturbedObjective(sc)(U[None])[0] < sigma_points.min() - 100.0

    class Quadratic:  # C(U) = sum a_k U_k^2: E[C(U + d)] = C(U) + sum a_k s_k^2 exactly
        a = np.linspace(0.5, 2.0, L)

        def cost_batch(self, X):
            return (self.a * np.asarray(X) ** 2).sum(axis=1)

    q, s0 = Quadratic(), input_sigmas(sc)
    exact = q.cost_batch(U[None])[0] + (q.a * s0**2).sum()
    for unscented in (False, True):
        assert PerturbedObjective(sc, q, unscented=unscented)(U[None])[0] == pytest.approx(exact, rel=1e-12)


def test_the_offsets_are_the_segment_means_of_the_step_noises():
    sc = gc.make_formation(2, 3, segment_durations=(4.0, 10.0, 6.0))
    s = input_sigmas(sc).reshape(3, 2, 2)  # segment, robot, (V, w)
    for j, K in enumerate(sc.steps):
        np.testing.assert_allclose(s[j, :, 0], sc.sigma_v / np.sqrt(K))
        np.testing.assert_allclose(s[j, :, 1], sc.sigma_w / np.sqrt(K))


@pytest.mark.parametrize("unscented", [False, True])
def test_the_criterion_is_deterministic_and_batch_independent(unscented):
    sc = gc.get_scenario("case1")
    U = sc.initial_guess() + np.random.default_rng(0).normal(0, 0.01, (5, sc.dim))
    a = PerturbedObjective(sc, unscented=unscented)(U)
    b = np.concatenate([PerturbedObjective(sc, unscented=unscented)(U[i : i + 1]) for i in range(5)])
    assert (a == b).all() and np.isfinite(a).all()
    U[2, 0] = np.nan
    assert np.isinf(PerturbedObjective(sc, unscented=unscented)(U)[2])


@pytest.mark.parametrize(("method", "kind"), [("cmaes", "perturbed"), ("slsqp", "perturbed"), ("cmaes", "unscented")])
def test_a_run_on_the_criterion_respects_the_budget_and_the_tolerances(method, kind):
    sc = gc.get_scenario("case1")
    prob = gc.TrajectoryProblem(sc, "repair", objective=kind)
    assert not prob.has_smooth_constraints  # the exact gradients are the planned cost's
    r = gc.minimize(prob, method, budget=600, seed=0)
    assert r.nfev <= 600 and r.feasible
    assert r.fun == pytest.approx(PerturbedObjective(sc, unscented=kind == "unscented")(r.x[None])[0], abs=1e-12)
    again = gc.minimize(gc.TrajectoryProblem(sc, "repair", objective=kind), method, budget=600, seed=0)
    assert again.fun == r.fun and (again.x == r.x).all()


def test_monte_carlo_settings_are_refused_for_it():
    with pytest.raises(gc.GlobalcoopError, match="trials"):
        gc.TrajectoryProblem(gc.get_scenario("case1"), objective="perturbed", trials=50)


@pytest.mark.parametrize(("kind", "unscented"), [("perturbed", False), ("unscented", True)])
def test_an_experiment_on_the_criterion_records_and_reports_it(tmp_path, kind, unscented):
    from globalcoop.cli import main
    from globalcoop.experiment import read_runs

    exp = tmp_path / "e.toml"
    exp.write_text(
        '[experiment]\nname = "pert"\nscenarios = ["case1"]\nmethods = ["sa"]\nseeds = 2\nbudget = 60\n'
        f'[experiment.objective]\nkind = "{kind}"\n'
    )
    assert main(["run", str(exp), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    recs = read_runs(tmp_path / "o" / "runs.jsonl")
    sc = gc.get_scenario("case1")
    for r in recs:
        crit = PerturbedObjective(sc, unscented=unscented)
        assert r["objective"] == kind and r["objective_options"] == {} and r["feasible"]
        assert r["fun"] == pytest.approx(crit(np.array([r["x"]]))[0], abs=1e-12)
        assert r["planned_cost"] == pytest.approx(gc.CostEvaluator(sc).cost(np.array(r["x"])), abs=1e-12)
        assert r["initial_cost"] == pytest.approx(crit(sc.initial_guess()[None])[0], abs=1e-12)
    assert main(["report", str(tmp_path / "o")]) == 0
    exp.write_text(exp.read_text() + "trials = 50\n")
    assert main(["run", str(exp), "--out", str(tmp_path / "p"), "--quiet"]) == 2


def test_plan_then_refine_starts_from_a_run_directorys_best_trajectory(tmp_path):
    """``gc.best_run`` finds the best strictly feasible planned trajectory of a scenario in a run directory;
    a run on another objective starts there (``x0``), and is refused a directory that defines the scenario
    otherwise or holds no such run."""
    plan = gc.Experiment(name="plan", scenarios=["case1"], methods=["sa", "de"], seeds=2, budget=200)
    gc.run_experiment(plan, tmp_path / "plan", quiet=True)
    from globalcoop.experiment import read_runs

    recs = [r for r in read_runs(tmp_path / "plan" / "runs.jsonl") if r["feasible"]]
    best = gc.best_run(tmp_path / "plan", gc.get_scenario("case1"))
    assert best["fun"] == min(r["fun"] for r in recs)
    sc = gc.get_scenario("case1")
    refine = gc.TrajectoryProblem(sc, "repair", objective="perturbed")
    x0 = refine.from_full(np.array(best["x"]))
    r = gc.minimize(refine, "cmaes", budget=300, seed=0, x0=x0)
    assert r.feasible and r.fun <= PerturbedObjective(sc)(np.array([best["x"]]))[0]
    with pytest.raises(gc.GlobalcoopError, match="other numbers"):
        gc.best_run(tmp_path / "plan", sc.replace(sigma_range=0.2))
    with pytest.raises(gc.GlobalcoopError, match="no strictly feasible"):
        gc.best_run(tmp_path / "plan", "case2")
    with pytest.raises(gc.GlobalcoopError, match="not a run directory"):
        gc.best_run(tmp_path, "case1")


@pytest.mark.parametrize("objective", ["perturbed", "unscented", "monte-carlo"])
def test_plan_then_refine_spends_one_budget_and_ends_strictly_feasible(objective):
    sc = gc.get_scenario("case1")
    settings = {"trials": 20, "seed": 0} if objective == "monte-carlo" else {}
    prob = gc.TrajectoryProblem(sc, "repair", objective=objective, **settings)
    budget = 400 if objective == "perturbed" else 60
    r = gc.plan_then_refine(prob, budget=budget, seed=3, plan_share=0.5)
    assert r.nfev <= budget and r.feasible and r.method == "cmaes>cmaes"
    assert r.history[0][0] <= budget // 2 < r.history[-1][0] <= budget  # the planning run's, then the refinement's
    again = gc.plan_then_refine(
        gc.TrajectoryProblem(sc, "repair", objective=objective, **settings), budget=budget, seed=3, plan_share=0.5
    )
    assert again.fun == r.fun and (again.x == r.x).all()
    if objective != "monte-carlo":
        crit = PerturbedObjective(sc, unscented=objective == "unscented")
        assert r.fun == pytest.approx(crit(r.x[None])[0], abs=1e-12)


def test_plan_then_refine_spends_at_most_the_shares_complement_on_the_dear_objective():
    """A planning run that stops short (CMA-ES converged, or a generation did not fit) leaves its unspent
    planned evaluations unspent: the dear objective gets ``budget - round(plan_share * budget)`` at most."""
    sc = gc.get_scenario("case1")
    prob = gc.TrajectoryProblem(sc, "repair", objective="monte-carlo", trials=20, seed=0)
    budget, share = 2000, 0.99  # CMA-ES's generations of 12 do not divide 1,980: the plan stops short of it
    r = gc.plan_then_refine(prob, budget=budget, seed=3, plan_share=share)
    plan_nfev = int(r.message.split("(")[1].split(" ")[0])
    assert plan_nfev < round(share * budget)
    assert 0 < prob.nfev <= budget - round(share * budget) and r.nfev == plan_nfev + prob.nfev


def test_plan_then_refine_refuses_what_it_cannot_do():
    sc = gc.get_scenario("case1")
    with pytest.raises(gc.GlobalcoopError, match="planned cost"):
        gc.plan_then_refine(gc.TrajectoryProblem(sc), budget=100, seed=0)
    pert = gc.TrajectoryProblem(sc, objective="perturbed")
    for share in (0.0, 1.0, 1.5):
        with pytest.raises(gc.GlobalcoopError, match="plan_share"):
            gc.plan_then_refine(pert, budget=100, seed=0, plan_share=share)
    with pytest.raises(gc.GlobalcoopError, match="budget"):
        gc.plan_then_refine(pert, budget=1, seed=0)
