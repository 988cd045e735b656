"""The basin probe (``auto``'s second probe) against landscapes whose basins are known in closed form."""

from __future__ import annotations

import numpy as np
import pytest

import globalcoop as gc
from globalcoop.optimize.base import Objective
from globalcoop.optimize.coordinate import probe_pairs
from globalcoop.optimize.gradient import basin_probe

D = 10
BOX = ([-5.0] * D, [5.0] * D)
ROTATION = np.linalg.qr(np.random.default_rng(3).standard_normal((D, D)))[0]
PEAKS = np.random.default_rng(11).uniform(-4.0, 4.0, (4, D))
HEIGHTS = np.array([10.0, 8.0, 6.0, 4.0])


def peaks(X):
    """Four Gaussian wells as in Gallagher's functions: local minima 0, 2, 4 and 6 at PEAKS, the global one 0."""
    sq = ((X[:, None, :] - PEAKS[None]) ** 2).sum(axis=2)
    return 10.0 - (HEIGHTS * np.exp(-sq / (2 * D))).max(axis=1)


def _rotate(X):
    # row by row (no matrix product, whose rounding may depend on how many rows a batch has)
    return ((X - 0.7)[:, None, :] * ROTATION[None]).sum(axis=2)


def ellipsoid(X):
    """One basin: a rotated ellipsoid of condition 100."""
    return (10.0 ** np.linspace(0, 2, D) * _rotate(X) ** 2).sum(axis=1)


def rastrigin(X):
    """Rugged: a rotated Rastrigin, about 10^D local minima."""
    Z = _rotate(X)
    return (10 + Z**2 - 10 * np.cos(2 * np.pi * Z)).sum(axis=1)


def steps(X):
    """Plateaus: the ellipsoid rounded down, a zero gradient almost everywhere."""
    return np.floor(ellipsoid(X))


def cigar(X):
    """One basin, condition 1e6 (bbob's bent cigar without its bend), where SLSQP's line searches stall."""
    Z = _rotate(X)
    return Z[:, 0] ** 2 + 1e6 * (Z[:, 1:] ** 2).sum(axis=1)


def weierstrass(X):
    """Rough: ripples on every scale (bbob's Weierstrass terms, 12 of them) over a shallow bowl."""
    Z = _rotate(X)[..., None] + 0.5
    return (0.5**K * np.cos(2 * np.pi * 3.0**K * Z)).sum(axis=(1, 2)) + 0.01 * (_rotate(X) ** 2).sum(axis=1)


K = np.arange(12)


def floor(X):
    """One flat floor around the origin (the ellipsoid below 1 is cut to 0), a slope everywhere else."""
    return np.maximum(ellipsoid(X + 0.7) - 1.0, 0.0)


def _verdict(f, seed, budget=1500):
    obj = Objective(gc.FunctionProblem(f, BOX), 10_000)
    return basin_probe(obj, np.zeros(D), np.random.default_rng(seed), budget), obj.nfev


def _probe(f, seed, budget=1500):
    v, nfev = _verdict(f, seed, budget)
    return v.few, nfev, v.starts


@pytest.mark.parametrize("seed", range(4))
def test_the_probe_finds_few_large_basins_where_there_are_few_and_not_elsewhere(seed):
    few, nfev, starts = _probe(peaks, seed)
    assert few and starts >= 3 and nfev <= 1500
    for f in (rastrigin, steps, ellipsoid):
        few, nfev, starts = _probe(f, seed)
        assert not few and nfev <= 1500 and starts >= 2  # (the start's value is evaluated by the probe itself)


@pytest.mark.parametrize("seed", range(3))
def test_stalled_searches_do_not_count_and_three_of_them_end_the_probe_early(seed):
    few, nfev, starts = _probe(cigar, seed, budget=3000)
    assert not few and starts == 3 and nfev < 1000  # three stalled searches, a fraction of the share


def test_auto_restarts_local_searches_on_few_basins_and_reaches_the_global_well():
    a = gc.minimize(peaks, "auto", bounds=BOX, budget=10 * 1000, seed=2)
    assert "not separable" not in a.message  # (the separability probe says nothing in the message)
    assert "few large basins, then slsqp-multistart" in a.message and "not few" not in a.message
    assert a.fun < 1e-8 and np.max(np.abs(a.x - PEAKS[0])) < 1e-3 and a.nfev <= 10_000
    b = gc.minimize(peaks, "auto", bounds=BOX, budget=10 * 1000, seed=2, n_jobs=2)
    assert (b.fun, b.nfev, b.x.tolist(), b.message) == (a.fun, a.nfev, a.x.tolist(), a.message)


@pytest.mark.parametrize("f", [rastrigin, ellipsoid])
def test_elsewhere_auto_gives_cmaes_the_rest_of_the_budget_from_the_best_point(f):
    a = gc.minimize(f, "auto", bounds=BOX, budget=5000, seed=3)
    assert a.nfev == 5000 and "not few large basins, then cmaes" in a.message
    b = gc.minimize(f, "auto", bounds=BOX, budget=5000, seed=3, n_jobs=2)
    assert (b.fun, b.x.tolist(), b.message) == (a.fun, a.x.tolist(), a.message)


