"""The separability probe and the coordinate-wise search, against closed-form facts."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import globalcoop as gc
from globalcoop.optimize.base import Objective
from globalcoop.optimize.coordinate import probe_pairs, separability_probe

D = 10
SHIFT = np.linspace(-3.1, 2.7, D)
BOX = ([-5.0] * D, [5.0] * D)
ROTATION = np.linalg.qr(np.random.default_rng(3).standard_normal((D, D)))[0]


def rastrigin(X):
    """Separable, 10^D local minima, the global one 0 at SHIFT (a closed-form optimum)."""
    Z = X - SHIFT
    return (10 + Z**2 - 10 * np.cos(2 * np.pi * Z)).sum(axis=1)


def rotated_ellipsoid(X):
    Z = (X - SHIFT) @ ROTATION.T
    return (10.0 ** np.linspace(0, 3, D) * Z**2).sum(axis=1)


def slope(X):
    """Linear, separable: the minimum -(sum of the box's widths) on the box's corner (5, -5, 5, ...)."""
    signs = np.where(np.arange(X.shape[1]) % 2, 1.0, -1.0)
    return (signs * X).sum(axis=1)


@pytest.mark.parametrize("d", [2, 3, 4, 5, 6, 9, 20])
def test_probe_pairs_cross_every_coordinate_at_most_twice_d_pairs_and_all_of_them_up_to_five(d):
    pairs = probe_pairs(d)
    assert len(pairs) == len(set(pairs)) <= 2 * d and all(0 <= i < j < d for i, j in pairs)
    counts = np.bincount(np.ravel(pairs), minlength=d)
    assert counts.min() >= (1 if d == 2 else 2)
    if d <= 5:
        assert pairs == list(itertools.combinations(range(d), 2))


def _probe(f, d=D, x0=None):
    problem = gc.FunctionProblem(f, ([-5.0] * d, [5.0] * d))
    obj = Objective(problem, 10_000)
    x0 = np.zeros(d) if x0 is None else x0
    return separability_probe(obj, x0), obj.nfev


def test_the_probe_tells_separable_from_coupled_and_charges_what_it_evaluates():
    assert _probe(rastrigin) == (True, D + len(probe_pairs(D)) + 1)  # (the start's value was not yet known)
    assert _probe(slope)[0] and _probe(lambda X: np.exp(X).sum(axis=1) + 1e6)[0]
    assert not _probe(rotated_ellipsoid)[0]
    # one coupled pair the probe crosses, (0, 1), is enough; a product is not separable
    assert not _probe(lambda X: rastrigin(X) + 1e-3 * X[:, 0] * X[:, 1])[0]
    assert not _probe(lambda X: np.prod(X + 7.0, axis=1))[0]
    assert not _probe(lambda X: np.where(X[:, 0] > 0.2, np.inf, rastrigin(X)))[0]  # a non-finite value: no
    assert _probe(lambda X: (X - 0.3) ** 2 @ np.ones(1), d=1) == (True, 0)  # one variable: no test


@pytest.mark.parametrize("d", [2, 10])
def test_coordinate_reaches_the_global_minimum_of_separable_rastrigin_and_the_corner_of_a_slope(d):
    box = ([-5.0] * d, [5.0] * d)
    shift = SHIFT[:d]

    def f(X):
        Z = X - shift
        return (10 + Z**2 - 10 * np.cos(2 * np.pi * Z)).sum(axis=1)

    r = gc.minimize(f, "coordinate", bounds=box, budget=1000 * d, seed=0)
    assert r.fun < 1e-10 and np.max(np.abs(r.x - shift)) < 1e-6 and r.nfev <= 1000 * d
    s = gc.minimize(slope, "coordinate", bounds=box, budget=1000 * d, seed=0)
    assert s.fun == -5.0 * d and np.array_equal(np.abs(s.x), np.full(d, 5.0))


def test_coordinate_is_coordinate_descent_elsewhere_never_worse_than_its_start_and_seed_free():
    r = gc.minimize(rotated_ellipsoid, "coordinate", bounds=BOX, budget=3000, seed=0, x0="centre")
    start = float(rotated_ellipsoid(np.zeros((1, D)))[0])
    assert r.fun < start and r.nfev <= 3000
    assert r.fun == pytest.approx(float(rotated_ellipsoid(r.x[None])[0]), rel=1e-12)
    again = gc.minimize(rotated_ellipsoid, "coordinate", bounds=BOX, budget=3000, seed=9, x0="centre", n_jobs=2)
    assert (again.fun, again.x.tolist()) == (r.fun, r.x.tolist())
    one = gc.minimize(rastrigin, "coordinate", bounds=BOX, budget=8000, seed=0, options={"passes": 1})
    assert one.nit == 1 and one.fun < 1e-10


def test_auto_runs_coordinate_on_a_separable_problem_and_the_rest_of_the_budget_goes_on():
    a = gc.minimize(rastrigin, "auto", bounds=BOX, budget=10_000, seed=4)
    assert a.nfev == 10_000 and a.fun < 1e-10
    assert "auto ran coordinate (" in a.message and "then cmaes" in a.message
    b = gc.minimize(rastrigin, "auto", bounds=BOX, budget=10_000, seed=4, n_jobs=2)
    assert (b.fun, b.x.tolist(), b.message) == (a.fun, a.x.tolist(), a.message)
    # the probe found it separable; without the probes, cmaes alone, which misses the global minimum here
    c = gc.minimize(rastrigin, "auto-dim", bounds=BOX, budget=10_000, seed=4)
    assert c.message.startswith("evaluation budget spent; auto ran cmaes:") and c.fun > 0.5


@pytest.mark.parametrize("d", [8, 10])
def test_on_a_coupled_problem_auto_spends_the_probe_and_then_runs_cmaes_on_the_rest(d):
    rotation = np.linalg.qr(np.random.default_rng(d).standard_normal((d, d)))[0]

    def f(X):
        return (10.0 ** np.linspace(0, 2, d) * ((X - 0.4) @ rotation.T) ** 2).sum(axis=1)

    box, budget = ([-2.0] * d, [2.0] * d), 100 * d
    cost = d + len(probe_pairs(d))
    a = gc.minimize(f, "auto", bounds=box, budget=budget, seed=5, options={"basins": "none"})  # (the next probe)
    b = gc.minimize(f, "cmaes", bounds=box, budget=budget - cost, seed=5)
    assert a.nfev == budget and a.message == b.message.replace("; ", "; auto ran cmaes: ", 1)
    assert (a.fun, a.x.tolist()) == (b.fun, b.x.tolist())


def test_problems_that_go_to_de_are_not_probed_de_reaches_their_separable_targets_itself():
    box = ([-5.0] * 5, [5.0] * 5)
    a = gc.minimize(rastrigin, "auto", bounds=BOX, budget=10_000, seed=4, options={"small_dim": 10})
    assert a.message.startswith("evaluation budget spent; auto ran de:")

    def first_five(X):  # rastrigin's first 5 coordinates, the others at their optimum
        return rastrigin(np.hstack([X, np.tile(SHIFT[5:], (len(X), 1))]))

    small = gc.minimize(first_five, "auto", bounds=box, budget=5000, seed=1)
    direct = gc.minimize(first_five, "de", bounds=box, budget=5000, seed=1)
    assert (small.fun, small.nfev, small.x.tolist()) == (direct.fun, direct.nfev, direct.x.tolist())
