"""What every method works with: the budgeted :class:`Objective`, the :class:`Result`, options and stop signals.

Every method sees the problem only through :class:`Objective`: it is the
single function where batches are evaluated during a run, so the budget is
enforced and the evaluations are counted in one place, whatever the method.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import joblib
import numpy as np

from .options import Options
from .outputs import BatchEvaluation, SmoothConstraints
from .problem import BatchProblem
from .rows import round_integers

__all__ = [
    "GRADIENT_COST",
    "BudgetExhausted",
    "IntermediateResult",
    "MethodFailed",
    "Objective",
    "Options",
    "Result",
    "Status",
    "StopRun",
]

#: An exact gradient (with every constraint's Jacobian) counts as this many cost evaluations: its wall
#: time over one evaluation of the same point, measured by ``experiments/bench.py`` ("Exact gradients" in
#: results/bench.md) with the compiled adjoint: 1.4 on the paper cases, 2.8 at 10 robots, 4.0 to 4.2 at 30
#: (within this machine's run-to-run noise of 4). The numpy backend's complex step is 4 to 5 on the paper
#: cases but 23 to 37 at 10 robots.
GRADIENT_COST = 4


class BudgetExhausted(BaseException):
    """Raised inside a method when the evaluation budget is spent; ends the run normally.

    A ``BaseException``, as ``KeyboardInterrupt`` is: a method or library that
    wraps its evaluations in ``except Exception`` cannot swallow it and run on
    past the budget.
    """


class Status(enum.IntEnum):
    """Why a run ended: :attr:`Result.status`, an integer code as in scipy."""

    #: the method ended by its own stopping rule, within the budget
    CONVERGED = 0
    #: the evaluation budget was spent
    BUDGET_EXHAUSTED = 1
    #: the callback returned True
    STOPPED_BY_CALLBACK = 2
    #: the method or the objective raised an exception listed in ``catch``
    FAILED = 3


class TimeLimitReached(BaseException):
    """Raised inside a method when the run's ``timeout_s`` has passed: the run is recorded as failed (status 3)."""


class StopRun(BaseException):
    """Raised inside a method when the callback asks to stop; ends the run normally (a ``BaseException``, as
    :class:`BudgetExhausted` is)."""


class MethodFailed(Exception):
    """Raised by a method when its library fails (not the objective): the run is recorded as failed (status 3)."""


