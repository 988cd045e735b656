"""Population methods on their libraries: CMA-ES (``cma``), a GA (``pymoo``), DE (``scipy``).

All three search the unit cube mapped affinely onto the problem's bounds, so
one step size fits every coordinate (speeds and turn rates have different
ranges).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import GlobalcoopError
from .base import BudgetExhausted, Objective, Options
from .registry import register
from .space import UnitCube, finite

__all__ = ["CMAOptions", "DEOptions", "GAOptions"]


# ------------------------------------------------------------------- CMA-ES
@dataclass(frozen=True)
class CMAOptions(Options):
    """Options of ``cmaes``.

    popsize : initial population (default: cma's own, ``4 + 3 ln d``).
    sigma0 : initial step, as a fraction of each coordinate's range. The
        default, 0.055, was tuned on training instances only
        (``experiments/tune.py``: 14 TPE trials on ``<family>-train-0`` of
        every family, 2 seeds, 5,000 evaluations, repair): the mean gain over
        the straight guess was 5.18 nats at 0.055 against 5.09 at the former
        0.05, flat from 0.01 to 0.09, and 2.9 at 0.16. Small, because the
        feasible region around a trajectory is narrow next to the bounds
        (the turning limit allows ``|w| <= |V| / r_min``).
    restarts : ``"ipop"`` doubles the population at every restart from a
        random point while budget remains (the IPOP rule of Auger & Hansen
        2005); ``"none"`` runs once.
    """

    popsize: int | None = None
    sigma0: float = 0.055
    restarts: str = "ipop"

    _ranges: ClassVar[dict] = {"popsize": (2, None), "sigma0": (0, 1)}
    _open: ClassVar[frozenset] = frozenset({"sigma0"})
    _choices: ClassVar[dict] = {"restarts": ("ipop", "none")}


def run_cmaes(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: CMAOptions) -> tuple[int, str]:
    """CMA-ES with IPOP restarts until ``obj``'s budget is spent."""
    import cma

    cube = UnitCube(obj.lower, obj.upper)
    d = cube.d
    z0 = cube.to_cube(x0)
    popsize = opts.popsize or 4 + int(3 * np.log(d))
    nit, runs = 0, 0
    while not obj.exhausted:
        if runs:  # IPOP: a larger population from a random point
            popsize *= 2
            z0 = rng.uniform(0.0, 1.0, d)
        runs += 1
        es = cma.CMAEvolutionStrategy(
            z0,
            opts.sigma0,
            {
                "bounds": [0.0, 1.0],
                "popsize": popsize,
                # our generator, not numpy's global state (seed=nan: cma seeds nothing)
                "randn": lambda *shape: rng.standard_normal(shape),
                "seed": np.nan,
                "verbose": -9,
                "verb_log": 0,
                "verb_disp": 0,
                "tolflatfitness": 10,
                "maxfevals": obj.remaining,
            },
        )
        while not es.stop() and not obj.exhausted:
            Z = np.array(es.ask())
            f = obj(cube.from_cube(Z))
            es.tell(list(Z), finite(f).tolist())
            nit += 1
        if opts.restarts == "none":
            break
    return nit, f"{runs} CMA-ES run(s), last population {popsize}"


@register("cmaes", CMAOptions, "CMA-ES (cma, ask/tell, cma's bound handling) with IPOP restarts")
def _cmaes(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: CMAOptions):
    return run_cmaes(obj, x0, rng, opts)


# ---------------------------------------------------------------------- GA
@dataclass(frozen=True)
class GAOptions(Options):
    """Options of ``ga`` (pymoo's GA with SBX crossover and polynomial mutation).

    pop_size, eta_crossover, eta_mutation : pymoo's parameters; the defaults
        are pymoo's SBX/PM defaults (15, 20) and a population of 64, not tuned.
    native_constraints : pass the violation to pymoo as a constraint
        (feasibility-first selection) instead of using the penalised
        objective; default: only when the problem is not in penalty mode.
    """

    pop_size: int = 64
    eta_crossover: float = 15.0
    eta_mutation: float = 20.0
    native_constraints: bool | None = None

    _ranges: ClassVar[dict] = {"pop_size": (4, None), "eta_crossover": (0, None), "eta_mutation": (0, None)}
    _open: ClassVar[frozenset] = frozenset({"eta_crossover", "eta_mutation"})


@register("ga", GAOptions, "real-coded GA (pymoo: SBX crossover, polynomial mutation)")
def _ga(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: GAOptions):
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.core.problem import Problem
    from pymoo.operators.crossover.sbx import SBX
    from pymoo.operators.mutation.pm import PM
    from pymoo.optimize import minimize as pymoo_minimize

    native = opts.native_constraints
    if native is None:
        native = getattr(obj.problem, "constraints", "penalty") != "penalty"
    native = native and obj.problem.n_constraints > 0
    cube = UnitCube(obj.lower, obj.upper)
    d = cube.d

    class _Wrapped(Problem):
        def __init__(self):
            k = obj.problem.n_constraints if native else 0
            super().__init__(n_var=d, n_obj=1, n_ieq_constr=k, xl=0.0, xu=1.0)

        def _evaluate(self, Z, out, *args, **kwargs):
            if obj.exhausted:
                raise BudgetExhausted
            ev = obj.evaluate(cube.from_cube(Z))
            if native:
                out["F"] = finite(ev.cost)
                # per kind, the worst violation over its strict tolerance: pymoo's G <= 0 is feasible
                out["G"] = np.where(np.isfinite(ev.excess), ev.excess, 1e12)
            else:
                out["F"] = finite(ev.objective)

    start = np.vstack([cube.to_cube(x0), rng.uniform(0.0, 1.0, (opts.pop_size - 1, d))])
    algo = GA(
        pop_size=opts.pop_size,
        sampling=start,
        crossover=SBX(eta=opts.eta_crossover, prob=0.9),
        mutation=PM(eta=opts.eta_mutation),
        eliminate_duplicates=True,
    )
    res = pymoo_minimize(_Wrapped(), algo, ("n_eval", obj.remaining), seed=int(rng.integers(2**31 - 1)), verbose=False)
    return int(res.algorithm.n_gen or 0), "pymoo GA finished"


# ---------------------------------------------------------------------- DE
@dataclass(frozen=True)
class DEOptions(Options):
    """Options of ``de`` (scipy's ``differential_evolution``, vectorised).

    popsize : population = ``popsize * d`` (scipy's convention); 5 rather
        than scipy's 15 so that a 20,000-evaluation budget allows about 50
        generations on the paper cases (chosen by that arithmetic, not tuned).
    strategy, mutation, recombination : scipy's parameters, at scipy's defaults.
    """

    popsize: int = 5
    strategy: str = "best1bin"
    mutation: tuple[float, float] = (0.5, 1.0)
    recombination: float = 0.7

    _ranges: ClassVar[dict] = {"popsize": (1, None), "mutation": (0, 2), "recombination": (0, 1)}
    _choices: ClassVar[dict] = {
        "strategy": (
            "best1bin", "best1exp", "rand1bin", "rand1exp", "rand2bin", "rand2exp", "randtobest1bin",
            "randtobest1exp", "currenttobest1bin", "currenttobest1exp", "best2exp", "best2bin",
        )
    }  # fmt: skip

    def _check(self) -> None:
        if self.mutation[0] > self.mutation[1] or self.mutation[1] >= 2:
            raise GlobalcoopError(f"mutation must be (low, high) with 0 <= low <= high < 2, got {self.mutation!r}")


@register("de", DEOptions, "differential evolution (scipy, vectorized=True, deferred updating)")
def _de(obj: Objective, x0: np.ndarray, rng: np.random.Generator, opts: DEOptions):
    from scipy.optimize import differential_evolution

    cube = UnitCube(obj.lower, obj.upper)
    d = cube.d

    def f(ZT):  # scipy passes (d, S) when vectorized
        return finite(obj(cube.from_cube(ZT.T)))

    res = differential_evolution(
        f,
        [(0.0, 1.0)] * d,
        strategy=opts.strategy,
        popsize=opts.popsize,
        mutation=tuple(opts.mutation),
        recombination=opts.recombination,
        maxiter=10**9,
        tol=0.0,
        atol=0.0,
        polish=False,
        init="latinhypercube",
        x0=cube.to_cube(x0),
        rng=rng,
        vectorized=True,
        updating="deferred",
        callback=lambda intermediate_result: obj.exhausted,
    )
    # scipy says "callback function requested stop early" when the budget stops it: say it in the project's words
    return int(res.nit), "evaluation budget spent" if obj.exhausted else str(res.message)
