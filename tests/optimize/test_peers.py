"""The ecosystem's optimisers in the project's harness: the checks of their issue, on case1 (repair)."""

from __future__ import annotations

import numpy as np
import pytest
from oracle import oracle_cost, oracle_strictly_feasible

import globalcoop as gc
from globalcoop.optimize import method_spec


def installed(*names):
    return [
        pytest.param(m, marks=pytest.mark.skipif(not method_spec(m).available(), reason=f"{m}: library absent"))
        for m in names
    ]


NAMED = installed(
    "nevergrad:NGOpt",
    "nevergrad:CMA",
    "pygmo:sade",
    "pygmo:pso",
    "optuna:tpe",
    "optuna:cmaes",
    "scipy:dual_annealing",
    "scipy:direct",
)


@pytest.mark.parametrize("method", NAMED)
def test_named_peers_on_case1(method):
    sc = gc.get_scenario("case1")
    # optuna 5.1's CMA-ES sampler first improves case1's guess after about 500 trials (4.x: within 500)
    budget = {"optuna:tpe": 500, "optuna:cmaes": 1000}.get(method, 2000)
    a = gc.minimize(sc, method, budget=budget, seed=11)
    b = gc.minimize(sc, method, budget=budget, seed=11)
    assert a.nfev <= budget and a.status != gc.Status.FAILED
    assert a.fun == pytest.approx(oracle_cost(sc, a.x), abs=1e-8)  # fun is the true cost, by the oracle
    assert a.feasible and oracle_strictly_feasible(sc, a.x)
    guess = oracle_cost(sc, sc.initial_guess())
    if method != "optuna:tpe":  # TPE does not leave the guess here (README, "Peers"); the contract still holds
        assert a.fun < guess - 0.5
    assert a.fun == b.fun and a.nfev == b.nfev and a.history == b.history
    np.testing.assert_array_equal(a.x, b.x)


PEERS = installed(*(m for m in gc.methods() if ":" in m))


@pytest.mark.parametrize("method", PEERS)
def test_every_peer_improves_a_plain_vectorised_callable(method):
    def f(X):
        return ((X - 0.3) ** 2).sum(axis=1)

    x0 = np.full(4, -0.8)
    budget = 150 if method.startswith("optuna:") else 400
    r = gc.minimize(f, method, budget=budget, seed=0, bounds=([-1.0] * 4, [1.0] * 4), x0=x0)
    assert r.nfev <= budget
    if method == "nevergrad:NGOpt":
        # nevergrad 1.0.12's meta-model calls float() on a shape-(1,) array, which numpy >= 2.4 refuses: recorded
        if r.status == gc.Status.FAILED:
            assert "0-dimensional" in r.message
            return
    assert r.status != gc.Status.FAILED, r.message
    assert r.fun < f(x0[None])[0] - 1.0


def test_unknown_and_prefixed_names():
    with pytest.raises(ValueError, match="unknown"):
        gc.minimize(gc.get_scenario("case1"), "nevergrad:NoSuchOptimizer", budget=10, seed=0)
    with pytest.raises(ValueError, match="unknown"):
        gc.minimize(gc.get_scenario("case1"), "pygmo:nope", budget=10, seed=0)
    pytest.importorskip("nevergrad")
    # any optimizer of nevergrad's own registry, not only the listed ones
    r = gc.minimize(gc.get_scenario("case1"), "nevergrad:DE", budget=200, seed=0)
    assert r.nfev <= 200 and r.feasible


def test_a_library_failure_is_recorded_not_raised():
    r = gc.minimize(gc.get_scenario("case1"), "scipy:shgo", budget=100, seed=0)  # 18 variables: refused, recorded
    assert r.status == gc.Status.FAILED and not r.success and "shgo" in r.message and r.feasible


def test_listing_names_library_version_or_install_command(capsys):
    from globalcoop.cli import main

    assert main(["methods"]) == 0
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    for name, line in lines.items():
        spec = method_spec(name)
        assert (spec.library in line) and (spec.version() in line if spec.available() else "pip install" in line)


def test_a_method_whose_library_is_absent_is_listed_with_its_install_command(capsys):
    from dataclasses import dataclass

    from globalcoop.cli import main
    from globalcoop.optimize.registry import REGISTRY
    from globalcoop.optimize.registry import register_method as register

    @dataclass(frozen=True)
    class NoOptions(gc.Options):
        pass

    name = "absentlib:thing"
    register(
        name,
        NoOptions,
        "a method of a library that is not installed",
        library="absentlib",
        module="absentlib_no_such_module",
        extra="absentlib",
    )(lambda obj, x0, rng, opts: (0, ""))
    try:
        assert main(["methods"]) == 0
        line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith(name))
        assert 'not installed: pip install "globalcoop[absentlib]"' in line
        with pytest.raises(ValueError, match=r"needs absentlib, which is not installed: pip install"):
            gc.minimize(gc.get_scenario("case1"), name, budget=10, seed=0)
    finally:
        REGISTRY.remove(name)