@dataclass(frozen=True)
class IntermediateResult:
    """What :func:`minimize`'s ``callback`` receives after each batch, as scipy's ``intermediate_result``.

    Attributes
    ----------
    x : ndarray, shape (d,)
        The best point so far, in the problem's decision space.
    fun : float
        Its true objective.
    nfev : int
        Evaluations spent so far.
    nit : int
        Batches evaluated so far (generations for population methods).
    feasible : bool
        Whether ``x`` is strictly feasible.
    """

    x: np.ndarray
    fun: float
    nfev: int
    nit: int
    feasible: bool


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
    status : int
        A :class:`Status` code: 0 converged, 1 budget exhausted, 2 stopped by
        the callback, 3 failed.
    initial_cost : float or None
        The true cost at the start point, its first evaluation (``inf`` where
        it is not finite); None if the run ended before it (a time limit).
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
    status: int = Status.CONVERGED
    initial_cost: float | None = None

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
        self._nfev0 = problem.nfev  # the problem's counter is the one counter; this run's share is the rise
        self.njev = 0
        self.lower = problem.lower
        self.upper = problem.upper
        self._best: tuple | None = None  # (key, x, cost, violation, feasible)
        self._best_objective: tuple[float, np.ndarray, float] | None = None  # (objective, x, cost)
        self.history: list[tuple[int, float]] = []
        self._trackers: list[_Tracker] = []
        self.callback: Callable[[IntermediateResult], Any] | None = None
        self.batches = 0
        #: ``time.perf_counter()`` past which no batch is evaluated (the run's ``timeout_s``), or None
        self.deadline: float | None = None
        #: the objective at the start point ``x0``, which :func:`~globalcoop.minimize` evaluates (and counts)
        #: first: a library that wants it is told it without a second evaluation
        self.start_value: float | None = None
        #: the true cost at ``x0`` from the same evaluation (:attr:`Result.initial_cost`)
        self.start_cost: float | None = None

    @property
    def nfev(self) -> int:
        """Evaluations this run has spent (its share of the problem's :attr:`~BatchProblem.nfev`)."""
        return self.problem.nfev - self._nfev0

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
        # every batch of every method passes here: attributes read once, no property or wrapper calls
        X = np.asarray(X, dtype=float)
        if X.ndim == 1:
            X = X[None]
        problem = self.problem
        if problem.integers:  # the points evaluated, and so the points recorded, are whole there
            X = round_integers(X, problem)
        n = len(X)
        if n == 0:  # nothing to evaluate, nothing to count
            return problem.evaluate(X, count=False)
        remaining = self.budget - (problem.nfev - self._nfev0)
        if remaining <= 0:
            raise BudgetExhausted
        if self.deadline is not None:
            self._check_deadline()
        if n > remaining:
            X = X[:remaining]
        take = len(X)
        ev = self._evaluate(X)
        problem.charge(take)
        self._record(X, ev.objective, ev.cost, ev.violation, ev.feasible)
        self._after_batch()
        return ev.pad(n - take)

    def smooth(self, x: np.ndarray, jac: bool = True) -> SmoothConstraints:
        """Cost and smooth constraints at ``x`` (with exact Jacobians if ``jac``), charged to the budget."""
        if not self.problem.has_smooth_constraints:
            raise TypeError(
                f"exact gradients need a problem with smooth constraints, not {type(self.problem).__name__}"
            )
        charge = self.problem.smooth_charge(jac)
        if self.remaining < charge:
            raise BudgetExhausted
        self._check_deadline()
        if self.problem.integers:
            x = round_integers(np.asarray(x, dtype=float)[None], self.problem)[0]
        sm = self.problem.smooth_constraints(x, jac=jac)
        self.problem.charge(charge)
        self.njev += int(jac)
        objective = self.problem.penalised_one(float(sm.cost), float(sm.violation))
        self._record_one(np.asarray(x, dtype=float), objective, float(sm.cost), float(sm.violation), bool(sm.feasible))
        self._after_batch()
        return sm

    def smooth_values(self, X: np.ndarray) -> list[SmoothConstraints]:
        """Values at every row of ``X`` (N, d) as ``N`` calls would give them, from one batched evaluation.

        For a problem with smooth constraints, each row is ``smooth(x, jac=False)``; otherwise its objective
        (``self(x[None])``) with no constraints. Rows are charged, recorded and reported to the callback one
        by one in order, as ``N`` calls would be, so a run is the same whether its forward differences come
        one point at a time or in batches. Rows past the budget are not evaluated: then, once the rows it
        allowed are recorded, :class:`BudgetExhausted` is raised, where the call past the budget would raise.
        """
        X = np.asarray(X, dtype=float)
        if self.problem.integers:
            X = round_integers(X, self.problem)
        take = min(len(X), self.remaining)
        if take == 0:
            if len(X):
                raise BudgetExhausted
            return []
        self._check_deadline()
        rows = X[:take]
        if self.problem.has_smooth_constraints:
            values, cost, violation, feasible = self.problem._smooth_batch(rows)
            objective = self.problem.penalised_value(cost, violation)
        else:
            ev = self.problem.evaluate(rows, count=False)
            objective, cost, violation, feasible = ev.objective, ev.cost, ev.violation, ev.feasible
            none = np.zeros((take, 0))
            values = SmoothConstraints.values_rows(
                objective, np.zeros(take), np.ones(take, dtype=bool), none, none, jac_cols=rows.shape[1]
            )
        self._record_rows(rows, objective, cost, violation, feasible)
        if take < len(X):
            raise BudgetExhausted
        return values

    def _record_rows(self, X, objective, cost, violation, feasible) -> None:
        """Charge and record the rows of ``X`` (N, d) one by one in order, as ``N`` one-point calls would.

        Without a callback only the rows that can change what is recorded are
        visited: a row whose objective, feasible cost or (infeasible)
        violation is not below every earlier row's of the batch cannot, since
        the records after that earlier row are already at least as low (each
        comparison is strict), so the run is the same to the bit in a few
        calls instead of ``N``. NaN counts as a candidate (``~(a >= b)``).
        """
        n = len(X)
        if self.callback is not None:
            for i in range(n):
                self.problem.charge(1)
                self._record_one(X[i], float(objective[i]), float(cost[i]), float(violation[i]), bool(feasible[i]))
                self._after_batch()
            return

        # per row: its objective, its cost if feasible and its violation if not (else inf), each to be
        # compared with the lowest of the earlier rows (the first row is always visited)
        V = np.empty((3, n))
        V[0] = objective
        np.copyto(V[1], np.where(feasible, cost, np.inf))
        np.copyto(V[2], np.where(feasible, np.inf, violation))
        before = np.empty_like(V)
        before[:, 0] = np.inf
        np.minimum.accumulate(V[:, :-1], axis=1, out=before[:, 1:])
        with np.errstate(invalid="ignore"):
            visit = ~(V >= before).all(axis=0)
        visit[0] = True
        charged = 0
        for i in np.flatnonzero(visit).tolist():
            self.problem.charge(i + 1 - charged)  # the counter as the i-th one-point call would see it
            charged = i + 1
            self._record_one(X[i], float(objective[i]), float(cost[i]), float(violation[i]), bool(feasible[i]))
        self.problem.charge(n - charged)
        self.batches += n

    def _check_deadline(self) -> None:
        """Both ways of evaluating stop here once the run's ``timeout_s`` has passed."""
        if self.deadline is not None and time.perf_counter() > self.deadline:
            raise TimeLimitReached

    def _after_batch(self) -> None:
        self.batches += 1
        if self.callback is not None and self._best is not None:
            _, x, cost, _, feasible = self._best
            info = IntermediateResult(x.copy(), cost, self.nfev, self.batches, feasible)
            if self.callback(info) is True:
                raise StopRun

    def _evaluate(self, X: np.ndarray) -> BatchEvaluation:
        if self.parallel is None or len(X) < 2 * self.parallel.n_jobs:
            return self.problem.evaluate(X, count=False)
        chunks = np.array_split(X, self.parallel.n_jobs)
        parts = self.parallel(joblib.delayed(self.problem.evaluate)(c, count=False) for c in chunks)
        return BatchEvaluation.concatenate(parts)

    def _record(self, X, objective, cost, violation, feasible) -> None:
        # every batch passes here: array methods and scalars, not numpy's wrappers (a tenth of the time each)
        n = len(objective)
        if n == 1:
            self._record_one(X[0], float(objective[0]), float(cost[0]), float(violation[0]), bool(feasible[0]))
        elif n <= FEW_ROWS:
            same = objective is cost
            self._record_few(X, objective.tolist(), cost.tolist(), violation.tolist(), feasible.tolist(), same)
        else:
            self._record_many(X, objective, cost, violation, feasible)

    def _record_many(self, X, objective, cost, violation, feasible) -> None:
        """:meth:`_record` of a batch in numpy: its first lowest objective, then its best row by the rule."""
        # the lowest penalised objective, whatever its feasibility (the restoration's start)
        j = int(objective.argmin())
        oj = float(objective[j])
        if math.isfinite(oj) and (self._best_objective is None or oj < self._best_objective[0]):
            self._best_objective = (oj, X[j].copy(), float(cost[j]))
        if objective is cost and math.isfinite(oj) and feasible[j]:
            # the objective is the cost (no penalty) and its first minimum is feasible: that row is also the
            # first feasible minimum, which the general rule below would pick
            self._record_one(X[j], None, oj, float(violation[j]), True)
            return
        # feasible first, then the lower true cost; while none is feasible, the lower violation
        i = int(np.where(feasible, cost, np.inf).argmin()) if feasible.any() else int(violation.argmin())
        self._record_one(X[i], None, float(cost[i]), float(violation[i]), bool(feasible[i]))

    def _record_few(self, X, objective: list, cost: list, violation: list, feasible: list, same: bool) -> None:
        """:meth:`_record_many` of a few rows given as lists (``same``: the objective is the cost), the same rows.

        A G3 family or a batch of annealing chains is two to eight rows, where
        each numpy call on them costs more than the arithmetic; the rows
        chosen are numpy's (:func:`_first_lowest` is its ``argmin``).
        """
        j = _first_lowest(objective)
        oj = objective[j]
        if math.isfinite(oj) and (self._best_objective is None or oj < self._best_objective[0]):
            self._best_objective = (oj, X[j].copy(), cost[j])
        if same and math.isfinite(oj) and feasible[j]:
            self._record_one(X[j], None, oj, violation[j], True)
            return
        if any(feasible):
            i = _first_lowest([c if ok else math.inf for c, ok in zip(cost, feasible, strict=True)])
        else:
            i = _first_lowest(violation)
        self._record_one(X[i], None, cost[i], violation[i], feasible[i])

    def _record_one(self, x, objective: float | None, cost: float, violation: float, feasible: bool) -> None:
        """:meth:`_record` of one point (``objective`` None: the batch's lowest objective is recorded already)."""
        if objective is not None and math.isfinite(objective):
            if self._best_objective is None or objective < self._best_objective[0]:
                self._best_objective = (objective, x.copy(), cost)
        if feasible:
            cand = (0.0, cost)
            for t in self._trackers:
                t.offer(x, cost)
        else:
            cand = (1.0, violation)
        if not math.isfinite(cand[1]) and self._best is not None:
            return
        if self._best is None or cand < self._best[0]:
            self._best = (cand, x.copy(), cost, violation, feasible)
            if feasible:
                self.history.append((self.nfev, cost))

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
        if math.isfinite(cost) and (self.best is None or cost < self.best[1]):
            self.best = (x.copy(), cost)


