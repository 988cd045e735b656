"""Issue 37: any method driven from the caller's loop (``gc.Optimizer``), and integer coordinates.

The oracle for the loop is :func:`gc.minimize` on the same function, method,
budget and seed: the hand-driven run must give its result bit for bit. The
oracle for integers is the integer optimum of a separable quadratic, known
in closed form.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import globalcoop as gc

BOUNDS = ([-2.0] * 3, [2.0] * 3)


def f(X):
    return ((X - 1.0) ** 2).sum(axis=1)


def g(X):  # x0 + x1 + x2 <= 1: the constrained optimum is x = 1/3 each, f = 4/3
    return X.sum(axis=1, keepdims=True) - 1.0


def drive(opt: gc.Optimizer, constrained: bool) -> int:
    asks = 0
    while not opt.done:
        X = opt.ask()
        asks += 1
        opt.tell(X, f(X), g(X) if constrained else None)
    return asks


LOOP_METHODS = [
    ("cmaes", 300),
    ("de", 300),
    ("ga", 300),
    ("sa", 300),
    ("slsqp-multistart", 300),
    ("mbh", 300),
    ("auto", 300),
    ("nevergrad:DE", 200),
    ("optuna:tpe", 40),
    ("pygmo:pso", 300),
    ("scipy:dual_annealing", 300),
]


@pytest.mark.parametrize("constrained", [False, True], ids=["unconstrained", "constrained"])
@pytest.mark.parametrize(("method", "budget"), LOOP_METHODS, ids=[m for m, _ in LOOP_METHODS])
def test_the_hand_driven_loop_is_minimize_bit_for_bit(method, budget, constrained):
    if ":" in method:
        pytest.importorskip(
            {"nevergrad": "nevergrad", "optuna": "optuna", "pygmo": "pygmo", "scipy": "scipy"}[method.split(":")[0]]
        )
    r = gc.minimize(f, method, bounds=BOUNDS, budget=budget, seed=5, **({"ineq": g} if constrained else {}))
    opt = gc.Optimizer(method, bounds=BOUNDS, budget=budget, seed=5, n_ineq=1 if constrained else 0)
    asks = drive(opt, constrained)
    q = opt.result()
    assert np.array_equal(q.x, r.x) and q.fun == r.fun and q.nfev == r.nfev
    assert q.feasible == r.feasible and q.message == r.message and q.violations == r.violations
    assert asks >= 1 and q.nfev <= budget


def test_a_one_point_method_asks_for_one_row_and_a_batch_method_for_many():
    opt = gc.Optimizer("slsqp-multistart", bounds=BOUNDS, budget=200, seed=0)
    sizes = set()
    while not opt.done:
        X = opt.ask()
        sizes.add(len(X))
        opt.tell(X, f(X))
    assert 1 in sizes  # the start point, and SLSQP's line search
    opt = gc.Optimizer("de", bounds=BOUNDS, budget=200, seed=0)
    X = opt.ask()
    opt.tell(X, f(X))
    assert len(opt.ask()) > 1  # a generation


@pytest.mark.parametrize("method", ["de", "cmaes", "mbh", "ga"])
def test_a_saved_state_resumes_where_it_was_and_ends_as_minimize(method):
    r = gc.minimize(f, method, bounds=BOUNDS, budget=300, seed=2, ineq=g)
    opt = gc.Optimizer(method, bounds=BOUNDS, budget=300, seed=2, n_ineq=1)
    calls = 0
    for _ in range(6):
        X = opt.ask()
        opt.tell(X, f(X), g(X))
        calls += len(X)
    state = json.loads(json.dumps(opt.state()))  # plain data: it survives a file
    pending = opt.ask()
    opt.close()
    again = gc.Optimizer.resume(state)
    assert np.array_equal(again.ask(), pending)  # the next ask is the one the first optimizer had
    drive(again, True)
    q = again.result()
    assert np.array_equal(q.x, r.x) and q.fun == r.fun and q.nfev == r.nfev


def test_a_state_that_does_not_replay_is_refused():
    opt = gc.Optimizer("de", bounds=BOUNDS, budget=300, seed=2)
    for _ in range(3):
        X = opt.ask()
        opt.tell(X, f(X))
    state = opt.state()
    state["told"][1][0][0][0] += 0.5  # a batch the method would not ask
    with pytest.raises(gc.GlobalcoopError, match="asked another batch at tell 2"):
        gc.Optimizer.resume(state)
    with pytest.raises(gc.GlobalcoopError, match="expected the dict"):
        gc.Optimizer.resume({"told": []})
    with pytest.raises(gc.GlobalcoopError, match="seed=None"):
        gc.Optimizer("de", bounds=BOUNDS, budget=30, seed=None).state()


def test_bad_tells_are_one_clear_error_each_and_lose_no_state():
    r = gc.minimize(f, "de", bounds=BOUNDS, budget=300, seed=4, ineq=g)
    opt = gc.Optimizer("de", bounds=BOUNDS, budget=300, seed=4, n_ineq=1)
    with pytest.raises(gc.GlobalcoopError, match="nothing was asked"):
        opt.tell(np.zeros((1, 3)), np.zeros(1), np.zeros((1, 1)))
    X = opt.ask()
    opt.tell(X, f(X), g(X))
    X = opt.ask()
    assert np.array_equal(opt.ask(), X)  # asking again gives the same batch
    bad = [
        ((X[:1], f(X[:1]), g(X[:1])), "not the batch ask"),
        ((X + 1e-12, f(X), g(X)), "not the batch ask"),
        ((X, f(X)[:-1], g(X)), rf"shape \({len(X) - 1},\)"),
        ((X, np.where(np.arange(len(X)) == 2, np.nan, f(X)), g(X)), r"NaN at row\(s\) \[2\]"),
        ((X, f(X), None), "missing"),
        ((X, f(X), np.full((len(X), 1), np.nan)), "G holds NaN"),
        ((X, f(X).astype(complex), g(X)), "real numbers"),
        ((X, f(X), np.hstack([g(X), g(X)])), "expected"),
    ]
    for args, match in bad:
        with pytest.raises(gc.GlobalcoopError, match=match):
            opt.tell(*args)
    X[0, 0] = 99.0  # the caller's copy: writing into it changes nothing the method holds
    X = opt.ask()
    opt.tell(X, f(X), g(X))
    drive(opt, True)
    q = opt.result()
    assert np.array_equal(q.x, r.x) and q.fun == r.fun and q.nfev == r.nfev
    with pytest.raises(gc.GlobalcoopError, match="the run is done"):
        opt.ask()
    with pytest.raises(gc.GlobalcoopError, match="the run is done"):
        opt.tell(X, f(X), g(X))


def test_an_optimizer_is_refused_at_construction_not_at_its_first_ask():
    for kw, match in [
        ({"method": "nope"}, "unknown"),
        ({"options": {"bogus": 1}}, "bogus"),
        ({"budget": 0}, "budget"),
        ({"seed": 1.5}, "seed"),
        ({"n_ineq": -1}, "n_ineq"),
        ({"integers": [3]}, "integers"),
        ({"bounds": ([0.0, 0.0], [1.0])}, "shapes"),
    ]:
        args = {"method": "de", "bounds": BOUNDS, "budget": 100, "seed": 0} | kw
        with pytest.raises(gc.GlobalcoopError, match=match):
            gc.Optimizer(**args)
    opt = gc.Optimizer("de", bounds=BOUNDS, budget=100, seed=0)
    with pytest.raises(gc.GlobalcoopError, match="not done"):
        opt.result()
    assert "Optimizer('de', n_var=3" in repr(opt)


def test_a_closed_optimizer_ends_its_thread():
    opt = gc.Optimizer("cmaes", bounds=BOUNDS, budget=1000, seed=0)
    X = opt.ask()
    opt.tell(X, f(X))
    opt.ask()
    opt.close()
    assert not opt._thread.is_alive()
    with pytest.raises(gc.GlobalcoopError, match="closed"):
        opt.ask()


def test_an_optimizer_dropped_unfinished_ends_its_thread():
    import gc as garbage

    opt = gc.Optimizer("de", bounds=BOUNDS, budget=1000, seed=0)
    X = opt.ask()
    opt.tell(X, f(X))
    opt.ask()
    thread = opt._thread
    del opt
    garbage.collect()
    thread.join(timeout=10)
    assert not thread.is_alive()


# ------------------------------------------------------------------ integers
def fq(X):  # x0, x1 whole: the integer optimum is (1, -3), and x2 = 0.5, x3 = 0.25 are continuous
    return (X[:, 0] - 1.3) ** 2 + (X[:, 1] + 2.6) ** 2 + (X[:, 2] - 0.5) ** 2 + 0.5 * (X[:, 3] - 0.25) ** 2


Q_OPT = np.array([1.0, -3.0, 0.5, 0.25])
Q_MIN = 0.3**2 + 0.4**2


@pytest.mark.parametrize("method", [m for m in gc.methods() if ":" not in m])
def test_two_integer_coordinates_end_whole_and_at_the_integer_optimum(method):
    r = gc.minimize(fq, method, bounds=([-5.0] * 4, [5.0] * 4), budget=2000, seed=0, integers=[0, 1])
    assert r.x[0] == 1.0 and r.x[1] == -3.0  # whole, and the integer optimum
    assert r.fun == float(fq(r.x[None])[0])  # fun is f at the integral x
    if method not in ("sa-metropolis", "ga-sbx"):  # the former sa and ga: weak on the continuous part alone
        assert r.fun - Q_MIN < 1e-6 and np.allclose(r.x, Q_OPT, atol=1e-3)


def test_the_loop_with_integers_is_minimize_and_every_asked_point_is_whole():
    b = ([-5.0] * 4, [5.0] * 4)
    r = gc.minimize(fq, "cmaes", bounds=b, budget=600, seed=1, integers=[0, 1])
    opt = gc.Optimizer("cmaes", bounds=b, budget=600, seed=1, integers=[0, 1])
    while not opt.done:
        X = opt.ask()
        assert np.array_equal(X[:, :2], np.round(X[:, :2]))
        opt.tell(X, fq(X))
    q = opt.result()
    assert np.array_equal(q.x, r.x) and q.fun == r.fun


def test_integer_coordinates_are_checked_where_they_are_given():
    b = ([-5.0, 0.2], [5.0, 0.8])
    for integers, match in [
        ([2], "not a coordinate"),
        ([0, 0], "twice"),
        ([1], "hold no whole number"),
        (["a"], "indices"),
    ]:
        with pytest.raises(gc.GlobalcoopError, match=match):
            gc.FunctionProblem(lambda X: X.sum(1), b, integers=integers)
    prob = gc.FunctionProblem(lambda X: X.sum(1), b, integers=[0])
    assert prob.integers == (0,)
    with pytest.raises(gc.GlobalcoopError, match="set them on the problem"):
        gc.minimize(prob, "de", budget=50, seed=0, integers=[0])


def test_bounds_that_are_not_whole_keep_rounded_points_inside():
    r = gc.minimize(lambda X: -X[:, 0], "de", bounds=([-2.5, 0.0], [2.5, 1.0]), budget=300, seed=0, integers=[0])
    assert r.x[0] == 2.0  # the largest whole value inside [-2.5, 2.5]


def test_cocos_mixed_integer_problems_run_with_their_integers_whole():
    pytest.importorskip("cocoex")
    prob = gc.get_problem("coco:bbob-mixint_f001_i01_d05")
    assert prob.integers == (0, 1, 2, 3)
    r = gc.minimize(prob, "cmaes", budget=500, seed=0)
    assert np.array_equal(r.x[:4], np.round(r.x[:4])) and np.all(r.x >= prob.lower) and np.all(r.x <= prob.upper)


def test_a_pymoo_problem_of_integers_runs_with_them_whole():
    from pymoo.core.problem import Problem

    class Grid(Problem):
        def __init__(self):
            super().__init__(n_var=2, n_obj=1, xl=-4, xu=4, vtype=int)

        def _evaluate(self, X, out, *args, **kwargs):
            out["F"] = (X[:, 0] - 1.4) ** 2 + (X[:, 1] + 0.6) ** 2

    prob = gc.from_pymoo(Grid())
    assert prob.integers == (0, 1)
    r = gc.minimize(prob, "de", budget=300, seed=0)
    assert r.x.tolist() == [1.0, -1.0]
