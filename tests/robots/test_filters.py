"""The Monte-Carlo filters and the Monte-Carlo objective: against a step-by-step oracle, in the limits they have."""

from __future__ import annotations

import json

import numpy as np
import pytest
from oracle import oracle_filter_trial

import globalcoop as gc
from globalcoop.cli import main
from globalcoop.robots.montecarlo import CHUNK, FILTERS, Noise, _chunk, simulate

FAST = pytest.mark.parametrize("filter", FILTERS)


def shrunk(sc, eps):
    return sc.replace(
        sigma_v=sc.sigma_v * eps, sigma_w=sc.sigma_w * eps, sigma_range=sc.sigma_range * eps, p0_std=sc.p0_std * eps
    )


@FAST
def test_batched_filters_agree_with_the_step_by_step_oracle(filter):
    # two trajectories (one turning) share the same draws; every trial matches the oracle's, to rounding
    sc = gc.get_scenario("case1")
    U = np.stack([sc.initial_guess("straight"), sc.initial_guess("arc")])
    noise = Noise.draw(sc, 3, np.random.default_rng(4))
    sim = simulate(sc, U, noise, filter=filter)
    assert sim.errors.shape == (2, 3, 9) and sim.covariances.shape == (2, 3, 9, 9)
    for i in range(2):
        for t in range(3):
            err, P = oracle_filter_trial(sc, U[i], noise.start[t], noise.odometry[t], noise.ranges[t], filter)
            np.testing.assert_allclose(sim.errors[i, t], err, rtol=0, atol=1e-10)
            np.testing.assert_allclose(sim.covariances[i, t], P, rtol=1e-8, atol=1e-14)


def test_filters_differ_where_the_ranges_are_nonlinear():
    sc = gc.get_scenario("case1")
    noise = Noise.draw(sc, 5, np.random.default_rng(0))
    errs = [simulate(sc, sc.initial_guess()[None], noise, filter=f).errors for f in FILTERS]
    assert not np.allclose(errs[0], errs[1]) and not np.allclose(errs[0], errs[2])


@FAST
def test_each_filter_is_consistent_in_the_small_noise_limit(filter):
    # linear-Gaussian limit: NEES ~ chi2(3n) per trial, its mean inside the chi-square interval, and so
    # are its observable and unobservable parts; the pooled errors' ln det meets the filter's own
    sc = shrunk(gc.get_scenario("case1"), 1e-4)
    v = gc.validate(sc, sc.initial_guess("arc"), trials=1500, seed=2, filter=filter)
    assert v.filter == filter and v.consistent
    assert v.nees_interval[0] <= v.nees_mean <= v.nees_interval[1]
    assert v.nees_observable_interval[0] <= v.nees_observable <= v.nees_observable_interval[1]
    assert v.nees_unobservable_interval[0] <= v.nees_unobservable <= v.nees_unobservable_interval[1]
    assert v.nees_bootstrap[0] < v.nees_mean < v.nees_bootstrap[1]
    assert v.filter_logdet == pytest.approx(v.predicted_logdet, abs=1e-3)
    assert v.empirical_interval[0] - 0.05 <= v.filter_logdet <= v.empirical_interval[1] + 0.05


def test_filter_logdet_is_the_logdet_of_the_trial_averaged_covariance():
    sc = gc.get_scenario("case1")
    U = sc.initial_guess()
    v = gc.validate(sc, U, trials=200, seed=7)
    # validate draws its one chunk from the first child of the seed
    err, P, _ = _chunk(sc, U, 200, np.random.SeedSequence(7).spawn(2)[0], "ekf", False, None)
    assert 200 <= CHUNK
    assert v.filter_logdet == pytest.approx(np.linalg.slogdet(P.mean(axis=0))[1], abs=1e-12)
    assert v.mean_filter_logdet == pytest.approx(np.mean([np.linalg.slogdet(p)[1] for p in P]), abs=1e-12)
    e = err - err.mean(axis=0)
    assert v.empirical_logdet == pytest.approx(np.linalg.slogdet(e.T @ e / 199)[1], abs=1e-10)
    nees = np.einsum("ti,ti->t", err, np.linalg.solve(P, err[..., None])[..., 0])
    assert v.nees_mean == pytest.approx(nees.mean(), rel=1e-12)
    # the split adds up to the whole
    assert v.nees_observable + v.nees_unobservable == pytest.approx(v.nees_mean, rel=1e-10)
    # Jensen: the mean of ln det P lies below the ln det of the mean P
    assert v.mean_filter_logdet < v.filter_logdet


