"""``minimize``, its ``Result``, the method registry, and the budgeted objective.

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
import typing
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import joblib
import numpy as np

from .._checks import choice, integer, number
from ..errors import GlobalcoopError
from ..problem import BatchEvaluation, BatchProblem, FunctionProblem, SmoothConstraints

__all__ = ["GRADIENT_COST", "BudgetExhausted", "Objective", "Options", "Result", "methods", "minimize", "register"]

#: An exact gradient (with every constraint's Jacobian) counts as this many cost evaluations: its wall
#: time over one evaluation of the same point, measured by ``experiments/bench.py`` ("Exact gradients" in
#: results/bench.md) with the compiled adjoint: 1.4 on the paper cases, 2.8 at 10 robots, 4.0 to 4.2 at 30
#: (within this machine's run-to-run noise of 4). The numpy backend's complex step is 4 to 5 on the paper
#: cases but 23 to 37 at 10 robots.
GRADIENT_COST = 4


class BudgetExhausted(Exception):
    """Raised inside a method when the evaluation budget is spent; ends the run normally."""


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


class StopRun(Exception):
    """Raised inside a method when the callback asks to stop; ends the run normally."""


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
        X = np.asarray(X, dtype=float)
        if X.ndim == 1:
            X = X[None]
        if len(X) == 0:  # nothing to evaluate, nothing to count
            return self.problem.evaluate_rows(X)
        if self.exhausted:
            raise BudgetExhausted
        take = min(len(X), self.remaining)
        ev = self._evaluate(X[:take])
        self.problem.charge(take)
        self._record(X[:take], ev.objective, ev.cost, ev.violation, ev.feasible)
        self._after_batch()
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
        self.problem.charge(charge)
        self.njev += int(jac)
        cost = np.array([sm.cost])
        objective = self.problem.penalised_value(cost, np.array([sm.violation]))
        self._record(x[None], objective, cost, np.array([sm.violation]), np.array([sm.feasible]))
        self._after_batch()
        return sm

    def _after_batch(self) -> None:
        self.batches += 1
        if self.callback is not None and self._best is not None:
            _, x, cost, _, feasible = self._best
            info = IntermediateResult(x.copy(), cost, self.nfev, self.batches, feasible)
            if self.callback(info) is True:
                raise StopRun

    def _evaluate(self, X: np.ndarray) -> BatchEvaluation:
        if self.parallel is None or len(X) < 2 * self.parallel.n_jobs:
            return self.problem.evaluate_rows(X)
        chunks = np.array_split(X, self.parallel.n_jobs)
        parts = self.parallel(joblib.delayed(self.problem.evaluate_rows)(c) for c in chunks)
        return BatchEvaluation.concatenate(parts)

    def _record(self, X, objective, cost, violation, feasible) -> None:
        # the lowest penalised objective, whatever its feasibility (the restoration's start)
        j = int(np.argmin(objective))
        if np.isfinite(objective[j]) and (self._best_objective is None or objective[j] < self._best_objective[0]):
            self._best_objective = (float(objective[j]), X[j].copy(), float(cost[j]))
        # feasible first, then the lower true cost; while none is feasible, the lower violation
        feasible_cost = np.where(feasible, cost, np.inf)
        i = int(np.argmin(feasible_cost))
        if feasible[i]:
            cand = (0.0, float(cost[i]))
            for t in self._trackers:
                t.offer(X[i], float(cost[i]))
        else:
            i = int(np.argmin(violation))
            cand = (1.0, float(violation[i]))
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
            if f.name in self._choices:
                choice(v, f.name, self._choices[f.name])
            if f.name in self._ranges:
                lo, hi = self._ranges[f.name]
                for x in v if isinstance(v, tuple) else (v,):
                    number(x, f.name, lo, hi, above=f.name in self._open)
        self._check()

    def _check(self) -> None:
        """Cross-field rules of a subclass."""


def _coerce(name: str, v, hint):
    """``v`` as the type ``hint`` names (checked by :mod:`globalcoop._checks`), or an error naming the field."""
    args = typing.get_args(hint)
    if type(None) in args:  # X | None
        if v is None:
            return None
        hint = next(a for a in args if a is not type(None))
        args = typing.get_args(hint)
    origin = typing.get_origin(hint)
    if origin is tuple:
        if not isinstance(v, (tuple, list)) or (args[-1] is not Ellipsis and len(v) != len(args)):
            raise GlobalcoopError(f"{name} must be a sequence of {len(args)} numbers, got {v!r}")
        return tuple(_coerce(name, x, args[0]) for x in v)
    if hint is bool:
        if not isinstance(v, (bool, np.bool_)):
            raise GlobalcoopError(f"{name} must be true or false, got {v!r}")
        return bool(v)
    if hint is int:
        return integer(v, name)
    if hint is float:
        return number(v, name)
    if hint is str:
        if not isinstance(v, str):
            raise GlobalcoopError(f"{name} must be a string, got {v!r}")
        return v
    return v


# ------------------------------------------------------------------ registry
class MethodFailed(Exception):
    """Raised by a method when its library fails (not the objective): the run is recorded as failed (status 3)."""


@dataclass(frozen=True)
class MethodSpec:
    name: str
    solve: Callable[..., tuple[int, str]]
    options: type
    summary: str
    #: the library that does the work, the module to import for it, and the extra that installs it
    library: str = "globalcoop"
    module: str | None = None
    extra: str | None = None
    #: the method ignores its seed: runs with different seeds are one run repeated
    deterministic: bool = False

    def available(self) -> bool:
        """Whether the method's library imports here."""
        if self.module is None:
            return True
        import importlib.util

        return importlib.util.find_spec(self.module) is not None

    def version(self) -> str | None:
        """The installed version of the method's library, or None if it is absent."""
        from importlib import metadata

        try:
            return metadata.version(self.library if self.module else "globalcoop")
        except metadata.PackageNotFoundError:
            return None

    def install(self) -> str:
        return f'pip install "globalcoop[{self.extra}]"' if self.extra else ""


