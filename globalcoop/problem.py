"""Problems an optimiser can take: dimension, bounds and one batch evaluation.

The contract, as in pymoo: ``evaluate_batch(X (N, d)) -> (objective (N,),
violation (N,))``, every row counted in ``nfev``; the full
:class:`BatchEvaluation` also carries the true cost and the per-constraint
excess ``G (N, k)``, feasible where every ``G <= 0``.

- :class:`FunctionProblem` wraps any vectorised callable with bounds;
- :class:`TrajectoryProblem` is the robots' problem, with the constraints
  handled by ``"penalty"`` (objective = cost + weight x violation) or by
  ``"repair"`` (the last segment solved in closed form so every robot lands
  on its goal; what the repaired segment still violates is penalised).

Feasibility is strict and per constraint kind (docs/model.md, "Feasible,
strictly"): every inequality violated by at most ``ineq_tol`` (1e-8, rounding)
in its own unit, every goal missed by at most ``eq_tol`` (1e-4 m, the CEC
2006/2017 equality tolerance). It is never a sum across units.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ._checks import number
from .errors import GlobalcoopError
from .evaluator import VIOLATION_COLUMNS, CostEvaluator
from .scenario import Scenario

__all__ = ["BatchEvaluation", "BatchProblem", "FunctionProblem", "SmoothConstraints", "TrajectoryProblem"]

CONSTRAINT_MODES = ("repair", "penalty")
#: What a trajectory problem minimises: the planned ``ln det P_m``, or its Monte-Carlo (filter-run) estimate.
OBJECTIVES = ("planned", "monte-carlo")
#: Strict feasibility: largest violation of any inequality, in its own unit (rounding).
INEQ_TOL = 1e-8
#: Strict feasibility: largest goal miss [m] (CEC 2006/2017's equality tolerance).
EQ_TOL = 1e-4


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
    objective : {"planned", "monte-carlo"}
        ``"planned"``: the cost is ``C(U) = ln det P_m`` of the noise-free
        EKF. ``"monte-carlo"``: the cost is the empirical ``ln det`` of the
        final errors of ``trials`` simulated runs of ``filter`` on ``U``
        (:class:`~globalcoop.montecarlo.MonteCarloObjective`, what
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
    n_constraints = len(VIOLATION_COLUMNS)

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
        if objective not in OBJECTIVES:
            raise GlobalcoopError(f"objective: unknown {objective!r}; choose one of {', '.join(OBJECTIVES)}")
        mc = {"trials": trials, "filter": filter, "tracking": tracking, "seed": seed}
        if objective == "planned":
            given = [k for k, v in mc.items() if v is not None]
            if given:
                raise GlobalcoopError(f"{given[0]}: only for objective='monte-carlo', not 'planned'")
            self.monte_carlo = None
        else:
            from .montecarlo import MonteCarloObjective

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
        self.penalty_weight = penalty_weight
        self.ineq_tol = ineq_tol
        self.eq_tol = eq_tol
        self.evaluator = CostEvaluator(scenario, backend)
        self.name = scenario.name
        sc = scenario
        free = sc.n_segments - (1 if constraints == "repair" else 0)
        one = np.tile([sc.speed_bound, sc.turn_bound], sc.n_robots * free)
        self.upper = one
        self.lower = -one
        self.upper.setflags(write=False)
        self.lower.setflags(write=False)
        self._free = free  # segments the decision vector holds
        self._pairs = np.triu_indices(sc.n_robots, k=1)  # unordered pairs, the evaluator's order
        # robot k's decision variables: (V, w) of each free segment, x[2 (j n + k) + {0, 1}]
        seg = np.arange(free)[None, :, None] * sc.n_robots + np.arange(sc.n_robots)[:, None, None]
        self._columns = (2 * seg + np.arange(2)).reshape(sc.n_robots, 2 * free)
        #: per-kind tolerances in :data:`VIOLATION_COLUMNS` order
        self.tolerances = np.array([self.ineq_tol] * (len(VIOLATION_COLUMNS) - 1) + [self.eq_tol])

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

    def _evaluate(self, X: np.ndarray) -> BatchEvaluation:
        f = self.evaluator.forward(X, repair=self.constraints == "repair")
        cost = (
            f.cost
            if self.monte_carlo is None
            else self.monte_carlo(np.where(np.isfinite(f.cost)[:, None], f.inputs, np.nan))
        )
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

    def penalised_value(self, cost: np.ndarray, violation: np.ndarray) -> np.ndarray:
        """``cost + penalty_weight * violation``, shape (N,), NaN as ``inf``."""
        violation = np.where(np.isnan(violation), np.inf, violation)
        with np.errstate(invalid="ignore"):
            objective = np.asarray(cost, dtype=float) + self.penalty_weight * violation
        return np.where(np.isnan(objective), np.inf, objective)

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
            return np.zeros(0), np.zeros((0, d))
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
        x = np.asarray(x, dtype=float)
        sc = self.scenario
        repair = self.constraints == "repair"
        if jac and self.evaluator.backend == "numba":
            # the adjoint's forward pass is the evaluator's real pass, bit for bit (tested): cost, violation
            # and the strict test come from it, as everywhere results are reported
            from ._kernel import gradient_row, smooth_constraints_row

            arrays = self.evaluator._arrays
            cost, grad, U, pos, dpos, dlast, total, worst = gradient_row(x, *arrays, repair)
            g, g_jac = smooth_constraints_row(U, pos, dpos, dlast, self._columns, arrays[3], repair)
            h, h_jac = self._goal(pos, dpos)
            feasible = bool(self.feasible_mask(worst) and np.isfinite(cost))
            return SmoothConstraints(float(cost), float(total.sum()), feasible, grad, g, g_jac, h, h_jac)
        # cost, violation and the strict test come from a real pass, the one that reports results everywhere
        real = self.evaluator.forward(x[None], repair=repair)
        cost = float(real.cost[0])
        violation = float(real.violations[0].sum())
        feasible = bool(self.feasible_mask(real.worst[0]) and np.isfinite(cost))
        if self.evaluator.backend == "numba":  # the values alone, through the same compiled algebra
            from ._kernel import smooth_constraints_row

            U, pos, n = real.inputs[0], real.positions[0], sc.n_robots
            g, g_jac = smooth_constraints_row(
                U, pos, np.zeros((*pos.shape, 0)), np.zeros((2 * n, 0)), np.zeros((n, 0), dtype=np.int64),
                self.evaluator._arrays[3], repair,
            )  # fmt: skip
            h, h_jac = self._goal(pos, np.zeros((*pos.shape, 0)))
            return SmoothConstraints(cost, violation, feasible, np.zeros(0), g, g_jac, h, h_jac)
        if jac:
            gr = self.evaluator.gradient(x, repair=repair)
            U, dU, pos, dpos, grad = gr.inputs, gr.inputs_jac, gr.positions, gr.positions_jac, gr.grad
        else:  # derivatives in no direction: the same algebra gives empty Jacobians
            U, pos, grad = real.inputs[0], real.positions[0], np.zeros(0)
            dU, dpos = np.zeros((U.size, 0)), np.zeros((*pos.shape, 0))
        d = dU.shape[1]
        r, s = self._pairs
        V, w = sc.inputs(U)  # (m, n)
        dU = dU.reshape(sc.n_segments, sc.n_robots, 2, d)
        dV, dw = dU[:, :, 0], dU[:, :, 1]  # (m, n, d)
        diff = pos[:, r] - pos[:, s]  # (m, pairs, 2)
        ddiff = dpos[:, r] - dpos[:, s]  # (m, pairs, 2, d)
        g = np.concatenate(
            [
                # v_max^2 - V^2
                (sc.v_max**2 - V**2).ravel(),
                # V^2 - r_min^2 w^2
                (V**2 - (sc.r_min * w) ** 2).ravel(),
                # rho_rs^2 - rho_min^2
                ((diff**2).sum(axis=-1) - sc.rho_min**2).ravel(),
            ]
        )
        g_jac = np.concatenate(
            [
                (-2 * V[..., None] * dV).reshape(V.size, d),
                (2 * V[..., None] * dV - 2 * sc.r_min**2 * w[..., None] * dw).reshape(V.size, d),
                2 * np.einsum("mpc,mpcd->mpd", diff, ddiff).reshape(diff[..., 0].size, d),
            ]
        )
        h, h_jac = self._goal(pos, dpos)
        return SmoothConstraints(cost, violation, feasible, grad, g, g_jac, h, h_jac)