def test_auto_sep_is_auto_without_the_basin_probe_cmaes_on_all_but_the_separability_probe():
    budget = 1000
    a = gc.minimize(ellipsoid, "auto-sep", bounds=BOX, budget=budget, seed=5)
    b = gc.minimize(ellipsoid, "auto", bounds=BOX, budget=budget, seed=5, options={"basins": "none"})
    c = gc.minimize(ellipsoid, "cmaes", bounds=BOX, budget=budget - D - len(probe_pairs(D)), seed=5)
    assert (a.fun, a.x.tolist(), a.message) == (b.fun, b.x.tolist(), b.message)
    assert (a.fun, a.x.tolist()) == (c.fun, c.x.tolist()) and a.message.endswith(c.message.split("; ", 1)[1])
    with pytest.raises(ValueError, match="basins"):
        gc.minimize(ellipsoid, "auto", bounds=BOX, budget=50, seed=0, options={"basins": "nope"})


@pytest.mark.parametrize("seed", range(3))
def test_the_probe_calls_a_landscape_of_plateaus_flat_and_nothing_else(seed):
    v, nfev = _verdict(steps, seed)
    assert v.flat and not v.few and v.starts == 3 and nfev < 200  # three searches stopped at once
    for f in (peaks, rastrigin, ellipsoid, cigar, floor):
        assert not _verdict(f, seed)[0].flat
    assert floor(np.zeros((1, D)))[0] == 0.0  # the start lies on the floor: one flat search is not a landscape


def test_on_plateaus_auto_gives_cmaes_a_larger_population():
    a = gc.minimize(steps, "auto", bounds=BOX, budget=5000, seed=1)
    assert "plateaus, a population of 80, then cmaes" in a.message and a.nfev == 5000  # 8 x (4 + 3 ln 10)
    b = gc.minimize(steps, "auto", bounds=BOX, budget=5000, seed=1, n_jobs=2)
    assert (b.fun, b.x.tolist(), b.message) == (a.fun, a.x.tolist(), a.message)
    c = gc.minimize(steps, "auto", bounds=BOX, budget=5000, seed=1, options={"plateau_popsize": 1})
    assert "not few large basins, then cmaes" in c.message and "population of" not in c.message
    d = gc.minimize(steps, "auto", bounds=BOX, budget=5000, seed=1, options={"large": "de"})
    assert "not few large basins, then de" in d.message  # de has no CMA population to scale: the rule stands aside
    with pytest.raises(ValueError, match="plateau_popsize"):
        gc.minimize(steps, "auto", bounds=BOX, budget=50, seed=0, options={"plateau_popsize": 0.5})


@pytest.mark.parametrize("seed", range(3))
def test_two_long_searches_ending_in_basins_of_their_own_make_a_landscape_rugged(seed):
    def verdict(f, longs):  # every counted search long, so that the probe stops on its first or second
        obj = Objective(gc.FunctionProblem(f, BOX), 10_000)
        return basin_probe(obj, np.zeros(D), np.random.default_rng(seed), 2500, long=1, longs=longs)

    v = verdict(rastrigin, 2)
    assert v.rugged and not v.few and not v.flat and v.starts <= 3
    for f in (ellipsoid, cigar, steps, floor):  # one basin found twice, stalls, plateaus, a floor
        assert not verdict(f, 2).rugged
    assert not verdict(rastrigin, 1).rugged  # one end cannot lie apart from another


def test_on_a_rugged_landscape_auto_gives_cmaes_a_larger_population():
    opts = {"basin_long": 1}  # every counted search long: the probe stops on its second
    a = gc.minimize(rastrigin, "auto", bounds=BOX, budget=5000, seed=0, options=opts)
    assert "rugged, a population of 40, then cmaes" in a.message and a.nfev == 5000  # 4 x (4 + 3 ln 10)
    b = gc.minimize(rastrigin, "auto", bounds=BOX, budget=5000, seed=0, options=opts, n_jobs=2)
    assert (b.fun, b.x.tolist(), b.message) == (a.fun, a.x.tolist(), a.message)
    c = gc.minimize(rastrigin, "auto", bounds=BOX, budget=5000, seed=0, options=opts | {"rugged_popsize": 1})
    assert "ran 1 local search(es)" in c.message and "not few large basins, then cmaes" in c.message


@pytest.mark.parametrize("seed", range(3))
def test_long_searches_that_converge_where_the_gradient_is_large_make_a_landscape_rough(seed):
    v, nfev = _verdict(weierstrass, seed, budget=2500)
    assert v.rough and not (v.few or v.flat or v.rugged) and nfev <= 2500
    for f in (peaks, rastrigin, ellipsoid, cigar, steps, floor):
        assert not _verdict(f, seed, budget=2500)[0].rough


def test_on_a_rough_landscape_auto_gives_cmaes_a_larger_population():
    a = gc.minimize(weierstrass, "auto", bounds=BOX, budget=10_000, seed=1)
    assert "rough, a population of 40, then cmaes" in a.message and a.nfev == 10_000
    b = gc.minimize(weierstrass, "auto", bounds=BOX, budget=10_000, seed=1, n_jobs=2)
    assert (b.fun, b.x.tolist(), b.message) == (a.fun, a.x.tolist(), a.message)
    c = gc.minimize(weierstrass, "auto", bounds=BOX, budget=10_000, seed=1, options={"rough_popsize": 1})
    assert "not few large basins, then cmaes" in c.message


def test_a_run_is_the_same_whatever_blas_threads_it_is_given():
    # SLSQP's subproblems are BLAS calls, which OpenBLAS sums in another order on another thread count: a run
    # pins BLAS to one thread, so a seed gives one run on every machine (this one differed before it did)
    from threadpoolctl import threadpool_limits

    runs = []
    for threads in (1, 2):
        with threadpool_limits(threads):
            r = gc.minimize(weierstrass, "auto", bounds=BOX, budget=10_000, seed=0)
        runs.append((r.fun, r.x.tolist(), r.message))
    assert runs[0] == runs[1]
