"""``minimize``, its ``Result``, the method registry, and the budgeted objective.

Every method sees the problem only through :class:`Objective`: it is the
single function where batches are evaluated during a run, so the budget is
enforced and the evaluations are counted in one place, whatever the method.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time
import typing
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import joblib
import numpy as np

from ..problem import BatchEvaluation, BatchProblem, FunctionProblem, SmoothConstraints, TrajectoryProblem
from ..scenario import Scenario

__all__ = ["GRADIENT_COST", "BudgetExhausted", "Objective", "Options", "Result", "methods", "minimize", "register"]

#: An exact gradient (with the constraint Jacobians) counts as this many cost
#: evaluations: its wall time over one evaluation, measured by
#: ``experiments/bench.py`` on the paper cases (3.6 and 3.7 in results/bench.md, rounded up).
GRADIENT_COST = 4


class BudgetExhausted(Exception):
    """Raised inside a method when the evaluation budget is spent; ends the run normally."""


@dataclass(frozen=True)
class Result:
    """The outcome of one optimisation run (scipy's names first).

    Attributes
    ----------
    x : ndarray, shape (d_full,)
        Best feasible point found (the least violating one if none is
        feasible). For trajectory problems the full decision vector, with the
        solved last segment under repair.
    fun : float
        Its true objective: ``C(x)`` without penalty for trajectories.
    nfev, njev : int
        Cost evaluations and exact-gradient evaluations spent; ``nfev``
        includes ``GRADIENT_COST`` per gradient, so ``nfev <= budget``.
    nit : int
        Iterations (generations, SQP iterations) of the method.
    success : bool
        A strictly feasible point was found and the method ended without error.
    feasible : bool
        ``x`` is strictly feasible: every inequality violated by at most
        ``ineq_tol``, every goal missed by at most ``eq_tol`` (per constraint).
    message : str
    max_violation : float
        Largest single constraint violation at ``x`` (any kind, in its own unit).
    history : tuple of (int, float)
        ``(nfev, best feasible fun)`` each time the best changed, and at the end.
    method, seed, wall_time, constraints
    error : str or None
        The exception a method raised inside its library, if any (``success`` is then False).
    violations : dict of str to float
        Per constraint kind (speed, turning, separation, goal), the largest
        violation at ``x``; empty for unconstrained problems.
    """

    x: np.ndarray
    fun: float
    nfev: int
    nit: int
    success: bool
    message: str
    njev: int
    feasible: bool
    max_violation: float
    history: tuple[tuple[int, float], ...]
    method: str
    seed: int | None
    wall_time: float
    constraints: str | None = None
    error: str | None = None
    violations: dict[str, float] = dataclasses.field(default_factory=dict)

    def __repr__(self) -> str:
        return (
            f"Result(method={self.method!r}, fun={self.fun:.8g}, feasible={self.feasible}, nfev={self.nfev}, "
            f"nit={self.nit}, success={self.success}, message={self.message!r})"
        )


class Objective:
    """The budgeted, counting, parallel view of a problem that a method evaluates.

    Parameters
    ----------
    problem : BatchProblem
    budget : int
        Evaluations the run may spend; rows past it are not evaluated (their
        objective is ``inf``) and the next call raises :class:`BudgetExhausted`.
    parallel : joblib.Parallel or None
        Splits each batch into ``n_jobs`` chunks when given.

    Notes
    -----
    It keeps two points: :attr:`best`, the best strictly feasible point (the
    least violating one while none is feasible), which is what a run
    returns; and :attr:`best_objective`, the lowest penalised objective seen,
    from which the shared feasibility restoration starts.
    """

    def __init__(self, problem: BatchProblem, budget: int, parallel: joblib.Parallel | None = None) -> None:
        self.problem = problem
        self.budget = budget
        self.parallel = parallel
        self.nfev = 0
        self.njev = 0
        self.lower = problem.lower
        self.upper = problem.upper
        self._best: tuple | None = None  # (key, x, cost, violation, feasible)
        self._best_objective: tuple[float, np.ndarray, float] | None = None  # (objective, x, cost)
        self.history: list[tuple[int, float]] = []
        self._trackers: list[_Tracker] = []

    @property
    def remaining(self) -> int:
        return self.budget - self.nfev

    @property
    def exhausted(self) -> bool:
        return self.remaining <= 0

    @contextlib.contextmanager
    def limit(self, budget: int):
        """Within the block, the run may spend at most ``budget`` evaluations in all (never more than before)."""
        saved = self.budget
        self.budget = min(saved, int(budget))
        try:
            yield self
        finally:
            self.budget = saved

    @contextlib.contextmanager
    def tracking(self):
        """Within the block, ``tracker.best`` is ``(x, cost)`` of the best strictly feasible point evaluated in it.

        ``None`` while the block has evaluated no feasible point. Local steps
        of multistart methods use it to find what their step reached.
        """
        tracker = _Tracker()
        self._trackers.append(tracker)
        try:
            yield tracker
        finally:
            self._trackers.remove(tracker)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Objective (N,) of a batch (penalised for trajectories)."""
        return self.evaluate(X).objective

    def evaluate(self, X: np.ndarray) -> BatchEvaluation:
        """Objective, violation, true cost and constraint excess of a batch, within the budget."""
        X = np.asarray(X, dtype=float)
        if X.ndim == 1:
            X = X[None]
        if len(X) == 0:  # nothing to evaluate, nothing to count
            return self.problem._evaluate(X)
        if self.exhausted:
            raise BudgetExhausted
        take = min(len(X), self.remaining)
        ev = self._evaluate(X[:take])
        self.nfev += take
        self.problem.nfev += take
        self._record(X[:take], ev.objective, ev.cost, ev.violation, ev.feasible)
        return ev.pad(len(X) - take)

    def smooth(self, x: np.ndarray, jac: bool = True) -> SmoothConstraints:
        """Cost and smooth constraints at ``x`` (with exact Jacobians if ``jac``), charged to the budget."""
        if not self.problem.has_smooth_constraints:
            raise TypeError(
                f"exact gradients need a problem with smooth constraints, not {type(self.problem).__name__}"
            )
        charge = GRADIENT_COST if jac else 1
        if self.remaining < charge:
            raise BudgetExhausted
        sm = self.problem.smooth_constraints(x, jac=jac)
        self.nfev += charge
        self.njev += int(jac)
        self.problem.nfev += charge
        cost = np.array([sm.cost])
        objective = self.problem.penalised_value(cost, np.array([sm.violation]))
        self._record(x[None], objective, cost, np.array([sm.violation]), np.array([sm.feasible]))
        return sm

    def _evaluate(self, X: np.ndarray) -> BatchEvaluation:
        if self.parallel is None or len(X) < 2 * self.parallel.n_jobs:
            return self.problem._evaluate(X)
        chunks = np.array_split(X, self.parallel.n_jobs)
        return BatchEvaluation.concatenate(self.parallel(joblib.delayed(self.problem._evaluate)(c) for c in chunks))

    def _record(self, X, objective, cost, violation, feasible) -> None:
        # the lowest penalised objective, whatever its feasibility (the restoration's start)
        j = int(np.argmin(objective))
        if np.isfinite(objective[j]) and (self._best_objective is None or objective[j] < self._best_objective[0]):
            self._best_objective = (float(objective[j]), X[j].copy(), float(cost[j]))
        if self._trackers and np.any(feasible):
            k = int(np.argmin(np.where(feasible, cost, np.inf)))
            for t in self._trackers:
                t.offer(X[k], float(cost[k]))
        # feasible first, then the lower true cost; infeasible by the lower violation
        key = np.where(feasible, 0.0, 1.0), np.where(feasible, cost, violation)
        i = int(np.lexsort((key[1], key[0]))[0])
        cand = (float(key[0][i]), float(key[1][i]))
        if not np.isfinite(cand[1]) and self._best is not None:
            return
        if self._best is None or cand < self._best[0]:
            self._best = (cand, X[i].copy(), float(cost[i]), float(violation[i]), bool(feasible[i]))
            if feasible[i]:
                self.history.append((self.nfev, float(cost[i])))

    @property
    def best(self) -> tuple[np.ndarray, float, float, bool] | None:
        """``(x, cost, violation, feasible)`` of the best point so far (strict feasibility first)."""
        return None if self._best is None else self._best[1:]

    @property
    def best_objective(self) -> tuple[float, np.ndarray, float] | None:
        """``(objective, x, cost)`` of the lowest penalised objective so far."""
        return self._best_objective


class _Tracker:
    """The best strictly feasible point offered to it (see :meth:`Objective.tracking`)."""

    def __init__(self) -> None:
        self.best: tuple[np.ndarray, float] | None = None

    def offer(self, x: np.ndarray, cost: float) -> None:
        if np.isfinite(cost) and (self.best is None or cost < self.best[1]):
            self.best = (x.copy(), cost)


# ------------------------------------------------------------------ options
class Options:
    """Base of every method's options: a frozen dataclass whose fields are checked on construction.

    Each field is checked against its type hint (``int``, ``float``, ``bool``,
    ``str``, ``X | None``, ``tuple[float, ...]``; an ``int`` is accepted for a
    ``float`` and a list for a tuple), then against the class's ``_ranges``
    (``field: (low, high)``, inclusive, ``None`` for no upper bound; the
    fields in ``_open`` exclude their lower bound) and ``_choices``
    (``field: allowed values``). A subclass adds cross-field rules in
    ``_check``.
    """

    _ranges: ClassVar[dict[str, tuple]] = {}
    _open: ClassVar[frozenset[str]] = frozenset()  # fields whose lower bound is exclusive
    _choices: ClassVar[dict[str, tuple]] = {}

    def __post_init__(self) -> None:
        hints = typing.get_type_hints(type(self))
        for f in dataclasses.fields(self):
            v = _coerce(f.name, getattr(self, f.name), hints[f.name])
            object.__setattr__(self, f.name, v)
            if v is None:
                continue
            if f.name in self._choices and v not in self._choices[f.name]:
                allowed = ", ".join(map(repr, self._choices[f.name]))
                raise ValueError(f"{f.name} must be one of {allowed}, got {v!r}")
            if f.name in self._ranges:
                lo, hi = self._ranges[f.name]
                for x in v if isinstance(v, tuple) else (v,):
                    low_ok = lo is None or (x > lo if f.name in self._open else x >= lo)
                    if not (low_ok and (hi is None or x <= hi)) or x != x:
                        op = ">" if f.name in self._open else ">="
                        if hi is None:
                            want = f"{op} {lo}"
                        else:
                            want = f"in {'(' if op == '>' else '['}{lo}, {hi}]"
                        raise ValueError(f"{f.name} must be {want}, got {v!r}")
        self._check()

    def _check(self) -> None:
        """Cross-field rules of a subclass."""


def _coerce(name: str, v, hint):
    """``v`` as the type ``hint`` names, or a ValueError naming the field."""
    args = typing.get_args(hint)
    if type(None) in args:  # X | None
        if v is None:
            return None
        hint = next(a for a in args if a is not type(None))
        args = typing.get_args(hint)
    origin = typing.get_origin(hint)
    if origin is tuple:
        if not isinstance(v, (tuple, list)) or (args[-1] is not Ellipsis and len(v) != len(args)):
            raise ValueError(f"{name} must be a sequence of {len(args)} numbers, got {v!r}")
        return tuple(_coerce(name, x, args[0]) for x in v)
    if hint is bool:
        if not isinstance(v, (bool, np.bool_)):
            raise ValueError(f"{name} must be true or false, got {v!r}")
        return bool(v)
    if hint is int:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
            raise ValueError(f"{name} must be an integer, got {v!r}")
        return int(v)
    if hint is float:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise ValueError(f"{name} must be a number, got {v!r}")
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite, got {v!r}")
        return float(v)
    if hint is str:
        if not isinstance(v, str):
            raise ValueError(f"{name} must be a string, got {v!r}")
        return v
    return v


# ------------------------------------------------------------------ registry
@dataclass(frozen=True)
class MethodSpec:
    name: str
    solve: Callable[..., tuple[int, str]]
    options: type
    summary: str


_REGISTRY: dict[str, MethodSpec] = {}


def register(name: str, options: type, summary: str):
    """Decorator: register ``solve(objective, x0, rng, options) -> (nit, message)`` under ``name``."""

    def deco(fn):
        if name in _REGISTRY:
            raise ValueError(f"method {name!r} is already registered")
        _REGISTRY[name] = MethodSpec(name, fn, options, summary)
        return fn

    return deco


def methods() -> tuple[str, ...]:
    """Names of the registered methods."""
    from . import annealing, evolution, gradient  # noqa: F401  (registration side effect)

    return tuple(_REGISTRY)


def method_summary(name: str) -> str:
    methods()
    return _REGISTRY[name].summary


def parse_options(method: str, options: dict[str, Any] | None):
    """Method options from a mapping into the method's typed, frozen options class."""
    spec = _REGISTRY[method]
    options = dict(options or {})
    fields = {f.name: f for f in dataclasses.fields(spec.options)}
    unknown = sorted(set(options) - set(fields))
    if unknown:
        known = ", ".join(fields) or "none"
        raise ValueError(
            f"options: unknown option(s) {', '.join(map(repr, unknown))} for method {method!r} (known: {known})"
        )
    try:
        return spec.options(**options)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"options for method {method!r}: {exc}") from None