#: Batches of at most this many rows are recorded in Python floats (:meth:`Objective._record_few`).
FEW_ROWS = 8


def _first_lowest(values: list[float]) -> int:
    """numpy's ``argmin`` of a list: the index of the first lowest value, or of the first NaN if any is NaN."""
    best, low = 0, values[0]
    if low != low:
        return 0
    for k in range(1, len(values)):
        v = values[k]
        if v != v:
            return k
        if v < low:
            best, low = k, v
    return best


# ------------------------------------------------------------------ restart rules
class Stall:
    """How long a run's best value has gone without improving by more than 1e-12 relative.

    The restart rules of ``de`` and ``ga`` share it; ``at`` is the run's own
    clock (generations or evaluations).
    """

    def __init__(self, best: float, at: int) -> None:
        self.best, self.since = float(best), at

    def update(self, value: float, at: int) -> int:
        """Offer the run's best ``value`` at clock ``at``; returns the clock's advance since the last improvement."""
        if value < self.best - 1e-12 * max(1.0, abs(self.best)):
            self.best, self.since = float(value), at
        return at - self.since


def flat(f: np.ndarray) -> bool:
    """Values ``f`` (N,) equal to rounding: their spread within 1e-12 of the best, relative (at least 1)."""
    return float(f.max() - f.min()) <= 1e-12 * max(1.0, abs(float(f.min())))
