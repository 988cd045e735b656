"""Problems an optimiser can take: dimension, bounds and one batch evaluation.

The contract, as in pymoo: ``evaluate_batch(X (N, d)) -> (objective (N,),
violation (N,))``, every row counted in ``nfev``. A violation ``<=
feasibility_tol`` is feasible.

- :class:`FunctionProblem` wraps any vectorised callable with bounds;
- :class:`TrajectoryProblem` is the robots' problem, with the constraints
  handled by ``"penalty"`` (objective = cost + weight x violation) or by
  ``"repair"`` (the last segment solved in closed form so every robot lands
  on its goal; what the repaired segment still violates is penalised).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .evaluator import CostEvaluator
from .model import arc_inputs, complex_step_rows, complex_step_split, heading_sums, segment_headings
from .scenario import Scenario

__all__ = ["BatchEvaluation", "BatchProblem", "FunctionProblem", "SmoothConstraints", "TrajectoryProblem"]

CONSTRAINT_MODES = ("repair", "penalty")


@dataclass(frozen=True)
class BatchEvaluation:
    """Everything one batch evaluation returns.

    Attributes
    ----------
    objective : ndarray, shape (N,)
        What the optimiser minimises (penalised for trajectory problems).
    violation : ndarray, shape (N,)
        Total constraint violation, ``>= 0``.
    cost : ndarray, shape (N,)
        The true objective without penalty (``C(U)`` for trajectories).
    """

    objective: np.ndarray
    violation: np.ndarray
    cost: np.ndarray


class BatchProblem:
    """Base class: a bounded problem evaluated in batches, with exact evaluation counting.

    Subclasses set ``lower``, ``upper`` (shape (d,)) and implement :meth:`_evaluate`.
    """

    lower: np.ndarray
    upper: np.ndarray
    feasibility_tol: float = 0.0
    name: str = "problem"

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
        """Like :meth:`evaluate_batch`, also returning the unpenalised cost."""
        X = self._check(X)
        ev = self._evaluate(X)
        self.nfev += X.shape[0]
        return ev

    def to_full(self, X: np.ndarray) -> np.ndarray:
        """The full decision vectors that ``X`` stands for (identity unless repaired)."""
        return np.asarray(X)

    def _check(self, X) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != self.n_var:
            raise ValueError(f"X: expected shape (N, {self.n_var}), got {X.shape}")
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
            raise ValueError(f"problem: expected a callable f(X) -> (N,), got {type(f).__name__}")
        try:
            lower, upper = (np.atleast_1d(np.asarray(b, dtype=float)) for b in bounds)
        except (TypeError, ValueError):
            raise ValueError("bounds: expected (lower, upper) arrays of numbers") from None
        if lower.shape != upper.shape or lower.ndim != 1 or lower.size == 0:
            raise ValueError(f"bounds: lower {lower.shape} and upper {upper.shape} must be equal 1-D shapes")
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper)) and np.all(lower < upper)):
            raise ValueError("bounds: need finite lower < upper in every coordinate")
        self.f = f
        self.lower, self.upper = lower, upper
        self.name = name or getattr(f, "__name__", "function")

    def _evaluate(self, X: np.ndarray) -> BatchEvaluation:
        y = np.asarray(self.f(X), dtype=float).reshape(-1)
        if y.shape != (X.shape[0],):
            raise ValueError(f"objective returned shape {y.shape} for a batch of {X.shape[0]}")
        y = np.where(np.isnan(y), np.inf, y)
        return BatchEvaluation(y, np.zeros_like(y), y)


@dataclass(frozen=True)
class SmoothConstraints:
    """Values and Jacobians of the smooth constraints at one point, for gradient methods.

    ``ineq >= 0`` and ``eq == 0``; ``*_jac`` have shape (k, d). ``violation``
    is the total violation of :meth:`CostEvaluator.violations_batch`, from the same pass.
    """

    cost: float
    violation: float
    grad: np.ndarray
    ineq: np.ndarray
    ineq_jac: np.ndarray
    eq: np.ndarray
    eq_jac: np.ndarray


class TrajectoryProblem(BatchProblem):
    """The cooperative-localisation problem of a scenario, with a constraint mode.

    Parameters
    ----------
    scenario : Scenario
    constraints : {"repair", "penalty"}
        ``penalty``: decision vector = all ``m`` segments (length ``2nm``),
        objective = ``C(U) + penalty_weight * violation``. ``repair``:
        decision vector = segments ``1..m-1`` (length ``2n(m-1)``); segment
        ``m`` is solved in closed form (MODEL.md) so the goal holds exactly;
        speed, turning and separation violations are penalised.
    penalty_weight : float
        Weight of the total violation (metres and m/s alike). An exact
        (non-squared) penalty: above the constraints' Lagrange multipliers,
        its minimisers are feasible.
    feasibility_tol : float
        A candidate whose total violation is at most this is feasible.

    Notes
    -----
    Bounds are ``|V| <= v_max`` and ``|w| <= v_max / r_min`` (turning faster
    is never feasible). The violation is the row sum of
    :meth:`CostEvaluator.violations_batch` on the full decision vector.
    """

    def __init__(
        self,
        scenario: Scenario,
        constraints: str = "repair",
        *,
        penalty_weight: float = 100.0,
        feasibility_tol: float = 1e-3,
    ) -> None:
        super().__init__()
        if constraints not in CONSTRAINT_MODES:
            raise ValueError(f"constraints: unknown mode {constraints!r}; choose one of {', '.join(CONSTRAINT_MODES)}")
        if constraints == "repair":
            if scenario.n_segments < 2:
                raise ValueError(f"constraints='repair' needs at least 2 segments, scenario '{scenario.name}' has 1")
            if scenario.steps[-1] < 2:
                raise ValueError("constraints='repair' needs at least 2 steps in the last segment")
        if not (np.isfinite(penalty_weight) and penalty_weight > 0):
            raise ValueError(f"penalty_weight: must be positive, got {penalty_weight!r}")
        if not (np.isfinite(feasibility_tol) and feasibility_tol >= 0):
            raise ValueError(f"feasibility_tol: must be >= 0, got {feasibility_tol!r}")
        self.scenario = scenario
        self.constraints = constraints
        self.penalty_weight = float(penalty_weight)
        self.feasibility_tol = float(feasibility_tol)
        self.evaluator = CostEvaluator(scenario)
        self.name = scenario.name
        sc = scenario
        free = sc.n_segments - (1 if constraints == "repair" else 0)
        one = np.tile([sc.speed_bound, sc.turn_bound], sc.n_robots * free)
        self.upper = one
        self.lower = -one
        self.upper.setflags(write=False)
        self.lower.setflags(write=False)
        self._free = free  # segments the decision vector holds

    # --------------------------------------------------------------- decode
    def to_full(self, X: np.ndarray) -> np.ndarray:
        """Full decision vectors, shape (N, 2nm): for repair, with the solved last segment.

        Accepts complex input (complex-step derivatives pass through).
        """
        X = np.asarray(X)
        if self.constraints == "penalty":
            return X
        sc = self.scenario
        n = sc.n_robots
        Vf, wf = (a.reshape((*X.shape[:-1], self._free, n)) for a in (X[..., 0::2], X[..., 1::2]))
        theta = sc.dt * wf
        c, s = heading_sums(theta, np.array(sc.steps[:-1], dtype=float)[:, None])
        # heading at each free segment's start, and where the last segment starts
        heads, phi_last = segment_headings(np.asarray(sc.starts[:, 2]), theta, sc.steps[:-1])
        ch, sh = np.cos(heads), np.sin(heads)
        # displacement of a segment = dt V sum_k (cos, sin)(phi0_j + k theta)
        dx = sc.dt * Vf * (ch * c - sh * s)
        dy = sc.dt * Vf * (sh * c + ch * s)
        pose = np.stack([sc.starts[:, 0] + dx.sum(axis=-2), sc.starts[:, 1] + dy.sum(axis=-2), phi_last], axis=-1)
        V, w = arc_inputs(pose, np.asarray(sc.goals), sc.steps[-1], sc.dt)
        last = np.stack([V, w], axis=-1).reshape((*X.shape[:-1], 2 * n))
        return np.concatenate([X, last], axis=-1)

    def from_full(self, U: np.ndarray) -> np.ndarray:
        """The decision vector for a full ``U``: drop the solved segment under repair."""
        U = np.asarray(U, dtype=float)
        return U[..., : 2 * self.scenario.n_robots * self._free]

    def initial_guess(self, name: str = "straight") -> np.ndarray:
        """A scenario guess (see :meth:`Scenario.initial_guess`) as a decision vector of this problem."""
        return self.from_full(self.scenario.initial_guess(name))

    # ------------------------------------------------------------ evaluate
    def _evaluate(self, X: np.ndarray) -> BatchEvaluation:
        U = self.to_full(X)
        cost, viol = self.evaluator.evaluate(U)
        return self.penalised(cost, viol.sum(axis=1))

    def penalised(self, cost: np.ndarray, violation: np.ndarray) -> BatchEvaluation:
        """The evaluation the optimiser sees: objective ``cost + penalty_weight * violation``, NaN as inf."""
        violation = np.where(np.isnan(violation), np.inf, violation)
        with np.errstate(invalid="ignore"):
            objective = cost + self.penalty_weight * violation
        return BatchEvaluation(np.where(np.isnan(objective), np.inf, objective), violation, cost)

    def violations(self, X: np.ndarray) -> np.ndarray:
        """Per-kind violations (N, 4) of the full vectors ``X`` stands for (not counted)."""
        return self.evaluator.violations_batch(self.to_full(self._check(X)))

    # -------------------------------------------------- for gradient methods
    def smooth_constraints(self, x: np.ndarray, jac: bool = True) -> SmoothConstraints:
        """Cost, constraints and their exact Jacobians at ``x`` in one complex-step batch.

        Inequalities (``>= 0``), each smooth in ``U``: ``v_max^2 - V^2`` and
        ``V^2 - r_min^2 w^2`` per robot and segment, ``rho_rs^2 - rho_min^2``
        per unordered pair and ranging. Equalities: the final position minus
        the goal, per robot and coordinate (``penalty`` mode only; ``repair``
        meets them by construction). Without ``jac`` the Jacobians are empty
        and only one real row is evaluated.
        """
        x = np.asarray(x, dtype=float)
        Z = complex_step_rows(x) if jac else x[None]
        U = self.to_full(Z)
        ev = self.evaluator
        cost, pos, _ = ev._forward(U)
        sc = self.scenario
        V, w = sc.inputs(U)
        r, s = np.triu_indices(sc.n_robots, k=1)
        sep = (pos[:, :, r] - pos[:, :, s]) ** 2
        rows = len(Z)
        ineq = np.concatenate(
            [
                (sc.v_max**2 - V**2).reshape(rows, -1),
                (V**2 - (sc.r_min * w) ** 2).reshape(rows, -1),
                (sep.sum(axis=-1) - sc.rho_min**2).reshape(rows, -1),
            ],
            axis=1,
        )
        eq = (pos[:, -1] - sc.goals).reshape(rows, -1) if self.constraints == "penalty" else np.zeros((rows, 0))
        violation = float(ev._violations(np.real(U[-1:]), np.real(pos[-1:])).sum())
        if not jac:  # values only: empty Jacobians
            g, h = ineq[0], eq[0]
            none = np.zeros(0)
            return SmoothConstraints(
                float(cost[0]), violation, none, g, none.reshape(g.size, 0), h, none.reshape(h.size, 0)
            )
        (c0, grad), (g, g_jac), (h, h_jac) = (complex_step_split(v) for v in (cost, ineq, eq))
        return SmoothConstraints(float(c0), violation, grad, g, g_jac, h, h_jac)
