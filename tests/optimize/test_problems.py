"""Any user's problem, constraints included: the contract, scipy's forms, pymoo and COCO problems, the start rule.

Oracles: the closed-form constrained optimum of a small quadratic (Lagrange
conditions), the libraries' own evaluation of ``x`` (pymoo's ``evaluate``,
cocoex's problem and ``constraint``), and each constraint recomputed by hand
from ``x``.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import LinearConstraint, NonlinearConstraint

import globalcoop as gc
from globalcoop.optimize import method_spec

BOX = ([-2.0] * 3, [2.0] * 3)
ONE = np.ones(3)


def f(X):
    return ((X - 1.0) ** 2).sum(axis=1)


def ineq(X):  # sum(x) <= 1
    return X.sum(axis=1, keepdims=True) - 1.0


def eq(X):  # x0 - x2 = 0.5
    return X[:, :1] - X[:, 2:] - 0.5


#: argmin |x - 1|^2 s.t. sum(x) <= 1, x0 - x2 = 0.5: x = 1 - (2/3)(1, 1, 1) + (1/4)(1, 0, -1), both active
OPTIMUM = np.array([7 / 12, 1 / 3, 1 / 12])
F_OPT = 210 / 144


def test_the_closed_form_optimum_is_one():
    assert f(OPTIMUM[None])[0] == pytest.approx(F_OPT)
    assert ineq(OPTIMUM[None])[0, 0] == pytest.approx(0.0, abs=1e-15) and eq(OPTIMUM[None])[0, 0] == pytest.approx(0.0)


def available(names):
    return [
        pytest.param(m, marks=pytest.mark.skipif(not method_spec(m).available(), reason=f"{m}: library absent"))
        for m in names
    ]


def strictly_feasible(x, tol_ineq=1e-8, tol_eq=1e-4):
    return bool(ineq(x[None])[0, 0] <= tol_ineq and abs(eq(x[None])[0, 0]) <= tol_eq)


def budget_of(method):
    return 400 if method.startswith("optuna:") else 1000


@pytest.mark.parametrize("method", available(gc.methods()))
def test_every_method_ends_strictly_feasible_on_a_constrained_problem(method):
    prob = gc.FunctionProblem(f, BOX, ineq=ineq, eq=eq)
    r = gc.minimize(prob, method, budget=budget_of(method), seed=3)
    assert r.nfev <= budget_of(method)
    if method == "nevergrad:NGOpt" and r.status == gc.Status.FAILED:  # its numpy-2.4 bug (tests/optimize/test_peers.py)
        assert "0-dimensional" in r.message
        return
    assert r.status != gc.Status.FAILED, r.message
    assert r.feasible and strictly_feasible(r.x), (r.x, r.violations)
    assert r.fun == f(r.x[None])[0]  # the true objective at x, not a penalised value
    assert set(r.violations) == {"g1", "h1"} and r.max_violation == max(r.violations.values())
    assert r.fun >= F_OPT - 1e-4 * 2  # no feasible point is below the optimum (eq_tol lets it dip a little)


@pytest.mark.parametrize("method", available(gc.methods()))
def test_the_issues_example_is_strictly_feasible_for_every_method(method):
    r = gc.minimize(
        f,
        method,
        bounds=BOX,
        budget=budget_of(method),
        seed=0,
        constraints=[{"type": "ineq", "fun": lambda x: 1 - x.sum()}],
    )
    if method == "nevergrad:NGOpt" and r.status == gc.Status.FAILED:
        return
    assert r.feasible and r.x.sum() <= 1 + 1e-8, (method, r.x)
    assert r.fun == f(r.x[None])[0]


FORMS = {
    "vectorised": {"ineq": ineq, "eq": eq},
    "dicts": {
        "constraints": [
            {"type": "ineq", "fun": lambda x: 1 - x.sum()},
            {"type": "eq", "fun": lambda x: x[0] - x[2] - 0.5},
        ]
    },
    "nonlinear": {
        "constraints": [
            NonlinearConstraint(lambda x: x.sum(), -np.inf, 1.0),
            NonlinearConstraint(lambda x: x[0] - x[2], 0.5, 0.5),
        ]
    },
    "linear": {"constraints": LinearConstraint([[1, 1, 1], [1, 0, -1]], [-np.inf, 0.5], [1.0, 0.5])},
}


@pytest.mark.parametrize("method", ["cmaes", "de", "slsqp"])
def test_every_form_of_the_constraints_gives_the_same_run(method):
    runs = {k: gc.minimize(f, method, bounds=BOX, budget=1500, seed=5, **kw) for k, kw in FORMS.items()}
    runs["problem"] = gc.minimize(gc.FunctionProblem(f, BOX, ineq=ineq, eq=eq), method, budget=1500, seed=5)
    first = runs["problem"]
    for k, r in runs.items():
        assert r.feasible, k
        np.testing.assert_allclose(r.x, first.x, rtol=0, atol=1e-12, err_msg=k)
        assert r.nfev == first.nfev, k


def test_a_centred_sphere_does_not_start_at_its_optimum():
    r = gc.minimize(lambda X: (X**2).sum(axis=1), "cmaes", bounds=([-5.0] * 4, [5.0] * 4), budget=50, seed=0)
    assert r.history[0][1] > 0.5  # the first evaluation is a random point of the box, not the centre
    again = gc.minimize(lambda X: (X**2).sum(axis=1), "cmaes", bounds=([-5.0] * 4, [5.0] * 4), budget=50, seed=0)
    assert again.history == r.history  # drawn from the seed
    centre = gc.minimize(
        lambda X: (X**2).sum(axis=1), "cmaes", bounds=([-5.0] * 4, [5.0] * 4), budget=50, seed=0, x0="centre"
    )
    assert centre.history[0] == (1, 0.0)
    given = gc.FunctionProblem(lambda X: (X**2).sum(axis=1), ([-5.0] * 4, [5.0] * 4), x0=[1.0, 1.0, 1.0, 1.0])
    assert gc.minimize(given, "sa", budget=50, seed=0).history[0] == (1, 4.0)


def test_a_scenario_keeps_its_straight_start():
    sc = gc.get_scenario("case1")
    r = gc.minimize(sc, "sa", budget=50, seed=0)
    assert r.history[0][0] == 1
    assert r.history[0][1] == pytest.approx(gc.CostEvaluator(sc).cost(sc.initial_guess()), abs=1e-12)


# ------------------------------------------------------------------ ecosystem
#: the project's own methods (the peers are in the registry too, under "library:name")
PROJECT = [m for m in gc.methods() if ":" not in m]


def test_a_pymoo_problem_runs_with_every_project_method_and_pymoo_agrees():
    from pymoo.problems import get_problem

    lib = get_problem("g6")  # 2 variables, 2 inequalities, optimum -6961.81
    for method in PROJECT:
        prob = gc.get_problem("pymoo:g6")
        r = gc.minimize(prob, method, budget=1500, seed=1)
        out = lib.evaluate(r.x[None], return_as_dictionary=True)
        assert r.feasible and np.all(out["G"] <= 0.0), method  # pymoo's own rule, no slack
        assert r.fun == pytest.approx(float(out["F"][0, 0]), rel=1e-12)
        assert r.fun >= prob.target - 1e-6 * abs(prob.target)


def test_a_coco_constrained_problem_runs_with_every_project_method_and_cocoex_agrees():
    pytest.importorskip("cocoex")
    for method in PROJECT:
        prob = gc.get_problem("coco:bbob-constrained_f010_i02_d05")
        assert prob.n_ieq == 12 and prob.n_var == 5
        r = gc.minimize(prob, method, budget=1500, seed=2)
        assert r.history[0][0] == 1 and r.feasible, method
        assert r.fun == prob.coco(r.x)  # cocoex's own value
        assert np.max(prob.coco.constraint(r.x)) <= 0.0  # COCO's own rule (coco_is_feasible), no slack


def test_coco_starts_at_its_initial_solution():
    pytest.importorskip("cocoex")
    prob = gc.get_problem("coco:bbob_f008_i01_d10")
    r = gc.minimize(prob, "sa", budget=30, seed=0)
    assert r.history[0][1] == prob.coco(prob.coco.initial_solution)


def test_a_trajectory_problem_goes_out_to_pymoos_ga_and_comes_back_strictly_feasible():
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.optimize import minimize as pymoo_minimize

    prob = gc.TrajectoryProblem(gc.get_scenario("case1"), "repair")
    start = np.vstack([prob.initial_guess(), prob.random_starts(np.random.default_rng(0), 19)])
    res = pymoo_minimize(gc.to_pymoo(prob), GA(pop_size=20, sampling=start), ("n_eval", 400), seed=1)
    assert res.X is not None and prob.nfev == 400
    ev = prob.evaluate(res.X[None])
    assert ev.feasible[0] and float(ev.cost[0]) == pytest.approx(float(res.F[0]))


def test_register_problem_and_the_catalogue():
    gc.register_problem("test-quadratic", lambda: gc.FunctionProblem(f, BOX, ineq=ineq))
    try:
        assert "test-quadratic" in gc.problem_names() and "case1" in gc.problem_names()
        assert gc.get_problem("test-quadratic").n_ieq == 1
        assert gc.get_problem("crossing-test-0").scenario.name == "crossing-test-0"
        assert gc.get_problem("case2", constraints="penalty").constraints == "penalty"
    finally:
        from globalcoop.catalogue import _PROBLEMS

        _PROBLEMS.remove("test-quadratic")


# ------------------------------------------------------------------ bad input
BAD = [
    (lambda: gc.minimize(lambda X: X[:, :2], "cmaes", bounds=BOX, budget=10, seed=0), "objective f"),
    (lambda: gc.minimize(f, "cmaes", bounds=BOX, budget=10, seed=0, ineq=lambda X: X[0]), "ineq"),
    (
        lambda: (
            gc.FunctionProblem(f, BOX, eq=lambda X: np.zeros((len(X), 2))).evaluate(np.zeros((3, 3)))
            if False
            else gc.minimize(f, "cmaes", bounds=BOX, budget=10, seed=0, eq=lambda X: np.zeros(5))
        ),
        "eq",
    ),
    (lambda: gc.minimize(f, "cmaes", bounds=([-1.0] * 3, [1.0] * 2), budget=10, seed=0), "bounds"),
    (lambda: gc.minimize(f, "cmaes", bounds=BOX, budget=10, seed=0, constraints="repair"), "constraints"),
    (
        lambda: gc.minimize(f, "cmaes", bounds=BOX, budget=10, seed=0, constraints=[{"type": "lt", "fun": len}]),
        "constraints\\[0\\]",
    ),
    (lambda: gc.minimize(f, "cmaes", bounds=BOX, budget=10, seed=0, constraints=[object()]), "constraints\\[0\\]"),
    (lambda: gc.minimize(f, "cmaes", bounds=BOX, budget=10, seed=0, x0="middle"), "x0"),
    (lambda: gc.get_problem("coco:bbob_f999_i01_d02"), "coco:"),
    (lambda: gc.get_problem("coco:nosuite_f001_i01_d02"), "coco:"),
    (lambda: gc.get_problem("pymoo:nosuchproblem"), "pymoo:"),
    (lambda: gc.get_problem("nothing-by-this-name"), "unknown"),
    (lambda: gc.get_problem("pymoo:g1", constraints="penalty"), "constraints"),
    (lambda: gc.minimize(gc.get_problem("pymoo:g1"), "cmaes", budget=10, seed=0, bounds=BOX), "bounds"),
    (lambda: gc.minimize(gc.get_scenario("case1"), "cmaes", budget=10, seed=0, ineq=ineq), "ineq"),
]


@pytest.mark.parametrize(("call", "names"), BAD)
def test_bad_input_is_one_clear_error_naming_the_argument(call, names):
    with pytest.raises(gc.GlobalcoopError, match=names):
        call()


def test_nan_constraints_are_never_feasible():
    r = gc.minimize(f, "cmaes", bounds=BOX, budget=200, seed=0, ineq=lambda X: np.full((len(X), 1), np.nan))
    assert not r.feasible and r.max_violation == np.inf


def test_a_multi_objective_pymoo_problem_is_refused():
    from pymoo.problems import get_problem

    with pytest.raises(gc.GlobalcoopError, match="2 objectives"):
        gc.from_pymoo(get_problem("zdt1"))


# ------------------------------------------------------------------ issue 35: listing, per-point functions, failures
def test_the_catalogue_lists_every_kind_of_name_and_each_listed_name_builds():
    names = gc.problem_names()
    assert {"case1", "case2", "crossing-test-0", "line-train-9", "pymoo:g6", "pymoo:rosenbrock"} <= set(names)
    assert gc.problem_names("pymoo:g2*") == tuple(f"pymoo:g{k}" for k in ("2", "20", "21", "22", "23", "24"))
    assert gc.problem_names("CROSSING-TEST-1") == ("crossing-test-1",)  # a substring, any case
    for name in ("crossing-test-9", "pymoo:zakharov", "pymoo:g24"):
        assert gc.get_problem(name).n_var >= 2
    from globalcoop.catalogue import PYMOO_SINGLE, expand_problem_names

    for name in PYMOO_SINGLE:  # each one single-objective and built by name alone (from_pymoo refuses the others)
        gc.get_problem(f"pymoo:{name}")
    for rng in gc.problem_names("coco:"):  # each range expands to ids COCO knows (its first and last checked)
        pytest.importorskip("cocoex")
        ids = expand_problem_names(rng)
        assert len(ids) >= 24 * 15 * 6 and all(gc.get_problem(i).n_var >= 2 for i in (ids[0], ids[-1]))


def test_the_problems_command_lists_and_refuses_in_one_line(capsys):
    from globalcoop.cli import main

    assert main(["problems", "rendezvous-test-"]) == 0
    assert capsys.readouterr().out.split() == [f"rendezvous-test-{k}" for k in range(10)]
    assert main(["problems", "no-such-thing"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "nothing matches 'no-such-thing'" in err


def _rosen_point(x):
    return float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


def _rosen_batch(X):
    return np.sum(100.0 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1.0 - X[:, :-1]) ** 2, axis=1)


@pytest.mark.parametrize("n_jobs", [1, 2])
def test_a_per_point_objective_gives_the_vectorised_run_bit_for_bit(n_jobs):
    box = ([-2.0] * 4, [2.0] * 4)
    batch = gc.minimize(_rosen_batch, "de", budget=2000, seed=3, bounds=box, ineq=lambda X: X[:, :1] - 0.5)
    point = gc.minimize(
        _rosen_point, "de", budget=2000, seed=3, bounds=box, ineq=lambda x: x[:1] - 0.5, vectorized=False, n_jobs=n_jobs
    )
    assert (point.fun, point.nfev, point.x.tolist()) == (batch.fun, batch.nfev, batch.x.tolist())
    assert point.feasible and point.x[0] <= 0.5 + 1e-8


def test_a_per_point_objective_without_the_flag_is_told_what_to_do():
    with pytest.raises(ValueError, match="vectorized=False"):
        gc.minimize(_rosen_point, "de", budget=100, seed=0, bounds=([-2.0] * 3, [2.0] * 3))
    with pytest.raises(ValueError, match="vectorized"):
        gc.minimize(gc.get_scenario("case1"), "de", budget=100, seed=0, vectorized=False)


def test_per_point_constraints_in_scipys_form_are_met():
    r = gc.minimize(
        _rosen_point,
        "slsqp",
        budget=2000,
        seed=0,
        bounds=([-2.0] * 4, [2.0] * 4),
        vectorized=False,
        constraints=NonlinearConstraint(lambda x: x.sum(), -np.inf, 1.0),
    )
    assert r.feasible and r.x.sum() <= 1.0 + 1e-8


@pytest.mark.parametrize("method", ["de", "slsqp", "sa", "cmaes"])
def test_a_nan_objective_is_a_failure_said_as_one(method):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning leaks out of a run
        r = gc.minimize(lambda X: np.full(len(X), np.nan), method, budget=300, seed=0, bounds=([-1.0] * 3, [1.0] * 3))
    assert not r.success and not r.feasible and r.fun == np.inf
    assert "successfully" not in r.message
    assert r.message == f"no feasible point: the objective was NaN or infinite at all {r.nfev} point(s) evaluated"
    r = gc.minimize(
        lambda X: X.sum(axis=1),
        method,
        budget=300,
        seed=0,
        bounds=([-1.0] * 3, [1.0] * 3),
        ineq=lambda X: np.full((len(X), 1), 5.0),
    )
    assert not r.success and r.message.startswith("no feasible point: none of the")


@pytest.mark.parametrize(
    ("f", "match"),
    [
        (lambda X: X.sum(axis=1) + 0j, "real numbers, got complex"),
        (lambda X: np.array([str(v) for v in X.sum(axis=1)]), "real numbers, got values of type <U"),
        (lambda X: None, "returned None"),
        (lambda X: X.sum(axis=1)[None], r"returned shape \(1, "),
    ],
)
def test_a_function_that_returns_what_is_not_a_batch_of_reals_is_refused(f, match):
    """Issue 36: complex values lost their imaginary part, strings were parsed, None became zeros."""
    with pytest.raises(ValueError, match=match):
        gc.minimize(f, "de", budget=100, seed=0, bounds=([-1.0] * 3, [1.0] * 3))


def test_a_function_cannot_write_into_the_batch_it_is_given():
    def sneaky(X):
        out = X.sum(axis=1)
        X[:, 0] = 0.0  # after computing: the method would hold points other than those evaluated
        return out

    with pytest.raises(ValueError, match="read-only"):
        gc.minimize(sneaky, "de", budget=100, seed=0, bounds=([-1.0] * 3, [1.0] * 3))
    r = gc.minimize(
        lambda X: [float(v) for v in (X**2).sum(axis=1)], "de", budget=300, seed=0, bounds=([-1.0] * 3, [1.0] * 3)
    )  # (a list of floats is numbers of the right shape)
    assert r.fun == pytest.approx(float((r.x**2).sum()), rel=1e-12, abs=1e-300)


def test_problems_have_a_readable_repr():
    assert (
        repr(gc.FunctionProblem(f, BOX, ineq=ineq, name="quad")) == "FunctionProblem('quad', n_var=3, n_ieq=1, "
        "n_eq=0, nfev=0)"
    )
    assert (
        repr(gc.get_problem("case1")) == "TrajectoryProblem('case1', constraints='repair', n_var=18, n_ieq=3, "
        "n_eq=1, nfev=0)"
    )


class _NoInit(gc.BatchProblem):
    def __init__(self):  # forgets super().__init__()
        self.lower, self.upper = np.full(2, -1.0), np.full(2, 1.0)

    def functions(self, X):
        return X.sum(axis=1)


class _Boxed(gc.BatchProblem):
    def __init__(self, lower, upper, **attrs):
        super().__init__()
        self.lower, self.upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        self.__dict__.update(attrs)

    def functions(self, X):
        return X.sum(axis=1), np.zeros((len(X), self.n_ieq))


@pytest.mark.parametrize(
    ("problem", "match"),
    [
        (_NoInit(), r"must call super\(\).__init__\(\)"),
        (_Boxed([1.0, 0.0], [0.0, 1.0]), "lower < upper in every coordinate \\(not in coordinate 0\\)"),
        (_Boxed([-np.inf, 0.0], [0.0, 1.0]), "bounds must be finite"),
        (_Boxed([-1e308, 0.0], [1e308, 1.0]), "upper - lower"),
        (_Boxed([0.0, 0.0], [1.0, 1.0], n_ieq=1, ineq_tol=np.inf), "ineq_tol must be a finite number >= 0"),
        (_Boxed([0.0, 0.0], [1.0, 1.0], penalty_weight=0.0), "penalty_weight must be a finite number > 0"),
        (_Boxed([0.0, 0.0], [1.0, 1.0], n_ieq=-1), "n_ieq must be a whole number"),
    ],
)
def test_a_problem_that_cannot_run_is_one_clear_error_before_any_evaluation(problem, match):
    """Issue 36: library tracebacks (numpy's 'high - low < 0', 'Range exceeds valid bounds'), or an infinite
    tolerance taken unchecked so that a violated constraint read feasible."""
    with pytest.raises(ValueError, match=match):
        gc.minimize(problem, "de", budget=100, seed=0)
    assert getattr(problem, "nfev", 0) == 0


@pytest.mark.parametrize("method", ["cmaes", "cmaes+slsqp", "cmaes-ipop"])
def test_cma_es_runs_on_one_variable(method):
    """pycma needs two coordinates ('not yet initialized (dimension needed)'): the second is read by nothing."""
    r = gc.minimize(lambda X: ((X - 0.3) ** 2).sum(axis=1), method, budget=300, seed=0, bounds=([-1.0], [1.0]))
    assert r.x.shape == (1,) and abs(r.x[0] - 0.3) < 1e-5 and r.nfev <= 300


def test_a_registered_problem_cannot_take_a_scenarios_name_or_silently_replace_another():
    """Issue 36: a plugin could register case1 (get_problem and experiments then disagreed), and a second
    registration from the same module (two lambdas) replaced the first without a word."""
    from globalcoop.catalogue import _PROBLEMS

    for name in ("case1", "crossing-test-3", "mine.toml"):
        with pytest.raises(ValueError, match="is a scenario's name already"):
            gc.register_problem(name, lambda: gc.FunctionProblem(f, BOX))
    gc.register_problem("test-twice", lambda: gc.FunctionProblem(f, BOX))
    try:
        with pytest.raises(ValueError, match="already registered"):
            gc.register_problem("test-twice", lambda: gc.FunctionProblem(f, BOX, ineq=ineq))
        gc.register_problem("test-twice", lambda: gc.FunctionProblem(f, BOX, ineq=ineq), replace=True)
        assert gc.get_problem("test-twice").n_ieq == 1
    finally:
        _PROBLEMS.remove("test-twice")


@pytest.mark.parametrize(
    ("constraint", "match"),
    [
        (NonlinearConstraint(lambda x: x.sum(), np.nan, 1.0), "must not be NaN"),
        (NonlinearConstraint(lambda x: x.sum(), 0.0, [1.0, np.nan]), "must not be NaN"),
        (LinearConstraint(np.ones((1, 3)), 2.0, 1.0), "need lb <= ub"),
    ],
)
def test_scipy_constraints_with_bounds_that_mean_nothing_are_refused(constraint, match):
    """Issue 36: a NaN side of a NonlinearConstraint was dropped without a word."""
    with pytest.raises(ValueError, match=match):
        gc.minimize(f, "de", budget=100, seed=0, bounds=BOX, constraints=constraint)


# ------------------------------------------------------------------ tolerances that cannot be gamed
def _rosen(X):
    return (100.0 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1.0 - X[:, :-1]) ** 2).sum(axis=1)


#: issue 35's 6-D Rosenbrock with sum(x^2) <= 0.14 and x0 + x1 = 0.5: its constrained optimum, by SLSQP from
#: 200 starts with both constraints met to 1e-12 (experiments/tolerance_check.py; the issue quotes 4.358996)
ROSEN_OPTIMUM = 4.358996161041515


def _rosen_problem(**tols):
    return gc.FunctionProblem(
        _rosen,
        ([-2.0] * 6, [2.0] * 6),
        ineq=lambda X: (X**2).sum(axis=1, keepdims=True) - 0.14,
        eq=lambda X: X[:, :1] + X[:, 1:2] - 0.5,
        **tols,
    )


@pytest.mark.parametrize("method", ["de", "cmaes"])
def test_at_the_defaults_no_method_passes_a_users_constrained_optimum_through_the_tolerance(method):
    r = gc.minimize(_rosen_problem(), method, budget=5000, seed=0)
    assert r.feasible and r.violations["g1"] == 0.0 and r.violations["h1"] <= 1e-8
    assert r.fun >= ROSEN_OPTIMUM - 1e-6 * ROSEN_OPTIMUM  # at most |multiplier| x 1e-8 below: rounding's order
    # the former defaults, set by hand, let the same run pass the optimum by more than 1e-4 (the test can fail)
    old = gc.minimize(_rosen_problem(ineq_tol=1e-8, eq_tol=1e-4), method, budget=5000, seed=0)
    assert old.feasible and old.fun < ROSEN_OPTIMUM - 1e-4


def test_each_kind_of_problem_keeps_its_own_feasibility_rule_and_says_it():
    own = _rosen_problem()
    assert (own.ineq_tol, own.eq_tol) == (gc.optimize.problem.GENERIC_INEQ_TOL, 1e-8)
    assert own.tolerance_rule == "G <= 0, |H| <= 1e-8 (the generic rule)"
    g6 = gc.get_problem("pymoo:g6")  # pymoo's Individual: cv_ieq eps 0, cv_eq eps 1e-4
    assert (g6.ineq_tol, g6.eq_tol) == (0.0, 1e-4) and g6.tolerance_rule == "G <= 0 (pymoo's rule)"
    coco = gc.get_problem("coco:bbob-constrained_f001_i01_d02")  # coco_is_feasible: every g <= 0.0
    assert coco.ineq_tol == 0.0 and coco.tolerance_rule == "G <= 0 (COCO's rule)"
    traj = gc.get_problem("case1")
    assert traj.tolerance_rule == "G <= 1e-8, |H| <= 1e-4 (the trajectory model's rule: own units, goals in m)"
    g6.ineq_tol = 2.5e-7
    assert g6.tolerance_rule == "G <= 2.5e-7 (set for this run)"
    assert gc.get_problem("pymoo:g1").ineq_tol == 0.0  # set on one problem, not on its kind


def test_without_slack_a_gradient_method_ends_inside_g6_not_on_its_far_side():
    lib_optimum = -6961.81387558015  # pymoo's
    for method in ("slsqp-multistart", "mbh", "sa-metropolis"):
        r = gc.minimize(gc.get_problem("pymoo:g6"), method, budget=1500, seed=1)
        assert r.feasible and max(r.violations.values()) == 0.0, method
        assert r.fun >= lib_optimum - 1e-9 * abs(lib_optimum), method


@pytest.mark.parametrize("name", ["evaluate_batch", "evaluate_full", "evaluate_rows"])
def test_the_former_evaluation_verbs_warn_and_count_as_evaluate_does(name):
    X = np.array([[0.5, -0.25, 0.0], [2.0, 0.0, 0.0]])
    pr = gc.FunctionProblem(lambda X: (X**2).sum(axis=1), BOX, ineq=lambda X: X[:, :1] - 1.0)
    with pytest.warns(DeprecationWarning, match=f"{name} is deprecated.*evaluate"):
        old = getattr(pr, name)(X)
    new = pr.evaluate(X)
    assert pr.nfev == 4
    got = old if name == "evaluate_batch" else (old.objective, old.violation)
    np.testing.assert_array_equal(got[0], new.objective)
    np.testing.assert_array_equal(got[1], new.violation)
    assert list(new.feasible) == [True, False]
    pr.evaluate(X, count=False)
    assert pr.nfev == 4
