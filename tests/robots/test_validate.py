"""Monte-Carlo validation with a real EKF."""

from __future__ import annotations

import json

import numpy as np
import pytest

import globalcoop as gc
from globalcoop.cli import main


def shrunk(sc, eps):
    return sc.replace(
        sigma_v=sc.sigma_v * eps, sigma_w=sc.sigma_w * eps, sigma_range=sc.sigma_range * eps, p0_std=sc.p0_std * eps
    )


def test_small_noise_empirical_covariance_approaches_the_prediction():
    # as the noise shrinks the linearisation becomes exact: the sample covariance of the errors
    # tends to the planned P_m, up to sampling error (sd of ln det ~ sqrt(2 d / T) = 0.07 here);
    # at full noise the straight path's 1-degree heading uncertainty makes it clearly worse
    sc = gc.get_scenario("case1")
    U = sc.initial_guess("straight")
    full = gc.validate(sc, U, trials=4000, seed=5)
    small = gc.validate(shrunk(sc, 1e-3), U, trials=4000, seed=5)
    assert abs(small.empirical_logdet - small.predicted_logdet) < 0.25
    assert full.empirical_logdet - full.predicted_logdet > 1.0
    assert small.empirical_interval[0] <= small.predicted_logdet + 0.1


def test_nees_in_its_interval_in_the_linear_gaussian_limit():
    sc = shrunk(gc.get_scenario("case1"), 1e-4)
    v = gc.validate(sc, sc.initial_guess("arc"), trials=1500, seed=2)
    assert v.consistent and v.nees_interval[0] <= v.nees_mean <= v.nees_interval[1]
    assert abs(v.nees_mean - 9) < 0.3 and v.filter_logdet == pytest.approx(v.predicted_logdet, abs=1e-3)


def test_same_seed_same_figures_whatever_n_jobs():
    sc = gc.get_scenario("case1")
    U = sc.initial_guess()
    a = gc.validate(sc, U, trials=600, seed=9)
    b = gc.validate(sc, U, trials=600, seed=9, n_jobs=2)
    assert a == b
    c = gc.validate(sc, U, trials=600, seed=10)
    assert c.empirical_logdet != a.empirical_logdet
    t = gc.validate(sc, U, trials=600, seed=9, tracking=True)
    assert t.tracking and t.empirical_logdet != a.empirical_logdet


def test_bad_arguments():
    sc = gc.get_scenario("case1")
    with pytest.raises(ValueError, match="trials"):
        gc.validate(sc, sc.initial_guess(), trials=1)
    with pytest.raises(ValueError, match="U"):
        gc.validate(sc, np.zeros(5))
    with pytest.raises(ValueError, match="n_jobs"):
        gc.validate(sc, sc.initial_guess(), n_jobs=0)


def test_validate_command(tmp_path, capsys):
    sc = gc.get_scenario("case1")
    r = gc.minimize(sc, "slsqp", budget=400, seed=0)
    recs = [
        {
            "scenario": "case1",
            "guess": "straight",
            "method": "slsqp",
            "constraints": "repair",
            "seed": 0,
            "fun": r.fun,
            "feasible": True,
            "nfev": r.nfev,
            "njev": r.njev,
            "wall_time": 1.0,
            "x": list(r.x),
            "history": list(map(list, r.history)),
            "error": None,
            "options": {},
            "versions": {},
            "initial_cost": -54.11953189052775,
        },
    ]
    (tmp_path / "runs.jsonl").write_text("".join(json.dumps(x) + "\n" for x in recs))
    assert main(["validate", str(tmp_path), "--trials", "200"]) == 0
    md = (tmp_path / "validation.md").read_text()
    assert "case1, ekf, open-loop" in md and "over straight: predicted" in md and "empirical" in md
    assert (tmp_path / "validation.csv").read_text().count("\n") == 5  # header + 2 trajectories x 2 controls
    assert main(["validate", str(tmp_path / "nowhere")]) == 2


def test_too_few_trials_warn_and_the_bias_is_the_wishart_closed_form():
    import warnings

    from globalcoop.robots.montecarlo import TRIALS_PER_DIMENSION, empirical_logdet, sample_logdet_bias

    # the closed form against a direct simulation of Gaussian errors
    rng = np.random.default_rng(0)
    errors = rng.standard_normal((4000, 50, 15))
    assert empirical_logdet(errors).mean() == pytest.approx(sample_logdet_bias(50, 15), abs=0.05)
    sc = gc.get_scenario("case1")
    with pytest.warns(UserWarning, match="too few for valid intervals"):
        v = gc.validate(sc, sc.initial_guess(), trials=50, seed=0)
    assert not v.enough_trials and v.logdet_bias == pytest.approx(sample_logdet_bias(50, 9))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # enough trials: no warning
        v = gc.validate(sc, sc.initial_guess(), trials=TRIALS_PER_DIMENSION * 9, seed=0)
    assert v.enough_trials