_REGISTRY: dict[str, MethodSpec] = {}
#: prefix -> resolver(name after the prefix) -> MethodSpec or None: every optimizer of a library's own registry
_PREFIXES: dict[str, Callable[[str], MethodSpec | None]] = {}


def register_prefix(prefix: str, resolve: Callable[[str], MethodSpec | None]) -> None:
    """Resolve ``"<prefix>:<NAME>"`` method names that are not registered one by one (a library's registry)."""
    _PREFIXES[prefix] = resolve


def register_method(
    name: str,
    options: type,
    summary: str,
    *,
    replace: bool = False,
    library: str = "globalcoop",
    module: str | None = None,
    extra: str | None = None,
    deterministic: bool = False,
):
    """Decorator: register ``solve(objective, x0, rng, options) -> (nit, message)`` as method ``name``.

    Parameters
    ----------
    name : str
        The name :func:`minimize` and experiment files use.
    options : type
        A frozen dataclass of the method's options (subclass
        :class:`Options` to get every field checked); :func:`minimize`
        builds it from the ``options`` mapping.
    summary : str
        One line for ``globalcoop methods``.
    replace : bool
        Registering a name that exists raises unless this is true.
    library, module, extra : str
        The library that does the work (a PyPI name, for its version), the
        module to import for it, and the optional extra that installs it; a
        method whose module is absent stays listed, with that install command.
    deterministic : bool
        The method ignores its seed (the report then compares two such
        methods exactly, without a test: their seeds replicate nothing).

    Notes
    -----
    ``solve`` sees the problem only through its :class:`Objective`: ``objective(X)``
    evaluates a batch ``X (N, d)`` within the budget, ``objective.lower`` and
    ``.upper`` are the bounds, and :class:`BudgetExhausted` ends the run normally.

    Examples
    --------
    >>> import numpy as np
    >>> import globalcoop as gc
    >>> from dataclasses import dataclass
    >>> @dataclass(frozen=True)
    ... class RandomOptions(gc.Options):
    ...     batch: int = 32
    >>> @gc.register_method("random-search-doc", RandomOptions, "uniform random search")
    ... def random_search(obj, x0, rng, opts):
    ...     while not obj.exhausted:
    ...         obj(rng.uniform(obj.lower, obj.upper, (opts.batch, len(x0))))
    ...     return 0, "budget spent"
    >>> r = gc.minimize(lambda X: (X**2).sum(axis=1), "random-search-doc", budget=500, seed=0,
    ...                 bounds=([-1.0] * 2, [1.0] * 2))
    >>> r.nfev, r.fun < 0.05
    (500, True)
    """
    if not isinstance(name, str) or not name:
        raise GlobalcoopError(f"register_method: name must be a non-empty string, got {name!r}")
    if not (isinstance(options, type) and dataclasses.is_dataclass(options)):
        raise GlobalcoopError(f"register_method: options for {name!r} must be a dataclass type, got {options!r}")

    def deco(fn):
        if name in _REGISTRY and not replace:
            raise GlobalcoopError(f"method {name!r} is already registered (pass replace=True to replace it)")
        _REGISTRY[name] = MethodSpec(name, fn, options, summary, library, module, extra, deterministic)
        return fn

    return deco


