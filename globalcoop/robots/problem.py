"""The robots' problem: a scenario's trajectories as a :class:`~globalcoop.optimize.BatchProblem`.

:class:`TrajectoryProblem` handles the constraints by ``"penalty"``
(objective = cost + weight x violation) or by ``"repair"`` (the last segment
solved in closed form so every robot lands on its goal; what the repaired
segment still violates is penalised). It registers itself with
:func:`~globalcoop.optimize.as_problem`, so a :class:`~globalcoop.Scenario`
handed to :func:`~globalcoop.minimize` becomes one.

Feasibility is strict and per constraint kind (docs/model.md, "Feasible,
strictly"): every inequality violated by at most ``ineq_tol`` (1e-8, rounding)
in its own unit, every goal missed by at most ``eq_tol`` (1e-4 m, the CEC
2006/2017 equality tolerance). It is never a sum across units.

The generic classes (``BatchProblem``, ``BatchEvaluation``,
``SmoothConstraints``, ``FunctionProblem``) live in
:mod:`globalcoop.optimize.problem`.
"""

from __future__ import annotations

import math

import numpy as np

from .._checks import instance, number
from ..errors import GlobalcoopError
from ..optimize.base import GRADIENT_COST
from ..optimize.problem import (
    EQ_TOL,
    INEQ_TOL,
    BatchEvaluation,
    BatchProblem,
    SmoothConstraints,
    as_problem,
)
from .evaluator import VIOLATION_COLUMNS, CostEvaluator
from .montecarlo import MonteCarloObjective
from .perturbed import PerturbedObjective
from .scenario import Scenario

__all__ = ["CONSTRAINT_MODES", "OBJECTIVES", "TrajectoryProblem"]

CONSTRAINT_MODES = ("repair", "penalty")


#: What a trajectory problem minimises: the planned ``ln det P_m``, its Monte-Carlo (filter-run) estimate, or
#: the planned cost averaged over the inputs' noise, to second order or over unscented sigma points
#: (:mod:`globalcoop.robots.perturbed`).
OBJECTIVES = ("planned", "monte-carlo", "perturbed", "unscented")


