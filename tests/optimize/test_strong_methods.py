"""The strong ``de``, ``ga``, ``sa`` and ``cmaes`` against their papers' rules and a reference implementation.

- ``sa`` with one chain and no local phase visits exactly the points scipy's
  ``dual_annealing`` visits from the same generator (the oracle: scipy's own
  step-by-step implementation of the same rules);
- its local phase's gradient is scipy's forward difference, to the bit;
- ``de`` shrinks its population on L-SHADE's linear rule and stays in the box;
- ``cmaes``'s BIPOP restarts double the large population and interleave small ones;
- ``ga`` breeds two offspring a family, one family a batch;
- each spends its budget exactly.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import dual_annealing

import globalcoop as gc
from globalcoop.optimize.annealing import _forward_points
from globalcoop.optimize.shade import _lehmer

STRONG = ("de", "ga", "sa", "cmaes")


class Recorder:
    """A vectorised function that keeps every batch it is asked for."""

    def __init__(self, f):
        self.f, self.batches = f, []

    def __call__(self, X):
        X = np.atleast_2d(X)
        self.batches.append(X.copy())
        return self.f(X)


def rastrigin(X):
    X = np.atleast_2d(X)
    return 10 * X.shape[1] + (X**2 - 10 * np.cos(2 * np.pi * X)).sum(axis=1)


def test_sa_visits_exactly_what_scipys_dual_annealing_visits():
    d, budget, x0 = 3, 400, np.array([0.3, 0.6, 0.9])
    f = lambda X: rastrigin(4 * np.atleast_2d(X) - 2)  # noqa: E731
    ours = Recorder(f)
    gc.minimize(
        ours,
        "sa",
        bounds=([0.0] * d, [1.0] * d),
        budget=budget,
        seed=7,
        x0=x0,
        options={"chains": 1, "local_search": False, "scale": 1.0},
    )
    seen = []

    def scalar(x):
        seen.append(np.array(x))
        return float(f(x[None])[0])

    rng = np.random.default_rng(np.random.SeedSequence(7))  # what minimize hands the method for seed 7
    dual_annealing(scalar, [(0.0, 1.0)] * d, x0=x0, maxfun=budget - 1, rng=rng, no_local_search=True)
    visited = np.vstack(ours.batches)[1:]  # minimize's own evaluation of x0 first
    n = min(len(visited), len(seen))
    assert n >= budget - 3
    np.testing.assert_array_equal(visited[:n], np.vstack(seen)[:n])


def test_sa_local_gradient_is_scipys_forward_difference():
    from scipy.optimize._numdiff import approx_derivative

    rng = np.random.default_rng(0)
    f = lambda x: float(rastrigin(x[None])[0])  # noqa: E731
    for x in [rng.uniform(0, 10, 5), np.array([0.0, 10.0, 5.0, 1e-3, 10 - 1e-9])]:
        X = _forward_points(x, 10.0)
        F = np.array([f(r) for r in X])
        h = np.diag(X[1:] - x)
        ours = (F[1:] - F[0]) / h
        ref = approx_derivative(f, x, method="2-point", bounds=(np.zeros(5), np.full(5, 10.0)))
        np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-12)
        assert np.all((X >= 0) & (X <= 10))


def test_lehmer_mean_is_the_papers():
    s, w = np.array([0.2, 0.5, 0.9]), np.array([0.5, 0.3, 0.2])
    assert _lehmer(s, w) == pytest.approx((w * s**2).sum() / (w * s).sum())
    assert _lehmer(np.array([0.4]), np.array([1.0])) == pytest.approx(0.4)


def test_de_population_shrinks_linearly_and_stays_in_the_box():
    d, budget = 4, 3000
    rec = Recorder(lambda X: (X**2).sum(axis=1))
    r = gc.minimize(rec, "de", bounds=([-1.0] * d, [2.0] * d), budget=budget, seed=0, options={"restarts": False})
    assert r.nfev == budget
    X = np.vstack(rec.batches)
    assert X.min() >= -1.0 and X.max() <= 2.0
    sizes = [len(b) for b in rec.batches[1:]]  # the population, then one generation a batch
    n0 = 25  # 5 d = 20, at least 25
    assert sizes[0] == n0
    spent = 1 + np.cumsum(sizes)  # minimize's own first evaluation, then the population and each generation
    for k in range(1, len(sizes) - 1):  # L-SHADE's N_{G+1} = round((N_min - N_init) / MAX_NFE * NFE + N_init)
        planned = round(n0 + (4 - n0) * (spent[k - 1] - 1) / (budget - 1))
        assert sizes[k] == max(4, min(sizes[k - 1], planned))
    assert sizes[-2] <= 6


def test_cmaes_bipop_doubles_large_populations_and_interleaves_small_ones():
    d = 4
    rec = Recorder(lambda X: np.round((X**2).sum(axis=1), 1))  # plateaus: each run stops on a flat fitness
    gc.minimize(rec, "cmaes", bounds=([-3.0] * d, [3.0] * d), budget=20_000, seed=1)
    sizes = [len(b) for b in rec.batches[1:-1]]  # the last batch may be cut by the budget
    lam0 = 4 + int(3 * np.log(d))
    runs = [sizes[0]] + [b for a, b in itertools.pairwise(sizes) if a != b]  # one entry a run (a new population)
    large = [s for s in runs[1:] if s > lam0 and (s / lam0) == 2 ** round(np.log2(s / lam0))]
    assert large[:3] == [2 * lam0, 4 * lam0, 8 * lam0][: len(large[:3])] and len(large) >= 2
    small = [s for s in runs[1:] if s not in large]
    assert small and all(lam0 <= s <= max(large) for s in small)


@pytest.mark.parametrize(("method", "pop"), [("ga", 150), ("ga-g3pcx", 300)])
def test_ga_breeds_one_family_of_two_a_batch(method, pop):
    rec = Recorder(lambda X: (X**2).sum(axis=1))
    r = gc.minimize(rec, method, bounds=([-1.0] * 3, [1.0] * 3), budget=1000, seed=0)
    sizes = [len(b) for b in rec.batches[1:]]
    assert sizes[0] == pop and set(sizes[1:-1]) <= {2, pop}  # pop: a restart's population
    assert r.nfev == 1000


@pytest.mark.parametrize(("method", "sbx"), [("ga", True), ("ga-g3pcx", False)])
def test_ga_second_offspring_is_sbx_of_the_best(method, sbx):
    """SBX copies about half of the best parent's coordinates exactly (PM changes about one in d); PCX none."""
    rec = Recorder(lambda X: ((X - 0.3) ** 2).sum(axis=1))
    gc.minimize(rec, method, bounds=([-1.0] * 5, [1.0] * 5), budget=1500, seed=2, restore=False)
    seen = np.vstack(rec.batches[:2])
    shares = []
    for B in rec.batches[2:-1]:
        best = seen[np.argmin(rec.f(seen))]
        shares.append([bool(np.any(row == best)) for row in B])
        seen = np.vstack([seen, B])
    shares = np.array(shares)
    assert not shares[:, 0].any()  # the PCX child never repeats a coordinate of the best
    assert bool(shares[:, 1].mean() > 0.8) is sbx


