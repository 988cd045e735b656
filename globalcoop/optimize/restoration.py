"""The shared last step of every run: feasibility restoration, over a cached smooth view of the objective.

:class:`SmoothView` answers SLSQP's separate questions at one point (value,
constraints, Jacobians) from one charged evaluation; the gradient methods,
the restoration and the ``scipy:basinhopping`` peer all use it.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import Bounds
from scipy.optimize import minimize as scipy_minimize
from scipy.optimize._numdiff import approx_derivative

from .base import BudgetExhausted, Objective
from .outputs import SmoothConstraints

__all__ = ["NO_SLACK_MARGINS", "RESTORATION_MARGINS", "SmoothView", "restoration_reserve", "restore_feasibility"]


class SmoothView:
    """Cached values and Jacobians at the points SLSQP asks for, each charged once to the budget.

    SLSQP asks for the objective, the constraints and their Jacobians at the
    same point in separate calls; one complex-step batch answers them all.
    For a problem without smooth constraints only objective values are known.
    """

    def __init__(self, obj: Objective) -> None:
        self.obj = obj
        self.smooth = obj.problem.has_smooth_constraints
        self._cache: dict[bytes, tuple[SmoothConstraints, bool]] = {}

    def at(self, x: np.ndarray, jac: bool) -> SmoothConstraints:
        x = np.array(x, dtype=float)
        key = x.tobytes()
        hit = self._cache.get(key)
        if hit is not None and (hit[1] or not jac):
            return hit[0]
        if self.smooth:
            sm = self.obj.smooth(x, jac=jac)
        else:
            f = self.obj(x[None])[0]
            empty = np.zeros(0)
            d = len(x)
            sm = SmoothConstraints(float(f), 0.0, True, empty, empty, np.zeros((0, d)), empty, np.zeros((0, d)))
        self._cache[key] = (sm, jac)
        return sm

    def prefetch(self, X: np.ndarray) -> None:
        """Evaluate the rows of ``X`` (N, d) not cached yet as one batch, each charged as its own call would be."""
        new: dict[bytes, np.ndarray] = {}
        for x in X:
            key = x.tobytes()
            if key not in self._cache:
                new.setdefault(key, x)
        if new:
            values = self.obj.smooth_values(np.array(list(new.values())))
            for key, sm in zip(new, values, strict=True):
                self._cache[key] = (sm, False)

    def batch_map(self, fun, points) -> list:
        """A map-like for scipy's finite differences (its ``workers``): every point of a stencil in one batch.

        scipy calls ``workers(f, points)`` for the ``d`` points of a forward
        difference; they are evaluated together (:meth:`prefetch`), then ``f``
        reads each from the cache, so the run is the one it would be point by
        point, in ``d`` times fewer calls.
        """
        X = np.array([np.asarray(p, dtype=float) for p in points])
        if len(X):
            self.prefetch(X)
        return [fun(x) for x in X]

    def constraints(self, x0: np.ndarray, exact: bool, margin: float = 0.0) -> list[dict]:
        """scipy's constraint dicts: ``ineq >= margin`` and ``eq == 0``, with exact Jacobians if ``exact``.

        Without ``exact`` the Jacobians are scipy's own forward differences
        (the same steps and bounds as SLSQP takes them), each stencil one
        batch through :meth:`batch_map`.
        """
        if not self.smooth:
            return []
        n_eq = self.at(x0, exact).eq.size
        cons = [{"type": "ineq", "fun": lambda x: self.at(x, False).ineq - margin}]
        if n_eq:
            cons.append({"type": "eq", "fun": lambda x: self.at(x, False).eq})
        if exact:
            cons[0]["jac"] = lambda x: self.at(x, True).ineq_jac
            if n_eq:
                cons[1]["jac"] = lambda x: self.at(x, True).eq_jac
        else:
            for con in cons:
                con["jac"] = self._differences(con["fun"])
        return cons

    def _differences(self, fun):
        """SLSQP's Jacobian of a constraint without one (scipy's ``cjac``: clip into the box, 2-point), batched."""
        lower, upper = np.asarray(self.obj.lower, dtype=float), np.asarray(self.obj.upper, dtype=float)

        def jac(x):
            x = np.clip(x, lower, upper) if (x < lower).any() or (x > upper).any() else x
            return approx_derivative(fun, x, method="2-point", bounds=(lower, upper), workers=self.batch_map)

        return jac


#: Margins on the smooth inequalities that the restoration tries in turn (their units: m^2/s^2 and m^2).
RESTORATION_MARGINS = (0.0, 1e-10, 1e-8)
#: The margins under a rule with no slack on an inequality (``ineq_tol = 0``: pymoo's, COCO's, the generic
#: rule): aimed inside from the first try, since a projection onto ``G = 0`` lands on either side of it.
NO_SLACK_MARGINS = (1e-9, 1e-7, 1e-5)


def restoration_reserve(budget: int) -> int:
    """Evaluations kept back from a method for the shared feasibility restoration: 2% of the budget, at most 400.

    One restoration iteration costs one value and one Jacobian
    (``1 + GRADIENT_COST`` evaluations); from a nearly feasible point it
    needs one to three.
    """
    return min(int(budget) // 50, 400)


def restore_feasibility(obj: Objective, maxiter: int = 30) -> str:
    """Project the lowest-objective point onto the strictly feasible set, within the remaining budget.

    The shared last step of every method (see :func:`~globalcoop.minimize`).
    It acts only when the point with the lowest penalised objective is not
    strictly feasible and either no feasible point is known or that point's
    cost is lower than the best feasible one's. SLSQP then minimises the
    scaled distance ``||(x - x_c) / (upper - lower)||^2 / 2`` to it, subject
    to the smooth constraints with exact Jacobians, first as they are and
    then tightened by each of :data:`RESTORATION_MARGINS` (:data:`NO_SLACK_MARGINS`
    where ``ineq_tol`` is 0) until the result
    passes the strict test. Every point it evaluates goes through the
    budgeted objective, so a restored point that is better than the best
    feasible one becomes the result.

    Returns
    -------
    str
        A note for the result's message ("" when nothing was done).
    """
    cand, best = obj.best_objective, obj.best
    if cand is None or not obj.problem.has_smooth_constraints:
        return ""
    _, xc, cost_c = cand
    if best is not None and best[3] and (best[1] <= cost_c or np.array_equal(best[0], xc)):
        return ""  # the best feasible point is at least as good: nothing to restore
    view = SmoothView(obj)
    scale = obj.upper - obj.lower
    before = best[1] if best is not None and best[3] else np.inf
    tries = 0
    try:
        for margin in RESTORATION_MARGINS if obj.problem.ineq_tol > 0 else NO_SLACK_MARGINS:
            tries += 1
            res = scipy_minimize(
                lambda x: 0.5 * float(np.sum(((x - xc) / scale) ** 2)),
                xc,
                method="SLSQP",
                jac=lambda x: (x - xc) / scale**2,
                bounds=Bounds(obj.lower, obj.upper),
                constraints=view.constraints(xc, True, margin),
                options={"maxiter": maxiter, "ftol": 1e-16},
            )
            if view.at(res.x, False).feasible:
                break
    except BudgetExhausted:
        pass
    after = obj.best
    if after is not None and after[3] and after[1] < before:
        return f"restored to a strictly feasible point ({tries} tr{'y' if tries == 1 else 'ies'})"
    return f"restoration found no better strictly feasible point ({tries} tr{'y' if tries == 1 else 'ies'})"
