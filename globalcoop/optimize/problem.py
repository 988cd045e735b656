"""The generic problem contract every method sees: dimension, bounds and one batch evaluation.

The contract, as in pymoo: ``evaluate_batch(X (N, d)) -> (objective (N,),
violation (N,))``, every row counted in ``nfev``; the full
:class:`BatchEvaluation` also carries the true cost and the per-constraint
excess ``G (N, k)``, feasible where every ``G <= 0``.

- :class:`BatchProblem` is the base class;
- :class:`FunctionProblem` wraps any vectorised callable with bounds;
- :func:`as_problem` turns what a user hands to :func:`~globalcoop.minimize`
  into a problem; a domain registers its own descriptions with it (a
  :class:`~globalcoop.Scenario` becomes a :class:`~globalcoop.TrajectoryProblem`).

Nothing here knows of robots: this module is the bottom of the optimiser layer.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import GlobalcoopError

__all__ = ["BatchEvaluation", "BatchProblem", "FunctionProblem", "SmoothConstraints", "as_problem"]


@dataclass(frozen=True)
class BatchEvaluation:
    """Everything one batch evaluation returns.

    Attributes
    ----------
    objective : ndarray, shape (N,)
        What the optimiser minimises (penalised for trajectory problems).
    violation : ndarray, shape (N,)
        Total constraint violation, ``>= 0`` (what a penalty weighs; mixed units).
    cost : ndarray, shape (N,)
        The true objective without penalty (``C(U)`` for trajectories).
    excess : ndarray, shape (N, k)
        Per constraint kind, the largest violation minus its tolerance
        (pymoo's ``G``): a row is feasible when every entry is ``<= 0``.
        ``k = 0`` for an unconstrained problem.
    """

    objective: np.ndarray
    violation: np.ndarray
    cost: np.ndarray
    excess: np.ndarray

    @property
    def feasible(self) -> np.ndarray:
        """Strictly feasible rows with a finite cost, shape (N,) bool."""
        return np.all(self.excess <= 0.0, axis=1) & np.isfinite(self.cost)

    def pad(self, rows: int) -> BatchEvaluation:
        """The same evaluation followed by ``rows`` unevaluated rows (objective, cost, violation ``inf``)."""
        if rows <= 0:
            return self
        inf = np.full(rows, np.inf)
        return BatchEvaluation(
            *(np.concatenate([a, inf]) for a in (self.objective, self.violation, self.cost)),
            np.concatenate([self.excess, np.full((rows, self.excess.shape[1]), np.inf)]),
        )

    @staticmethod
    def concatenate(parts: list[BatchEvaluation]) -> BatchEvaluation:
        """Row-wise concatenation of several evaluations of the same problem."""
        return BatchEvaluation(
            *(np.concatenate([getattr(p, f) for p in parts]) for f in ("objective", "violation", "cost", "excess"))
        )


class BatchProblem:
    """Base class: a bounded problem evaluated in batches, with exact evaluation counting.

    Subclasses set ``lower``, ``upper`` (shape (d,)) and implement
    :meth:`_evaluate`. The other methods are hooks that optimisers use and a
    subclass may override: :meth:`initial_guess`, :meth:`random_starts`,
    :meth:`to_full`, and, for gradient methods, :meth:`smooth_constraints`
    (announced by ``has_smooth_constraints``).
    """

    lower: np.ndarray
    upper: np.ndarray
    name: str = "problem"
    #: Constraint kinds ``k``: the columns of :attr:`BatchEvaluation.excess`.
    n_constraints: int = 0
    #: Whether :meth:`smooth_constraints` is implemented (gradient methods and
    #: the feasibility restoration need it).
    has_smooth_constraints: bool = False

    def __init__(self) -> None:
        self.nfev = 0

    @property
    def n_var(self) -> int:
        """Dimension ``d`` of a decision vector."""
        return self.lower.shape[0]

    def evaluate_batch(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Objective (N,) and violation (N,) of ``X`` (N, d); counts ``N`` evaluations."""
        ev = self.evaluate_full(X)
        return ev.objective, ev.violation

    def evaluate_full(self, X: np.ndarray) -> BatchEvaluation:
        """Like :meth:`evaluate_batch`, returning the whole :class:`BatchEvaluation`; counts ``N``."""
        ev = self.evaluate_rows(X)
        self.charge(len(ev.objective))
        return ev

    def evaluate_rows(self, X: np.ndarray) -> BatchEvaluation:
        """The :class:`BatchEvaluation` of ``X`` (N, d) without counting it (for parallel workers)."""
        return self._evaluate(self._check(X))

    def charge(self, n: int) -> None:
        """Count ``n`` evaluations: :attr:`nfev` is the one counter, and this is where it moves."""
        self.nfev += int(n)

    def to_full(self, X: np.ndarray) -> np.ndarray:
        """The full decision vectors that ``X`` stands for (identity unless repaired)."""
        return np.asarray(X)

    def initial_guess(self) -> np.ndarray:
        """The default start point, shape (d,): the centre of the bounds."""
        return 0.5 * (self.lower + self.upper)

    def random_starts(self, rng: np.random.Generator, k: int) -> np.ndarray:
        """``k`` random start points, shape (k, d): uniform in the bounds."""
        return rng.uniform(self.lower, self.upper, (k, self.n_var))

    def penalised_value(self, cost: np.ndarray, violation: np.ndarray) -> np.ndarray:
        """The objective an optimiser sees for a true cost and a total violation (N,): here the cost."""
        return np.asarray(cost, dtype=float)

    def violation_report(self, x: np.ndarray) -> dict[str, float]:
        """Per constraint kind, the largest violation at one point (not counted); empty without constraints."""
        return {}

    def smooth_constraints(self, x: np.ndarray, jac: bool = True) -> SmoothConstraints:
        """Cost, smooth constraints and (if ``jac``) their Jacobians at ``x``; see :class:`SmoothConstraints`."""
        raise NotImplementedError(f"{type(self).__name__} has no smooth constraints")

    def _check(self, X) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != self.n_var:
            raise GlobalcoopError(f"X: expected shape (N, {self.n_var}), got {X.shape}")
        return X

    def _evaluate(self, X: np.ndarray) -> BatchEvaluation:  # pragma: no cover - abstract
        raise NotImplementedError


class FunctionProblem(BatchProblem):
    """Any vectorised objective ``f(X (N, d)) -> (N,)`` on a box.

    Parameters
    ----------
    f : callable
        Vectorised objective; NaN is treated as ``inf``.
    bounds : (lower, upper)
        Arrays of shape (d,) with ``lower < upper``, all finite.
    name : str
    """

    def __init__(self, f: Callable[[np.ndarray], np.ndarray], bounds, name: str | None = None) -> None:
        super().__init__()
        if not callable(f):
            raise GlobalcoopError(f"problem: expected a callable f(X) -> (N,), got {type(f).__name__}")
        try:
            lower, upper = (np.atleast_1d(np.asarray(b, dtype=float)) for b in bounds)
        except (TypeError, ValueError):
            raise GlobalcoopError("bounds: expected (lower, upper) arrays of numbers") from None
        if lower.shape != upper.shape or lower.ndim != 1 or lower.size == 0:
            raise GlobalcoopError(f"bounds: lower {lower.shape} and upper {upper.shape} must be equal 1-D shapes")
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper)) and np.all(lower < upper)):
            raise GlobalcoopError("bounds: need finite lower < upper in every coordinate")
        self.f = f
        self.lower, self.upper = lower, upper
        self.name = name or getattr(f, "__name__", "function")

    def _evaluate(self, X: np.ndarray) -> BatchEvaluation:
        y = np.asarray(self.f(X), dtype=float).reshape(-1)
        if y.shape != (X.shape[0],):
            raise GlobalcoopError(f"objective returned shape {y.shape} for a batch of {X.shape[0]}")
        y = np.where(np.isnan(y), np.inf, y)
        return BatchEvaluation(y, np.zeros_like(y), y, np.zeros((len(y), 0)))


