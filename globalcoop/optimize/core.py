"""``minimize``, its ``Result``, the method registry, and the budgeted objective.

Every method sees the problem only through :class:`Objective`: it is the
single function where batches are evaluated during a run, so the budget is
enforced and the evaluations are counted in one place, whatever the method.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import joblib
import numpy as np

from ..problem import BatchEvaluation, BatchProblem, FunctionProblem, SmoothConstraints, TrajectoryProblem
from ..scenario import Scenario

__all__ = ["GRADIENT_COST", "BudgetExhausted", "Objective", "Result", "methods", "minimize", "register"]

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
        A feasible point was found and the method ended without error.
    message : str
    feasible : bool
    max_violation : float
        Largest per-kind violation at ``x``.
    history : tuple of (int, float)
        ``(nfev, best feasible fun)`` each time the best changed, and at the end.
    method, seed, wall_time, constraints
    error : str or None
        The exception a method raised inside its library, if any (``success`` is then False).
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
    """

    def __init__(self, problem: BatchProblem, budget: int, parallel: joblib.Parallel | None = None) -> None:
        self.problem = problem
        self.budget = budget
        self.parallel = parallel
        self.nfev = 0
        self.njev = 0
        self.lower = problem.lower
        self.upper = problem.upper
        self.tol = problem.feasibility_tol
        self._best: tuple | None = None  # (key, x, cost, violation)
        self.history: list[tuple[int, float]] = []

    @property
    def remaining(self) -> int:
        return self.budget - self.nfev

    @property
    def exhausted(self) -> bool:
        return self.remaining <= 0

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Objective (N,) of a batch (penalised for trajectories)."""
        return self.evaluate(X).objective

    def evaluate(self, X: np.ndarray) -> BatchEvaluation:
        """Objective, violation and true cost of a batch, within the budget."""
        X = np.asarray(X, dtype=float)
        if X.ndim == 1:
            X = X[None]
        if self.exhausted:
            raise BudgetExhausted
        take = min(len(X), self.remaining)
        ev = self._evaluate(X[:take])
        self.nfev += take
        self.problem.nfev += take
        self._record(X[:take], ev)
        if take < len(X):
            pad = np.full(len(X) - take, np.inf)
            ev = BatchEvaluation(*(np.concatenate([a, pad]) for a in (ev.objective, ev.violation, ev.cost)))
        return ev

    def smooth(self, x: np.ndarray, jac: bool = True) -> SmoothConstraints:
        """Cost and smooth constraints at ``x`` (with exact Jacobians if ``jac``), charged to the budget."""
        if not isinstance(self.problem, TrajectoryProblem):
            raise TypeError("exact gradients need a TrajectoryProblem")
        charge = GRADIENT_COST if jac else 1
        if self.remaining < charge:
            raise BudgetExhausted
        sm = self.problem.smooth_constraints(x, jac=jac)
        self.nfev += charge
        self.njev += int(jac)
        self.problem.nfev += charge
        self._record(x[None], self.problem.penalised(np.array([sm.cost]), np.array([sm.violation])))
        return sm

    def _evaluate(self, X: np.ndarray) -> BatchEvaluation:
        if self.parallel is None or len(X) < 2 * self.parallel.n_jobs:
            return self.problem._evaluate(X)
        chunks = np.array_split(X, self.parallel.n_jobs)
        parts = self.parallel(joblib.delayed(self.problem._evaluate)(c) for c in chunks)
        return BatchEvaluation(
            *(np.concatenate([getattr(p, f) for p in parts]) for f in ("objective", "violation", "cost"))
        )

    def _record(self, X: np.ndarray, ev: BatchEvaluation) -> None:
        feasible = ev.violation <= self.tol
        # feasible first, then the lower true cost; infeasible by the lower violation
        key = np.where(feasible, 0.0, 1.0), np.where(feasible, ev.cost, ev.violation)
        order = np.lexsort((key[1], key[0]))
        i = order[0]
        cand = (float(key[0][i]), float(key[1][i]))
        if not np.isfinite(cand[1]) and self._best is not None:
            return
        if self._best is None or cand < self._best[0]:
            self._best = (cand, X[i].copy(), float(ev.cost[i]), float(ev.violation[i]))
            if feasible[i]:
                self.history.append((self.nfev, float(ev.cost[i])))

    @property
    def best(self) -> tuple[np.ndarray, float, float] | None:
        """``(x, cost, violation)`` of the best point so far."""
        return None if self._best is None else self._best[1:]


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


def _as_problem(problem, constraints: str, bounds) -> BatchProblem:
    if isinstance(problem, Scenario):
        return TrajectoryProblem(problem, constraints)
    if isinstance(problem, BatchProblem):
        return problem
    if callable(problem):
        if bounds is None:
            raise ValueError("bounds: a plain callable needs bounds=(lower, upper)")
        return FunctionProblem(problem, bounds)
    raise ValueError(
        f"problem: expected a Scenario, a BatchProblem or a vectorised callable, got {type(problem).__name__}"
    )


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
        Start point in the problem's decision space; default: the scenario's
        ``straight`` guess, or the centre of the bounds. It is the first
        point evaluated, whatever the method.
    bounds : (lower, upper), optional
        For a plain callable.
    options : mapping, optional
        Method options (see each method's options class); unknown names raise.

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
    prob = _as_problem(problem, constraints, bounds)
    if x0 is None:
        x0 = prob.initial_guess() if isinstance(prob, TrajectoryProblem) else 0.5 * (prob.lower + prob.upper)
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (prob.n_var,):
        raise ValueError(f"x0: expected shape ({prob.n_var},), got {x0.shape}")
    x0 = np.clip(x0, prob.lower, prob.upper)
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    rng = np.random.default_rng(ss)
    seed_out = seed if isinstance(seed, (int, np.integer)) else None

    t0 = time.perf_counter()
    parallel = joblib.Parallel(n_jobs=n_jobs, backend="loky") if n_jobs > 1 else None
    obj = Objective(prob, int(budget), parallel)
    nit, message, ok = 0, "", True
    try:
        if parallel is not None:
            parallel.__enter__()
        try:
            # every method starts by evaluating its start point: no result is worse than the guess
            obj.evaluate(x0[None])
            nit, message = _REGISTRY[method].solve(obj, x0, rng, opts)
        except BudgetExhausted:
            message = "evaluation budget exhausted"
        except Exception as exc:  # a library failing inside a method is a recorded result
            ok = False
            message = f"{type(exc).__name__}: {exc}"
    finally:
        if parallel is not None:
            parallel.__exit__(None, None, None)
    return _result(obj, prob, method, seed_out, constraints, nit, message, ok, time.perf_counter() - t0, x0)


def _result(obj, prob, method, seed, constraints, nit, message, ok, wall, x0) -> Result:
    if obj.best is None:  # nothing was evaluated: report the start point unevaluated
        xb, cost, viol = x0, math.inf, math.inf
    else:
        xb, cost, viol = obj.best
    if isinstance(prob, TrajectoryProblem):
        x = prob.to_full(xb[None])[0]
        maxv = float(prob.evaluator.violations_batch(x[None]).max()) if np.all(np.isfinite(x)) else math.inf
        mode = prob.constraints
    else:
        x, maxv, mode = xb, float(viol), None
    feasible = bool(viol <= prob.feasibility_tol)
    hist = list(obj.history)
    if feasible and (not hist or hist[-1][0] != obj.nfev):
        hist.append((obj.nfev, cost))
    x = np.array(x, dtype=float)
    x.setflags(write=False)
    return Result(
        x=x,
        fun=float(cost),
        nfev=int(obj.nfev),
        nit=int(nit),
        success=bool(ok and feasible),
        message=message or "done",
        njev=int(obj.njev),
        feasible=feasible,
        max_violation=maxv,
        history=tuple((int(n), float(f)) for n, f in hist),
        method=method,
        seed=seed,
        wall_time=float(wall),
        constraints=mode,
        error=None if ok else message,
    )