def test_the_unscented_update_is_consistent_where_the_ekf_is_not():
    # case1 straight, open-loop, 2,000 trials: the EKF's excess NEES comes from the ranges' nonlinearity
    sc = gc.get_scenario("case1")
    U = sc.initial_guess("straight")
    ukf = gc.validate(sc, U, trials=2000, seed=0, filter="ukf")
    ekf = gc.validate(sc, U, trials=2000, seed=0, filter="ekf")
    assert 8.6 <= ukf.nees_mean <= 9.6
    assert 9.6 < ekf.nees_mean < 10.6 and not ekf.consistent
    # overconfidence proper: the EKF's real errors exceed its averaged P by more than the UKF's do
    assert ekf.empirical_logdet - ekf.filter_logdet > ukf.empirical_logdet - ukf.filter_logdet > 0


def test_validate_refuses_bad_filters_and_too_few_trials():
    sc = gc.get_scenario("case1")
    with pytest.raises(ValueError, match="filter"):
        gc.validate(sc, sc.initial_guess(), filter="pf")
    with pytest.raises(ValueError, match="trials"):
        gc.validate(sc, sc.initial_guess(), trials=9)  # 3n = 9 states need 10
    assert gc.validate(sc, sc.initial_guess(), trials=10).trials == 10


# ------------------------------------------------------------- Monte-Carlo objective
def test_monte_carlo_objective_is_deterministic_for_its_seed():
    sc = gc.get_scenario("case1")
    a = gc.TrajectoryProblem(sc, "repair", objective="monte-carlo", trials=20, seed=3)
    b = gc.TrajectoryProblem(sc, "repair", objective="monte-carlo", trials=20, seed=3)
    c = gc.TrajectoryProblem(sc, "repair", objective="monte-carlo", trials=20, seed=4)
    X = np.vstack([a.initial_guess(), a.random_starts(np.random.default_rng(1), 4)])
    fa = a.evaluate(X).cost
    # the same candidates in another order and batch give the same values, bit for bit
    fb = np.concatenate([b.evaluate(X[::-1][:2]).cost, b.evaluate(X[::-1][2:]).cost])[::-1]
    assert np.array_equal(fa, fb) and np.all(np.isfinite(fa))
    assert not np.array_equal(fa, c.evaluate(X).cost)
    # every evaluation runs `trials` simulations and is counted as one evaluation
    assert a.nfev == 5 and a.simulations == 100


def test_monte_carlo_objective_is_the_empirical_criterion_of_validate():
    # the same draws through validate's machinery give the same number
    sc = gc.get_scenario("case1")
    prob = gc.TrajectoryProblem(sc, "penalty", objective="monte-carlo", trials=30, seed=11, filter="ukf")
    U = sc.initial_guess("arc")
    noise = Noise.draw(sc, 30, np.random.default_rng(np.random.SeedSequence(11)))
    err = simulate(sc, U[None], noise, filter="ukf").errors[0]
    e = err - err.mean(axis=0)
    assert prob.evaluate(U[None]).cost[0] == pytest.approx(np.linalg.slogdet(e.T @ e / 29)[1], abs=1e-10)
    assert prob.monte_carlo.filter == "ukf" and not prob.has_smooth_constraints


def test_monte_carlo_objective_refuses_bad_settings():
    sc = gc.get_scenario("case1")
    with pytest.raises(ValueError, match="trials"):
        gc.TrajectoryProblem(sc, objective="monte-carlo", trials=9)
    with pytest.raises(ValueError, match="filter"):
        gc.TrajectoryProblem(sc, objective="monte-carlo", filter="kalman")
    with pytest.raises(ValueError, match="tracking"):
        gc.TrajectoryProblem(sc, objective="monte-carlo", tracking="yes")
    with pytest.raises(ValueError, match="objective"):
        gc.TrajectoryProblem(sc, objective="empirical")
    with pytest.raises(ValueError, match="trials: only for objective='monte-carlo'"):
        gc.TrajectoryProblem(sc, trials=100)


def test_same_seed_same_monte_carlo_run_with_one_or_two_workers():
    sc = gc.get_scenario("case1")
    prob = gc.TrajectoryProblem(sc, "repair", objective="monte-carlo", trials=16)
    runs = [gc.minimize(prob, "cmaes", budget=60, seed=2, n_jobs=k) for k in (1, 2)]
    assert runs[0].fun == runs[1].fun and np.array_equal(runs[0].x, runs[1].x)