#: The internal spelling of :func:`register_method`.
register = register_method


def methods() -> tuple[str, ...]:
    """Names of the registered methods (complete on import of :mod:`globalcoop`)."""
    return tuple(_REGISTRY)


def method_summary(name: str) -> str:
    """The one-line summary of a registered method."""
    return _spec(name).summary


def method_spec(name: str) -> MethodSpec:
    """The registration of method ``name`` (library, version, availability); unknown names raise."""
    return _spec(name)


def _spec(name: str) -> MethodSpec:
    if isinstance(name, str) and name in _REGISTRY:
        return _REGISTRY[name]
    if isinstance(name, str) and ":" in name:
        prefix, rest = name.split(":", 1)
        if prefix in _PREFIXES:
            spec = _PREFIXES[prefix](rest)
            if spec is not None:
                return spec
    raise GlobalcoopError(f"method: unknown {name!r}; registered: {', '.join(_REGISTRY)}")


def parse_options(method: str, options: dict[str, Any] | None):
    """Method options from a mapping into the method's typed, frozen options class."""
    spec = _spec(method)
    if options is not None and not isinstance(options, dict):
        raise GlobalcoopError(f"options for method {method!r}: expected a mapping of option names, got {options!r}")
    options = dict(options or {})
    fields = {f.name: f for f in dataclasses.fields(spec.options)}
    unknown = sorted(set(options) - set(fields))
    if unknown:
        known = ", ".join(fields) or "none"
        raise GlobalcoopError(
            f"options: unknown option(s) {', '.join(map(repr, unknown))} for method {method!r} (known: {known})"
        )
    try:
        return spec.options(**options)
    except (TypeError, ValueError) as exc:
        raise GlobalcoopError(f"options for method {method!r}: {exc}") from None


def _as_problem(problem, constraints: str, bounds, tolerances: dict[str, float]) -> BatchProblem:
    if hasattr(problem, "as_problem"):  # a problem description, such as a Scenario, that builds its problem
        return problem.as_problem(constraints, **tolerances)
    if tolerances:
        raise GlobalcoopError(
            f"{', '.join(tolerances)}: set the tolerances on the problem object, not in minimize, for a "
            f"{type(problem).__name__}"
        )
    if isinstance(problem, BatchProblem):
        return problem
    if callable(problem):
        if bounds is None:
            raise GlobalcoopError("bounds: a plain callable needs bounds=(lower, upper)")
        return FunctionProblem(problem, bounds)
    raise GlobalcoopError(
        f"problem: expected a BatchProblem, an object with as_problem() such as a Scenario, or a vectorised "
        f"callable, got {type(problem).__name__}"
    )


def _seed_sequence(seed) -> np.random.SeedSequence:
    if isinstance(seed, np.random.SeedSequence):
        return seed
    return np.random.SeedSequence(None if seed is None else integer(seed, "seed (or a SeedSequence, or None)", 0))


