"""``minimize``: one method, one problem, one budget, one seed; a :class:`~globalcoop.optimize.Result`."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from .._checks import boolean, integer, number, seed_sequence
from .._workers import loky_parallel, one_blas_thread
from ..errors import GlobalcoopError
from .base import (
    BudgetExhausted,
    IntermediateResult,
    MethodFailed,
    Objective,
    Result,
    Status,
    StopRun,
    TimeLimitReached,
)
from .problem import BatchProblem, as_problem
from .registry import method_spec, parse_options
from .restoration import restoration_reserve, restore_feasibility

__all__ = ["INTEGER_ROUNDS", "INTEGER_SHARE", "integer_reserve", "minimize", "polish_integers", "start_point"]


def start_point(problem, seed: int | np.random.SeedSequence | None, how: str | None = None) -> np.ndarray:
    """The point a run of ``problem`` with ``seed`` starts from when given no ``x0`` (or ``x0=how``), shape (d,).

    The same point :func:`minimize` evaluates first; see its ``x0``.
    """
    return _start(problem, how, seed_sequence(seed))


def _start(prob, how: str | None, ss: np.random.SeedSequence) -> np.ndarray:
    """The start point when none is given (``None``) or one is named (``"centre"``, ``"random"``).

    A random start draws from its own stream of the run's seed (a child of
    ``ss`` that ``ss`` itself never spawns), so the method's stream is what it
    would be with the start given.
    """
    rng = np.random.default_rng(np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, 2**31)))
    if how is None:
        return prob.start(rng)
    if how in ("centre", "center"):
        return 0.5 * (prob.lower + prob.upper)
    if how == "random":
        return rng.uniform(prob.lower, prob.upper)
    raise GlobalcoopError(f"x0: expected a point of {prob.n_var} numbers, 'centre' or 'random', got {how!r}")


def minimize(
    problem,
    method: str,
    *,
    budget: int,
    seed: int | np.random.SeedSequence | None,
    constraints=None,
    n_jobs: int = 1,
    x0: np.ndarray | str | None = None,
    bounds=None,
    ineq: Callable[[np.ndarray], np.ndarray] | None = None,
    eq: Callable[[np.ndarray], np.ndarray] | None = None,
    options: dict[str, Any] | None = None,
    ineq_tol: float | None = None,
    eq_tol: float | None = None,
    restore: bool = True,
    callback: Callable[[IntermediateResult], Any] | None = None,
    catch: tuple[type[BaseException], ...] = (),
    timeout_s: float | None = None,
    vectorized: bool = True,
    integers=None,
) -> Result:
    """Minimise a problem with a registered method within an evaluation budget.

    Parameters
    ----------
    problem : BatchProblem, Scenario or callable
        A problem object (:class:`BatchProblem`); a description that
        :func:`as_problem` turns into one (a :class:`~globalcoop.Scenario`
        builds its :class:`~globalcoop.TrajectoryProblem`); or a vectorised
        ``f(X (N, d)) -> (N,)`` together with ``bounds`` (and optionally
        ``ineq``, ``eq`` or ``constraints``).
    method : str
        One of :func:`methods`.
    budget : int
        Maximum cost evaluations (exact gradients count ``GRADIENT_COST``).
    seed : int or SeedSequence
        The only source of randomness; same seed, same result, whatever ``n_jobs``.
    constraints : str, or scipy's constraints, optional
        For a scenario, the constraint mode: ``"repair"`` (default) or
        ``"penalty"``. For a callable, constraints in any of scipy's forms:
        dicts ``{"type": "ineq", "fun": g}`` (``g(x) >= 0``) and
        ``{"type": "eq", ...}``, ``NonlinearConstraint``, ``LinearConstraint``,
        or a list of them.
    n_jobs : int
        Workers evaluating each batch (joblib); 1 evaluates in process.
    x0 : ndarray, "centre" or "random", optional
        Start point in the problem's decision space. By default the
        problem's :meth:`~BatchProblem.start`: a scenario's ``straight``
        guess, a problem's own ``x0``, else a uniformly random point of the
        box drawn from ``seed`` (``"random"`` asks for that one; ``"centre"``
        for the centre of the box). It is the first point evaluated,
        whatever the method.
    bounds : (lower, upper), optional
    ineq, eq : callable, optional
        For a plain callable: vectorised ``ineq(X) -> (N, k)``, satisfied
        where ``<= 0``, and ``eq(X) -> (N, l)``, satisfied where ``= 0``.
    options : mapping, optional
        Method options (see each method's options class); unknown names raise.
    ineq_tol, eq_tol : float, optional
        Strict-feasibility tolerances, passed to ``as_problem`` (for a
        scenario, defaults 1e-8 and 1e-4 m, see ``TrajectoryProblem``).
    restore : bool
        Run the shared feasibility restoration after the method (for
        problems with smooth constraints): :func:`restoration_reserve`
        evaluations are kept back from the method for it, and it projects
        the lowest-objective point onto the strictly feasible set when that
        point is infeasible and better than the best feasible one.
    callback : callable, optional
        ``callback(intermediate)`` after every batch the method evaluates (a
        generation of a population method; a point or a gradient of SLSQP),
        with an :class:`IntermediateResult`. Returning ``True`` stops the run
        cleanly (status 2); the restoration still runs.
    catch : tuple of exception types
        Exceptions raised by the method or the objective that become a
        recorded, failed result (status 3) instead of propagating, as in
        optuna. By default, ``()``, they propagate: a bug in a user's objective
        shows as a bug. The experiment runner passes ``(Exception,)``.
    timeout_s : float, optional
        Seconds of wall time the method may take (no limit by default): past
        it no batch is evaluated, and in the main thread an alarm also
        interrupts a method that stops evaluating (a sleep, a hang in Python
        code). A run that overruns is failed (status 3), with the best point
        it found.
    integers : sequence of int, optional
        For a plain callable: the coordinates that take whole values, each
        evaluation rounding them into the bounds (docs/loop.md says how each
        method searches them). A problem carries its own ``integers``.
    vectorized : bool
        For a plain callable: True (the default) if ``f``, ``ineq`` and ``eq``
        take a batch ``X (N, d)``; False if they take one point ``x (d,)``
        (scipy's convention), each row then evaluated in turn, and ``n_jobs``
        workers sharing a batch's rows (:class:`FunctionProblem`).

    Returns
    -------
    Result

    Examples
    --------
    >>> import globalcoop as gc
    >>> r = gc.minimize(gc.get_scenario("case1"), "cmaes", budget=2000, seed=1)
    >>> r.feasible, r.nfev <= 2000, r.fun < -56.0
    (True, True, True)
    >>> stop = gc.minimize(gc.get_scenario("case1"), "cmaes", budget=2000, seed=1, callback=lambda i: i.nfev >= 100)
    >>> int(stop.status), stop.nfev < 200
    (2, True)
    """
    spec = method_spec(method)
    if not spec.available():
        raise GlobalcoopError(f"method {method!r} needs {spec.library}, which is not installed: {spec.install()}")
    budget, n_jobs = integer(budget, "budget", 1), integer(n_jobs, "n_jobs", 1)
    opts = parse_options(method, options)
    prob = _problem(problem, constraints, bounds, ineq, eq, ineq_tol, eq_tol, vectorized, integers)
    ss = seed_sequence(seed)
    x0 = _checked_start(prob, x0, ss)
    rng, restore = np.random.default_rng(ss), boolean(restore, "restore")
    run = _Run(spec, method, opts, prob, budget, x0, rng, restore, *_hooks(callback, catch, timeout_s), n_jobs)
    return run.result(seed if isinstance(seed, (int, np.integer)) else None)


def _hooks(callback, catch, timeout_s) -> tuple:
    """``catch``, ``timeout_s`` and ``callback``, checked."""
    if callback is not None and not callable(callback):
        raise GlobalcoopError(f"callback: expected a callable, got {callback!r}")
    if not isinstance(catch, tuple) or not all(isinstance(c, type) and issubclass(c, BaseException) for c in catch):
        raise GlobalcoopError(f"catch: expected a tuple of exception types, got {catch!r}")
    if timeout_s is not None:
        timeout_s = number(timeout_s, "timeout_s (seconds)", 0.0, above=True)
    return catch, timeout_s, callback


def _problem(problem, constraints, bounds, ineq, eq, ineq_tol, eq_tol, vectorized, integers) -> BatchProblem:
    """The checked :class:`BatchProblem` of :func:`minimize`'s arguments."""
    extra: dict[str, Any] = {k: v for k, v in (("ineq_tol", ineq_tol), ("eq_tol", eq_tol)) if v is not None}
    if not boolean(vectorized, "vectorized"):
        if not callable(problem) or isinstance(problem, BatchProblem) or hasattr(problem, "as_problem"):
            raise GlobalcoopError(
                "vectorized: False is for a plain callable f(x); a problem object says how it evaluates"
            )
        extra["vectorized"] = False
    if integers is not None:
        if isinstance(problem, BatchProblem) or hasattr(problem, "as_problem"):
            raise GlobalcoopError(
                f"integers: set them on the problem object ({type(problem).__name__}.integers), "
                "not in minimize; integers= is for a plain callable"
            )
        extra["integers"] = integers
    prob = as_problem(problem, constraints, bounds=bounds, ineq=ineq, eq=eq, **extra)
    prob.check()
    return prob


def _checked_start(prob: BatchProblem, x0, ss: np.random.SeedSequence) -> np.ndarray:
    """The run's start point, shape (d,): given, named, or the problem's own; finite, and clipped into the box."""
    if x0 is None or isinstance(x0, str):
        x0 = _start(prob, x0, ss)
    try:
        x0 = np.asarray(x0, dtype=float)
    except (TypeError, ValueError):
        raise GlobalcoopError(f"x0: expected an array of {prob.n_var} numbers") from None
    if x0.shape != (prob.n_var,):
        raise GlobalcoopError(f"x0: expected shape ({prob.n_var},), got {x0.shape}")
    if not np.all(np.isfinite(x0)):
        raise GlobalcoopError("x0: must be finite in every coordinate")
    return np.clip(x0, prob.lower, prob.upper)


class _Run:
    """One checked run of :func:`minimize`: the worker pool, the time limit, the method, how it ended, the finish.

    How a run ends maps to a :class:`Status` and a message in the project's
    words; the integer descent and the feasibility restoration are the
    harness's, after the method, with no callback and no time limit.
    """

    def __init__(self, spec, method, opts, prob, budget, x0, rng, restore, catch, timeout_s, callback, n_jobs):
        self.spec, self.method, self.opts, self.prob = spec, method, opts, prob
        self.budget, self.x0, self.rng, self.catch, self.timeout_s = budget, x0, rng, catch, timeout_s
        self.restore = restore and prob.has_smooth_constraints
        self.parallel = loky_parallel(n_jobs) if n_jobs > 1 else None  # workers die with this process
        self.obj = Objective(prob, int(budget), self.parallel)
        self.obj.callback = callback
        self.nit, self.message, self.ok, self.status = 0, "", True, Status.CONVERGED

    def result(self, seed: int | None) -> Result:
        t0 = time.perf_counter()
        if self.timeout_s is not None:
            self.obj.deadline = t0 + self.timeout_s
        alarm = _alarm(self.timeout_s)
        try:
            if self.parallel is not None:
                self.parallel.__enter__()
            with one_blas_thread():  # the same numbers whatever the machine's core count
                self._solve(alarm)
                self._finish()
        finally:
            alarm.close()
            if self.parallel is not None:
                self.parallel.__exit__(None, None, None)
        return _result(
            self.obj,
            self.prob,
            self.method,
            seed,
            self.nit,
            self.message,
            self.ok,
            time.perf_counter() - t0,
            self.x0,
            self.status,
        )

    def _solve(self, alarm: _alarm) -> None:
        """The start point, then the method within its share of the budget; how it ended, as status and message."""
        obj, budget = self.obj, self.budget
        try:
            alarm.arm()  # here, where a limit that has passed already is caught as one
            # every method starts by evaluating its start point: no result is worse than the guess
            start = obj.evaluate(self.x0[None])
            obj.start_value, obj.start_cost = float(start.objective[0]), float(start.cost[0])
            reserve = (restoration_reserve(budget) if self.restore else 0) + integer_reserve(budget, self.prob)
            with obj.limit(budget - reserve):
                try:
                    self.nit, self.message = self.spec.solve(obj, self.x0, self.rng, self.opts)
                finally:
                    alarm.close()  # the method is done: nothing after it is interrupted
                if obj.exhausted:  # the budget stopped it: said in the project's words, whatever the library said
                    self.status = Status.BUDGET_EXHAUSTED
                    if "budget" not in self.message:
                        self.message = (
                            f"evaluation budget spent; {self.message}" if self.message else "evaluation budget spent"
                        )
        except BudgetExhausted:
            self.message, self.status = "evaluation budget exhausted", Status.BUDGET_EXHAUSTED
        except StopRun:
            self.message, self.status = "stopped by the callback", Status.STOPPED_BY_CALLBACK
        except TimeLimitReached:  # a run that overruns is a failed run, and the grid goes on
            self._failed(f"timed out: the run took longer than timeout_s = {self.timeout_s:g} s")
        except MethodFailed as exc:  # the library failed, not the objective: always recorded
            self._failed(str(exc))
        except MemoryError as exc:  # numpy refuses an allocation at once: a problem too large for this method
            raise GlobalcoopError(
                f"{self.method}: not enough memory for {self.prob.n_var} variables ({exc}); choose "
                "a method that keeps less state per variable, or a smaller problem"
            ) from None
        except self.catch as exc:  # a failure the caller asked to record
            self._failed(f"{type(exc).__name__}: {exc}")
        if self.ok and obj.nfev > budget:  # evaluations charged past the objective (the problem evaluated directly)
            self._failed(
                f"{obj.nfev} evaluations charged, over the budget of {budget}: the method evaluated the "
                "problem outside its budgeted objective"
            )

    def _failed(self, message: str) -> None:
        self.ok, self.status, self.message = False, Status.FAILED, message

    def _finish(self) -> None:
        """The harness's steps after the method: the integer descent, then the feasibility restoration."""
        obj = self.obj
        obj.deadline = None  # the harness's steps, not the method's: they run to their end
        obj.callback = None  # and no callback can stop them
        if not self.ok:
            return
        if self.prob.integers and obj.best is not None:
            self._note(polish_integers(obj))
        if self.restore:  # after the descent, whose evaluations it sees
            self._note(restore_feasibility(obj))

    def _note(self, note: str) -> None:
        if note:
            self.message = f"{self.message or 'done'}; {note}"


#: Share of the budget kept for the descent over integer coordinates, and its cap in rounds of neighbours.
INTEGER_SHARE, INTEGER_ROUNDS = 0.1, 50


def integer_reserve(budget: int, prob) -> int:
    """Evaluations kept back from the method for :func:`polish_integers` (none without integer coordinates)."""
    if not prob.integers:
        return 0
    return min(int(INTEGER_SHARE * budget), INTEGER_ROUNDS * 2 * len(prob.integers))


def polish_integers(obj: Objective) -> str:
    """A descent over the integer coordinates from the run's best point: each round evaluates its ``+-1`` neighbours.

    The rounded function is flat along an integer coordinate between two
    whole values, so a method that follows gradients or small steps can end
    one value off; this moves to the best neighbour (the run's own order:
    strictly feasible first, then the lower cost) while one improves and the
    budget lasts. Returns a note for the message, empty if nothing moved.
    """
    prob = obj.problem
    idx = list(prob.integers)
    lo, hi = np.ceil(prob.lower[idx]), np.floor(prob.upper[idx])
    moves = 0
    while obj.remaining > 0:
        x = obj.best[0]
        cands = []
        for j, i in enumerate(idx):
            for step in (-1.0, 1.0):
                if lo[j] <= x[i] + step <= hi[j]:
                    y = x.copy()
                    y[i] += step
                    cands.append(y)
        if not cands:
            break
        obj.evaluate(np.array(cands[: obj.remaining]))
        if np.array_equal(obj.best[0], x):
            break
        moves += 1
    return f"{moves} integer step(s) from the best point" if moves else ""


def _no_feasible_point(obj: Objective, prob, violation: float) -> str:
    """What happened in a run that ended without a strictly feasible point with a finite objective."""
    n = obj.nfev
    if obj.best_objective is None:  # no finite (penalised) objective was ever seen
        what = "the objective or a constraint" if prob.n_constraints else "the objective"
        return f"no feasible point: {what} was NaN or infinite at all {n} point(s) evaluated"
    return (
        f"no feasible point: none of the {n} point(s) evaluated is strictly feasible (the least violating "
        f"has a total violation of {violation:.3g})"
    )


class _alarm:
    """SIGALRM ``seconds`` after :meth:`arm`, raising :class:`TimeLimitReached` in the main thread (a no-op
    elsewhere, or without a limit); :meth:`close` cancels it and restores the caller's handler."""

    def __init__(self, seconds: float | None) -> None:
        import signal
        import threading

        self.active = False
        self.ring = None  # the handler, where an alarm can be set at all
        if seconds is None or threading.current_thread() is not threading.main_thread():
            return
        if not hasattr(signal, "setitimer"):  # pragma: no cover - Windows: the per-batch check alone
            return
        self.signal = signal

        def ring(signum, frame):
            raise TimeLimitReached

        self.ring, self.seconds = ring, seconds

    def arm(self) -> None:
        """Start the clock: called inside the block that catches :class:`TimeLimitReached`, as it may ring at once."""
        if self.ring is not None and not self.active:
            self.previous = self.signal.signal(self.signal.SIGALRM, self.ring)
            self.active = True
            self.signal.setitimer(self.signal.ITIMER_REAL, self.seconds)

    def close(self) -> None:
        if self.active:
            self.signal.setitimer(self.signal.ITIMER_REAL, 0.0)
            self.signal.signal(self.signal.SIGALRM, self.previous)
            self.active = False


def _result(obj, prob, method, seed, nit, message, ok, wall, x0, status) -> Result:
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
    if ok and not feasible:  # said as a failure, whatever the library said ("terminated successfully")
        message = _no_feasible_point(obj, prob, viol)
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
        status=int(status),
        initial_cost=obj.start_cost,
    )
