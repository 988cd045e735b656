"""Problems from the ecosystem and back: pymoo's problems in, COCO's suites in, any problem out to pymoo.

- :func:`from_pymoo`: a single-objective pymoo ``Problem``, with its ``G <= 0``
  and ``H = 0`` (the contract's own signs);
- :func:`coco_problem`: a problem of a COCO suite (``cocoex``, the extra
  ``globalcoop[coco]``) by its id, with its bounds, its constraints
  (cocoex's ``constraint(x) <= 0``), its ``initial_solution`` as the start,
  and for ``bbob`` its optimum value (:func:`bbob_fopt`) as the target;
- :func:`to_pymoo`: any :class:`~globalcoop.optimize.BatchProblem`, a
  trajectory problem included, as a pymoo ``Problem`` for pymoo's algorithms.

Each evaluation, whichever side asks for it, is counted in the problem's ``nfev``.
"""

from __future__ import annotations

import math

import numpy as np

from .._checks import check_name
from .._io import file_part
from ..errors import GlobalcoopError
from .problem import BatchProblem

__all__ = ["CocoProblem", "PymooProblem", "bbob_fopt", "coco_id_parts", "coco_problem", "from_pymoo", "to_pymoo"]


class PymooProblem(BatchProblem):
    """A single-objective pymoo ``Problem`` as a :class:`BatchProblem` (see :func:`from_pymoo`).

    Attributes
    ----------
    pymoo : pymoo.core.problem.Problem
        The problem wrapped; its own ``evaluate`` computes every value.
    target : float or None
        The optimum value where pymoo knows it (``pareto_front()``), else None.

    Notes
    -----
    Strict feasibility is pymoo's own rule (its ``Individual``'s defaults):
    ``G <= 0`` and ``|H| <= 1e-4``, the equality tolerance of CEC 2006.
    """

    ineq_tol = 0.0
    eq_tol = 1e-4
    tolerance_source = "pymoo's rule"

    def __init__(self, problem, name: str | None = None) -> None:
        super().__init__()
        try:
            from pymoo.core.problem import Problem
        except ImportError:  # pragma: no cover - pymoo is a dependency
            raise GlobalcoopError("from_pymoo: needs pymoo") from None
        if not isinstance(problem, Problem):
            raise GlobalcoopError(f"from_pymoo: problem: expected a pymoo Problem, got {type(problem).__name__}")
        if problem.n_obj != 1:
            raise GlobalcoopError(f"from_pymoo: {type(problem).__name__} has {problem.n_obj} objectives; expected one")
        if problem.xl is None or problem.xu is None:
            raise GlobalcoopError(f"from_pymoo: {type(problem).__name__} has no bounds (xl, xu)")
        lower = np.broadcast_to(np.asarray(problem.xl, dtype=float), (problem.n_var,)).copy()
        upper = np.broadcast_to(np.asarray(problem.xu, dtype=float), (problem.n_var,)).copy()
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper)) and np.all(lower < upper)):
            raise GlobalcoopError(f"from_pymoo: {type(problem).__name__} needs finite bounds xl < xu")
        if getattr(problem, "vars", None) is not None:  # pymoo's mixed variables: X is an array of dicts
            raise GlobalcoopError(
                f"from_pymoo: {type(problem).__name__} has mixed variables (vars=...), which "
                "from_pymoo does not take; give integer coordinates with vtype=int instead"
            )
        self.pymoo = problem
        self.lower, self.upper = lower, upper
        vtype = getattr(problem, "vtype", None)
        if isinstance(vtype, type) and issubclass(vtype, (int, np.integer)) and not issubclass(vtype, bool):
            self.integers = tuple(range(problem.n_var))  # vtype=int: every coordinate whole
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
    if name is not None:
        check_name(name, "name")
    return PymooProblem(problem, name)