def reflect(z: np.ndarray) -> np.ndarray:
    """Mirror points into the unit cube ``[0, 1]^d`` (a step symmetric in the box, unlike clipping)."""
    z = np.mod(z, 2.0)
    return np.where(z > 1.0, 2.0 - z, z)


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
    callback: Callable[[IntermediateResult], Any] | None = None,
    catch: tuple[type[BaseException], ...] = (),
) -> Result:
    """Minimise a problem with a registered method within an evaluation budget.

    Parameters
    ----------
    problem : BatchProblem, Scenario or callable
        A problem object; anything with ``as_problem(constraints, **tolerances)``
        (a :class:`~globalcoop.Scenario` builds its
        :class:`~globalcoop.TrajectoryProblem`); or a vectorised
        ``f(X (N, d)) -> (N,)`` together with ``bounds``.
    method : str
        One of :func:`methods`.
    budget : int
        Maximum cost evaluations (exact gradients count ``GRADIENT_COST``).
    seed : int or SeedSequence
        The only source of randomness; same seed, same result, whatever ``n_jobs``.
    constraints : str
        Passed to ``as_problem`` (for scenarios: ``"repair"`` or ``"penalty"``).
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
    spec = _spec(method)
    if not spec.available():
        raise GlobalcoopError(f"method {method!r} needs {spec.library}, which is not installed: {spec.install()}")
    budget = integer(budget, "budget", 1)
    n_jobs = integer(n_jobs, "n_jobs", 1)
    opts = parse_options(method, options)
    tolerances = {k: v for k, v in (("ineq_tol", ineq_tol), ("eq_tol", eq_tol)) if v is not None}
    prob = _as_problem(problem, constraints, bounds, tolerances)
    if x0 is None:
        x0 = prob.initial_guess()
    try:
        x0 = np.asarray(x0, dtype=float)
    except (TypeError, ValueError):
        raise GlobalcoopError(f"x0: expected an array of {prob.n_var} numbers") from None
    if x0.shape != (prob.n_var,):
        raise GlobalcoopError(f"x0: expected shape ({prob.n_var},), got {x0.shape}")
    if not np.all(np.isfinite(x0)):
        raise GlobalcoopError("x0: must be finite in every coordinate")
    x0 = np.clip(x0, prob.lower, prob.upper)
    ss = _seed_sequence(seed)
    rng = np.random.default_rng(ss)
    seed_out = seed if isinstance(seed, (int, np.integer)) else None

    t0 = time.perf_counter()
    parallel = joblib.Parallel(n_jobs=n_jobs, backend="loky") if n_jobs > 1 else None
    obj = Objective(prob, int(budget), parallel)
    restore = restore and prob.has_smooth_constraints
    if callback is not None and not callable(callback):
        raise GlobalcoopError(f"callback: expected a callable, got {callback!r}")
    if not isinstance(catch, tuple) or not all(isinstance(c, type) and issubclass(c, BaseException) for c in catch):
        raise GlobalcoopError(f"catch: expected a tuple of exception types, got {catch!r}")
    obj.callback = callback
    nit, message, ok, status = 0, "", True, Status.CONVERGED
    try:
        if parallel is not None:
            parallel.__enter__()
        try:
            # every method starts by evaluating its start point: no result is worse than the guess
            obj.evaluate(x0[None])
            with obj.limit(budget - (restoration_reserve(budget) if restore else 0)):
                nit, message = spec.solve(obj, x0, rng, opts)
                if obj.exhausted:
                    status = Status.BUDGET_EXHAUSTED
        except BudgetExhausted:
            message, status = "evaluation budget exhausted", Status.BUDGET_EXHAUSTED
        except StopRun:
            message, status = "stopped by the callback", Status.STOPPED_BY_CALLBACK
        except MethodFailed as exc:  # the library failed, not the objective: always recorded
            ok, status = False, Status.FAILED
            message = str(exc)
        except catch as exc:  # a failure the caller asked to record
            ok, status = False, Status.FAILED
            message = f"{type(exc).__name__}: {exc}"
        obj.callback = None  # the restoration is not the method's: no callback, and it cannot be stopped
        if restore and ok:
            from .gradient import restore_feasibility

            note = restore_feasibility(obj)
            if note:
                message = f"{message or 'done'}; {note}"
    finally:
        if parallel is not None:
            parallel.__exit__(None, None, None)
    return _result(obj, prob, method, seed_out, nit, message, ok, time.perf_counter() - t0, x0, status)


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
    )
