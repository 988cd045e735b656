"""The problem contract every method sees: bounds, one batch evaluation, constraints in pymoo's signs.

A problem is a box ``lower <= x <= upper`` (shape (d,)) and, for a batch
``X`` (N, d), its functions (:meth:`BatchProblem.functions`):

- the objective ``F (N,)``, minimised;
- the inequalities ``G (N, k) <= 0`` (pymoo's sign: a row satisfies one where it is at most 0);
- the equalities ``H (N, l) = 0``.

A point is strictly feasible when every inequality holds to ``ineq_tol``
(``G <= ineq_tol``) and every equality to ``eq_tol`` (``|H| <= eq_tol``), one
constraint at a time. Each kind of problem keeps its own published rule
(:attr:`BatchProblem.tolerance_source`): the trajectory model's 1e-8 and
1e-4 m, pymoo's ``G <= 0`` and ``|H| <= 1e-4``, COCO's ``G <= 0``; a problem
without one (a user's own) takes the generic rule, ``G <= 0`` and
``|H| <= 1e-8`` (:data:`GENERIC_INEQ_TOL`, :data:`GENERIC_EQ_TOL`), under which
a method cannot pass below the constrained optimum by using the tolerance
(by more than about ``|multiplier| x 1e-8``).
Every evaluation goes through :meth:`BatchProblem.evaluate`, which
counts it; what a method sees is the :class:`BatchEvaluation`: the objective
it minimises (``F + penalty_weight * violation`` when there are
constraints), the true cost ``F``, the total violation and the per-constraint
excess over the tolerances.

- :class:`BatchProblem` is the base class (subclass it and implement :meth:`~BatchProblem.functions`);
- :class:`FunctionProblem` wraps vectorised callables ``f``, ``ineq``, ``eq`` on a box;
- :func:`as_problem` turns what a user hands to :func:`~globalcoop.minimize`
  into a problem; a domain registers its own descriptions with it (a
  :class:`~globalcoop.Scenario` becomes a :class:`~globalcoop.TrajectoryProblem`).

Nothing here knows of robots: this module is the bottom of the optimiser layer.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable

import numpy as np

from .._checks import boolean, check_name, number
from ..errors import GlobalcoopError
from .constraints import from_scipy
from .outputs import BatchEvaluation, SmoothConstraints
from .rows import as_bounds, as_rows, integer_indices, round_integers, violations_by_name

__all__ = [
    "EQ_TOL",
    "GENERIC_EQ_TOL",
    "GENERIC_INEQ_TOL",
    "INEQ_TOL",
    "PENALTY_WEIGHT",
    "BatchEvaluation",
    "BatchProblem",
    "FunctionProblem",
    "SmoothConstraints",
    "as_problem",
]

#: The trajectory model's strict feasibility (MODEL.md): an inequality's violation, in its own unit (rounding).
INEQ_TOL = 1e-8
#: The trajectory model's strict feasibility: a goal's miss in m (CEC 2006/2017's equality tolerance).
EQ_TOL = 1e-4
#: The generic rule, for a problem without a suite's own: no slack on an inequality, so that no method can
#: reach below the constrained optimum through it (1e-8 of slack let SLSQP pass pymoo's g6 optimum by 7e-6).
GENERIC_INEQ_TOL = 0.0
#: The generic rule on an equality: 1e-8 (1e-4 let ``de`` pass a 6-D Rosenbrock's optimum by 1.9e-3), which
#: the shared restoration (SLSQP on the smooth constraints) reaches from any nearly feasible point.
GENERIC_EQ_TOL = 1e-8
#: The penalty's weight on the total violation: an exact (non-squared) penalty, whose minimisers are
#: feasible once the weight exceeds the constraints' Lagrange multipliers. Not tuned.
PENALTY_WEIGHT = 100.0


class BatchProblem:
    """Base class: a bounded problem evaluated in batches, with exact evaluation counting.

    A subclass sets ``lower`` and ``upper`` (shape (d,)), calls
    ``super().__init__()``, declares its constraints in ``n_ieq`` and
    ``n_eq``, and implements :meth:`functions`. Callers use three verbs:
    :meth:`functions` (the raw ``F, G, H``), :meth:`evaluate` (what an
    optimiser sees of a batch, counted) and :meth:`smooth_constraints`
    (values and Jacobians at one point, for gradient methods). A subclass
    may override :meth:`start`, :meth:`random_starts`, :meth:`to_full`,
    :meth:`smooth_constraints` with :meth:`smooth_charge` (exact
    derivatives) and, to judge a batch in its own way, :meth:`judge`; not
    :meth:`evaluate` or :meth:`charge`, which count (docs/problems.md).

    Attributes
    ----------
    lower, upper : ndarray, shape (d,)
    name : str
    n_ieq, n_eq : int
        How many inequalities (columns of ``G``) and equalities (of ``H``).
    ineq_tol, eq_tol : float
        Strict feasibility: ``G <= ineq_tol`` and ``|H| <= eq_tol``, each
        constraint. By default the generic rule, ``0`` and ``1e-8``; a suite's
        problems set their own.
    tolerance_source : str
        Where the default tolerances come from (``"the generic rule"``,
        ``"pymoo's"``, ...); :attr:`tolerance_rule` says the rule in force.
    penalty_weight : float
        The objective a method minimises is ``F + penalty_weight * violation``.
    x0 : ndarray of shape (d,), or None
        The problem's own start point, if it has one.
    nfev : int
        Evaluations counted so far (every row of every batch).

    Examples
    --------
    >>> import numpy as np
    >>> import globalcoop as gc
    >>> class Disc(gc.BatchProblem):
    ...     n_ieq = 1
    ...     def __init__(self):
    ...         super().__init__()
    ...         self.lower, self.upper = np.full(2, -2.0), np.full(2, 2.0)
    ...     def functions(self, X):
    ...         F = (X[:, 0] - 1) ** 2 + (X[:, 1] - 1) ** 2
    ...         G = (X**2).sum(axis=1, keepdims=True) - 1  # inside the unit disc: G <= 0
    ...         return F, G
    >>> r = gc.minimize(Disc(), "cmaes", budget=2000, seed=0)
    >>> r.feasible, bool(np.allclose(r.x, np.sqrt(0.5), atol=1e-3))
    (True, True)
    """

    lower: np.ndarray
    upper: np.ndarray
    name: str = "problem"
    n_ieq: int = 0
    n_eq: int = 0
    ineq_tol: float = GENERIC_INEQ_TOL
    eq_tol: float = GENERIC_EQ_TOL
    tolerance_source: str = "the generic rule"
    penalty_weight: float = PENALTY_WEIGHT
    x0: np.ndarray | None = None
    #: constraints met through the penalised objective (pymoo's GA does not then handle them): not so in repair mode
    penalty_mode: bool = True
    #: indices of the coordinates that take whole values: every evaluation rounds them (see :func:`integer_indices`)
    integers: tuple[int, ...] = ()

    def __init__(self) -> None:
        self.nfev = 0

    @property
    def tolerance_rule(self) -> str:
        """The strict-feasibility rule in force, in words: ``"G <= 0, |H| <= 1e-8 (the generic rule)"``.

        The source is named when the tolerances are the kind's own defaults;
        tolerances set on the problem or by an experiment read "(set for this run)".
        """
        kind = type(self)
        own = (self.ineq_tol, self.eq_tol) == (kind.ineq_tol, kind.eq_tol)
        parts = [f"G <= {_short(self.ineq_tol)}"] if self.n_ieq else []
        parts += [f"|H| <= {_short(self.eq_tol)}"] if self.n_eq else []
        if not parts:
            return "no constraints"
        return f"{', '.join(parts)} ({kind.tolerance_source if own else 'set for this run'})"

    def check(self) -> None:
        """Raise one clear error if the problem cannot be run: bounds, constraint counts, tolerances, counter.

        :func:`~globalcoop.minimize` calls it before anything is evaluated, so a
        subclass's mistake is said in its own words, not as a library's
        traceback deep in a method.
        """
        who = type(self).__name__
        if not isinstance(getattr(self, "nfev", None), (int, np.integer)):
            raise GlobalcoopError(f"{who}: no evaluation counter: its __init__ must call super().__init__()")
        lower, upper = getattr(self, "lower", None), getattr(self, "upper", None)
        if not (isinstance(lower, np.ndarray) and isinstance(upper, np.ndarray)):
            raise GlobalcoopError(f"{who}: lower and upper must be numpy arrays of shape (d,)")
        if lower.ndim != 1 or lower.shape != upper.shape or lower.size == 0:
            raise GlobalcoopError(f"{who}: lower {lower.shape} and upper {upper.shape} must be equal 1-D shapes")
        with np.errstate(over="ignore", invalid="ignore"):
            span = upper - lower
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper)) and np.all(np.isfinite(span))):
            raise GlobalcoopError(f"{who}: bounds must be finite, and so must upper - lower (no overflow)")
        if not np.all(lower < upper):
            worst = int(np.argmin(span))
            raise GlobalcoopError(f"{who}: need lower < upper in every coordinate (not in coordinate {worst})")
        for attr in ("n_ieq", "n_eq"):
            v = getattr(self, attr)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise GlobalcoopError(f"{who}: {attr} must be a whole number >= 0, got {v!r}")
        if self.integers:
            self.integers = integer_indices(self.integers, self)
        for attr, positive in (("ineq_tol", False), ("eq_tol", False), ("penalty_weight", True)):
            v = getattr(self, attr)
            ok = isinstance(v, (int, float, np.floating)) and not isinstance(v, bool) and math.isfinite(v)
            if not ok or v < 0 or (positive and v == 0):
                raise GlobalcoopError(f"{who}: {attr} must be a finite number {'>' if positive else '>='} 0, got {v!r}")

    @property
    def n_var(self) -> int:
        """Dimension ``d`` of a decision vector."""
        return self.lower.shape[0]

    def __repr__(self) -> str:
        try:
            cons = f", n_ieq={self.n_ieq}, n_eq={self.n_eq}" if self.n_constraints else ""
            mode = getattr(self, "constraints", None)  # a trajectory problem's mode
            mode = f", constraints={mode!r}" if isinstance(mode, str) else ""
            return f"{type(self).__name__}({self.name!r}{mode}, n_var={self.n_var}{cons}, nfev={self.nfev})"
        except (AttributeError, IndexError):  # a subclass caught half-built: the default
            return object.__repr__(self)

    @property
    def n_constraints(self) -> int:
        """Columns of :attr:`BatchEvaluation.excess`: ``n_ieq + n_eq``."""
        return self.n_ieq + self.n_eq

    @property
    def has_smooth_constraints(self) -> bool:
        """Whether :meth:`smooth_constraints` serves gradient methods and the restoration: any constrained problem.

        The base class differentiates by forward differences (:meth:`smooth_charge` counts them).
        """
        return self.n_constraints > 0

    # ------------------------------------------------------------------ the contract
    def functions(self, X: np.ndarray):
        """The problem's functions at a batch ``X`` (N, d): ``F``, or ``(F, G)``, or ``(F, G, H)``.

        ``F`` has shape (N,); ``G`` (N, n_ieq), feasible where ``<= 0``;
        ``H`` (N, n_eq), feasible where ``= 0``. NaN counts as ``inf``
        (the worst value, never feasible).
        """
        raise NotImplementedError(f"{type(self).__name__} must implement functions(X) -> (F, G, H)")

    def evaluate(self, X: np.ndarray, *, count: bool = True) -> BatchEvaluation:
        """What an optimiser sees of a batch ``X`` (N, d): its :class:`BatchEvaluation`; counts ``N`` evaluations.

        The one way to evaluate a batch. Every call counts, so a method that
        reaches past its :class:`~globalcoop.Objective` to the problem is seen
        to overspend its budget (and its run is recorded as failed);
        ``count=False`` is the Objective's own path (it charges what it
        spends) and its parallel workers' (their copy's count would be lost).
        """
        ev = self.judge(self._check(X))
        if count:
            self.charge(len(ev.objective))
        return ev

    def judge(self, X: np.ndarray) -> BatchEvaluation:
        """The judgement of a checked batch ``X`` (N, d), not counted: :meth:`evaluation` of :meth:`functions`.

        Override it only for a problem that judges a batch in another way
        than ``G <= ineq_tol``, ``|H| <= eq_tol`` per constraint (the
        trajectory problem judges per kind of constraint, in one compiled
        pass); call :meth:`evaluate`, which counts, never this.
        """
        return self.evaluation(*self._functions(X))

    def evaluate_batch(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Deprecated: ``evaluate(X)``'s ``objective`` and ``violation``."""
        ev = self._deprecated("evaluate_batch", X)
        return ev.objective, ev.violation

    def evaluate_full(self, X: np.ndarray) -> BatchEvaluation:
        """Deprecated: :meth:`evaluate`."""
        return self._deprecated("evaluate_full", X)

    def evaluate_rows(self, X: np.ndarray) -> BatchEvaluation:
        """Deprecated: :meth:`evaluate`."""
        return self._deprecated("evaluate_rows", X)

    def _deprecated(self, name: str, X: np.ndarray) -> BatchEvaluation:
        warnings.warn(
            f"BatchProblem.{name} is deprecated and will be removed in the next release; use evaluate(X), "
            "which returns the whole BatchEvaluation (objective, violation, cost, excess, feasible)",
            DeprecationWarning,
            stacklevel=3,
        )
        return self.evaluate(X)

    def charge(self, n: int) -> None:
        """Count ``n`` evaluations: :attr:`nfev` is the one counter, and this is where it moves."""
        self.nfev += int(n)

    def to_full(self, X: np.ndarray) -> np.ndarray:
        """The full decision vectors that ``X`` stands for (identity unless repaired)."""
        return np.asarray(X)

    def initial_guess(self) -> np.ndarray:
        """The centre of the bounds, shape (d,) (``x0="centre"`` of :func:`~globalcoop.minimize`)."""
        return 0.5 * (self.lower + self.upper)

    def start(self, rng: np.random.Generator) -> np.ndarray:
        """The start point of a run given no ``x0``, shape (d,): the problem's own :attr:`x0`, else uniform in the box.

        A random start, rather than the centre, keeps a problem whose optimum
        is the centre of its box (a sphere or Rastrigin at 0) from being
        "solved" by its first evaluation. ``rng`` is the run's own stream
        for it, drawn from the run's seed.
        """
        if self.x0 is not None:
            return np.asarray(self.x0, dtype=float)
        return rng.uniform(self.lower, self.upper)

    def random_starts(self, rng: np.random.Generator, k: int) -> np.ndarray:
        """``k`` random start points, shape (k, d): uniform in the bounds."""
        return rng.uniform(self.lower, self.upper, (k, self.n_var))

    def penalised_value(self, cost: np.ndarray, violation: np.ndarray) -> np.ndarray:
        """The objective a method sees, (N,): ``cost + penalty_weight * violation`` (the cost if unconstrained)."""
        if self.n_constraints == 0:
            return np.asarray(cost, dtype=float)
        cost, violation = np.asarray(cost, dtype=float), np.asarray(violation, dtype=float)
        if cost.shape == violation.shape == (1,):  # one point (gradient methods)
            return np.array([self.penalised_one(float(cost[0]), float(violation[0]))])
        violation = np.where(np.isnan(violation), np.inf, violation)
        with np.errstate(invalid="ignore"):
            objective = np.asarray(cost, dtype=float) + self.penalty_weight * violation
        return np.where(np.isnan(objective), np.inf, objective)

    def penalised_one(self, cost: float, violation: float) -> float:
        """:meth:`penalised_value` of one point, in Python floats (numpy's doubles: the same bits)."""
        if self.n_constraints == 0:
            return cost
        v = math.inf if math.isnan(violation) else violation
        o = cost + self.penalty_weight * v
        return math.inf if math.isnan(o) else o

    def violation_report(self, x: np.ndarray) -> dict[str, float]:
        """Per constraint, its violation at one point (not counted): ``g1..gk`` and ``h1..hl``; empty if none."""
        if self.n_constraints == 0:
            return {}
        _, G, H = self._functions(self._check(np.asarray(x, dtype=float)[None]))
        return violations_by_name(G[0], H[0])

    def smooth_constraints(self, x: np.ndarray, jac: bool = True) -> SmoothConstraints:
        """Cost, constraints and (if ``jac``) their Jacobians at ``x``; see :class:`SmoothConstraints`.

        The base class differentiates by forward differences, one batch of
        ``d + 1`` points (steps into the box), which :meth:`smooth_charge`
        counts; a subclass with exact derivatives overrides both.
        """
        x = np.asarray(x, dtype=float)
        d = x.size
        if jac:
            h = np.sqrt(np.finfo(float).eps) * np.maximum(1.0, np.abs(x))
            h = np.where(x + h <= self.upper, h, -h)  # forward steps that stay in the box
            X = np.vstack([x, x + np.diag(h)])
        else:
            X = x[None]
        F, G, H = self._functions(X)
        ev = self.evaluation(F, G, H)
        empty = np.zeros((0, d if jac else 0))
        if jac:
            grad = (F[1:] - F[0]) / h
            G_jac = ((G[1:] - G[0]) / h[:, None]).T if self.n_ieq else empty
            H_jac = ((H[1:] - H[0]) / h[:, None]).T if self.n_eq else empty
        else:
            grad, G_jac, H_jac = np.zeros(0), np.zeros((self.n_ieq, 0)), np.zeros((self.n_eq, 0))
        return SmoothConstraints(
            float(F[0]), float(ev.violation[0]), bool(ev.feasible[0]), grad, G[0], G_jac, H[0], H_jac
        )

    def smooth_values(self, X: np.ndarray) -> list[SmoothConstraints]:
        """:meth:`smooth_constraints` without Jacobians at every row of ``X`` (N, d), from one batch (not counted).

        The forward differences of the gradient methods ask for many points
        at once; each row's values are those of ``smooth_constraints(x,
        jac=False)`` (for functions whose rows do not depend on their batch).
        A subclass that overrides :meth:`smooth_constraints` overrides this too.
        """
        return self._smooth_batch(X)[0]

    def _smooth_batch(self, X: np.ndarray) -> tuple[list[SmoothConstraints], np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`smooth_values` and, from the same pass, the rows' cost, violation and strict feasibility (N,)."""
        if type(self).smooth_values is not BatchProblem.smooth_values:  # a subclass's own values come first
            values = self.smooth_values(X)
            cost, violation = (np.array([getattr(v, f) for v in values], dtype=float) for f in ("cost", "violation"))
            return values, cost, violation, np.array([v.feasible for v in values], dtype=bool)
        X = self._check(X)
        F, G, H = self._functions(X)
        ev = self.evaluation(F, G, H)
        if not X.shape[1]:
            return [], F[:0], ev.violation[:0], ev.feasible[:0]
        # values_rows's G is -(-G): negation is exact, so each row's G is G's row to the bit
        return SmoothConstraints.values_rows(F, ev.violation, ev.feasible, -G, H), F, ev.violation, ev.feasible

    def smooth_charge(self, jac: bool) -> int:
        """Evaluations one :meth:`smooth_constraints` call costs: ``d + 1`` with forward-difference Jacobians."""
        return self.n_var + 1 if jac else 1

    # ------------------------------------------------------------------ internals
    def evaluation(self, F: np.ndarray, G: np.ndarray, H: np.ndarray) -> BatchEvaluation:
        """The :class:`BatchEvaluation` of checked functions ``F`` (N,), ``G`` (N, k), ``H`` (N, l)."""
        if G.shape[1] == 0 and H.shape[1] == 0:  # unconstrained: the same values, without a dozen empty-array ops
            return _unconstrained(F)
        cost = np.fmin(F, math.inf)  # NaN -> inf, in a copy (fmin returns the argument that is not NaN)
        G = np.fmin(G, math.inf)
        absH = np.fmin(np.abs(H), math.inf)
        violation = np.maximum(G, 0.0).sum(axis=1) + absH.sum(axis=1)
        excess = np.concatenate([G - self.ineq_tol, absH - self.eq_tol], axis=1)
        return BatchEvaluation(self.penalised_value(cost, violation), violation, cost, excess)

    def _functions(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`functions` of ``X`` (N, d), checked: ``F`` (N,), ``G`` (N, n_ieq), ``H`` (N, n_eq), floats."""
        if self.integers:  # every path (batches, differences, reports) evaluates at whole values
            X = round_integers(X, self)
        out = self.functions(X)
        N = X.shape[0]
        if type(out) is tuple and len(out) == 3 and out[1] is None and out[2] is None and not self.n_constraints:
            # an unconstrained problem's (F, None, None): F checked alone, the rest empty
            return as_rows(out[0], (N,), "objective f(X)", self.name), np.zeros((N, 0)), np.zeros((N, 0))
        parts = list(out) if isinstance(out, tuple) else [out]
        if not 1 <= len(parts) <= 3:
            raise GlobalcoopError(f"{self.name}: functions(X) must return F, (F, G) or (F, G, H), got {len(parts)}")
        parts += [None] * (3 - len(parts))
        F = as_rows(parts[0], (N,), "objective f(X)", self.name)
        G = as_rows(parts[1], (N, self.n_ieq), "inequalities G(X) (ineq)", self.name)
        H = as_rows(parts[2], (N, self.n_eq), "equalities H(X) (eq)", self.name)
        return F, G, H

    def _check(self, X) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != self.n_var:
            raise GlobalcoopError(f"X: expected shape (N, {self.n_var}), got {X.shape}")
        return X


class FunctionProblem(BatchProblem):
    """Callables on a box, vectorised ``f(X (N, d)) -> (N,)`` or per point (``vectorized=False``), with constraints.

    Parameters
    ----------
    f : callable
        The objective, vectorised: ``f(X (N, d)) -> (N,)``; NaN counts as ``inf``.
    bounds : (lower, upper)
        Arrays of shape (d,) with ``lower < upper``, all finite.
    ineq : callable, optional
        ``ineq(X (N, d)) -> (N, k)``: inequalities, satisfied where ``<= 0``.
    eq : callable, optional
        ``eq(X (N, d)) -> (N, l)``: equalities, satisfied where ``= 0``.
    x0 : array_like of shape (d,), optional
        The problem's start point; without one a run starts at a uniformly
        random point of the box, drawn from its seed.
    name : str, optional
    ineq_tol, eq_tol, penalty_weight : float, optional
        As :class:`BatchProblem`: the generic rule (``G <= 0``, ``|H| <= 1e-8``) and 100.
    integers : sequence of int, optional
        Indices of the coordinates that take whole values: every evaluation
        is at ``x`` with those coordinates rounded into the bounds, so a
        run's ``x`` is integral there and its ``fun`` is ``f(x)``.
    vectorized : bool
        True (the default): ``f``, ``ineq`` and ``eq`` take a batch ``X (N, d)``.
        False (scipy's word): they take one point ``x (d,)`` and return a
        number (``f``) or ``k`` numbers; each row of a batch is evaluated
        in turn, on a copy of it, and ``n_jobs`` workers share a batch's rows.

    Notes
    -----
    ``k`` and ``l`` are read off one call of ``ineq`` and ``eq`` at the centre
    of the box when the problem is made (not counted as an evaluation).

    Examples
    --------
    >>> import numpy as np
    >>> import globalcoop as gc
    >>> prob = gc.FunctionProblem(lambda X: ((X - 1) ** 2).sum(axis=1), ([-2.0] * 3, [2.0] * 3),
    ...                           ineq=lambda X: X.sum(axis=1, keepdims=True) - 1)
    >>> r = gc.minimize(prob, "de", budget=4000, seed=0)
    >>> r.feasible, bool(r.x.sum() <= 1 + 1e-8), round(r.fun, 3)
    (True, True, 1.333)
    """

    def __init__(
        self,
        f: Callable[[np.ndarray], np.ndarray],
        bounds,
        *,
        ineq: Callable[[np.ndarray], np.ndarray] | None = None,
        eq: Callable[[np.ndarray], np.ndarray] | None = None,
        x0=None,
        name: str | None = None,
        ineq_tol: float | None = None,
        eq_tol: float | None = None,
        penalty_weight: float | None = None,
        vectorized: bool = True,
        integers=None,
    ) -> None:
        super().__init__()
        self.vectorized = boolean(vectorized, "vectorized")
        if not callable(f):
            raise GlobalcoopError(f"problem: expected a callable f(X) -> (N,), got {type(f).__name__}")
        lower, upper = as_bounds(bounds)
        self.f = f
        self.lower, self.upper = lower, upper
        self.name = check_name(name, "name") if name is not None else _name_of(f)
        for what, g in (("ineq", ineq), ("eq", eq)):
            if g is not None and not callable(g):
                raise GlobalcoopError(f"{what}: expected a vectorised callable {what}(X) -> (N, k), got {g!r}")
        self.ineq, self.eq = ineq, eq
        # the batch form of each function, made once: itself, or row by row for a function of one point
        self._batch = tuple(g if g is None or self.vectorized else _per_row(g) for g in (f, ineq, eq))
        centre = 0.5 * (lower + upper)[None]
        self.n_ieq = _width(self._batch[1], centre, "ineq") if ineq is not None else 0
        self.n_eq = _width(self._batch[2], centre, "eq") if eq is not None else 0
        for attr, v, low in (
            ("ineq_tol", ineq_tol, 0.0),
            ("eq_tol", eq_tol, 0.0),
            ("penalty_weight", penalty_weight, 0.0),
        ):
            if v is not None:
                setattr(self, attr, number(v, attr, low, above=attr == "penalty_weight"))
        if x0 is not None:
            try:
                x0 = np.asarray(x0, dtype=float)
            except (TypeError, ValueError):
                raise GlobalcoopError(f"x0: expected {lower.size} numbers") from None
            if x0.shape != lower.shape or not np.all(np.isfinite(x0)):
                raise GlobalcoopError(f"x0: expected {lower.size} finite numbers, got shape {x0.shape}")
            self.x0 = np.clip(x0, lower, upper)
        if integers is not None:
            self.integers = integer_indices(integers, self)

    def functions(self, X: np.ndarray):
        if not self.vectorized:
            return tuple(None if g is None else g(X) for g in self._batch)
        X = X.view()
        X.flags.writeable = False  # a function that writes into its batch would change what the method holds
        F = self.f(X)
        G = self.ineq(X) if self.ineq is not None else None
        H = self.eq(X) if self.eq is not None else None
        return F, G, H


def _unconstrained(F: np.ndarray) -> BatchEvaluation:
    """The :class:`BatchEvaluation` of checked objective values ``F`` (N,) of a problem without constraints."""
    cost = np.fmin(F, math.inf)  # NaN -> inf, in a copy (fmin returns the argument that is not NaN)
    n = len(cost)
    return BatchEvaluation._of(cost, np.zeros(n), cost, np.zeros((n, 0)), np.isfinite(cost))


def _short(v: float) -> str:
    """A tolerance as one writes it: ``0``, ``1e-8``, ``2.5e-7``, ``0.5``."""
    if v == 0 or 1e-3 <= abs(v) < 1e4:
        return f"{v:g}"
    mantissa, exponent = f"{v:.6e}".split("e")
    return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"


def _name_of(f: Callable) -> str:
    """A function's own name, as a problem made of it is called by default."""
    return getattr(f, "__name__", "function")


def _per_row(g: Callable) -> Callable:
    """A function of one point as a batch function: called on each row (a copy), its results stacked."""

    def rows(X: np.ndarray) -> np.ndarray:
        out = [g(x.copy()) for x in X]
        try:
            return np.array(out, dtype=float)
        except (TypeError, ValueError):  # ragged or not numbers: the shape check names the function
            return np.array(out, dtype=object)

    return rows


def _width(g: Callable, X: np.ndarray, what: str) -> int:
    """The number of constraints ``g`` returns for a batch ``X`` of one row."""
    try:
        out = np.asarray(g(X), dtype=float)
    except (TypeError, ValueError) as exc:
        raise GlobalcoopError(f"{what}: {what}(X) must return numbers, shape (N, k): {exc}") from None
    if out.ndim == 1 and out.shape == (1,):
        return 1
    if out.ndim != 2 or out.shape[0] != 1:
        raise GlobalcoopError(f"{what}: {what}(X) returned shape {out.shape} for a batch of 1, expected (1, k)")
    return out.shape[1]


@functools.singledispatch
def as_problem(problem, constraints=None, *, bounds=None, ineq=None, eq=None, **options) -> BatchProblem:
    """The :class:`BatchProblem` that ``problem`` stands for.

    Parameters
    ----------
    problem : BatchProblem, problem description or callable
        A problem is returned as it is; a description registered with
        ``as_problem.register(type)`` (a :class:`~globalcoop.Scenario`), or any
        object with an ``as_problem(constraints, **options)`` method,
        builds its problem; a vectorised ``f(X (N, d)) -> (N,)`` becomes a
        :class:`FunctionProblem` on ``bounds``.
    constraints : optional
        For a description: its constraint mode (a scenario's ``"repair"`` or
        ``"penalty"``). For a callable: scipy's constraint forms
        (:mod:`globalcoop.optimize.constraints`); a mode string is refused.
    bounds : (lower, upper), optional
        For a callable.
    ineq, eq : callable, optional
        For a callable: vectorised ``ineq(X) -> (N, k)`` (``<= 0``) and ``eq(X) -> (N, l)`` (``= 0``).
    **options
        For a description: its keywords (``ineq_tol``, ``eq_tol``); for a
        callable: :class:`FunctionProblem`'s (``x0``, ``name``, ``ineq_tol``, ``eq_tol``, ``penalty_weight``).

    Raises
    ------
    GlobalcoopError
        For anything else, naming the argument.
    """
    if hasattr(problem, "as_problem"):  # a problem description that builds its problem
        return problem.as_problem(constraints, **options)
    if isinstance(problem, BatchProblem):
        given = [
            k
            for k, v in (("constraints", constraints), ("bounds", bounds), ("ineq", ineq), ("eq", eq))
            if v is not None
        ]
        if options or given:
            names = ", ".join([*given, *options])
            raise GlobalcoopError(
                f"{names}: set these on the problem object, not in minimize, for a {type(problem).__name__}"
            )
        return problem
    if callable(problem):
        if bounds is None:
            raise GlobalcoopError("bounds: a plain callable needs bounds=(lower, upper)")
        if isinstance(constraints, str):
            raise GlobalcoopError(
                f"constraints: {constraints!r} is a scenario's constraint mode; a function's constraints are "
                "ineq=, eq= (vectorised, <= 0 and = 0) or scipy's forms (dicts, NonlinearConstraint, LinearConstraint)"
            )
        if constraints is not None:
            if ineq is not None or eq is not None:
                raise GlobalcoopError("constraints: give either scipy's constraints= or ineq=/eq=, not both")
            ineq, eq = from_scipy(constraints)  # batch functions already
            if options.get("vectorized", True) is False:  # so only a per-point objective needs its batch form
                options = {**options, "vectorized": True, "name": options.get("name") or _name_of(problem)}
                problem = _per_row(problem)
        return FunctionProblem(problem, bounds, ineq=ineq, eq=eq, **options)
    raise GlobalcoopError(
        f"problem: expected a BatchProblem, a problem description such as a Scenario, or a vectorised "
        f"callable, got {type(problem).__name__}"
    )