class CocoProblem(BatchProblem):
    """A problem of a COCO suite (cocoex) as a :class:`BatchProblem` (see :func:`coco_problem`).

    Attributes
    ----------
    coco : cocoex.Problem
    target : float or None
        The optimum value where the suite defines it by the BBOB-2009 rule
        (the ``bbob`` suite: :func:`bbob_fopt`), else None.

    Notes
    -----
    Strict feasibility is COCO's own rule (``coco_is_feasible``): every
    ``G <= 0``, no slack, so that a record's ``feasible`` and COCO's logger agree.
    """

    ineq_tol = 0.0
    tolerance_source = "COCO's rule"

    def __init__(self, problem) -> None:
        super().__init__()
        self.coco = problem
        self.lower = np.asarray(problem.lower_bounds, dtype=float).copy()
        self.upper = np.asarray(problem.upper_bounds, dtype=float).copy()
        self.n_ieq = int(problem.number_of_constraints)
        self.name = f"coco:{problem.id}"
        self.x0 = np.asarray(problem.initial_solution, dtype=float).copy()
        suite, function, instance, _ = coco_id_parts(problem.id)
        self.target = bbob_fopt(function, instance) if suite == "bbob" else None

    def functions(self, X: np.ndarray):
        F = np.array([self.coco(x) for x in X], dtype=float)
        if not self.n_ieq:
            return F
        return F, np.array([self.coco.constraint(x) for x in X], dtype=float).reshape(len(X), self.n_ieq)

    def observe(self, folder, algorithm: str) -> None:
        """Log every later evaluation with cocoex's observer into ``folder``, in COCO's format.

        ``python -m cocopp folder`` then reads the runs. The observer counts
        every call of the function, row by row; call :meth:`close` when the
        run is over, to flush the logs.

        Parameters
        ----------
        folder : path
            Where the logs go (made if missing; cocoex adds a suffix where
            it exists already).
        algorithm : str
            The name cocopp shows (as a file name: other characters than
            letters, digits, ``.``, ``_`` and ``-`` become ``_``).
        """
        import os

        import cocoex

        suite = self.coco.id.split("_f", 1)[0]
        folder = os.path.abspath(folder)
        options = {
            "outer_folder": os.path.dirname(folder),
            "result_folder": os.path.basename(folder),
            "algorithm_name": file_part(algorithm),
        }
        level = cocoex.log_level("warning")  # not a notice per run on stderr
        try:
            self.observer = cocoex.Observer(suite, options)
            self.coco.observe_with(self.observer)
        finally:
            cocoex.log_level(level)

    def close(self) -> None:
        """Free the COCO problem, which writes an observer's last lines."""
        self.coco.free()

    def __reduce__(self):  # cocoex problems do not pickle: a worker rebuilds the problem from its id
        return (coco_problem, (self.coco.id,))


def coco_id_parts(problem_id: str) -> tuple[str, int, int, int]:
    """``"bbob_f008_i01_d05"`` as ``("bbob", 8, 1, 5)``: suite, function, instance, dimension.

    Raises ``ValueError`` for an id not of that form.
    """
    suite, rest = problem_id.split("_f", 1)
    f, i, d = rest.split("_")
    return suite, int(f), int(i[1:]), int(d[1:])


def bbob_fopt(function: int, instance: int) -> float:
    """The optimum value ``f_opt`` of a ``bbob`` function instance, by the BBOB-2009 rule COCO keeps.

    COCO draws it from two Gaussian numbers of its legacy generator, seeded
    by the function and the instance, and rounds it to hundredths in
    [-1000, 1000]. (cocoex does not expose it; its problems' minimum is
    ``f_opt``, which the tests check at each function's optimum.)

    Examples
    --------
    >>> from globalcoop.optimize.ecosystem import bbob_fopt
    >>> bbob_fopt(1, 1)
    79.48
    """
    # a few functions share the seed of another (bbob2009_compute_fopt)
    seed = {4: 3, 18: 17}.get(function, function) + 10000 * instance
    # gval / gval2: the first Gaussian of the generator seeded with seed and with seed + 1
    ratio = _bbob2009_gauss(seed) / _bbob2009_gauss(seed + 1)
    # fopt = min(1000, max(-1000, round(100 * 100 * ratio) / 100))
    return min(1000.0, max(-1000.0, math.floor(100.0 * 100.0 * ratio + 0.5) / 100.0))


