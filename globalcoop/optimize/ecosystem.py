"""Problems from the ecosystem and back: pymoo's problems in, COCO's suites in, any problem out to pymoo.

- :func:`from_pymoo`: a single-objective pymoo ``Problem``, with its ``G <= 0``
  and ``H = 0`` (the contract's own signs);
- :func:`coco_problem`: a problem of a COCO suite (``cocoex``, the extra
  ``globalcoop[coco]``) by its id, with its bounds, its constraints
  (cocoex's ``constraint(x) <= 0``) and its ``initial_solution`` as the start;
- :func:`to_pymoo`: any :class:`~globalcoop.optimize.BatchProblem`, a
  trajectory problem included, as a pymoo ``Problem`` for pymoo's algorithms.

Each evaluation, whichever side asks for it, is counted in the problem's ``nfev``.
"""

from __future__ import annotations

import numpy as np

from ..errors import GlobalcoopError
from .problem import BatchProblem

__all__ = ["CocoProblem", "PymooProblem", "coco_problem", "from_pymoo", "to_pymoo"]


class PymooProblem(BatchProblem):
    """A single-objective pymoo ``Problem`` as a :class:`BatchProblem` (see :func:`from_pymoo`).

    Attributes
    ----------
    pymoo : pymoo.core.problem.Problem
        The problem wrapped; its own ``evaluate`` computes every value.
    target : float or None
        The optimum value where pymoo knows it (``pareto_front()``), else None.
    """

    def __init__(self, problem, name: str | None = None) -> None:
        super().__init__()
        try:
            from pymoo.core.problem import Problem
        except ImportError:  # pragma: no cover - pymoo is a dependency
            raise GlobalcoopError("from_pymoo: needs pymoo") from None
        if not isinstance(problem, Problem):
            raise GlobalcoopError(f"from_pymoo: expected a pymoo Problem, got {type(problem).__name__}")
        if problem.n_obj != 1:
            raise GlobalcoopError(f"from_pymoo: {type(problem).__name__} has {problem.n_obj} objectives; expected one")
        if problem.xl is None or problem.xu is None:
            raise GlobalcoopError(f"from_pymoo: {type(problem).__name__} has no bounds (xl, xu)")
        lower = np.broadcast_to(np.asarray(problem.xl, dtype=float), (problem.n_var,)).copy()
        upper = np.broadcast_to(np.asarray(problem.xu, dtype=float), (problem.n_var,)).copy()
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper)) and np.all(lower < upper)):
            raise GlobalcoopError(f"from_pymoo: {type(problem).__name__} needs finite bounds xl < xu")
        self.pymoo = problem
        self.lower, self.upper = lower, upper
        self.n_ieq, self.n_eq = int(problem.n_ieq_constr), int(problem.n_eq_constr)
        self.name = name or f"pymoo:{type(problem).__name__.lower()}"
        self.target = _pymoo_optimum(problem)

    def functions(self, X: np.ndarray):
        out = self.pymoo.evaluate(X, return_as_dictionary=True)
        F = np.asarray(out["F"], dtype=float).reshape(len(X))
        G = np.asarray(out["G"], dtype=float).reshape(len(X), -1) if self.n_ieq else None
        H = np.asarray(out["H"], dtype=float).reshape(len(X), -1) if self.n_eq else None
        return F, G, H


def _pymoo_optimum(problem) -> float | None:
    try:
        front = problem.pareto_front()
    except Exception:  # pymoo raises for problems without a known optimum, and each in its own way
        return None
    if front is None:
        return None
    front = np.asarray(front, dtype=float).ravel()
    return float(front.min()) if front.size else None


def from_pymoo(problem, name: str | None = None) -> PymooProblem:
    """A single-objective pymoo ``Problem`` as a problem every method can take.

    Examples
    --------
    >>> import globalcoop as gc
    >>> from pymoo.problems import get_problem
    >>> g1 = gc.from_pymoo(get_problem("g1"))
    >>> g1.n_var, g1.n_ieq, g1.target
    (13, 9, -15.0)
    """
    return PymooProblem(problem, name)