@dataclass(frozen=True)
class SmoothConstraints:
    """Values and Jacobians of the smooth constraints at one point, for gradient methods.

    ``ineq >= 0`` and ``eq == 0``; ``*_jac`` have shape (k, d). ``violation``
    is the total violation and ``feasible`` the strict test of the same
    point, from the same pass.
    """

    cost: float
    violation: float
    feasible: bool
    grad: np.ndarray
    ineq: np.ndarray
    ineq_jac: np.ndarray
    eq: np.ndarray
    eq_jac: np.ndarray


@functools.singledispatch
def as_problem(problem, constraints: str = "repair", *, bounds=None, **tolerances: float) -> BatchProblem:
    """The :class:`BatchProblem` that ``problem`` stands for.

    Parameters
    ----------
    problem : BatchProblem, problem description or callable
        A problem is returned as it is; a description registered with
        ``as_problem.register(type)`` (a :class:`~globalcoop.Scenario`), or any
        object with an ``as_problem(constraints, **tolerances)`` method,
        builds its problem; a vectorised ``f(X (N, d)) -> (N,)`` is wrapped
        in a :class:`FunctionProblem` on ``bounds``.
    constraints : str
        The constraint mode, for descriptions that have modes.
    bounds : (lower, upper), optional
        For a plain callable.
    **tolerances : float
        ``ineq_tol``, ``eq_tol``: for descriptions that build their problem.

    Raises
    ------
    GlobalcoopError
        For anything else, or tolerances given with a ready problem.
    """
    if hasattr(problem, "as_problem"):  # a problem description that builds its problem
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
        f"problem: expected a BatchProblem, a problem description such as a Scenario, or a vectorised "
        f"callable, got {type(problem).__name__}"
    )
