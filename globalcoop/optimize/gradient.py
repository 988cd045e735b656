"""The gradient baseline: scipy's SLSQP, the counterpart of the paper's fmincon.

Speed, turning, separation and (without repair) the goal are real nonlinear
constraints, not penalties. ``slsqp`` uses the exact gradient and Jacobians
(complex-step through the evaluator, one batch per point), ``slsqp-fd``
scipy's finite differences as fmincon does by default, and
``slsqp-multistart`` restarts from random feasible guesses while budget remains.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import Bounds
from scipy.optimize import minimize as scipy_minimize

from ..problem import SmoothConstraints, TrajectoryProblem
from .core import Objective, register

__all__ = ["SLSQPOptions"]

#: What SLSQP sees for a degenerate point (inf cost): large, finite, so it backs off.
_BIG = 1e10


@dataclass(frozen=True)
class SLSQPOptions:
    """Options of the ``slsqp`` family.

    maxiter : SQP iterations per start.
    ftol : scipy's stopping tolerance on the objective.
    """

    maxiter: int = 200
    ftol: float = 1e-10

    def __post_init__(self):
        if not isinstance(self.maxiter, int) or self.maxiter < 1:
            raise ValueError(f"maxiter must be a positive integer, got {self.maxiter!r}")


def _slsqp(obj: Objective, x0: np.ndarray, opts: SLSQPOptions, exact: bool) -> tuple[int, str]:
    smooth = isinstance(obj.problem, TrajectoryProblem)
    exact = exact and smooth
    cache: dict[bytes, tuple[SmoothConstraints, bool]] = {}

    def at(x: np.ndarray, jac: bool) -> SmoothConstraints:
        key = np.asarray(x, dtype=float).tobytes()
        hit = cache.get(key)
        if hit is not None and (hit[1] or not jac):
            return hit[0]
        if smooth:
            sm = obj.smooth(np.array(x, dtype=float), jac=jac)
        else:
            f = obj(np.array(x, dtype=float)[None])[0]
            empty = np.zeros(0)
            sm = SmoothConstraints(float(f), 0.0, empty, empty, np.zeros((0, len(x))), empty, np.zeros((0, len(x))))
        cache[key] = (sm, jac)
        return sm

    def fun(x):
        c = at(x, False).cost
        return c if np.isfinite(c) else _BIG

    cons = []
    if smooth:
        n_eq = at(x0, exact).eq.size
        cons.append({"type": "ineq", "fun": lambda x: at(x, False).ineq})
        if n_eq:
            cons.append({"type": "eq", "fun": lambda x: at(x, False).eq})
        if exact:
            cons[0]["jac"] = lambda x: at(x, True).ineq_jac
            if n_eq:
                cons[1]["jac"] = lambda x: at(x, True).eq_jac
    res = scipy_minimize(
        fun,
        x0,
        method="SLSQP",
        jac=(lambda x: at(x, True).grad) if exact else "2-point",
        bounds=Bounds(obj.lower, obj.upper),
        constraints=cons,
        options={"maxiter": opts.maxiter, "ftol": opts.ftol},
    )
    return int(res.nit), str(res.message)


@register("slsqp", SLSQPOptions, "SLSQP (scipy) from the initial guess, exact gradients, constraints as constraints")
def _slsqp_exact(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: SLSQPOptions):
    return _slsqp(obj, x0, opts, exact=True)


@register("slsqp-fd", SLSQPOptions, "SLSQP (scipy) with finite-difference gradients, as fmincon by default")
def _slsqp_fd(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: SLSQPOptions):
    return _slsqp(obj, x0, opts, exact=False)


def _random_starts(obj: Objective, rng: np.random.Generator, k: int) -> np.ndarray:
    """``k`` random start points; for trajectories feasible by construction where the model allows.

    Speeds uniform in ``[0, v_max]``, turn rates within the turning limit of
    that speed; the last segment solved onto the goals (repair), then
    expressed in the problem's own decision space.
    """
    prob = obj.problem
    if not isinstance(prob, TrajectoryProblem):
        return rng.uniform(obj.lower, obj.upper, (k, len(obj.lower)))
    sc = prob.scenario
    rep = TrajectoryProblem(sc, "repair") if sc.n_segments > 1 else prob
    free = rep.n_var // 2
    V = rng.uniform(0.0, sc.v_max, (k, free))
    w = rng.uniform(-1.0, 1.0, (k, free)) * V / sc.r_min * 0.5
    Z = np.stack([V, w], axis=-1).reshape(k, -1)
    return prob.from_full(rep.to_full(Z))


@register("slsqp-multistart", SLSQPOptions, "SLSQP restarted from random feasible guesses while budget remains")
def _slsqp_multistart(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: SLSQPOptions):
    nit, starts, x = 0, 0, x0
    while not obj.exhausted:
        it, _ = _slsqp(obj, x, opts, exact=True)
        nit += it
        starts += 1
        if obj.remaining < 64:
            break
        X = _random_starts(obj, rng, 32)
        ev = obj.evaluate(X)
        ok = ev.violation <= obj.tol
        x = X[np.argmin(np.where(ok, ev.cost, np.inf))] if ok.any() else X[np.argmin(ev.violation)]
    return nit, f"{starts} start(s)"


@dataclass(frozen=True)
class HybridOptions:
    """Options of ``cmaes+slsqp``: CMA-ES options, and the budget share kept for the polish."""

    sigma0: float = 0.05
    popsize: int | None = None
    polish_fraction: float = 0.2
    maxiter: int = 200

    def __post_init__(self):
        if not 0 < self.polish_fraction < 1:
            raise ValueError(f"polish_fraction must be in (0, 1), got {self.polish_fraction!r}")


@register("cmaes+slsqp", HybridOptions, "CMA-ES, then SLSQP (exact gradients) polishing its best point")
def _hybrid(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: HybridOptions):
    from .evolution import CMAOptions, run_cmaes

    total = obj.budget
    obj.budget = obj.nfev + int((1 - opts.polish_fraction) * (total - obj.nfev))
    try:
        nit, msg = run_cmaes(obj, x0, rng, CMAOptions(popsize=opts.popsize, sigma0=opts.sigma0))
    finally:
        obj.budget = total
    polished = 0
    while not obj.exhausted and obj.best is not None:
        start = obj.best[0]
        it, _ = _slsqp(obj, start, SLSQPOptions(maxiter=opts.maxiter), exact=True)
        nit += it
        polished += 1
        if np.array_equal(obj.best[0], start):
            break  # the polish found nothing better: keep the rest of the budget unspent
    return nit, f"{msg}; {polished} SLSQP polish(es)"