def _bbob2009_gauss(seed: int) -> float:
    """The first number of COCO's legacy ``bbob2009_gauss(g, 1, seed)``: Box-Muller on two uniforms."""
    u1, u2 = _bbob2009_unif(2, seed)
    # g = sqrt(-2 ln u1) cos(2 pi u2), never exactly 0
    g = math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * 3.14159265358979323846 * u2)
    return g if g != 0.0 else 1e-99


def _bbob2009_unif(n: int, seed: int) -> list[float]:
    """COCO's legacy ``bbob2009_unif``: a Park-Miller generator shuffled through 32 slots (Bays-Durham)."""
    seed = max(abs(seed), 1)
    slots = [0] * 32
    for i in range(39, -1, -1):  # warm-up: the last 32 states fill the shuffle table
        seed = _park_miller(seed)
        if i < 32:
            slots[i] = seed
    current = slots[0]
    out = []
    for _ in range(n):
        seed = _park_miller(seed)
        j = current // 67108865
        current, slots[j] = slots[j], seed
        r = current / 2.147483647e9
        out.append(r if r != 0.0 else 1e-99)
    return out


def _park_miller(s: int) -> int:
    # s = 16807 s mod (2^31 - 1), by Schrage's method as the C code does it
    q = s // 127773
    s = 16807 * (s - q * 127773) - 2836 * q
    return s + 2147483647 if s < 0 else s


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
        _, f, i, d = coco_id_parts(problem_id)
    except ValueError:
        raise GlobalcoopError(f"coco:{problem_id}: not of the form <suite>_fFFF_iII_dDD") from None
    level = cocoex.log_level("error")  # its warnings and notices on stderr would repeat what is raised here
    try:  # a suite of this one problem: the whole suite takes 0.4 s to build (bbob's 2,160 problems)
        suite = cocoex.Suite(suite_name, f"instances: {i}", f"dimensions: {d} function_indices: {f}")
        problem = suite.get_problem(problem_id) if len(suite) else None
    except Exception:  # cocoex reports an unknown id in its own ways, some misleading ("Unknown benchmark suite")
        problem = None
    finally:
        cocoex.log_level(level)
    if problem is None:
        raise GlobalcoopError(
            f"coco:{problem_id}: no such problem in the {suite_name} suite (its function, instance or dimension "
            "is out of the suite's range)"
        )
    if problem.number_of_objectives != 1:
        raise GlobalcoopError(
            f"coco:{problem_id}: has {problem.number_of_objectives} objectives; globalcoop's methods minimise one"
        )
    prob = CocoProblem(problem)
    n_int = int(getattr(problem, "number_of_integer_variables", 0))
    if n_int:  # bbob-mixint: its first coordinates take whole values, and every evaluation rounds them
        prob.integers = tuple(range(n_int))
    prob._suite = suite  # cocoex's observer needs the suite alive: without it the first logged call crashes
    return prob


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
        raise GlobalcoopError(f"to_pymoo: problem: expected a BatchProblem, got {type(problem).__name__}")

    class Wrapped(Problem):
        def __init__(self) -> None:
            super().__init__(
                n_var=problem.n_var, n_obj=1, n_ieq_constr=problem.n_constraints, xl=problem.lower, xu=problem.upper
            )
            self.problem = problem

        def _evaluate(self, X, out, *args, **kwargs):
            ev = problem.evaluate(np.asarray(X, dtype=float))
            out["F"] = np.where(np.isfinite(ev.cost), ev.cost, 1e300)
            if problem.n_constraints:
                out["G"] = np.where(np.isfinite(ev.excess), ev.excess, 1e300)

    return Wrapped()