def test_a_short_cmaes_run_on_the_monte_carlo_objective_localises_better_than_the_guess():
    # planned for the filter that runs, checked on independent draws: beats the straight guess by > 1 nat
    sc = gc.get_scenario("case1")
    prob = gc.TrajectoryProblem(sc, "repair", objective="monte-carlo", trials=64, seed=0)
    r = gc.minimize(prob, "cmaes", budget=600, seed=1, options={"sigma0": 0.01})
    assert r.feasible and r.nfev <= 600 and prob.simulations == 64 * prob.nfev
    guess = gc.validate(sc, sc.initial_guess("straight"), trials=1000, seed=99)
    found = gc.validate(sc, r.x, trials=1000, seed=99)
    assert guess.empirical_logdet - found.empirical_logdet > 1.0


def test_the_monte_carlo_objective_from_an_experiment_file(tmp_path):
    exp = tmp_path / "mc.toml"
    exp.write_text(
        '[experiment]\nscenarios = ["case1"]\nmethods = ["cmaes"]\nconstraints = ["repair"]\nseeds = [1]\n'
        'budget = 30\n[experiment.objective]\nkind = "monte-carlo"\ntrials = 12\nfilter = "iekf"\n'
    )
    assert main(["run", str(exp), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    (rec,) = [json.loads(x) for x in (tmp_path / "out" / "runs.jsonl").read_text().splitlines()]
    assert rec["objective"] == "monte-carlo" and rec["simulations"] == 12 * rec["nfev"]
    assert rec["objective_options"] == {"trials": 12, "filter": "iekf", "tracking": False, "seed": 0}
    prob = gc.TrajectoryProblem(gc.get_scenario("case1"), objective="monte-carlo", trials=12, filter="iekf")
    assert rec["fun"] == pytest.approx(prob.monte_carlo(np.array(rec["x"])[None])[0], abs=1e-9)
    assert rec["planned_cost"] == pytest.approx(gc.CostEvaluator(gc.get_scenario("case1")).cost(rec["x"]))
    # the objective is part of a cell's identity: a changed one sets the old record aside and runs again
    exp.write_text(exp.read_text().replace("trials = 12", "trials = 13"))
    assert main(["run", str(exp), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    (rec,) = [json.loads(x) for x in (tmp_path / "out" / "runs.jsonl").read_text().splitlines()]
    assert rec["objective_options"]["trials"] == 13
    assert len(list((tmp_path / "out").glob("runs.jsonl.changed-*"))) == 1


@pytest.mark.parametrize(
    "table, message",
    [
        ('kind = "sampled"', "kind"),
        ('kind = "monte-carlo"\ntrials = 5', "trials"),
        ('kind = "monte-carlo"\nfilter = "pf"', "filter"),
        ('kind = "monte-carlo"\nruns = 5', "unknown key 'runs'"),
        ("trials = 50", "only for kind = 'monte-carlo'"),
    ],
)
def test_bad_objective_tables_name_the_field_and_file(tmp_path, capsys, table, message):
    exp = tmp_path / "bad.toml"
    exp.write_text(
        '[experiment]\nscenarios = ["case1"]\nmethods = ["cmaes"]\nconstraints = ["repair"]\nseeds = 1\n'
        f"budget = 30\n[experiment.objective]\n{table}\n"
    )
    assert main(["run", str(exp), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "bad.toml" in err and "objective" in err and message in err


def test_validate_command_takes_a_filter(tmp_path, capsys):
    sc = gc.get_scenario("case1")
    rec = {
        "scenario": "case1",
        "guess": "straight",
        "method": "cmaes",
        "constraints": "repair",
        "seed": 0,
        "fun": -54.0,
        "feasible": True,
        "nfev": 1,
        "njev": 0,
        "wall_time": 1.0,
        "x": list(sc.initial_guess("arc")),
        "history": [],
        "error": None,
        "options": {},
        "versions": {},
        "initial_cost": -54.11953189052775,
    }
    (tmp_path / "runs.jsonl").write_text(json.dumps(rec) + "\n")
    assert main(["validate", str(tmp_path), "--trials", "50", "--filter", "all"]) == 0
    csv = (tmp_path / "validation.csv").read_text()
    assert csv.count("\n") == 1 + 2 * 3 * 2  # 2 trajectories x 3 filters x 2 controls
    md = (tmp_path / "validation.md").read_text()
    assert "case1, ukf, tracking" in md and "Which gap means what" in md
    assert main(["validate", str(tmp_path), "--filter", "pf"]) == 2
