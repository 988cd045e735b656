"""Contract tests, parametrised over every registered method."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from oracle import oracle_strictly_feasible, oracle_worst_violations

import globalcoop as gc
from globalcoop.optimize import GRADIENT_COST, method_spec
from globalcoop.robots.problem import TrajectoryProblem

METHODS = gc.methods()
#: the project's own methods (the peers, "<library>:<name>", are held to the contract, not to these tolerances)
OWN = tuple(m for m in METHODS if ":" not in m)
#: peers whose library is installed here (CI installs them all through the test extra)
PEERS = tuple(
    pytest.param(m, marks=pytest.mark.skipif(not method_spec(m).available(), reason=f"{m}: library absent"))
    for m in METHODS
    if ":" in m
)
ALL = OWN + PEERS
#: methods with no randomness: the same result whatever the seed
DETERMINISTIC = ("slsqp", "slsqp-fd", "slsqp-multistart", "scipy:direct", "scipy:shgo", "optuna:qmc")
#: failures of a library that the harness records (README, "Peers"): the method, and what its message says
KNOWN_FAILURES = {
    "nevergrad:NGOpt": "0-dimensional arrays",  # nevergrad 1.0.12's meta-model under numpy >= 2.4
    "scipy:shgo": "triangulation is practical",  # refused above SHGO_MAX_DIM variables
}


def known_failure(method: str, r) -> bool:
    return r.status == gc.Status.FAILED and KNOWN_FAILURES.get(method, "\0") in r.message


def scaled(method: str, budget: int) -> int:
    """TPE spends milliseconds a trial, more as trials accumulate: a quarter of the budget keeps tests short."""
    return budget // 4 if method == "optuna:tpe" else budget


SHIFT = np.linspace(-1, 1, 10) * 0.7
BOX = (np.full(10, -3.0), np.full(10, 3.0))


def sphere(X):
    return ((X - SHIFT) ** 2).sum(axis=1)


def rosenbrock(X):
    return (100 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1 - X[:, :-1]) ** 2).sum(axis=1)


# what each method reaches at 10,000 evaluations from the centre (f = 2 and 9 there), with margin
SPHERE_TOL = dict.fromkeys(OWN, 1e-8) | {"sa-metropolis": 1e-2, "ga-sbx": 1e-3, "de-rand1bin": 1e-3}
# the better of seeds 0 and 1: one seed of a restart CMA-ES can end still in the curved valley, and which one depends
# on the platform's rounding: seed 0 ends cmaes at 0.040 with OpenBLAS's AVX-512 kernels and at 0.84 with its Haswell
# ones on the same AVX-512 CPU, cmaes-ipop at 0.25 and 0.11, cmaes+slsqp at 6e-11 and in the 10-D local minimum at
# 3.9866; seed 1 reaches 1e-13 with all of them, both ways.
# cmaes-single stays in the local minimum (3.9866); de (L-SHADE, jSO's archive) reaches 4e-5 on an AVX-512 machine and
# 2.6e-4 on an AVX2 one (numpy's rounding differs, and the run with it), de-lshade 0.0014; the G3 GAs 1e-16
ROSEN_TOL = dict.fromkeys(OWN, 1e-6) | {
    "de-best1bin": 3.0,
    "de-rand1bin": 7.0,
    "ga-sbx": 8.95,
    "sa-metropolis": 8.5,
    "cmaes-single": 3.99,
    "de": 1e-3,
    "de-lshade": 0.01,
    "coordinate": 8.5,  # coordinate descent crawls along the curved valley: 8.14
}


def test_registry_lists_the_required_methods(capsys):
    from globalcoop.cli import main

    assert {"cmaes", "ga", "de", "sa", "slsqp", "slsqp-fd", "slsqp-multistart"} <= set(METHODS)
    assert main(["methods"]) == 0
    listed = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert listed == list(gc.methods())  # now: other tests' plugins may have registered more since collection


@pytest.mark.parametrize("method", OWN)
def test_converges_on_shifted_sphere_and_rosenbrock(method):
    r = gc.minimize(sphere, method, budget=10_000, seed=0, bounds=BOX, x0="centre")
    assert r.fun < SPHERE_TOL[method] and r.nfev <= 10_000
    assert r.fun == pytest.approx(sphere(r.x[None])[0], rel=1e-12, abs=1e-300)
    runs = [gc.minimize(rosenbrock, method, budget=10_000, seed=seed, bounds=BOX, x0="centre") for seed in (0, 1)]
    assert min(r.fun for r in runs) < ROSEN_TOL[method]
    for r in runs:
        assert r.nfev <= 10_000 and np.all(r.x >= BOX[0]) and np.all(r.x <= BOX[1])
        assert r.history and all(b[0] <= 10_000 for b in r.history)
        assert [h[1] for h in r.history] == sorted((h[1] for h in r.history), reverse=True)


@pytest.mark.parametrize("budget", [1, 7, 333])
@pytest.mark.parametrize("method", ALL)
def test_never_exceeds_the_budget(method, budget):
    sc = gc.get_scenario("case1")
    r = gc.minimize(sc, method, budget=budget, seed=1)
    assert r.nfev <= budget
    assert r.njev * GRADIENT_COST <= r.nfev


@pytest.mark.parametrize("method", ALL)
def test_same_seed_same_result_with_one_or_two_workers(method):
    sc = gc.get_scenario("case2")
    state = np.random.get_state()[1].copy()  # noqa: NPY002 (checking it is untouched)
    a = gc.minimize(sc, method, budget=scaled(method, 1500), seed=3)
    b = gc.minimize(sc, method, budget=scaled(method, 1500), seed=3, n_jobs=2)
    np.testing.assert_array_equal(np.random.get_state()[1], state)  # noqa: NPY002  # no global random state used
    assert a.fun == b.fun and a.nfev == b.nfev and a.history == b.history
    np.testing.assert_array_equal(a.x, b.x)
    # slsqp and slsqp-fd are deterministic from the guess; on the sphere every multistart start finds the same point
    if method not in DETERMINISTIC:  # from a corner, so that every method moves; an exact optimum may coincide
        corner = np.full(10, 2.5)
        r3 = gc.minimize(sphere, method, budget=scaled(method, 600), seed=3, bounds=BOX, x0=corner)
        r4 = gc.minimize(sphere, method, budget=scaled(method, 600), seed=4, bounds=BOX, x0=corner)
        # or both reached the optimum exactly before their seeds came in (basin hopping's first local step)
        exact = max(r3.fun, r4.fun) < 1e-12 and r3.history[:3] == r4.history[:3]
        assert r3.history != r4.history or not np.array_equal(r3.x, r4.x) or known_failure(method, r3) or exact


@pytest.mark.parametrize("mode", ["repair", "penalty"])
@pytest.mark.parametrize("name", ["case1", "case2"])
@pytest.mark.parametrize("method", ALL)
def test_paper_cases_feasible_in_bounds_and_honest(method, name, mode):
    sc = gc.get_scenario(name)
    r = gc.minimize(sc, method, budget=scaled(method, 1200), seed=2, constraints=mode)
    ev = gc.CostEvaluator(sc)
    assert r.x.shape == (sc.dim,) and r.constraints == mode
    assert r.fun == pytest.approx(ev.cost(r.x), abs=1e-12)  # fun is the true, unpenalised cost
    # strictly feasible by the step-by-step oracle: inequalities to 1e-8, goals to 1e-4 m, per constraint
    assert r.feasible and oracle_strictly_feasible(sc, r.x)
    worst = oracle_worst_violations(sc, r.x)
    assert r.max_violation == pytest.approx(worst.max(), abs=1e-9)
    assert list(r.violations) == list(gc.VIOLATION_COLUMNS)
    np.testing.assert_allclose(list(r.violations.values()), worst, atol=1e-9)
    lo = -np.tile([sc.v_max, sc.turn_bound], sc.n_robots * sc.n_segments)
    assert np.all(r.x >= lo - 1e-8) and np.all(r.x <= -lo + 1e-8)
    assert r.fun <= ev.cost(sc.initial_guess("straight")) + 1e-12


@pytest.mark.parametrize("method", ALL)
def test_a_failing_objective_propagates_unless_caught(method):
    def broken(X):
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):  # a bug in the user's objective shows as a bug
        gc.minimize(broken, method, budget=100, seed=0, bounds=BOX)
    r = gc.minimize(broken, method, budget=100, seed=0, bounds=BOX, catch=(RuntimeError,))
    assert not r.success and "boom" in r.message and r.status == gc.Status.FAILED and r.error


@pytest.mark.parametrize("method", ALL)
def test_callback_sees_progress_and_stops_the_run(method):
    seen = []

    def cb(info):
        seen.append((info.nfev, info.fun, info.nit, info.feasible))
        assert info.x.shape == (10,)
        return info.nfev >= 12

    r = gc.minimize(sphere, method, budget=5000, seed=0, bounds=BOX, callback=cb)
    if known_failure(method, r):
        return
    assert r.status == gc.Status.STOPPED_BY_CALLBACK and "callback" in r.message
    assert seen and seen[-1][0] >= 12 and r.nfev < 12 + 400  # at most one batch past the request
    assert [n for n, *_ in seen] == sorted(n for n, *_ in seen)
    assert [f for _, f, *_ in seen] == sorted((f for _, f, *_ in seen), reverse=True)
    full = gc.minimize(sphere, method, budget=300, seed=0, bounds=BOX)
    assert full.status in (gc.Status.BUDGET_EXHAUSTED, gc.Status.CONVERGED) or known_failure(method, full)


def test_register_method_is_public_and_guards_names():
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class NoOptions(gc.Options):
        pass

    @gc.register_method("test-centre-only", NoOptions, "evaluates the start point only")
    def centre(obj, x0, rng, opts):
        return 0, "nothing to do"

    try:
        r = gc.minimize(sphere, "test-centre-only", budget=10, seed=0, bounds=BOX)
        assert r.nfev == 1 and r.status == gc.Status.CONVERGED and r.message == "nothing to do"

        def elsewhere(obj, x0, rng, opts):
            return 0, "another method"

        with pytest.raises(ValueError, match="already registered"):  # another function under the taken name
            gc.register_method("test-centre-only", NoOptions, "again")(elsewhere)
        gc.register_method("test-centre-only", NoOptions, "again")(centre)  # the same one again: a reload
        gc.register_method("test-centre-only", NoOptions, "again", replace=True)(centre)
        with pytest.raises(ValueError, match="dataclass"):
            gc.register_method("test-bad", dict, "no")
    finally:
        from globalcoop.optimize.registry import REGISTRY

        REGISTRY.remove("test-centre-only")


def test_the_registry_is_complete_in_a_fresh_interpreter():
    import subprocess
    import sys

    code = "from globalcoop.optimize.registry import parse_options; print(parse_options('cmaes', {}).sigma0)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "0.055"


def test_bad_arguments_name_themselves():
    sc = gc.get_scenario("case1")
    with pytest.raises(ValueError, match="method"):
        gc.minimize(sc, "nelder", budget=10, seed=0)
    with pytest.raises(ValueError, match="popsz"):
        gc.minimize(sc, "cmaes", budget=10, seed=0, options={"popsz": 3})
    with pytest.raises(ValueError, match="sigma0"):
        gc.minimize(sc, "cmaes", budget=10, seed=0, options={"sigma0": 5.0})
    with pytest.raises(ValueError, match="budget"):
        gc.minimize(sc, "ga", budget=0, seed=0)
    with pytest.raises(ValueError, match="bounds"):
        gc.minimize(sphere, "ga", budget=10, seed=0)
    with pytest.raises(ValueError, match="x0"):
        gc.minimize(sc, "ga", budget=10, seed=0, x0=np.zeros(3))
    with pytest.raises(ValueError, match="constraints"):
        gc.minimize(sc, "ga", budget=10, seed=0, constraints="soft")


def test_problem_objects_and_x0_are_accepted():
    pr = TrajectoryProblem(gc.get_scenario("case1"), "penalty")
    x0 = pr.initial_guess("arc")
    r = gc.minimize(pr, "cmaes", budget=500, seed=0, x0=x0)
    assert r.nfev <= 500 and pr.nfev == r.nfev
    assert r.constraints == "penalty"


@pytest.mark.parametrize("method", ["cmaes", "de", "sa", "ga", "cmaes-ipop", "de-best1bin", "sa-metropolis", "ga-sbx"])
@pytest.mark.parametrize("mode", ["repair", "penalty"])
def test_restoration_makes_a_soft_penalty_run_strictly_feasible(method, mode):
    # a weak penalty lets the search end outside the feasible set; the shared restoration must bring it back
    sc = gc.get_scenario("case1")
    soft = TrajectoryProblem(sc, mode, penalty_weight=1.0)
    fixed = gc.minimize(soft, method, budget=6000, seed=4)
    assert fixed.nfev <= 6000 and fixed.feasible and oracle_strictly_feasible(sc, fixed.x)
    # to rounding: a method that keeps the start point sees it through the unit cube's affine map
    assert fixed.fun <= gc.CostEvaluator(sc).cost(sc.initial_guess("straight")) + 1e-12


@pytest.mark.parametrize("mode", ["repair", "penalty"])
def test_restoration_projects_a_slightly_infeasible_better_point(mode):
    from globalcoop.optimize import Objective
    from globalcoop.optimize.restoration import restore_feasibility

    sc = gc.get_scenario("case1")
    pr = TrajectoryProblem(sc, mode, penalty_weight=1.0)
    good = gc.minimize(sc, "slsqp", budget=3000, seed=0, constraints="penalty")
    x = np.array(pr.from_full(good.x))
    # a speed at its limit in a free segment (the optimum drives some robot flat out)
    at_limit = np.flatnonzero(np.isclose(np.abs(x[0::2]), sc.v_max, rtol=0, atol=1e-9))
    assert at_limit.size
    if mode == "repair":  # push the optimum just outside: that robot drives 1e-6 m/s too fast
        k = 2 * at_limit[0]
        x[k] += 1e-6 * np.sign(x[k])
    else:  # robot 1 drives 2e-5 m/s faster in the last segment: it misses its goal by 2e-4 m
        x[-2 * sc.n_robots] += 2e-5
    obj = Objective(pr, 1000)
    obj.evaluate(pr.initial_guess()[None])
    ev = obj.evaluate(x[None])
    assert not ev.feasible[0] and ev.cost[0] < good.fun + 1e-3
    note = restore_feasibility(obj)
    xb, cost, _, feasible = obj.best
    assert "restored" in note and feasible and obj.nfev <= 1000
    assert oracle_strictly_feasible(sc, pr.to_full(xb[None])[0])
    assert abs(cost - ev.cost[0]) < 1e-3  # a projection: the cost barely moves


def test_strict_tolerances_are_settable_and_checked():
    sc = gc.get_scenario("case1")
    U = np.array(sc.initial_guess("straight")).reshape(sc.n_segments, sc.n_robots, 2)
    U[3, 0, 0] += 5e-5  # robot 1 overshoots its goal by 5e-4 m
    pr = TrajectoryProblem(sc, "penalty")
    assert not pr.evaluate(U.reshape(1, -1)).feasible[0]
    loose = TrajectoryProblem(sc, "penalty", eq_tol=1e-3)
    assert loose.evaluate(U.reshape(1, -1)).feasible[0]
    assert oracle_strictly_feasible(sc, U.reshape(-1), eq_tol=1e-3)
    assert not oracle_strictly_feasible(sc, U.reshape(-1))
    rep = TrajectoryProblem(sc, "repair")
    x = np.array(rep.initial_guess())
    x[2], x[8] = sc.v_max + 2e-8, 0.0  # robot 2: 2e-8 m/s too fast in segment 1, then waits in segment 2
    assert not rep.evaluate(x[None]).feasible[0]
    assert oracle_worst_violations(sc, rep.to_full(x[None])[0])[0] == pytest.approx(2e-8, rel=1e-6)
    assert rep.worst_violations(x[None])[0, 0] == pytest.approx(2e-8, rel=1e-6)
    assert TrajectoryProblem(sc, "repair", ineq_tol=1e-7).evaluate(x[None]).feasible[0]

    for bad in (-1.0, float("nan"), "x"):
        with pytest.raises(ValueError, match="ineq_tol"):
            TrajectoryProblem(sc, ineq_tol=bad)
    with pytest.raises(ValueError, match="eq_tol"):  # a callable's tolerances are its FunctionProblem's, checked
        gc.minimize(sphere, "cmaes", budget=10, seed=0, bounds=BOX, eq_tol=-1e-3)
    with pytest.raises(ValueError, match="eq_tol"):  # a problem object keeps its own
        gc.minimize(gc.FunctionProblem(sphere, BOX), "cmaes", budget=10, seed=0, eq_tol=1e-3)
    r = gc.minimize(sc, "slsqp", budget=300, seed=0, eq_tol=1e-3, ineq_tol=1e-6)
    assert r.feasible


def test_options_carry_their_checks_and_documentation_and_the_hybrid_reads_cmaes_own():
    from dataclasses import dataclass

    from globalcoop.optimize.evolution import CMAOptions
    from globalcoop.optimize.gradient import HybridOptions, SLSQPOptions

    # the hybrid's sigma0, popsize and maxiter are CMA-ES's and SLSQP's fields: defaults, checks and texts
    for mine, theirs, name in (
        (HybridOptions, CMAOptions, "sigma0"),
        (HybridOptions, CMAOptions, "popsize"),
        (HybridOptions, SLSQPOptions, "maxiter"),
    ):
        assert getattr(mine(), name) == getattr(theirs(), name)
        assert gc.optimize.options.field_doc(mine, name) == gc.optimize.options.field_doc(theirs, name) != ""
    with pytest.raises(ValueError, match="sigma0"):
        HybridOptions(sigma0=0.0)  # (0, 1], as CMA-ES's
    # a subclass that only changes a default keeps its base's checks
    with pytest.raises(ValueError, match="restarts"):
        gc.optimize.evolution.CMAIPOPOptions(restarts="sometimes")
    # the docstring's Attributes section is written from the fields
    assert "sigma0 : float, default 0.055" in CMAOptions.__doc__

    with pytest.warns(DeprecationWarning, match="_ranges"):

        @dataclass(frozen=True)
        class Legacy(gc.Options):
            batch: int = 16
            _ranges = {"batch": (1, None)}  # noqa: RUF012  (the former form, still honoured)

    with pytest.raises(ValueError, match="batch"):
        Legacy(batch=0)


@pytest.mark.parametrize("method", ["slsqp-fd", "sa"])
@pytest.mark.parametrize("problem", ["case1", "rosenbrock-constrained"])
def test_forward_differences_in_batches_are_the_point_by_point_run_to_the_bit(monkeypatch, method, problem):
    from globalcoop.optimize.restoration import SmoothView

    def make():
        if problem == "case1":
            return gc.get_scenario("case1")
        f = lambda X: (100 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1 - X[:, :-1]) ** 2).sum(axis=1)  # noqa: E731
        ring = lambda X: (X**2).sum(axis=1, keepdims=True) - 2.0  # noqa: E731
        return gc.FunctionProblem(f, ([-2.0] * 5, [2.0] * 5), eq=ring, ineq=lambda X: X[:, :1] - 1.5)

    sizes = []
    real = gc.Objective.smooth_values

    def counted(self, X):
        sizes.append(len(X))
        return real(self, X)

    monkeypatch.setattr(gc.Objective, "smooth_values", counted)
    batched = gc.minimize(make(), method, budget=3000, seed=2)
    assert max(sizes) > 1  # the stencils came as batches
    monkeypatch.setattr(SmoothView, "prefetch", lambda self, X: None)  # every point asked for on its own
    alone = gc.minimize(make(), method, budget=3000, seed=2)
    assert (batched.fun, batched.nfev, batched.nit) == (alone.fun, alone.nfev, alone.nit)
    np.testing.assert_array_equal(batched.x, alone.x)
    assert batched.history == alone.history


def _recorded(obj: gc.Objective, tracker) -> tuple:
    best = obj.best
    bo = obj.best_objective
    return (
        obj.nfev,
        obj.batches,
        list(obj.history),
        None if best is None else (best[0].tobytes(), *best[1:]),
        None if bo is None else (bo[0], bo[1].tobytes(), bo[2]),
        None if tracker.best is None else (tracker.best[0].tobytes(), tracker.best[1]),
    )


@pytest.mark.parametrize("prior", [False, True])
@pytest.mark.parametrize("with_callback", [False, True])
def test_a_batch_of_values_is_recorded_as_its_points_one_by_one(with_callback, prior):
    # cost x0 on the disc x0^2 + x1^2 <= 1 (penalty weight 100): a first row with no finite value, rows whose
    # violation falls while their objective rises, a feasible row whose objective is above an infeasible
    # one's, ties, NaN, rows that improve, do not, and improve again; the budget ends inside the second batch
    f = lambda X: np.where(X[:, 2] > 0.9, np.nan, X[:, 0])  # noqa: E731
    disc = lambda X: (X[:, :2] ** 2).sum(axis=1, keepdims=True) - 1.0  # noqa: E731
    problem = gc.FunctionProblem(f, ([-2.0] * 3, [2.0] * 3), ineq=disc)
    X = np.random.default_rng(3).uniform(-2, 2, (40, 3))
    X[0] = np.nan
    X[1:4] = [[-1.01, 0.0, 0.0], [1.005, 0.0, 0.0], [-1.0000001, 0.0, 0.0]]  # objectives 1.0, 2.0, -1.0
    X[4:6] = [[0.4, 0.0, 0.0], [0.4, 0.0, 0.0]]  # feasible, objective above row 3's, then a tie
    X[12, 2] = 0.95  # NaN cost
    X[20:25] = [[0.5, 0.0, 0.0], [0.3, 0.0, 0.0], [0.3, 0.0, 0.0], [0.6, 0.0, 0.0], [-0.9, 0.1, 0.0]]
    seen = [[], []]
    runs = []
    for batched in (True, False):
        obj = gc.Objective(problem, 35)
        if with_callback:
            obj.callback = lambda info, s=seen[batched]: s.append((info.nfev, info.fun, info.feasible))
        with obj.tracking() as tracker:
            if prior:
                obj(X[30:31])  # something recorded before
            states = []
            for part in (X[:1], X[1:3], X[3:20], X[20:]):  # what is recorded after each batch, too
                try:
                    if batched:
                        obj.smooth_values(part)
                    else:
                        for x in part:  # the one-point path
                            obj.smooth(x, jac=False)
                except gc.BudgetExhausted:
                    pass
                states.append(_recorded(obj, tracker))
            runs.append(states)
    assert repr(runs[0]) == repr(runs[1])  # NaN as NaN
    assert runs[0][-1][0] == 35 and len(runs[0][-1][2]) >= 2  # improvements were recorded along the way
    assert repr(seen[0]) == repr(seen[1])  # NaN as NaN


def test_smooth_constraints_from_scipy_signs_make_the_contracts_pair_when_asked():
    import copy
    import pickle

    from globalcoop.optimize import SmoothConstraints

    rng = np.random.default_rng(0)
    ineq, ineq_jac, H, H_jac = rng.normal(size=5), rng.normal(size=(5, 3)), rng.normal(size=2), rng.normal(size=(2, 3))
    lazy = SmoothConstraints.from_scipy(1.5, 0.0, True, rng.normal(size=3), ineq, ineq_jac, H, H_jac)
    eager = SmoothConstraints(lazy.cost, 0.0, True, lazy.grad, -ineq, -ineq_jac, H, H_jac)
    for sm in (lazy, pickle.loads(pickle.dumps(lazy)), copy.deepcopy(lazy)):
        assert sm.G.tobytes() == eager.G.tobytes() and sm.G_jac.tobytes() == eager.G_jac.tobytes()
        assert sm.ineq.tobytes() == ineq.tobytes() and sm.ineq_jac.tobytes() == eager.ineq_jac.tobytes()
    assert lazy.G is lazy.G  # made once
    assert repr(lazy) == repr(eager)
    with pytest.raises(AttributeError, match="no attribute 'G_hess'"):
        lazy.G_hess  # noqa: B018
    with pytest.raises(dataclasses.FrozenInstanceError):
        lazy.G = ineq


@pytest.mark.parametrize("constrained", [False, True])
def test_a_few_rows_are_recorded_as_numpy_records_a_batch(constrained, monkeypatch):
    # the few-row path (Python floats) against the numpy one, batch for batch: ties, NaN and inf costs,
    # feasible rows above infeasible ones' objectives, -0.0 against 0.0, batches of 2 to base.FEW_ROWS rows
    from globalcoop.optimize import base

    f = lambda X: np.select([X[:, 2] > 0.8, X[:, 2] < -0.8], [np.nan, np.inf], np.round(X[:, 0], 1))  # noqa: E731
    disc = lambda X: (X[:, :2] ** 2).sum(axis=1, keepdims=True) - 1.0  # noqa: E731
    problem = gc.FunctionProblem(f, ([-1.5] * 3, [1.5] * 3), ineq=disc if constrained else None)
    rng = np.random.default_rng(11)
    sizes = rng.integers(2, base.FEW_ROWS + 1, 80)
    X = rng.uniform(-0.5, 0.5, (sizes.sum(), 3))
    # each batch's values from a few levels that fall from batch to batch: ties at new bests are common
    level = np.repeat(np.linspace(1.2, -1.2, len(sizes)).round(1), sizes)
    X[:, 0] = level + rng.integers(0, 3, len(X)) / 10
    X[rng.random(len(X)) < 0.1, 0] = -0.0
    runs = []
    for few in (base.FEW_ROWS, 0):
        monkeypatch.setattr(base, "FEW_ROWS", few)
        obj = gc.Objective(problem, 10**6)
        states, at = [], 0
        with obj.tracking() as tracker:
            for n in sizes:
                obj(X[at : at + n])
                at += n
                states.append(_recorded(obj, tracker))
        runs.append(states)
    assert repr(runs[0]) == repr(runs[1])
    assert len(runs[0][-1][2]) >= 2  # the best improved along the way


def test_first_lowest_is_numpys_argmin():
    from globalcoop.optimize.base import _first_lowest

    rng = np.random.default_rng(5)
    pool = np.array([np.nan, np.inf, -np.inf, -0.0, 0.0, 1.0, 1.0, -2.0])
    for _ in range(2000):
        v = rng.choice(pool, rng.integers(1, 9))
        assert _first_lowest(v.tolist()) == int(np.argmin(v)), v