def _as_problem(problem, constraints: str, bounds, tolerances: dict[str, float]) -> BatchProblem:
    if isinstance(problem, Scenario):
        return TrajectoryProblem(problem, constraints, **tolerances)
    if tolerances:
        raise ValueError(
            f"{', '.join(tolerances)}: set the tolerances on the problem object, not in minimize, for a "
            f"{type(problem).__name__}"
        )
    if isinstance(problem, BatchProblem):
        return problem
    if callable(problem):
        if bounds is None:
            raise ValueError("bounds: a plain callable needs bounds=(lower, upper)")
        return FunctionProblem(problem, bounds)
    raise ValueError(
        f"problem: expected a Scenario, a BatchProblem or a vectorised callable, got {type(problem).__name__}"
    )


def _seed_sequence(seed) -> np.random.SeedSequence:
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
        raise ValueError(f"seed: expected a non-negative integer, a SeedSequence or None, got {seed!r}")
    return np.random.SeedSequence(seed)


def restoration_reserve(budget: int) -> int:
    """Evaluations kept back from a method for the shared feasibility restoration: 2% of the budget, at most 400.

    One restoration iteration costs one value and one Jacobian
    (``1 + GRADIENT_COST`` evaluations); from a nearly feasible point it
    needs one to three.
    """
    return min(int(budget) // 50, 400)


def minimize(
    problem,
    method: str,
    *,
    budget: int,
    seed: int | np.random.SeedSequence | None,
    constraints: str = "repair",
    n_jobs: int = 1,
    x0: np.ndarray | None = None,
    bounds=None,
    options: dict[str, Any] | None = None,
    ineq_tol: float | None = None,
    eq_tol: float | None = None,
    restore: bool = True,
) -> Result:
    """Minimise a problem with a registered method within an evaluation budget.

    Parameters
    ----------
    problem : Scenario, BatchProblem or callable
        A scenario (turned into a :class:`TrajectoryProblem` with
        ``constraints``), a problem object, or a vectorised ``f(X (N, d)) -> (N,)``
        together with ``bounds``.
    method : str
        One of :func:`methods`.
    budget : int
        Maximum cost evaluations (exact gradients count ``GRADIENT_COST``).
    seed : int or SeedSequence
        The only source of randomness; same seed, same result, whatever ``n_jobs``.
    constraints : {"repair", "penalty"}
        For scenarios only.
    n_jobs : int
        Workers evaluating each batch (joblib); 1 evaluates in process.
    x0 : ndarray, optional
        Start point in the problem's decision space; default: the problem's
        :meth:`~BatchProblem.initial_guess` (a scenario's ``straight`` guess,
        or the centre of the bounds). It is the first point evaluated,
        whatever the method.
    bounds : (lower, upper), optional
        For a plain callable.
    options : mapping, optional
        Method options (see each method's options class); unknown names raise.
    ineq_tol, eq_tol : float, optional
        Strict-feasibility tolerances for a scenario (defaults 1e-8 and
        1e-4 m, see :class:`TrajectoryProblem`).
    restore : bool
        Run the shared feasibility restoration after the method (for
        problems with smooth constraints): :func:`restoration_reserve`
        evaluations are kept back from the method for it, and it projects
        the lowest-objective point onto the strictly feasible set when that
        point is infeasible and better than the best feasible one.

    Returns
    -------
    Result
    """
    names = methods()
    if method not in names:
        raise ValueError(f"method: unknown {method!r}; registered: {', '.join(names)}")
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget <= 0:
        raise ValueError(f"budget: must be a positive integer, got {budget!r}")
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, (int, np.integer)) or n_jobs < 1:
        raise ValueError(f"n_jobs: must be a positive integer, got {n_jobs!r}")
    opts = parse_options(method, options)
    tolerances = {k: v for k, v in (("ineq_tol", ineq_tol), ("eq_tol", eq_tol)) if v is not None}
    prob = _as_problem(problem, constraints, bounds, tolerances)
    if x0 is None:
        x0 = prob.initial_guess()
    try:
        x0 = np.asarray(x0, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"x0: expected an array of {prob.n_var} numbers") from None
    if x0.shape != (prob.n_var,):
        raise ValueError(f"x0: expected shape ({prob.n_var},), got {x0.shape}")
    if not np.all(np.isfinite(x0)):
        raise ValueError("x0: must be finite in every coordinate")
    x0 = np.clip(x0, prob.lower, prob.upper)
    ss = _seed_sequence(seed)
    rng = np.random.default_rng(ss)
    seed_out = seed if isinstance(seed, (int, np.integer)) else None

    t0 = time.perf_counter()
    parallel = joblib.Parallel(n_jobs=n_jobs, backend="loky") if n_jobs > 1 else None
    obj = Objective(prob, int(budget), parallel)
    restore = restore and prob.has_smooth_constraints
    nit, message, ok = 0, "", True
    try:
        if parallel is not None:
            parallel.__enter__()
        try:
            # every method starts by evaluating its start point: no result is worse than the guess
            obj.evaluate(x0[None])
            with obj.limit(budget - (restoration_reserve(budget) if restore else 0)):
                nit, message = _REGISTRY[method].solve(obj, x0, rng, opts)
        except BudgetExhausted:
            message = "evaluation budget exhausted"
        except Exception as exc:  # a library failing inside a method is a recorded result
            ok = False
            message = f"{type(exc).__name__}: {exc}"
        if restore and ok:
            from .gradient import restore_feasibility

            note = restore_feasibility(obj)
            if note:
                message = f"{message or 'done'}; {note}"
    finally:
        if parallel is not None:
            parallel.__exit__(None, None, None)
    return _result(obj, prob, method, seed_out, nit, message, ok, time.perf_counter() - t0, x0)


def _result(obj, prob, method, seed, nit, message, ok, wall, x0) -> Result:
    if obj.best is None:  # nothing was evaluated: report the start point unevaluated
        xb, cost, viol, feasible = x0, math.inf, math.inf, False
    else:
        xb, cost, viol, feasible = obj.best
    x = np.array(prob.to_full(xb[None])[0], dtype=float)
    report = prob.violation_report(x)
    maxv = max(report.values()) if report else float(viol)
    hist = list(obj.history)
    if feasible and (not hist or hist[-1][0] != obj.nfev):
        hist.append((obj.nfev, cost))
    x.setflags(write=False)
    return Result(
        x=x,
        fun=float(cost),
        nfev=int(obj.nfev),
        nit=int(nit),
        success=bool(ok and feasible),
        message=message or "done",
        njev=int(obj.njev),
        feasible=bool(feasible),
        max_violation=float(maxv),
        history=tuple((int(n), float(f)) for n, f in hist),
        method=method,
        seed=seed,
        wall_time=float(wall),
        constraints=getattr(prob, "constraints", None),
        error=None if ok else message,
        violations=report,
    )