@pytest.mark.parametrize("budget", [50, 777, 3001])
@pytest.mark.parametrize("method", STRONG)
def test_strong_methods_spend_their_budget_exactly(method, budget):
    # without the shared restoration's reserve (spent only if a run needs it), every evaluation is the method's
    r = gc.minimize(gc.get_scenario("case1"), method, budget=budget, seed=3, restore=False)
    assert r.nfev == budget
    r = gc.minimize(rastrigin, method, bounds=([-5.0] * 4, [5.0] * 4), budget=budget, seed=3)
    assert r.nfev == budget


def test_cmaes_restarts_from_a_random_point_take_the_restart_step():
    d = 4
    rec = Recorder(lambda X: np.round((X**2).sum(axis=1), 1))  # plateaus: each run stops on a flat fitness
    gc.minimize(rec, "cmaes", bounds=([-3.0] * d, [3.0] * d), x0=np.zeros(d), budget=3_000, seed=1)
    lam0 = 4 + int(3 * np.log(d))
    sizes = [len(b) for b in rec.batches]
    second = next(i for i, s in enumerate(sizes) if i > 1 and s == 2 * lam0)  # the first large restart
    spread = [np.std(rec.batches[i] / 6.0, axis=0).mean() for i in (1, second)]  # in units of the range
    # the first run around x0 at sigma0 = 0.055 of the range, the restart at restart_sigma = 0.2
    assert spread[0] < 0.08 < 0.12 < spread[1] < 0.3


def test_cmaes_on_the_box_is_the_cube_search_where_the_box_is_the_cube():
    """On [0, 1]^d both spaces are the identity map: the same search, bit for bit."""
    f = lambda X: ((X - 0.3) ** 2).sum(axis=1) + np.sin(7 * X).sum(axis=1)  # noqa: E731
    runs = [
        gc.minimize(f, "cmaes", bounds=(np.zeros(4), np.ones(4)), budget=3000, seed=3, options={"space": s})
        for s in ("cube", "box")
    ]
    assert runs[0].fun == runs[1].fun and np.array_equal(runs[0].x, runs[1].x)
    assert [h[1] for h in runs[0].history] == [h[1] for h in runs[1].history]


@pytest.mark.parametrize("integers", [(), (0,)])
def test_cmaes_on_the_box_steps_in_each_coordinates_range_and_stays_within_the_bounds(integers):
    lower, upper = np.array([-50.0, 0.0, 2.0]), np.array([50.0, 0.1, 2.5])
    rec = Recorder(lambda X: (((X - lower) / (upper - lower) - 0.6) ** 2).sum(axis=1))
    x0 = (lower + upper) / 2
    r = gc.minimize(rec, "cmaes", bounds=(lower, upper), x0=x0, integers=integers, budget=600, seed=2,
                    options={"space": "box"})  # fmt: skip
    X = np.vstack(rec.batches)
    assert np.all(X >= lower) and np.all(X <= upper)
    spread = np.std(rec.batches[1], axis=0) / (upper - lower)  # the first generation, in units of each range
    assert np.all((0.02 < spread[1:]) & (spread[1:] < 0.12))  # sigma0 = 0.055 of every range
    assert r.nfev <= 600 and r.fun < 0.05  # (with integers, a reserve for the integer finish may go unspent)