class TrajectoryProblem(BatchProblem):
    """The cooperative-localisation problem of a scenario, with a constraint mode.

    Parameters
    ----------
    scenario : Scenario
    constraints : {"repair", "penalty"}
        ``penalty``: decision vector = all ``m`` segments (length ``2nm``),
        objective = ``C(U) + penalty_weight * violation``. ``repair``:
        decision vector = segments ``1..m-1`` (length ``2n(m-1)``); segment
        ``m`` is solved in closed form (docs/model.md) so the goal holds
        exactly; speed, turning and separation violations are penalised.
    penalty_weight : float
        Weight of the total violation (metres and m/s alike). An exact
        (non-squared) penalty: above the constraints' Lagrange multipliers,
        its minimisers are feasible.
    ineq_tol : float
        Strict feasibility: the largest violation any single speed, turning
        or separation constraint may have, in its own unit (m/s or m).
    eq_tol : float
        Strict feasibility: the largest goal miss any robot may have [m].
    backend : {"auto", "numba", "numpy"}
        The evaluator's (:class:`CostEvaluator`); the values agree to rounding.
    objective : {"planned", "monte-carlo", "perturbed", "unscented"}
        ``"planned"``: the cost is ``C(U) = ln det P_m`` of the noise-free
        EKF. ``"perturbed"``: ``C`` averaged over the inputs' per-segment
        noise to second order (:class:`~globalcoop.robots.perturbed.PerturbedObjective`,
        ``4nm + 1`` evaluator rows an evaluation, deterministic; no exact
        gradients); ``"unscented"``: the same average as the mean over the
        unscented transform's sigma points (positive weights; docs/model.md).
        ``"monte-carlo"``: the cost is the empirical ``ln det`` of the final
        errors of ``trials`` simulated runs of ``filter`` on ``U``
        (:class:`~globalcoop.robots.montecarlo.MonteCarloObjective`, what
        :func:`~globalcoop.validate` measures), on draws fixed by ``seed``
        (common random numbers: deterministic, and every candidate sees the
        same luck). One evaluation runs ``trials`` simulations
        (:attr:`simulations` counts them). Constraints are handled as for
        ``"planned"``; there are no exact gradients (gradient methods fall
        back to finite differences of the penalised objective, and the
        shared feasibility restoration does not run), so use ``"repair"``.
    trials : int, optional
        Monte-Carlo only: runs per evaluation, at least ``3n + 1``; default
        ``max(64, 2 (3n + 1))``.
    filter : {"ekf", "iekf", "ukf"}, optional
        Monte-Carlo only: the filter simulated; default ``"ekf"``.
    tracking : bool, optional
        Monte-Carlo only: simulate tracking of the planned path; default False (open-loop).
    seed : int, optional
        Monte-Carlo only: seed of the common draws; default 0.

    Notes
    -----
    Bounds are ``|V| <= v_max`` and ``|w| <= v_max / r_min`` (turning faster
    is never feasible). The violation is the row sum of
    :meth:`CostEvaluator.violations_batch` on the full decision vector; the
    feasibility test (:meth:`feasible_mask`) uses
    :meth:`CostEvaluator.worst_violations_batch` instead.
    """

    has_smooth_constraints = True
    #: the excess columns are per kind: speed, turning and separation (inequalities), the goal (equality)
    n_ieq = len(VIOLATION_COLUMNS) - 1
    n_eq = 1
    ineq_tol = INEQ_TOL
    eq_tol = EQ_TOL
    tolerance_source = "the trajectory model's rule: own units, goals in m"

    def __init__(
        self,
        scenario: Scenario,
        constraints: str = "repair",
        *,
        penalty_weight: float = 100.0,
        ineq_tol: float = INEQ_TOL,
        eq_tol: float = EQ_TOL,
        backend: str = "auto",
        objective: str = "planned",
        trials: int | None = None,
        filter: str | None = None,
        tracking: bool | None = None,
        seed: int | None = None,
    ) -> None:
        super().__init__()
        instance(scenario, "scenario", Scenario, "a Scenario")
        if objective not in OBJECTIVES:
            raise GlobalcoopError(f"objective: unknown {objective!r}; choose one of {', '.join(OBJECTIVES)}")
        mc = {"trials": trials, "filter": filter, "tracking": tracking, "seed": seed}
        self.perturbed: PerturbedObjective | None = None
        if objective != "monte-carlo":
            given = [k for k, v in mc.items() if v is not None]
            if given:
                raise GlobalcoopError(f"{given[0]}: only for objective='monte-carlo', not {objective!r}")
            self.monte_carlo = None
            if objective in ("perturbed", "unscented"):
                self.has_smooth_constraints = False  # exact gradients are the planned cost's, not this one's
        else:
            self.monte_carlo = MonteCarloObjective(scenario, trials, filter, tracking, seed)
            self.has_smooth_constraints = False  # exact gradients are the planned cost's, not this one's
        self.objective = objective
        #: Simulated filter runs spent (``trials`` per evaluation; 0 for the planned objective).
        self.simulations = 0
        if constraints not in CONSTRAINT_MODES:
            raise GlobalcoopError(
                f"constraints: unknown mode {constraints!r}; choose one of {', '.join(CONSTRAINT_MODES)}"
            )
        if constraints == "repair":
            if scenario.n_segments < 2:
                raise GlobalcoopError(
                    f"constraints='repair' needs at least 2 segments, scenario '{scenario.name}' has 1"
                )
            if scenario.steps[-1] < 2:
                raise GlobalcoopError("constraints='repair' needs at least 2 steps in the last segment")
        penalty_weight = number(penalty_weight, "penalty_weight", 0.0, above=True)
        ineq_tol = number(ineq_tol, "ineq_tol", 0.0)
        eq_tol = number(eq_tol, "eq_tol", 0.0)
        self.scenario = scenario
        self.constraints = constraints
        self.penalty_mode = constraints == "penalty"
        self.penalty_weight = penalty_weight
        self.ineq_tol = ineq_tol
        self.eq_tol = eq_tol
        self.evaluator = CostEvaluator(scenario, backend)
        if objective in ("perturbed", "unscented"):  # on this problem's evaluator, so that its backend is used
            self.perturbed = PerturbedObjective(scenario, self.evaluator, unscented=objective == "unscented")
        self.name = scenario.name
        sc = scenario
        free = self.dimension(sc, constraints) // (2 * sc.n_robots)
        one = np.tile([sc.speed_bound, sc.turn_bound], sc.n_robots * free)
        self.upper = one
        self.lower = -one
        self.upper.setflags(write=False)
        self.lower.setflags(write=False)
        self._free = free  # segments the decision vector holds
        #: per-kind tolerances in :data:`VIOLATION_COLUMNS` order
        self.tolerances = np.array([self.ineq_tol] * (len(VIOLATION_COLUMNS) - 1) + [self.eq_tol])

    @staticmethod
    def dimension(scenario: Scenario, constraints: str = "repair") -> int:
        """The number of variables of ``scenario``'s problem in mode ``constraints``, without building it.

        Two inputs ``(V, w)`` per robot and segment; under ``repair`` the last
        segment is solved, not searched.
        """
        return 2 * scenario.n_robots * (scenario.n_segments - (constraints == "repair"))

    # --------------------------------------------------------------- decode
    def to_full(self, X: np.ndarray) -> np.ndarray:
        """Full decision vectors, shape (N, 2nm): for repair, with the solved last segment.

        Accepts complex input (complex-step derivatives pass through).
        """
        X = np.asarray(X)
        return X if self.constraints == "penalty" else self.evaluator.repair(X)

    def from_full(self, U: np.ndarray) -> np.ndarray:
        """The decision vector for a full ``U``: drop the solved segment under repair."""
        U = np.asarray(U, dtype=float)
        return U[..., : 2 * self.scenario.n_robots * self._free]

    def initial_guess(self, name: str = "straight") -> np.ndarray:
        """A scenario guess (see :meth:`Scenario.initial_guess`) as a decision vector of this problem."""
        return self.from_full(self.scenario.initial_guess(name))

    def start(self, rng: np.random.Generator) -> np.ndarray:
        """A run's start given no ``x0``: the scenario's ``straight`` guess (``rng`` is not used)."""
        return self.initial_guess()

    def smooth_charge(self, jac: bool) -> int:
        """An exact gradient with every Jacobian counts :data:`~globalcoop.optimize.GRADIENT_COST` evaluations."""
        return GRADIENT_COST if jac else 1

    def random_starts(self, rng: np.random.Generator, k: int) -> np.ndarray:
        """``k`` random start points, feasible in speed and turning by construction where the model allows.

        Speeds uniform in ``[0, v_max]``, turn rates within half the turning
        limit of that speed; with at least two segments the last one is
        solved onto the goals (repair), then the points are expressed in this
        problem's own decision space.
        """
        sc = self.scenario
        rep = self if self.constraints == "repair" or sc.n_segments < 2 else TrajectoryProblem(sc, "repair")
        free = rep.n_var // 2
        V = rng.uniform(0.0, sc.v_max, (k, free))
        w = rng.uniform(-1.0, 1.0, (k, free)) * V / sc.r_min * 0.5
        Z = np.stack([V, w], axis=-1).reshape(k, -1)
        return self.from_full(rep.to_full(Z)) if rep is not self else Z

    # ------------------------------------------------------------ evaluate
    def feasible_mask(self, worst: np.ndarray) -> np.ndarray:
        """Strict feasibility (N,) bool of per-kind worst violations ``worst`` (N, 4)."""
        return np.all(worst <= self.tolerances, axis=-1)

    def judge(self, X: np.ndarray) -> BatchEvaluation:
        """The batch judged per kind of constraint (:data:`VIOLATION_COLUMNS`), in one pass; see the base class."""
        f = self.evaluator.forward(X, repair=self.constraints == "repair")
        if self.monte_carlo is not None:
            cost = self.monte_carlo(np.where(np.isfinite(f.cost)[:, None], f.inputs, np.nan))
        elif self.perturbed is not None:
            cost = self.perturbed(np.where(np.isfinite(f.cost)[:, None], f.inputs, 0.0), f.cost)
        else:
            cost = f.cost
        judged = self.evaluator.judge(cost, f.violations, f.worst, self.tolerances, self.penalty_weight)
        if judged is not None:
            objective, violation, excess, feasible = judged
            return BatchEvaluation(objective, violation, cost, excess, feasible)
        return self.penalised(cost, f.violations.sum(axis=1), f.worst)

    def charge(self, n: int) -> None:
        super().charge(n)
        if self.monte_carlo is not None:
            self.simulations += int(n) * self.monte_carlo.trials

    def penalised(self, cost: np.ndarray, violation: np.ndarray, worst: np.ndarray) -> BatchEvaluation:
        """The evaluation the optimiser sees: objective ``cost + penalty_weight * violation``, NaN as inf.

        ``worst`` (N, 4) are the per-kind largest violations; the excess is
        ``worst - tolerances``.
        """
        violation = np.where(np.isnan(violation), np.inf, violation)
        with np.errstate(invalid="ignore"):
            excess = np.where(np.isnan(worst), np.inf, worst) - self.tolerances
        return BatchEvaluation(self.penalised_value(cost, violation), violation, cost, excess)

    def violation_report(self, x: np.ndarray) -> dict[str, float]:
        """Per constraint kind (:data:`VIOLATION_COLUMNS`), the largest violation of the full vector ``x``.

        A non-finite ``x`` gets ``inf`` in every kind (as the evaluator gives it).
        """
        worst = self.evaluator.worst_violations_batch(np.asarray(x, dtype=float)[None])[0]
        return dict(zip(VIOLATION_COLUMNS, map(float, worst), strict=True))

    def violations(self, X: np.ndarray) -> np.ndarray:
        """Per-kind total violations (N, 4) of the full vectors ``X`` stands for (not counted)."""
        return self.evaluator.forward(self._check(X), repair=self.constraints == "repair").violations

    def worst_violations(self, X: np.ndarray) -> np.ndarray:
        """Per-kind largest violations (N, 4) of the full vectors ``X`` stands for (not counted)."""
        return self.evaluator.forward(self._check(X), repair=self.constraints == "repair").worst

    # -------------------------------------------------- for gradient methods
    def _goal(self, pos: np.ndarray, dpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The goal equalities (2n,), final position minus goal, and their Jacobian (2n, d); none under repair."""
        d = dpos.shape[-1]
        if self.constraints == "repair":
            return _NONE, np.zeros((0, d))
        return (pos[-1] - self.scenario.goals).ravel(), dpos[-1].reshape(2 * self.scenario.n_robots, d)

    def smooth_constraints(self, x: np.ndarray, jac: bool = True) -> SmoothConstraints:
        """Cost, constraints and their exact Jacobians at ``x`` (:meth:`CostEvaluator.gradient`).

        Inequalities (``>= 0``), each smooth in ``U``: ``v_max^2 - V^2`` and
        ``V^2 - r_min^2 w^2`` per robot and segment, ``rho_rs^2 - rho_min^2``
        per unordered pair and ranging. Equalities: the final position minus
        the goal, per robot and coordinate (``penalty`` mode only; ``repair``
        meets them by construction). Without ``jac`` the Jacobians are empty
        (``(k, 0)``) and only the real pass is made.
        """
        return self._contract(self.evaluator.smooth_constraints(x, repair=self.constraints == "repair", jac=jac))

    def smooth_values(self, X: np.ndarray) -> list[SmoothConstraints]:
        """:meth:`smooth_constraints` without Jacobians at every row of ``X`` (N, d), from one batched pass."""
        return self._smooth_batch(X)[0]

    def _smooth_batch(self, X: np.ndarray) -> tuple[list[SmoothConstraints], np.ndarray, np.ndarray, np.ndarray]:
        cost, violation, worst, ineq, pos = self.evaluator._smooth_arrays(X, self.constraints == "repair")
        # _contract's tests and goal equalities on the whole batch: the same comparisons and subtractions
        feasible = self.feasible_mask(worst) & np.isfinite(cost)
        if self.constraints == "repair":
            H = np.zeros((len(cost), 0))
        else:
            H = (pos[:, -1] - self.scenario.goals).reshape(len(cost), -1)
        return SmoothConstraints.values_rows(cost, violation, feasible, ineq, H), cost, violation, feasible

    def _contract(self, sm) -> SmoothConstraints:
        # the strict test in Python floats (a NaN fails it, as in numpy): a tenth of numpy's time on 4 numbers
        feasible = math.isfinite(sm.cost) and all(map(float.__le__, sm.worst.tolist(), self.tolerances.tolist()))
        h, h_jac = self._goal(sm.positions, sm.positions_jac)
        # the evaluator's inequalities are in scipy's sign (>= 0); the contract's G is their negation (exact)
        return SmoothConstraints.from_scipy(sm.cost, sm.violation, feasible, sm.grad, sm.ineq, sm.ineq_jac, h, h_jac)


#: No goal equalities (repair meets them by construction); never written, it has no element.
_NONE = np.zeros(0)


@as_problem.register
def _scenario_problem(
    problem: Scenario, constraints: str | None = None, *, bounds=None, ineq=None, eq=None, **options
) -> TrajectoryProblem:
    """A :class:`~globalcoop.Scenario` stands for its :class:`TrajectoryProblem` (``options``: its keywords)."""
    given = [k for k, v in (("bounds", bounds), ("ineq", ineq), ("eq", eq)) if v is not None]
    if given:
        raise GlobalcoopError(f"{given[0]}: a scenario has its own bounds and constraints; choose constraints= mode")
    return TrajectoryProblem(problem, "repair" if constraints is None else constraints, **options)