class CocoProblem(BatchProblem):
    """A problem of a COCO suite (cocoex) as a :class:`BatchProblem` (see :func:`coco_problem`).

    Attributes
    ----------
    coco : cocoex.Problem
    target : float or None
        The suite's optimum value where it has one (bbob's ``f_opt``), else None.
    """

    def __init__(self, problem) -> None:
        super().__init__()
        self.coco = problem
        self.lower = np.asarray(problem.lower_bounds, dtype=float).copy()
        self.upper = np.asarray(problem.upper_bounds, dtype=float).copy()
        self.n_ieq = int(problem.number_of_constraints)
        self.name = f"coco:{problem.id}"
        self.x0 = np.asarray(problem.initial_solution, dtype=float).copy()
        self.target = None

    def functions(self, X: np.ndarray):
        F = np.array([self.coco(x) for x in X], dtype=float)
        if not self.n_ieq:
            return F
        return F, np.array([self.coco.constraint(x) for x in X], dtype=float).reshape(len(X), self.n_ieq)

    def __reduce__(self):  # cocoex problems do not pickle: a worker rebuilds the problem from its id
        return (coco_problem, (self.coco.id,))


def coco_problem(problem_id: str) -> CocoProblem:
    """A COCO problem by its id, such as ``"bbob_f008_i01_d10"`` or ``"bbob-constrained_f010_i02_d05"``.

    Needs cocoex (``pip install "globalcoop[coco]"``).

    Raises
    ------
    GlobalcoopError
        For an id no COCO suite has, or without cocoex.
    """
    try:
        import cocoex
    except ImportError:
        raise GlobalcoopError(f'coco:{problem_id}: COCO problems need cocoex: pip install "globalcoop[coco]"') from None
    suite_name = problem_id.split("_f", 1)[0] if "_f" in problem_id else ""
    if suite_name not in cocoex.known_suite_names:
        raise GlobalcoopError(
            f"coco:{problem_id}: not a COCO problem id (expected <suite>_fFFF_iII_dDD, suites: "
            f"{', '.join(cocoex.known_suite_names)})"
        )
    try:
        suite = cocoex.Suite(suite_name, "", "")
        problem = suite.get_problem(problem_id)
    except Exception as exc:  # cocoex reports an unknown id in its own ways
        raise GlobalcoopError(f"coco:{problem_id}: no such problem in the {suite_name} suite ({exc})") from None
    if problem is None:
        raise GlobalcoopError(f"coco:{problem_id}: no such problem in the {suite_name} suite")
    return CocoProblem(problem)


def to_pymoo(problem: BatchProblem):
    """Any :class:`BatchProblem` as a pymoo ``Problem``, for pymoo's algorithms.

    Its ``F`` is the true cost and its ``G`` the per-constraint excess over
    the strict tolerances (``G <= 0`` is feasible in pymoo exactly when the
    point is strictly feasible here). Every evaluation is counted in
    ``problem.nfev``.

    Examples
    --------
    >>> import numpy as np
    >>> import globalcoop as gc
    >>> from pymoo.algorithms.soo.nonconvex.ga import GA
    >>> from pymoo.optimize import minimize
    >>> prob = gc.FunctionProblem(lambda X: ((X - 1) ** 2).sum(axis=1), ([-2.0] * 2, [2.0] * 2),
    ...                           ineq=lambda X: X.sum(axis=1, keepdims=True) - 1)
    >>> res = minimize(gc.to_pymoo(prob), GA(pop_size=20), ("n_eval", 600), seed=1)
    >>> bool(res.X.sum() <= 1 + 1e-8), prob.nfev
    (True, 600)
    """
    from pymoo.core.problem import Problem

    if not isinstance(problem, BatchProblem):
        raise GlobalcoopError(f"to_pymoo: expected a BatchProblem, got {type(problem).__name__}")

    class Wrapped(Problem):
        def __init__(self) -> None:
            super().__init__(
                n_var=problem.n_var, n_obj=1, n_ieq_constr=problem.n_constraints, xl=problem.lower, xu=problem.upper
            )
            self.problem = problem

        def _evaluate(self, X, out, *args, **kwargs):
            ev = problem.evaluate_full(np.asarray(X, dtype=float))
            out["F"] = np.where(np.isfinite(ev.cost), ev.cost, 1e300)
            if problem.n_constraints:
                out["G"] = np.where(np.isfinite(ev.excess), ev.excess, 1e300)

    return Wrapped()
